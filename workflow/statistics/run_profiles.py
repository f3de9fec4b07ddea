"""The fluid profiles of a run directory, the time windows, and ``stats/profiles.csv``.

:func:`run_fluid_profiles` reads ``RUN/case`` through the run's record
(``workflow.run_record.RunRecord``: reconstructed or decomposed, ASCII or
binary, :mod:`workflow.case_fields`) at the written times inside a window, with nu
from ``case/constant/transportProperties`` and the wall at the mesh's lowest
point along the wall-normal axis (``case/constant/polyMesh/points``);
:func:`write_profiles_csv` writes ``RUN/stats/profiles.csv``, one row per
layer, SI and wall units (``docs/outputs.md``); the rest of ``RUN/stats/`` is
:mod:`.stats_files`'.

The scratch case of the cell centres and volumes lives in ``RUN/stats/mesh/``
and OpenFOAM's log in ``RUN/logs/postProcess.log``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..run_record import TimeWindow
from .profiles import AXES, FluidProfiles, ProfileAccumulator, axis_index
from .wall_units import WallProfiles
from workflow.run_record import RunRecord

if TYPE_CHECKING:
    from workflow.run_record import RunRecord

__all__ = ["PROFILE_COLUMNS", "TimeWindow", "parse_window", "phase_window", "select_times", "run_fluid_profiles",
           "write_profiles_csv"]


def select_times(times: dict[str, float], window: TimeWindow, phase: TimeWindow | None = None) -> dict[str, float]:
    """The written times of ``window`` inside ``phase`` (the whole phase when ``window`` is open)."""
    if phase is None:
        return window.select(times)
    inside = phase.select(times)
    return inside if window.is_open else {name: t for name, t in window.select(times).items() if name in inside}


def phase_window(run: Path | RunRecord, name: str) -> TimeWindow:
    """Phase ``name`` of the run's ``summary.json`` as the window (start, end]; ValueError in one line
    (``workflow.run_record.RunRecord.phase``)."""
    return _record(run).phase(name)


def _record(run: Path | RunRecord) -> RunRecord:
    return run if isinstance(run, RunRecord) else RunRecord(run)


def parse_window(text: str | None) -> TimeWindow:
    """``T0:T1``, ``T0:`` or ``:T1`` (s) into a :class:`TimeWindow`; ValueError in one line."""
    if text is None:
        return TimeWindow()
    accepted = "T0:T1 in seconds, T0 <= T1, either side may be empty (e.g. 2.5:10 or 2.5:)"
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        bounds = [float(p) if p.strip() else None for p in parts]
    except ValueError:
        raise ValueError(f"--window: got {text!r}; accepted: {accepted}") from None
    if any(b is not None and not math.isfinite(b) for b in bounds) or (
        None not in bounds and bounds[0] > bounds[1]
    ):
        raise ValueError(f"--window: got {text!r}; accepted: {accepted}")
    return TimeWindow(bounds[0], bounds[1])


def _times_text(times: dict[str, float]) -> str:
    names = list(times)
    shown = ", ".join(names[:6]) + (f", ... {names[-1]}" if len(names) > 6 else "")
    return f"{len(names)} written times: {shown}" if names else "no written times"


def run_fluid_profiles(run: Path | RunRecord, window: TimeWindow = TimeWindow(), axis: str = "z",
                       streamwise: str = "x", phase: TimeWindow | None = None,
                       progress: Callable[[Iterable[str]], Iterable[str]] | None = None) -> FluidProfiles:
    """The plane- and time-averaged fluid profiles of the run (a RunRecord or its directory) over
    ``window`` (inside ``phase``).

    Every written time in the window counts once, whatever the spacing of the
    written times. ``progress`` wraps the written times as they are read (a progress bar).

    Raises ValueError (one line) for a bad axis or a window holding no written
    time, FileNotFoundError for a directory without a case.
    """
    axis_index(axis, "--axis")
    if axis_index(streamwise, "streamwise") == AXES.index(axis):
        raise ValueError(f"--axis: got {axis!r}; accepted: an axis other than the streamwise {streamwise!r}")
    record = _record(run)
    case_dir = record.case_dir
    if not record.holds("case"):
        raise FileNotFoundError(f"RUN_DIR: got {str(record.path)!r}; accepted: a run directory with case/ "
                                f"(entrain run writes it)")
    times = record.written_times
    chosen = select_times(times, window, phase)
    if not chosen:  # judged before postProcess runs
        shown = ":".join("" if b is None else f"{b:g}" for b in (window.start, window.end))
        key, got = ("--window", shown) if phase is None or not window.is_open else ("--phase", phase.phase)
        inside = f" inside phase {phase.phase} ({phase.start:g}, {phase.end:g}] s" if phase is not None else ""
        raise ValueError(f"{key}: got {got!r}; accepted: a window holding a written time{inside} of "
                         f"{case_dir} ({_times_text(times)})")
    geometry = record.cell_geometry()
    fields = record.fields()
    accumulator = ProfileAccumulator(geometry, axis, streamwise)
    for name in (progress or (lambda names: names))(list(chosen)):
        velocity = fields.read(name, "U", 3)
        accumulator.add(velocity, fields.read(name, "alphaSolid", 1))
    profiles = accumulator.result(record.viscosity, record.lowest_point(axis), chosen.values())
    return replace(profiles, phase=phase.phase if phase is not None else None)


PROFILE_COLUMNS = (
    ("height", "m"), ("wall_distance", "m"), ("cells", "1"), ("fluid_fraction", "1"),
    ("mean_velocity_x", "m/s"), ("mean_velocity_y", "m/s"), ("mean_velocity_z", "m/s"),
    ("rms_velocity_x", "m/s"), ("rms_velocity_y", "m/s"), ("rms_velocity_z", "m/s"),
    ("reynolds_shear_stress", "m2/s2"), ("viscous_shear_stress", "m2/s2"), ("total_shear_stress", "m2/s2"),
    ("y_plus", "1"), ("u_plus", "1"), ("rms_streamwise_plus", "1"), ("rms_normal_plus", "1"),
    ("rms_spanwise_plus", "1"), ("uv_plus", "1"), ("total_shear_stress_plus", "1"),
    ("dispersive_shear_stress", "m2/s2"),
)
"""The columns of ``stats/profiles.csv`` and their units (docs/outputs.md)."""


def write_profiles_csv(path: Path, profiles: FluidProfiles, wall: WallProfiles | None, source: str | None) -> Path:
    """``stats/profiles.csv``: one row per layer, SI and (where ``wall`` is given) wall units."""
    layers = profiles.height.size
    blank = np.full(layers, np.nan)
    columns = [
        profiles.height, profiles.wall_distance, profiles.cells_per_layer, profiles.fluid_fraction,
        *profiles.mean_velocity.T, *profiles.rms_velocity.T, profiles.reynolds_shear_stress,
        profiles.viscous_shear_stress, profiles.total_shear_stress,
        *( [wall.y_plus, wall.u_plus, *wall.rms_plus.T, wall.uv_plus, wall.total_stress_plus]
           if wall is not None else [blank] * 7 ),
        profiles.dispersive_shear_stress,
    ]
    used = f"{wall.u_tau:.9g} m/s ({source})" if wall is not None else "none (no wall units)"
    path = Path(path)
    with path.open("w", newline="", encoding="utf-8") as handle:
        handle.write(f"# entrain stats: plane ({', '.join(a for a in AXES if a != profiles.axis)}) and time "
                     f"average, fluid-weighted ((1 - alphaSolid) V), wall-normal axis {profiles.axis}, "
                     f"streamwise {profiles.streamwise}\n")
        window = (f"running means from t = {profiles.averaging_start:.9g} to {max(profiles.times):.9g} s"
                  if profiles.means == "running" else
                  f"{len(profiles.times)} snapshots from t = {min(profiles.times):.9g} to {max(profiles.times):.9g} s")
        handle.write(f"# window: {window}; nu = {profiles.nu:.9g} m2/s; wall at "
                     f"{profiles.axis} = {profiles.wall:.9g} m; u_tau = {used}\n")
        handle.write("# units: " + ", ".join(f"{name} {unit}" for name, unit in PROFILE_COLUMNS) + "\n")
        writer = csv.writer(handle)
        writer.writerow([name for name, _ in PROFILE_COLUMNS])
        for row in np.column_stack([np.asarray(c, dtype=float) for c in columns]):
            writer.writerow([f"{v:.10g}" for v in row])
    return path
