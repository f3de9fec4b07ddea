"""System test: a sweep ranked by a scalar of ``entrain stats`` (``reference.quantity: u_tau``).

The laminar channel of ``tests/test_statistics_channel.py``'s stretched-mesh
test (walls at z = 0 and 20 mm, G = 0.01 m/s², nu = 1e-4 m²/s, 5 s: twelve
viscous times), at two resolutions: u_tau = sqrt(G H / 2) = 0.01 m/s exactly
(force balance, REFERENCE.md section 7). The sweep's value must be the number
``entrain stats`` writes for the same run (the same code), and close to 0.01:
within 1 % (measured 0.78 % and 0.76 % low on 10 and 20 layers: the default
window averages every written time from 1 s on, and at 1 s, 2.5 viscous times
H²/(π² nu), the start from rest has not yet decayed; the steady wall flux is the
force balance's, tests/test_statistics_channel.py).
"""

import csv
import json

import pytest
import yaml
from click.testing import CliRunner

from workflow.cli import cli

pytestmark = pytest.mark.system

SCENE = {
    "name": "poiseuille-u-tau", "gravity": [0, 0, 0], "fluid": {"density": 1000, "kinematic_viscosity": 1.0e-4},
    "domain": {"min": [0, 0, 0], "max": [0.004, 0.004, 0.02], "periodic": [True, True, False]},
    "flow": {"drive": {"kind": "pressure_gradient", "gradient": 0.01}},
    "mesh": {"cells": [2, 2, 20]},
    "run": {"end_time": 5.0, "time_step": 0.05, "write_interval": 1.0},
    "reference": {"name": "force balance sqrt(G H / 2)", "quantity": "u_tau", "value": 0.01,
                  "source": "REFERENCE.md section 7: u_tau = sqrt(G delta)"},
}


def test_a_sweep_ranks_runs_by_a_stats_scalar(tmp_path):
    scene_file = tmp_path / "poiseuille.yaml"
    scene_file.write_text(yaml.safe_dump(SCENE))
    out = tmp_path / "sweep"
    runner = CliRunner()
    result = runner.invoke(cli, ["sweep", str(scene_file), "--param", "mesh.cells=[2,2,10],[2,2,20]",
                                 "--out", str(out)])
    assert result.exit_code == 0, result.output
    with (out / "sweep.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [r["quantity"] for r in rows] == ["u_tau", "u_tau"]
    for row in rows:
        # u_tau = sqrt(G H / 2) = 0.01 m/s (force balance, REFERENCE.md section 7): within 1 %
        assert float(row["value"]) == pytest.approx(0.01, rel=0.01)
        assert float(row["error"]) == pytest.approx(abs(float(row["value"]) / 0.01 - 1), rel=1e-9)
        run_dir = out / "runs" / row["run"]
        result = runner.invoke(cli, ["stats", str(run_dir), "--quiet"])
        assert result.exit_code == 0, result.output
        body = json.loads((run_dir / "stats/stats.json").read_text())
        assert float(row["value"]) == pytest.approx(body["u_tau"]["used"], rel=1e-12)
        assert body["u_tau"]["used_from"] == "wall_shear"
        assert body["u_tau"]["driving_force"] == pytest.approx(0.01, rel=1e-12)  # sqrt(G H/2), exact
    assert (out / "error_vs_cost.png").stat().st_size > 1000


def test_an_unknown_stats_quantity_is_refused_in_one_line(tmp_path):
    scene_file = tmp_path / "bad.yaml"
    scene_file.write_text(yaml.safe_dump({**SCENE, "reference": {**SCENE["reference"], "quantity": "phy"}}))
    result = CliRunner().invoke(cli, ["check", str(scene_file)])
    assert result.exit_code == 2
    assert result.output.startswith("entrain: error: reference.quantity: got 'phy'; accepted: drag_coefficient")
    assert "u_tau" in result.output and result.output.count("\n") == 1
