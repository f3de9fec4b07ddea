"""An OpenFOAM case's cell fields at its written times, in the whole mesh's cell order.

A case holds its fields reconstructed (``case/<time>/U``) or decomposed
(``case/processor<i>/<time>/U``, each processor's cells in its own order);
:class:`CaseFields` reads either, the decomposed one rank by rank and placed by
the rank's ``constant/polyMesh/cellProcAddressing`` (the whole mesh's cell id
of each of its cells, written by ``decomposePar``), so ``reconstructPar`` is
never needed. foamlib's parser reads ASCII and binary files alike
(checked against fields and addressing that pimpleFoam and decomposePar wrote
with ``writeFormat binary``: ``tests/test_statistics_system.py``), and a
``uniform`` internal field is broadcast to every cell; a field written
compressed (``U.gz``, writeCompression on) is read as well.

Every file is judged before foamlib sees a byte of it (:func:`read_foam`:
``workflow.safe_read``, a regular file opened without blocking, its size, and a
``.gz`` file's inflated size, bounded by what the mesh's cells need), and what
it holds is checked: a field of the mesh's cell count, finite, of the kind
asked for. A FIFO, a link to ``/dev/zero``, a truncated or corrupt file is one
line naming it (never a byte of its content). A time directory holding an
entry named ``U`` counts as written whatever the entry is, so a ``U`` that
cannot be read is refused, not skipped; time directory names are OpenFOAM's
(ASCII digits, ``.``, an exponent), two names of one time are refused.

The cell centres and volumes come from OpenFOAM itself: :func:`cell_geometry`
runs ``postProcess -funcs '(writeCellCentres writeCellVolumes)'`` once per case
on the whole mesh (``case/constant/polyMesh``, which blockMesh writes before any
decomposition), in a scratch case beside the run, so the run's own case is not
touched, and keeps ``C`` and ``V`` there for the next call. No mesh layout is
assumed (graded, decomposed, or not from blockMesh at all).
"""

from __future__ import annotations

import math
import os
import re
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from workflow import processes, safe_read
from workflow.errors import ProgramFailed
from workflow.paths import openfoam_env

__all__ = ["CaseFields", "CellGeometry", "case_viscosity", "cell_geometry", "incomplete_times", "lowest_point",
           "read_foam", "written_times"]

_PROCESSOR = re.compile(r"^processor(\d+)$")
_TIME_NAME = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$", re.ASCII)
_GEOMETRY_FIELDS = ("C", "V")
_POSTPROCESS_TIMEOUT_S = 3600.0
_HEADER_BYTES = 16 << 20
"""Room for a field file's header and boundaryField (nonuniform patch values included)."""
_BYTES_PER_VALUE = 64
"""The most an ASCII value takes at 17 digits, separators included (binary: 8)."""
_UNKNOWN_SIZE = 4 << 30
"""The bound of a mesh file whose size the cells do not give (points, the scratch case's V)."""


def _time_value(name: str) -> float | None:
    if not _TIME_NAME.match(name):
        return None
    value = float(name)
    return value if math.isfinite(value) else None


def _field_path(directory: Path, name: str) -> Path | None:
    """``directory/name``, or ``name.gz`` (controlDict writeCompression on), whatever it is (a FIFO is
    judged, and refused, when read); None if neither is there."""
    for path in (directory / name, directory / f"{name}.gz"):
        if os.path.lexists(path):
            return path
    return None


def written_times(directory: Path, field: str = "U") -> dict[str, float]:
    """The time directories of ``directory`` that hold ``field``: name -> time, in time order.

    UnreadableFile (one line) for two directories of one time (``0.1`` and ``0.10``)."""
    found: dict[str, float] = {}
    if directory.is_dir():
        for entry in directory.iterdir():
            value = _time_value(entry.name)
            if value is not None and _field_path(entry, field) is not None:
                found[entry.name] = value
    ordered = sorted(found.items(), key=lambda item: item[1])
    for (name, value), (other, later) in zip(ordered, ordered[1:]):
        if value == later:
            raise safe_read.UnreadableFile(
                f"case: got {safe_read.shown(directory / name)} and {other!r}, two time directories of "
                f"t = {value:g} s; "
                f"accepted: one time directory a written time")
    return dict(ordered)


def incomplete_times(directory: Path, field: str = "U") -> list[str]:
    """The time directories of ``directory`` that do not hold ``field`` (a write cut short): not
    averaged, and named by ``entrain stats``."""
    if not directory.is_dir():
        return []
    found = [(value, entry.name) for entry in directory.iterdir()
             if (value := _time_value(entry.name)) is not None and entry.is_dir() and _field_path(entry, field) is None]
    return [name for _, name in sorted(found)]


