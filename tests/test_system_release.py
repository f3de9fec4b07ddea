"""System test of run.release_time: a YADE sphere held in fluid under gravity, then released.

Real pimpleFoam + YADE (``tests/data/scenes/settling-sphere.yaml``: a 10 mm
sphere of twice the fluid's density in a closed 6 D box, 10 steps of 0.5 ms),
released after 5 steps, on 1 rank and on 2 ranks split along x at x = 0,
through the sphere's centre (so it is shared across the processor boundary
when the library sees its flag cleared). Solves converged to round-off
(``TIGHT``, as in test_system_spheres.py) so that the two decompositions
differ only by the order of the parallel sums.
"""

from __future__ import annotations

import re

import h5py
import numpy as np
import pytest

from adapters.openfoam import OpenFOAMFluid
from workflow.coupler import run_scene
from workflow.scene import load_scene

pytestmark = pytest.mark.system

SETTLING = "tests/data/scenes/settling-sphere.yaml"
TIGHT = [
    "solver.pressure.tolerance=1e-13", "solver.pressure.relative_tolerance=0",
    "solver.pressure.final_relative_tolerance=0", "solver.velocity.tolerance=1e-13",
    "solver.velocity.relative_tolerance=0", "solver.velocity.final_relative_tolerance=0",
]
RELEASE = 0.0025  # 5 of the scene's 10 steps of 0.5 ms


def run(tmp_path, *overrides, n_procs=1, label="run"):
    scene = load_scene(SETTLING, overrides=[*TIGHT, *overrides])
    derived = scene.derived
    run_dir = tmp_path / label
    fluid = OpenFOAMFluid(scene, derived, n_procs)
    summary = run_scene(scene, run_dir, n_procs=n_procs, fluid=fluid, progress=False, derived=derived)
    assert summary["status"] == "completed", summary.get("reason")
    with h5py.File(run_dir / "particles.h5", "r") as f:
        rows = {
            "time": f["time"][:],
            "position": f["particles/position"][:, 0, :],
            "velocity": f["particles/velocity"][:, 0, :],
            "force": f["particles/hydro_force"][:, 0, :],
        }
    return summary, rows, run_dir


def test_sphere_held_in_fluid_stays_bitwise_in_place_until_release_then_falls_on_one_and_two_ranks(tmp_path):
    held_summary, held, _ = run(tmp_path, f"run.release_time={RELEASE}", label="np1")
    initial = np.zeros(3)  # the scene's sphere
    # Phases: the spin-up ends at the release, exactly at T (a whole number of steps)
    assert held_summary["phases"] == [
        {"name": "spin_up", "start": 0.0, "end": RELEASE, "first_step": 1, "last_step": 5},
        {"name": "released", "start": RELEASE, "end": 0.005, "first_step": 6, "last_step": 10},
    ]
    spin_up = held["time"] <= RELEASE * (1 + 1e-9)
    assert spin_up.sum() == 5
    # Held: bitwise at its initial position and at rest through t = T (row 5 is the state at T)
    assert (held["position"][spin_up] == initial).all()
    assert (held["velocity"][spin_up] == 0.0).all()
    # Its force before T is the fluid's: FORCES of a fixed sphere in fluid at rest, which stays at
    # rest (no hydrostatic part in the kinematic pressure), so 0 to round-off; reference: the
    # buoyant weight it would feel were it not the fluid's force, (rho_p - rho_f) V g = 5.1e-3 N.
    assert np.abs(held["force"][spin_up]).max() < 1e-12
    # Released: it falls (velocity and displacement downward at every row after T) and the fluid
    # resists (an upward force by the end); bound: at most the buoyant free fall's speed
    # (rho_p - rho_f) / rho_p g (t - T) = 4.905 m/s2 x 2.5 ms = 0.0123 m/s.
    after = ~spin_up
    assert (held["velocity"][after, 2] < 0).all() and (held["position"][after, 2] < 0).all()
    assert -held["velocity"][-1, 2] < 4.905 * (0.005 - RELEASE) * (1 + 1e-9)
    assert held["force"][-1, 2] > 0

    # Reference for the released phase: the same sphere released at t = 0 (the fluid around a
    # held sphere stays at rest, so the state at T is the state at 0): the same path and forces
    # after T as from 0, to 1e-9 of the largest value (measured: bitwise equal).
    _, free, _ = run(tmp_path, "run.end_time=0.0025", label="free")
    for key in ("position", "velocity", "force"):
        scale = np.abs(free[key]).max()
        assert scale > 0
        assert np.abs(held[key][after] - free[key]).max() <= 1e-9 * scale, key

    # 2 ranks split at x = 0, through the sphere: the same bits in place, the same fall
    # (reference: the serial run, to 1e-8 of the largest value: the solvers' round-off)
    two_summary, two, run_dir = run(tmp_path, f"run.release_time={RELEASE}", "run.decomposition=x",
                                    n_procs=2, label="np2")
    log = (run_dir / "logs" / "pimpleFoam.log").read_text()
    assert re.search(r"nProcs\s*:\s*2", log)
    assert two_summary["phases"] == held_summary["phases"]
    assert (two["position"][spin_up] == initial).all() and (two["velocity"][spin_up] == 0.0).all()
    assert np.abs(two["force"][spin_up]).max() < 1e-12
    for key in ("position", "velocity", "force"):
        scale = np.abs(held[key]).max()
        assert np.abs(two[key] - held[key]).max() <= 1e-8 * scale, key


