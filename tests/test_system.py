"""System tests: Debian's real pimpleFoam with our IBM library, on tiny meshes.

Each run goes through the real coupler (workflow.coupler.run_scene), the real
OpenFOAM participant and the prescribed-motion participant. They need
`make setup` (the library in build/lib); they do not skip without it.
"""

import re

import h5py
import numpy as np
import pytest

from adapters.openfoam import OpenFOAMFluid
from workflow.coupler import run_scene
from workflow.scene.derived import derive
from workflow.scene import load_scene

pytestmark = pytest.mark.system


def run(tmp_path, name, *overrides, n_procs=1, fluid_class=OpenFOAMFluid, label="run"):
    scene = load_scene(name, overrides=list(overrides))
    derived = derive(scene)
    run_dir = tmp_path / label
    fluid = fluid_class(scene, derived, n_procs)
    summary = run_scene(scene, run_dir, n_procs=n_procs, fluid=fluid, progress=False, derived=derived)
    return summary, run_dir, scene, derived


def history(run_dir):
    with h5py.File(run_dir / "particles.h5", "r") as f:
        return {
            "force": f["particles/hydro_force"][:, 0, :],
            "torque": f["particles/hydro_torque"][:, 0, :],
            "slip": f["particles/slip_rms"][:, 0],
            "position": f["particles/position"][:, 0, :],
            "probe": f["particles/probe_velocity"][:, 0, :],
        }


def test_sphere_at_rest_in_fluid_at_rest_feels_no_force(tmp_path):
    summary, run_dir, scene, derived = run(tmp_path, "sphere-at-rest")
    assert summary["status"] == "completed", summary.get("reason")
    h = history(run_dir)
    assert h["force"].shape == (derived.steps, 3)
    # Reference: no flow and no hydrostatic part in pimpleFoam's kinematic
    # pressure (buoyancy is the particle side's), so F = 0 and T = 0; the
    # tolerance is round-off against the sphere's weight (~1e-2 N).
    assert np.abs(h["force"]).max() < 1e-12
    assert np.abs(h["torque"]).max() < 1e-15


def test_moving_sphere_feels_a_drag_opposed_to_its_motion(tmp_path):
    summary, run_dir, scene, derived = run(tmp_path, "moving-sphere")
    assert summary["status"] == "completed", summary.get("reason")
    h = history(run_dir)
    fx = h["force"][:, 0]
    # Moving along +x: the drag points along -x at every step, and the
    # lateral components are small (the motion is symmetric about the x axis).
    assert (fx < 0).all(), fx
    assert np.abs(h["force"][:, 1:]).max() < 0.05 * np.abs(fx).max()
    # Reference: an impulsively started sphere feels at least its steady drag
    # (the history force adds to it). Clift-Grace-Weber at Re = U D / nu = 50:
    # Cd = 1.574, F = Cd rho U^2 pi R^2 / 2. Lower bound 0.9 F for the
    # discretisation; upper bound 5 F (early times and the closed box).
    radius = float(derived.particles.radius[0])
    u = 0.05
    steady = 1.574 * 0.5 * scene.fluid.density * u**2 * np.pi * radius**2
    assert 0.9 * steady < -fx[-1] < 5 * steady, (-fx[-1], steady)
    # The forcing imposes the rigid-body velocity at the markers: slip under
    # 5 % of the speed by the end of the run.
    assert h["slip"][-1] < 0.05 * u


def test_forces_do_not_depend_on_the_number_of_ranks(tmp_path):
    # The sphere (centre x = 0, radius 5 mm) straddles the plane x = 2.5 mm
    # where `simple` decomposition splits the box between the two ranks.
    # Every solve converged to round-off, so that only the order of the
    # parallel sums differs.
    tight = ["solver.pressure.tolerance=1e-13", "solver.pressure.relative_tolerance=0",
             "solver.pressure.final_relative_tolerance=0", "solver.velocity.tolerance=1e-13",
             "solver.velocity.relative_tolerance=0", "solver.velocity.final_relative_tolerance=0"]
    # The probe (x_p + 0.25 D, 0.65 D above) starts on the plane x = 2.5 mm too: its
    # stencil's partial sums come from both ranks
    tight.append("ibm.probe_offset=[0.25, 0, 0.65]")
    serial, serial_dir, scene, derived = run(tmp_path, "moving-sphere", *tight, label="np1")
    parallel, parallel_dir, _, _ = run(tmp_path, "moving-sphere", *tight, n_procs=2, label="np2")
    assert serial["status"] == "completed", serial.get("reason")
    assert parallel["status"] == "completed", parallel.get("reason")
    log = (parallel_dir / "logs" / "pimpleFoam.log").read_text()
    assert re.search(r"nProcs\s*:\s*2", log)
    a, b = history(serial_dir), history(parallel_dir)
    scale = np.abs(a["force"]).max()
    # Same forces to 1e-8 relative (round-off of the solvers' parallel sums)
    assert np.abs(a["force"] - b["force"]).max() < 1e-8 * scale
    assert np.abs(a["torque"] - b["torque"]).max() < 1e-8 * scale * 0.005 + 1e-15
    # The probe velocity likewise (its stencil lies in the uniform box: finite on both)
    assert np.isfinite(a["probe"]).all() and np.isfinite(b["probe"]).all()
    speed = np.abs(a["probe"]).max()
    assert speed > 1e-3  # the moving sphere stirs the fluid at the probe
    assert np.abs(a["probe"] - b["probe"]).max() < 1e-8 * speed


