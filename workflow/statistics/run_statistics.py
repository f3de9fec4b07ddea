"""Every statistic of one run over one window: what ``entrain stats`` writes and sweeps rank by.

:func:`compute_statistics` reads the run through its record
(``workflow.run_record.RunRecord``) and returns a :class:`RunStatistics`:

- ``scalars``: the body of ``stats/stats.json`` (nested; a key is named by its
  dotted path, ``bed.k_s``); every key documented in ``docs/outputs.md`` is
  present, and one that does not apply to the run (no no-slip wall under the
  profile, no fluid field written in the window, no spheres) is null, with
  the reason under ``why`` (``why["u_tau.wall_shear"]``); ``skipped`` names what
  was not read (a time directory without ``U``) and why;
- ``sections``: the arrays of ``stats/stats.h5`` (profiles, PDFs, events), each
  with its units;
- ``profiles``, ``wall``: the fluid profiles (SI) and in wall units, for the figures.

:func:`statistics_scalar` is one scalar by its name, from the same code: a
sweep ranked by ``reference.quantity: u_tau`` (``STATISTICS_QUANTITIES`` of
``workflow/scene/models.py``, the one list) charts what ``entrain stats``
would write.

u_tau, from every source the run has (m/s): ``given`` (``--u-tau``);
``wall_shear``, nu U_1 / y_1 at the profile's wall (only where the lowest face
along the axis is a no-slip wall); ``total_stress``, the total shear stress
fitted by a line and extrapolated to the wall (:mod:`.wall_units`);
``driving_force``, sqrt(G d) with G the drive's applied gradient
(``summary.json``'s ``drive.gradient_applied``, else the scene's constant) and
d its depth (REFERENCE.md section 7); ``wall_shear_monitor``, the drive's
realised friction velocity (``summary.json``); ``total_stress_at_bed``, over a
bed, the total stress line at the fitted y_b (:mod:`.run_bed`). ``used`` is the
first that is a number > 0 of given, total_stress_at_bed, wall_shear,
total_stress, driving_force; in a channel with spheres (a bed on the wall,
whose shear is not the bed's) of given, total_stress_at_bed, driving_force,
total_stress, wall_shear.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .choices import StatisticsChoices
from .profiles import FluidProfiles, axis_index
from .run_bed import bed_statistics
from .run_shields import shields_statistics
from .run_particles import particle_statistics
from .sections import StatsSection
from .reference import compare_with_reference
from .run_profiles import TimeWindow, run_fluid_profiles, select_times
from .running_means import running_fluid_profiles
from .wall_units import WallProfiles, drive_friction_velocity, friction_velocity, in_wall_units
from workflow.scene.flow import driving_gradient

if TYPE_CHECKING:
    from workflow.run_record import RunRecord

__all__ = ["RunStatistics", "StatsSection", "compute_statistics", "scalar_value", "statistics_scalar"]

Progress = Callable[[Iterable[str]], Iterable[str]]


@dataclass
class RunStatistics:
    """What :func:`compute_statistics` found (module doc)."""

    scalars: dict
    sections: list[StatsSection]
    profiles: FluidProfiles | None = None
    wall: WallProfiles | None = None
    figures: dict[str, Callable[[Path], Path]] = field(default_factory=dict)

    @property
    def why(self) -> dict[str, str]:
        return self.scalars.setdefault("why", {})


def _number(value: object) -> float | None:
    if isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(float(value)):
        return float(value)
    return None


def _positive(value: object) -> float | None:
    number = _number(value)
    return number if number is not None and number > 0 else None


def _driving_force(record: RunRecord) -> tuple[float | None, str | None]:
    """sqrt(G d) of the drive (:func:`.wall_units.drive_friction_velocity` over the whole depth), and why not.

    G is ``summary.json``'s ``drive.gradient_applied``, else (a summary without the drive's report)
    the scene's constant gradient."""

    scene = record.scene
    if scene.flow.drive is None:
        return None, "the scene has no flow.drive"
    d = scene.derived.depth
    if d is None:
        return None, "no no-slip wall: the drive has no depth"
    drive = record.summary.get("drive")
    if _number((drive or {}).get("gradient_applied")) is None:
        drive = {"gradient_applied": driving_gradient(scene)}
    value = _positive(drive_friction_velocity(drive, d, 0.0))
    return (value, None) if value is not None else (None, "no applied gradient > 0 recorded "
                                                          "(summary.json drive.gradient_applied)")


def _fluid(record: RunRecord, window: TimeWindow, phase: TimeWindow | None, axis: str,
           progress: Progress | None, why: dict) -> FluidProfiles | None:
    if not record.holds("case"):
        why["fluid"] = "the run has no case/"
        return None
    if not select_times(record.written_times, window, phase):
        why["fluid"] = "no fluid field written in the window"
        return None
    return run_fluid_profiles(record, window, axis=axis, phase=phase, progress=progress)


