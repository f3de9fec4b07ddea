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
"""

from __future__ import annotations

import numpy as np

from adapters.base import ParticleParticipant
from workflow.exchange import FLAG_FIXED, HydroForces, ParticleStates

__all__ = ["PrescribedMotion", "KINDS"]

KINDS = ("fixed", "constant", "sine", "table")


def _vector(value: object) -> np.ndarray:
    if value is None:
        return np.zeros(3)
    return np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)).copy()


def _integrated_table(table: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Displacement ∫_0^t v dt and velocity v(t) of a piecewise-linear table."""
    times, velocities = table[:, 0], table[:, 1:]
    velocity = np.array([np.interp(t, times, velocities[:, k]) for k in range(3)])
    lo, hi = min(0.0, t), max(0.0, t)
    knots = np.unique(np.concatenate([[lo, hi], times[(times > lo) & (times < hi)]]))
    values = np.stack([np.interp(knots, times, velocities[:, k]) for k in range(3)], axis=1)
    # The trapezoidal rule is exact between consecutive knots of a linear function.
    displacement = (0.5 * (values[1:] + values[:-1]) * np.diff(knots)[:, None]).sum(axis=0)
    return (displacement if t >= 0 else -displacement), velocity


class PrescribedMotion(ParticleParticipant):
    """``PrescribedMotion(scene, time_step)``: the motion of ``scene.particle_list()``.

    ``time_step`` is the fluid time step dt; when omitted it is taken from
    ``workflow.derived.derive(scene)``.
    """

    name = "prescribed"
    staggered = False  # step n imposes the exact motion at t(n)

    def __init__(self, scene: object, time_step: float | None = None) -> None:
        super().__init__()
        particles = list(scene.particle_list())
        self._time_step = time_step
        self._scene = scene
        count = len(particles)
        self.id = np.array([p.id for p in particles], dtype=np.int64)
        self.radius = np.array([p.radius for p in particles], dtype=np.float64)
        self.initial_position = np.array([_vector(p.position) for p in particles]).reshape(count, 3)
        kinds = np.array([p.motion.kind for p in particles], dtype=object)
        unknown = sorted(set(kinds) - set(KINDS))
        if unknown:
            raise ValueError(f"motion.kind: got {unknown[0]!r}; accepted: {', '.join(KINDS)}")
        fixed = np.array([bool(p.fixed) for p in particles], dtype=bool) | (kinds == "fixed")
        self.kinds = np.where(fixed, "fixed", kinds).astype(str)
        self.flags = np.where(fixed, FLAG_FIXED, 0).astype(np.uint32)

        def field(name: str) -> np.ndarray:
            return np.array(
                [_vector(getattr(p.motion, name, None)) for p in particles]
            ).reshape(count, 3)

        self.velocity = field("velocity")
        self.angular_velocity = np.where(fixed[:, None], 0.0, field("angular_velocity"))
        self.amplitude = field("amplitude")
        self.frequency = np.array(
            [float(getattr(p.motion, "frequency", None) or 0.0) for p in particles]
        )
        self.tables = {
            index: np.asarray(p.motion.table, dtype=np.float64).reshape(-1, 4)
            for index, p in enumerate(particles)
            if self.kinds[index] == "table"
        }
        for index, table in self.tables.items():
            if table.shape[0] == 0 or np.any(np.diff(table[:, 0]) < 0):
                raise ValueError(
                    f"particles[{self.id[index]}].motion.table: got {table.shape[0]} rows; "
                    "accepted: at least one row [t, vx, vy, vz], times ascending"
                )

    @property
    def time_step(self) -> float:
        if self._time_step is None:
            from workflow.derived import derive

            self._time_step = float(derive(self._scene).time_step)
        return self._time_step

    def states_at(self, t: float) -> ParticleStates:
        """Position and velocity of every particle at time ``t``."""
        position = self.initial_position.copy()
        velocity = np.zeros_like(position)

        constant = self.kinds == "constant"
        position[constant] += self.velocity[constant] * t
        velocity[constant] = self.velocity[constant]

        sine = self.kinds == "sine"
        phase = 2.0 * np.pi * self.frequency[sine, None] * t
        position[sine] += self.amplitude[sine] * np.sin(phase)
        velocity[sine] = 2.0 * np.pi * self.frequency[sine, None] * self.amplitude[sine] * np.cos(phase)

        for index, table in self.tables.items():
            displacement, velocity[index] = _integrated_table(table, t)
            position[index] += displacement

        return ParticleStates(
            id=self.id,
            flags=self.flags,
            radius=self.radius,
            position=position,
            velocity=velocity,
            angular_velocity=self.angular_velocity,
        )

    def initial_states(self) -> ParticleStates:
        with self._timed():
            return self.states_at(self.time_step)

    def advance(
        self, step: int, time: float, dt: float, forces: HydroForces, next_time: float | None = None
    ) -> ParticleStates:
        """The states at ``next_time`` = t(step + 1) (by default (step + 1) dt, a fixed step)."""
        with self._timed():
            return self.states_at((step + 1) * dt if next_time is None else next_time)
