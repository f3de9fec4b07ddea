"""Seeded arrangements of spheres: a (jittered) lattice, and random non-overlapping spheres.

Pure functions, numbers in and arrays out, vectorised (numpy; the random
arrangement checks its candidates in batches against a cell list,
workflow/scene/neighbours.py). Each raises ``ValueError`` with the
"accepted" text; workflow/scene/sources.py puts the key in front.
"""

from __future__ import annotations

import math

import numpy as np

from .neighbours import close_pairs

__all__ = ["lattice_centres", "random_spheres", "RANDOM_ROUNDS", "RANDOM_TRIES_PER_SPHERE"]

RANDOM_ROUNDS = 400
"""Batches of candidates the random arrangement draws before it gives up."""
RANDOM_TRIES_PER_SPHERE = 400
"""Candidates drawn per sphere wanted, at most, over all rounds."""


def lattice_centres(
    low: np.ndarray, high: np.ndarray, diameter: float, spacing: np.ndarray | None,
    counts: np.ndarray | None, jitter: float, seed: int, max_spheres: int,
) -> np.ndarray:
    """Centres of a lattice of spheres of ``diameter`` inside the box ``[low, high]``.

    With ``spacing`` (per axis, at least the diameter): as many as fit along
    each axis, the lattice centred in the box. With ``counts``: the box cut
    into that many equal cells per axis, one sphere at the centre of each
    (the cell must hold the diameter). ``jitter`` moves each centre by up to
    that fraction of the free gap ``(spacing - diameter) / 2`` per axis,
    uniformly at random (seeded), so that no two spheres can touch and none
    leaves the box.
    """
    length = high - low
    if spacing is not None:
        if np.any(spacing < diameter):
            raise ValueError(f"a spacing of at least the diameter {diameter:.6g} m on every axis")
        if np.any(length < diameter):
            raise ValueError(f"a box at least one diameter ({diameter:.6g} m) long on every axis")
        counts = np.floor((length - diameter) / spacing * (1 + 1e-12)).astype(np.int64) + 1
        pitch = spacing
        first = low + 0.5 * (length - (counts - 1) * spacing)
    else:
        pitch = length / counts
        if np.any(pitch < diameter * (1 - 1e-12)):
            axis = int(np.argmax(pitch < diameter))
            raise ValueError(
                f"counts whose cells hold the diameter {diameter:.6g} m (along {'xyz'[axis]}: at most "
                f"{int(length[axis] // diameter)} spheres)"
            )
        first = low + 0.5 * pitch
    total = int(np.prod(counts.astype(float)))
    if total > max_spheres:
        raise ValueError(f"a lattice of at most {max_spheres} spheres (this one has {total})")
    grids = np.meshgrid(*[first[a] + pitch[a] * np.arange(counts[a]) for a in range(3)], indexing="ij")
    centres = np.stack([g.ravel() for g in grids], axis=1)
    if jitter > 0:
        gap = np.maximum(0.0, 0.5 * (pitch - diameter))
        rng = np.random.default_rng(seed)
        centres = centres + rng.uniform(-1.0, 1.0, centres.shape) * jitter * gap
    return centres


def _diameters_for(
    rng: np.random.Generator, volume: float, fraction: float | None, count: int | None,
    diameter: float | None, diameter_range: tuple[float, float] | None, max_spheres: int,
) -> np.ndarray:
    """The diameters to place, largest first: ``count`` of them, or enough for ``fraction``."""
    if diameter_range is None:
        single = np.pi / 6.0 * diameter**3
        if count is None:
            count = max(1, round(fraction * volume / single))
            if count > max_spheres:
                raise ValueError(
                    f"a random arrangement of at most {max_spheres} spheres (solid fraction {fraction:.6g} "
                    f"of this box takes {count})"
                )
        return np.full(count, float(diameter))
    low, high = diameter_range
    if count is not None:
        drawn = rng.uniform(low, high, count)
    else:
        target = fraction * volume
        mean = np.pi / 6.0 * (high**4 - low**4) / (4.0 * (high - low)) if high > low else np.pi / 6 * low**3
        expected = target / mean
        if expected > max_spheres:
            raise ValueError(
                f"a random arrangement of at most {max_spheres} spheres (solid fraction {fraction:.6g} "
                f"of this box takes about {expected:.3g})"
            )
        drawn = rng.uniform(low, high, int(1.5 * expected) + 16)
        reached = np.searchsorted(np.cumsum(np.pi / 6.0 * drawn**3), target)
        drawn = drawn[: max(1, min(len(drawn), reached + 1))]
    return np.sort(drawn)[::-1]


