"""particles.h5 for many spheres (compression, chunks, blocks), the output intervals
(run.output_every and run.vtp_every, auto), and the metrics per sphere and per set
(workflow/metrics.py, ``entrain compare --spheres``) on synthetic histories."""

import json
import math
import shutil
import xml.etree.ElementTree as ElementTree
from types import SimpleNamespace

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from fakes.participants import FakeFluid, stand_in_scene

from workflow import compare, metrics
from workflow.cli import cli
from workflow.coupler import run_scene
from workflow.errors import SceneError
from workflow.exchange import HydroForces, ParticleStates
from workflow.outputs import CHUNK_ROWS, ParticleHistory, chunk_shape, written_rows
from workflow.scene import ParticleArrays, load_scene
from workflow.scene.derived import OUTPUT_BUDGET_BYTES, auto_output_every, auto_vtp_every, output_bytes

SCENE = SimpleNamespace(to_yaml=lambda: "name: many\n")


def random_rows(count, rows, seed=3):
    rng = np.random.default_rng(seed)
    ids = np.arange(count)
    for row in range(rows):
        states = ParticleStates(
            id=ids, flags=np.zeros(count, np.uint32), radius=np.full(count, 0.001),
            position=rng.normal(size=(count, 3)), velocity=rng.normal(size=(count, 3)),
            angular_velocity=rng.normal(size=(count, 3)),
        )
        forces = HydroForces(
            id=ids, force=rng.normal(size=(count, 3)), torque=rng.normal(size=(count, 3)),
            slip_rms=rng.uniform(size=count), probe_velocity=rng.normal(size=(count, 3)),
        )
        yield row + 1, (row + 1) * 1e-3, states, forces


def test_compressed_history_reads_back_identical_and_trimmed(tmp_path):
    count, rows = 700, 10  # 700 spheres: two chunks of 350 along the spheres
    particles = ParticleArrays.of(np.zeros((count, 3)), np.full(count, 0.002), np.full(count, 2650.0))
    data = list(random_rows(count, rows))
    path = tmp_path / "particles.h5"
    with ParticleHistory(path, SCENE, particles) as history:
        for i, (step, t, states, forces) in enumerate(data, 1):
            history.append(step, t, states, forces)
            snapshot = shutil.copy(path, tmp_path / "snapshot.h5")  # as if the coupler were killed now
            with h5py.File(snapshot, "r") as live:
                assert written_rows(live) == i
                assert live["time"].shape[0] == CHUNK_ROWS * math.ceil(i / CHUNK_ROWS)  # grown in blocks
                np.testing.assert_array_equal(live["particles/hydro_force"][i - 1], forces.force)
                assert np.isnan(live["time"][i:]).all()  # allocated, not written
            assert metrics.read_history(snapshot)["velocity"].shape == (i, count, 3)
    with h5py.File(path, "r") as h5:
        force = h5["particles/hydro_force"]
        assert force.shape == (rows, count, 3)  # trimmed at close
        assert force.compression == "gzip" and force.compression_opts == 4 and force.shuffle
        assert force.chunks == (4, 350, 3) and h5["particles/slip_rms"].chunks == (4, 350)
        for name, attribute in (("position", "position"), ("velocity", "velocity"),
                                ("angular_velocity", "angular_velocity")):
            np.testing.assert_array_equal(h5[f"particles/{name}"][:], [getattr(s, attribute) for _, _, s, _ in data])
        for name, attribute in (("hydro_force", "force"), ("hydro_torque", "torque"),
                                ("slip_rms", "slip_rms"), ("probe_velocity", "probe_velocity")):
            np.testing.assert_array_equal(h5[f"particles/{name}"][:], [getattr(f, attribute) for *_, f in data])
        np.testing.assert_array_equal(h5["step"][:], np.arange(1, rows + 1))
        assert written_rows(h5) == rows


def test_chunks_keep_an_append_to_one_band_and_a_sphere_to_its_column():
    assert chunk_shape(1) == (4, 1)
    rows, spheres = chunk_shape(10_000)
    assert (rows, spheres) == (4, 667)  # 15 chunks of at most 64 KiB, the last 662 spheres wide
    assert chunk_shape(200_000)[0] == 1  # a band of 4 rows would pass 4 MiB: one row a chunk


