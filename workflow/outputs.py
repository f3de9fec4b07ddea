"""What a run leaves behind for analysis: ``particles.h5``, the ``.vtp`` series, ``summary.json``.

``docs/outputs.md`` describes the run directory and every dataset. In short:

- ``ParticleHistory`` appends one record per fluid step to ``particles.h5``
  (time t(n), step n, and per particle its state at t(n) and the
  hydrodynamic load of step n) and flushes it, so the file stays readable up
  to the last completed step if the run fails. The file carries its units,
  the resolved scene and the software versions as attributes.
- ``ParticleSeries`` writes ``particles/particles_<step>.vtp`` (points with
  radius, velocity, force... as point data) and keeps ``particles.pvd`` listing
  them with their times, for ParaView next to ``case/case.foam``.
- ``write_summary`` writes ``summary.json`` atomically.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import platform
import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING
from xml.sax.saxutils import quoteattr

import numpy as np

from workflow.exchange import HydroForces, ParticleStates
from workflow.errors import SceneError
from workflow.safe_read import UnreadableFile, h5_dataset, load_npz, open_hdf5, shown

if TYPE_CHECKING:
    import h5py
    from workflow.scene import ParticleArrays, Scene

__all__ = [
    "CHUNK_ROWS",
    "COMPRESSION",
    "UNITS",
    "HISTORY_TAIL",
    "ParticleHistory",
    "load_tail",
    "chunk_shape",
    "written_rows",
    "ParticleSeries",
    "software_versions",
    "write_summary",
]

UNITS = {
    "time": "s",
    "step": "1",
    "time_step": "s",
    "courant": "1",
    "particles/id": "1",
    "particles/radius": "m",
    "particles/density": "kg/m^3",
    "particles/fixed": "1",
    "particles/position": "m",
    "particles/velocity": "m/s",
    "particles/angular_velocity": "rad/s",
    "particles/hydro_force": "N",
    "particles/hydro_torque": "N m",
    "particles/slip_rms": "m/s",
    "particles/probe_velocity": "m/s",
}
"""Unit of every dataset of ``particles.h5`` (also each dataset's ``units`` attribute)."""

_VECTORS = ("position", "velocity", "angular_velocity", "hydro_force", "hydro_torque", "probe_velocity")
_PER_STEP = (
    "time", "step", "time_step", "courant",
    "particles/position", "particles/velocity", "particles/angular_velocity",
    "particles/hydro_force", "particles/hydro_torque", "particles/probe_velocity", "particles/slip_rms",
)
_FILTERS = {
    "gzip": {"compression": "gzip", "compression_opts": 4, "shuffle": True},
    "lzf": {"compression": "lzf", "shuffle": True},
    None: {},
}
COMPRESSION = "gzip"
"""The filter of ``particles.h5``'s per-step datasets (``docs/outputs.md`` says why)."""
CHUNK_ROWS = 4
"""Rows per chunk and per growth block of ``particles.h5`` (fewer for very many spheres)."""
_CHUNK_BYTES = 1 << 16  # a vector chunk: 64 KiB
_BAND_BYTES = 4 << 20  # one band of rows across every sphere, per vector dataset: at most 4 MiB
_COPY_BYTES = 64 << 20  # rows copied at a time when particles.h5 is rebuilt (ParticleHistory.rebuild)
_HISTORY_MAX_BYTES = 1 << 40
"""particles.h5 as a resume reads it: HDF5 reads only the rows asked for, of datasets whose layout
and declared size were judged first (``safe_read.h5_dataset``); the bound is against a device."""
HISTORY_TAIL = "particles-tail.npz"
"""A checkpoint's copy of the rows of ``particles.h5`` a kill mid-write can damage (``ParticleHistory.save_tail``)."""
_OPENFOAM_BASHRC = Path("/usr/share/openfoam/etc/bashrc")


def _openfoam_version() -> str:
    project_dir = os.environ.get("WM_PROJECT_DIR")
    bashrc = Path(project_dir) / "etc" / "bashrc" if project_dir else _OPENFOAM_BASHRC
    try:
        found = re.search(r"WM_PROJECT_VERSION=(\S+)", bashrc.read_text(errors="replace"))
    except OSError:
        found = None
    return found.group(1) if found else "unknown"


def software_versions() -> dict[str, str]:
    """Versions of the software that produced a run."""
    try:
        entrain = importlib.metadata.version("entrain")
    except importlib.metadata.PackageNotFoundError:
        entrain = "unknown"
    import h5py  # deferred: h5py is a tenth of the import time of ``entrain check``, which writes no run

    return {
        "entrain": entrain,
        "openfoam": _openfoam_version(),
        "h5py": h5py.__version__,
        "hdf5": h5py.version.hdf5_version,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


class ParticleHistory:
    """``particles.h5``: one row per written fluid step, flushed as it is written.

    ``ParticleHistory(path, scene, particles)`` creates the file with the
    per-sphere constants of ``particles`` (the scene's ParticleArrays,
    ``derive(scene).particles``); ``append(step, time, states,
    forces)`` adds a row; ``close()`` (or the ``with`` block) finishes it.

    The per-step datasets are compressed (``COMPRESSION``) in chunks of
    ``chunk_rows`` rows by ``chunk_spheres`` spheres: an append touches one
    band of chunks (O(spheres)), kept whole in the chunk cache, and one
    sphere's history is read from its own column of chunks. The datasets grow
    in blocks of ``chunk_rows`` rows; the root attribute ``rows`` counts the
    rows written (``written_rows``), and ``close()`` trims the datasets to it.
    """

    def __init__(
        self, path: Path, scene: Scene, particles: ParticleArrays, compression: str | None = COMPRESSION,
        chunk_rows: int = CHUNK_ROWS,
    ) -> None:
        self.path = Path(path)
        self.count = int(particles.count)
        self.steps_written = 0
        self.chunk_rows, self.chunk_spheres = chunk_shape(self.count, chunk_rows)
        self._capacity = 0
        band = self.chunk_rows * self.count * 3 * 8  # the bytes of one band of a vector dataset
        import h5py  # deferred: see software_versions

        self._file = h5py.File(
            self.path, "w", rdcc_nbytes=max(1 << 20, 2 * band), rdcc_nslots=10007, rdcc_w0=1.0
        )
        root = self._file
        root.attrs["scene"] = scene.to_yaml()
        root.attrs["units"] = json.dumps(UNITS)
        root.attrs["software"] = json.dumps(software_versions())
        root.attrs["description"] = (
            "entrain particle history: per written fluid step n, the particle states at its "
            "end time t(n) and the hydrodynamic load of step n"
        )
        root.attrs["rows"] = 0
        self._filters = _FILTERS[compression]
        scalar_chunk = (self.chunk_rows * 64,)
        for name, dtype in (("time", np.float64), ("step", np.int64), ("time_step", np.float64),
                            ("courant", np.float64)):
            self._create(name, (0,), (None,), dtype, scalar_chunk)
        self._last_time = 0.0
        constants = {
            "id": np.asarray(particles.id, dtype=np.int64),
            "radius": np.asarray(particles.radius, dtype=np.float64),
            "density": np.asarray(particles.density, dtype=np.float64),
            "fixed": np.asarray(particles.fixed, dtype=bool),
        }
        for name, values in constants.items():
            dataset = root.create_dataset(f"particles/{name}", data=values)
            dataset.attrs["units"] = UNITS[f"particles/{name}"]
        rows, spheres = self.chunk_rows, self.chunk_spheres
        # a flow without spheres: (rows, 0) datasets; HDF5 wants chunks of at least 1, which a
        # fixed width of 0 cannot hold, so that width is left unbounded there
        width = self.count if self.count else None
        for name in _VECTORS:
            self._create(
                f"particles/{name}", (0, self.count, 3), (None, width, 3), np.float64, (rows, spheres, 3)
            )
        self._create("particles/slip_rms", (0, self.count), (None, width), np.float64, (rows, spheres))
        self._datasets = [root[name] for name in _PER_STEP]
        self._file.flush()

    @classmethod
    def resume(cls, path: Path, rows: int, scene: Scene) -> ParticleHistory:
        """Reopen the ``particles.h5`` of a resumed run, cut to its first ``rows`` rows (those of
        the checkpoint); the ``scene`` attribute becomes ``scene``'s (its end_time may have grown)."""
        import h5py  # deferred: see software_versions

        self = cls.__new__(cls)
        self.path = Path(path)
        self._file = h5py.File(self.path, "r+")
        root = self._file
        have = written_rows(root)
        if have < rows:
            self._file.close()
            raise ValueError(f"{path}: {have} rows; the checkpoint needs {rows}")
        self.count = int(root["particles/id"].shape[0])
        self._datasets = [root[name] for name in _PER_STEP]
        self.chunk_rows = int(self._datasets[0].chunks[0]) // 64 if self._datasets[0].chunks else CHUNK_ROWS
        for dataset in self._datasets:
            dataset.resize(rows, axis=0)
        self._capacity = self.steps_written = int(rows)
        self._last_time = float(root["time"][rows - 1]) if rows else 0.0
        root.attrs["rows"] = self.steps_written
        root.attrs["scene"] = scene.to_yaml()
        self._file.flush()
        return self

    def save_tail(self, path: Path) -> None:
        """Write to ``path`` (an ``.npz``) the rows of every per-step dataset from the first row of
        its open chunk to the last row written, and the number of rows.

        Those chunks are rewritten (and, compressed, moved) by the appends after a checkpoint,
        so a coupler killed in the middle of one can leave them unreadable, rows before the
        checkpoint included; the chunks before them are never written again
        (``rebuild``). O(one band of chunks): at most 256 rows of the scalar datasets and
        ``chunk_rows`` rows of the per-sphere ones.
        """
        rows = self.steps_written
        arrays = {"rows": np.asarray(rows, dtype=np.int64)}
        for name, dataset in zip(_PER_STEP, self._datasets):
            chunk = dataset.chunks[0] if dataset.chunks else 1
            arrays[_tail_key(name)] = dataset[rows // chunk * chunk:rows]
        with open(path, "wb") as f:
            np.savez(f, **arrays)

    @classmethod
    def rebuild(cls, path: Path, tail: Mapping[str, np.ndarray], scene: Scene, particles: ParticleArrays,
                into: Path | None = None) -> int:
        """Write ``particles.h5`` at ``path`` afresh with the rows a checkpoint needs; their number.

        The rows before each dataset's last open chunk (``save_tail``) are copied
        from the file, in blocks of ``_COPY_BYTES``; the rest come from the checkpoint's ``tail``
        (``load_tail``). The old file is opened through ``safe_read`` (a regular file of at most
        the rows' size and some), each dataset's layout judged before it is read. The new file is
        written at ``into`` (default: beside ``path``, then renamed over it once complete; with
        ``into`` given, ``path`` is left as it is). ``ValueError`` (one line) if the old file's
        rows cannot be read; nothing is left at ``into`` then.
        """
        path = Path(path)
        rebuilt = Path(into) if into is not None else path.with_name(f".{path.name}.rebuilt")
        rows = int(tail["rows"])
        count = int(particles.count)
        limit = _HISTORY_MAX_BYTES
        try:
            with open_hdf5(path, path.name, limit, "the run's particles.h5") as old, \
                    cls(rebuilt, scene, particles) as new:
                ids = h5_dataset(old, "particles/id", path.name, path, "particles.h5", ndim=1, dtype="iu",
                                 max_bytes=8 * max(count, 1))
                if ids.shape[0] != new.count:
                    raise ValueError(f"{ids.shape[0]} spheres; the scene has {new.count}")
                for name in ("software", "description"):
                    if name in old.attrs:
                        new._file.attrs[name] = str(old.attrs[name])[:65536]
                for name, dataset in zip(_PER_STEP, new._datasets):
                    start = rows - len(tail[_tail_key(name)])
                    width = dataset.shape[1:]
                    source = h5_dataset(old, name, path.name, path, "particles.h5", ndim=1 + len(width),
                                        dtype="iu" if name == "step" else "f", trailing=width, max_bytes=limit)
                    if source.shape[0] < start:
                        raise ValueError(f"{name} holds {source.shape[0]} rows; the checkpoint needs {start}")
                    dataset.resize(rows, axis=0)
                    block = max(1, _COPY_BYTES // max(1, dataset.dtype.itemsize * int(np.prod(width))))
                    for first in range(0, start, block):
                        dataset[first:min(start, first + block)] = source[first:min(start, first + block)]
                    dataset[start:rows] = tail[_tail_key(name)]
                new.steps_written = new._capacity = rows
                new._file.attrs["rows"] = rows
        except UnreadableFile as error:
            rebuilt.unlink(missing_ok=True)
            text, prefix = str(error), f"{path.name}: got {shown(path)}, "
            raise ValueError(f"{path.name}: {text[len(prefix):] if text.startswith(prefix) else text}") from None
        except (OSError, RuntimeError, KeyError, ValueError, TypeError) as error:
            rebuilt.unlink(missing_ok=True)
            reason = str(error).splitlines()[0] if str(error) else type(error).__name__
            raise ValueError(f"{path.name}: its rows up to the checkpoint cannot be read ({reason})") from None
        if into is None:
            os.replace(rebuilt, path)
        return rows

    def _create(self, name: str, shape: tuple, maxshape: tuple, dtype: type, chunks: tuple) -> None:
        fill = -1 if dtype is np.int64 else np.nan  # rows allocated, not yet written
        dataset = self._file.create_dataset(
            name, shape=shape, maxshape=maxshape, dtype=dtype, chunks=chunks, fillvalue=fill,
            **self._filters,
        )
        dataset.attrs["units"] = UNITS[name]

    def __enter__(self) -> ParticleHistory:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def append(
        self, step: int, time: float, states: ParticleStates, forces: HydroForces,
        time_step: float | None = None,
    ) -> None:
        """Add the record of fluid step ``step`` ending at ``time`` and flush it to disk.

        ``time_step`` is the step's Δt (by default ``time`` minus the previous
        row's); ``courant`` comes from ``forces.courant``, the fluid's largest
        cell Courant number of the step.
        """
        if len(states) != self.count or len(forces) != self.count:
            raise ValueError(
                f"step {step}: {len(states)} states and {len(forces)} forces "
                f"for {self.count} particles"
            )
        row = self.steps_written
        if time_step is None:
            time_step = time - self._last_time
        self._last_time = time
        if row == self._capacity:  # grow by one block of rows, not one row at a time
            self._capacity += self.chunk_rows
            for dataset in self._datasets:
                dataset.resize(self._capacity, axis=0)
        values = (
            time, step, time_step, forces.courant,
            states.position, states.velocity, states.angular_velocity,
            forces.force, forces.torque, forces.probe_velocity, forces.slip_rms,
        )
        for dataset, value in zip(self._datasets, values):
            dataset[row] = value
        self.steps_written = row + 1
        self._file.attrs["rows"] = self.steps_written
        self._file.flush()

    def close(self) -> None:
        """Trim the datasets to the rows written and close the file (again: nothing)."""
        if self._file is not None and self._file.id.valid:
            for dataset in self._datasets:
                dataset.resize(self.steps_written, axis=0)
            self._file.close()
        self._file = None


def _tail_key(name: str) -> str:
    return name.replace("/", ".")


_TAIL_MAX_ROWS = 64 * CHUNK_ROWS
"""The most rows of a tail: the scalar datasets' chunk (``chunk_rows`` * 64 rows); of the
per-sphere datasets, ``CHUNK_ROWS`` (their chunk)."""


def load_tail(path: Path, rows: int, count: int, step: int, time: float) -> dict[str, np.ndarray]:
    """A checkpoint's ``particles-tail.npz`` (``ParticleHistory.save_tail``), judged: ``rows`` (as
    coupler.json says) and, per dataset, its last rows (at most 256, at most ``rows``) of the
    dataset's kind and of ``count`` spheres; the steps and times increasing, up to the
    checkpoint's ``step`` and ``time``. ``SceneError`` naming the file and the array otherwise."""
    names = ["rows", *(_tail_key(n) for n in _PER_STEP)]
    limit = 8 * (4 * _TAIL_MAX_ROWS + CHUNK_ROWS * count * (3 * len(_VECTORS) + 1)) + (1 << 16)
    arrays = load_npz(path, HISTORY_TAIL, limit, names, "a checkpoint's particles-tail.npz", max_bytes=2 * limit)

    def refuse(name: str, got: str, accepted: str) -> SceneError:
        return SceneError(f"{HISTORY_TAIL} {name}: got {got}; accepted: {accepted}")

    saved = arrays["rows"]
    if saved.shape != () or saved.dtype.kind not in "iu" or int(saved) != rows:
        raise refuse("rows", f"{saved.dtype} {saved.shape}" if saved.shape != () else repr(saved.item()),
                     f"the integer {rows}, coupler.json's rows")
    for name in _PER_STEP:
        key = _tail_key(name)
        value = arrays[key]
        width = () if "/" not in name else ((count,) if name == "particles/slip_rms" else (count, 3))
        kind = "iu" if name == "step" else "f"
        most = min(rows, CHUNK_ROWS if width else _TAIL_MAX_ROWS)
        if (value.ndim != 1 + len(width) or value.shape[1:] != width or value.dtype.kind not in kind
                or value.shape[0] > most):
            raise refuse(key, f"{value.dtype} {value.shape}",
                         f"at most {most} rows of {'integers' if kind == 'iu' else 'floats'}"
                         + (f" of the shape {width}" if width else ""))
    times, steps = arrays["time"], arrays["step"]
    if len(times) != len(steps) or not np.isfinite(times).all() or (np.diff(times) <= 0).any() \
            or (np.diff(steps) <= 0).any() or (len(times) and (times[-1] > time or steps[-1] > step or steps[0] < 1)):
        raise refuse("time", "rows not increasing up to the checkpoint's", f"steps up to {step}, times up to {time!r} s")
    return arrays


def chunk_shape(count: int, rows: int = CHUNK_ROWS) -> tuple[int, int]:
    """(rows, spheres) of a chunk of ``particles.h5``'s per-sphere datasets for ``count`` spheres.

    Up to ``rows`` rows, fewer when a band of rows across every sphere would
    pass ``_BAND_BYTES`` (so the chunk cache holds the band being written);
    the spheres cut into equal chunks of at most ``_CHUNK_BYTES`` a vector.
    """
    rows = max(1, min(rows, _BAND_BYTES // max(1, count * 24)))
    widest = max(1, _CHUNK_BYTES // (rows * 24))
    count = max(1, count)
    return rows, -(-count // -(-count // widest))  # ceil(count / the number of chunks)


def written_rows(history: h5py.File) -> int:
    """Rows of ``particles.h5`` holding written steps: its ``rows`` attribute (a file left
    by a killed coupler holds allocated rows past it), or the length of ``time``."""
    rows = history.attrs.get("rows")
    return int(rows) if rows is not None else int(history["time"].shape[0])


class ParticleSeries:
    """``particles/particles_<step>.vtp`` and the ``particles.pvd`` collection that lists them.

    Starts an empty series: ``.vtp`` files an earlier run left in ``particles/`` are removed.
    """

    def __init__(self, run_dir: Path, keep: list[tuple[float, str]] | None = None) -> None:
        """``keep``: the (time, file) entries of a resumed run's checkpoint; those files stay,
        every other ``.vtp`` goes."""
        self.run_dir = Path(run_dir)
        self.directory = self.run_dir / "particles"
        self.directory.mkdir(parents=True, exist_ok=True)
        self._entries: list[tuple[float, str]] = [(float(t), str(f)) for t, f in (keep or [])]
        kept = {f for _, f in self._entries}
        for stale in self.directory.glob("particles_*.vtp"):  # from an earlier run here
            if stale.relative_to(self.run_dir).as_posix() not in kept:
                stale.unlink()
        self.collection_path = self.run_dir / "particles.pvd"
        self._write_collection()

    @property
    def entries(self) -> list[tuple[float, str]]:
        return list(self._entries)

    def write(self, step: int, time: float, states: ParticleStates, forces: HydroForces) -> Path:
        """One ``.vtp`` of the particles at ``step``; the collection is rewritten to list it."""
        import pyvista  # deferred: pyvista (slow to import), only for runs that write output

        cloud = pyvista.PolyData(np.ascontiguousarray(states.position))
        cloud.point_data["id"] = states.id
        cloud.point_data["radius"] = states.radius
        cloud.point_data["diameter"] = 2.0 * states.radius
        cloud.point_data["fixed"] = states.fixed.astype(np.uint8)
        cloud.point_data["velocity"] = states.velocity
        cloud.point_data["angular_velocity"] = states.angular_velocity
        cloud.point_data["hydro_force"] = forces.force
        cloud.point_data["hydro_torque"] = forces.torque
        cloud.point_data["slip_rms"] = forces.slip_rms
        path = self.directory / f"particles_{step:08d}.vtp"
        cloud.save(path, binary=True)
        self._entries.append((time, path.relative_to(self.run_dir).as_posix()))
        self._write_collection()
        return path

    def _write_collection(self) -> None:
        datasets = "".join(
            f'    <DataSet timestep="{float(time)!r}" group="" part="0" file={quoteattr(file)}/>\n'
            for time, file in self._entries
        )
        text = (
            '<?xml version="1.0"?>\n'
            '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
            "  <Collection>\n"
            f"{datasets}"
            "  </Collection>\n"
            "</VTKFile>\n"
        )
        _write_atomically(self.collection_path, text)


def _json_value(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"summary value {value!r} of type {type(value).__name__} is not JSON")


def _write_atomically(path: Path, text: str) -> None:
    path = Path(path)
    temporary = path.with_name(f".{path.name}.tmp")
    temporary.write_text(text, encoding="utf-8")
    os.replace(temporary, path)


def write_summary(path: Path, summary: Mapping[str, object]) -> None:
    """Write ``summary`` as JSON at ``path``, atomically (temporary file, then rename)."""
    _write_atomically(path, json.dumps(summary, indent=2, default=_json_value) + "\n")
