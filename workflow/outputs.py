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

import h5py
import numpy as np

from workflow.exchange import HydroForces, ParticleStates

if TYPE_CHECKING:
    from workflow.scene import ParticleArrays, Scene

__all__ = [
    "UNITS",
    "ParticleHistory",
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
_CHUNK_BYTES = 1 << 16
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
    return {
        "entrain": entrain,
        "openfoam": _openfoam_version(),
        "h5py": h5py.__version__,
        "hdf5": h5py.version.hdf5_version,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


class ParticleHistory:
    """``particles.h5``: one row per completed fluid step, flushed as it is written.

    ``ParticleHistory(path, scene, particles)`` creates the file with the
    per-sphere constants of ``particles`` (the scene's ParticleArrays,
    ``derive(scene).particles``); ``append(step, time, states,
    forces)`` adds a step; ``close()`` (or the ``with`` block) finishes it.
    """

    def __init__(self, path: Path, scene: Scene, particles: ParticleArrays) -> None:
        self.path = Path(path)
        self.count = int(particles.count)
        self.steps_written = 0
        self._file = h5py.File(self.path, "w")
        root = self._file
        root.attrs["scene"] = scene.to_yaml()
        root.attrs["units"] = json.dumps(UNITS)
        root.attrs["software"] = json.dumps(software_versions())
        root.attrs["description"] = (
            "entrain particle history: per fluid step n, the particle states at its "
            "end time t(n) and the hydrodynamic load of step n"
        )
        rows = max(1, _CHUNK_BYTES // max(1, self.count * 24))
        self._create("time", (0,), (None,), np.float64, (rows,))
        self._create("step", (0,), (None,), np.int64, (rows,))
        self._create("time_step", (0,), (None,), np.float64, (rows,))
        self._create("courant", (0,), (None,), np.float64, (rows,))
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
        for name in _VECTORS:
            self._create(
                f"particles/{name}",
                (0, self.count, 3),
                (None, self.count, 3),
                np.float64,
                (rows, self.count, 3),
            )
        self._create(
            "particles/slip_rms", (0, self.count), (None, self.count), np.float64, (rows, self.count)
        )
        self._file.flush()

    def _create(self, name: str, shape: tuple, maxshape: tuple, dtype: type, chunks: tuple) -> None:
        dataset = self._file.create_dataset(
            name, shape=shape, maxshape=maxshape, dtype=dtype, chunks=chunks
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
        values = {
            "time": time,
            "step": step,
            "time_step": time_step,
            "courant": forces.courant,
            "particles/position": states.position,
            "particles/velocity": states.velocity,
            "particles/angular_velocity": states.angular_velocity,
            "particles/hydro_force": forces.force,
            "particles/hydro_torque": forces.torque,
            "particles/slip_rms": forces.slip_rms,
            "particles/probe_velocity": forces.probe_velocity,
        }
        for name, value in values.items():
            dataset = self._file[name]
            dataset.resize(row + 1, axis=0)
            dataset[row] = value
        self.steps_written = row + 1
        self._file.flush()

    def close(self) -> None:
        if self._file is not None and self._file.id.valid:
            self._file.close()
        self._file = None


class ParticleSeries:
    """``particles/particles_<step>.vtp`` and the ``particles.pvd`` collection that lists them.

    Starts an empty series: ``.vtp`` files an earlier run left in ``particles/`` are removed.
    """

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = Path(run_dir)
        self.directory = self.run_dir / "particles"
        self.directory.mkdir(parents=True, exist_ok=True)
        for stale in self.directory.glob("particles_*.vtp"):  # from an earlier run here
            stale.unlink()
        self.collection_path = self.run_dir / "particles.pvd"
        self._entries: list[tuple[float, str]] = []
        self._write_collection()

    def write(self, step: int, time: float, states: ParticleStates, forces: HydroForces) -> Path:
        """One ``.vtp`` of the particles at ``step``; the collection is rewritten to list it."""
        import pyvista  # slow to import; only runs that write output pay for it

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
