"""An OpenFOAM case's cell fields at its written times, in the whole mesh's cell order.

A case holds its fields reconstructed (``case/<time>/U``) or decomposed
(``case/processor<i>/<time>/U``, each processor's cells in its own order);
:class:`CaseFields` reads either, the decomposed one rank by rank and placed by
the rank's ``constant/polyMesh/cellProcAddressing`` (the whole mesh's cell id
of each of its cells, written by ``decomposePar``), so ``reconstructPar`` is
never needed. foamlib's ``FoamFieldFile`` parses ASCII and binary files alike
(checked against fields and addressing that pimpleFoam and decomposePar wrote
with ``writeFormat binary``: ``tests/test_statistics_system.py``), and a
``uniform`` internal field is broadcast to every cell; a field written
compressed (``U.gz``, writeCompression on) is read as well.

The cell centres and volumes come from OpenFOAM itself: :func:`cell_geometry`
runs ``postProcess -funcs '(writeCellCentres writeCellVolumes)'`` once per case
on the whole mesh (``case/constant/polyMesh``, which blockMesh writes before any
decomposition), in a scratch case beside the run, so the run's own case is not
touched, and keeps ``C`` and ``V`` there for the next call. No mesh layout is
assumed (graded, decomposed, or not from blockMesh at all).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from foamlib import FoamFieldFile, FoamFile

__all__ = ["CaseFields", "CellGeometry", "case_viscosity", "cell_geometry", "lowest_point", "written_times"]

_PROCESSOR = re.compile(r"^processor(\d+)$")
_GEOMETRY_FIELDS = ("C", "V")
_POSTPROCESS_TIMEOUT_S = 3600.0


def _time_value(name: str) -> float | None:
    try:
        value = float(name)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def _field_path(directory: Path, name: str) -> Path | None:
    """``directory/name``, or ``name.gz`` (controlDict writeCompression on); None if neither."""
    for path in (directory / name, directory / f"{name}.gz"):
        if path.is_file():
            return path
    return None


def written_times(directory: Path, field: str = "U") -> dict[str, float]:
    """The time directories of ``directory`` that hold ``field``: name -> time, in time order."""
    found = {}
    if directory.is_dir():
        for entry in directory.iterdir():
            value = _time_value(entry.name)
            if value is not None and _field_path(entry, field) is not None:
                found[entry.name] = value
    return dict(sorted(found.items(), key=lambda item: item[1]))


@dataclass(frozen=True)
class CellGeometry:
    """The whole mesh's cell centres (n, 3), m, and volumes (n,), m^3."""

    centres: np.ndarray
    volumes: np.ndarray

    @property
    def cells(self) -> int:
        return int(self.volumes.shape[0])


def _internal_field(path: Path, cells: int | None, components: int) -> np.ndarray:
    values = np.asarray(FoamFieldFile(path).internal_field, dtype=float)
    shape = (cells, components) if components > 1 else (cells,)
    if values.ndim == 0 or (components > 1 and values.ndim == 1):  # uniform
        if cells is None:
            raise ValueError(f"{path}: a uniform field, and no cell count to spread it over")
        return np.broadcast_to(values, shape).copy()
    if cells is not None and values.shape != shape:
        raise ValueError(f"{path}: got {values.shape[0]} values; expected {cells} (the mesh's cells)")
    return values


class CaseFields:
    """``CaseFields(case_dir, cells)``: the written fields of one case, reconstructed or decomposed.

    ``times`` maps each written time's directory name to its value (a time
    written both ways is read from the reconstructed one). ``read(time_name,
    name, components)`` returns the field in the whole mesh's cell order
    ((cells, 3) for a vector, (cells,) for a scalar), or None when that time
    holds no such field (``alphaSolid`` in a particle-free case).
    """

    def __init__(self, case_dir: Path, cells: int) -> None:
        self.case_dir = Path(case_dir)
        self.cells = int(cells)
        self.processors = sorted(
            (p for p in self.case_dir.glob("processor*") if _PROCESSOR.match(p.name) and p.is_dir()),
            key=lambda p: int(_PROCESSOR.match(p.name).group(1)),
        )
        self._reconstructed = written_times(self.case_dir)
        self._decomposed = written_times(self.processors[0]) if self.processors else {}
        merged = {**self._decomposed, **self._reconstructed}
        self.times = dict(sorted(merged.items(), key=lambda item: item[1]))
        self._addressing: list[np.ndarray] | None = None

    def is_decomposed(self, time_name: str) -> bool:
        return time_name not in self._reconstructed

    def addressing(self) -> list[np.ndarray]:
        """Each processor's ``cellProcAddressing``, checked to cover every cell once."""
        if self._addressing is None:
            maps = []
            for processor in self.processors:
                path = processor / "constant" / "polyMesh" / "cellProcAddressing"
                if not path.is_file():
                    raise FileNotFoundError(f"{path}: missing (decomposePar writes it)")
                maps.append(np.asarray(FoamFile(path)[None], dtype=np.int64))
            every = np.concatenate(maps) if maps else np.empty(0, dtype=np.int64)
            if every.size != self.cells or not np.array_equal(np.sort(every), np.arange(self.cells)):
                raise ValueError(
                    f"{self.case_dir}: the processors' cellProcAddressing hold {every.size} cells; "
                    f"expected each of the mesh's {self.cells} once"
                )
            self._addressing = maps
        return self._addressing

    def read(self, time_name: str, name: str, components: int) -> np.ndarray | None:
        if not self.is_decomposed(time_name):
            path = _field_path(self.case_dir / time_name, name)
            return _internal_field(path, self.cells, components) if path is not None else None
        paths = [_field_path(processor / time_name, name) for processor in self.processors]
        if all(path is None for path in paths):
            return None
        missing = [str(p / time_name / name) for p, path in zip(self.processors, paths) if path is None]
        if missing:
            raise FileNotFoundError(f"{missing[0]}: missing, while other processors hold {name}")
        shape = (self.cells, components) if components > 1 else (self.cells,)
        whole = np.full(shape, np.nan)
        for path, cell_ids in zip(paths, self.addressing()):
            whole[cell_ids] = _internal_field(path, cell_ids.size, components)
        return whole


