"""System tests of the IBM library in parallel: several spheres, spheres across processor
boundaries and periodic faces (real pimpleFoam, tiny meshes, the prescribed participant).

Every solve is converged to round-off (``TIGHT``): at the default relative
tolerances two decompositions differ by ~6e-5 for solver reasons
(benchmarks/results/speed.md), which would hide what is tested here, that the
library's sums do not depend on how the mesh is split.

The 20 spheres come from ``tests/data/scenes/fixed-spheres.yaml`` (a lattice
of the ``particles:`` block).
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

TIGHT = [
    "solver.pressure.tolerance=1e-13", "solver.pressure.relative_tolerance=0",
    "solver.pressure.final_relative_tolerance=0", "solver.velocity.tolerance=1e-13",
    "solver.velocity.relative_tolerance=0", "solver.velocity.final_relative_tolerance=0",
]
FIXED_SPHERES = "tests/data/scenes/fixed-spheres.yaml"


def run(tmp_path, name, *overrides, n_procs=1, label="run"):
    scene = load_scene(name, overrides=list(overrides))
    derived = scene.derived
    run_dir = tmp_path / label
    fluid = OpenFOAMFluid(scene, derived, n_procs)
    summary = run_scene(scene, run_dir, n_procs=n_procs, fluid=fluid, progress=False, derived=derived)
    assert summary["status"] == "completed", summary.get("reason")
    log = (run_dir / "logs" / "pimpleFoam.log").read_text()
    if n_procs > 1:
        assert re.search(rf"nProcs\s*:\s*{n_procs}", log)
    with h5py.File(run_dir / "particles.h5", "r") as f:
        forces = {
            "force": f["particles/hydro_force"][...],
            "torque": f["particles/hydro_torque"][...],
            "position": f["particles/position"][...],
            "probe": f["particles/probe_velocity"][...],
        }
    return forces, log, run_dir


def test_twenty_fixed_spheres_same_forces_on_one_two_and_four_ranks_split_along_x_and_z(tmp_path):
    serial, log, run_dir = run(tmp_path, FIXED_SPHERES, *TIGHT, label="np1")
    assert serial["force"].shape == (3, 20, 3)
    assert "20 particles" in log
    by_x, log_x, _ = run(tmp_path, FIXED_SPHERES, *TIGHT, "run.decomposition=x", n_procs=2, label="x")
    by_z, log_z, _ = run(tmp_path, FIXED_SPHERES, *TIGHT, "run.decomposition=z", n_procs=2, label="z")
    # Both directions at once: 4 ranks (2 cores, oversubscribed), 2 x 1 x 2 blocks
    by_xz, _, _ = run(tmp_path, FIXED_SPHERES, *TIGHT, "run.decomposition=[2, 1, 2]", n_procs=4, label="xz")
    scale = np.abs(serial["force"]).max()
    assert scale > 0
    for parallel in (by_x, by_z, by_xz):
        # Reference: the serial run. Tolerance 1e-8 of the largest force: the
        # solvers converged to round-off, only the order of the sums differs.
        assert np.abs(parallel["force"] - serial["force"]).max() < 1e-8 * scale
        assert np.abs(parallel["torque"] - serial["torque"]).max() < 1e-8 * scale * 0.005
        # The probes (held by the ranks their stencils reach, which need not
        # share the sphere): the same velocities, NaN where not sampled
        np.testing.assert_allclose(parallel["probe"], serial["probe"], rtol=0, atol=1e-8 * 0.1, equal_nan=True)
    # Each rank held markers for only some of the spheres: the x split (at
    # x = 0.03 m) puts the columns x = 0 and 0.014 on rank 0, 0.042 and 0.056
    # on rank 1, and the column x = 0.028 on both: 12 of 20 spheres per rank
    markers = int(re.search(r"20 particles, (\d+) markers", log).group(1))
    held = int(re.search(r"at most (\d+) on one rank", log_x).group(1))
    assert held == markers * 12 // 20, (held, markers)
    # The solid fraction is written with the fields: 20 spheres' volume
    # (the corner level-set estimate: within 10 % at 6 cells per diameter).
    # Only uniform cells (h^3 each) are covered.
    alpha = _last_field(run_dir, "alphaSolid")
    h = 0.01 / 6
    volume = alpha.sum() * h**3
    expected = 20 * np.pi / 6 * 0.01**3
    assert abs(volume / expected - 1) < 0.10, volume / expected


def test_sphere_crossing_a_periodic_face_between_ranks_feels_the_force_of_one_inside(tmp_path):
    # Periodic in x (uniform cells wall to wall, 52 of h = 1.25 mm). Run A, on
    # 2 ranks split along x at x = 2.5 mm: the sphere starts at x = 0.025 on
    # rank 1 and its front half moves through the periodic face x = 0.035
    # into rank 0's cells (its forcing handed to rank 0 on the way). Run B,
    # serial: the same motion 20 cells (0.025 m) to the left, away from the
    # face. The flow is invariant under that shift, so the forces agree to
    # the solvers' round-off (1e-8 relative): no jump where A crosses.
    periodic = ["domain.periodic=[true, false, false]", "run.end_time=0.15", *TIGHT]
    crossing, log, _ = run(tmp_path, "moving-sphere", *periodic, "particles.spheres.0.position=[0.025, 0, 0]",
                           n_procs=2, label="crossing")
    inside, _, _ = run(tmp_path, "moving-sphere", *periodic, "particles.spheres.0.position=[0, 0, 0]", label="inside")
    assert crossing["position"][-1, 0, 0] + 0.005 > 0.035     # its body went through the face
    assert re.search(r"forcing of 1 sphere\(s\) handed", log)  # and into rank 0's reach
    f_a, f_b = crossing["force"][:, 0, :], inside["force"][:, 0, :]
    scale = np.abs(f_b).max()
    assert np.abs(f_a - f_b).max() < 1e-8 * scale, np.abs(f_a - f_b).max() / scale


def test_sphere_crossing_a_processor_boundary_feels_the_serial_force(tmp_path):
    # Serial against 2 ranks split along x: the sphere's centre moves from
    # x = -7.5 mm to +7.5 mm through the plane between the ranks, and comes
    # into rank 1's reach on the way (its forcing handed over). Reference:
    # the serial run, to 1e-8 relative (the solvers' round-off). The tensor mesh
    # (refinement_levels 0): the simple split's plane is then at x = 0, on the path.
    moving = ["run.end_time=0.15", "particles.spheres.0.position=[-0.0075, 0, 0]",
              "particles.defaults.motion.velocity=[0.1, 0, 0]", "mesh.refinement_levels=0",
              *TIGHT]
    serial, _, _ = run(tmp_path, "moving-sphere", *moving, label="np1")
    parallel, log, _ = run(tmp_path, "moving-sphere", *moving, n_procs=2, label="np2")
    assert re.search(r"forcing of 1 sphere\(s\) handed", log)
    scale = np.abs(serial["force"]).max()
    assert np.abs(parallel["force"] - serial["force"]).max() < 1e-8 * scale


def test_sphere_crossing_ranks_on_a_refined_mesh_feels_the_serial_force(tmp_path):
    # The same on moving-sphere's own mesh (mesh.refinement_levels auto: 1, hanging faces on
    # the uniform box's sides): the simple split then falls near the middle of the box, so of
    # the path, and the path is 30 mm, longer than the sphere's reach (its radius, the stencil
    # and the margin), so the sphere starts on one rank and is handed to the other. Reference:
    # the serial run, to 1e-8 relative.
    moving = ["run.end_time=0.3", "particles.spheres.0.position=[-0.015, 0, 0]",
              "particles.defaults.motion.velocity=[0.1, 0, 0]", *TIGHT]
    serial, _, run_dir = run(tmp_path, "moving-sphere", *moving, label="np1")
    assert (run_dir / "logs" / "refineHexMesh.log").is_file()  # the refined mesh
    parallel, log, _ = run(tmp_path, "moving-sphere", *moving, n_procs=2, label="np2")
    assert re.search(r"forcing of 1 sphere\(s\) handed", log)
    scale = np.abs(serial["force"]).max()
    assert np.abs(parallel["force"] - serial["force"]).max() < 1e-8 * scale


def _last_field(run_dir, name):
    times = [p for p in (run_dir / "case").iterdir() if p.is_dir() and re.fullmatch(r"[0-9.e+-]+", p.name)]
    latest = max((p for p in times if float(p.name) > 0), key=lambda p: float(p.name))
    from foamlib import FoamFieldFile

    return np.asarray(FoamFieldFile(latest / name).internal_field, dtype=float)


COLLISION = "tests/data/scenes/collision-in-fluid.yaml"


def test_two_free_spheres_collide_in_fluid_through_yade_and_part_while_a_fixed_one_stays_put(tmp_path):
    _, log, run_dir = run(tmp_path, COLLISION)
    with h5py.File(run_dir / "particles.h5", "r") as f:
        velocity = f["particles/velocity"][...]
        position = f["particles/position"][...]
        fixed = f["particles/fixed"][...]
        force = f["particles/hydro_force"][...]
    gap = position[:, 1, 0] - position[:, 0, 0] - 0.01
    approach = velocity[:, 1, 0] - velocity[:, 0, 0]  # < 0 while they close
    touched = int(np.argmax(gap <= 0))
    assert touched > 0 and gap.min() < 0 < gap[-1], "they must touch (overlap) and part again"
    assert (approach[:touched] < 0).all() and (approach[touched + 5:] > 0).all()
    assert gap[-1] > gap[touched + 5]  # parting: the gap grows after the contact
    # Head on and mirror-symmetric: each sphere's x velocity the other's negative (the mesh is
    # symmetric about x = 0 to round-off; the solves stop at relTol, hence 1e-3 of the speed).
    np.testing.assert_allclose(velocity[:, 0, 0], -velocity[:, 1, 0], atol=1e-3 * 0.1)
    # The rebound in a liquid: the impact Stokes number St = rho_p U D / (9 mu) = 2000 * 0.052
    # * 0.01 / (9 * 0.01) = 11.6, just above the St ~ 10 below which spheres do not rebound
    # (Gondret, Lance & Petit 2002, Phys. Fluids 14, 643; Joseph et al. 2001, J. Fluid Mech.
    # 433, 329: e / e_dry grows from 0 near St 10 to about 0.5 near St 100). So the wet
    # restitution is a small part of the dry 0.9: bounds 0.005 < e < 0.45 (measured 0.09).
    impact = -approach[touched - 1]
    rebound = approach[touched + 5:].max()
    assert 0.005 < rebound / impact < 0.45, (impact, rebound)
    # The fixed sphere beside their path: flagged, exactly where it was, at rest, though the
    # liquid pushes on it.
    assert fixed.tolist() == [False, False, True]
    np.testing.assert_array_equal(position[:, 2], np.broadcast_to([0.0, 0.015, 0.0], position[:, 2].shape))
    np.testing.assert_array_equal(velocity[:, 2], 0.0)
    assert np.abs(force[:, 2]).max() > 1e-6
    assert "3 particles" in log