def _u_tau(record: RunRecord, profiles: FluidProfiles | None, given: float | None, bed: dict | None,
           why: dict) -> dict:
    sources: dict[str, float | None] = {"given": given, "total_stress_at_bed": None, "wall_shear": None,
                                        "total_stress": None}
    if bed is not None:
        sources["total_stress_at_bed"] = _positive(bed.get("u_tau_total_stress"))
    if sources["total_stress_at_bed"] is None:
        why["u_tau.total_stress_at_bed"] = why.get("bed") or "the bed fit gives no total stress > 0 at y_b"
    if given is None:
        why["u_tau.given"] = "no --u-tau"
    if profiles is None:
        why["u_tau.wall_shear"] = why["u_tau.total_stress"] = "no fluid profile"
    else:
        estimates = friction_velocity(profiles)
        lowest = f"{profiles.axis}min"
        kind = record.scene.derived.boundary_kinds.get(lowest)
        if kind == "wall":
            sources["wall_shear"] = _positive(estimates.wall_shear)
            if sources["wall_shear"] is None:
                why["u_tau.wall_shear"] = "the first layer's mean velocity gives no shear > 0"
        else:
            why["u_tau.wall_shear"] = f"the profile's lowest face {lowest} is {kind}, not a no-slip wall"
        sources["total_stress"] = _positive(estimates.total_stress)
        if sources["total_stress"] is None:
            why["u_tau.total_stress"] = "the total stress extrapolates to no stress > 0 at the wall"
    sources["driving_force"], reason = _driving_force(record)
    if reason:
        why["u_tau.driving_force"] = reason
    monitor = (record.summary.get("drive") or {}).get("friction_velocity_realised")
    sources["wall_shear_monitor"] = _positive(monitor)
    if sources["wall_shear_monitor"] is None:
        why["u_tau.wall_shear_monitor"] = "summary.json records no drive.friction_velocity_realised"
    used, used_from = None, None
    order = ("given", "total_stress_at_bed", "wall_shear", "total_stress", "driving_force")
    if record.scene.derived.particles.count and _is_channel(record):  # a bed on the wall: not its shear
        order = ("given", "total_stress_at_bed", "driving_force", "total_stress", "wall_shear")
    for name in order:
        if sources[name] is not None:
            used, used_from = sources[name], name
            break
    if used is None:
        why["u_tau.used"] = "no source gives a friction velocity"
    return {**sources, "used": used, "used_from": used_from}


def _scales(record: RunRecord, why: dict) -> dict:
    """The run's scales: sphere diameter D, flow depth d, density ratio s, submerged weight G (SI)."""

    scene = record.scene
    particles = scene.derived.particles
    d = scene.derived.depth
    if d is None:
        why["scales.depth"] = "no no-slip wall: no channel depth"
    if not particles.count:
        for key in ("diameter", "density_ratio", "submerged_weight"):
            why[f"scales.{key}"] = "the run has no spheres"
        return {"diameter": None, "depth": d, "density_ratio": None, "submerged_weight": None}
    diameter = scene.derived.reference_diameter  # the mobile spheres', as the Shields number's and the slots'
    density = particles.reference_density()
    rho_f = float(scene.fluid.density)
    g = float(np.linalg.norm(scene.gravity))
    weight = (density - rho_f) * g * math.pi / 6 * diameter**3
    if weight == 0:
        why["scales.submerged_weight"] = "no gravity, or neutrally buoyant spheres"
    return {"diameter": diameter, "depth": d, "density_ratio": density / rho_f,
            "submerged_weight": weight if weight != 0 else None}


