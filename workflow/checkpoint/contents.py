"""What a checkpoint holds, judged whole before a resume uses it: the files of its kind, each parsed.

``store.verify`` has matched every file with the manifest (sizes, SHA-256, no
file missing or unlisted). ``check`` then judges what they hold, so that a
checkpoint whose manifest was written over damaged files (or by hand) is
refused as well, before anything is launched:

- ``scene.yaml`` loads (the checkpoint's own scene: the spheres, the DEM);
- ``coupler.json`` has every counter of its type and range, of the manifest's
  step, time and dt, and names the participants a resume launches
  (``state.state_from``); ``states.npz`` holds the scene's spheres, finite
  (``state.states_from``);
- ``particles-tail.npz`` holds the rows of ``particles.h5``'s open chunks,
  as many as ``coupler.json`` says, of the scene's spheres
  (``outputs.load_tail``);
- the fluid (pimpleFoam): ``fluid/<time>/`` (or ``fluid/processor<k>/<time>/``
  for each of the ``n_procs`` ranks), one time directory each, the same,
  whose ``uniform/time`` is of the step and time, whose
  ``uniform/entrainIBM.state`` parses (``foam_times.read_ibm_state``: the step,
  the clock, every sphere's id) and whose ``U``, ``p`` and ``phi`` are
  OpenFOAM files of those names; another fluid (a test's): its time
  directory's ``uniform/time``;
- the DEM: with YADE, ``dem/yade-scene.yade``, a boost archive; nothing else
  in ``dem/``; and no file outside those places.

``check`` returns ``Verified`` or the reason (one line) the checkpoint does
not count, as ``store.verify`` does: ``resume`` falls back to the one before.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from workflow.errors import SceneError
from workflow.exchange import ParticleStates
from workflow.outputs import HISTORY_TAIL, load_tail
from workflow.safe_read import open_regular

from . import foam_times, store
from . import state as coupler_state
from workflow.scene import load_scene
from workflow.scene.backends import BACKENDS
from workflow.scene.derived import derive

__all__ = ["Verified", "check", "OPENFOAM", "YADE_SCENE", "FOAM_FIELDS"]

OPENFOAM = "pimpleFoam"
"""The fluid participant ``entrain run --resume`` launches (adapters/openfoam.py)."""
YADE_SCENE = BACKENDS["yade"].checkpoint_files[0]
"""YADE's scene saved at the checkpoint (adapters/yade.py ``SAVED_NAME``)."""
FOAM_FIELDS = ("U", "p", "phi")
"""The fields every time directory of pimpleFoam holds (the others depend on the scene)."""
_TOP = {*store.CORE_FILES, "manifest.json"}
_BOOST_ARCHIVE = b"serialization::archive"


@dataclass(frozen=True)
class Verified:
    """A checkpoint judged whole: its store entry, counters, next states, scene and tail rows."""

    checkpoint: store.Checkpoint
    state: coupler_state.CouplerState
    next_states: ParticleStates
    scene: Any
    derived: Any
    tail: dict[str, np.ndarray]


def check(checkpoint: store.Checkpoint, fluid: str = OPENFOAM) -> Verified | str:
    """``checkpoint`` judged whole (the module's list), or why it does not count (one line)."""

    path, name = checkpoint.path, checkpoint.path.name
    files = {entry["path"] for entry in checkpoint.manifest["files"]}
    try:
        scene = load_scene(path / "scene.yaml", [])
        derived = derive(scene)
    except SceneError as error:
        return f"{name}: scene.yaml does not load ({error})"
    count = int(derived.particles.count)
    try:
        state, next_states = coupler_state.load(path, count)
        _same_clock(state, checkpoint)
        _participants(state, fluid, scene.dem.backend)
        _same_spheres(next_states, derived.particles, path / coupler_state.STATES_FILE)
        tail = load_tail(path / HISTORY_TAIL, state.rows, count, state.step, state.time)
        time_name = _layout(files, state, scene.dem.backend, fluid)
        _fluid(path, time_name, state, derived, fluid)
        _dem(path, scene.dem.backend)
    except SceneError as error:
        return f"{name}: {error}"
    return Verified(checkpoint, state, next_states, scene, derived, tail)


def _same_clock(state: coupler_state.CouplerState, checkpoint: store.Checkpoint) -> None:
    for key, value, expected in (("step", state.step, checkpoint.step), ("time", state.time, checkpoint.time),
                                 ("dt", state.dt, checkpoint.dt)):
        if value != expected:
            raise SceneError(f"coupler.json {key}: got {value!r}; accepted: {expected!r}, the manifest's")