def test_socket_and_file_transports_give_the_same_forces(tmp_path):
    by_socket, socket_dir, _, _ = run(tmp_path, "moving-sphere", "coupling.transport=socket", label="socket")
    by_file, file_dir, _, _ = run(tmp_path, "moving-sphere", "coupling.transport=file", label="file")
    assert by_socket["status"] == by_file["status"] == "completed"
    # Binary float64 on both transports: identical to the last bit
    np.testing.assert_array_equal(history(socket_dir)["force"], history(file_dir)["force"])


def test_fixed_sphere_probe_upstream_sees_the_inflow_slowed(tmp_path):
    # Fixed sphere D = 10 mm at the origin in uniform inflow U = 0.1 m/s along x
    # (Re 20), 6 cells per diameter; a refinement margin of 0.75 D puts the probe
    # (0.75 D upstream, 0.65 D above the centre: about a diameter from it) and its
    # stencil inside the uniform box.
    summary, run_dir, scene, derived = run(
        tmp_path, "fixed-sphere-re20", "mesh.cells_per_diameter=6", "mesh.refinement_margin=0.75",
        "run.end_time=0.3",
    )
    assert summary["status"] == "completed", summary.get("reason")
    probe = history(run_dir)["probe"]
    assert probe.shape == (summary["steps"], 3) and np.isfinite(probe).all()
    u = scene.flow.inflow_velocity
    ux, uy, uz = probe[-1]
    # References at the probe (r = 1.985 R, 139 degrees from the downstream axis):
    # Stokes flow gives u = (0.43, 0, 0.14) U, potential flow (0.95, 0, 0.10) U; at
    # Re 20 the upstream flow lies between the two in x (measured 0.855 U at 6 cells
    # per diameter, t = 0.3 s) and is deflected up over the sphere (measured
    # 0.20 U: the coarse boundary layer displaces it more than either limit).
    assert 0.43 * u < ux < 0.95 * u, probe[-1]
    assert 0.05 * u < uz < 0.4 * u, probe[-1]
    # The probe lies in the plane of symmetry y = 0 (measured 2e-5 U: solver tolerances)
    assert abs(uy) < 1e-3 * u, probe[-1]


class _WrongBoxFluid(OpenFOAMFluid):
    """Renders the case, then claims a uniform box larger than the mesh has."""

    def prepare(self, run_dir):
        super().prepare(run_dir)
        fv_options = self.case_dir / "constant" / "fvOptions"
        text = fv_options.read_text()
        h = self.derived.cell_size
        lo, hi = self.derived.refined_box
        wider = f"uniformBoxMax ({float(hi[0] + 4 * h)!r} {float(hi[1])!r} {float(hi[2])!r});"
        text, n = re.subn(r"uniformBoxMax \([^)]*\);", wider, text)
        assert n == 1
        fv_options.write_text(text)


def test_library_refuses_markers_over_non_uniform_cells(tmp_path):
    summary, run_dir, _, _ = run(tmp_path, "moving-sphere", fluid_class=_WrongBoxFluid)
    assert summary["status"] == "failed"
    assert "pimpleFoam" in summary["reason"]
    # The reason is the library's own message, not a Python traceback
    assert "not uniform" in summary["reason"]


SETTLING = "tests/data/scenes/settling-sphere.yaml"


