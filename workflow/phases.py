"""The phases of a run: a spin-up with the free spheres held, then the spheres released.

``run.release_time`` T splits a run in two: ``spin_up`` (every sphere free
in the scene held at its initial position, at rest, flagged ``FIXED`` in the
``STATES`` the fluid receives) and ``released`` (they move). A run without
it has one phase, ``run``. Over which steps the spheres are held is the one
rule of ``workflow.exchange.release`` (the first step boundary at or after
T); the participants hold them (``adapters/prescribed.py``, the YADE client),
and the coupler, through ``Release``, marks them ``FIXED`` in what it sends,
checks that they did not move, and records when the release came.

``summary.json``'s ``phases`` (``docs/outputs.md``): one entry per phase
reached, ``{name, start, end, first_step, last_step}``, times in s; a
statistics window of a phase lies within (start, end].
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from workflow.errors import CouplingError
from workflow.exchange import FLAG_FIXED, ParticleStates, held_over

__all__ = ["Release", "SPIN_UP", "RELEASED", "WHOLE_RUN", "planned_release", "describe"]

SPIN_UP, RELEASED, WHOLE_RUN = "spin_up", "released", "run"


def planned_release(release_time: float | None, time_step: float, steps: int) -> tuple[int, float] | None:
    """At a fixed step: (k, t(k)), the last held step and the instant of the release; None without T.

    The same rule as the run's (``held_over``): step n is held when it starts
    before T, so k is the number of steps that start before T.
    """
    if release_time is None:
        return None
    k = max(1, math.ceil(release_time * (1.0 - 1e-9) / time_step))
    while k > 1 and not held_over((k - 1) * time_step, release_time):
        k -= 1
    while k < steps and held_over(k * time_step, release_time):
        k += 1
    return k, k * time_step


def describe(release_time: float | None, time_step: float, steps: int, adaptive: bool, end_time: float,
             held: int) -> str:
    """The phases as ``entrain check`` prints them (one line)."""
    if release_time is None:
        return f"one ({WHOLE_RUN}: 0 to {end_time:.6g} s; no run.release_time)"
    if adaptive:
        at = f"at the first step boundary at or after {release_time:.6g} s (adaptive steps)"
        release = f"{release_time:.6g}"
    else:
        k, instant = planned_release(release_time, time_step, steps)
        exact = "" if abs(instant - release_time) <= 1e-9 * release_time else f", T = {release_time:.6g} s rounded up to a step"
        at = f"after step {k} of {steps}{exact}"
        release = f"{instant:.6g}"
    return (f"{SPIN_UP} 0 to {release} s ({held} free sphere(s) held, FIXED), {RELEASED} {release} to "
            f"{end_time:.6g} s; released {at}")


class Release:
    """The coupler's side of ``run.release_time``.

    ``Release(release_time, free, initial)``: ``free`` marks the spheres free
    in the scene (``derived.particles.free``), ``initial`` their positions at
    t = 0 (n x 3). Per step ``states_to_send(step, step_start, states)``
    returns the states for the fluid: while held, the free spheres flagged
    ``FIXED`` (after checking that the participant kept them bitwise at their
    initial positions, at rest: ``CouplingError`` otherwise); from the
    release on, the participant's states as they are. ``phases(steps,
    sim_time)`` is the summary's list.
    """

    def __init__(self, release_time: float | None, free: np.ndarray, initial: np.ndarray) -> None:
        self.release_time = release_time
        self.free = np.asarray(free, dtype=bool)
        self.initial = np.asarray(initial, dtype=np.float64).reshape(-1, 3)
        self.released_at: float | None = None  # the instant of the release (a step boundary)
        self.release_step: int | None = None  # the first free step

    def states_to_send(self, step: int, step_start: float, states: ParticleStates) -> ParticleStates:
        if self.release_time is None:
            return states
        if not held_over(step_start, self.release_time):
            if self.released_at is None:
                self.released_at, self.release_step = float(step_start), int(step)
            return states
        free = self.free
        moved = free & (
            np.any(states.position != self.initial, axis=1)
            | np.any(states.velocity != 0.0, axis=1)
            | np.any(states.angular_velocity != 0.0, axis=1)
        )
        if moved.any():
            i = int(np.argmax(moved))
            raise CouplingError(
                f"STATES({step}): particle {int(states.id[i])} is held until run.release_time "
                f"({self.release_time:.6g} s) but the particle participant moved it (position "
                f"{states.position[i].tolist()}, velocity {states.velocity[i].tolist()})"
            )
        flags = np.where(free, states.flags | np.uint32(FLAG_FIXED), states.flags).astype(np.uint32)
        return dataclasses.replace(states, flags=flags)

    def phases(self, steps: int, sim_time: float) -> list[dict]:
        """``summary.json``'s phases after ``steps`` completed steps, at ``sim_time``."""
        if self.release_time is None:
            return [{"name": WHOLE_RUN, "start": 0.0, "end": sim_time, "first_step": 1, "last_step": steps}]
        if self.released_at is None or steps < self.release_step:
            return [{"name": SPIN_UP, "start": 0.0, "end": sim_time, "first_step": 1, "last_step": steps}]
        k = self.release_step - 1
        return [
            {"name": SPIN_UP, "start": 0.0, "end": self.released_at, "first_step": 1, "last_step": k},
            {"name": RELEASED, "start": self.released_at, "end": sim_time, "first_step": k + 1,
             "last_step": steps},
        ]
