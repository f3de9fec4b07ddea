"""The sphere files a scene names in ``particles.spheres[i].file``: a CSV, or a ``particles.h5`` of a run.

Both are read through workflow/safe_read.py (opened only if a regular file,
judged on the open descriptor without blocking, bounded in size), and
judged before the work:

- a CSV (at most ``MAX_FILE_BYTES``, read whole): UTF-8 text without
  control characters; its lines counted and measured before the csv module
  splits one (at most ``MAX_CSV_LINES`` of at most ``MAX_LINE_CHARS``), so a
  file of 64 MiB of rows is refused at once and no row builds a list of
  millions of fields; LF, CRLF and CR line ends alike; numbers plain ASCII
  decimal or scientific (no ``1_0``, ``inf``, ``nan``, hex or ``١``), spaces
  and tabs around them allowed; ``fixed`` one of true/false/yes/no/1/0 in any
  ASCII case. Parsed in blocks of rows, into numpy.
- a ``particles.h5`` (at most ``MAX_H5_BYTES``, never read whole): every
  dataset it reads judged against docs/outputs.md (kind, dimensions,
  trailing shape, the same rows as ``time`` and the same spheres as
  ``particles/id``, declared size) before a byte is read, the ``rows``
  attribute an integer in [1, len(time)], and only the one row needed read
  (every gzip chunk it touches inflated with its size as bound,
  ``safe_read.h5_read``).

Every value is then checked finite and in range. A refusal is one
SceneError line naming the key, the file and (a CSV) the line.
"""

from __future__ import annotations

import csv
import gc
import re
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from ..errors import SceneError
from ..safe_read import h5_dataset, h5_read, line_number, open_hdf5, read_text, shown
from .base import MAX_COORDINATE, MAX_SPEED
from .messages import _cut, _fmt
from .particles import MAX_SPHERES

__all__ = [
    "SphereBatch",
    "read_csv_spheres",
    "read_h5_spheres",
    "CSV_COLUMNS",
    "MAX_FILE_BYTES",
    "MAX_H5_BYTES",
    "MAX_CSV_LINES",
    "MAX_LINE_CHARS",
    "MAX_H5_ROWS",
]

MAX_FILE_BYTES = 64 << 20
"""A sphere CSV of at most 64 MiB, read whole: 200 000 spheres of ten columns take about 12 MB."""
MAX_H5_BYTES = 16 << 30
"""A particles.h5 source of at most 16 GiB: never read whole (its layout, its constants, ``time`` and one
row are), so a long run's history can seed the next; what is read is bounded by the declared sizes."""
MAX_CSV_LINES = 2 * MAX_SPHERES + 1
"""Lines of a sphere CSV, blank ones included: the header, at most MAX_SPHERES rows, as many blank lines."""
MAX_LINE_CHARS = 4096
"""The longest line of a sphere CSV (its end not counted): ten numbers and a 64-character name need about 400."""
MAX_H5_ROWS = 4_000_000
"""Rows (``time``) of a particles.h5 source: 32 MB of times read to find the row nearest a time, in
16 000 of the writer's chunks (safe_read.MAX_CHUNKS_READ), about 0.6 s."""
_READ_BYTES = 128 << 20  # inflated by one read of a particles.h5 (a row of 200 000 spheres: 4.8 MB)
_BLOCK_ROWS = 16384  # CSV rows split by the csv module before they become numpy columns

