"""Numbers a run is judged by, computed from ``particles.h5`` and compared with the scene's reference.

The drag coefficient of a sphere is

    C_d = F̄ · û / (½ ρ_f |Ū|² π R²)

with F̄ the hydrodynamic force and Ū the velocity of the fluid relative to
the particle (inflow along +x minus the particle velocity), both averaged
over the last 10 % of the steps (at least one), and û = Ū / |Ū|. For a fixed
sphere in a stream U this is the time-averaged x-force over ½ ρ U² π R².
With several particles the value is their mean.

The peak settling speed is max_t |u_z| of the (first) particle; against a
measured curve u_z(t) the run's curve is also given an L2 error,
sqrt(sum (u_run(t_i) - u_i)^2 / sum u_i^2) over the measured times t_i
inside the run (u_run interpolated linearly). With the reference's
``curve_min_gap`` (in diameters) only the measured times before the run's
sphere first comes closer than that to the floor (the wall gravity points at)
are compared: the approach to the floor is governed by lubrication, which the
method does not resolve at these meshes (REFERENCE.md section 2).

The torque of a prescribed rotation is -T̄ · ω̂, the time-averaged
hydrodynamic torque (last 10 % of the steps) against the rotation axis ω̂
of the first particle: positive when it resists the rotation.

Every quantity is computed per sphere, vectorised over the spheres of the
history. The reference's ``spheres`` (or ``entrain compare --spheres``) says
which the result is about: an id, a list of ids, or ``all``; by default all
for the drag coefficient and the first sphere otherwise (as for one sphere).
Over a set of spheres ``value`` is the set's mean, and the results gain
``spheres`` (the ids), ``per_sphere`` (each one's value, and time of peak)
and ``set`` (count, mean, min, max, std); one sphere keeps the keys it had.

Each result names its ``error``: the metric the scene's reference declares
(``relative_error`` of the quantity, or ``curve_l2_error`` of u_z(t)), as an
absolute value, so that runs can be ranked and charted by it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .run_record import History, RunRecord, read_history
from .timesplit import columns
from .scene.models import PARTICLE_QUANTITIES, STATISTICS_QUANTITIES
from .errors import ProgramFailed
from .statistics.run_statistics import statistics_scalar
from workflow.reference_data import load_curve

if TYPE_CHECKING:
    from workflow.scene import Scene

__all__ = [
    "AVERAGED_FRACTION",
    "averaging_window",
    "read_history",
    "curve_l2_error",
    "drag_coefficient",
    "drag_coefficients",
    "peak_settling_speed",
    "peak_settling_speeds",
    "results_for",
    "resisting_torque",
    "resisting_torques",
    "sphere_columns",
    "time_of_gap",
    "result_columns",
]

AVERAGED_FRACTION = 0.1
"""Share of the last steps over which a run's forces are averaged."""

def averaging_window(steps: int) -> slice:
    """The rows of the last 10 % of ``steps`` recorded steps (at least one)."""
    if steps < 1:
        raise ValueError("particles.h5 holds no completed step to average over")
    return slice(steps - max(1, math.ceil(AVERAGED_FRACTION * steps)), steps)


def _window_mean(values: np.ndarray, history: History, window: slice) -> np.ndarray:
    """The time average over ``window`` of ``values`` (rows): each row weighted by the time it
    stands for, from the previous row's time to its own (the step length with a row every step;
    ``run.output_every`` steps of it otherwise, and the varying steps of ``run.adaptive_time_step``)."""
    times = np.asarray(history["time"], dtype=float)
    spacing = np.diff(times, prepend=0.0)[window]
    if spacing.size and (spacing > 0).all() and not np.allclose(spacing, spacing[0], rtol=1e-12, atol=0):
        return np.average(values, axis=0, weights=spacing)
    return values.mean(axis=0)


