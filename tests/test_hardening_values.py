"""Issue 22, scene values that passed and should not, and values accepted but absurd.

Each class has a named regression test that fails without its fix:

- the cost guard counts the DEM (a 1e-8 s contact: ten million DEM steps a fluid step);
- a linear contact so soft that spheres overlap past half a radius (100 s) is refused;
- a speed too slow to set a CFL step (1e-300 m/s: one step for the whole run) is refused;
- a turbulent start faster than the drive holds (1000 m/s against 0.14) is refused;
- a coarse wall-resolved LES (a 2-cell channel) is said by `check` and `run`;
- a prescribed path through a fixed sphere (overlap judged only at t = 0) is refused;
- ``flow.initial: map`` from random bytes or a run of another geometry is refused;
- prescribed paths stay inside their closed-form bounds (the sine that left the domain:
  not reproduced; a property test over sines and tables guards the bounds it relies on).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from fakes.cli import one_error_line
from hypothesis import given
from hypothesis import strategies as st

from workflow import prelaunch
from workflow.cli import cli
from workflow.errors import SceneError
from workflow.scene import SineMotion, TableMotion, load_scene, validate_scene
from workflow.scene.derived import COST_PER_DEM_STEP_S, COST_PER_SPHERE_DEM_STEP_S, derive
from workflow.scene.swept import motion_segments

ROOT = Path(__file__).resolve().parent.parent
E4_CONTACT = "particles.materials.nylon.contact_time"


def refused(source, *overrides: str) -> str:
    with pytest.raises(SceneError) as caught:
        derive(load_scene(source, list(overrides)))
    message = str(caught.value)
    assert len(message.splitlines()) == 1 and ": got " in message and "; accepted: " in message, message
    return message


# ---------------------------------------------------------------- the DEM in the cost guard


def test_the_cost_guard_counts_the_dem_steps_of_a_1e8_s_contact():
    derived = derive(load_scene("tencate-e4", [f"{E4_CONTACT}=1e-8"]))
    dem_steps = derived.dem_substeps * derived.steps
    assert derived.dem_substeps == 10**7  # 5 ms fluid steps, DEM steps of 1e-8 / 20
    assert derived.estimated_dem_cost_s == pytest.approx(dem_steps * (COST_PER_DEM_STEP_S + COST_PER_SPHERE_DEM_STEP_S))
    # the guard judges pimpleFoam's and the DEM's CPU together: hours, not the fluid's 36 s
    assert prelaunch.estimate(derived).cpu_s == pytest.approx(derived.estimated_cost_s + derived.estimated_dem_cost_s)
    assert prelaunch.estimate(derived).cpu_s > 3600 > 100 * derived.estimated_cost_s


def test_run_refuses_a_dem_bound_run_beyond_max_cpu_hours(runner, tmp_path, fake_coupler):
    out = tmp_path / "run"
    message = one_error_line(runner.invoke(cli, ["run", "tencate-e4", "--out", str(out), "--set",
                                                 f"{E4_CONTACT}=1e-8", "--max-cpu-hours", "1"]))
    assert message.startswith("estimated CPU time: got ") and "accepted: at most --max-cpu-hours 1" in message
    assert not out.exists() and fake_coupler.calls == []


def test_check_prints_the_dem_share_of_the_cost(runner):
    result = runner.invoke(cli, ["check", "tencate-e4", "--set", f"{E4_CONTACT}=1e-6"])
    assert result.exit_code == 0, result.stderr
    derived = derive(load_scene("tencate-e4", [f"{E4_CONTACT}=1e-6"]))
    assert (f"estimated cost      {derived.estimated_cost_s + derived.estimated_dem_cost_s:.3g} s of CPU time  "
            f"(pimpleFoam {derived.estimated_cost_s:.3g} s and the DEM {derived.estimated_dem_cost_s:.3g} s") in result.stdout


# ---------------------------------------------------------------- contacts too soft


def test_a_contact_time_of_100_s_is_refused_naming_it():
    message = refused("tencate-e4", f"{E4_CONTACT}=100")
    assert message.startswith(f"{E4_CONTACT}: got 100 s, which lets two spheres meeting at ")
    assert "accepted: at most 0.09" in message  # 0.5 R pi / v: R 7.5 mm, v 0.129 m/s (E4's terminal estimate)


def test_ten_cate_keeps_its_contact_time_of_20_ms():
    derive(load_scene("tencate-e4"))  # overlap v t_c / pi = 0.10 of the radius, under the 0.5 allowed
    derive(load_scene("tencate-e1"))


# ---------------------------------------------------------------- speeds too slow for a step


@pytest.mark.parametrize("scene, override, key", [
    ("fixed-sphere-re20", "flow.inflow_velocity=1e-300", "flow.inflow_velocity"),
    ("moving-sphere", "particles.defaults.motion={kind: constant, velocity: [1.0e-9, 0, 0]}",
     "particles.spheres[0].motion"),
])
def test_a_speed_of_1e300_sets_no_time_step(scene, override, key):
    message = refused(scene, override)
    assert message.startswith(f"{key}: got ") and "too slow to set the CFL time step" in message


def test_a_slow_speed_with_a_given_time_step_runs():
    derived = derive(load_scene("fixed-sphere-re20", ["flow.inflow_velocity=1e-12", "run.time_step=0.05"]))
    assert derived.steps == 30


# ---------------------------------------------------------------- turbulent start against the drive


def test_a_turbulent_start_faster_than_the_drive_holds_is_refused():
    message = refused("channel-les", "flow.initial.bulk_velocity=1000")
    assert message.startswith("flow.initial.bulk_velocity: got 1000 m/s; accepted: at most 0.54 m/s")


def test_a_start_faster_than_the_drive_sets_the_first_steps():
    drive = derive(load_scene("channel-les"))
    faster = derive(load_scene("channel-les", ["flow.initial.bulk_velocity=0.3"]))
    amplitude = load_scene("channel-les").flow.initial.amplitude
    assert faster.velocity_scale == pytest.approx(0.3 * (1.5 + amplitude))
    assert faster.velocity_scale > drive.velocity_scale


# ---------------------------------------------------------------- LES resolution


def test_a_two_cell_les_channel_gets_a_resolution_warning(runner, tmp_path, fake_coupler):
    checked = runner.invoke(cli, ["check", "channel-les", "--set", "mesh.cells=[2, 2, 2]"])
    assert checked.exit_code == 0
    assert ("LES resolution      too coarse for a wall-resolved LES: dx+ 360 > 100, dy+ 180 > 40, first cell "
            "dz+ 180 > 2") in checked.stdout
    ran = runner.invoke(cli, ["run", "channel-les", "--out", str(tmp_path / "run"), "--set", "mesh.cells=[2, 2, 2]",
                              "--set", "run.end_time=0.1", "--set", "run.average_from=null"])
    assert ran.exit_code == 0, ran.stderr
    assert "entrain: warning: LES resolution too coarse for a wall-resolved LES: dx+ 360 > 100" in ran.stderr
    assert "LES resolution" not in runner.invoke(cli, ["check", "channel-les"]).stdout  # 22.5, 11.2, 1.37


# ---------------------------------------------------------------- paths through fixed spheres


def _pair(motion: dict, end_time: float, fixed_at=(0.03, 0.0, 0.0)) -> dict:
    return {
        "name": "through", "domain": {"min": [-0.03, -0.025, -0.025], "max": [0.08, 0.025, 0.025]},
        "gravity": [0.0, 0.0, -9.81], "fluid": {"density": 1000.0, "kinematic_viscosity": 1e-5},
        "particles": {"defaults": {"diameter": 0.01, "density": 2650.0},
                      "spheres": [{"position": [0.0, 0.0, 0.0], "motion": motion},
                                  {"position": list(fixed_at), "fixed": True}]},
        "mesh": {"cells_per_diameter": 6}, "dem": {"backend": "prescribed"}, "run": {"end_time": end_time},
    }


@pytest.mark.parametrize("motion, end_time", [
    ({"kind": "constant", "velocity": [0.05, 0.0, 0.0]}, 0.5),  # reaches x 0.025: 5 mm from the fixed centre
    ({"kind": "sine", "amplitude": [0.04, 0.0, 0.0], "frequency": 0.3}, 1.0),  # out to 0.04 and back
    ({"kind": "table", "table": [[0.0, 0.0, 0.0, 0.0], [1.0, 0.2, 0.0, 0.0]]}, 0.6),  # 0.1 t^2: 0.036
], ids=["constant", "sine", "table"])
def test_a_prescribed_path_through_a_fixed_sphere_is_refused(motion, end_time):
    with pytest.raises(SceneError) as caught:
        derive(validate_scene(_pair(motion, end_time)))
    assert str(caught.value).startswith("particles.spheres[0].motion: got a path that runs through the fixed "
                                        "particles.spheres[1] (id 1) (centre [0.03, 0, 0]")


@pytest.mark.parametrize("motion, end_time, fixed_at", [
    ({"kind": "constant", "velocity": [0.05, 0.0, 0.0]}, 0.4, (0.03, 0.0, 0.0)),  # stops touching (gap 0)
    ({"kind": "constant", "velocity": [0.05, 0.0, 0.0]}, 1.0, (0.03, 0.0101, 0.0)),  # passes 0.1 mm clear
    ({"kind": "table", "table": [[0.0, 0.0, 0.0, 0.0], [1.0, 0.2, 0.0, 0.0]]}, 0.4, (0.03, 0.0, 0.0)),
], ids=["touching", "passing-by", "table-short"])
def test_a_path_clear_of_the_fixed_spheres_is_accepted(motion, end_time, fixed_at):
    derive(validate_scene(_pair(motion, end_time, fixed_at)))


def test_a_path_over_a_bed_of_10000_fixed_spheres_is_judged_quickly():
    side = np.arange(100) * 0.0011
    x, y = np.meshgrid(side, side, indexing="ij")
    bed = [{"position": [float(a), float(b), 0.0006], "fixed": True} for a, b in zip(x.ravel(), y.ravel())]
    raw = {
        "name": "bed", "domain": {"min": [-0.001, -0.001, 0.0], "max": [0.11, 0.11, 0.02]},
        "gravity": [0.0, 0.0, -9.81], "fluid": {"density": 1000.0, "kinematic_viscosity": 1e-6},
        "particles": {"defaults": {"diameter": 0.001, "density": 2650.0},
                      "spheres": [{"position": [0.0, 0.05, 0.005],
                                   "motion": {"kind": "constant", "velocity": [0.1, 0.0, -0.004]}}, *bed]},
        "mesh": {"cells_per_diameter": 6}, "dem": {"backend": "prescribed"}, "run": {"end_time": 1.0},
    }
    started = time.monotonic()
    with pytest.raises(SceneError, match="got a path that runs through the fixed"):
        derive(validate_scene(raw))  # it sinks 4 mm over 1 s, into the crests (0.6 mm high, its centre ends at 1 mm)
    assert time.monotonic() - started < 10.0  # a bound on a hang (measured about 1 s with the mesh)


@given(st.floats(1e-3, 1e3), st.floats(1e-4, 1e2), st.lists(st.floats(-0.1, 0.1), min_size=3, max_size=3))
def test_a_sine_path_stays_in_its_bounds_and_on_its_segment(frequency, end_time, amplitude):
    motion = SineMotion(kind="sine", amplitude=tuple(amplitude), frequency=frequency)
    low, high = motion.path_bounds((0.0, 0.0, 0.0), end_time)
    times = np.linspace(0.0, end_time, 4001)
    path = np.array(amplitude)[None, :] * np.sin(2 * math.pi * frequency * times)[:, None]
    assert (path >= low - 1e-12).all() and (path <= high + 1e-12).all()
    a, b, _ = motion_segments(motion, end_time)
    ends = np.sort(np.concatenate((a, b)) @ np.array(amplitude))
    along = path @ np.array(amplitude)
    assert along.min() >= ends[0] - 1e-12 and along.max() <= ends[1] + 1e-12


@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)), min_size=2, max_size=6),
       st.floats(0.1, 3.0))
def test_a_table_path_stays_within_its_arcs_slack_of_its_chords(velocities, end_time):
    rows = tuple((float(t), *v) for t, v in zip(np.linspace(0.0, 2.0, len(velocities)), velocities))
    motion = TableMotion(kind="table", table=rows)
    a, b, slack = motion_segments(motion, end_time)
    for t in np.linspace(0.0, end_time, 97):
        p = motion.position_at((0.0, 0.0, 0.0), t)
        ab = b - a
        s = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0, 1)
        distance = np.linalg.norm(a + s[:, None] * ab - p, axis=1)
        assert (distance - slack).min() <= 1e-9  # some arc's chord is within its slack of the path


# ---------------------------------------------------------------- map sources


def _source_run(tmp_path: Path, scene: str, overrides=(), u_bytes: bytes | None = None) -> Path:
    run = tmp_path / "source"
    (run / "case" / "system").mkdir(parents=True)
    (run / "case" / "system" / "controlDict").write_text("FoamFile {}\n")
    (run / "case" / "0.5").mkdir()
    header = b"FoamFile\n{\n    format ascii;\n    class volVectorField;\n    object U;\n}\n"
    (run / "case" / "0.5" / "U").write_bytes(header if u_bytes is None else u_bytes)
    (run / "scene.yaml").write_text(load_scene(scene, list(overrides)).to_yaml())
    return run


def _mapped(run: Path, *overrides: str):
    return derive(load_scene("channel-les", [f"flow.initial={{kind: map, run: {run}}}", *overrides]))


def test_a_map_from_a_run_of_this_geometry_is_accepted(tmp_path):
    _mapped(_source_run(tmp_path, "channel-les", ["mesh.cells=[8, 8, 10]"]))  # another mesh, the same box


def test_a_map_from_a_run_of_another_geometry_is_refused(tmp_path):
    run = _source_run(tmp_path, "channel-les", ["domain.max=[0.05, 0.025, 0.0415]"])
    with pytest.raises(SceneError, match=r"^flow.initial.run: got a run whose domain.max is \[0.05, "):
        _mapped(run)


def test_a_map_from_an_open_channel_into_a_closed_one_is_refused(tmp_path):
    with pytest.raises(SceneError, match=r"^flow.initial.run: got a run whose boundaries are "):
        _mapped(_source_run(tmp_path, "open-channel-les", ["domain.max=[0.08, 0.04, 0.04]"]))  # channel-les' box


@pytest.mark.parametrize("content", [bytes(range(256)) * 16, b""], ids=["random-bytes", "empty"])
def test_a_map_from_a_field_of_random_bytes_is_refused_without_printing_them(tmp_path, content):
    run = _source_run(tmp_path, "channel-les", u_bytes=content)
    with pytest.raises(SceneError) as caught:
        _mapped(run)
    message = str(caught.value)
    assert message.startswith("flow.initial.run: got ") and "FoamFile header of a volVectorField" in message
    assert "\x00" not in message and len(message.splitlines()) == 1


def test_a_map_from_a_directory_without_a_scene_is_refused(tmp_path):
    run = _source_run(tmp_path, "channel-les")
    (run / "scene.yaml").unlink()
    with pytest.raises(SceneError, match=r"^flow.initial.run: got '.*scene.yaml', which cannot be opened"):
        _mapped(run)
    (run / "scene.yaml").write_text(yaml.safe_dump([1, 2]))
    with pytest.raises(SceneError, match="whose scene.yaml has no domain"):
        _mapped(run)


# ---------------------------------------------------------------- the sweep's and the split's own files


@pytest.mark.parametrize("content, problem", [
    (b"[" * 200_000 + b"]" * 200_000, "JSON nested 200000 deep"), (b"[1, 2]", "top level is list"),
    (b'{"scene": "fixed-sphere-re20", "set": [], "params": [1]}', None)])
def test_a_damaged_sweep_json_is_one_line(tmp_path, content, problem):
    from test_sweep import StandInRuns

    from workflow.sweep import Sweep, parse_param

    out = tmp_path / "sweep"
    Sweep("fixed-sphere-re20", [parse_param("mesh.cells_per_diameter=6")], [], out).run(
        run_one=StandInRuns(), say=lambda _: None)
    (out / "sweep.json").write_bytes(content)
    sweep = Sweep("fixed-sphere-re20", [parse_param("mesh.cells_per_diameter=6")], [], out)
    with pytest.raises(SceneError) as caught:
        sweep.validate()
        sweep.run(run_one=StandInRuns(), say=lambda _: None)
    message = str(caught.value)
    assert message.startswith("--out: got ") and len(message.splitlines()) == 1
    assert problem is None or problem in message


def test_the_solver_clock_reads_only_the_end_of_a_huge_log(tmp_path):
    from workflow.timesplit import solver_clock_s

    log = tmp_path / "pimpleFoam.log"
    with open(log, "wb") as f:
        f.truncate(8 << 30)  # 8 GiB, sparse: reading it whole would take the time and memory
        f.seek(8 << 30)
        f.write(b"ExecutionTime = 10.5 s  ClockTime = 12 s\n\nEnd\n")
    started = time.monotonic()
    assert solver_clock_s(log) == 12.0
    assert time.monotonic() - started < 1.0
    fifo = tmp_path / "fifo.log"
    import os

    os.mkfifo(fifo)
    assert solver_clock_s(fifo) is None  # at once, without a writer