def _participants(state: coupler_state.CouplerState, fluid: str, backend: str) -> None:
    for key, value, expected in (("fluid", state.fluid, fluid), ("particle_participant",
                                                                  state.particle_participant, backend)):
        if value != expected:
            raise SceneError(f"coupler.json {key}: got {value!r}; accepted: {expected!r} (what a resume launches)")


def _same_spheres(states: ParticleStates, particles: Any, path: Path) -> None:
    if not np.array_equal(states.id, np.asarray(particles.id)):
        raise SceneError(f"{path.name} id: got ids other than the scene's; accepted: the ids of scene.yaml's spheres")
    if not np.allclose(states.radius, np.asarray(particles.radius), rtol=1e-12, atol=0):
        raise SceneError(f"{path.name} radius: got radii other than the scene's; accepted: scene.yaml's")


def _roots(state: coupler_state.CouplerState) -> list[str]:
    """The fluid's folders in the checkpoint, as under case/: one per rank."""
    if state.n_procs == 1:
        return [foam_times.FLUID]
    return [f"{foam_times.FLUID}/processor{rank}" for rank in range(state.n_procs)]


def _layout(files: set[str], state: coupler_state.CouplerState, backend: str, fluid: str) -> str:
    """The files a checkpoint of this kind must hold, and none elsewhere; the name of its time
    directory (the same for every rank)."""
    roots = _roots(state)
    times: dict[str, set[str]] = {root: set() for root in roots}
    for name in sorted(files):
        parts = PurePosixPath(name).parts
        if name in _TOP:
            continue
        if parts[0] == "dem":
            if name not in BACKENDS[backend].checkpoint_files:
                raise SceneError(f"{name} is not a file of a {backend} checkpoint")
            continue
        root = "/".join(parts[:2]) if state.n_procs > 1 else parts[0]
        inside = parts[2:] if state.n_procs > 1 else parts[1:]
        if root not in times or len(inside) < 2:
            raise SceneError(f"{name} is not a file of a checkpoint of {state.n_procs} rank(s)")
        times[root].add(inside[0])
    needed = ["uniform/time"]
    if fluid == OPENFOAM:
        needed += ["uniform/entrainIBM.state", *FOAM_FIELDS]
    names = set()
    for root in roots:
        if len(times[root]) != 1:
            raise SceneError(f"{root}/ holds {len(times[root])} time directories; accepted: the one of step {state.step}")
        names |= times[root]
        (time_name,) = times[root]
        for needed_name in needed:
            if f"{root}/{time_name}/{needed_name}" not in files:
                raise SceneError(f"{root}/{time_name}/{needed_name} is missing (a time directory of {fluid} has one)")
    if len(names) != 1:
        raise SceneError(f"the ranks' time directories differ ({', '.join(sorted(names))})")
    if not foam_times.is_time_name(next(iter(names))):
        raise SceneError(f"{roots[0]}/{next(iter(names))} is not a time directory's name")
    for name in BACKENDS[backend].checkpoint_files:
        if name not in files:
            raise SceneError(f"{name} is missing (a checkpoint of a {BACKENDS[backend].label} run has it)")
    return names.pop()


def _fluid(path: Path, time_name: str, state: coupler_state.CouplerState, derived: Any, fluid: str) -> None:
    """Each rank's uniform/time of the step and time; pimpleFoam's: the IBM state and the fields."""
    for root in _roots(state):
        time_dir = path / root / time_name
        relative = time_dir.relative_to(path).as_posix()
        entries = foam_times.read_time_dict(time_dir, relative)
        if entries.get("index") != str(state.step):
            raise SceneError(f"{relative}/uniform/time index: got {entries.get('index')!r}; accepted: {state.step}")
        if not _close(entries.get("value"), state.time):
            raise SceneError(f"{relative}/uniform/time value: got {entries.get('value')!r}; accepted: {state.time!r}")
        if fluid == OPENFOAM:
            foam_times.read_ibm_state(time_dir / "uniform" / "entrainIBM.state", f"{relative}/uniform/entrainIBM.state",
                                      state.step, state.time, np.asarray(derived.particles.id))
            for field in FOAM_FIELDS:
                foam_times.check_foam_header(time_dir / field, f"{relative}/{field}", field)


def _close(text: str | None, expected: float) -> bool:
    try:
        value = float(text) if text is not None else float("nan")
    except ValueError:
        return False
    return abs(value - expected) <= 1e-9 * max(abs(expected), 1e-300) + 1e-300


def _dem(path: Path, backend: str) -> None:
    if backend != "yade":
        return
    with open_regular(path / YADE_SCENE, YADE_SCENE, 1 << 62, "YADE's saved scene") as handle:
        head = handle.read(64)  # the file's size was judged by store.verify
    if _BOOST_ARCHIVE not in head:
        raise SceneError(f"{YADE_SCENE}: got a file that is not a boost archive; accepted: YADE's O.save")
