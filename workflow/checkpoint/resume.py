"""``entrain run --resume RUN_DIR``: which checkpoint, whether the scene still fits it, and the directory put back.

``prepare(run_dir, overrides, n_procs)`` only reads: it refuses
(``SceneError``, one line) a directory entrain did not make, one without a
checkpoint that verifies whole, a ``scene.yaml`` (with ``--set`` on top) that
differs from the checkpoint's in anything but ``run.end_time``, a completed
run whose end time is not extended, an end time not after the checkpoint's,
one that changes a fixed time step or the mesh (a prescribed path over a
longer time widens the uniform box), another ``--np``, a case without its
mesh, and a ``particles.h5`` whose rows up to the checkpoint cannot be read.

A checkpoint counts when ``store.verify`` matches every file with its
manifest and ``contents.check`` finds the files of its kind, each parsed and
in range; the newest that counts is taken, the newer ones are named in
``skipped``. ``particles.h5`` is rebuilt *aside* (``.particles.h5.resume``)
with the checkpoint's rows (those before its last open chunks from the file,
the rest from ``particles-tail.npz``), so a coupler killed in the middle of a
write resumes.

Nothing of the run is changed until ``Resume.commit()``, called once every
check has passed: the rebuilt ``particles.h5`` replaces the old, the newer
checkpoints that did not verify are set aside (``checkpoints/.skipped-step-<n>/``,
removed once the resumed run seals a checkpoint past them), the partial ones
removed. A refusal before it (``Resume.abandon()``) leaves the directory as it
was, byte for byte. The fluid's case, ``summary.json``, ``scene.yaml`` and the
``.vtp`` series are put back by the coupler when it starts
(``run_scene(resume=...)``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from workflow import rundir
from workflow.errors import SceneError
from workflow.exchange import ParticleStates
from workflow.outputs import ParticleHistory
from workflow.safe_read import UnreadableFile, read_json, shown

from . import contents, store
from . import state as coupler_state
from workflow.case import render_case
from workflow.scene.derived import derive
from workflow.scene import load_scene
import json

__all__ = ["Resume", "prepare", "check_run_dir", "usable", "first_difference", "REBUILT"]

REBUILT = ".particles.h5.resume"
"""particles.h5 rebuilt for a resume, beside the old one until ``Resume.commit()``."""
_SUMMARY_MAX_BYTES = 16 << 20


@dataclass(frozen=True)
class Resume:
    """The checkpoint a run resumes from; ``commit()`` puts the run directory back to it."""

    checkpoint: store.Checkpoint
    state: coupler_state.CouplerState
    next_states: ParticleStates
    skipped: tuple[str, ...]
    run_dir: Path | None = None
    rebuilt: Path | None = None
    """particles.h5 rebuilt aside (``REBUILT``), or None."""

    def commit(self) -> None:
        """Every check passed: the rebuilt particles.h5 in place, the newer checkpoints set aside."""
        if self.run_dir is None:
            return
        if self.rebuilt is not None:
            os.replace(self.rebuilt, self.run_dir / "particles.h5")
        store.set_aside_after(self.run_dir, self.checkpoint.step)

    def abandon(self) -> None:
        """A refusal after ``prepare``: what it wrote aside removed, nothing else touched."""
        if self.rebuilt is not None:
            self.rebuilt.unlink(missing_ok=True)


def first_difference(a: Any, b: Any, key: str = "") -> tuple[str, Any, Any] | None:
    """The first dotted key at which two plain structures differ, with both values."""
    if isinstance(a, dict) and isinstance(b, dict):
        for name in sorted(set(a) | set(b), key=str):
            found = first_difference(a.get(name), b.get(name), f"{key}.{name}" if key else str(name))
            if found:
                return found
        return None
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            found = first_difference(x, y, f"{key}.{i}")
            if found:
                return found
        return None
    return None if a == b else (key, a, b)


def _plain(scene: Any) -> dict:
    return scene.model_dump(mode="json")


def _check_same_case(scene: Any, derived: Any, saved_scene: Any, checkpoint: store.Checkpoint) -> None:
    """The longer run must mesh as the run did: a prescribed path over a longer time can widen the
    uniform box (and so the mesh), which the checkpoint's fields do not fit."""

    library = Path("/libentrainIBM.so")  # the same path for both: only the mesh and options compared
    now = render_case(scene, derived, library)
    then = render_case(saved_scene, derive(saved_scene), library)
    for name in ("system/blockMeshDict", "constant/fvOptions"):
        found = first_difference(_plain_case(now[name]), _plain_case(then[name]))
        if found is not None:
            raise SceneError(
                f"run.end_time: got {scene.run.end_time!r}, which changes the case ({name} "
                f"{found[0]}: {found[1]!r}, at the checkpoint {found[2]!r}); accepted: an end time "
                f"that keeps the run's mesh and uniform box (e.g. a sphere that YADE moves)"
            )


def _plain_case(entries: Any) -> Any:
    return json.loads(json.dumps(entries, default=lambda v: repr(v)))


