"""Building a checkpoint while the run goes on: started at the end of step n, sealed after FORCES(n + 1).

``start`` (at the end of step n, after its output) builds ``.partial-<n>/``
with what the coupler and the particle participant hold at t(n): the
coupler's counters and next states (``state.py``), the scene, the rows of
``particles.h5`` a kill mid-write could damage (``particles-tail.npz``,
``ParticleHistory.save_tail``), and the particle participant's own state
(``dem/``; YADE's saved scene). ``complete``
(once ``FORCES(n + 1)`` is back, so the fluid has written step n) copies the
fluid's time directories of step n (with the IBM library's
``uniform/entrainIBM.state``), seals the checkpoint and keeps the newest
``keep`` (``store.py``).
"""

from __future__ import annotations

import logging
import shutil
import time
from pathlib import Path

from workflow.errors import CouplingError
from workflow.exchange import ParticleStates
from workflow.outputs import HISTORY_TAIL

from .state import CouplerState, save as save_state
from .store import CHECKPOINTS, Checkpoint, begin, rotate, seal
from .foam_times import copy_step

__all__ = ["CheckpointWriter", "DEM"]

log = logging.getLogger(__name__)

DEM = "dem"
"""The checkpoint's folder for the particle participant's own state."""


class CheckpointWriter:
    """``CheckpointWriter(run_dir, keep, scene, fluid, particles)``: one pending checkpoint at a time."""

    def __init__(self, run_dir: Path, keep: int, scene: object, fluid: object, particles: object) -> None:
        self.run_dir, self.keep, self.scene = Path(run_dir), int(keep), scene
        self.fluid, self.particles = fluid, particles
        self._pending: tuple[int, float, float, Path] | None = None
        self._seconds = 0.0
        self.last: Checkpoint | None = None
        self.errors: list[str] = []
        """Checkpoints that could not be made (disk full, a missing write): the run goes on."""

    @property
    def pending(self) -> int | None:
        """The step of the checkpoint being built, or None."""
        return None if self._pending is None else self._pending[0]

    def start(
        self, state: CouplerState, next_states: ParticleStates, history: object | None = None,
    ) -> None:
        """Build ``.partial-<n>/`` at the end of step n; ``history``: the run's ``ParticleHistory``."""
        started = time.perf_counter()
        partial = self.run_dir / CHECKPOINTS / f".partial-{state.step}"
        try:
            partial = begin(self.run_dir, state.step)
            save_state(partial, state, next_states)
            (partial / "scene.yaml").write_text(self.scene.to_yaml(), encoding="utf-8")
            if history is not None:
                history.save_tail(partial / HISTORY_TAIL)
            (partial / DEM).mkdir()
            save = getattr(self.particles, "save_checkpoint", None)
            if save is not None:
                save(state.step, partial / DEM)
        except (OSError, CouplingError) as error:
            self._failed(state.step, partial, error)
            return
        self._pending = (state.step, state.time, state.dt, partial)
        self._seconds = time.perf_counter() - started

    def complete(self) -> Checkpoint | None:
        """Seal the pending checkpoint (the fluid has written its step); None if there is none."""
        if self._pending is None:
            return None
        started = time.perf_counter()
        step, time_s, dt, partial = self._pending
        self._pending = None
        try:
            case_dir = getattr(self.fluid, "case_dir", None)
            if case_dir is not None and Path(case_dir).is_dir():
                copy_step(Path(case_dir), step, partial)
            sealed = seal(partial, step, time_s, dt)
            rotate(self.run_dir, self.keep)
        except (OSError, ValueError) as error:
            self._failed(step, partial, error)
            return None
        self.last = sealed
        seconds = self._seconds + time.perf_counter() - started
        log.info("checkpoint %s (step %d, t = %r s) in %.3f s", sealed.path.name, step, time_s, seconds)
        return sealed

    def _failed(self, step: int, partial: Path, error: Exception) -> None:
        """A checkpoint that cannot be made is reported, its partial directory removed; the run goes on."""
        reason = f"step {step}: {type(error).__name__}: {error}"
        self.errors.append(reason)
        log.error("checkpoint of %s; the run goes on without it", reason)
        try:
            shutil.rmtree(partial)
        except OSError:
            pass
