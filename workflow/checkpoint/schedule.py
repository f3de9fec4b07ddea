"""When the coupler checkpoints: every ``run.checkpoint.every`` steps, every ``every_wall`` seconds, on a signal.

The decision is made for step n as ``STATES(n)`` goes out (its ``WRITE``
flag makes the fluid write step n), never for the first step of a launch
(its ``STATES`` reaches the fluid after the clock moved) nor for the last
(the run's own end). A requested checkpoint is complete when ``FORCES(n +
1)`` is back: the fluid writes step n at its end, after it has received
``STATES(n + 1)``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

__all__ = ["Schedule"]


class Schedule:
    """``Schedule(every, every_wall, first_step)``; ``wants(n, final, signalled)``, then ``taken()``."""

    def __init__(
        self, every: int | None, every_wall: float | None, first_step: int,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.every, self.every_wall, self.first_step = every, every_wall, int(first_step)
        self._clock = clock
        self._last = clock()

    def wants(self, step: int, final: bool, signalled: bool = False) -> bool:
        if final or step <= self.first_step:
            return False
        if signalled:
            return True
        if self.every is not None and step % self.every == 0:
            return True
        return self.every_wall is not None and self._clock() - self._last >= self.every_wall

    def taken(self) -> None:
        """A checkpoint was requested now: the wall interval counts from here."""
        self._last = self._clock()
