"""What every participant exchanges with the coupler, and the interface it offers.

``ParticleStates`` travels coupler → fluid in ``STATES(n)``; ``HydroForces``
comes back in ``FORCES(n)`` (``docs/wire-format.md``). Both hold one row per
particle, in the same order, as plain numpy arrays in SI units.

A particle participant (prescribed motion, YADE; LIGGGHTS later) is a
``ParticleParticipant``; the fluid (``adapters.openfoam.OpenFOAMFluid``) is a
``FluidParticipant``. The coupler only talks to these two interfaces.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from workflow.transport import Transport

__all__ = [
    "raise_if_exited",
    "FLAG_FIXED",
    "ParticleStates",
    "HydroForces",
    "ParticleParticipant",
    "FluidParticipant",
]

FLAG_FIXED = 1
"""Bit 0 of ``ParticleStates.flags``: the particle never moves."""


def _column(values: object, dtype: type, name: str, count: int | None) -> np.ndarray:
    array = np.ascontiguousarray(values, dtype=dtype)
    if array.ndim != 1 or (count is not None and array.shape[0] != count):
        raise ValueError(f"{name}: expected shape ({count},), got {array.shape}")
    return array


def _vectors(values: object, name: str, count: int) -> np.ndarray:
    array = np.ascontiguousarray(values, dtype=np.float64)
    if array.shape != (count, 3):
        raise ValueError(f"{name}: expected shape ({count}, 3), got {array.shape}")
    return array


@dataclass
class ParticleStates:
    """Kinematic state of every particle at one instant (SI units).

    ``id`` int64 (n,); ``flags`` uint32 (n,), bit 0 ``FLAG_FIXED``;
    ``radius`` m (n,); ``position`` m, ``velocity`` m/s,
    ``angular_velocity`` rad/s, each (n, 3).
    """

    id: np.ndarray
    flags: np.ndarray
    radius: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray

    def __post_init__(self) -> None:
        self.id = _column(self.id, np.int64, "id", None)
        count = self.id.shape[0]
        self.flags = _column(self.flags, np.uint32, "flags", count)
        self.radius = _column(self.radius, np.float64, "radius", count)
        self.position = _vectors(self.position, "position", count)
        self.velocity = _vectors(self.velocity, "velocity", count)
        self.angular_velocity = _vectors(self.angular_velocity, "angular_velocity", count)

    def __len__(self) -> int:
        return self.id.shape[0]

    @property
    def fixed(self) -> np.ndarray:
        """Boolean (n,): the particles flagged ``FLAG_FIXED``."""
        return (self.flags & FLAG_FIXED) != 0


@dataclass
class HydroForces:
    """Hydrodynamic load on every particle over one fluid step (SI units).

    ``id`` int64 (n,); ``force`` N and ``torque`` N m about the particle
    centre, each (n, 3), fluid density included, no gravity or buoyancy;
    ``slip_rms`` m/s (n,): RMS of the velocity the forcing failed to impose.
    ``courant``: the fluid's largest cell Courant number of the step (from
    the ``FORCES`` header; 0 when not known), which the adaptive step follows.
    """

    id: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    slip_rms: np.ndarray
    courant: float = 0.0

    def __post_init__(self) -> None:
        self.id = _column(self.id, np.int64, "id", None)
        count = self.id.shape[0]
        self.force = _vectors(self.force, "force", count)
        self.torque = _vectors(self.torque, "torque", count)
        self.slip_rms = _column(self.slip_rms, np.float64, "slip_rms", count)
        self.courant = float(self.courant)

    def __len__(self) -> int:
        return self.id.shape[0]

    @classmethod
    def zeros(cls, ids: np.ndarray) -> HydroForces:
        """No load on the particles ``ids``."""
        count = len(ids)
        return cls(ids, np.zeros((count, 3)), np.zeros((count, 3)), np.zeros(count))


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
    before it started). A fluid may also offer ``time_figures(sim_time)``
    (``workflow.timesplit.figures_of``): its solves' and IBM seconds.
    """

    name: str

    def prepare(self, run_dir: Path) -> None: ...

    def start(self, transport: Transport) -> None: ...

    def exchange(
        self, step: int, time: float, states: ParticleStates, final: bool
    ) -> HydroForces: ...

    def finish(self, timeout: float) -> None: ...

    def stop(self) -> None: ...

    def log_tail(self, lines: int = 20) -> str: ...


_EXIT_AFTER_CLOSE_S = 2.0
"""How long a program that broke the exchange is given to exit."""


def raise_if_exited(program: object, error: Exception) -> None:
    """A broken exchange with a program that exited is that program's failure: say so.

    Unless the program is merely silent (``PeerTimeout``) or wrong (a
    malformed message, ``WireError``), it is given a moment to exit; a
    non-zero exit raises ``ProgramFailed`` (with its log tail) from ``error``.
    ``program`` is a ``workflow.processes.Program`` or None.
    """
    from workflow.errors import PeerTimeout, ProgramFailed
    from workflow.wire import WireError

    if program is None:
        return
    if not isinstance(error, (PeerTimeout, WireError)):
        program.wait(_EXIT_AFTER_CLOSE_S)
    try:
        program.check()
    except ProgramFailed as failed:
        raise failed from error
