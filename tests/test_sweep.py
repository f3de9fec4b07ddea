"""Unit tests of workflow/sweep.py: parsing, planning, resuming, sweep.csv, the chart.

The runs here are stood in by a function that writes the summary a run
would write (the sweep only reads summaries); the real-program sweep is in
tests/test_system.py.
"""

import csv
import json

import pytest
from click.testing import CliRunner

from workflow.cli import cli
from workflow.errors import SceneError
from workflow.sweep import Sweep, parse_param, plan


def test_param_values_split_at_top_level_commas_only():
    assert parse_param("mesh.cells_per_diameter=6,8,12").values == ("6", "8", "12")
    vectors = parse_param("particles.spheres.0.position=[0,0,0.1],[0, 0, 0.2]")
    assert vectors.key == "particles.spheres.0.position"
    assert vectors.values == ("[0,0,0.1]", "[0, 0, 0.2]")


@pytest.mark.parametrize("text", ["mesh", "mesh.cells_per_diameter", "mesh.cells_per_diameter=", "x=1,2",
                                  "mesh.cells_per_diameter=6,,8", "mesh.cells_per_diameter=6,6"])
def test_bad_param_is_one_line_naming_param(text):
    with pytest.raises(SceneError) as caught:
        parse_param(text)
    message = str(caught.value)
    assert message.startswith("--param: got") and "accepted:" in message and "\n" not in message


def test_plan_is_the_product_first_parameter_slowest():
    points = plan([parse_param("mesh.cells_per_diameter=6,8"), parse_param("ibm.kernel=roma3,peskin4")])
    assert [p.label for p in points] == ["6_roma3", "6_peskin4", "8_roma3", "8_peskin4"]
    vectors = plan([parse_param("particles.spheres.0.position=[0,0,0.1],[0, 0, 0.2]")])
    assert [p.label for p in vectors] == ["0-0-0.1", "0-0-0.2"]
    assert points[1].overrides == ["mesh.cells_per_diameter=6", "ibm.kernel=peskin4"]
    with pytest.raises(SceneError, match="twice"):
        plan([parse_param("ibm.kernel=roma3"), parse_param("ibm.kernel=peskin4")])


class StandInRuns:
    """Writes the summary.json a run would, with an error that falls as cells_per_diameter rises."""

    def __init__(self, unstable_at=None):
        self.calls = []
        self.unstable_at = unstable_at

    def __call__(self, scene, run_dir):
        cpd = scene.mesh.cells_per_diameter
        self.calls.append(cpd)
        if cpd == self.unstable_at:
            summary = {"status": "unstable", "reason": "unstable at step 3: marker slip", "steps": 2,
                       "cells": 10, "wall_s": {"total": 1.0}, "cpu_s": 1.0}
        else:
            error = 0.4 / cpd
            summary = {
                "status": "completed", "steps": 10, "cells": cpd**3, "wall_s": {"total": cpd**2 / 10},
                "cpu_s": cpd**2 / 10,
                "results": {"quantity": "drag_coefficient", "value": 2.715 * (1 + error), "reference": 2.715,
                            "relative_error": error, "metric": "relative_error", "error": error},
            }
        (run_dir / "summary.json").write_text(json.dumps(summary))
        return summary


def rows_of(out):
    with (out / "sweep.csv").open() as f:
        return list(csv.DictReader(f))


def test_sweep_writes_one_row_per_run_and_resumes(tmp_path):
    out = tmp_path / "sweep"
    runs = StandInRuns(unstable_at=10)
    sweep = Sweep("fixed-sphere-re20", [parse_param("mesh.cells_per_diameter=6,8,10")],
                  ["run.end_time=0.2"], out)
    rows = sweep.run(run_one=runs, say=lambda _: None)
    assert runs.calls == [6, 8, 10]
    table = rows_of(out)
    assert [r["run"] for r in table] == ["6", "8", "10"]
    assert [r["status"] for r in table] == ["completed", "completed", "unstable"]
    assert float(table[0]["error"]) == pytest.approx(0.4 / 6)
    assert table[0]["mesh.cells_per_diameter"] == "6" and float(table[1]["cpu_s"]) == pytest.approx(6.4)
    assert "marker slip" in table[2]["reason"]
    # each run directory holds its resolved scene with the overrides applied
    assert "end_time: 0.2" in (out / "runs" / "8" / "scene.yaml").read_text()
    chart = sweep.plot(rows)
    assert chart.stat().st_size > 1000

    # resumed with one more value: only the new one runs; a failed run is repeated
    failed = out / "runs" / "8" / "summary.json"
    failed.write_text(json.dumps({"status": "failed", "reason": "interrupted"}))
    runs = StandInRuns()
    Sweep("fixed-sphere-re20", [parse_param("mesh.cells_per_diameter=6,8,10,12")],
          ["run.end_time=0.2"], out).run(run_one=runs, say=lambda _: None)
    assert runs.calls == [8, 12]
    assert [r["status"] for r in rows_of(out)] == ["completed", "completed", "unstable", "completed"]


