"""The fluid time step of a run: fixed, or adaptive (Courant-limited), chosen by the coupler.

The coupler owns the step: it sends t(n) in ``STATES(n)`` and the library
imposes dt(n) = t(n) − t(n−1) (``docs/wire-format.md``). ``FixedSteps`` gives
t(n) = n dt, as every run did before. ``AdaptiveSteps`` picks dt(n+1) after
``FORCES(n)``, which carries the step's largest cell Courant number Co(n):

    dt(n+1) = min(dt_max, 1.2 dt(n), dt(n) target / Co(n), target h / max(|v| + |ω| r))

the last term limiting by the particles' own surface speed. Below dt_min
(1/100 of the initial step) the run stops ``unstable``. The step that reaches
``end_time`` lands on it exactly; when the rest would leave a short last step
the last two are split evenly, so the last step is never shorter than the one
before it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workflow.stability import Unstable

__all__ = ["GROWTH", "MIN_STEP_FRACTION", "Step", "FixedSteps", "AdaptiveSteps", "surface_speed"]

GROWTH = 1.2
"""The step grows by at most this factor from one step to the next."""
MIN_STEP_FRACTION = 1e-2
"""dt_min = this x the initial step: below it the run stops as unstable."""
_LANDS = 1e-9
"""A step within this fraction of the rest of the run is the last one."""


@dataclass(frozen=True)
class Step:
    """Fluid step ``n``: from t(n−1) to ``time`` = t(n), of length ``dt``; ``final`` on the last."""

    n: int
    time: float
    dt: float
    final: bool


def surface_speed(states: object) -> float:
    """max over the particles of |v| + |ω| r, m/s (0 without particles)."""
    if len(states) == 0:
        return 0.0
    v = np.linalg.norm(np.asarray(states.velocity), axis=1)
    w = np.linalg.norm(np.asarray(states.angular_velocity), axis=1)
    speed = float(np.max(v + w * np.asarray(states.radius)))
    return speed if np.isfinite(speed) else 0.0  # non-finite states are check_states' to refuse


class FixedSteps:
    """``steps`` equal steps of ``dt``: t(n) = n dt, FINAL on step ``steps``."""

    adaptive = False

    def __init__(self, dt: float, steps: int) -> None:
        self.dt, self.steps = float(dt), int(steps)

    def first(self) -> Step:
        return Step(1, self.dt, self.dt, self.steps == 1)

    def next(self, step: Step, courant: float = 0.0, speed: float = 0.0) -> Step:
        n = step.n + 1
        return Step(n, n * self.dt, self.dt, n == self.steps)


class AdaptiveSteps:
    """The Courant-limited step: ``first()``, then ``next(step, Co(n), particle speed)``.

    ``initial`` is dt(1) (the fixed step ``derive`` gives), ``target`` the
    largest cell Courant number aimed at (``run.cfl``), ``max_step`` the cap
    (``run.max_time_step``), ``cell_size`` h for the particle-speed limit.
    """

    adaptive = True

    def __init__(
        self, initial: float, end_time: float, target: float, max_step: float, cell_size: float
    ) -> None:
        if not 0 < initial <= max_step or not 0 < target or not end_time > 0 or not cell_size > 0:
            raise ValueError(
                f"AdaptiveSteps: got initial {initial!r}, max_step {max_step!r}, target {target!r}, "
                f"end_time {end_time!r}, cell_size {cell_size!r}; accepted: 0 < initial <= max_step, "
                "target, end_time, cell_size > 0"
            )
        self.initial, self.end_time = float(initial), float(end_time)
        self.target, self.max_step, self.cell_size = float(target), float(max_step), float(cell_size)
        self.min_step = MIN_STEP_FRACTION * self.initial

    def first(self) -> Step:
        return self._fit(1, 0.0, self.initial)

    def next(self, step: Step, courant: float, speed: float = 0.0) -> Step:
        """Step ``step.n + 1`` after ``step`` whose largest cell Courant number was ``courant``."""
        if step.final:
            raise ValueError(f"step {step.n} was the last (t = {step.time!r} s = end_time)")
        candidate = min(self.max_step, GROWTH * step.dt)
        if courant > 0:
            candidate = min(candidate, step.dt * self.target / courant)
        elif not courant >= 0:  # NaN: the fluid diverged
            raise Unstable(
                f"unstable at step {step.n}: the fluid's Courant number is {courant!r}"
            )
        if speed > 0:
            candidate = min(candidate, self.target * self.cell_size / speed)
        if candidate < self.min_step:
            raise Unstable(
                f"unstable at step {step.n}: the adaptive time step {candidate:.3g} s fell below "
                f"{self.min_step:.3g} s (1/100 of the initial step) at a Courant number of "
                f"{courant:.3g} and a particle speed of {speed:.3g} m/s"
            )
        return self._fit(step.n + 1, step.time, candidate)

    def _fit(self, n: int, start: float, candidate: float) -> Step:
        """A step of at most ``candidate`` from ``start``: exactly to end_time on the last."""
        rest = self.end_time - start
        if candidate >= rest * (1 - _LANDS):
            return Step(n, self.end_time, rest, True)
        if 2 * candidate > rest:  # the rest in two equal steps rather than a short last one
            candidate = 0.5 * rest
        time = start + candidate
        return Step(n, time, time - start, False)