def test_sphere_resting_on_the_floor_stays_at_rest(tmp_path):
    # Coupled for real (pimpleFoam + YADE). The sphere starts 10 um above the
    # floor of the closed box and settles into contact. A wet contact: impact
    # Stokes numbers here are far below 10, where spheres do not rebound
    # (Gondret et al. 2002), so restitution 0.1. (With the dry default 0.9 it
    # keeps rattling at ~1e-3 m/s: the staggered fluid force feeds the
    # contact oscillation — recorded in the issue notes, not hidden here.)
    summary, run_dir, scene, derived = run(
        tmp_path, SETTLING,
        "particles.spheres.0.position=[0, 0, -0.02499]", "run.end_time=0.03", "run.time_step=0.001",
        "particles.materials.default.restitution=0.1",
    )
    assert summary["status"] == "completed", summary.get("reason")
    with h5py.File(run_dir / "particles.h5", "r") as f:
        velocity = f["particles/velocity"][:, 0, :]
        position = f["particles/position"][:, 0, :]
    # Reference: at rest on the floor. Tolerance: 1e-5 m/s over the last 10
    # steps (the sphere's buoyant free fall would reach 0.15 m/s in 0.03 s),
    # and it does not sink more than 1 % of its radius into the floor.
    assert np.abs(velocity[-10:]).max() < 1e-5
    floor = scene.domain.min[2]
    assert position[-1, 2] - floor > 0.99 * float(scene.derived.particles.radius[0])


def test_sphere_crossing_a_cyclic_boundary_feels_a_smooth_drag(tmp_path):
    # Periodic in x: the sphere (radius 5 mm) starts 2 mm inside x = 0.035 m
    # (whose cyclic partner is x = -0.03) and moves through it, so its markers,
    # their kernel stencils and its covered cells wrap across the cyclic pair.
    summary, run_dir, scene, derived = run(
        tmp_path, "moving-sphere",
        "domain.periodic=[true, false, false]", "particles.spheres.0.position=[0.028, 0, 0]",
        "run.end_time=0.2",
    )
    assert summary["status"] == "completed", summary.get("reason")
    boundary = (run_dir / "case" / "constant" / "polyMesh" / "boundary").read_text()
    assert "cyclic" in boundary
    h = history(run_dir)
    assert h["position"][-1, 0] > scene.domain.max[0]      # it went through
    fx = h["force"][:, 0]
    # After the start-up (5 steps): a drag opposed to the motion that changes
    # by under 10 % from one step to the next while the sphere crosses;
    # reference: the same sphere in the same box without the cyclic pair
    # settles to a steady drag (test_moving_sphere_feels_a_drag_opposed_to_its_motion).
    steady = fx[5:]
    assert (steady < 0).all(), fx
    assert np.abs(np.diff(steady) / steady[1:]).max() < 0.10, fx


