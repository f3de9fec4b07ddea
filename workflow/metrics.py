"""Numbers a run is judged by, computed from ``particles.h5`` and compared with the scene's reference.

The drag coefficient of a sphere is

    C_d = F̄ · û / (½ ρ_f |Ū|² π R²)

with F̄ the hydrodynamic force and Ū the velocity of the fluid relative to
the particle (inflow along +x minus the particle velocity), both averaged
over the last 10 % of the steps (at least one), and û = Ū / |Ū|. For a fixed
sphere in a stream U this is the time-averaged x-force over ½ ρ U² π R².
With several particles the value is their mean.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np

__all__ = ["AVERAGED_FRACTION", "averaging_window", "drag_coefficient", "results_for"]

AVERAGED_FRACTION = 0.1
"""Share of the last steps over which a run's forces are averaged."""

History = Mapping[str, np.ndarray]
"""Arrays as in particles.h5: ``time`` [nt], ``velocity`` and ``hydro_force`` [nt, np, 3], ``radius`` [np]."""


def averaging_window(steps: int) -> slice:
    """The rows of the last 10 % of ``steps`` recorded steps (at least one)."""
    if steps < 1:
        raise ValueError("particles.h5 holds no completed step to average over")
    return slice(steps - max(1, math.ceil(AVERAGED_FRACTION * steps)), steps)


def _read_history(source: Path | str | History) -> History:
    if isinstance(source, Mapping):
        return source
    with h5py.File(source, "r") as history:
        return {
            "time": history["time"][:],
            "radius": history["particles/radius"][:],
            "velocity": history["particles/velocity"][:],
            "hydro_force": history["particles/hydro_force"][:],
        }


def drag_coefficient(source: Path | str | History, scene: object) -> float:
    """C_d of the particles of a run (``particles.h5`` path or its arrays); see the module doc."""
    history = _read_history(source)
    window = averaging_window(len(history["time"]))
    inflow = scene.flow.inflow_velocity or 0.0
    relative_velocity = np.array([inflow, 0.0, 0.0]) - np.asarray(history["velocity"])[window]
    mean_velocity = relative_velocity.mean(axis=0)  # (np, 3)
    mean_force = np.asarray(history["hydro_force"])[window].mean(axis=0)
    speed = np.linalg.norm(mean_velocity, axis=1)
    if np.any(speed == 0.0):
        raise ValueError("drag_coefficient: the fluid does not move relative to a particle")
    radius = np.asarray(history["radius"])
    drag = np.einsum("ij,ij->i", mean_force, mean_velocity) / speed
    dynamic_pressure = 0.5 * scene.fluid.density * speed**2
    return float(np.mean(drag / (dynamic_pressure * np.pi * radius**2)))


def _get(reference: object, key: str) -> object:
    if isinstance(reference, Mapping):
        return reference.get(key)
    return getattr(reference, key, None)


def results_for(scene: object, run_dir: Path) -> dict:
    """The scene's reference quantity measured in ``run_dir``, and its error; {} if none."""
    reference = scene.reference
    if reference is None or _get(reference, "quantity") != "drag_coefficient":
        return {}
    path = Path(run_dir) / "particles.h5"
    history = _read_history(path)
    window = averaging_window(len(history["time"]))
    value = drag_coefficient(history, scene)
    expected = float(_get(reference, "value"))
    times = history["time"][window]
    return {
        "quantity": "drag_coefficient",
        "value": value,
        "reference": expected,
        "reference_name": _get(reference, "name"),
        "source": _get(reference, "source"),
        "relative_error": (value - expected) / expected,
        "averaging_window": {
            "start_time": float(times[0]),
            "end_time": float(times[-1]),
            "steps": int(len(times)),
        },
    }
