"""A staged run: ``run.precursor`` first, in ``RUN/precursor/``, then the scene itself in ``RUN``.

    precursor  the precursor stage's scene (``workflow.scene.precursor_stage.precursor_scene``) run as a
               complete run in RUN/precursor/ (its own scene.yaml, summary.json, logs, case,
               checkpoints); RUN/summary.json says ``stage: precursor`` and its status meanwhile
    main       the scene run in RUN as any run, its initial field mapped from RUN/precursor's last
               written time (``adapters/openfoam.py``: reconstructPar first if the precursor ran on
               several ranks, then mapFieldsPar); RUN/summary.json is the main stage's, with
               ``stages.precursor`` (the precursor's status, steps, wall and CPU time)

RUN/scene.yaml is the scene as given (with its ``run.precursor``), so ``entrain stats RUN`` and
``entrain report RUN`` read the main stage as any run. A precursor that does not complete stops
the run there: RUN/summary.json takes its status and says so, and ``entrain run --resume RUN``
(:func:`prepare_resume`) continues whichever stage is unfinished: the precursor from its newest
checkpoint (or from its start if it has none), then the main stage; or the main stage from its
own newest checkpoint, or from its start if it has none yet (its leftovers removed first).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import TYPE_CHECKING

from . import processes, rundir
from .checkpoint import resume as resuming
from .checkpoint import store
from .errors import SceneError
from .outputs import write_summary
from .safe_read import shown
from .run_layout import read_summary
from .safe_read import UnreadableFile
from .scene import load_scene
from .scene.precursor import PRECURSOR_DIR
from .scene.precursor_stage import precursor_scene

if TYPE_CHECKING:
    from .checkpoint.resume import Resume
    from .scene import Derived, Scene

__all__ = ["StagedResume", "is_staged", "prepare_resume", "run_stages", "precursor_record", "precursor_scene",
           "PRECURSOR_DIR"]

_KEPT = ("scene.yaml", PRECURSOR_DIR)
"""What a main stage started afresh in an existing RUN keeps (the rest is its own leftovers)."""


def is_staged(run_dir: Path) -> bool:
    """Whether RUN/scene.yaml has a ``run.precursor``; False if it cannot be loaded (the plain
    resume then refuses the directory in its own words)."""
    try:
        return load_scene(Path(run_dir) / "scene.yaml").run.precursor is not None
    except SceneError:
        return False


def _summary(run_dir: Path) -> dict | None:
    """A run directory's summary.json, None if it has none that reads."""
    try:
        return read_summary(Path(run_dir) / "summary.json")
    except (UnreadableFile, OSError):
        return None


def precursor_record(precursor_dir: Path) -> dict:
    """``stages.precursor`` of RUN/summary.json: the precursor's status and cost (of its last launch)."""
    found = _summary(precursor_dir) or {}
    return {
        "dir": PRECURSOR_DIR,
        "status": found.get("status", "not started"),
        "reason": found.get("reason"),
        "steps": found.get("steps", 0),
        "sim_time": found.get("sim_time", 0.0),
        "cells": found.get("cells"),
        "n_procs": found.get("n_procs"),
        "wall_s": (found.get("wall_s") or {}).get("total", 0.0),
        "cpu_s": found.get("cpu_s", 0.0),
        **({"resumed_from": found["resumed_from"]} if "resumed_from" in found else {}),
    }


@dataclasses.dataclass
class StagedResume:
    """What ``entrain run --resume RUN`` continues in a staged run; nothing changes before ``commit()``.

    ``precursor``: the precursor's checkpoint, or None; ``precursor_done``: it completed;
    ``main``: the main stage's checkpoint, or None (from its start, after the precursor).
    """

    run_dir: Path
    precursor: Resume | None
    precursor_done: bool
    main: Resume | None

    @property
    def skipped(self) -> tuple[str, ...]:
        return tuple(s for r in (self.precursor, self.main) if r is not None for s in r.skipped)

    def describe(self) -> str:
        """The line ``entrain run --resume`` prints."""
        if not self.precursor_done:
            start = (f"from {self.precursor.checkpoint.path.name} (t = {self.precursor.checkpoint.time!r} s)"
                     if self.precursor is not None else "from its start (it has no checkpoint)")
            return f"the precursor stage {start}, then the main stage"
        if self.main is not None:
            return f"the main stage from {self.main.checkpoint.path.name} (t = {self.main.checkpoint.time!r} s)"
        return "the main stage from its start (the precursor completed; the main stage has no checkpoint)"

    def commit(self) -> None:
        """Every check passed: the chosen checkpoints put in place, a stage started afresh emptied."""
        precursor_dir = self.run_dir / PRECURSOR_DIR
        if not self.precursor_done:
            if self.precursor is not None:
                self.precursor.commit()
            else:
                rundir.create(precursor_dir, "run", overwrite=True, key="--resume")
        if self.main is not None:
            self.main.commit()
        elif self.precursor_done:  # the main stage from its start: its leftovers go
            rundir.create(self.run_dir, "run", overwrite=True, key="--resume", keep=_KEPT)

    def abandon(self) -> None:
        for found in (self.precursor, self.main):
            if found is not None:
                found.abandon()


def _check_same(scene: Scene, saved: Scene, run_dir: Path) -> None:
    """``--set`` on a staged resume: only run.end_time (the main stage's) may change."""
    now, then = scene.model_dump(mode="json"), saved.model_dump(mode="json")
    now["run"].pop("end_time"), then["run"].pop("end_time")
    found = resuming.first_difference(now, then)
    if found is not None:
        key, value, was = found
        raise SceneError(f"{key}: got {value!r}; accepted: {was!r}, the value of {shown(run_dir / 'scene.yaml')} "
                         f"(a resumed run may change run.end_time only)")


