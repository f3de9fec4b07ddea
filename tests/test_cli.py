"""The entrain command line, through click's CliRunner (unit tier; nothing is launched)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from fakes.cli import one_error_line, stand_in_coupler
from scipy.optimize import brentq

from workflow.cli import cli
from workflow.scene.derived import derive
from workflow.errors import ProgramFailed
from workflow.scene import builtin_scenes, load_scene







@pytest.fixture
def fake_coupler(monkeypatch):
    coupler = stand_in_coupler(monkeypatch)
    coupler.summary = {"status": "completed", "steps": 8, "results": {"drag_coefficient": 2.7}}
    return coupler


# --------------------------------------------------------------------------- scenes, check


def test_scenes_lists_every_builtin_with_its_description(runner):
    result = runner.invoke(cli, ["scenes"])
    assert result.exit_code == 0
    lines = result.stdout.splitlines()
    assert len(lines) == len(builtin_scenes())
    for name, path in builtin_scenes().items():
        (line,) = [line for line in lines if line.split()[0] == name]
        assert load_scene(path).description in line


def test_check_prints_the_derived_numbers(runner):
    result = runner.invoke(cli, ["check", "fixed-sphere-re20"])
    assert result.exit_code == 0, result.stderr
    derived = derive(load_scene("fixed-sphere-re20"))
    out = result.stdout
    assert "Reynolds number     20 " in out
    assert "cell size h         0.000833333 m" in out
    nx, ny, nz = derived.cells_per_axis
    assert f"cells per axis      {nx} x {ny} x {nz}" in out
    assert f"cells               {derived.cells}" in out
    # D/2 + 0.3 D = 8 mm beyond the centre, snapped outward to 10 cells of D/12
    assert "refined box         (-0.00833333, -0.00833333, -0.00833333) to (0.00833333, 0.00833333, 0.00833333) m" in out
    assert "spheres             1  (0 free, 1 fixed; diameter 0.01 m)" in out
    assert "markers             394  (total; 394 on the largest sphere)" in out
    assert "memory per rank     1 rank " in out and "cost per step" in out
    # 400 steps: 401 rows of 19 doubles and 4 scalars, 73.8 kB = 0.0704 MiB
    assert "particles.h5        0.0704 MiB" in out
    # the probe 0.75 D upstream lies beyond the refined box of 0.3 D margin: NaN, and said so
    assert ("probe               (-0.75, 0, 0.65) D from each centre: in the uniform box for 0 of 1 spheres; "
            "elsewhere probe_velocity is NaN (the uniform box ends)") in out
    # adaptive at Courant number 0.9: the first step half of 0.9 h / U = 7.5 ms
    assert "time step           0.00375 s" in out
    assert "steps               400" in out
    assert "estimated cost" in out and "rough" in out
    assert "reference           drag_coefficient 2.715  (Clift, Grace & Weber (1978)" in out


def _check_lines(runner, *args: str) -> dict[str, str]:
    """``entrain check``'s output, each line's text after its 20-character label, by label."""
    result = runner.invoke(cli, ["check", *args])
    assert result.exit_code == 0, result.stderr
    return {line[:20].strip(): line[20:] for line in result.stdout.splitlines()}


def test_check_of_a_settling_sphere_prints_the_terminal_speed_it_is_sized_by(runner):
    """ten Cate's E4 starts at rest: no velocity scale, so Re and the Courant number at the
    terminal speed estimate (what mesh.refinement_levels auto and the contact check use)."""
    lines = _check_lines(runner, "tencate-e4")
    # Independent oracle: Ga^2 = (rho_p / rho_f - 1) g D^3 / nu^2 of E4 (ten Cate et al. 2002:
    # D 15 mm, 1120 and 960 kg/m3, nu 6.04167e-5 m2/s) and Schiller & Naumann's drag,
    # 18 Re (1 + 0.15 Re^0.687) = Ga^2, solved by Brent's method
    nu, diameter = 6.04167e-5, 0.015
    galileo2 = (1120.0 / 960.0 - 1.0) * 9.81 * diameter**3 / nu**2
    reynolds = brentq(lambda re: 18.0 * re * (1.0 + 0.15 * re**0.687) - galileo2, 1e-9, galileo2)
    speed = reynolds * nu / diameter
    printed = float(lines["Reynolds number"].split()[0])
    assert printed == pytest.approx(reynolds, rel=1e-5)  # the same estimate, to the 6 digits printed
    assert printed == pytest.approx(31.9, rel=0.01)  # ten Cate et al. (2002) measured Re 31.9: within 1 %
    assert f"(terminal speed {speed:.6g} m/s of the fastest free sphere" in lines["Reynolds number"]
    assert lines["Reynolds number"].endswith("the spheres start at rest)")
    # the scene's 5 ms step on h = D / 8: Courant number u dt / h = 0.344 at that speed
    courant = speed * 0.005 / (diameter / 8)
    assert courant > 0.3
    assert lines["time step"] == f"0.005 s  (Courant number {courant:.3g} at the terminal speed {speed:.3g} m/s)"


def test_check_of_a_prescribed_scene_prints_its_velocity_scale_as_before(runner):
    """Unchanged for prescribed motion (the output of 60662b6), and for a DEM under a faster flow."""
    lines = _check_lines(runner, "fixed-sphere-re20")
    assert lines["Reynolds number"] == "20  (velocity scale 0.1 m/s)"
    assert lines["time step"] == ("0.00375 s  (Courant number 0.45); adaptive: the first, then up to 0.015 s "
                                  "at a largest cell Courant number of 0.9")
    lines = _check_lines(runner, "bedload-laminar-a1")
    assert lines["Reynolds number"] == "0.0301003  (velocity scale 0.00787605 m/s)"
    assert lines["time step"] == "0.00158672 s  (Courant number 0.1)"


def test_bare_entrain_shows_the_help_and_exits_2(runner):
    result = runner.invoke(cli, [])
    assert result.exit_code == 2
    assert "Commands:" in result.stderr and "check" in result.stderr


def test_check_applies_overrides(runner):
    result = runner.invoke(cli, ["check", "fixed-sphere-re20", "--set", "fluid.kinematic_viscosity=1e-5"])
    assert result.exit_code == 0, result.stderr
    assert "Reynolds number     100 " in result.stdout


def test_check_accepts_a_yaml_path(runner, tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text(load_scene("moving-sphere", ["name=mine"]).to_yaml())
    result = runner.invoke(cli, ["check", str(path)])
    assert result.exit_code == 0, result.stderr
    assert "scene               mine" in result.stdout


def test_check_prints_the_shields_number_a_channel_with_spheres_sets(runner, tmp_path):
    path = tmp_path / "bed.yaml"
    path.write_text(yaml.safe_dump({
        "name": "bed", "gravity": [0, 0, -1.0], "fluid": {"density": 1000, "kinematic_viscosity": 1e-6},
        "domain": {"min": [0, 0, 0], "max": [0.02, 0.01, 0.01], "periodic": [True, True, False]},
        "boundaries": {"zmax": "slip"}, "flow": {"drive": {"kind": "friction_velocity", "friction_velocity": 0.018}},
        "particles": {"defaults": {"diameter": 0.001, "density": 2650},
                      "spheres": [{"position": [0.01, 0.005, 0.0025]}]},
        "mesh": {"cells_per_diameter": 6}, "run": {"end_time": 0.01, "time_step": 0.001}}))
    result = runner.invoke(cli, ["check", str(path)])
    assert result.exit_code == 0, result.stderr
    # theta = 0.018^2 (1 - 0.84 * 3 mm / 10 mm) / (1.65 * 1 m/s2 * 1 mm) = 0.14688 (tests/test_shields.py by hand)
    assert ("Shields number      0.1469  (u_tau^2 (1 - y_b/d) / ((s - 1) g D): u_tau 0.018 m/s (of the drive), y_b "
            "0.00252 m = 0.84 k estimated from the crest k 0.003 m") in result.stdout
    assert "critical Shields    0.03134  (Soulsby & Whitehouse 1997 at D* 11.82): theta / theta_c 4.69" in result.stdout
    plain = runner.invoke(cli, ["check", "fixed-sphere-re20"])
    assert "Shields" not in plain.stdout  # no channel: no Shields number


# --------------------------------------------------------------------------- bad input: exit 2, one line

BAD_INPUT = [
    (["check", "no-such-scene"], "scene: got 'no-such-scene'"),
    (["check", "moving-sphere", "--set", "mesh.cells_per_diameter=4"], "mesh.cells_per_diameter: got 4"),
    (["check", "moving-sphere", "--set", "dem.backend=liggghts"], "dem.backend: got 'liggghts'"),
    (["check", "moving-sphere", "--set", "dem.backend=yade"], "particles.defaults.motion: got {kind: 'constant'"),
    (["check", "moving-sphere", "--set", "particle.colour=red"], "--set particle.colour:"),
    (["check", "moving-sphere", "--set", "nonsense"], "--set: got 'nonsense'"),
    (["check", "moving-sphere", "--set", "particles.spheres.0.position=[0,0,1]"], "particles.spheres[0].position: got [0, 0, 1]"),
    (["check", "sphere-at-rest", "--set", "run.time_step=null"], "run.time_step: got null"),
    (["check"], "Missing argument 'SCENE'"),
    (["check", "moving-sphere", "--bogus"], "No such option '--bogus'"),
    (["frobnicate"], "No such command 'frobnicate'"),
    (["case", "moving-sphere"], "Missing option '--out'"),
    (["run", "moving-sphere", "--np", "x"], "'x' is not a valid integer"),
]


@pytest.mark.parametrize("args, start", BAD_INPUT, ids=[" ".join(a) for a, _ in BAD_INPUT])
def test_bad_input_is_one_line_and_exit_2(runner, args, start, tmp_path, monkeypatch, fake_coupler):
    monkeypatch.chdir(tmp_path)
    message = one_error_line(runner.invoke(cli, args))
    assert start in message
    assert not any(tmp_path.iterdir()), "nothing written"
    assert fake_coupler.calls == [], "nothing launched"


@pytest.mark.parametrize("command", ["case", "run"])
def test_np_below_one_is_refused(runner, tmp_path, command, fake_coupler):
    out = tmp_path / "out"
    message = one_error_line(runner.invoke(cli, [command, "moving-sphere", "--out", str(out), "--np", "0"]))
    assert message.startswith("--np: got 0; accepted: 1 to ")
    assert not out.exists() and fake_coupler.calls == []


@pytest.mark.parametrize("command", ["case", "run"])
def test_np_that_does_not_fit_the_scenes_decomposition_is_refused(runner, tmp_path, command, fake_coupler):
    out = tmp_path / "out"
    args = [command, "moving-sphere", "--out", str(out), "--np", "3", "--set", "run.decomposition=[2, 1, 2]"]
    message = one_error_line(runner.invoke(cli, args))
    assert message == "run.decomposition: got [2, 1, 2]; accepted: blocks whose product is --np (3)"
    assert not out.exists() and fake_coupler.calls == []


@pytest.mark.parametrize("command", ["case", "run"])
def test_bad_scene_writes_nothing(runner, tmp_path, command, fake_coupler):
    out = tmp_path / "out"
    args = [command, "moving-sphere", "--out", str(out), "--set", "run.cfl=3"]
    assert one_error_line(runner.invoke(cli, args)).startswith("run.cfl: got 3;")
    assert not out.exists() and fake_coupler.calls == []


@pytest.mark.parametrize("command", ["case", "run"])
def test_non_empty_out_is_refused_without_overwrite(runner, tmp_path, command, fake_coupler):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    message = one_error_line(runner.invoke(cli, [command, "moving-sphere", "--out", str(out)]))
    assert message.startswith(f"--out: got '{out}', which is not empty")
    assert (out / "keep.txt").read_text() == "mine" and fake_coupler.calls == []


def test_overwrite_refuses_a_directory_that_is_not_ours(runner, tmp_path):
    out = tmp_path / "home"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    message = one_error_line(runner.invoke(cli, ["case", "moving-sphere", "--out", str(out), "--overwrite"]))
    assert "holds no .entrain-run marker" in message and "remove it yourself" in message
    assert (out / "thesis.tex").read_text() == "precious"


def test_out_that_is_a_file_is_refused(runner, tmp_path):
    out = tmp_path / "file"
    out.write_text("")
    assert one_error_line(runner.invoke(cli, ["case", "moving-sphere", "--out", str(out)])).startswith("--out: got")


# --------------------------------------------------------------------------- case


def test_case_writes_scene_and_case(runner, tmp_path):
    out = tmp_path / "out"
    result = runner.invoke(cli, ["case", "moving-sphere", "--out", str(out), "--set", "run.end_time=0.05", "--np", "2"])
    assert result.exit_code == 0, result.stderr
    scene = load_scene(out / "scene.yaml")
    assert scene == load_scene("moving-sphere", ["run.end_time=0.05"])
    assert (out / "case/system/blockMeshDict").is_file()
    assert (out / "case/system/decomposeParDict").is_file()
    assert (out / "case/constant/fvOptions").is_file()
    assert yaml.safe_load((out / "scene.yaml").read_text())["run"]["end_time"] == 0.05


def test_case_overwrite_replaces_our_own_directory(runner, tmp_path):
    out = tmp_path / "out"
    assert runner.invoke(cli, ["case", "moving-sphere", "--out", str(out), "--np", "2"]).exit_code == 0
    result = runner.invoke(cli, ["case", "sphere-at-rest", "--out", str(out), "--overwrite"])
    assert result.exit_code == 0, result.stderr
    assert load_scene(out / "scene.yaml").name == "sphere-at-rest"
    assert not (out / "case/system/decomposeParDict").exists()


# --------------------------------------------------------------------------- run


def test_run_calls_the_coupler_and_prints_the_summary(runner, tmp_path, fake_coupler):
    out = tmp_path / "run"
    result = runner.invoke(cli, ["run", "moving-sphere", "--out", str(out), "--np", "2", "--set", "run.end_time=0.05"])
    assert result.exit_code == 0, result.stderr
    (scene, run_dir, n_procs), = fake_coupler.calls
    assert run_dir == out and n_procs == 2 and scene.run.end_time == 0.05
    assert load_scene(out / "scene.yaml") == scene
    assert "status: completed" in result.stdout
    assert "drag_coefficient: 2.7" in result.stdout


def test_run_default_out_is_runs_scene_name(runner, tmp_path, monkeypatch, fake_coupler):
    monkeypatch.chdir(tmp_path)
    assert runner.invoke(cli, ["run", "sphere-at-rest"]).exit_code == 0
    assert fake_coupler.calls[0][1] == Path("runs/sphere-at-rest")
    assert (tmp_path / "runs/sphere-at-rest/scene.yaml").is_file()


def test_run_not_completed_exits_1(runner, tmp_path, fake_coupler):
    fake_coupler.summary = {"status": "failed", "reason": "peer stopped"}
    result = runner.invoke(cli, ["run", "moving-sphere", "--out", str(tmp_path / "run")])
    assert result.exit_code == 1
    assert "status: failed" in result.stdout


def test_run_program_failure_is_one_line_exit_1(runner, tmp_path, fake_coupler):
    fake_coupler.error = ProgramFailed(
        "pimpleFoam", 1, ["pimpleFoam"], tmp_path / "logs/pimpleFoam.log", "Time = 1\n--> FOAM FATAL ERROR: boom\n"
    )
    message = one_error_line(runner.invoke(cli, ["run", "moving-sphere", "--out", str(tmp_path / "run")]), 1)
    assert message == "pimpleFoam failed (exit 1): --> FOAM FATAL ERROR: boom"


def test_run_overwrite(runner, tmp_path, fake_coupler):
    out = tmp_path / "run"
    assert runner.invoke(cli, ["run", "moving-sphere", "--out", str(out)]).exit_code == 0
    (out / "stale.h5").write_text("old")
    assert runner.invoke(cli, ["run", "moving-sphere", "--out", str(out)]).exit_code == 2
    assert runner.invoke(cli, ["run", "moving-sphere", "--out", str(out), "--overwrite"]).exit_code == 0
    assert not (out / "stale.h5").exists()