def case_viscosity(case_dir: Path) -> float:
    """nu, m²/s, from ``case_dir/constant/transportProperties``."""
    nu = FoamFile(Path(case_dir) / "constant" / "transportProperties")["nu"]
    return float(getattr(nu, "value", nu))


def lowest_point(case_dir: Path, axis: str) -> float:
    """The lowest mesh point of ``case_dir/constant/polyMesh`` along ``axis`` (x, y or z), m."""
    points = np.asarray(FoamFile(Path(case_dir) / "constant" / "polyMesh" / "points")[None], dtype=float)
    return float(points[:, "xyz".index(axis)].min())


def _write_dictionary(path: Path, entries: dict) -> None:
    path.unlink(missing_ok=True)
    with FoamFile(path) as foam_file:
        for keyword, value in entries.items():
            foam_file[keyword] = value


def _scratch_case(mesh_dir: Path, work_dir: Path) -> None:
    """A case of the mesh alone (linked, not copied) for postProcess to write C and V into."""
    (work_dir / "constant").mkdir(parents=True, exist_ok=True)
    (work_dir / "system").mkdir(exist_ok=True)
    (work_dir / "0").mkdir(exist_ok=True)
    link = work_dir / "constant" / "polyMesh"
    if link.is_symlink() or link.exists():
        link.unlink()
    link.symlink_to(mesh_dir.resolve(), target_is_directory=True)
    _write_dictionary(work_dir / "system" / "controlDict", {
        "application": "postProcess", "startFrom": "startTime", "startTime": 0,
        "stopAt": "endTime", "endTime": 0, "deltaT": 1, "writeControl": "timeStep",
        "writeInterval": 1, "writeFormat": "binary", "writePrecision": 17,
        "writeCompression": False, "timeFormat": "general", "timePrecision": 12,
    })
    # fvMesh reads both at construction; nothing in them is used by the two functions
    _write_dictionary(work_dir / "system" / "fvSchemes", {
        "ddtSchemes": {"default": "Euler"}, "gradSchemes": {"default": ("Gauss", "linear")},
        "divSchemes": {"default": "none"}, "laplacianSchemes": {"default": ("Gauss", "linear", "corrected")},
        "interpolationSchemes": {"default": "linear"}, "snGradSchemes": {"default": "corrected"},
    })
    _write_dictionary(work_dir / "system" / "fvSolution", {"solvers": {}})


def cell_geometry(case_dir: Path, work_dir: Path, log_dir: Path) -> CellGeometry:
    """The mesh's cell centres and volumes, computed by OpenFOAM once and kept in ``work_dir/0``.

    ``work_dir`` becomes a scratch case linking ``case_dir/constant/polyMesh``;
    OpenFOAM's output goes to ``log_dir/postProcess.log``. Raises
    ``FileNotFoundError`` when the case has no whole mesh, ``ProgramFailed``
    when postProcess fails.
    """
    mesh_dir = Path(case_dir) / "constant" / "polyMesh"
    if not (mesh_dir / "owner").is_file():
        raise FileNotFoundError(f"{mesh_dir}: no mesh (blockMesh writes it)")
    work_dir = Path(work_dir)
    stored = [work_dir / "0" / name for name in _GEOMETRY_FIELDS]
    mesh_time = max(p.stat().st_mtime for p in mesh_dir.iterdir() if p.is_file())
    if not all(p.is_file() and p.stat().st_mtime >= mesh_time for p in stored):
        from workflow import processes
        from workflow.paths import openfoam_env

        _scratch_case(mesh_dir, work_dir)
        processes.run_to_completion(
            "postProcess", ["postProcess", "-funcs", "(writeCellCentres writeCellVolumes)", "-time", "0"],
            work_dir, Path(log_dir), openfoam_env(), _POSTPROCESS_TIMEOUT_S,
        )
    volumes = _internal_field(stored[1], None, 1)
    centres = _internal_field(stored[0], volumes.size, 3)
    return CellGeometry(centres=centres, volumes=volumes)