CSV_COLUMNS = ("x", "y", "z", "diameter", "density", "fixed", "material", "vx", "vy", "vz")
_REQUIRED = ("x", "y", "z")
_VELOCITY = ("vx", "vy", "vz")
_FLAG_OF = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}
_BLANKS = " \t"  # stripped around a CSV cell; any other space is part of it
_BOUNDS = {  # column: (low, high, text)
    "x": (-MAX_COORDINATE, MAX_COORDINATE, "m, from -1000 to 1000"),
    "y": (-MAX_COORDINATE, MAX_COORDINATE, "m, from -1000 to 1000"),
    "z": (-MAX_COORDINATE, MAX_COORDINATE, "m, from -1000 to 1000"),
    "diameter": (1e-6, 1e3, "a diameter, m, from 1e-6 to 1000"),
    "density": (1e-3, 1e5, "a density, kg/m3, from 0.001 to 1e5"),
    "vx": (-MAX_SPEED, MAX_SPEED, "m/s, from -1000 to 1000"),
    "vy": (-MAX_SPEED, MAX_SPEED, "m/s, from -1000 to 1000"),
    "vz": (-MAX_SPEED, MAX_SPEED, "m/s, from -1000 to 1000"),
}
_NUMBER_TEXT = "a number, plain decimal or scientific (e.g. 0.01, -2.5e-3)"
_NUMBER = r"[ \t]*[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?[ \t]*"
_ONE_NUMBER = re.compile(_NUMBER)
_NUMBERS = re.compile(rf"(?:{_NUMBER}\x00)*+{_NUMBER}")  # a column joined by NUL (never in the text)


@dataclass
class SphereBatch:
    """The spheres of one source: centres and the columns it has (None: not given)."""

    position: np.ndarray
    diameter: np.ndarray | None = None
    density: np.ndarray | None = None
    fixed: np.ndarray | None = None
    material: list[str] | None = None
    initial_velocity: np.ndarray | None = None
    lines: np.ndarray | None = None  # a CSV's line of each sphere, for messages
    file_name: str = ""


def _check_range(key: str, name: str, values: np.ndarray, where: Callable[[int], str]) -> None:
    low, high, text = _BOUNDS[name]
    bad = ~((values >= low) & (values <= high))  # NaN is bad too
    if bad.any():
        row = int(np.argmax(bad))
        raise SceneError(f"{key}: got {name} {_fmt(float(values[row]))} {where(row)}; accepted: {text}")


# --------------------------------------------------------------------------- CSV


_SEPARATORS = ("\x85", "\u2028", "\u2029")  # str.splitlines breaks lines there, the csv module does not


def _lines(key: str, path: Path, text: str) -> list[str]:
    """The lines of a CSV's text, ends kept, for the csv module: counted in C (at most MAX_CSV_LINES) and
    measured (each at most MAX_LINE_CHARS) before the csv module splits one into fields."""
    count = line_number(text, len(text)) - (text.endswith(("\n", "\r")))
    if count > MAX_CSV_LINES:
        raise SceneError(
            f"{key}: got {shown(path)}, a CSV of {count} lines; accepted: at most {MAX_SPHERES} rows "
            f"(at most {MAX_CSV_LINES} lines with the header and blank lines)"
        )
    for separator in _SEPARATORS:
        at = text.find(separator)
        if at >= 0:
            line = line_number(text, at)
            raise SceneError(
                f"{key}: got {shown(path)}, which holds the character U+{ord(separator):04X} on line {line}; "
                f"accepted: a sphere CSV file, lines ended by LF, CRLF or CR"
            )
    lines = text.splitlines(keepends=True)
    lengths = np.fromiter(map(len, lines), dtype=np.int64, count=len(lines))
    if lengths.size and lengths.max() > MAX_LINE_CHARS + 2:
        number = int(np.argmax(lengths > MAX_LINE_CHARS + 2))
        raise SceneError(
            f"{key}: got {shown(path)}, a line of {len(lines[number].rstrip(chr(10) + chr(13)))} characters "
            f"(line {number + 1}); accepted: a sphere CSV, lines of at most {MAX_LINE_CHARS} characters"
        )
    return lines


def _header(key: str, rows: csv.reader, file: str) -> list[str]:
    header = [name.strip(_BLANKS) for name in next(rows, [])]
    unknown = [name for name in header if name not in CSV_COLUMNS]
    if unknown or len(set(header)) != len(header) or not all(name in header for name in _REQUIRED):
        got = f"column {_fmt(unknown[0])}" if unknown else f"header {_fmt(header)}"
        raise SceneError(
            f"{key}: got {got} in {file}; accepted: a header line of distinct columns from "
            f"{', '.join(CSV_COLUMNS)}, with x, y and z (vx, vy, vz all or none)"
        )
    given_velocity = [name in header for name in _VELOCITY]
    if any(given_velocity) and not all(given_velocity):
        raise SceneError(f"{key}: got {_fmt(header)} in {file}; accepted: vx, vy and vz together or none")
    return header


