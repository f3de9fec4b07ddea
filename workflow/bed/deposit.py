"""The deposition of a bed: spheres rained into the scene's periodic cell, settled by YADE under gravity.

:func:`rain` places the spheres at random, apart, in a column above the bed's
wall (``workflow/scene/generators.py``'s random addition at a loose solid
fraction, ``RAIN_FRACTION``, so the placement never nears jamming);
:func:`settle` runs ``yade_scripts/entrain_bed.py`` under Debian's Python
(one OpenMP thread, so the same rain settles to the same bed, bit for bit)
and reads back its output through ``workflow/safe_read.py``.

The deposition's contact law is its own, not the scene's: linear
(``ViscElMat``) with a contact time of ``CONTACT_TIME_TG`` gravity times
T_g = sqrt(D/g), restitution ``RESTITUTION`` and the bed's deposition
friction, ``DEM_STEPS_PER_CONTACT`` steps per contact: the deposition needs
its contacts stable, not resolved (REFERENCE.md section 8's 20 steps are for
the collisions a run measures), and its cost is the steps. A sphere under n
layers then overlaps its support by about n g t_c² / (π² D) = n x 2.5e-4 D on
the mean, and force chains carry up to about 6 times the mean contact force:
a bed 8 D high at friction 0.4 settled with overlaps of 1.05-1.5 % of the
radius sum at damping 0.1-0.5 (benchmarks/beds.py --choices, before this
rule), past what a scene accepts from a bed (``workflow/scene/checks.py``,
``SETTLED_OVERLAP_TOLERANCE``, 1 %). So the contact time shortens for a bed
taller than ``STIFF_ABOVE_D`` (its expected height H, the spheres' volume
over the cell's area at a solid fraction of 0.6): t_c = ``CONTACT_TIME_TG``
T_g sqrt(``STIFF_ABOVE_D`` D / H), which holds the overlap under the weight
at its 4 D value (about 1e-3 D on the mean, 0.6 % in the chains) whatever the
height, at sqrt(H / 4 D) times the steps; a bed up to 4 D high (the study's
are 3 D) keeps T_g/20. YADE's
local damping ``DAMPING`` speeds the settling; more of it stops the grains
where they land and loosens the packing (at friction 0.4, a thick bed's bulk
fraction is 0.581 at damping 0.1, 0.574 at 0.2, 0.561 at 0.5; 0.641 and 0.567
at friction 0 and 1: benchmarks/beds.py, docs/beds.md). Settled means the unbalanced force below
``UNBALANCED_FORCE`` and every sphere slower than ``MAX_SPEED_FRACTION``
sqrt(g D), checked every ``CHECK_EVERY`` steps, at most ``MAX_SETTLE_TG`` T_g
of deposition; once the unbalanced force is below its bound, every velocity
is zeroed at each check (a rattler or a grain rolling on the surface keeps
its speed: local damping acts on accelerations only).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import processes
from ..paths import YADE_MODULE_DIR, YADE_PYTHON, repo_root
from ..safe_read import load_npz
from ..scene.generators import random_spheres

__all__ = ["Rain", "Settled", "rain", "settle", "deposition_input", "expected_height", "RAIN_FRACTION"]

RAIN_FRACTION = 0.25
"""The solid fraction of the rained column (random addition places it at once: it jams at 0.38)."""
CONTACT_TIME_TG = 0.05
STIFF_ABOVE_D = 4.0
"""A bed expected taller than this many D deposits with a shorter contact (the module doc)."""
SETTLED_FRACTION = 0.6
"""The solid fraction the expected height of a bed is reckoned at (a random dense packing's)."""
RESTITUTION = 0.3
DEM_STEPS_PER_CONTACT = 10
DAMPING = 0.1
UNBALANCED_FORCE = 0.01
MAX_SPEED_FRACTION = 0.1
CHECK_EVERY = 100
MAX_SETTLE_TG = 400.0
_PYTHON_VARIABLES = ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "VIRTUAL_ENV")