def sphere_columns(history: History, spheres: int | str | list[int] | None, quantity: str) -> np.ndarray:
    """The columns (per-sphere axis) of the spheres a result is about.

    ``spheres``: an id, a list of ids, ``"all"``, or None (all for
    ``drag_coefficient``, else the first sphere). ValueError naming an id the
    history does not hold.
    """
    ids = np.asarray(history.get("id", np.arange(len(np.asarray(history["radius"])))))
    if spheres is None:
        spheres = "all" if quantity == "drag_coefficient" else [int(ids[0])]
    if spheres == "all":
        return np.arange(len(ids))
    wanted = np.atleast_1d(np.asarray(spheres, dtype=np.int64))
    order = np.argsort(ids)
    at = np.searchsorted(ids, wanted, sorter=order)
    at = np.minimum(at, len(ids) - 1)
    columns = order[at]
    missing = wanted[ids[columns] != wanted]
    if missing.size:
        raise ValueError(
            f"spheres: got id {int(missing[0])}; accepted: ids of the run's spheres "
            f"({int(ids.min())} to {int(ids.max())}) or all"
        )
    return columns


_PER_SPHERE_ROWS = ("velocity", "position", "hydro_force", "angular_velocity", "hydro_torque")


def _of_spheres(source: Path | str | History, columns: np.ndarray | None) -> History:
    """The history with its per-sphere axes cut to ``columns`` (None: every sphere)."""
    history = read_history(source)
    if columns is None:
        return history
    return {
        key: (np.asarray(value)[:, columns] if key in _PER_SPHERE_ROWS
              else np.asarray(value)[columns] if key in ("id", "radius") else value)
        for key, value in history.items()
    }


def drag_coefficients(source: Path | str | History, scene: Scene, columns: np.ndarray | None = None) -> np.ndarray:
    """C_d of the particles of a run (``particles.h5`` path or its arrays) in ``columns``
    (None: all), one per sphere; see the module doc."""
    history = _of_spheres(source, columns)
    window = averaging_window(len(history["time"]))
    inflow = scene.flow.inflow_velocity or 0.0
    relative_velocity = np.array([inflow, 0.0, 0.0]) - np.asarray(history["velocity"])[window]
    mean_velocity = _window_mean(relative_velocity, history, window)  # (np, 3)
    mean_force = _window_mean(np.asarray(history["hydro_force"])[window], history, window)
    speed = np.linalg.norm(mean_velocity, axis=1)
    if np.any(speed == 0.0):
        raise ValueError("drag_coefficient: the fluid does not move relative to a particle")
    radius = np.asarray(history["radius"])
    drag = np.einsum("ij,ij->i", mean_force, mean_velocity) / speed
    dynamic_pressure = 0.5 * scene.fluid.density * speed**2
    return drag / (dynamic_pressure * np.pi * radius**2)


def drag_coefficient(source: Path | str | History, scene: Scene) -> float:
    """The mean C_d of the particles of a run; see the module doc."""
    return float(np.mean(drag_coefficients(source, scene)))