def prepare_resume(run_dir: Path, overrides: list[str] | tuple[str, ...], n_procs: int
                   ) -> tuple[Scene, Derived, StagedResume]:
    """The scene, its derived numbers and the ``StagedResume`` of a staged RUN; SceneError (one line)
    if it cannot continue. Reads only (the checkpoints' ``prepare``)."""
    run_dir = Path(run_dir)
    resuming.check_run_dir(run_dir)
    scene = load_scene(run_dir / "scene.yaml", list(overrides))
    _check_same(scene, load_scene(run_dir / "scene.yaml"), run_dir)
    precursor_dir = run_dir / PRECURSOR_DIR
    wanted = precursor_scene(scene)
    status = (_summary(precursor_dir) or {}).get("status")
    precursor_done = status == "completed"
    precursor = main = None
    if os.path.lexists(precursor_dir / "scene.yaml"):
        saved = load_scene(precursor_dir / "scene.yaml")
        found = resuming.first_difference(wanted.model_dump(mode="json"), saved.model_dump(mode="json"))
        if found is not None:
            raise SceneError(
                f"run.precursor: got a precursor stage whose {found[0]} is {found[1]!r}; accepted: "
                f"{found[2]!r}, the value of {shown(precursor_dir / 'scene.yaml')} (the precursor it ran)")
    elif precursor_done:
        precursor_done = False
    try:
        if not precursor_done:
            if os.path.lexists(precursor_dir) and store.checkpoints(precursor_dir):
                _, _, precursor = resuming.prepare(precursor_dir, [], n_procs)
            elif os.path.lexists(precursor_dir):
                rundir.check(precursor_dir, "run", overwrite=True, key="--resume")  # ours to empty
        elif store.checkpoints(run_dir):
            _, _, main = resuming.prepare(run_dir, overrides, n_procs)
        elif ((_summary(run_dir) or {}).get("status") == "completed"
              and (_summary(run_dir) or {}).get("stage") == "main"):
            raise SceneError(
                f"--resume: got {shown(run_dir)}, whose stages both completed and whose main stage "
                f"has no checkpoint; accepted: a staged run with a stage to continue (a completed main "
                f"stage continues from a checkpoint, with a later run.end_time)")
    except BaseException:
        if precursor is not None:
            precursor.abandon()
        raise
    return scene, scene.derived, StagedResume(run_dir, precursor, precursor_done, main)


def _stopped_summary(scene: Scene, run_dir: Path, status: str, reason: str) -> dict:
    return {
        "status": status, "reason": reason, "scene": scene.name, "run_dir": str(run_dir),
        "stage": "precursor", "steps": 0, "sim_time": 0.0,
        "stages": {"precursor": precursor_record(run_dir / PRECURSOR_DIR)},
    }


def _precursor_reason(record: dict, run_dir: Path) -> str:
    why = (record.get("reason") or "").split("; resumable from")[0]
    return (f"precursor stage {record['status']}: {why} (see {run_dir / PRECURSOR_DIR / 'summary.json'}); "
            f"entrain run --resume {run_dir} continues it")


def run_stages(scene: Scene, run_dir: Path, n_procs: int = 1, resume: StagedResume | Resume | None = None,
               progress: bool = True) -> dict:
    """Run ``scene`` in ``run_dir``: as one run without ``run.precursor``, else its precursor stage,
    then the main stage (module docstring). Returns the summary of RUN (the main stage's, or the
    precursor's outcome when it did not complete)."""
    from .coupler import run_scene  # deferred: the coupler imports its participants, only for a run

    if scene.run.precursor is None:
        return run_scene(scene, run_dir, n_procs=n_procs, resume=resume, progress=progress)
    run_dir = Path(run_dir).resolve()
    staged = resume if isinstance(resume, StagedResume) else StagedResume(run_dir, None, False, None)
    precursor_dir = run_dir / PRECURSOR_DIR
    with processes.supervised() as supervision:  # a signal between the stages is one too
        try:
            if not staged.precursor_done:
                if resume is None:
                    rundir.create(precursor_dir, "run")
                pre = precursor_scene(scene)
                write_summary(run_dir / "summary.json",
                              _stopped_summary(scene, run_dir, "running", "the precursor stage is running"))
                done = run_scene(pre, precursor_dir, n_procs=n_procs, resume=staged.precursor,
                                 progress=progress, derived=pre.derived)
                if done["status"] != "completed":
                    record = precursor_record(precursor_dir)
                    summary = _stopped_summary(scene, run_dir, done["status"], _precursor_reason(record, run_dir))
                    write_summary(run_dir / "summary.json", summary)
                    return summary
        except BaseException as error:
            supervision.deferring = True
            record = precursor_record(precursor_dir)
            status = "interrupted" if isinstance(error, KeyboardInterrupt) else "failed"
            if record["status"] == "running" or record["status"] == "not started":
                record["status"], record["reason"] = status, str(error) or type(error).__name__
            write_summary(run_dir / "summary.json",
                          _stopped_summary(scene, run_dir, status, _precursor_reason(record, run_dir)))
            raise
    return run_scene(scene, run_dir, n_procs=n_procs, resume=staged.main, progress=progress,
                     derived=scene.derived, stages={"precursor": precursor_record(precursor_dir)})
