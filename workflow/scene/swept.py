"""The paths of prescribed spheres against the fixed spheres: no path runs through one.

The overlap check (workflow/scene/checks.py) judges the spheres at t = 0. A
prescribed sphere then moves on its path while a fixed sphere stays, and
nothing stops the two meeting (prescribed motion has no contact law): a
path through a fixed sphere would put two immersed boundaries in the same
cells. Each motion's centre path over ``[0, run.end_time]`` is a set of
segments, relative to the sphere's centre at t = 0:

- ``constant``: the segment from 0 to v T, exactly;
- ``sine``: the segment along the amplitude between the extremes the sine
  reaches by T (``SineMotion.sine_range``, in closed form), exactly;
- ``table``: between consecutive knots and zero crossings the velocity is
  linear, so the path is a parabolic arc that lies within |a| dt^2 / 8 of its
  chord (a the arc's constant acceleration); a path is refused only where its
  chord passes closer than the contact distance by more than that, so a near
  miss within it is accepted, never a clear path refused.

Spheres sharing one motion keep their distances, so only moving against
fixed is judged here (two spheres of two different motions meeting is not
checked: docs/scene-schema.md). Candidates are found by sorting the fixed
spheres along x and, for every (sphere, segment), the x range its box
reaches; they are judged in chunks of at most ``_CHUNK`` and the search stops
at the first chunk holding a hit. No Python loop over spheres.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..errors import SceneError
from .arrays import DEM_MOVED, ParticleArrays
from .motions import ConstantMotion, SineMotion, TableMotion

if TYPE_CHECKING:
    from .models import Scene

__all__ = ["motion_segments", "check_paths_clear"]

_CHUNK = 1 << 21
"""(segment, fixed sphere) candidates judged at once: memory O(this), whatever the scene."""
_TOLERANCE = 1e-9  # of the contact distance, as the overlap check's


def motion_segments(motion, end_time: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A motion's centre path over ``[0, end_time]`` relative to its start: ``(a, b, slack)``,
    segments from a to b (S x 3 each) and how far the path may stray from each (S)."""
    zero = np.zeros((1, 3))
    if isinstance(motion, ConstantMotion):
        return zero, np.array(motion.velocity, dtype=float)[None, :] * end_time, np.zeros(1)
    if isinstance(motion, SineMotion):
        low, high = motion.sine_range(end_time)
        amplitude = np.array(motion.amplitude, dtype=float)
        return low * amplitude[None, :], high * amplitude[None, :], np.zeros(1)
    if isinstance(motion, TableMotion):
        times, velocity = motion._path(end_time)
        steps = np.diff(times)
        points = np.vstack((np.zeros(3), np.cumsum(0.5 * (velocity[1:] + velocity[:-1]) * steps[:, None], axis=0)))
        acceleration = np.linalg.norm(np.diff(velocity, axis=0), axis=1) / np.where(steps > 0, steps, 1.0)
        return points[:-1], points[1:], acceleration * steps**2 / 8.0
    return zero, zero, np.zeros(1)  # fixed


def _segment_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance from each point c to the segment a-b (rows)."""
    ab = b - a
    length2 = np.einsum("ij,ij->i", ab, ab)
    t = np.einsum("ij,ij->i", c - a, ab) / np.where(length2 > 0, length2, 1.0)
    t = np.clip(np.where(length2 > 0, t, 0.0), 0.0, 1.0)
    return np.linalg.norm(a + t[:, None] * ab - c, axis=1)


def check_paths_clear(scene: Scene, particles: ParticleArrays) -> None:
    """No prescribed sphere's path over ``[0, run.end_time]`` runs through a fixed sphere."""
    if scene.dem.moves_particles or not particles.motions or particles.count < 2:
        return
    kinds = np.array([m.kind != "fixed" for m in particles.motions])
    moved = (particles.motion != DEM_MOVED) & ~particles.fixed
    moved[moved] = kinds[particles.motion[moved]]
    still = particles.fixed
    if not moved.any() or not still.any():
        return
    # Segments of every moving sphere: its motion's relative segments moved to its centre
    per_motion = [motion_segments(m, scene.run.end_time) for m in particles.motions]
    counts = np.array([len(s[0]) for s in per_motion])
    starts = np.concatenate(([0], np.cumsum(counts)))
    rel_a = np.vstack([s[0] for s in per_motion])
    rel_b = np.vstack([s[1] for s in per_motion])
    rel_slack = np.concatenate([s[2] for s in per_motion])
    movers = np.flatnonzero(moved)
    per_sphere = counts[particles.motion[movers]]
    sphere = np.repeat(movers, per_sphere)
    offset = np.arange(per_sphere.sum()) - np.repeat(np.cumsum(per_sphere) - per_sphere, per_sphere)
    segment = starts[particles.motion[sphere]] + offset
    centre = particles.position[sphere]
    a, b, slack = centre + rel_a[segment], centre + rel_b[segment], rel_slack[segment]
    fixed_index = np.flatnonzero(still)
    order = np.argsort(particles.position[fixed_index, 0], kind="stable")
    fixed_index = fixed_index[order]
    fixed_x = particles.position[fixed_index, 0]
    reach = particles.radius[sphere] + float(particles.radius[fixed_index].max()) + slack
    low = np.minimum(a[:, 0], b[:, 0]) - reach
    high = np.maximum(a[:, 0], b[:, 0]) + reach
    first = np.searchsorted(fixed_x, low, side="left")
    last = np.searchsorted(fixed_x, high, side="right")
    found = last - first
    done = 0
    while done < len(found):  # chunks of at most _CHUNK candidates (one segment's may exceed it alone)
        total = np.cumsum(found[done:])
        stop = done + max(1, int(np.searchsorted(total, _CHUNK, side="right")))
        n = found[done:stop]
        which = np.repeat(np.arange(done, stop), n)
        position = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + np.repeat(first[done:stop], n)
        other = fixed_index[position]
        distance = _segment_distance(a[which], b[which], particles.position[other])
        contact = (particles.radius[sphere[which]] + particles.radius[other]) * (1.0 - _TOLERANCE)
        hit = distance + slack[which] < contact
        if hit.any():
            k = int(np.argmax(hit))
            mover, target = int(sphere[which[k]]), int(other[k])
            raise SceneError(
                f"{particles.key(mover, 'motion')}: got a path that runs through the fixed "
                f"{particles.name(target)} (centre {_vec(particles.position[target])}, radius "
                f"{particles.radius[target]:.6g} m) before run.end_time; accepted: a path that stays at "
                f"least the two radii from every fixed sphere"
            )
        done = stop


def _vec(values: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in values) + "]"