def _profile_section(profiles: FluidProfiles, wall: WallProfiles | None) -> StatsSection:
    arrays = {
        "height": profiles.height, "wall_distance": profiles.wall_distance,
        "cells": profiles.cells_per_layer, "fluid_fraction": profiles.fluid_fraction,
        "mean_velocity": profiles.mean_velocity, "rms_velocity": profiles.rms_velocity,
        "covariance": profiles.covariance, "reynolds_shear_stress": profiles.reynolds_shear_stress,
        "viscous_shear_stress": profiles.viscous_shear_stress, "total_shear_stress": profiles.total_shear_stress,
        "dispersive_shear_stress": profiles.dispersive_shear_stress,
        "turbulent_shear_stress": profiles.turbulent_shear_stress,
    }
    units = {"height": "m", "wall_distance": "m", "cells": "1", "fluid_fraction": "1", "mean_velocity": "m/s",
             "rms_velocity": "m/s", "covariance": "m2/s2", "reynolds_shear_stress": "m2/s2",
             "viscous_shear_stress": "m2/s2", "total_shear_stress": "m2/s2", "dispersive_shear_stress": "m2/s2",
             "turbulent_shear_stress": "m2/s2"}
    if wall is not None:
        arrays |= {"y_plus": wall.y_plus, "u_plus": wall.u_plus, "rms_plus": wall.rms_plus,
                   "uv_plus": wall.uv_plus, "total_shear_stress_plus": wall.total_stress_plus}
        units |= {name: "1" for name in ("y_plus", "u_plus", "rms_plus", "uv_plus", "total_shear_stress_plus")}
    attrs = {"axis": profiles.axis, "streamwise": profiles.streamwise, "wall": profiles.wall, "nu": profiles.nu,
             "times": np.asarray(profiles.times, dtype=float), "snapshots": len(profiles.times),
             "means": profiles.means,
             "averaging_start": profiles.averaging_start if profiles.averaging_start is not None else float("nan"),
             "u_tau": wall.u_tau if wall is not None else float("nan"),
             "description": "plane- and time-averaged fluid profiles, fluid-weighted ((1 - alphaSolid) V), "
                            "one row per layer, lowest first; vectors x, y, z; rms_plus streamwise, "
                            "wall-normal, spanwise"}
    return StatsSection("fluid", arrays, units, attrs)


def compute_statistics(record: RunRecord, window: TimeWindow = TimeWindow(), phase: TimeWindow | None = None,
                       axis: str = "z", u_tau: float | None = None, progress: Progress | None = None,
                       choices: StatisticsChoices = StatisticsChoices()) -> RunStatistics:
    """The run's statistics over ``window`` (inside ``phase``); see the module doc. ``choices``: the
    force statistics' sphere set, the entrainment criteria, the bed fit's lower end (:mod:`.choices`).

    ValueError (one line) for a bad axis or sphere set, or a window naming no
    written time when one was asked for (an open window over a run without
    fields gives the particle statistics alone).
    """
    axis_index(axis, "--axis")
    choices = choices.checked()
    why: dict[str, str] = {}
    if choices.means == "running":
        if not window.is_open or phase is not None:
            raise ValueError("--means: got 'running' with a --window or --phase; accepted: running (the whole "
                             "averaging window, run.average_from to the last written time) alone, or snapshots")
        profiles = running_fluid_profiles(record, axis=axis)
    elif not window.is_open or phase is not None:
        profiles = run_fluid_profiles(record, window, axis=axis, phase=phase, progress=progress)
    else:
        profiles = _fluid(record, window, phase, axis, progress, why)
    bed = bed_statistics(record, profiles, why, fit_from=choices.fit_from)
    speeds = _u_tau(record, profiles, u_tau, bed, why)
    used = speeds["used"]
    wall = in_wall_units(profiles, used) if profiles is not None and used is not None else None
    if profiles is not None and wall is None:
        why["wall_units"] = "no friction velocity"
    chosen = phase.phase if phase is not None else None
    running = choices.means == "running"
    if running:
        why["window.snapshots"] = ("the running means: every step from run.average_from to the last written "
                                   "time holding them")
    scalars: dict = {
        "run": record.name,
        "scene": record.scene.name,
        "window": {
            "phase": chosen,
            "start_time": (profiles.averaging_start if running else min(profiles.times)) if profiles is not None
            else window.start,
            "end_time": max(profiles.times) if profiles is not None else window.end,
            "snapshots": None if running else len(profiles.times) if profiles is not None else 0,
            "times": list(profiles.times) if profiles is not None else [],
            "means": choices.means,
        },
        "axis": axis,
        "streamwise": profiles.streamwise if profiles is not None else "x",
        "wall": profiles.wall if profiles is not None else None,
        "nu": profiles.nu if profiles is not None else record.scene.fluid.kinematic_viscosity,
        "cells": int(profiles.cells_per_layer.sum()) if profiles is not None else None,
        "layers": int(profiles.height.size) if profiles is not None else None,
        "cells_per_layer": ({"min": int(profiles.cells_per_layer.min()), "max": int(profiles.cells_per_layer.max())}
                            if profiles is not None else None),
        "bulk_velocity": profiles.bulk_velocity if profiles is not None else None,
        "bulk_velocity_plus": wall.bulk_plus if wall is not None else None,
        "surface_velocity": float(np.nanmax(profiles.streamwise_velocity)) if profiles is not None else None,
        "surface_velocity_plus": (float(np.nanmax(wall.u_plus)) if wall is not None else None),
        "peak_rms_streamwise_plus": (float(np.nanmax(wall.rms_plus[:, 0])) if wall is not None else None),
        "u_tau": speeds,
        "bed": bed,
        "shields": shields_statistics(record, bed, speeds["driving_force"], why),
        "scales": _scales(record, why),
        "reference": _channel_reference(record, wall, why),
        "why": why,
        "skipped": {name: "a time directory without U (a write cut short): not averaged"
                    for name in (record.incomplete_times if record.holds("case") else [])},
    }
    for key in ("wall", "cells", "layers", "cells_per_layer", "bulk_velocity", "surface_velocity", "reference"):
        if scalars[key] is None and key not in why:
            why.setdefault(key, why.get("fluid", "no fluid profile"))
    for key in ("bulk_velocity_plus", "surface_velocity_plus", "peak_rms_streamwise_plus"):
        if scalars[key] is None and key not in why:
            why[key] = why.get("fluid") if profiles is None else "no friction velocity"
    sections = [_profile_section(profiles, wall)] if profiles is not None else []
    channel = _is_channel(record) or u_tau is not None
    particles, particle_sections, figures = particle_statistics(record, _rows_window(window, phase), used,
                                                                channel, profiles, why, choices)
    scalars.update(particles)
    sections += particle_sections
    scalars = _plain(scalars)
    for key in _null_leaves(scalars.get("reference"), "reference"):
        why.setdefault(key, "no layer of the run inside the reference's y+ range (U+ above y+ 5)")
    scalars["why"] = dict(why)
    return RunStatistics(scalars=scalars, sections=sections, profiles=profiles, wall=wall, figures=figures)