def test_prescribed_sphere_released_with_a_move_in_that_step_on_one_and_two_ranks(tmp_path):
    # moving-sphere (0.05 m/s along +x, 8 steps of 12.5 ms) held for 4 steps: its first free
    # STATES carry the flag cleared *and* a new position (x0 + v dt), which the library follows
    # as a moving sphere. On 2 ranks the sphere straddles the plane x = 2.5 mm between them.
    def moving(*overrides, n_procs=1, label):
        scene = load_scene("moving-sphere", overrides=[*TIGHT, *overrides])
        run_dir = tmp_path / label
        summary = run_scene(scene, run_dir, n_procs=n_procs, fluid=OpenFOAMFluid(scene, scene.derived, n_procs),
                            progress=False, derived=scene.derived)
        assert summary["status"] == "completed", summary.get("reason")
        with h5py.File(run_dir / "particles.h5", "r") as f:
            return summary, {"time": f["time"][:], "position": f["particles/position"][:, 0, :],
                             "force": f["particles/hydro_force"][:, 0, :]}

    release = 0.05
    summary, one = moving(f"run.release_time={release}", label="np1")
    assert [(p["name"], p["last_step"]) for p in summary["phases"]] == [("spin_up", 4), ("released", 8)]
    held = one["time"] <= release * (1 + 1e-9)
    assert held.sum() == 4
    assert (one["position"][held] == 0.0).all()
    # At rest in fluid at rest: no force (no hydrostatics in the kinematic pressure)
    assert np.abs(one["force"][held]).max() < 1e-12
    # Released: the motion from T_r = 0.05 s (reference: x0 + v (t - T_r), to round-off)
    np.testing.assert_allclose(one["position"][~held, 0], 0.05 * (one["time"][~held] - release), rtol=1e-12)
    assert (one["force"][~held, 0] < 0).all()  # a drag opposed to the motion
    # (No reference from the same motion started at t = 0: there the library starts the fluid
    # inside the sphere with its rigid motion, while a release starts it impulsively from rest;
    # measured: the first released step's drag 11 % above the first step's from t = 0.)
    # 2 ranks: the serial forces to 1e-8 relative (the solvers' round-off)
    scale = np.abs(one["force"]).max()
    _, two = moving(f"run.release_time={release}", n_procs=2, label="np2")
    assert np.abs(two["force"] - one["force"]).max() <= 1e-8 * scale
    assert (two["position"] == one["position"]).all()
