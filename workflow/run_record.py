"""A run directory read: ``docs/outputs.md`` as code.

``RunRecord.open(path)`` checks that ``path`` is a run (``scene.yaml`` and
``summary.json``, what ``entrain run`` writes; ``require`` adds more, e.g.
``case``), refusing anything else with one line that names what is missing
(a ``SceneError``: exit 2 at the command line). Everything else is read
lazily, once, when first asked for:

- ``scene``: ``scene.yaml`` loaded, with its derived numbers (``scene.derived``);
- ``summary``: ``summary.json`` ({} before the run wrote it), ``status``, ``phases``,
  ``phase(name)`` (a statistics window of ``summary.json``'s phases); ``open`` reads it strictly
  (``workflow.run_layout.read_summary``: a regular JSON object of the documented layout), the
  lenient ``RunRecord(path).summary`` of a run still writing gives {} for one it cannot read;
- ``particles``: the written rows of ``particles.h5`` as arrays (:func:`read_particles`:
  the History the metrics use); ``has_particles``;
- ``case_dir``, ``written_times`` (the case's written times holding ``U``),
  ``cell_geometry()`` (the cell centres and volumes, from OpenFOAM once),
  ``fields()`` (:class:`workflow.statistics.CaseFields`), ``viscosity``, ``lowest_point(axis)``;
- ``checkpoints`` (the ``checkpoints/step-*`` directories), ``latest_checkpoint()``;
- ``logs`` (program name -> log file), ``stats_dir``, ``name``.

``check_consistent()`` refuses a ``scene.yaml`` that is not the run's: the
scene's name, cells and spheres against ``summary.json``'s, its text against
``particles.h5``'s ``scene`` attribute, the mesh's cells against the scene's.

Every file is read through ``workflow.safe_read`` (judged on its open
descriptor, bounded, its layout checked before an array is made from it): a
FIFO, a link to ``/dev/zero``, a truncated or foreign file is one line naming it.

A run written by a coupler that is still going (or was killed) is readable:
``summary`` is what was last written, ``particles`` its written rows.
The markers of ``workflow/rundir.py`` are another matter (who may empty a
directory) and are not read here.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import safe_read
from .errors import SceneError
from .run_layout import read_summary
from .prelaunch import machine_memory_bytes
from .scene import load_scene
from .checkpoint import store
from .case_fields import CaseFields, case_viscosity, cell_geometry, incomplete_times, lowest_point

if TYPE_CHECKING:
    from workflow.checkpoint.store import Checkpoint
    from workflow.scene import Scene
    from workflow.statistics import CaseFields, CellGeometry

__all__ = ["RUN_FILES", "History", "RunRecord", "TimeWindow", "read_history", "read_particles"]

History = Mapping[str, np.ndarray]
"""Arrays as in particles.h5: ``time`` [nt], ``velocity`` and ``hydro_force`` [nt, np, 3], ``radius`` [np]."""

RUN_FILES = ("scene.yaml", "summary.json")
"""What makes a directory a run: ``entrain run`` writes both (docs/outputs.md)."""

_WHAT = {
    "scene.yaml": "scene.yaml",
    "summary.json": "summary.json",
    "particles.h5": "particles.h5",
    "case": "case/ with system/controlDict and constant/polyMesh",
}


PARTICLES_LIMIT = 1 << 40
"""The largest ``particles.h5`` opened (1 TiB; what is read of it is bounded by memory: below)."""

_PER_ROW = {"time": "f", "step": "iu", "time_step": "f"}
_SPHERES = {"id": "iu", "radius": "f", "density": "f", "fixed": "biu"}
_PER_SPHERE = ("position", "velocity", "angular_velocity", "hydro_force", "hydro_torque", "probe_velocity")


def _read_budget() -> int:
    """Bytes of ``particles.h5`` a reader may hold: half the machine's memory (8 GiB when unknown)."""

    memory = machine_memory_bytes()
    return memory // 2 if memory else 8 << 30