def test_auto_output_interval_keeps_every_step_for_a_small_scene():
    scene = load_scene("tencate-e4")
    assert scene.run.output_every == "auto" and scene.derived.output_every == 1
    assert scene.derived.estimated_output_bytes == output_bytes(1, scene.derived.steps, 1)
    assert scene.derived.vtp_every == math.ceil(scene.derived.steps / 100)  # about 100 files
    assert load_scene("tencate-e4", ["run.vtp_every=7"]).derived.vtp_every == 7


def test_auto_output_interval_fits_10000_spheres_over_1e5_steps_in_the_budget(tmp_path):
    every = auto_output_every(10_000, 100_000)
    # 10 000 spheres x 152 B a row: 1412 rows fit 2 GiB, so every 71 steps (1409 rows)
    assert output_bytes(10_000, 100_000, every) <= OUTPUT_BUDGET_BYTES < output_bytes(10_000, 100_000, every - 1)
    assert every == 71
    scene_file = tmp_path / "bed.yaml"
    scene_file.write_text(
        "name: bed\ndomain: {min: [0, 0, 0], max: [0.2, 0.2, 0.1], periodic: [true, true, false]}\n"
        "gravity: [0, 0, 0]\nfluid: {density: 1000, kinematic_viscosity: 1e-6}\n"
        "particles:\n  defaults: {diameter: 0.004, density: 2650, fixed: true}\n  spheres:\n"
        "    - random: {box: {min: [0, 0, 0.002], max: [0.2, 0.2, 0.05]}, count: 10000, seed: 1}\n"
        "mesh: {cells_per_diameter: 6}\nrun: {end_time: 10, time_step: 1e-4}\n"
    )
    derived = load_scene(str(scene_file)).derived
    assert (derived.steps, derived.output_every, derived.vtp_every) == (100_000, 71, 1000)
    assert derived.estimated_output_bytes <= OUTPUT_BUDGET_BYTES
    result = CliRunner().invoke(cli, ["check", str(scene_file)])
    assert result.exit_code == 0, result.output
    assert "particles.h5        1.99 GiB  (a row every 71 steps (auto)" in result.output
    assert ".vtp series         100 files  (one every 1000 steps (auto)" in result.output


def test_auto_vtp_interval_is_never_finer_than_the_history():
    assert auto_vtp_every(10, 1) == 1
    assert auto_vtp_every(1000, 1) == 10
    assert auto_vtp_every(1000, 71) == 71


def test_coupler_writes_rows_and_vtp_files_at_their_own_intervals(tmp_path):
    scene, derived = stand_in_scene(output_every=3, vtp_every=5, steps=13)
    fluid = FakeFluid(scene, derived)
    summary = run_scene(scene, tmp_path / "run", fluid=fluid, progress=False, derived=derived)
    assert summary["status"] == "completed" and (summary["output_every"], summary["vtp_every"]) == (3, 5)
    with h5py.File(tmp_path / "run" / "particles.h5", "r") as h5:
        np.testing.assert_array_equal(h5["step"][:], [3, 6, 9, 12, 13])  # and the last step
        np.testing.assert_allclose(h5["time_step"][:], 1e-3)
    collection = ElementTree.parse(tmp_path / "run" / "particles.pvd").getroot()
    assert [d.get("file") for d in collection.iter("DataSet")] == [
        f"particles/particles_{n:08d}.vtp" for n in (5, 10, 13)]


@pytest.mark.parametrize("override, start, accepted", [
    ("run.output_every=0", "run.output_every: got 0;", "an integer >= 1 (at most 1e9)"),
    ("run.output_every=often", "run.output_every: got 'often';", "or auto"),
    ("run.vtp_every=1.5", "run.vtp_every: got 1.5;", "time steps between .vtp files, or auto"),
    ("run.vtp_every=true", "run.vtp_every: got true;", "an integer >= 1"),
    ("reference.spheres=-1", "reference.spheres: got -1;", "a sphere id >= 0"),
    ("reference.spheres=[0,0]", "reference.spheres: got [0, 0];", "distinct ids"),
    ("reference.spheres=[]", "reference.spheres: got [];", "a list of distinct ids"),
    ("reference.spheres=3", "reference.spheres: got id 3;", "ids of the scene's spheres (0 to 0)"),
])
def test_bad_intervals_and_spheres_are_refused_with_one_line(override, start, accepted):
    with pytest.raises(SceneError) as refused:
        load_scene("tencate-e4", [override])
    message = str(refused.value)
    assert message.startswith(start) and accepted in message and "\n" not in message


