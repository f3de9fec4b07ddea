"""A run directory read: ``docs/outputs.md`` as code.

``RunRecord.open(path)`` checks that ``path`` is a run (``scene.yaml`` and
``summary.json``, what ``entrain run`` writes; ``require`` adds more, e.g.
``case``), refusing anything else with one line that names what is missing
(a ``SceneError``: exit 2 at the command line). Everything else is read
lazily, once, when first asked for:

- ``scene``: ``scene.yaml`` loaded, with its derived numbers (``scene.derived``);
- ``summary``: ``summary.json`` ({} before the run wrote it), ``status``, ``phases``,
  ``phase(name)`` (a statistics window of ``summary.json``'s phases);
- ``particles``: the written rows of ``particles.h5`` as arrays (:func:`read_particles`:
  the History the metrics use); ``has_particles``;
- ``case_dir``, ``written_times`` (the case's written times holding ``U``),
  ``cell_geometry()`` (the cell centres and volumes, from OpenFOAM once),
  ``fields()`` (:class:`workflow.statistics.CaseFields`), ``viscosity``, ``lowest_point(axis)``;
- ``checkpoints`` (the ``checkpoints/step-*`` directories), ``latest_checkpoint()``;
- ``logs`` (program name -> log file), ``stats_dir``, ``name``.

A run written by a coupler that is still going (or was killed) is readable:
``summary`` is what was last written, ``particles`` its written rows.
The markers of ``workflow/rundir.py`` are another matter (who may empty a
directory) and are not read here.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .errors import SceneError

if TYPE_CHECKING:
    from workflow.checkpoint.store import Checkpoint
    from workflow.scene import Scene
    from workflow.statistics import CaseFields, CellGeometry, TimeWindow

__all__ = ["RUN_FILES", "RunRecord", "read_particles"]

RUN_FILES = ("scene.yaml", "summary.json")
"""What makes a directory a run: ``entrain run`` writes both (docs/outputs.md)."""

_WHAT = {
    "scene.yaml": "scene.yaml",
    "summary.json": "summary.json",
    "particles.h5": "particles.h5",
    "case": "case/ with system/controlDict",
}


def read_particles(path: Path | str) -> dict[str, np.ndarray]:
    """The written rows of ``particles.h5`` (``workflow.outputs.written_rows``) as arrays:
    ``time``, ``step``, ``time_step`` (when written), ``id``, ``radius``, ``density``, ``fixed``,
    and per row and sphere ``position``, ``velocity``, ``angular_velocity``, ``hydro_force``,
    ``hydro_torque``, ``probe_velocity`` (when written)."""
    import h5py

    from .outputs import written_rows

    with h5py.File(path, "r") as history:
        rows = written_rows(history)
        per_row = {name: history[name][:rows] for name in ("time", "step", "time_step") if name in history}
        spheres = {name: history[f"particles/{name}"][:] for name in ("id", "radius", "density", "fixed")
                   if f"particles/{name}" in history}
        per_sphere = {
            name: history[f"particles/{name}"][:rows]
            for name in ("position", "velocity", "angular_velocity", "hydro_force", "hydro_torque",
                         "probe_velocity")
            if f"particles/{name}" in history
        }
    return per_row | spheres | per_sphere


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
        return record

    def holds(self, part: str) -> bool:
        """Whether the run has ``part``: a file name of the run directory, or ``case``."""
        if part == "case":
            return (self.case_dir / "system" / "controlDict").is_file()
        return (self.path / part).is_file()

    # ---- the scene and the summary ----------------------------------------------------
    @cached_property
    def scene(self) -> Scene:
        """``scene.yaml``, loaded (its derived numbers in ``scene.derived``)."""
        from .scene import load_scene

        return load_scene(str(self.path / "scene.yaml"))

    @cached_property
    def summary(self) -> dict:
        """``summary.json``; {} when absent or unreadable (a run not yet finished its first write)."""
        try:
            found = json.loads((self.path / "summary.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return {}
        return found if isinstance(found, dict) else {}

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
        from .statistics.run_profiles import TimeWindow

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
            found = json.loads((self.path / "sweep-point.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return found if isinstance(found, list) else None

    # ---- particles.h5 -------------------------------------------------------------------
    @property
    def particles_file(self) -> Path:
        return self.path / "particles.h5"

    @property
    def has_particles(self) -> bool:
        return self.particles_file.is_file()

    @cached_property
    def particles(self) -> dict[str, np.ndarray]:
        """The written rows of ``particles.h5`` (:func:`read_particles`); FileNotFoundError without it."""
        if not self.has_particles:
            raise FileNotFoundError(f"{self.particles_file}: missing (a run with spheres writes it)")
        return read_particles(self.particles_file)

    # ---- the OpenFOAM case --------------------------------------------------------------
    @property
    def case_dir(self) -> Path:
        return self.path / "case"

    @cached_property
    def written_times(self) -> dict[str, float]:
        """The case's written times holding ``U`` (reconstructed or decomposed): name -> time, in order."""
        from .statistics.foam_fields import CaseFields

        return CaseFields(self.case_dir, 0).times

    def cell_geometry(self) -> CellGeometry:
        """The mesh's cell centres and volumes (OpenFOAM's, once: ``stats/mesh/``, ``logs/postProcess.log``)."""
        if "_geometry" not in self.__dict__:
            from .statistics.foam_fields import cell_geometry

            self.__dict__["_geometry"] = cell_geometry(self.case_dir, self.stats_dir / "mesh", self.path / "logs")
        return self.__dict__["_geometry"]

    def fields(self) -> CaseFields:
        """The case's cell fields in the whole mesh's order (:class:`workflow.statistics.CaseFields`)."""
        from .statistics.foam_fields import CaseFields

        return CaseFields(self.case_dir, self.cell_geometry().cells)

    @cached_property
    def viscosity(self) -> float:
        """nu, m²/s, from ``case/constant/transportProperties``."""
        from .statistics.foam_fields import case_viscosity

        return case_viscosity(self.case_dir)

    def lowest_point(self, axis: str) -> float:
        """The mesh's lowest point along ``axis`` (the wall of the profiles), m."""
        from .statistics.foam_fields import lowest_point

        return lowest_point(self.case_dir, axis)

    # ---- checkpoints, logs, statistics ------------------------------------------------
    @property
    def checkpoints(self) -> list[Path]:
        """The ``checkpoints/step-*`` directories, oldest first (not verified)."""
        from .checkpoint import store

        return store.checkpoints(self.path)

    def latest_checkpoint(self) -> Checkpoint | None:
        """The newest checkpoint that verifies (``workflow.checkpoint.store.latest``), or None."""
        from .checkpoint import store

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