@dataclass(frozen=True)
class Rain:
    """Spheres above the wall: ``position`` (N x 3, m), ``diameter`` (N, m); the cell they fall in
    (the wall at ``low[axis]``); ``fixed`` (N, bool, or None: all free), the spheres YADE holds."""

    position: np.ndarray
    diameter: np.ndarray
    low: np.ndarray
    high: np.ndarray
    axis: int
    fixed: np.ndarray | None = None

    def on(self, base: np.ndarray, diameter: float) -> Rain:
        """This rain over a fixed ``base`` (M x 3 centres, of ``diameter``): the base's spheres first, fixed."""
        fixed = np.r_[np.ones(len(base), dtype=bool), np.zeros(len(self.diameter), dtype=bool)]
        return Rain(position=np.vstack([base, self.position]), diameter=np.r_[np.full(len(base), diameter),
                    self.diameter], low=self.low, high=self.high, axis=self.axis, fixed=fixed)


@dataclass(frozen=True)
class Settled:
    position: np.ndarray
    diameter: np.ndarray
    steps: int
    time: float
    unbalanced_force: float
    max_speed: float
    settled: bool
    yade_version: str


def rain(low: np.ndarray, high: np.ndarray, axis: int, count: int, diameter: float, spread: float,
         seed: int, floor: float = 0.0) -> Rain:
    """``count`` spheres of diameters uniform in D (1 ± ``spread``) at random in a column over the
    cell ``low``..``high`` (periodic on the axes other than ``axis``), from ``floor`` (m) above the
    wall at ``low[axis]`` (a base's top) up to the height that holds them at ``RAIN_FRACTION``."""
    low, high = np.asarray(low, dtype=float).copy(), np.asarray(high, dtype=float).copy()
    wall = low.copy()
    low[axis] += floor
    mean_volume = math.pi / 6.0 * diameter**3 * (1.0 + spread**2)  # E[(1 + u)^3], u uniform in ±spread
    area = float(np.prod(np.delete(high - low, axis)))
    top = low.copy()
    top[axis] = low[axis] + count * mean_volume / (RAIN_FRACTION * area) + 2.0 * diameter * (1.0 + spread)
    high_column = high.copy()
    high_column[axis] = top[axis]
    periodic = np.ones(3, dtype=bool)
    periodic[axis] = False
    span = None if spread == 0 else (diameter * (1.0 - spread), diameter * (1.0 + spread))
    centres, diameters = random_spheres(low, high_column, periodic, None, count, diameter, span, seed, count)
    if span is None:
        diameters = np.full(len(centres), diameter)
    return Rain(position=centres, diameter=np.asarray(diameters, dtype=float), low=wall, high=high_column, axis=axis)


def expected_height(fallen: Rain) -> float:
    """The height the rained spheres settle to, in mean diameters: their volume over the cell's area at
    ``SETTLED_FRACTION``."""
    diameter = float(fallen.diameter.mean())
    area = float(np.prod(np.delete(fallen.high - fallen.low, fallen.axis)))
    volume = float(np.sum(np.pi / 6.0 * fallen.diameter**3))
    return volume / (SETTLED_FRACTION * area) / diameter