def test_a_curve_is_about_one_sphere(tmp_path):
    text = settling_yaml(3, ", curve: tenCate2002_velocity_Re32.2_digitized.csv, spheres: all")
    (tmp_path / "s.yaml").write_text(text)
    with pytest.raises(SceneError, match=r"^reference.spheres: got 3 spheres; accepted: one sphere with reference.curve"):
        load_scene(str(tmp_path / "s.yaml"))


# ---- metrics per sphere and per set -------------------------------------------------------

SETTLING = np.array([0.02, 0.05, 0.03])  # m/s: each sphere's terminal speed, reached at row 6


def settling_yaml(count, reference_extra=""):
    spheres = "".join(f"    - position: [{0.02 + 0.02 * i}, 0.05, 0.05]\n" for i in range(count))
    return (
        "name: settle\ndomain: {min: [0, 0, 0], max: [0.1, 0.1, 0.1]}\ngravity: [0, 0, -9.81]\n"
        "fluid: {density: 1000, kinematic_viscosity: 1e-6}\n"
        "particles:\n  defaults: {diameter: 0.01, density: 1100, fixed: true}\n  spheres:\n" + spheres +
        "mesh: {cells_per_diameter: 6}\nrun: {end_time: 0.01, time_step: 1e-3}\n"
        f"reference: {{name: test, quantity: peak_settling_speed, value: 0.04, source: synthetic{reference_extra}}}\n"
    )


def settling_run(tmp_path, reference_spheres=None, count=3):
    """A run directory whose sphere i settles at u_z = -SETTLING[i] min(1, t / 6 ms)."""
    run_dir = tmp_path / f"run{count}"
    run_dir.mkdir()
    spheres_key = "" if reference_spheres is None else f", spheres: {json.dumps(reference_spheres)}"
    (run_dir / "scene.yaml").write_text(settling_yaml(count, spheres_key))
    scene = load_scene(str(run_dir / "scene.yaml"))
    with ParticleHistory(run_dir / "particles.h5", scene, scene.derived.particles) as history:
        for step in range(1, 11):
            uz = -SETTLING[:count] * min(1.0, step / 6)
            velocity = np.zeros((count, 3))
            velocity[:, 2] = uz
            states = ParticleStates(id=np.arange(count), flags=np.ones(count, np.uint32),
                                    radius=np.full(count, 0.005), position=np.zeros((count, 3)),
                                    velocity=velocity, angular_velocity=np.zeros((count, 3)))
            history.append(step, step * 1e-3, states, HydroForces.zeros(np.arange(count)))
    (run_dir / "summary.json").write_text(json.dumps({"status": "completed", "wall_s": {"total": 1.0}}))
    return run_dir, scene


def test_peak_settling_speed_per_sphere_and_the_mean_of_a_set(tmp_path):
    run_dir, scene = settling_run(tmp_path, reference_spheres=[0, 2])
    speeds, times = metrics.peak_settling_speeds(run_dir / "particles.h5")
    np.testing.assert_allclose(speeds, SETTLING, rtol=1e-15)  # exact by construction
    np.testing.assert_allclose(times, 6e-3, rtol=1e-15)  # the first row at the terminal speed
    results = metrics.results_for(scene, run_dir)
    assert results["spheres"] == [0, 2] and results["per_sphere"]["id"] == [0, 2]
    np.testing.assert_allclose(results["per_sphere"]["value"], [0.02, 0.03], rtol=1e-15)
    assert results["value"] == pytest.approx(0.025, rel=1e-15)  # the set's mean
    assert results["relative_error"] == pytest.approx((0.025 - 0.04) / 0.04, rel=1e-12)
    assert results["set"] == pytest.approx({"count": 2, "mean": 0.025, "min": 0.02, "max": 0.03, "std": 0.005})
    assert "time_of_peak" not in results and results["per_sphere"]["time_of_peak"] == pytest.approx([6e-3, 6e-3])


def test_one_sphere_keeps_the_keys_it_had(tmp_path):
    run_dir, scene = settling_run(tmp_path, reference_spheres=1)
    results = metrics.results_for(scene, run_dir)
    assert results["value"] == pytest.approx(0.05, rel=1e-15) and results["time_of_peak"] == pytest.approx(6e-3)
    assert not {"spheres", "per_sphere", "set"} & set(results)
    single_dir, single = settling_run(tmp_path, count=1)  # the default: the first sphere
    assert set(metrics.results_for(single, single_dir)) == {
        "quantity", "reference", "reference_name", "source", "time_of_peak", "value",
        "relative_error", "metric", "error"}


