"""What the drive did: the applied gradient and the realised friction velocity (``summary.json``).

``summary["drive"]`` of a driven run (docs/outputs.md):

- ``gradient_applied`` (m/s2, kinematic -dp/dx / rho): the constant of a
  pressure-gradient drive; for a bulk-velocity drive the mean over the second
  half of the run of the gradient meanVelocityForce printed each corrector
  (``pressure gradient = ...`` in logs/pimpleFoam.log), with its last value;
- ``friction_velocity_expected``: sqrt(G depth) for the applied G (REFERENCE.md
  section 7; null without a wall);
- ``friction_velocity_realised``: sqrt of the wall shear stress (its x
  component, area-averaged over every no-slip face, each step, by the
  ``wallShear_<face>`` function objects of workflow/flowcase.py) averaged over
  the second half of the run. Over a rough bed the walls carry only part of the
  load: the statistics package gives u_tau from the total stress instead.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .flowcase import MONITOR_PREFIX, wall_faces
from .scene.flow import driving_gradient

if TYPE_CHECKING:
    from .scene import Scene

__all__ = ["drive_report", "wall_shear_series", "logged_gradients"]

_GRADIENT = re.compile(rb"pressure gradient = ([-+0-9.eE]+)")
_LOG_TAIL_BYTES = 64 << 20  # the gradient lines of a long run: the last 64 MiB of the log


def wall_shear_series(case_dir: Path, face: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, tau_x) of one face's area-averaged wall shear stress, every step, m2/s2.

    Joins the files of every start time (a resumed run starts a new one) and
    keeps the last value written for a time."""
    root = Path(case_dir) / "postProcessing" / f"{MONITOR_PREFIX}{face}"
    rows: dict[float, float] = {}
    starts = sorted(root.glob("*/surfaceFieldValue.dat"), key=lambda p: float(p.parent.name))
    for path in starts:
        for line in path.read_text(encoding="ascii", errors="replace").splitlines():
            if not line.strip() or line.startswith("#"):
                continue
            head, _, vector = line.partition("(")
            try:
                t = float(head.split()[0])
                rows[t] = float(vector.split()[0])
            except (IndexError, ValueError):
                continue  # a line cut short by a stop
    times = np.array(sorted(rows))
    return times, np.array([rows[t] for t in times])


def logged_gradients(log: Path) -> np.ndarray:
    """Every ``pressure gradient = X`` meanVelocityForce printed, in order."""
    if not log.is_file():
        return np.empty(0)
    with log.open("rb") as handle:
        size = handle.seek(0, 2)
        handle.seek(max(0, size - _LOG_TAIL_BYTES))
        text = handle.read()
    return np.array([float(m.group(1)) for m in _GRADIENT.finditer(text)])


def _second_half_mean(times: np.ndarray, values: np.ndarray) -> float | None:
    if len(values) == 0:
        return None
    half = times >= 0.5 * times[-1]
    return float(values[half].mean())


def drive_report(scene: Scene, run_dir: Path) -> dict | None:
    """``summary["drive"]`` of a driven run, None without a drive."""
    drive = scene.flow.drive
    if drive is None:
        return None
    run_dir = Path(run_dir)
    report: dict = {"kind": drive.kind}
    gradient = driving_gradient(scene)
    if gradient is None:  # bulk velocity: what meanVelocityForce applied
        logged = logged_gradients(run_dir / "logs" / "pimpleFoam.log")
        if len(logged):
            tail = logged[len(logged) // 2:]
            gradient = float(tail.mean())
            report["gradient_last"] = float(logged[-1])
        report["bulk_velocity"] = float(drive.velocity)
    report["gradient_applied"] = gradient
    d = scene.derived.depth
    report["friction_velocity_expected"] = (
        math.sqrt(gradient * d) if gradient is not None and d is not None and gradient > 0 else None
    )
    stresses = []
    for face in wall_faces(scene):
        times, tau = wall_shear_series(run_dir / "case", face)
        mean = _second_half_mean(times, np.abs(tau))
        if mean is not None:
            stresses.append(mean)
    report["friction_velocity_realised"] = math.sqrt(float(np.mean(stresses))) if stresses else None
    report["averaged_over"] = "the second half of the run; every no-slip face"
    return report