def read_particles(path: Path | str, scene_text: str | tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """The written rows of ``particles.h5`` (``workflow.outputs.written_rows``) as arrays:
    ``time``, ``step``, ``time_step`` (when written), ``id``, ``radius``, ``density``, ``fixed``,
    and per row and sphere ``position``, ``velocity``, ``angular_velocity``, ``hydro_force``,
    ``hydro_torque``, ``probe_velocity`` (when written).

    The file is judged first (``safe_read.open_hdf5``: a regular file HDF5 opens) and its
    layout checked against docs/outputs.md before an array is read: every dataset of its
    kind and shape (nt; np; nt, np, 3), the ``rows`` attribute an integer from 0 to nt,
    the rows read within half the machine's memory, the written times finite and the
    ids distinct; with ``scene_text`` (the run's scene.yaml, or several forms of it) the
    file's ``scene`` attribute must be that text (one of them). UnreadableFile (one line) otherwise.
    """
    key, what = "particles.h5", "a particles.h5 that entrain run wrote (docs/outputs.md)"

    def refuse(problem: str, accepted: str = what) -> safe_read.UnreadableFile:
        return safe_read.UnreadableFile(f"{key}: got {safe_read.shown(path)}, {problem}; accepted: {accepted}")

    budget = _read_budget()
    with safe_read.open_hdf5(path, key, PARTICLES_LIMIT, what) as history:
        try:
            if scene_text is not None:
                written = history.attrs.get("scene")
                if isinstance(written, bytes):
                    written = written.decode("utf-8", "replace")
                texts = (scene_text,) if isinstance(scene_text, str) else scene_text
                if not isinstance(written, str) or written.strip() not in {t.strip() for t in texts}:
                    raise refuse("written by another scene than the run's scene.yaml (its scene attribute differs)",
                                 "the particles.h5 of the run whose scene.yaml is beside it")
            found = {name: safe_read.h5_dataset(history, name, key, path, what, ndim=1, dtype=kind, max_bytes=budget)
                     for name, kind in _PER_ROW.items() if name == "time" or name in history}
            nt = found["time"].shape[0]
            rows = history.attrs.get("rows", nt)
            if isinstance(rows, np.ndarray) and rows.size == 1:
                rows = rows.reshape(())
            rows = rows.item() if isinstance(rows, np.generic | np.ndarray) and np.ndim(rows) == 0 else rows
            if isinstance(rows, bool) or not isinstance(rows, int) or not 0 <= rows <= nt:
                shown_rows = repr(rows) if isinstance(rows, (int, float)) else f"of the type {type(rows).__name__}"
                raise refuse(f"whose rows attribute is {shown_rows}",
                             f"{what}: rows an integer from 0 to the {nt} rows of time")
            rows = int(rows)
            spheres = {name: safe_read.h5_dataset(history, f"particles/{name}", key, path, what, ndim=1, dtype=kind,
                                                  max_bytes=budget)
                       for name, kind in _SPHERES.items() if name in ("id", "radius") or f"particles/{name}" in history}
            count = spheres["id"].shape[0]
            per_sphere = {name: safe_read.h5_dataset(history, f"particles/{name}", key, path, what, ndim=3,
                                                     max_bytes=budget, trailing=(count, 3))
                          for name in _PER_SPHERE if f"particles/{name}" in history}
            for name, dataset in [*found.items(), *per_sphere.items()]:
                if dataset.shape[0] != nt:
                    raise refuse(f"whose {name} has {dataset.shape[0]} rows and time {nt}",
                                 f"{what}: one row of each a step")
            for name, dataset in spheres.items():
                if dataset.shape[0] != count:
                    raise refuse(f"whose particles/{name} holds {dataset.shape[0]} spheres and particles/id {count}")
            wanted = (rows * sum(d.dtype.itemsize for d in found.values())
                      + sum(int(np.prod(d.shape)) * d.dtype.itemsize for d in spheres.values())
                      + rows * sum(count * 3 * d.dtype.itemsize for d in per_sphere.values()))
            if wanted > budget:
                raise refuse(f"whose {rows} rows of {count} spheres take {wanted} bytes",
                             f"{what} whose rows fit in {budget} bytes (half the machine's memory)")
            try:
                arrays = {name: dataset[:rows] for name, dataset in [*found.items(), *per_sphere.items()]}
                arrays |= {name: dataset[:] for name, dataset in spheres.items()}
            except (OSError, ValueError, RuntimeError) as error:
                raise refuse(f"whose data cannot be read ({str(error).splitlines()[0][:80] if str(error) else error})")
        except (OSError, RuntimeError, KeyError, TypeError) as error:  # HDF5's own errors on a damaged file
            raise refuse(f"whose contents cannot be read ({type(error).__name__})") from None
    if not np.isfinite(arrays["time"]).all():
        raise refuse("whose written rows hold a time that is not finite", f"{what}: rows up to the rows attribute")
    if np.unique(arrays["id"]).size != count:
        raise refuse("whose particles/id repeats an id", f"{what}: one id a sphere")
    if not (np.isfinite(arrays["radius"]) & (arrays["radius"] > 0)).all():
        raise refuse("whose particles/radius holds a radius that is not finite and > 0")
    if "fixed" in arrays:
        arrays["fixed"] = arrays["fixed"].astype(bool)
    return arrays


def read_history(source: Path | str | History) -> History:
    """The arrays of ``particles.h5`` (its written rows) the metrics and statistics use (:func:`read_particles`);
    a mapping is returned as is."""
    if isinstance(source, Mapping):
        return source
    return read_particles(source)


@dataclass(frozen=True)
class TimeWindow:
    """[start, end] in simulated seconds (None: open on that side); (start, end] with
    ``start_exclusive`` (a phase's window); ``phase``: the phase's name, if it is one."""

    start: float | None = None
    end: float | None = None
    start_exclusive: bool = False
    phase: str | None = None

    @property
    def is_open(self) -> bool:
        return self.start is None and self.end is None

    def select(self, times: dict[str, float]) -> dict[str, float]:
        """The written times inside the window; with neither bound, all but the earliest
        (the initial fields) when there are two or more."""
        if self.is_open:
            return dict(list(times.items())[1:]) if len(times) > 1 else dict(times)
        slack = 1e-9 * max((abs(t) for t in times.values()), default=1.0)
        if self.start is None:
            low_ok = lambda t: True  # noqa: E731
        elif self.start_exclusive:
            low_ok = lambda t: t > self.start + slack  # noqa: E731
        else:
            low_ok = lambda t: t >= self.start - slack  # noqa: E731
        high = math.inf if self.end is None else self.end + slack
        return {name: t for name, t in times.items() if low_ok(t) and t <= high}


class RunRecord:
    """One run directory (module doc). ``RunRecord(path)`` reads without checking; ``open`` checks."""

    def __init__(self, path: Path | str, scene: Scene | None = None, summary: dict | None = None) -> None:
        """``scene`` and ``summary``, when given, stand for scene.yaml and summary.json (a run
        still writing them: the coupler judging it before its summary is on disk)."""
        self.path = Path(path)
        if scene is not None:
            self.__dict__["scene"] = scene
        if summary is not None:
            self.__dict__["summary"] = summary

    @classmethod
    def open(cls, path: Path | str, require: Iterable[str] = (), key: str = "RUN_DIR") -> RunRecord:
        """The run at ``path``; SceneError (one line) naming what is missing from it.

        ``require``: more than ``RUN_FILES``, of ``particles.h5`` and ``case``.
        """
        record = cls(path)
        wanted = [*RUN_FILES, *(r for r in require if r not in RUN_FILES)]
        if not record.path.is_dir():
            raise SceneError(f"{key}: got {str(path)!r}, which is not a directory; accepted: an entrain run "
                             f"directory (with {', '.join(_WHAT[w] for w in wanted)})")
        missing = [w for w in wanted if not record.holds(w)]
        if missing:
            raise SceneError(f"{key}: got {str(path)!r}, which has no {', '.join(_WHAT[m] for m in missing)}; "
                             f"accepted: an entrain run directory (with {', '.join(_WHAT[w] for w in wanted)})")
        record.__dict__["summary"] = read_summary(record.path / "summary.json")
        return record

    def holds(self, part: str) -> bool:
        """Whether the run has ``part``: a file name of the run directory (present: what is there is
        judged when it is read), or ``case`` (a controlDict and the mesh, ``constant/polyMesh/owner``)."""
        if part == "case":
            return all(os.path.lexists(self.case_dir / name) for name in ("system/controlDict",
                                                                          "constant/polyMesh/owner"))
        return os.path.lexists(self.path / part)

    # ---- the scene and the summary ----------------------------------------------------
    @cached_property
    def scene(self) -> Scene:
        """``scene.yaml``, loaded (its derived numbers in ``scene.derived``)."""

        return load_scene(str(self.path / "scene.yaml"))

    @cached_property
    def summary(self) -> dict:
        """``summary.json``; {} when absent or unreadable (a run not yet finished its first write;
        ``RunRecord.open`` reads it strictly, refusing one it cannot read)."""
        try:
            return read_summary(self.path / "summary.json")
        except SceneError:
            return {}

    @cached_property
    def scene_text(self) -> str:
        """``scene.yaml``'s text (judged: a regular UTF-8 file of at most 16 MiB)."""
        return safe_read.read_text(self.path / "scene.yaml", "scene.yaml", 16 << 20, "a run's scene.yaml")

    def check_consistent(self) -> None:
        """SceneError (one line) when ``scene.yaml`` is not this run's: its name, cells or spheres
        differ from what ``summary.json`` records, or a run of spheres that took steps lacks
        ``particles.h5`` (``particles.h5``'s scene attribute is checked when
        it is read, the mesh's cells when the cell geometry is)."""
        scene, summary = self.scene, self.summary
        derived = scene.derived
        if derived.particles.count and summary.get("steps", 1) and not self.has_particles:
            raise SceneError(f"RUN_DIR: got {safe_read.shown(self.path)}, a run of {derived.particles.count} spheres "
                             f"that took steps, with no particles.h5; accepted: a run directory as entrain run "
                             f"writes it (docs/outputs.md)")
        mine = {"scene": scene.name, "cells": int(derived.cells), "particles": int(derived.particles.count)}
        for name, value in mine.items():
            recorded = summary.get(name)
            if recorded is not None and recorded != value:
                raise SceneError(
                    f"scene.yaml: got {safe_read.shown(self.path / 'scene.yaml')}, whose {name} is {value!r} while "
                    f"summary.json records {recorded!r}; accepted: the scene.yaml of the run (not another run's)")

    @property
    def status(self) -> str | None:
        return self.summary.get("status")

    @property
    def phases(self) -> list[dict]:
        """``summary.json``'s phases, each ``{name, start, end, first_step, last_step}`` (docs/outputs.md)."""
        phases = self.summary.get("phases")
        return [p for p in phases if isinstance(p, dict)] if isinstance(phases, list) else []

    def phase(self, name: str) -> TimeWindow:
        """Phase ``name`` as the statistics window (start, end]; ValueError in one line.

        A fluid time directory at t belongs to the phase with start < t <= end
        (docs/outputs.md, "Phases and statistics windows"); the initial fields at
        t = 0 belong to none here, as they are not the flow of any phase.
        """
        try:
            found = {str(p["name"]): (float(p["start"]), float(p["end"])) for p in self.phases}
        except (TypeError, KeyError, ValueError):
            found = {}
        if name not in found:
            names = ", ".join(found) if found else f"none: {self.path / 'summary.json'} records no phases"
            raise ValueError(f"--phase: got {name!r}; accepted: a phase of the run ({names})")
        start, end = found[name]
        return TimeWindow(start, end, start_exclusive=True, phase=name)

    @property
    def name(self) -> str:
        """The directory's name; a sweep's run (SWEEP/runs/LABEL) as SWEEP/LABEL."""
        if self.path.parent.name == "runs" and (self.path.parent.parent / "sweep.json").is_file():
            return f"{self.path.parent.parent.name}/{self.path.name}"
        return self.path.name

    def sweep_point(self) -> list[str] | None:
        """A sweep's run: its overrides (``sweep-point.json``); None elsewhere or unreadable."""
        try:
            found = safe_read.read_json(self.path / "sweep-point.json", "sweep-point.json", 1 << 20,
                                        "a sweep run's sweep-point.json", kind=list)
        except SceneError:
            return None
        return found if all(isinstance(item, str) for item in found) else None

    # ---- particles.h5 -------------------------------------------------------------------
    @property
    def particles_file(self) -> Path:
        return self.path / "particles.h5"

    @property
    def has_particles(self) -> bool:
        """Whether ``particles.h5`` is there (whatever it is: reading it judges it)."""
        return os.path.lexists(self.particles_file)

    @cached_property
    def particles(self) -> dict[str, np.ndarray]:
        """The written rows of ``particles.h5`` (:func:`read_particles`, its scene attribute checked
        against scene.yaml); FileNotFoundError without it, UnreadableFile for one not the run's."""
        if not self.has_particles:
            raise FileNotFoundError(f"{self.particles_file}: missing (a run with spheres writes it)")
        # the attribute is the scene as the coupler resolved it: scene.yaml's text, which the
        # coupler writes from the same scene, or that text loaded and resolved again (a scene.yaml
        # written by hand, or by an earlier entrain whose resolved form was laid out otherwise)
        texts = (self.scene_text, self.scene.to_yaml()) if self.holds("scene.yaml") else None
        particles = read_particles(self.particles_file, texts)
        expected = self.summary.get("particles")
        if expected is not None and particles["id"].size != expected:
            raise safe_read.UnreadableFile(
                f"particles.h5: got {safe_read.shown(self.particles_file)}, which holds {particles['id'].size} "
                f"spheres while summary.json records {expected}; accepted: the particles.h5 of this run")
        return particles

    # ---- the OpenFOAM case --------------------------------------------------------------
    @property
    def case_dir(self) -> Path:
        return self.path / "case"

    @cached_property
    def incomplete_times(self) -> list[str]:
        """The case's time directories (relative to the run) that hold no ``U``: not averaged, named."""

        found = [f"case/{name}" for name in incomplete_times(self.case_dir)]
        processors = sorted(self.case_dir.glob("processor*")) if self.case_dir.is_dir() else []
        for processor in processors:
            found += [f"case/{processor.name}/{name}" for name in incomplete_times(processor)]
        return found

    @cached_property
    def written_times(self) -> dict[str, float]:
        """The case's written times holding ``U`` (reconstructed or decomposed): name -> time, in order."""

        return CaseFields(self.case_dir, 0).times

    def cell_geometry(self) -> CellGeometry:
        """The mesh's cell centres and volumes (OpenFOAM's, once: ``stats/mesh/``, ``logs/postProcess.log``)."""
        if "_geometry" not in self.__dict__:
            geometry = cell_geometry(self.case_dir, self.stats_dir / "mesh", self.path / "logs")
            expected = self.summary.get("cells")
            if expected is not None and geometry.cells != expected:
                raise SceneError(
                    f"case: got {safe_read.shown(self.case_dir / 'constant' / 'polyMesh')}, a mesh of {geometry.cells} "
                    f"cells while summary.json records {expected}; accepted: the mesh of this run")
            self.__dict__["_geometry"] = geometry
        return self.__dict__["_geometry"]

    def fields(self) -> CaseFields:
        """The case's cell fields in the whole mesh's order (:class:`workflow.statistics.CaseFields`)."""

        return CaseFields(self.case_dir, self.cell_geometry().cells)

    @cached_property
    def viscosity(self) -> float:
        """nu, m²/s, from ``case/constant/transportProperties``."""

        return case_viscosity(self.case_dir)

    def lowest_point(self, axis: str) -> float:
        """The mesh's lowest point along ``axis`` (the wall of the profiles), m."""

        return lowest_point(self.case_dir, axis)

    # ---- checkpoints, logs, statistics ------------------------------------------------
    @property
    def checkpoints(self) -> list[Path]:
        """The ``checkpoints/step-*`` directories, oldest first (not verified)."""

        return store.checkpoints(self.path)

    def latest_checkpoint(self) -> Checkpoint | None:
        """The newest checkpoint that verifies (``workflow.checkpoint.store.latest``), or None."""

        return store.latest(self.path)[0]

    @property
    def logs(self) -> dict[str, Path]:
        """Each program's log: name (``pimpleFoam``, ``coupler``, ...) -> ``logs/<name>.log``."""
        directory = self.path / "logs"
        return {p.stem: p for p in sorted(directory.glob("*.log"))} if directory.is_dir() else {}

    @property
    def stats_dir(self) -> Path:
        """``stats/``, where ``entrain stats`` and ``entrain report`` write."""
        return self.path / "stats"
