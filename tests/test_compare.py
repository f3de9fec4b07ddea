"""Unit tests of workflow/compare.py and ``entrain compare``.

Run directories are written with the real output writers (particles.h5 by
ParticleHistory) from histories whose errors are known by construction: a
settling curve equal to ten Cate's E4 data, and the same curve times 0.9.
"""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from workflow.exchange import HydroForces, ParticleStates
from workflow import compare
from workflow.cli import cli
from workflow.outputs import ParticleHistory
from workflow.reference_data import load_curve
from workflow.scene import load_scene


def write_run(run_dir, scene_name, overrides, scale):
    """A run directory whose u_z(t) is ``scale`` times the scene's reference curve."""
    scene = load_scene(scene_name, overrides)
    run_dir.mkdir(parents=True)
    (run_dir / "scene.yaml").write_text(scene.to_yaml())
    t_ref, u_ref = load_curve(scene.reference.curve)
    times = np.union1d(np.linspace(0.0, t_ref[-1], 400), t_ref)  # the data times included
    uz = scale * np.interp(times, t_ref, u_ref)
    with ParticleHistory(run_dir / "particles.h5", scene, scene.derived.particles) as history:
        for step, (t, u) in enumerate(zip(times, uz), 1):
            states = ParticleStates(
                id=[0], flags=[0], radius=scene.derived.particles.radius, position=[[0.0, 0.0, 0.1]],
                velocity=[[0.0, 0.0, u]], angular_velocity=np.zeros((1, 3)),
            )
            forces = HydroForces(id=[0], force=np.zeros((1, 3)), torque=np.zeros((1, 3)), slip_rms=[0.0])
            history.append(step, t, states, forces)
    # the summary's own results (as entrain run writes them) are not what compare reports
    stale = {"quantity": "peak_settling_speed", "value": -1.0, "reference": -1.0, "error": -1.0}
    (run_dir / "summary.json").write_text(json.dumps({"status": "completed", "cpu_s": 10.0 * scale,
                                                      "wall_s": {"total": 11.0}, "results": stale}))
    return run_dir


def test_table_recomputes_the_metrics_and_lists_what_differs(tmp_path):
    exact = write_run(tmp_path / "exact", "tencate-e4", ["mesh.cells_per_diameter=8"], 1.0)
    slow = write_run(tmp_path / "slow", "tencate-e4", ["mesh.cells_per_diameter=12"], 0.9)
    rows = compare.table(compare.load_runs([exact, slow]))
    assert [r["run"] for r in rows] == ["exact", "slow"]
    assert [r["mesh.cells_per_diameter"] for r in rows] == [8, 12]
    # reference: ten Cate E4 (0.12224 m/s peak; the digitised curve). The curve
    # sampled at the data times (and between them) matches them to round-off,
    # and 0.9 times it is 10 % off in L2 and in the peak.
    assert rows[0]["curve_l2_error"] == pytest.approx(0.0, abs=1e-12)
    assert rows[1]["curve_l2_error"] == pytest.approx(0.1, rel=1e-9)
    assert rows[1]["error"] == pytest.approx(0.1, rel=1e-9)  # E4's declared metric: curve_l2_error
    peak = max(abs(load_curve("tenCate2002_velocity_Re32.2_digitized.csv")[1]))
    assert rows[1]["value"] == pytest.approx(0.9 * peak, rel=1e-6)
    assert "status" in compare.format_table(rows).splitlines()[0]


def test_reference_of_another_scene_and_the_plot(tmp_path):
    run = write_run(tmp_path / "run", "tencate-e4", [], 1.0)
    records = compare.load_runs([run], reference="tencate-e1")
    assert records[0].results["reference"] == pytest.approx(0.035986)
    assert compare.table(records)[0]["reference"] == pytest.approx(0.035986)
    path = compare.plot(records, tmp_path / "cmp.png")
    assert path.stat().st_size > 1000


