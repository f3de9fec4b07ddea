"""``entrain run --resume RUN_DIR``: which checkpoint, whether the scene still fits it, and the directory put back.

``prepare(run_dir, overrides, n_procs)`` refuses (``SceneError``, one line)
a directory entrain did not make, one without a checkpoint that verifies, a
``scene.yaml`` (with ``--set`` on top) that differs from the checkpoint's in
anything but ``run.end_time``, an end time not after the checkpoint's, one
that changes a fixed time step or the mesh (a prescribed path over a longer
time widens the uniform box), and another ``--np``. It picks the newest
checkpoint whose manifest verifies; the newer ones that do not (partial,
truncated, altered) are named in ``skipped`` and removed, as are the
partial ones. ``particles.h5`` is rebuilt with the checkpoint's rows (those
before its last open chunks from the file, the rest from the checkpoint's
``particles-tail.npz``), so a coupler killed in the middle of a write
resumes; a file whose earlier rows cannot be read is refused. The fluid's
case and the ``.vtp`` series are put back by the coupler when it starts
(``run_scene(resume=...)``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from workflow import rundir
from workflow.errors import SceneError
from workflow.exchange import ParticleStates
from workflow.outputs import HISTORY_TAIL, ParticleHistory
from workflow.prelaunch import show_path

from . import state as coupler_state
from . import store

__all__ = ["Resume", "prepare", "first_difference"]


@dataclass(frozen=True)
class Resume:
    checkpoint: store.Checkpoint
    state: coupler_state.CouplerState
    next_states: ParticleStates
    skipped: tuple[str, ...]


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
    from workflow.case import render_case
    from workflow.scene.derived import derive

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
    import json

    return json.loads(json.dumps(entries, default=lambda v: repr(v)))


def prepare(run_dir: Path, overrides: list[str] | tuple[str, ...], n_procs: int) -> tuple[Any, Any, Resume]:
    """The scene, its derived numbers and the ``Resume`` of ``run_dir``; SceneError if it cannot resume."""
    from workflow.scene import load_scene
    from workflow.scene.derived import derive

    run_dir = Path(run_dir)
    shown = show_path(run_dir)
    if not run_dir.is_dir() or rundir.read_marker(run_dir, "run") is None:
        raise SceneError(f"--resume: got {shown}; accepted: a run directory entrain made (it holds .entrain-run)")
    checkpoint, skipped = store.latest(run_dir)
    if checkpoint is None:
        why = f" ({'; '.join(skipped)})" if skipped else ""
        raise SceneError(
            f"--resume: got {shown}, which holds no complete checkpoint{why}; accepted: a run directory "
            f"with one (run.checkpoint, or a run stopped by SIGINT/SIGTERM)"
        )
    scene = load_scene(run_dir / "scene.yaml", list(overrides))
    saved_scene = load_scene(checkpoint.path / "scene.yaml", [])
    now, then = _plain(scene), _plain(saved_scene)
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
    derived = derive(scene)
    _check_same_case(scene, derived, saved_scene, checkpoint)
    try:
        state, next_states = coupler_state.load(checkpoint.path)
    except (OSError, ValueError, TypeError, KeyError) as error:
        raise SceneError(
            f"--resume: got {shown}, whose {checkpoint.path.name}/{coupler_state.COUPLER_FILE} this entrain "
            f"cannot read ({type(error).__name__}: {error}); accepted: a checkpoint of this version"
        ) from None
    if not getattr(derived, "adaptive", False) and abs(derived.time_step - state.dt) > 1e-12 * state.dt:
        raise SceneError(
            f"run.end_time: got {scene.run.end_time!r}, which makes the time step {derived.time_step!r} s; "
            f"accepted: a whole number of the run's steps of {state.dt!r} s"
        )
    if n_procs != state.n_procs:
        raise SceneError(f"--np: got {n_procs}; accepted: {state.n_procs}, the ranks of the checkpointed run")
    store.discard_after(run_dir, checkpoint.step)
    if (checkpoint.path / HISTORY_TAIL).is_file():  # checkpoints before it: the file is cut back as it is
        try:
            ParticleHistory.rebuild(run_dir / "particles.h5", checkpoint.path / HISTORY_TAIL, scene, derived.particles)
        except ValueError as error:
            raise SceneError(
                f"--resume: got {shown}, whose {error}; accepted: a run directory whose particles.h5 "
                f"holds the rows of {checkpoint.path.name} unharmed"
            ) from None
    return scene, derived, Resume(checkpoint, state, next_states, tuple(skipped))