def _rows_window(window: TimeWindow, phase: TimeWindow | None) -> TimeWindow:
    """The window of particles.h5's rows: ``window`` inside ``phase`` (start < t <= end)."""
    if phase is None:
        return window
    if window.is_open:
        return phase
    start, exclusive = phase.start, True
    if window.start is not None and window.start > phase.start:
        start, exclusive = window.start, False
    end = phase.end if window.end is None else min(window.end, phase.end)
    return TimeWindow(start, end, start_exclusive=exclusive, phase=phase.phase)


def _is_channel(record: RunRecord) -> bool:
    """A drive and a no-slip wall: a channel flow, where u_tau and the channel's statistics mean something."""

    return record.scene.flow.drive is not None and record.scene.derived.depth is not None


def _null_leaves(tree: object, path: str) -> Iterable[str]:
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from _null_leaves(value, f"{path}.{key}")
    elif tree is None:
        yield path


def _channel_reference(record: RunRecord, wall: WallProfiles | None, why: dict) -> dict | None:
    """Moser, Kim & Mansour's channel against our wall units, for a channel flow only: a driven flow
    with a no-slip wall (an open channel compared below y/d 0.3, REFERENCE.md section 7)."""

    scene = record.scene
    d = scene.derived.depth
    if scene.flow.drive is None or d is None:
        why["reference"] = "not a channel flow (no flow.drive with a no-slip wall): the channel reference does not apply"
        return None
    if wall is None:
        return None
    kinds = scene.derived.boundary_kinds
    lidded = "slip" in (kinds.get("zmax"), kinds.get("ymax"))
    y_plus_max = 0.3 * wall.u_tau * d / record.viscosity if lidded else None
    return compare_with_reference(wall, y_plus_max=y_plus_max)


def scalar_value(scalars: dict, name: str) -> tuple[float | None, str | None]:
    """The number at dotted key ``name`` of ``scalars`` (stats.json's body), and why it is null.

    ``u_tau`` is ``u_tau.used``; a key with an object under it and no number is refused."""
    path = "u_tau.used" if name == "u_tau" else name
    node: object = scalars
    for part in path.split("."):
        if node is None:  # a null section (bed, entrainment): every key inside it is null
            break
        if not isinstance(node, dict) or part not in node:
            raise KeyError(f"reference.quantity: got {name!r}; stats.json has no {path}")
        node = node[part]
    value = _number(node)
    if value is None and node is not None:
        raise KeyError(f"reference.quantity: got {name!r}; stats.json's {path} is not a number")
    why = scalars.get("why") or {}
    parts = path.split(".")
    reasons = [why.get(".".join(parts[:n])) for n in range(len(parts), 0, -1)]
    reason = None if value is not None else next((r for r in reasons if r), "null in stats.json")
    return value, reason


def statistics_scalar(record: RunRecord, name: str) -> tuple[float | None, str | None]:
    """Scalar ``name`` (a dotted key of stats.json) of the run over the default window, and why it is
    null; the same code as ``entrain stats`` (:func:`compute_statistics`)."""
    return scalar_value(compute_statistics(record).scalars, name)


def _plain(value):
    """JSON-safe: NaN and infinities become null, numpy numbers plain."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value