def _numbers(key: str, name: str, cells: tuple[str, ...], lines: list[int], file: str) -> np.ndarray:
    """A column of plain ASCII numbers (the whole column matched at once; a cell named if not)."""
    if not _NUMBERS.fullmatch("\x00".join(cells)):
        row = next(i for i, cell in enumerate(cells) if not _ONE_NUMBER.fullmatch(cell))
        raise SceneError(
            f"{key}: got {name} {_fmt(cells[row].strip(_BLANKS))} on line {lines[row]} of {file}; "
            f"accepted: {_NUMBER_TEXT}"
        )
    return np.fromiter(map(float, cells), dtype=float, count=len(cells))  # float() takes what matched


def _flags(key: str, cells: tuple[str, ...], lines: list[int], file: str) -> np.ndarray:
    """A fixed column: true/false, yes/no, 1/0 in any ASCII case (``İ`` or ``ſ`` are not letters of them)."""
    found = list(map(_FLAG_OF.get, cells))
    if None in found:
        found = [_FLAG_OF.get(cell.strip(_BLANKS).lower()) if cell.isascii() else None for cell in cells]
    if None in found:
        row = found.index(None)
        raise SceneError(
            f"{key}: got fixed {_fmt(cells[row].strip(_BLANKS))} on line {lines[row]} of {file}; "
            f"accepted: true or false (1 or 0, yes or no, any case)"
        )
    return np.array(found, dtype=bool)


def _blocks(key: str, rows: csv.reader, width: int, file: str):
    """Blocks of at most _BLOCK_ROWS (rows, their line numbers): blank lines skipped, every other row
    ``width`` fields (a row of only empty cells counts as blank)."""
    kept: list[list[str]] = []
    lines: list[int] = []
    try:
        for row in rows:
            if len(row) == width and row[0].strip(_BLANKS):  # the common row, judged in one call
                kept.append(row)
                lines.append(rows.line_num)
                if len(kept) == _BLOCK_ROWS:
                    yield kept, lines
                    kept, lines = [], []
                continue
            if not row or (len(row) in (1, width) and not any(cell.strip(_BLANKS) for cell in row)):
                continue
            if len(row) != width:
                raise SceneError(
                    f"{key}: got {len(row)} fields on line {rows.line_num} of {file}; accepted: "
                    f"{width}, one per header column"
                )
            kept.append(row)
            lines.append(rows.line_num)
            if len(kept) == _BLOCK_ROWS:
                yield kept, lines
                kept, lines = [], []
    except csv.Error as error:
        raise SceneError(
            f"{key}: got a line the csv module cannot split (line {rows.line_num} of {file}: "
            f"{_cut(str(error), 60)}); accepted: a sphere CSV, one short field per column"
        ) from None
    if kept:
        yield kept, lines


