"""Limits of the system and the cost guard, checked before anything is written or launched
(workflow/prelaunch.py, issue 9).

Unit tier: ``workflow.cli`` through click's CliRunner with the coupler stood in
(``run_scene`` is the only way a run launches a program, so an empty call list
means nothing started), and ``workflow.prelaunch`` directly.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest
from click.testing import CliRunner
from fakes.cli import one_error_line

from workflow import prelaunch
from workflow.cli import cli
from workflow.scene.derived import derive
from workflow.scene.backends import BACKENDS
from workflow.errors import SceneError
from workflow.scene import builtin_scenes, load_scene
from workflow.sweep import Sweep, parse_param







def deep_dir(base: Path, total_bytes: int) -> Path:
    """A directory path under ``base`` (resolved) of exactly ``total_bytes`` bytes, in
    components of at most 50 bytes, not created."""
    path = str(base.resolve())
    assert len(path) < total_bytes, "tmp_path is longer than the path the test needs"
    while len(path) < total_bytes:
        room = total_bytes - len(path) - 1  # the "/"
        path += "/" + "d" * min(50, room if room > 0 else 1)
    assert len(path) == total_bytes
    return Path(path)


# ---------------------------------------------------------------- NAME_MAX, PATH_MAX


@pytest.mark.parametrize("command", ["case", "run", "sweep"])
def test_a_300_byte_path_component_in_out_is_one_line(runner, tmp_path, command, fake_coupler):
    out = tmp_path / ("x" * 300) / "run"
    args = [command, "moving-sphere", "--out", str(out)]
    if command == "sweep":
        args += ["--param", "mesh.cells_per_diameter=6"]
    message = one_error_line(runner.invoke(cli, args))
    assert message.startswith("--out: got ") and "at most 255 bytes (NAME_MAX; one is 300)" in message
    assert list(tmp_path.iterdir()) == [] and fake_coupler.calls == []


@pytest.mark.parametrize("command", ["check", "case", "run"])
def test_a_300_byte_scene_file_name_is_one_line(runner, tmp_path, command, fake_coupler):
    args = [command, str(tmp_path / ("s" * 300 + ".yaml"))]
    if command != "check":
        args += ["--out", str(tmp_path / "out")]
    message = one_error_line(runner.invoke(cli, args))
    assert message.startswith("scene: got ") and "(NAME_MAX; one is 305)" in message
    assert list(tmp_path.iterdir()) == [] and fake_coupler.calls == []


@pytest.mark.parametrize("where", ["RUN_DIR", "--plot"])
def test_a_300_byte_path_component_in_compare_is_one_line(runner, tmp_path, where):
    long = str(tmp_path / ("z" * 300))
    args = ["compare", long] if where == "RUN_DIR" else ["compare", str(tmp_path), "--plot", long + ".png"]
    message = one_error_line(runner.invoke(cli, args))
    assert message.startswith(f"{where}: got ") and "(NAME_MAX; one is 30" in message


def test_a_path_beyond_path_max_is_one_line(runner, tmp_path, fake_coupler):
    out = deep_dir(tmp_path, 4200)  # PATH_MAX is 4096 on Linux, with the NUL
    message = one_error_line(runner.invoke(cli, ["case", "moving-sphere", "--out", str(out)]))
    assert message.startswith("--out: got ") and "a path of at most 4095 bytes (PATH_MAX" in message
    assert list(tmp_path.iterdir()) == []


def test_a_run_dir_path_leaves_room_for_the_files_inside_it(tmp_path):
    fits = deep_dir(tmp_path, 4095 - prelaunch.ROOM_INSIDE_RUN_DIR)
    prelaunch.check_path_limits("--out", fits, room=prelaunch.ROOM_INSIDE_RUN_DIR)
    with pytest.raises(SceneError, match="plus 128 for the files inside it"):
        prelaunch.check_path_limits("--out", Path(str(fits) + "x"), room=prelaunch.ROOM_INSIDE_RUN_DIR)


# ---------------------------------------------------------------- --out that cannot be created


def test_out_under_a_file_is_refused_before_launching(runner, tmp_path, fake_coupler):
    (tmp_path / "afile").write_text("")
    message = one_error_line(runner.invoke(cli, ["run", "moving-sphere", "--out", str(tmp_path / "afile/run")]))
    assert message == (f"--out: got '{tmp_path}/afile/run'; accepted: a directory that can be created "
                       f"('{tmp_path}/afile' is not a directory): choose another --out")
    assert fake_coupler.calls == []


def test_out_in_a_directory_that_is_not_writable_is_refused_before_launching(runner, fake_coupler):
    if os.access("/proc/1", os.W_OK):  # /proc/<pid> takes no new entries, even from root
        pytest.skip("/proc/1 is writable here")
    message = one_error_line(runner.invoke(cli, ["run", "moving-sphere", "--out", "/proc/1/entrain-run"]))
    assert message.endswith("('/proc/1' is not writable): choose another --out")
    assert fake_coupler.calls == []


# ---------------------------------------------------------------- Unix socket paths


def test_socket_paths_fit_at_107_bytes_and_not_at_108(tmp_path):
    scene = load_scene("tencate-e4")  # YADE and the Unix-socket fluid
    longest = max(len(BACKENDS["yade"].socket), len(prelaunch.FLUID_SOCKET_NAME)) + 1
    fits = deep_dir(tmp_path, 107 - longest)
    prelaunch.check_sockets("--out", scene, fits)
    with pytest.raises(SceneError, match="would be 108 bytes"):
        prelaunch.check_sockets("--out", scene, Path(str(fits) + "x"))


def test_a_run_dir_whose_socket_path_exceeds_107_bytes_is_refused_and_nothing_starts(runner, tmp_path,
                                                                                      fake_coupler):
    out = deep_dir(tmp_path, 100)  # + "/entrain.sock": 113 bytes
    message = one_error_line(runner.invoke(cli, ["run", "moving-sphere", "--out", str(out)]))
    assert message.startswith(f"--out: got '{out}'; accepted: a run directory whose Unix sockets fit in 107 bytes")
    assert "entrain.sock would be 113 bytes" in message and "or --set coupling.socket=tcp" in message
    # nothing started: no blockMesh, pimpleFoam or YADE, no logs/ or case/ written, not even the directory
    assert fake_coupler.calls == [] and list(tmp_path.iterdir()) == []


def test_yade_socket_path_is_refused_even_with_a_tcp_fluid(runner, tmp_path, fake_coupler):
    out = deep_dir(tmp_path, 100)  # + "/yade.sock": 110 bytes
    message = one_error_line(runner.invoke(
        cli, ["run", "tencate-e4", "--out", str(out), "--set", "coupling.socket=tcp"]))
    assert "YADE's yade.sock would be 110 bytes" in message
    assert "YADE's socket is always a Unix socket" in message and "coupling.socket" not in message
    assert fake_coupler.calls == [] and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("setting", ["coupling.socket=tcp", "coupling.transport=file"])
def test_a_deep_run_dir_is_accepted_when_the_run_uses_no_unix_socket(runner, tmp_path, setting, fake_coupler):
    out = deep_dir(tmp_path, 150)
    result = runner.invoke(cli, ["run", "moving-sphere", "--out", str(out), "--set", setting])
    assert result.exit_code == 0, result.stderr
    assert fake_coupler.run_dirs() == [out]


def test_the_default_run_dir_of_a_long_scene_name_is_refused_before_anything_starts(runner, tmp_path,
                                                                                    monkeypatch, fake_coupler):
    monkeypatch.chdir(tmp_path)
    name = "n" * 60  # <cwd>/runs/<name>/entrain.sock: more than 107 bytes
    size = len(str(tmp_path.resolve() / "runs" / name / "entrain.sock"))
    assert size > 107
    message = one_error_line(runner.invoke(cli, ["run", "moving-sphere", "--set", f"name={name}"]))
    assert message.startswith(f"--out: got 'runs/{name}'") and f"would be {size} bytes" in message
    assert list(tmp_path.iterdir()) == [] and fake_coupler.calls == []


def test_a_sweep_point_whose_socket_path_is_too_long_is_refused_before_any_run(tmp_path):
    out = deep_dir(tmp_path, 80)  # + /runs/<label>/entrain.sock
    sweep = Sweep("fixed-sphere-re20", [parse_param("mesh.cells_per_diameter=6,12")], [], out)
    sweep_long = Sweep("fixed-sphere-re20", [parse_param("reference.source=a," + "b" * 30)], [], out)
    sweep.validate()  # 80 + 5 + 3 + 13 = 101 bytes: fits
    with pytest.raises(SceneError) as caught:
        sweep_long.validate()
    message = str(caught.value)
    assert "entrain.sock would be 129 bytes" in message and "(in the combination reference.source=bbb" in message
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- the machine's memory


def _files(tmp_path: Path, meminfo: str | None, cgroup: str | None, limits: dict[str, str]) -> dict:
    paths = {"meminfo": tmp_path / "meminfo", "self_cgroup": tmp_path / "cgroup", "cgroup_root": tmp_path / "fs"}
    if meminfo is not None:
        paths["meminfo"].write_text(meminfo)
    if cgroup is not None:
        paths["self_cgroup"].write_text(cgroup)
    for where, value in limits.items():
        file = paths["cgroup_root"] / where
        file.parent.mkdir(parents=True, exist_ok=True)
        file.write_text(value + "\n")
    return paths


MEMINFO = "MemTotal:       16384000 kB\nMemFree:         1000000 kB\n"
GIB = 2**30


@pytest.mark.parametrize("cgroup, limits, expected", [
    (None, {}, 16384000 * 1024),  # no cgroup file: MemTotal
    ("0::/user.slice/job\n", {"user.slice/job/memory.max": "max"}, 16384000 * 1024),  # v2, no limit
    ("0::/user.slice/job\n", {"user.slice/job/memory.max": str(4 * GIB)}, 4 * GIB),  # v2 limit
    ("0::/a/b\n", {"a/b/memory.max": "max", "a/memory.max": str(2 * GIB)}, 2 * GIB),  # an ancestor's binds
    ("0::/\n", {"memory.max": str(3 * GIB)}, 3 * GIB),  # a container: its own root
    ("4:memory:/job\n0::/\n", {"memory/job/memory.limit_in_bytes": str(5 * GIB)}, 5 * GIB),  # v1
    ("4:memory:/job\n", {"memory/job/memory.limit_in_bytes": "9223372036854771712"}, 16384000 * 1024),  # v1 none
    ("0::/x\n", {"x/memory.max": str(64 * GIB)}, 16384000 * 1024),  # a limit above MemTotal: MemTotal
    ("garbage without colons\n", {}, 16384000 * 1024),
], ids=["meminfo", "v2-max", "v2-limit", "v2-ancestor", "v2-root", "v1-limit", "v1-unlimited", "above",
        "garbage"])
def test_machine_memory_is_the_smaller_of_memtotal_and_the_cgroup_limit(tmp_path, cgroup, limits, expected):
    assert prelaunch.machine_memory_bytes(**_files(tmp_path, MEMINFO, cgroup, limits)) == expected


def test_machine_memory_is_unknown_when_nothing_can_be_read(tmp_path):
    assert prelaunch.machine_memory_bytes(**_files(tmp_path, None, None, {})) is None
    assert prelaunch.machine_memory_bytes(**_files(tmp_path, "MemTotal: lots\n", None, {})) is None


def test_machine_memory_of_this_machine_is_plausible():
    memory = prelaunch.machine_memory_bytes()
    assert memory is not None and 2**26 < memory < 2**50  # 64 MiB .. 1 PiB: a machine, not a parse error


# ---------------------------------------------------------------- the cost guard


def test_run_prints_the_estimate_before_it_runs(runner, tmp_path, fake_coupler):
    result = runner.invoke(cli, ["run", "moving-sphere", "--out", str(tmp_path / "run")])
    assert result.exit_code == 0, result.stderr
    derived = derive(load_scene("moving-sphere"))
    (line,) = [line for line in result.stdout.splitlines() if line.startswith("estimate: ")]
    assert line.startswith(f"estimate: {derived.cells} cells, "
                           f"{prelaunch.format_bytes(derived.estimated_memory_bytes)}, ")
    assert f"{derived.estimated_cost_s / 3600:.3g} CPU h" in line and "--max-cpu-hours 24)" in line


def test_the_cost_guard_refuses_a_run_beyond_a_tiny_max_cpu_hours(runner, tmp_path, fake_coupler):
    out = tmp_path / "run"
    hours = derive(load_scene("fixed-sphere-re20")).estimated_cost_s / 3600  # 0.057 h
    message = one_error_line(runner.invoke(cli, ["run", "fixed-sphere-re20", "--out", str(out),
                                                 "--max-cpu-hours", "0.01"]))
    assert message == (f"estimated CPU time: got {hours:.3g} h for {derive(load_scene('fixed-sphere-re20')).cells} "
                       f"cells; accepted: at most --max-cpu-hours 0.01: pass --max-cpu-hours 1 to run it anyway, "
                       f"or use a coarser mesh (a smaller mesh.cells_per_diameter) or a shorter run.end_time")
    assert not out.exists() and fake_coupler.calls == []
    # the way the message says to go ahead does go ahead
    assert runner.invoke(cli, ["run", "fixed-sphere-re20", "--out", str(out), "--max-cpu-hours", "1"]).exit_code == 0
    assert fake_coupler.run_dirs() == [out]


@pytest.fixture
def roomy_machine(tmp_path, monkeypatch):
    """A 1 PiB machine: the memory check passes, whatever this one has."""
    (tmp_path / "meminfo").write_text(f"MemTotal: {2**40} kB\n")
    monkeypatch.setattr(prelaunch, "_MEMINFO", tmp_path / "meminfo")
    monkeypatch.setattr(prelaunch, "_SELF_CGROUP", tmp_path / "no-cgroup")


def test_the_default_max_cpu_hours_refuses_an_absurd_mesh(runner, tmp_path, roomy_machine, fake_coupler):
    found = prelaunch.estimate(derive(load_scene("tencate-e1", ["mesh.cells_per_diameter=80"])))
    assert found.cpu_s / 3600 > prelaunch.DEFAULT_MAX_CPU_HOURS, "the case must exceed the default to test it"
    message = one_error_line(runner.invoke(cli, ["run", "tencate-e1", "--out", str(tmp_path / "run"),
                                                 "--set", "mesh.cells_per_diameter=80"]))
    assert message.startswith("estimated CPU time: got ") and "at most --max-cpu-hours 24:" in message
    assert fake_coupler.calls == [] and not (tmp_path / "run").exists()


def test_the_default_max_cpu_hours_admits_every_builtin_and_the_finest_validation_mesh():
    # the ten Cate families run up to 16 cells per diameter (benchmarks/tencate_settling.py); ji2013 is the
    # study's full scene for a cluster (2.5e4 CPU h: docs/bedload.md), which the guard is there to stop here
    for scene in [load_scene(path) for name, path in builtin_scenes().items() if name != "ji2013"] + [
            load_scene("tencate-e1", ["mesh.cells_per_diameter=16"])]:
        prelaunch.check_cost(prelaunch.estimate(derive(scene)), prelaunch.DEFAULT_MAX_CPU_HOURS, None)
    with pytest.raises(SceneError, match="estimated CPU time: got "):
        prelaunch.check_cost(prelaunch.estimate(derive(load_scene("ji2013"))), prelaunch.DEFAULT_MAX_CPU_HOURS, None)


def test_the_cost_guard_refuses_a_run_beyond_the_machine_memory(runner, tmp_path, monkeypatch, fake_coupler):
    (tmp_path / "meminfo").write_text("MemTotal:        1024 kB\n")  # a 1 MiB machine
    monkeypatch.setattr(prelaunch, "_MEMINFO", tmp_path / "meminfo")
    monkeypatch.setattr(prelaunch, "_SELF_CGROUP", tmp_path / "no-cgroup")
    out = tmp_path / "run"
    derived = derive(load_scene("moving-sphere"))
    assert derived.estimated_memory_bytes > 2**20, "moving-sphere's estimate must exceed the 1 MiB machine"
    message = one_error_line(runner.invoke(cli, ["run", "moving-sphere", "--out", str(out), "--np", "2"]))
    with_two_ranks = prelaunch.estimate(derived, n_procs=2).memory_bytes  # the second rank's own 100 MB
    assert message.startswith(f"estimated memory: got {prelaunch.format_bytes(with_two_ranks)} "
                              f"for {derived.cells} cells; accepted: at most this machine's 1 MiB")
    assert "shared by all --np ranks" in message and "or a bigger machine" in message
    assert not out.exists() and fake_coupler.calls == []


def test_check_cost_compares_memory_with_the_limit():
    big = prelaunch.Estimate(cells=10, memory_bytes=2.0 * GIB, cpu_s=1.0)
    prelaunch.check_cost(big, 1.0, 3 * GIB)
    prelaunch.check_cost(big, 1.0, None)  # the machine's memory unknown: no memory check
    with pytest.raises(SceneError, match=r"estimated memory: got 2 GiB for 10 cells; accepted: at most this machine's 1 GiB"):
        prelaunch.check_cost(big, 1.0, GIB)


def test_a_sweep_point_beyond_max_cpu_hours_is_refused_before_any_run(tmp_path, fake_coupler):
    out = tmp_path / "sweep"
    result = CliRunner().invoke(cli, ["sweep", "fixed-sphere-re20", "--param", "mesh.cells_per_diameter=6,12",
                                      "--out", str(out), "--max-cpu-hours", "0.03"])
    message = one_error_line(result)
    # estimated: 6 per diameter 0.006 h, fits; 12 per diameter 0.057 h, beyond 0.03
    assert message.startswith("estimated CPU time: got ")
    assert "(in the combination mesh.cells_per_diameter=12)" in message
    assert not out.exists() and fake_coupler.calls == []


def test_a_sweep_prints_every_point_s_estimate(tmp_path, fake_coupler):
    result = CliRunner().invoke(cli, ["sweep", "moving-sphere", "--param", "mesh.cells_per_diameter=6,8",
                                      "--out", str(tmp_path / "sweep")])
    assert result.exit_code == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith("sweep of moving-sphere: 2 runs in ") and "CPU h in all" in lines[0]
    for label in ("6", "8"):
        cells = derive(load_scene("moving-sphere", [f"mesh.cells_per_diameter={label}"])).cells
        assert any(line.startswith(f"    {label}: {cells} cells, ") for line in lines), lines


@pytest.mark.parametrize("value", ["0", "-1", "nan", "x"])
def test_a_bad_max_cpu_hours_is_one_line(runner, tmp_path, value, fake_coupler):
    message = one_error_line(runner.invoke(cli, ["run", "moving-sphere", "--out", str(tmp_path / "run"),
                                                 "--max-cpu-hours", value]))
    assert "--max-cpu-hours" in message or "'x' is not a valid float" in message
    assert list(tmp_path.iterdir()) == [] and fake_coupler.calls == []


def test_max_cpu_hours_inf_is_no_limit(runner, tmp_path, roomy_machine, fake_coupler):
    args = ["run", "tencate-e1", "--out", str(tmp_path / "run"), "--set", "mesh.cells_per_diameter=80"]
    assert "at most --max-cpu-hours 24" in one_error_line(runner.invoke(cli, args))
    result = runner.invoke(cli, [*args, "--max-cpu-hours", "inf"])
    assert result.exit_code == 0, result.stderr
    assert fake_coupler.run_dirs() == [tmp_path / "run"]
    assert math.isinf(prelaunch.check_max_cpu_hours(float("inf")))


def test_each_further_mpi_rank_adds_the_fixed_part_of_the_memory_estimate():
    # pimpleFoam's memory: 100 MB + 1470 B per cell serial (workflow/scene/derived.py); every
    # further rank loads the libraries and dictionaries again: + 100 MB each.
    from workflow.scene.derived import MEMORY_OVERHEAD_BYTES

    derived = derive(load_scene("fixed-sphere-re20"))
    serial, four = prelaunch.estimate(derived), prelaunch.estimate(derived, n_procs=4)
    assert serial.memory_bytes == pytest.approx(derived.estimated_memory_bytes)
    assert four.memory_bytes - serial.memory_bytes == pytest.approx(3 * MEMORY_OVERHEAD_BYTES)
    assert four.cpu_s == serial.cpu_s and four.cells == serial.cells
