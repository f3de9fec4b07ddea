"""System test: a fixed sphere in a triply periodic box under a constant body force (issue 12).

At steady state nothing but the sphere holds the fluid back (no walls), so
the fluid's momentum balance over the box gives the sphere's force: the
body force on every cell, rho g V_box, the cells inside the sphere included
(the forcing holds that fluid at rest against the body force, and the IBM
force sum counts it). This checks that the drive reaches the particle once:
without the fluid inside the sphere the force would be rho g (V_box - V_s),
1.94 % less in this box; counted twice, 1.94 % more.

The drive is the scene's ``flow.drive: {kind: pressure_gradient, ...}``,
rendered as OpenFOAM's vectorSemiImplicitSource on all cells beside
entrainIBM (``workflow/flowcase.py``). ``benchmarks/periodic_box_drive.py``
runs the same case (and 2 ranks, longer, finer) into
``benchmarks/results/periodic_box_drive.csv``.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from workflow.coupler import run_scene
from workflow.scene import load_scene

pytestmark = pytest.mark.system

SCENE = Path(__file__).resolve().parent / "data" / "scenes" / "periodic-box-drive.yaml"
DRIVE = 1.0  # m/s2 along x, kinematic (the mean pressure gradient -dp/dx / rho): flow.drive.gradient


def test_fixed_sphere_in_a_periodic_box_carries_the_drive_on_the_whole_box(tmp_path):
    scene = load_scene(str(SCENE))
    derived = scene.derived
    run_dir = tmp_path / "run"
    summary = run_scene(scene, run_dir, progress=False, derived=derived)
    assert summary["status"] == "completed", summary.get("reason")
    log = (run_dir / "logs" / "pimpleFoam.log").read_text()
    assert "vectorSemiImplicitSource" in log  # the drive was selected
    assert summary["drive"]["gradient_applied"] == DRIVE
    with h5py.File(run_dir / "particles.h5") as h5:
        force = h5["particles/hydro_force"][:, 0, :]
    rho = scene.fluid.density
    box = float(np.prod(np.subtract(scene.domain.max, scene.domain.min)))
    sphere = 4.0 / 3.0 * np.pi * float(derived.particles.radius[0]) ** 3
    whole_box = rho * DRIVE * box  # 0.027 N

    # Steady: the force changes by under 1e-3 of itself over the last 10 % of the run
    tail = force[int(0.9 * len(force)):, 0]
    assert np.ptp(tail) < 1e-3 * whole_box, np.ptp(tail) / whole_box
    # Reference: rho g V_box (the momentum balance of the periodic box), to 1 % (issue 12);
    # measured 1.0001 at 0.2 s, 1.00002 at 0.4 s. The interior left out (0.9806) or counted
    # twice (1.0194) would both fail.
    assert force[-1, 0] == pytest.approx(whole_box, rel=0.01), force[-1, 0] / whole_box
    assert abs(force[-1, 0] / whole_box - (1 - sphere / box)) > 0.01
    # The first step: the fluid still at rest, the forcing holds only the fluid inside the sphere
    # against the body force, rho g V_s (V_s as the solid fraction gives it: measured 0.981 of it)
    assert force[0, 0] == pytest.approx(rho * DRIVE * sphere, rel=0.05)
    # Symmetric about the x axis: no lateral force beyond 1e-4 of the drag
    assert np.abs(force[-1, 1:]).max() < 1e-4 * force[-1, 0]