@contextmanager
def _collector_paused() -> Iterator[None]:
    """The cyclic garbage collector paused while rows become lists: it would rescan the growing heap of
    rows again and again (half the time of 200 000 rows), and nothing here makes a cycle."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def read_csv_spheres(key: str, path: Path) -> SphereBatch:
    """Spheres from a CSV with a header naming its columns (``CSV_COLUMNS``; x, y, z required)."""
    with _collector_paused():
        return _read_csv(key, path)


def _read_csv(key: str, path: Path) -> SphereBatch:
    text = read_text(path, key, MAX_FILE_BYTES, "a sphere CSV file")
    file = _cut(path.name, 60)
    rows = csv.reader(_lines(key, path, text), strict=True)
    try:
        header = _header(key, rows, file)
    except csv.Error as error:
        raise SceneError(
            f"{key}: got a header line the csv module cannot split ({_cut(str(error), 60)}) in {file}; "
            f"accepted: a header line of distinct columns from {', '.join(CSV_COLUMNS)}"
        ) from None
    numeric = [name for name in header if name not in ("fixed", "material")]
    numbers: dict[str, list[np.ndarray]] = {name: [] for name in numeric}
    flags: list[np.ndarray] = []
    materials: list[str] = []
    all_lines: list[int] = []
    for kept, lines in _blocks(key, rows, len(header), file):
        if len(all_lines) + len(lines) > MAX_SPHERES:
            raise SceneError(f"{key}: got more than {MAX_SPHERES} rows in {file}; accepted: at most {MAX_SPHERES}")
        columns = dict(zip(header, zip(*kept)))
        for name in numeric:
            numbers[name].append(_numbers(key, name, columns[name], lines, file))
        if "fixed" in columns:
            flags.append(_flags(key, columns["fixed"], lines, file))
        if "material" in columns:
            names = columns["material"]
            joined = "".join(names)
            padded = " " in joined or "\t" in joined
            materials.extend([cell.strip(_BLANKS) for cell in names] if padded else names)
        all_lines.extend(lines)
    if not all_lines:
        raise SceneError(f"{key}: got no rows in {file}; accepted: at least one sphere after the header")
    line_numbers = np.array(all_lines, dtype=np.int64)
    joined = {name: np.concatenate(parts) for name, parts in numbers.items()}
    for name, values in joined.items():
        _check_range(key, name, values, lambda row: f"on line {int(line_numbers[row])} of {file}")
    batch = SphereBatch(position=np.stack([joined[a] for a in _REQUIRED], axis=1))
    batch.diameter = joined.get("diameter")
    batch.density = joined.get("density")
    if "vx" in joined:
        batch.initial_velocity = np.stack([joined[a] for a in _VELOCITY], axis=1)
    if flags:
        batch.fixed = np.concatenate(flags)
    if "material" in header:
        batch.material = materials
    batch.lines, batch.file_name = line_numbers, file
    return batch


# --------------------------------------------------------------------------- particles.h5

_H5_WHAT = "a particles.h5 written by entrain (docs/outputs.md)"


def _rows_written(key: str, path: Path, history, count: int) -> int:
    """The ``rows`` attribute (absent: every row of ``time``), an integer in [1, count]."""
    import h5py  # deferred: h5py

    if count == 0:
        raise SceneError(f"{key}: got {shown(path)}, whose time has no rows; accepted: {_H5_WHAT}, at least one row")
    try:
        if not h5py.h5a.exists(history.id, b"rows"):
            value = count
        else:
            attribute = h5py.h5a.open(history.id, b"rows")  # its shape and kind judged before it is read
            given = attribute.shape in ((), (1,)) and attribute.dtype.kind in "iu"
            value = history.attrs["rows"] if given else None
    except (OSError, KeyError, ValueError, TypeError, RuntimeError):
        value = None
    if value is None:
        raise SceneError(
            f"{key}: got {shown(path)}, whose rows attribute is not one integer; accepted: {_H5_WHAT}, "
            f"rows an integer from 1 to the length of time"
        )
    rows = int(np.asarray(value).reshape(-1)[0])
    if not 1 <= rows <= count:
        raise SceneError(
            f"{key}: got {shown(path)}, whose rows attribute is {rows}; accepted: {_H5_WHAT}, at least one "
            f"written row, rows from 1 to {count} (the length of time)"
        )
    return rows


def _layout(key: str, path: Path, history) -> tuple[Any, int, dict[str, Any]]:
    """The datasets a source reads, judged against docs/outputs.md before a byte of them is read:
    ``time``, its written rows, and the per-sphere datasets by name (``radius`` ... ``velocity``)."""

    def dataset(name: str, ndim: int, kinds: str, values: int, trailing: tuple[int, ...] = ()):
        # declared at most `values` items of at most 16 bytes (float128 is the widest float)
        return h5_dataset(history, name, key, path, _H5_WHAT, ndim=ndim, dtype=kinds, trailing=trailing,
                          max_bytes=values * 16)

    times = dataset("time", 1, "f", MAX_H5_ROWS)
    count = int(times.shape[0])
    if count > MAX_H5_ROWS:
        raise SceneError(f"{key}: got {shown(path)}, whose time has {count} rows; accepted: {_H5_WHAT}, at most "
                         f"{MAX_H5_ROWS} rows")
    rows = _rows_written(key, path, history, count)
    spheres = int(dataset("particles/id", 1, "iu", MAX_SPHERES).shape[0])
    if not 1 <= spheres <= MAX_SPHERES:
        raise SceneError(
            f"{key}: got {spheres} spheres in {shown(path)}; accepted: {_H5_WHAT} with 1 to {MAX_SPHERES} spheres"
        )
    found = {name: dataset(f"particles/{name}", 1, kinds, spheres)
             for name, kinds in (("radius", "f"), ("density", "f"), ("fixed", "biu"))}
    found.update({name: dataset(f"particles/{name}", 3, "f", count * spheres * 3, (3,))
                  for name in ("position", "velocity")})
    for name, each in found.items():
        expected = (spheres,) if each.ndim == 1 else (count, spheres, 3)
        if each.shape != expected:
            raise SceneError(
                f"{key}: got {shown(path)}, whose particles/{name} has the shape {each.shape}; accepted: "
                f"{_H5_WHAT}, particles/{name} of shape {expected} (time's rows, particles/id's spheres)"
            )
    return times, rows, found


def read_h5_spheres(key: str, path: Path, time: float | None, with_velocity: bool) -> SphereBatch:
    """The spheres of an entrain ``particles.h5`` at the written row nearest ``time`` (None: the last).

    Positions from that row, diameters, densities and fixed flags from the
    file's constants; with ``with_velocity`` (a DEM backend) the row's
    velocities become the initial velocities. Only the datasets named here
    are read (older files lack some of the others).
    """
    file = _cut(path.name, 60)
    with open_hdf5(path, key, MAX_H5_BYTES, _H5_WHAT) as history:
        times_set, rows, found = _layout(key, path, history)

        def read(dataset, selection=slice(None)) -> np.ndarray:
            return h5_read(dataset, key, path, _H5_WHAT, selection, max_bytes=_READ_BYTES)

        times = np.asarray(read(times_set, slice(0, rows)), dtype=float)
        if not np.isfinite(times).all() or (np.diff(times) <= 0).any():
            raise SceneError(
                f"{key}: got {shown(path)}, whose time is not finite and increasing over its {rows} written "
                f"rows; accepted: {_H5_WHAT}"
            )
        row = rows - 1 if time is None else int(np.argmin(np.abs(times - time)))
        batch = SphereBatch(position=np.asarray(read(found["position"], row), dtype=float))
        with np.errstate(over="ignore"):  # a radius past 1e308 doubles to inf, refused below
            batch.diameter = 2.0 * np.asarray(read(found["radius"]), dtype=float)
        batch.density = np.asarray(read(found["density"]), dtype=float)
        fixed = read(found["fixed"])
        if fixed.dtype.kind != "b" and not np.isin(fixed, (0, 1)).all():
            raise SceneError(
                f"{key}: got {shown(path)}, whose particles/fixed holds values other than 0 and 1; accepted: "
                f"{_H5_WHAT}, particles/fixed bool (or 0/1)"
            )
        batch.fixed = fixed.astype(bool)
        if with_velocity:
            batch.initial_velocity = np.asarray(read(found["velocity"], row), dtype=float)

    def where(sphere: int) -> str:
        return f"for sphere index {sphere} of {file} (row {row})"

    for axis, name in enumerate("xyz"):
        _check_range(key, name, batch.position[:, axis], where)
    _check_range(key, "diameter", batch.diameter, where)
    _check_range(key, "density", batch.density, where)
    if batch.initial_velocity is not None:
        for axis, name in enumerate(_VELOCITY):
            _check_range(key, name, batch.initial_velocity[:, axis], where)
    batch.file_name = file
    return batch