def test_a_bad_combination_is_refused_before_any_run(tmp_path):
    out = tmp_path / "sweep"
    sweep = Sweep("fixed-sphere-re20", [parse_param("mesh.cells_per_diameter=8,4")], [], out)
    with pytest.raises(SceneError) as caught:
        sweep.validate()
    assert "mesh.cells_per_diameter: got 4" in str(caught.value)
    assert "in the combination mesh.cells_per_diameter=4" in str(caught.value)
    assert not out.exists()


def test_resuming_needs_the_same_scene_and_fixed_settings(tmp_path):
    out = tmp_path / "sweep"
    Sweep("fixed-sphere-re20", [parse_param("mesh.cells_per_diameter=6")], [], out).run(
        run_one=StandInRuns(), say=lambda _: None)
    with pytest.raises(SceneError, match="--out: got .* a sweep of 'fixed-sphere-re20'"):
        Sweep("fixed-sphere-re100", [parse_param("mesh.cells_per_diameter=6")], [], out).validate()
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(SceneError, match="holds no sweep.json"):
        Sweep("fixed-sphere-re20", [parse_param("mesh.cells_per_diameter=6")], [], other).validate()


@pytest.mark.parametrize("args, key", [
    (["fixed-sphere-re20", "--param", "mesh.cells_per_diameter=6,x"], "mesh.cells_per_diameter: got 'x'"),
    (["fixed-sphere-re20", "--param", "cells=6"], "--param: got 'cells=6'"),
    (["fixed-sphere-re20", "--param", "mesh.cells_per_diameter=6", "--set", "run.cfl=9"], "run.cfl: got 9"),
])
def test_cli_sweep_bad_input_exits_2_and_writes_nothing(tmp_path, args, key):
    out = tmp_path / "sweep"
    result = CliRunner().invoke(cli, ["sweep", *args, "--out", str(out)])
    assert result.exit_code == 2, result.output
    assert key in result.output
    assert not out.exists()


def test_a_sweep_of_too_many_combinations_is_refused_before_any_is_built():
    # 10 x 10 x 11 = 1100 whole coupled runs: refused from the product of the counts
    params = [parse_param("mesh.cells_per_diameter=" + ",".join(str(6 + k) for k in range(10))),
              parse_param("run.end_time=" + ",".join(f"0.{k + 1}" for k in range(10))),
              parse_param("ibm.retraction=" + ",".join(f"0.{k}" for k in range(11)))]
    with pytest.raises(SceneError, match=r"^--param: got 10 x 10 x 11 = 1100 combinations; accepted: at most 1000"):
        plan(params)


def test_sigterm_between_two_runs_of_a_sweep_unwinds_with_the_rows_so_far(tmp_path):
    import os
    import signal

    from workflow.processes import Interrupted

    out = tmp_path / "sweep"
    runs = StandInRuns()

    def say(line):  # the first run is done and its row written: SIGTERM before the second
        if line.startswith("    ") and len(runs.calls) == 1:
            os.kill(os.getpid(), signal.SIGTERM)

    sweep = Sweep("fixed-sphere-re20", [parse_param("mesh.cells_per_diameter=6,8")], ["run.end_time=0.2"], out)
    previous = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Interrupted) as caught:
        sweep.run(run_one=runs, say=say)
    assert caught.value.signum == signal.SIGTERM
    assert runs.calls == [6]
    assert [r["run"] for r in rows_of(out)] == ["6"]
    assert signal.getsignal(signal.SIGTERM) == previous  # the handlers are restored