def deposition_input(fallen: Rain, gravity: np.ndarray, density: float, friction: float) -> dict:
    """The input of ``yade_scripts/entrain_bed.py`` (format ``entrain-bed-input`` 1)."""
    diameter = float(fallen.diameter.mean())
    g = float(np.linalg.norm(gravity))
    gravity_time = math.sqrt(diameter / g)
    contact_time = CONTACT_TIME_TG * gravity_time * math.sqrt(min(1.0, STIFF_ABOVE_D / expected_height(fallen)))
    dt = contact_time / DEM_STEPS_PER_CONTACT
    axis, count = fallen.axis, len(fallen.diameter)
    pad = 2.0 * float(fallen.diameter.max())
    origin = fallen.low.copy()
    origin[axis] -= pad
    size = fallen.high - fallen.low
    size[axis] += 2.0 * pad
    periodic = [a != axis for a in range(3)]
    inset = 0.25 * 0.5 * float(fallen.diameter.min())
    bound_min, bound_max = fallen.low + inset, fallen.high - inset
    bound_min[axis] = bound_max[axis] = fallen.low[axis]
    return {
        "format": "entrain-bed-input",
        "version": 1,
        "units": "SI",
        "gravity": [float(v) for v in gravity],
        "fluid_density": 0.0,
        "fluid_time_step": dt,
        "dem_time_step": dt,
        "substeps": 1,
        "materials": [{"model": "linear", "contact_time": contact_time, "restitution": RESTITUTION,
                       "friction": float(friction), "young_modulus": None, "poisson_ratio": None}],
        "wall_material": 0,
        "frame_origin": origin.tolist(),
        "periodic_cell": {"size": size.tolist(), "periodic": periodic},
        "walls": [{"face": f"{'xyz'[axis]}-min", "axis": axis, "sense": 1, "position": float(fallen.low[axis]),
                   "bound_min": bound_min.tolist(), "bound_max": bound_max.tolist()}],
        "spheres": {
            "count": count,
            "id": list(range(count)),
            "position": fallen.position.tolist(),
            "radius": (0.5 * fallen.diameter).tolist(),
            "density": [float(density)] * count,
            "fixed": [False] * count if fallen.fixed is None else [bool(f) for f in fallen.fixed],
            "material": [0] * count,
            "velocity": [[0.0, 0.0, 0.0]] * count,
            "angular_velocity": [[0.0, 0.0, 0.0]] * count,
        },
        "settle": {
            "check_every": CHECK_EVERY,
            "max_steps": int(math.ceil(MAX_SETTLE_TG * gravity_time / dt)),
            "unbalanced_force": UNBALANCED_FORCE,
            "max_speed": MAX_SPEED_FRACTION * math.sqrt(g * diameter),
            "damping": DAMPING,
        },
    }


def settle(fallen: Rain, gravity: np.ndarray, density: float, friction: float, work_dir: Path,
           timeout: float | None = None) -> Settled:
    """Deposit ``fallen`` in YADE (files and ``logs/yade-bed.log`` in ``work_dir``)."""
    work_dir = Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    spec = deposition_input(fallen, gravity, density, friction)
    input_path, output_path = work_dir / "bed_input.json", work_dir / "settled.npz"
    input_path.write_text(json.dumps(spec), encoding="utf-8")
    env = {key: value for key, value in os.environ.items() if key not in _PYTHON_VARIABLES}
    env["OMP_NUM_THREADS"] = "1"  # one order of the force sums: the same bed, bit for bit
    script = repo_root() / "yade_scripts" / "entrain_bed.py"
    processes.run_to_completion(
        "yade-bed", [YADE_PYTHON, str(script), "--input", str(input_path), "--output", str(output_path),
                     "--yade-modules", YADE_MODULE_DIR], work_dir, work_dir / "logs", env, timeout)
    count = len(fallen.diameter)
    names = ("position", "velocity", "steps", "time", "unbalanced_force", "max_speed", "settled", "yade_version")
    out = load_npz(output_path, "yade-bed output", 64 * count * 8 + (1 << 20), names, "the deposition's output")
    position = np.asarray(out["position"], dtype=float)
    if position.shape != (count, 3) or not np.isfinite(position).all():
        raise ValueError(f"the deposition's output {output_path}: got positions of shape {position.shape}; "
                         f"accepted: {count} x 3, finite")
    return Settled(position=position, diameter=fallen.diameter, steps=int(out["steps"]), time=float(out["time"]),
                   unbalanced_force=float(out["unbalanced_force"]), max_speed=float(out["max_speed"]),
                   settled=bool(out["settled"]), yade_version=bytes(out["yade_version"]).decode("ascii", "replace"))