def test_rotating_sphere_torque_against_stokes(tmp_path):
    summary, run_dir, scene, derived = run(tmp_path, "rotating-sphere")
    assert summary["status"] == "completed", summary.get("reason")
    mu = scene.fluid.density * scene.fluid.kinematic_viscosity
    omega = scene.particles.defaults.motion.angular_velocity[2]
    # Reference: Stokes flow (omega R^2 / nu = 0.025), T = -8 pi mu R^3 omega
    # about the rotation axis (Lamb 1932, art. 334); the walls 3 D away raise
    # it by < 0.5 %. Tolerance 7 % at 8 cells per diameter: the diffuse
    # interface puts the effective surface within about 0.1 h of R, and the
    # torque goes as R^3 (3 x 0.1 / 4 = 7.5 %). Measured: -4.7 %.
    stokes = 8 * np.pi * mu * float(scene.derived.particles.radius[0])**3 * omega
    torque = history(run_dir)["torque"]
    window = torque[-max(1, len(torque) // 10):].mean(axis=0)
    assert -window[2] == pytest.approx(stokes, rel=0.07)
    assert np.abs(window[:2]).max() < 0.01 * stokes  # no torque about the other axes
    assert summary["results"]["quantity"] == "torque"
    assert scene.reference.value == pytest.approx(stokes, rel=1e-5)  # the scene's value, to 6 digits
    expected_error = abs(-window[2] - scene.reference.value) / scene.reference.value
    assert summary["results"]["error"] == pytest.approx(expected_error, rel=1e-9)


def test_fluid_courant_number_beyond_its_limit_stops_the_run_as_unstable(tmp_path):
    # The moving sphere at 0.05 m/s with h = 1.25 mm: Courant number 0.4 at
    # dt = 0.01 s. A limit of 0.2 is crossed at the first step.
    summary, run_dir, scene, derived = run(
        tmp_path, "moving-sphere", "run.time_step=0.01", "run.end_time=0.05", "run.max_courant=0.2")
    assert summary["status"] == "unstable"
    assert re.match(r"unstable at step 1: the fluid Courant number [0-9.]+ exceeds its limit 0.2 "
                    r"\(run.max_courant\) at \(", summary["reason"]), summary["reason"]
    assert summary["steps"] == 0


def test_cli_sweep_runs_the_real_programs_and_resumes(tmp_path):
    from click.testing import CliRunner

    from workflow.cli import cli

    args = ["sweep", "rotating-sphere", "--param", "ibm.forcing_iterations=1,2",
            "--set", "run.end_time=0.02", "--out", str(tmp_path / "sweep")]
    first = CliRunner().invoke(cli, args)
    assert first.exit_code == 0, first.output
    rows = (tmp_path / "sweep" / "sweep.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0].startswith("run,ibm.forcing_iterations,status")
    assert all(",completed,torque," in row for row in rows[1:])
    assert (tmp_path / "sweep" / "error_vs_cost.png").is_file()
    again = CliRunner().invoke(cli, args)
    assert again.exit_code == 0 and again.output.count(": kept (completed)") == 2, again.output
    # a kept run whose numerics today's settings would write otherwise (here: its PISO
    # correctors, as when a default or an auto rule changes) runs again; the other stays kept
    solution = next((tmp_path / "sweep" / "runs").iterdir()) / "case" / "system" / "fvSolution"
    solution.write_text(solution.read_text().replace("nCorrectors", "nCorrectors 7;\n    nCorrectorsWas", 1))
    third = CliRunner().invoke(cli, args)
    assert third.exit_code == 0 and third.output.count(": kept (completed)") == 1, third.output
    assert third.output.count("running again (its earlier run's system/fvSolution differ from today's settings)") == 1
    assert "nCorrectorsWas" not in solution.read_text()  # re-run: the case written anew


def _adaptive_record(run_dir):
    with h5py.File(run_dir / "particles.h5", "r") as f:
        return f["time"][:], f["time_step"][:], f["courant"][:]


def _last_time_directory(run_dir):
    case = run_dir / "case"
    times = [float(p.name) for p in case.iterdir() if p.is_dir() and re.fullmatch(r"[0-9.e+-]+", p.name)]
    return max(times)


@pytest.mark.parametrize(
    "name, overrides",
    [
        ("moving-sphere", ["mesh.cells_per_diameter=6"]),
        # YADE moves the sphere: its DEM substeps follow the varying fluid step
        ("tencate-e4", ["mesh.cells_per_diameter=6", "run.end_time=0.12"]),
    ],
    ids=["prescribed", "yade"],
)
def test_adaptive_time_step_runs_through_the_exchange_and_is_recorded(tmp_path, name, overrides):
    summary, run_dir, scene, derived = run(tmp_path, name, "run.adaptive_time_step=true", *overrides)
    assert summary["status"] == "completed", summary.get("reason")
    times, time_step, courant = _adaptive_record(run_dir)
    end = scene.run.end_time
    # The step varies, adds up to end_time, and the last row is end_time exactly
    assert time_step.max() > 1.05 * time_step.min(), time_step
    assert times[-1] == end
    assert time_step.sum() == pytest.approx(end, rel=1e-12)
    np.testing.assert_allclose(np.diff(times), time_step[1:], rtol=1e-9)
    # The fluid's own clock: its last time directory is end_time (to the 12 digits written)
    assert _last_time_directory(run_dir) == pytest.approx(end, rel=1e-11)
    # The library's Courant number (every step, in FORCES): positive once the flow moves,
    # below the run's stop (run.max_courant 1) and, after the two steps of the impulsive
    # start, within 30 % above the target run.cfl = 0.5 (the controller aims at it from
    # the last step's number; the tolerance is the flow's own change over one step).
    assert (courant[1:] > 0).all()
    assert courant.max() < scene.run.max_courant, courant
    assert courant[2:].max() < 1.3 * scene.run.cfl, courant
    assert (time_step[1:] / time_step[:-1]).max() <= 1.2 * (1 + 1e-12)
    assert time_step.max() <= derived.max_time_step * (1 + 1e-12)
    assert summary["time_steps"]["max"] == pytest.approx(time_step.max(), rel=1e-12)
    assert not np.isnan(history(run_dir)["force"]).any()


def test_library_refuses_a_states_time_that_does_not_follow(tmp_path, monkeypatch):
    # A controller gone wrong: step 2 "ends" where step 1 did. The library must stop
    # (one line naming the time) rather than impose a step of 0 and divide by it.
    import workflow.coupler as coupler
    from workflow.timestep import AdaptiveSteps, Step

    class Stuck(AdaptiveSteps):
        def next(self, step, courant, speed=0.0):
            return Step(step.n + 1, step.time, 0.0, False)

    monkeypatch.setattr(coupler, "AdaptiveSteps", Stuck)
    summary, _, _, derived = run(tmp_path, "moving-sphere", "mesh.cells_per_diameter=6",
                                 "run.adaptive_time_step=true", "coupling.timeout=20")
    assert summary["status"] == "failed"
    found = re.search(r"entrainIBM: time: STATES\(2\) is for t = (\S+) s, which does not follow the "
                      r"fluid's t = (\S+) s", summary["reason"])
    assert found, summary["reason"]
    # both the end of step 1, the first step
    assert float(found[1]) == float(found[2]) == pytest.approx(derived.time_step, rel=1e-12)
