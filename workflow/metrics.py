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

Each result names its ``error``: the metric the scene's reference declares
(``relative_error`` of the quantity, or ``curve_l2_error`` of u_z(t)), as an
absolute value, so that runs can be ranked and charted by it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import math
from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np

from .timesplit import columns

if TYPE_CHECKING:
    from workflow.scene import Scene

__all__ = [
    "AVERAGED_FRACTION",
    "averaging_window",
    "curve_l2_error",
    "drag_coefficient",
    "peak_settling_speed",
    "results_for",
    "resisting_torque",
    "time_of_gap",
    "result_columns",
]

AVERAGED_FRACTION = 0.1
"""Share of the last steps over which a run's forces are averaged."""

History = Mapping[str, np.ndarray]
"""Arrays as in particles.h5: ``time`` [nt], ``velocity`` and ``hydro_force`` [nt, np, 3], ``radius`` [np]."""


def averaging_window(steps: int) -> slice:
    """The rows of the last 10 % of ``steps`` recorded steps (at least one)."""
    if steps < 1:
        raise ValueError("particles.h5 holds no completed step to average over")
    return slice(steps - max(1, math.ceil(AVERAGED_FRACTION * steps)), steps)


def _window_mean(values: np.ndarray, history: History, window: slice) -> np.ndarray:
    """The mean over ``window`` of ``values`` (rows), weighted by the step lengths when
    they vary (``run.adaptive_time_step``): a time average either way."""
    steps = history.get("time_step")
    if steps is not None:
        weights = np.asarray(steps)[window]
        if weights.size and (weights != weights[0]).any():
            return np.average(values, axis=0, weights=weights)
    return values.mean(axis=0)


def _read_history(source: Path | str | History) -> History:
    if isinstance(source, Mapping):
        return source
    with h5py.File(source, "r") as history:
        varying = {"time_step": history["time_step"][:]} if "time_step" in history else {}
        return varying | {
            "time": history["time"][:],
            "radius": history["particles/radius"][:],
            "velocity": history["particles/velocity"][:],
            "position": history["particles/position"][:],
            "hydro_force": history["particles/hydro_force"][:],
            "angular_velocity": history["particles/angular_velocity"][:],
            "hydro_torque": history["particles/hydro_torque"][:],
        }


def drag_coefficient(source: Path | str | History, scene: Scene) -> float:
    """C_d of the particles of a run (``particles.h5`` path or its arrays); see the module doc."""
    history = _read_history(source)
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
    return float(np.mean(drag / (dynamic_pressure * np.pi * radius**2)))


def peak_settling_speed(source: Path | str | History) -> tuple[float, float]:
    """The largest |u_z| of the first particle and the time it occurs, (m/s, s)."""
    history = _read_history(source)
    uz = np.asarray(history["velocity"])[:, 0, 2]
    i = int(np.argmax(np.abs(uz)))
    return float(abs(uz[i])), float(history["time"][i])


def resisting_torque(source: Path | str | History) -> float:
    """-T̄ · ω̂ of the first particle (N m), averaged over the last 10 % of the steps."""
    history = _read_history(source)
    window = averaging_window(len(history["time"]))
    omega = _window_mean(np.asarray(history["angular_velocity"])[window, 0], history, window)
    rate = np.linalg.norm(omega)
    if rate == 0.0:
        raise ValueError("resisting_torque: the first particle does not rotate")
    torque = _window_mean(np.asarray(history["hydro_torque"])[window, 0], history, window)
    return float(-torque @ omega / rate)


def time_of_gap(source: Path | str | History, scene: Scene, diameters: float) -> float:
    """The first recorded time at which the first particle's gap to the floor is below
    ``diameters`` of its diameter (the run's last time if never); the floor is the domain
    face that gravity points at (gravity along one axis)."""
    history = _read_history(source)
    g = np.asarray(scene.gravity, dtype=float)
    axis = int(np.argmax(np.abs(g)))
    if not g[axis] or np.count_nonzero(g) != 1:
        raise ValueError("curve_min_gap: gravity must point along one axis")
    radius = float(np.asarray(history["radius"])[0])
    centre = np.asarray(history["position"])[:, 0, axis]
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


def results_for(scene: Scene, run_dir: Path) -> dict:
    """The scene's reference quantity measured in ``run_dir``, and its error; {} if none."""
    reference = scene.reference
    quantity = _get(reference, "quantity") if reference is not None else None
    if quantity not in ("drag_coefficient", "peak_settling_speed", "torque"):
        return {}
    history = _read_history(Path(run_dir) / "particles.h5")
    expected = float(_get(reference, "value"))
    results: dict = {
        "quantity": quantity,
        "reference": expected,
        "reference_name": _get(reference, "name"),
        "source": _get(reference, "source"),
    }
    if quantity in ("drag_coefficient", "torque"):
        window = averaging_window(len(history["time"]))
        value = drag_coefficient(history, scene) if quantity == "drag_coefficient" else resisting_torque(history)
        times = history["time"][window]
        results["averaging_window"] = {
            "start_time": float(times[0]),
            "end_time": float(times[-1]),
            "steps": int(len(times)),
        }
    else:
        value, at = peak_settling_speed(history)
        results["time_of_peak"] = at
        curve = _get(reference, "curve")
        if curve:
            from workflow.reference_data import load_curve

            t_ref, uz_ref = load_curve(curve)
            time = np.asarray(history["time"])
            uz = np.asarray(history["velocity"])[:, 0, 2]
            min_gap = _get(reference, "curve_min_gap")
            until = float(time[-1])
            if min_gap is not None:
                until = time_of_gap(history, scene, float(min_gap))
                keep = t_ref <= until
                t_ref, uz_ref = t_ref[keep], uz_ref[keep]
            error, points = curve_l2_error(time, uz, t_ref, uz_ref)
            results["curve"] = {"file": curve, "l2_relative_error": error, "points": points,
                                "until_time": until, "min_gap_diameters": min_gap}
    results["value"] = value
    results["relative_error"] = (value - expected) / expected
    metric = _get(reference, "metric") or "relative_error"
    results["metric"] = metric
    results["error"] = abs(
        results["curve"]["l2_relative_error"] if metric == "curve_l2_error" else results["relative_error"]
    )
    return results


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