def _limit(values: int | None) -> int:
    return _UNKNOWN_SIZE if values is None else _HEADER_BYTES + _BYTES_PER_VALUE * values


def read_foam(path: Path, key: str, limit: int, what: str) -> Any:
    """An OpenFOAM file parsed (foamlib's parser), judged first: a regular file of at most ``limit``
    bytes (a ``.gz`` one inflating to at most that), that parses. UnreadableFile (one line) otherwise."""
    from foamlib._files._parsing import ParsedFile  # deferred: foamlib imports asyncio and rich

    data = safe_read.read_bytes(path, key, limit, what)
    if Path(path).suffix == ".gz":
        inflate = zlib.decompressobj(wbits=31)
        try:
            data = inflate.decompress(data, limit + 1)
        except zlib.error:
            raise safe_read.UnreadableFile(f"{key}: got {safe_read.shown(path)}, which is not gzip; accepted: "
                                           f"{what}") from None
        if len(data) > limit or not inflate.eof:
            problem = "which inflates past its bound" if len(data) > limit else "which is a truncated gzip file"
            raise safe_read.UnreadableFile(f"{key}: got {safe_read.shown(path)}, {problem}; accepted: {what} "
                                           f"of at most {limit} bytes inflated")
    try:
        return ParsedFile(data)
    except Exception as error:  # foamlib's parse errors carry the file's bytes: never shown
        raise safe_read.UnreadableFile(f"{key}: got {safe_read.shown(path)}, which does not parse as an OpenFOAM "
                                       f"file ({type(error).__name__}); accepted: {what}") from None


def _entry(parsed: Any, keywords: tuple[str, ...], key: str, path: Path, what: str) -> Any:
    try:
        return parsed[keywords]
    except Exception:  # a missing keyword, or a file foamlib parses lazily and fails on here
        name = " ".join(keywords) or "its data"
        raise safe_read.UnreadableFile(f"{key}: got {safe_read.shown(path)}, which has no {name}; accepted: "
                                       f"{what}") from None


def _numbers(value: Any, key: str, path: Path, what: str, dtype: type = float) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError, OverflowError):
        raise safe_read.UnreadableFile(f"{key}: got {safe_read.shown(path)}, which holds no numbers; accepted: "
                                       f"{what}") from None
    if dtype is float and not np.isfinite(array).all():
        raise safe_read.UnreadableFile(f"{key}: got {safe_read.shown(path)}, which holds a value that is not "
                                       f"finite; accepted: {what} of finite values")
    return array


@dataclass(frozen=True)
class CellGeometry:
    """The whole mesh's cell centres (n, 3), m, and volumes (n,), m^3."""

    centres: np.ndarray
    volumes: np.ndarray

    @property
    def cells(self) -> int:
        return int(self.volumes.shape[0])


def _internal_field(path: Path, cells: int | None, components: int) -> np.ndarray:
    """The internal field of the field file ``path`` ((cells, components), or (cells,) for a scalar)."""
    kind = "a vector" if components == 3 else "a scalar"
    what = f"{kind} field file of {'the mesh' if cells is None else cells} cells (OpenFOAM's, ASCII or binary)"
    key = Path(path).name.removesuffix(".gz")
    parsed = read_foam(path, key, _limit(None if cells is None else cells * components), what)
    values = _numbers(_entry(parsed, ("internalField",), key, path, what), key, path, what)
    shape = (cells, components) if components > 1 else (cells,)
    if values.ndim == 0 or (components > 1 and values.shape == (components,)):  # uniform
        if cells is None:
            raise safe_read.UnreadableFile(f"{key}: got {safe_read.shown(path)}, a uniform field; accepted: {what}, "
                                           "one value a cell")
        return np.broadcast_to(values, shape).copy()
    layout = values.shape[1:] == shape[1:] and values.ndim == len(shape)
    if not layout or (cells is not None and values.shape != shape):
        got = f"{values.shape[0]} values" if layout else f"values of the shape {values.shape}"
        raise safe_read.UnreadableFile(f"{key}: got {safe_read.shown(path)}, which holds {got}; accepted: {what}")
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
                if not os.path.lexists(path):
                    raise FileNotFoundError(f"{path}: missing (decomposePar writes it)")
                what = f"decomposePar's cellProcAddressing (cell ids of a mesh of {self.cells} cells)"
                parsed = read_foam(path, "cellProcAddressing", _limit(self.cells), what)
                ids = _numbers(_entry(parsed, (), "cellProcAddressing", path, what), "cellProcAddressing", path,
                               what, dtype=np.int64)
                if ids.ndim != 1:
                    raise safe_read.UnreadableFile(f"cellProcAddressing: got {safe_read.shown(path)}, which holds "
                                                   f"values of the shape {ids.shape}; accepted: {what}")
                maps.append(ids)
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
    """nu, m²/s, from ``case_dir/constant/transportProperties`` (a finite number > 0, or one line)."""
    path = Path(case_dir) / "constant" / "transportProperties"
    what = "transportProperties with nu, a number > 0 (m2/s)"
    nu = _entry(read_foam(path, "transportProperties", 1 << 20, what), ("nu",), "transportProperties", path, what)
    value = _numbers(getattr(nu, "value", nu), "transportProperties", path, what)
    if value.ndim != 0 or not value > 0:
        raise safe_read.UnreadableFile(f"transportProperties: got {safe_read.shown(path)}, whose nu is not a "
                                       f"number > 0; accepted: {what}")
    return float(value)