def peak_settling_speeds(
    source: Path | str | History, columns: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Each particle's (in ``columns``; None: all) largest |u_z| and the time it occurs (m/s, s)."""
    history = _of_spheres(source, columns)
    uz = np.abs(np.asarray(history["velocity"])[:, :, 2])
    rows = np.argmax(uz, axis=0)
    columns = np.arange(uz.shape[1])
    return uz[rows, columns], np.asarray(history["time"])[rows]


def peak_settling_speed(source: Path | str | History) -> tuple[float, float]:
    """The largest |u_z| of the first particle and the time it occurs, (m/s, s)."""
    speeds, times = peak_settling_speeds(source, np.array([0]))
    return float(speeds[0]), float(times[0])


def resisting_torques(source: Path | str | History, columns: np.ndarray | None = None) -> np.ndarray:
    """-T̄ · ω̂ of the particles in ``columns`` (None: all), N m, one per sphere, averaged over
    the last 10 % of the steps."""
    history = _of_spheres(source, columns)
    window = averaging_window(len(history["time"]))
    omega = _window_mean(np.asarray(history["angular_velocity"])[window], history, window)  # (np, 3)
    rate = np.linalg.norm(omega, axis=1)
    if np.any(rate == 0.0):
        raise ValueError(f"resisting_torque: {int(np.count_nonzero(rate == 0.0))} of the particles do not rotate")
    torque = _window_mean(np.asarray(history["hydro_torque"])[window], history, window)
    return -np.einsum("ij,ij->i", torque, omega) / rate


def resisting_torque(source: Path | str | History) -> float:
    """-T̄ · ω̂ of the first particle (N m), averaged over the last 10 % of the steps."""
    return float(resisting_torques(source, np.array([0]))[0])


def time_of_gap(source: Path | str | History, scene: Scene, diameters: float, column: int = 0) -> float:
    """The first recorded time at which the particle's (``column``; the first) gap to the floor is below
    ``diameters`` of its diameter (the run's last time if never); the floor is the domain
    face that gravity points at (gravity along one axis)."""
    history = read_history(source)
    g = np.asarray(scene.gravity, dtype=float)
    axis = int(np.argmax(np.abs(g)))
    if not g[axis] or np.count_nonzero(g) != 1:
        raise ValueError("curve_min_gap: gravity must point along one axis")
    radius = float(np.asarray(history["radius"])[column])
    centre = np.asarray(history["position"])[:, column, axis]
    if g[axis] < 0:
        gap = centre - scene.domain.min[axis] - radius
    else:
        gap = scene.domain.max[axis] - centre - radius
    close = np.flatnonzero(gap < diameters * 2 * radius)
    time = np.asarray(history["time"])
    return float(time[close[0]] if close.size else time[-1])


def curve_l2_error(
    time: np.ndarray, uz: np.ndarray, reference_time: np.ndarray, reference_uz: np.ndarray
) -> tuple[float, int]:
    """Relative L2 error of u_z(t) against a measured curve, and the points compared."""
    inside = (reference_time >= time[0]) & (reference_time <= time[-1])
    if not inside.any():
        raise ValueError("curve_l2_error: the run covers none of the measured times")
    run = np.interp(reference_time[inside], time, uz)
    measured = reference_uz[inside]
    return float(np.sqrt(np.sum((run - measured) ** 2) / np.sum(measured**2))), int(inside.sum())


def _get(reference: object, key: str) -> object:
    if isinstance(reference, Mapping):
        return reference.get(key)
    return getattr(reference, key, None)


def results_for(scene: Scene, run: RunRecord | Path | str) -> dict:
    """The scene's reference quantity measured in the run (a RunRecord or its directory), and
    its error; {} if none.

    About the reference's ``spheres`` (the module doc): one sphere gives the
    value itself; a set its mean, with ``spheres``, ``per_sphere`` and ``set``.
    A scalar of ``entrain stats`` (``STATISTICS_QUANTITIES``) is computed by the
    statistics package's own code (``workflow.statistics.run_statistics.statistics_scalar``)
    over its default window; ``value`` (and ``error``) are null where the run gives none,
    ``why`` says why.
    """

    reference = scene.reference
    quantity = _get(reference, "quantity") if reference is not None else None
    record = run if isinstance(run, RunRecord) else RunRecord(run, scene)
    if quantity in STATISTICS_QUANTITIES:
        return _statistics_result(reference, quantity, record)
    if quantity not in PARTICLE_QUANTITIES:
        return {}
    history = record.particles
    columns = sphere_columns(history, _get(reference, "spheres"), quantity)
    several = len(columns) > 1
    curve = _get(reference, "curve")
    if curve and several:
        raise ValueError(f"reference.curve: a curve is one sphere's u_z(t), not {len(columns)} spheres'")
    expected = float(_get(reference, "value"))
    results: dict = {
        "quantity": quantity,
        "reference": expected,
        "reference_name": _get(reference, "name"),
        "source": _get(reference, "source"),
    }
    per_sphere: dict = {}
    if quantity in ("drag_coefficient", "torque"):
        window = averaging_window(len(history["time"]))
        values = (drag_coefficients(history, scene, columns) if quantity == "drag_coefficient"
                  else resisting_torques(history, columns))
        times = history["time"][window]
        results["averaging_window"] = {
            "start_time": float(times[0]),
            "end_time": float(times[-1]),
            "steps": int(len(times)),
        }
    else:
        values, at = peak_settling_speeds(history, columns)
        if several:
            per_sphere["time_of_peak"] = at
        else:
            results["time_of_peak"] = float(at[0])
        if curve:
            t_ref, uz_ref = load_curve(curve)
            time = np.asarray(history["time"])
            uz = np.asarray(history["velocity"])[:, columns[0], 2]
            min_gap = _get(reference, "curve_min_gap")
            until = float(time[-1])
            if min_gap is not None:
                until = time_of_gap(history, scene, float(min_gap), int(columns[0]))
                keep = t_ref <= until
                t_ref, uz_ref = t_ref[keep], uz_ref[keep]
            error, points = curve_l2_error(time, uz, t_ref, uz_ref)
            results["curve"] = {"file": curve, "l2_relative_error": error, "points": points,
                                "until_time": until, "min_gap_diameters": min_gap}
    value = float(np.mean(values))
    if several:
        ids = np.asarray(history.get("id", np.arange(len(history["radius"]))))[columns]
        results["spheres"] = ids.tolist()
        results["per_sphere"] = {"id": ids.tolist(), "value": np.asarray(values).tolist(),
                                 **{k: np.asarray(v).tolist() for k, v in per_sphere.items()}}
        results["set"] = {"count": len(columns), "mean": value, "min": float(np.min(values)),
                          "max": float(np.max(values)), "std": float(np.std(values))}
    results["value"] = value
    results["relative_error"] = (value - expected) / expected
    metric = _get(reference, "metric") or "relative_error"
    results["metric"] = metric
    results["error"] = abs(
        results["curve"]["l2_relative_error"] if metric == "curve_l2_error" else results["relative_error"]
    )
    return results


def _statistics_result(reference: object, quantity: str, record: RunRecord) -> dict:
    try:
        value, why = statistics_scalar(record, quantity)
    except ProgramFailed as error:  # postProcess (the cell centres and volumes): the run is not at fault
        value, why = None, f"the statistics could not be computed: {error}"
    expected = float(_get(reference, "value"))
    relative = (value - expected) / expected if value is not None else None
    results = {
        "quantity": quantity, "reference": expected, "reference_name": _get(reference, "name"),
        "source": _get(reference, "source"), "value": value, "relative_error": relative,
        "metric": "relative_error", "error": abs(relative) if relative is not None else None,
    }
    return results | ({"why": why} if why else {})


def result_columns(summary: Mapping, results: Mapping | None = None) -> dict:
    """The columns a table of runs shows for one run: status, the reference comparison, cost.

    ``results`` defaults to the summary's own; wall and CPU seconds are the run's totals,
    then the main parts of its time split (``workflow.timesplit.columns``).
    """
    results = (summary.get("results") or {}) if results is None else results
    return {
        "status": summary.get("status"),
        "quantity": results.get("quantity"),
        "value": results.get("value"),
        "reference": results.get("reference"),
        "relative_error": results.get("relative_error"),
        "curve_l2_error": (results.get("curve") or {}).get("l2_relative_error"),
        "metric": results.get("metric"),
        "error": results.get("error"),
        "steps": summary.get("steps"),
        "cells": summary.get("cells"),
        "wall_s": (summary.get("wall_s") or {}).get("total"),
        "cpu_s": summary.get("cpu_s"),
        **columns(summary),
    }
