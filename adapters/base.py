"""The interface every participant offers the coupler.

What they exchange, ``ParticleStates`` (``STATES(n)``) and ``HydroForces``
(``FORCES(n)``), are the records of the leaf package ``workflow.exchange``.

A particle participant (prescribed motion, YADE; LIGGGHTS later) is a
``ParticleParticipant``; the fluid (``adapters.openfoam.OpenFOAMFluid``) is a
``FluidParticipant``. The coupler only talks to these two interfaces.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from workflow.errors import PeerTimeout, ProgramFailed
from workflow.exchange import HydroForces, ParticleStates, WireError
from workflow.processes import Program
from workflow.transport import Transport

if TYPE_CHECKING:
    from workflow.scene import Derived, Scene

__all__ = [
    "raise_if_exited",
    "ParticleParticipant",
    "FluidParticipant",
]

class ParticleParticipant(ABC):
    """A code that moves the particles under the hydrodynamic forces.

    Call order: ``prepare(run_dir)``, ``start()``, ``initial_states()`` (the
    states of step 1), then once per fluid step n ``advance(n, t(n), dt,
    forces(n))`` returning the states of step n + 1, and ``stop()`` (always,
    also after a failure). ``wall_s`` accumulates the seconds spent inside
    the participant; subclasses wrap their work in ``self._timed()``.
    """

    name: str = "particles"
    staggered: bool = True
    """True when ``advance(n, ...)`` returns the states at t(n), which the fluid
    then imposes in step n + 1 (explicit, staggered coupling: a DEM code); False
    when the states imposed in step n are already those at t(n) (prescribed
    motion). Either way the coupler records the state at t(n) in row n of
    ``particles.h5``."""

    def __init__(self) -> None:
        self.wall_s = 0.0

    @classmethod
    def for_scene(cls, scene: Scene, derived: Derived) -> ParticleParticipant:
        """The participant of ``scene`` (``dem.backend``'s row of workflow/scene/backends.py names the
        class; the coupler builds it through this)."""
        raise NotImplementedError(f"{cls.__name__} builds no participant from a scene")

    def prepare(self, run_dir: Path) -> None:
        """Write the participant's inputs under ``run_dir``; nothing by default."""

    def start(self) -> None:
        """Launch the participant; nothing by default."""

    @abstractmethod
    def initial_states(self) -> ParticleStates:
        """The states the fluid imposes during step 1."""

    @abstractmethod
    def advance(
        self, step: int, time: float, dt: float, forces: HydroForces, next_time: float | None = None
    ) -> ParticleStates:
        """Advance to ``time`` = t(step) with ``forces`` held constant over ``dt``.

        Returns the states the fluid imposes during step ``step + 1``, which
        ends at ``next_time`` (None after the last step).
        """

    def request_checkpoint(self, step: int) -> None:
        """Step ``step`` will be checkpointed: keep what ``save_checkpoint`` needs; nothing by default."""

    def save_checkpoint(self, step: int, directory: Path) -> None:
        """Write the participant's state after ``advance(step)`` into ``directory``; nothing by
        default (prescribed motion: the states are a function of time)."""

    def resume_from(self, directory: Path, step: int, time: float) -> None:
        """Before ``start()``: continue from ``save_checkpoint``'s ``directory`` of ``step`` at
        ``time``; nothing by default."""

    def stop(self) -> None:
        """Stop the participant and release what it holds; nothing by default.

        Called in the coupler's clean-up, while Ctrl-C and SIGTERM wait for it
        (``workflow.processes.Supervision``): it must end within seconds
        whatever the participant does (``Program.stop`` has a grace, then SIGKILL).
        """

    @contextmanager
    def _timed(self) -> Iterator[None]:
        started = time.perf_counter()
        try:
            yield
        finally:
            self.wall_s += time.perf_counter() - started


class FluidParticipant(Protocol):
    """The fluid side: a solver that takes ``STATES(n)`` and answers ``FORCES(n)``.

    ``prepare(run_dir)`` writes and meshes the case; ``start(transport)``
    launches the solver and completes the ``HELLO`` handshake;
    ``exchange(step, time, states, final)`` sends the states of a step and
    returns its forces; ``finish(timeout)`` waits for the solver to end after
    the final step; ``stop()`` ends it whatever its state, within seconds (it
    runs while Ctrl-C waits for it); ``log_tail()`` is the end of its log (""
    before it started). ``exchange(..., write=True)`` makes it write that step
    (a checkpoint's, ``WRITE``); ``prepare_resume(run_dir, checkpoint)``
    replaces ``prepare`` for ``entrain run --resume`` (the case put back at the
    checkpoint's step, nothing meshed). A fluid may also offer ``time_figures(sim_time)``
    (``workflow.timesplit.figures_of``): its solves' and IBM seconds.
    """

    name: str

    def prepare(self, run_dir: Path) -> None: ...

    def start(self, transport: Transport) -> None: ...

    def exchange(
        self, step: int, time: float, states: ParticleStates, final: bool, write: bool = False
    ) -> HydroForces: ...

    def finish(self, timeout: float) -> None: ...

    def stop(self) -> None: ...

    def log_tail(self, lines: int = 20) -> str: ...


_EXIT_AFTER_CLOSE_S = 2.0
"""How long a program that broke the exchange is given to exit."""


def raise_if_exited(program: Program | None, error: Exception) -> None:
    """A broken exchange with a program that exited is that program's failure: say so.

    Unless the program is merely silent (``PeerTimeout``) or wrong (a
    malformed message, ``WireError``), it is given a moment to exit; a
    non-zero exit raises ``ProgramFailed`` (with its log tail) from ``error``.
    """
    if program is None:
        return
    if not isinstance(error, (PeerTimeout, WireError)):
        program.wait(_EXIT_AFTER_CLOSE_S)
    try:
        program.check()
    except ProgramFailed as failed:
        raise failed from error