def lowest_point(case_dir: Path, axis: str) -> float:
    """The lowest mesh point of ``case_dir/constant/polyMesh`` along ``axis`` (x, y or z), m."""
    path = Path(case_dir) / "constant" / "polyMesh" / "points"
    what = "the mesh's points (OpenFOAM's, a list of finite 3-vectors)"
    points = _numbers(_entry(read_foam(path, "points", _UNKNOWN_SIZE, what), (), "points", path, what),
                      "points", path, what)
    if points.ndim != 2 or points.shape[1] != 3 or not points.shape[0]:
        raise safe_read.UnreadableFile(f"points: got {safe_read.shown(path)}, which holds values of the shape "
                                       f"{points.shape}; accepted: {what}")
    return float(points[:, "xyz".index(axis)].min())


def _write_dictionary(path: Path, entries: dict) -> None:
    from foamlib import FoamFile  # deferred: see workflow/foam_values.py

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
    ``FileNotFoundError`` when the case has no whole mesh, UnreadableFile (one
    line) for a mesh file that is not a regular file, a scratch case that is
    not what this function leaves, or a mesh postProcess fails on.
    """
    mesh_dir = Path(case_dir) / "constant" / "polyMesh"
    if not (mesh_dir / "owner").is_file():
        raise FileNotFoundError(f"{mesh_dir}: no mesh (blockMesh writes it)")
    work_dir = Path(work_dir)
    stored = [work_dir / "0" / name for name in _GEOMETRY_FIELDS]
    for path, kind in ((work_dir, "dir"), (work_dir / "0", "dir"), *((p, "file") for p in stored)):
        # postProcess would block on a FIFO there, or write through a link
        wrong = path.exists() and not (path.is_dir() if kind == "dir" else path.is_file())
        if path.is_symlink() or wrong:
            raise safe_read.UnreadableFile(
                f"stats: got {safe_read.shown(path)}, which is {'a link' if path.is_symlink() else 'not a ' + kind}; "
                f"accepted: stats/mesh/ as entrain stats leaves it (remove it to have it made again)")
    for path in mesh_dir.iterdir():  # postProcess would wait forever on a FIFO, read /dev/zero to its end
        if not (path.is_file() or (path.is_dir() and not path.is_symlink())):
            raise safe_read.UnreadableFile(f"case: got {safe_read.shown(path)}, which is not a regular file; "
                                           f"accepted: the mesh blockMesh writes (regular files)")
    mesh_time = max(p.stat().st_mtime for p in mesh_dir.iterdir() if p.is_file())
    if not all(p.is_file() and p.stat().st_mtime >= mesh_time for p in stored):
        _scratch_case(mesh_dir, work_dir)
        try:
            processes.run_to_completion(
                "postProcess", ["postProcess", "-funcs", "(writeCellCentres writeCellVolumes)", "-time", "0"],
                work_dir, Path(log_dir), openfoam_env(), _POSTPROCESS_TIMEOUT_S,
            )
        except ProgramFailed as error:  # a mesh OpenFOAM cannot read: the run's record, refused
            said = "".join(c if c.isprintable() else "?" for c in " ".join(str(error).split()))[:200]
            raise safe_read.UnreadableFile(
                f"case: got {safe_read.shown(mesh_dir)}, a mesh postProcess cannot read ({said}); accepted: the "
                f"mesh blockMesh wrote (logs/postProcess.log has postProcess's output)") from None
    volumes = _internal_field(stored[1], None, 1)
    centres = _internal_field(stored[0], volumes.size, 3)
    return CellGeometry(centres=centres, volumes=volumes)