def random_spheres(
    low: np.ndarray, high: np.ndarray, periodic: np.ndarray, fraction: float | None,
    count: int | None, diameter: float | None, diameter_range: tuple[float, float] | None,
    seed: int, max_spheres: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Centres and diameters of non-overlapping spheres in the box ``[low, high]``.

    Random sequential addition, in batches: each round draws candidates for
    the spheres still wanted (largest first), drops those that overlap a
    placed sphere or an earlier candidate of the batch, and keeps the rest.
    Along a ``periodic`` axis a sphere may straddle the box's faces (the box
    is then the whole periodic length). Reproducible by ``seed``. Raises
    ValueError when the spheres wanted cannot be placed within
    ``RANDOM_ROUNDS`` rounds (too dense for random addition).
    """
    rng = np.random.default_rng(seed)
    length = high - low
    volume = float(np.prod(length))
    diameters = _diameters_for(rng, volume, fraction, count, diameter, diameter_range, max_spheres)
    wanted = len(diameters)
    if np.any(~periodic & (length < diameters[0])):
        raise ValueError(f"a box at least one largest diameter ({diameters[0]:.6g} m) long on every axis")
    period = np.where(periodic, length, 0.0)
    placed_at = np.empty((0, 3))
    placed_d = np.empty(0)
    pending = diameters  # largest first
    tries = 0
    for _ in range(RANDOM_ROUNDS):
        if not len(pending):
            break
        batch = min(len(pending), max(64, len(pending)))
        take = pending[:batch]
        radius = 0.5 * take[:, None]
        span_lo = np.where(periodic, low, low + radius)
        span_hi = np.where(periodic, high, high - radius)
        candidates = rng.uniform(0.0, 1.0, (batch, 3)) * (span_hi - span_lo) + span_lo
        tries += batch
        points = np.vstack((placed_at, candidates))
        sizes = np.concatenate((placed_d, take))
        i, j, distance = close_pairs(points, float(sizes.max()), low, period)
        overlap = distance < 0.5 * (sizes[i] + sizes[j])
        # j > i always: drop the later of each overlapping pair (a candidate: j >= placed)
        rejected = np.zeros(len(points), dtype=bool)
        rejected[j[overlap]] = True
        accepted = ~rejected[len(placed_d):]
        placed_at = np.vstack((placed_at, candidates[accepted]))
        placed_d = np.concatenate((placed_d, take[accepted]))
        pending = np.concatenate((take[~accepted], pending[batch:]))
        if tries > RANDOM_TRIES_PER_SPHERE * wanted:
            break
    if len(pending):
        reached = float(np.sum(np.pi / 6.0 * placed_d**3)) / volume
        raise ValueError(
            f"an arrangement random addition can reach: placed {len(placed_d)} of {wanted} spheres "
            f"(solid fraction {reached:.3g}) in {tries} tries; random sequential addition jams near "
            f"0.38 (less in a small box or beside walls): ask for fewer spheres or use a lattice"
        )
    order = np.argsort(rng.random(len(placed_d)))  # ids not sorted by size
    return placed_at[order], placed_d[order]


def solid_fraction(diameters: np.ndarray, low: np.ndarray, high: np.ndarray) -> float:
    """Volume of the spheres over that of the box."""
    return float(np.sum(np.pi / 6.0 * np.asarray(diameters) ** 3) / math.prod((high - low).tolist()))
