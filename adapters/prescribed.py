"""Prescribed particle motion: particles that move as told, whatever the fluid does.

A feature for forced-motion studies (a towed or oscillating sphere, a sphere
held in a stream), and a participant that makes the fluid side testable alone.
Each particle's ``motion.kind`` is one of

- ``fixed``: never moves;
- ``constant``: x = x0 + v t, with constant velocity v and angular velocity ω;
- ``sine``: x = x0 + A sin(2π f t), v = 2π f A cos(2π f t);
- ``table``: velocity piecewise linear through the rows ``[t, vx, vy, vz]``,
  held at the first and last row outside the table; the position is the
  exact integral of that velocity from x0 at t = 0.

``angular_velocity`` (when given) is held constant for every kind but
``fixed``. The states of step n are the ones at t(n) (n dt at a fixed step), the end of the
step, since the motion is known there exactly. The forces are recorded by the
coupler but change nothing here.

With ``run.release_time`` T every moving sphere is held at x0, at rest, over
each step that starts before T (``workflow.exchange.held_over``; the coupler
flags it ``FIXED``), and its motion starts at the release instant T_r, the
first step boundary at or after T: x(t) = x0 + motion(t − T_r), so a motion
runs from its own t = 0 whenever it is released.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from adapters.base import ParticleParticipant
from workflow.exchange import FLAG_FIXED, HydroForces, ParticleStates, held_over
from workflow.scene.arrays import DEM_MOVED, ParticleArrays

if TYPE_CHECKING:
    from workflow.scene import Derived, Scene

__all__ = ["PrescribedMotion", "KINDS"]

KINDS = ("fixed", "constant", "sine", "table")


class PrescribedMotion(ParticleParticipant):
    """``PrescribedMotion(particles, time_step)``: the motions of a scene's spheres.

    ``particles`` is the scene's ParticleArrays (``derive(scene).particles``):
    each sphere's motion is an index into its few distinct motions. The
    per-sphere parameters are gathered once into arrays by kind (velocity,
    angular velocity, amplitude, frequency), so a step is a handful of numpy
    operations whatever the number of spheres; a table is integrated once per
    distinct table, and its displacement added to all its spheres at once.
    """

    name = "prescribed"
    staggered = False  # step n imposes the exact motion at t(n)

    @classmethod
    def for_scene(cls, scene: Scene, derived: Derived) -> PrescribedMotion:
        return cls(derived.particles, time_step=float(derived.time_step), release_time=scene.run.release_time)

    def __init__(self, particles: ParticleArrays, time_step: float, release_time: float | None = None) -> None:
        super().__init__()
        self._time_step = float(time_step)
        self.release_time = release_time
        self.released_at: float | None = None  # T_r, the start of the first free step
        count = particles.count
        if np.any(particles.motion == DEM_MOVED):
            raise ValueError("dem.backend: got prescribed with spheres the DEM moves; accepted: a motion per sphere")
        motions = particles.motions
        kinds = np.array([m.kind for m in motions] or ["fixed"], dtype=object)
        unknown = sorted(set(kinds) - set(KINDS))
        if unknown:
            raise ValueError(f"motion.kind: got {unknown[0]!r}; accepted: {', '.join(KINDS)}")
        index = particles.motion

        def per_motion(name: str) -> np.ndarray:
            values = [np.broadcast_to(np.asarray(getattr(m, name, (0.0, 0.0, 0.0)), dtype=float), (3,)) for m in motions]
            return np.array(values or [np.zeros(3)]).reshape(-1, 3)

        sphere_kinds = kinds[index] if count else np.empty(0, dtype=object)
        fixed = np.asarray(particles.fixed, dtype=bool) | (sphere_kinds == "fixed")
        self.id = np.asarray(particles.id, dtype=np.int64)
        self.radius = np.asarray(particles.radius, dtype=np.float64)
        self.initial_position = np.asarray(particles.position, dtype=np.float64).reshape(count, 3)
        self.kinds = np.where(fixed, "fixed", sphere_kinds).astype(str)
        self.flags = np.where(fixed, FLAG_FIXED, 0).astype(np.uint32)
        self.velocity = per_motion("velocity")[index]
        self.angular_velocity = np.where(fixed[:, None], 0.0, per_motion("angular_velocity")[index])
        self.amplitude = per_motion("amplitude")[index]
        frequencies = np.array([float(getattr(m, "frequency", 0.0) or 0.0) for m in motions] or [0.0])
        self.frequency = frequencies[index]
        # One table per distinct table motion (the scene's model integrates it), with its spheres.
        self.tables = [
            (m, np.flatnonzero((index == k) & ~fixed))
            for k, m in enumerate(motions)
            if m.kind == "table"
        ]
        self._constant = self.kinds == "constant"
        self._sine = self.kinds == "sine"

    @property
    def time_step(self) -> float:
        return self._time_step

    def states_at(self, t: float) -> ParticleStates:
        """Position and velocity of every sphere at time ``t``."""
        position = self.initial_position.copy()
        velocity = np.zeros_like(position)

        constant = self._constant
        position[constant] += self.velocity[constant] * t
        velocity[constant] = self.velocity[constant]

        sine = self._sine
        phase = 2.0 * np.pi * self.frequency[sine, None] * t
        position[sine] += self.amplitude[sine] * np.sin(phase)
        velocity[sine] = 2.0 * np.pi * self.frequency[sine, None] * self.amplitude[sine] * np.cos(phase)

        for motion, spheres in self.tables:
            position[spheres] += motion.position_at((0.0, 0.0, 0.0), t)
            velocity[spheres] = motion.velocity_at(t)

        return ParticleStates(
            id=self.id,
            flags=self.flags,
            radius=self.radius,
            position=position,
            velocity=velocity,
            angular_velocity=self.angular_velocity,
        )

    def held_states(self) -> ParticleStates:
        """Every sphere at its initial position, at rest (the spin-up; the coupler flags them FIXED)."""
        zero = np.zeros_like(self.initial_position)
        return ParticleStates(
            id=self.id, flags=self.flags, radius=self.radius, position=self.initial_position.copy(),
            velocity=zero, angular_velocity=zero.copy(),
        )

    def states_over(self, start: float, end: float) -> ParticleStates:
        """The states the fluid imposes over the step from ``start`` to ``end``: those at ``end``."""
        if held_over(start, self.release_time):
            return self.held_states()
        if self.release_time is None:
            return self.states_at(end)
        if self.released_at is None:
            self.released_at = float(start)
        return self.states_at(end - self.released_at)

    def initial_states(self) -> ParticleStates:
        with self._timed():
            return self.states_over(0.0, self.time_step)

    def advance(
        self, step: int, time: float, dt: float, forces: HydroForces, next_time: float | None = None
    ) -> ParticleStates:
        """The states at ``next_time`` = t(step + 1) (by default (step + 1) dt, a fixed step)."""
        with self._timed():
            return self.states_over(time, (step + 1) * dt if next_time is None else next_time)