def check_run_dir(run_dir: Path) -> None:
    """``run_dir`` is a run directory entrain made (before it is locked: a foreign one gets no lock file)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir() or run_dir.is_symlink() or rundir.read_marker(run_dir, "run") is None:
        raise SceneError(
            f"--resume: got {shown(run_dir)}; accepted: a run directory entrain made (it holds .entrain-run)"
        )


def usable(run_dir: Path, fluid: str = contents.OPENFOAM) -> tuple[contents.Verified | None, list[str]]:
    """The newest checkpoint of ``run_dir`` that verifies whole (manifest and contents), and the
    reasons of those after it that did not. Reads only."""
    skipped: list[str] = []
    for path in reversed(store.checkpoints(run_dir)):
        found = store.verify(path)
        if isinstance(found, store.Checkpoint):
            found = contents.check(found, fluid)
        if isinstance(found, contents.Verified):
            return found, skipped
        skipped.append(found)
    return None, skipped


def _completed_end(run_dir: Path) -> float | None:
    """The simulated time a completed run reached (its summary.json), None if it did not complete;
    a summary.json missing or unreadable is refused (how the run ended is not known: a completed
    run resumed as it was would lose its end). The coupler writes it before anything else."""
    path = run_dir / "summary.json"
    try:
        summary = read_json(path, "summary.json", _SUMMARY_MAX_BYTES, "the run's summary.json")
    except UnreadableFile as error:
        raise SceneError(
            f"--resume: got {shown(run_dir)}, whose summary.json cannot be read ({_after(error, path)}); "
            f"accepted: a run directory whose summary.json (the coupler writes it first) says how the run ended"
        ) from None
    if summary.get("status") != "completed":
        return None
    end = summary.get("sim_time")
    if type(end) not in (int, float) or not math.isfinite(end):
        raise SceneError(
            f"--resume: got {shown(run_dir)}, whose summary.json says completed with sim_time {end!r}; "
            f"accepted: a summary.json entrain wrote"
        )
    return float(end)


def _after(error: UnreadableFile, path: Path) -> str:
    text, prefix = str(error), f"summary.json: got {shown(path)}, "
    return (text[len(prefix):] if text.startswith(prefix) else text).split("; accepted:")[0]


def _check_case(run_dir: Path, n_procs: int) -> None:
    """The case a resume starts pimpleFoam in: its mesh, per rank when decomposed."""
    case = run_dir / "case"
    meshes = [case / "constant" / "polyMesh"] if n_procs == 1 else [
        case / f"processor{rank}" / "constant" / "polyMesh" for rank in range(n_procs)]
    for mesh in [case / "system", *meshes]:
        if not mesh.is_dir():
            raise SceneError(
                f"--resume: got {shown(run_dir)}, whose {mesh.relative_to(run_dir)} is missing; "
                f"accepted: a run directory with the case the run meshed"
            )


def prepare(
    run_dir: Path, overrides: list[str] | tuple[str, ...], n_procs: int, fluid: str = contents.OPENFOAM,
) -> tuple[Any, Any, Resume]:
    """The scene, its derived numbers and the ``Resume`` of ``run_dir``; SceneError if it cannot
    resume. Changes nothing in ``run_dir`` but ``REBUILT`` (``Resume.commit`` or ``abandon``)."""

    run_dir = Path(run_dir)
    given = shown(run_dir)
    check_run_dir(run_dir)
    verified, skipped = usable(run_dir, fluid)
    if verified is None:
        named = skipped[:3] + ([f"and {len(skipped) - 3} more"] if len(skipped) > 3 else [])
        why = f" ({'; '.join(named)})" if skipped else ""
        raise SceneError(
            f"--resume: got {given}, which holds no complete checkpoint{why}; accepted: a run directory "
            f"with one (run.checkpoint, or a run stopped by SIGINT/SIGTERM)"
        )
    checkpoint, state = verified.checkpoint, verified.state
    scene = load_scene(run_dir / "scene.yaml", list(overrides))
    now, then = _plain(scene), _plain(verified.scene)
    now["run"].pop("end_time"), then["run"].pop("end_time")
    found = first_difference(now, then)
    if found is not None:
        key, value, was = found
        raise SceneError(
            f"{key}: got {value!r}; accepted: {was!r}, the value of checkpoint {checkpoint.path.name} "
            f"(a resumed run may change run.end_time only)"
        )
    if not scene.run.end_time > checkpoint.time:
        raise SceneError(
            f"run.end_time: got {scene.run.end_time!r}; accepted: later than the checkpoint's time, "
            f"{checkpoint.time!r} s ({checkpoint.path.name})"
        )
    completed = _completed_end(run_dir)
    if completed is not None and not scene.run.end_time > completed + 0.5 * state.dt:
        raise SceneError(
            f"run.end_time: got {scene.run.end_time!r}, and the run completed at {completed!r} s; accepted: "
            f"a later end time (--set run.end_time=...) to continue it (nothing of it was changed)"
        )
    derived = derive(scene)
    _check_same_case(scene, derived, verified.scene, checkpoint)
    if not derived.adaptive and abs(derived.time_step - state.dt) > 1e-12 * state.dt:
        raise SceneError(
            f"run.end_time: got {scene.run.end_time!r}, which makes the time step {derived.time_step!r} s; "
            f"accepted: a whole number of the run's steps of {state.dt!r} s"
        )
    if n_procs != state.n_procs:
        raise SceneError(f"--np: got {n_procs}; accepted: {state.n_procs}, the ranks of the checkpointed run")
    if fluid == contents.OPENFOAM:
        _check_case(run_dir, n_procs)
    rebuilt = run_dir / REBUILT
    try:
        ParticleHistory.rebuild(run_dir / "particles.h5", verified.tail, scene, derived.particles, into=rebuilt)
    except ValueError as error:
        raise SceneError(
            f"--resume: got {given}, whose {error}; accepted: a run directory whose particles.h5 "
            f"holds the rows of {checkpoint.path.name} unharmed"
        ) from None
    resume = Resume(checkpoint, state, verified.next_states, tuple(skipped), run_dir, rebuilt)
    return scene, derived, resume
