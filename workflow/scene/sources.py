"""The spheres of a scene, from its ``particles.spheres`` sources into one ParticleArrays.

Each source gives centres and, where it has them, per-sphere columns (a
CSV's diameter column, a generator's diameters); every property a source
lacks comes from the source's own keys, then from ``particles.defaults``.
Refusals are one SceneError line naming the source (and the file's line).
Runs once, at load time; the work is O(spheres) in numpy, apart from the
reading of a CSV's text.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import SceneError
from .arrays import DEM_MOVED, ParticleArrays
from .base import MAX_COORDINATE, MAX_SPEED
from .generators import lattice_centres, random_spheres
from .messages import _cut, _fmt
from .motions import FixedMotion
from .particles import (
    MAX_SPHERES,
    FileSpheres,
    InlineSphere,
    LatticeSpheres,
    RandomSpheres,
    _Properties,
    _source_kind,
)

if TYPE_CHECKING:
    from .models import Scene

__all__ = ["build_particles", "read_csv_spheres", "read_h5_spheres", "CSV_COLUMNS", "MAX_FILE_BYTES"]

MAX_FILE_BYTES = 64 << 20
"""A sphere file (CSV or HDF5) of at most 64 MiB: 200 000 spheres take about 12 MB of CSV."""

CSV_COLUMNS = ("x", "y", "z", "diameter", "density", "fixed", "material", "vx", "vy", "vz")
_REQUIRED = ("x", "y", "z")
_VELOCITY = ("vx", "vy", "vz")
_TRUE, _FALSE = ("true", "1", "yes"), ("false", "0", "no")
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


@dataclass
class _Batch:
    """The spheres of one source: centres and the columns it has (None: not given)."""

    position: np.ndarray
    diameter: np.ndarray | None = None
    density: np.ndarray | None = None
    fixed: np.ndarray | None = None
    material: list[str] | None = None
    initial_velocity: np.ndarray | None = None
    lines: np.ndarray | None = None  # a file's line of each sphere, for messages
    file_name: str = ""


# --------------------------------------------------------------------------- files


def _check_file(key: str, path: Path) -> None:
    """A file there, of at most MAX_FILE_BYTES (stat only); one line if not."""
    try:
        status = path.stat()
    except OSError as error:
        raise SceneError(
            f"{key}: got {_fmt(str(path))}; accepted: a readable file ({_cut(error.strerror or str(error), 60)})"
        ) from None
    if status.st_size > MAX_FILE_BYTES:
        raise SceneError(f"{key}: got a file of {status.st_size} bytes; accepted: at most {MAX_FILE_BYTES} bytes")


def _file_text(key: str, path: Path) -> bytes:
    _check_file(key, path)
    try:
        return path.read_bytes()
    except OSError as error:
        raise SceneError(f"{key}: got {_fmt(str(path))}; accepted: a readable file ({_cut(str(error), 60)})") from None


def _check_range(key: str, name: str, values: np.ndarray, lines: np.ndarray, file: str) -> None:
    low, high, text = _BOUNDS[name]
    bad = ~((values >= low) & (values <= high))  # NaN is bad too
    if bad.any():
        row = int(np.argmax(bad))
        raise SceneError(
            f"{key}: got {name} {_fmt(float(values[row]))} on line {int(lines[row])} of {_cut(file, 60)}; "
            f"accepted: {text}"
        )


def read_csv_spheres(key: str, path: Path) -> _Batch:
    """Spheres from a CSV with a header naming its columns (``CSV_COLUMNS``; x, y, z required)."""
    data = _file_text(key, path)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise SceneError(f"{key}: got a file that is not UTF-8 text; accepted: a CSV file") from None
    rows = csv.reader(io.StringIO(text))
    header = [name.strip() for name in next(rows, [])]
    file = path.name
    unknown = [name for name in header if name not in CSV_COLUMNS]
    if unknown or len(set(header)) != len(header) or not all(name in header for name in _REQUIRED):
        got = f"column {_fmt(unknown[0])}" if unknown else f"header {_fmt(header)}"
        raise SceneError(
            f"{key}: got {got} in {_cut(file, 60)}; accepted: a header line of distinct columns from "
            f"{', '.join(CSV_COLUMNS)}, with x, y and z (vx, vy, vz all or none)"
        )
    given_velocity = [name in header for name in _VELOCITY]
    if any(given_velocity) and not all(given_velocity):
        raise SceneError(f"{key}: got {_fmt(header)} in {_cut(file, 60)}; accepted: vx, vy and vz together or none")
    columns: dict[str, list[str]] = {name: [] for name in header}
    lines: list[int] = []
    for number, row in enumerate(rows, start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise SceneError(
                f"{key}: got {len(row)} fields on line {number} of {_cut(file, 60)}; accepted: "
                f"{len(header)}, one per header column"
            )
        if len(lines) >= MAX_SPHERES:
            raise SceneError(f"{key}: got more than {MAX_SPHERES} rows in {_cut(file, 60)}; accepted: at most {MAX_SPHERES}")
        for name, cell in zip(header, row):
            columns[name].append(cell.strip())
        lines.append(number)
    if not lines:
        raise SceneError(f"{key}: got no rows in {_cut(file, 60)}; accepted: at least one sphere after the header")
    line_numbers = np.array(lines)
    numbers: dict[str, np.ndarray] = {}
    for name in header:
        if name in ("fixed", "material"):
            continue
        try:
            numbers[name] = np.array(columns[name], dtype=float)
        except ValueError:
            for line, cell in zip(lines, columns[name]):
                try:
                    float(cell)
                except ValueError:
                    raise SceneError(
                        f"{key}: got {name} {_fmt(cell)} on line {line} of {_cut(file, 60)}; accepted: "
                        f"a number"
                    ) from None
        _check_range(key, name, numbers[name], line_numbers, file)
    batch = _Batch(position=np.stack([numbers[a] for a in _REQUIRED], axis=1))
    batch.diameter = numbers.get("diameter")
    batch.density = numbers.get("density")
    if all(given_velocity):
        batch.initial_velocity = np.stack([numbers[a] for a in _VELOCITY], axis=1)
    if "fixed" in header:
        flags = np.char.lower(np.array(columns["fixed"], dtype=str))
        bad = ~np.isin(flags, _TRUE + _FALSE)
        if bad.any():
            row = int(np.argmax(bad))
            raise SceneError(
                f"{key}: got fixed {_fmt(columns['fixed'][row])} on line {lines[row]} of {_cut(file, 60)}; "
                f"accepted: true or false (1 or 0)"
            )
        batch.fixed = np.isin(flags, _TRUE)
    if "material" in header:
        batch.material = columns["material"]
    batch.lines, batch.file_name = line_numbers, _cut(file, 60)
    return batch


def read_h5_spheres(key: str, path: Path, time: float | None, with_velocity: bool) -> _Batch:
    """The spheres of an entrain ``particles.h5`` at the written row nearest ``time`` (None: the last).

    Positions from that row, diameters, densities and fixed flags from the
    file's constants; with ``with_velocity`` (a DEM backend) the row's
    velocities become the initial velocities.
    """
    import h5py

    _check_file(key, path)  # there and not too large; h5py's errors below say unreadable
    try:
        with h5py.File(path, "r") as history:
            # the rows written (its "rows" attribute: a killed run's file holds allocated rows past it)
            rows = int(history.attrs.get("rows", history["time"].shape[0]))
            times = np.asarray(history["time"][:rows], dtype=float)
            if not len(times):
                raise SceneError(f"{key}: got a particles.h5 with no rows; accepted: one with at least one written step")
            row = len(times) - 1 if time is None else int(np.argmin(np.abs(times - time)))
            batch = _Batch(position=np.asarray(history["particles/position"][row], dtype=float).reshape(-1, 3))
            batch.diameter = 2.0 * np.asarray(history["particles/radius"][:], dtype=float)
            batch.density = np.asarray(history["particles/density"][:], dtype=float)
            batch.fixed = np.asarray(history["particles/fixed"][:], dtype=bool)
            if with_velocity:
                batch.initial_velocity = np.asarray(history["particles/velocity"][row], dtype=float).reshape(-1, 3)
    except SceneError:
        raise
    except (OSError, KeyError, ValueError, TypeError) as error:
        raise SceneError(
            f"{key}: got {_fmt(path.name)}; accepted: a particles.h5 written by entrain (time, "
            f"particles/position, radius, density, fixed) ({_cut(str(error), 60)})"
        ) from None
    count = len(batch.position)
    if count > MAX_SPHERES or not all(len(a) == count for a in (batch.diameter, batch.density, batch.fixed)):
        raise SceneError(f"{key}: got {count} spheres in {_fmt(path.name)}; accepted: 1 to {MAX_SPHERES}, every dataset alike")
    lines = np.arange(count)
    for name, values in (("x", batch.position[:, 0]), ("y", batch.position[:, 1]), ("z", batch.position[:, 2]),
                         ("diameter", batch.diameter), ("density", batch.density)):
        _check_range(key, name, values, lines, f"{path.name} (line: sphere index)")
    return batch


# --------------------------------------------------------------------------- sources


def _generated(index: int, source: LatticeSpheres | RandomSpheres, scene: Scene, diameter: float | None) -> _Batch:
    spec = source.lattice if isinstance(source, LatticeSpheres) else source.random
    kind = "lattice" if isinstance(source, LatticeSpheres) else "random"
    key = f"particles.spheres[{index}].{kind}"
    low, high = np.array(spec.box.min, dtype=float), np.array(spec.box.max, dtype=float)
    if isinstance(source, RandomSpheres) and spec.diameter_range is not None:
        diameter = None
    elif diameter is None:
        raise SceneError(
            f"particles.spheres[{index}].diameter: got nothing; accepted: a diameter, m, here or in "
            f"particles.defaults (the {kind} needs one)"
        )
    try:
        if isinstance(source, LatticeSpheres):
            spacing = None if spec.spacing is None else np.broadcast_to(np.asarray(spec.spacing, dtype=float), (3,))
            counts = None if spec.counts is None else np.asarray(spec.counts, dtype=np.int64)
            centres = lattice_centres(low, high, diameter, spacing, counts, spec.jitter, spec.seed, MAX_SPHERES)
            return _Batch(position=centres)
        domain = scene.domain
        whole = np.isclose(low, domain.min, rtol=0, atol=1e-12) & np.isclose(high, domain.max, rtol=0, atol=1e-12)
        periodic = np.array(domain.periodic, dtype=bool) & whole
        centres, diameters = random_spheres(
            low, high, periodic, spec.solid_fraction, spec.count, diameter, spec.diameter_range, spec.seed,
            MAX_SPHERES,
        )
    except ValueError as error:
        what = "solid_fraction" if isinstance(source, RandomSpheres) and spec.solid_fraction is not None else (
            "count" if isinstance(source, RandomSpheres) else ("spacing" if spec.spacing is not None else "counts"))
        value = getattr(spec, what)
        raise SceneError(f"{key}.{what}: got {_fmt(value)}; accepted: {error}") from None
    return _Batch(position=centres, diameter=diameters if spec.diameter_range is not None else None)


def _batch(index: int, source: _Properties, scene: Scene) -> _Batch:
    defaults = scene.particles.defaults
    if isinstance(source, InlineSphere):
        return _Batch(position=np.array([source.position], dtype=float))
    if isinstance(source, FileSpheres):
        key = f"particles.spheres[{index}].file"
        path = Path(source.file)
        if path.suffix.lower() == ".csv":
            return read_csv_spheres(key, path)
        return read_h5_spheres(key, path, source.time, scene.dem.moves_particles)
    diameter = source.diameter if source.diameter is not None else defaults.diameter
    return _generated(index, source, scene, diameter)


def _resolved(name: str, batch_column: Any, source: _Properties, defaults: _Properties, fallback: Any) -> Any:
    if batch_column is not None:
        return batch_column
    for holder in (source, defaults):
        value = getattr(holder, name)
        if value is not None:
            return value
    return fallback


def _refuse_missing(index: int, name: str, what: str) -> None:
    raise SceneError(
        f"particles.spheres[{index}].{name}: got nothing; accepted: {what} for every sphere, in the "
        f"sphere, its source or particles.defaults"
    )


def build_particles(scene: Scene) -> ParticleArrays:
    """Every sphere of ``scene`` as arrays (ids 0..N-1 in source order)."""
    spec = scene.particles
    defaults = spec.defaults
    names = list(spec.materials)
    moved_by_dem = scene.dem.moves_particles
    still = FixedMotion()
    motions: list[Any] = []
    motion_of: dict[int, int] = {}
    parts: dict[str, list[np.ndarray]] = {k: [] for k in (
        "position", "diameter", "density", "fixed", "initial_velocity", "material", "motion", "source", "row")}
    kinds: list[str] = []
    total = 0
    for index, source in enumerate(spec.spheres):
        batch = _batch(index, source, scene)
        count = len(batch.position)
        total += count
        if total > MAX_SPHERES:
            raise SceneError(
                f"particles.spheres[{index}]: got {total} spheres so far; accepted: at most {MAX_SPHERES} in a scene"
            )
        kinds.append(_source_kind(source))
        diameter = _resolved("diameter", batch.diameter, source, defaults, None)
        if diameter is None:
            _refuse_missing(index, "diameter", "a diameter, m")
        density = _resolved("density", batch.density, source, defaults, None)
        if density is None:
            _refuse_missing(index, "density", "a density, kg/m3")
        fixed = np.broadcast_to(np.asarray(_resolved("fixed", batch.fixed, source, defaults, False), dtype=bool), (count,))
        velocity = np.broadcast_to(
            np.asarray(_resolved("initial_velocity", batch.initial_velocity, source, defaults, (0.0, 0.0, 0.0)),
                       dtype=float), (count, 3))
        material = _resolved("material", batch.material, source, defaults, spec.default_material)
        if isinstance(material, list):
            lookup = {name: i for i, name in enumerate(names)}
            material_index = np.array([lookup.get(name, -1) for name in material], dtype=np.int64)
            if (material_index < 0).any():
                row = int(np.argmax(material_index < 0))
                raise SceneError(
                    f"particles.spheres[{index}].file: got material {_fmt(material[row])} on line "
                    f"{int(batch.lines[row])} of {batch.file_name}; accepted: a name in particles.materials "
                    f"({', '.join(names)})"
                )
        else:
            material_index = np.full(count, names.index(material), dtype=np.int64)
        motion = source.motion if source.motion is not None else defaults.motion
        motion_key = f"particles.spheres[{index}].motion" if source.motion is not None else "particles.defaults.motion"
        if moved_by_dem:
            if motion is not None:
                raise SceneError(
                    f"{motion_key}: got {_fmt(motion.model_dump(mode='json'))}; accepted: null with dem.backend "
                    f"{scene.dem.backend} (the DEM moves the spheres; initial_velocity sets their velocity at t = 0)"
                )
            motion_index = np.full(count, DEM_MOVED, dtype=np.int64)
        else:
            motion = still if motion is None else motion
            if motion.kind != "fixed" and fixed.any():
                raise SceneError(
                    f"{motion_key}: got kind {motion.kind} for a fixed sphere of particles.spheres[{index}]; "
                    f"accepted: kind fixed (or no motion) with fixed: true"
                )
            if id(motion) not in motion_of:
                motion_of[id(motion)] = len(motions)
                motions.append(motion)
            motion_index = np.full(count, motion_of[id(motion)], dtype=np.int64)
            fixed = fixed | (motion.kind == "fixed")
        parts["position"].append(batch.position)
        parts["diameter"].append(np.broadcast_to(np.asarray(diameter, dtype=float), (count,)))
        parts["density"].append(np.broadcast_to(np.asarray(density, dtype=float), (count,)))
        parts["fixed"].append(fixed)
        parts["initial_velocity"].append(velocity)
        parts["material"].append(material_index)
        parts["motion"].append(motion_index)
        parts["source"].append(np.full(count, index, dtype=np.int64))
        parts["row"].append(np.arange(count, dtype=np.int64))
    empty = {"position": np.empty((0, 3)), "initial_velocity": np.empty((0, 3)), "fixed": np.empty(0, bool)}
    joined = {
        key: np.concatenate(value) if value else empty.get(key, np.empty(0, np.int64 if key in
                                                                          ("material", "motion", "source", "row") else float))
        for key, value in parts.items()
    }
    return ParticleArrays(
        id=np.arange(total, dtype=np.int64),
        position=joined["position"].astype(float).reshape(-1, 3),
        diameter=joined["diameter"].astype(float),
        density=joined["density"].astype(float),
        fixed=joined["fixed"].astype(bool),
        initial_velocity=joined["initial_velocity"].astype(float).reshape(-1, 3),
        material=joined["material"],
        materials=tuple(spec.materials.values()),
        material_names=tuple(names),
        motion=joined["motion"],
        motions=tuple(motions),
        source=joined["source"],
        source_row=joined["row"],
        source_kinds=tuple(kinds),
    )