def test_drag_and_torque_per_sphere():
    # three spheres in a stream of 0.1 m/s, x-forces 1, 2, 3 x 1e-4 N; torques against spins
    history = {
        "time": np.arange(1, 11) * 1e-3,
        "id": np.array([0, 1, 2]),
        "radius": np.array([0.005, 0.005, 0.01]),
        "velocity": np.zeros((10, 3, 3)),
        "hydro_force": np.tile([[1e-4, 0, 0], [2e-4, 0, 0], [3e-4, 0, 0]], (10, 1, 1)),
        "angular_velocity": np.tile([[0, 0, 2.0], [0, 3.0, 0], [1.0, 0, 0]], (10, 1, 1)),
        "hydro_torque": np.tile([[0, 0, -1e-6], [0, -2e-6, 0], [4e-6, 0, 0]], (10, 1, 1)),
    }
    scene = SimpleNamespace(fluid=SimpleNamespace(density=1000.0), flow=SimpleNamespace(inflow_velocity=0.1))
    q = 0.5 * 1000.0 * 0.1**2 * math.pi
    np.testing.assert_allclose(metrics.drag_coefficients(history, scene),
                               [1e-4 / (q * 0.005**2), 2e-4 / (q * 0.005**2), 3e-4 / (q * 0.01**2)], rtol=1e-12)
    np.testing.assert_allclose(metrics.drag_coefficients(history, scene, np.array([2])), [3e-4 / (q * 0.01**2)])
    np.testing.assert_allclose(metrics.resisting_torques(history), [1e-6, 2e-6, -4e-6], rtol=1e-12)
    assert metrics.resisting_torque(history) == pytest.approx(1e-6, rel=1e-12)  # the first sphere
    assert metrics.drag_coefficient(history, scene) == pytest.approx(
        np.mean(metrics.drag_coefficients(history, scene)), rel=1e-15)
    columns = metrics.sphere_columns(history, [2, 0], "torque")
    np.testing.assert_array_equal(columns, [2, 0])
    with pytest.raises(ValueError, match=r"spheres: got id 7; accepted: ids of the run's spheres \(0 to 2\) or all"):
        metrics.sphere_columns(history, 7, "torque")


def test_compare_spheres_option_judges_a_set(tmp_path):
    run_dir, _ = settling_run(tmp_path)
    records = compare.load_runs([run_dir], spheres="1,2")
    assert records[0].results["value"] == pytest.approx(0.04, rel=1e-15)  # mean of 0.05 and 0.03
    row = compare.table(records)[0]
    assert (row["spheres"], row["min"], row["max"]) == (2, pytest.approx(0.03), pytest.approx(0.05))
    assert compare.load_runs([run_dir])[0].results["value"] == pytest.approx(0.02)  # the first sphere
    assert compare.load_runs([run_dir], spheres="all")[0].results["set"]["count"] == 3
    t, y, _ = compare._series(records[0])
    np.testing.assert_allclose(y[-1], 0.04, rtol=1e-15)  # the set's mean settling speed
    result = CliRunner().invoke(cli, ["compare", str(run_dir), "--spheres", "all", "--plot", str(tmp_path / "c.png")])
    assert result.exit_code == 0, result.output
    assert "spheres" in result.output.splitlines()[0]


@pytest.mark.parametrize("spheres, message", [
    ("1,x", "--spheres: got '1,x'; accepted: all, a sphere id (3) or distinct ids (0,4,7)"),
    ("1,1", "--spheres: got '1,1'; accepted:"),
    ("5", "--spheres: got id 5; accepted: ids of the spheres of"),
])
def test_cli_compare_refuses_bad_spheres(tmp_path, spheres, message):
    run_dir, _ = settling_run(tmp_path)
    result = CliRunner().invoke(cli, ["compare", str(run_dir), "--spheres", spheres, "--plot", str(tmp_path / "c.png")])
    assert result.exit_code == 2 and message in result.output, result.output
    assert len(result.output.strip().splitlines()) == 1 and not (tmp_path / "c.png").exists()