@pytest.mark.parametrize("extra, key", [
    (["--reference", "nope"], "--reference: got 'nope'; accepted: one of"),
    ([], "RUN_DIR: got"),
])
def test_cli_compare_bad_input_exits_2(tmp_path, extra, key):
    good = write_run(tmp_path / "good", "tencate-e4", [], 1.0)
    args = [str(good)] if extra else [str(good), str(tmp_path / "missing")]
    result = CliRunner().invoke(cli, ["compare", *args, *extra, "--plot", str(tmp_path / "c.png")])
    assert result.exit_code == 2, result.output
    assert key in result.output
    assert not (tmp_path / "c.png").exists()


def test_cli_compare_prints_the_table_and_writes_the_plot(tmp_path):
    a = write_run(tmp_path / "a", "tencate-e4", [], 1.0)
    b = write_run(tmp_path / "b", "tencate-e4", ["ibm.forcing_iterations=3"], 0.95)
    result = CliRunner().invoke(cli, ["compare", str(a), str(b), "--plot", str(tmp_path / "c.png")])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert "ibm.forcing_iterations" in lines[0]
    assert lines[1].startswith("a ") and lines[2].startswith("b ")
    assert (tmp_path / "c.png").stat().st_size > 1000


def test_curve_is_compared_only_while_the_sphere_is_a_diameter_above_the_floor(tmp_path):
    from workflow import metrics

    scene = load_scene("tencate-e4")
    assert scene.reference.curve_min_gap == 1.0
    t_ref, u_ref = load_curve(scene.reference.curve)
    times = np.union1d(np.linspace(0.0, t_ref[-1], 400), t_ref)
    # centre falling linearly from 0.1275 m to one radius above the floor (z = 0.0075)
    # at the last time: the gap 0.12 (1 - t / t_end) drops below D = 0.015 m at
    # t = t_end (1 - 0.015 / 0.12) = 0.875 t_end
    z = 0.1275 - 0.12 * times / times[-1]
    history = {
        "time": times, "radius": np.array([0.0075]),
        "position": np.stack([np.zeros_like(z), np.zeros_like(z), z], axis=1)[:, None, :],
        "velocity": np.stack([np.zeros_like(z), np.zeros_like(z), np.interp(times, t_ref, u_ref)],
                             axis=1)[:, None, :],
    }
    until = metrics.time_of_gap(history, scene, 1.0)
    first_close = times[np.argmax(0.12 * (1 - times / times[-1]) < 0.015)]
    assert until == first_close and until == pytest.approx(0.875 * times[-1], abs=0.01)
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    with ParticleHistory(run_dir / "particles.h5", scene, scene.derived.particles) as out:
        for step, (t, zi, ui) in enumerate(zip(times, z, history["velocity"][:, 0, 2]), 1):
            states = ParticleStates(id=[0], flags=[0], radius=[0.0075], position=[[0.0, 0.0, zi]],
                                    velocity=[[0.0, 0.0, ui]], angular_velocity=np.zeros((1, 3)))
            out.append(step, t, states, HydroForces(id=[0], force=np.zeros((1, 3)),
                                                    torque=np.zeros((1, 3)), slip_rms=[0.0]))
    curve = metrics.results_for(scene, run_dir)["curve"]
    assert curve["until_time"] == pytest.approx(until)
    assert curve["points"] == int((t_ref <= until).sum()) < len(t_ref)
    assert curve["l2_relative_error"] == pytest.approx(0.0, abs=1e-12)


def test_a_sweeps_run_is_named_by_its_sweep_and_label(tmp_path):
    sweep = tmp_path / "forcing-e4"
    run = write_run(sweep / "runs" / "3", "tencate-e4", ["ibm.forcing_iterations=3"], 1.0)
    (sweep / "sweep.json").write_text("{}")
    plain = write_run(tmp_path / "mine", "tencate-e4", [], 1.0)
    assert [r.name for r in compare.load_runs([run, plain])] == ["forcing-e4/3", "mine"]
