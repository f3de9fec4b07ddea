"""Run directories read back by ``entrain stats``, ``report`` and ``compare``: each class of damage refused.

Issue 22's classes (docs/reliability.md, "Files handed in and read back"): JSON records nested deep, junk,
of the wrong kind or types; ``stats`` a file; ``particles.h5`` truncated, not
HDF5, a FIFO or a link to ``/dev/zero``, of another scene; a field file that
is a FIFO, a link to ``/dev/zero``, corrupt, a gzip bomb; a directory that is
not a run; a ``scene.yaml`` of another run. Each must be one line naming the
file (``entrain: error: KEY: got 'PATH', ...``), exit 2, at once, and never a
byte of the file's content. The runs are :func:`run_corpus.synthetic_run`'s
(no OpenFOAM: the cell centres and volumes are stored in ``stats/mesh``).
"""

from __future__ import annotations

import gzip
import json
import os
import shutil

import h5py
import numpy as np
import pytest
from run_corpus import JUNK, synthetic_run, time_limit, write_field

from workflow.cli import cli
from workflow.errors import SceneError
from workflow.run_record import RunRecord

ONE_SECOND_BUDGET = 10.0
"""A refusal that must come "at once": the SIGALRM bound (a FIFO read would wait forever)."""


@pytest.fixture
def run_dir(tmp_path):
    return synthetic_run(tmp_path / "run")


def _invoke(runner, *args):
    with time_limit(ONE_SECOND_BUDGET):
        return runner.invoke(cli, [str(a) for a in args])


def _refused(result, *fragments):
    assert result.exit_code == 2, (result.exit_code, result.output, repr(result.exception))
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("entrain: error: "), result.stderr
    assert "JUNK" not in lines[0] and "RAW BYTES" not in lines[0] and lines[0].isprintable(), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


def _stats(runner, run_dir, *more):
    return _invoke(runner, "stats", run_dir, "--quiet", *more)


def _report(runner, run_dir):
    return _invoke(runner, "report", run_dir, "--reference", "ji2013", "--quiet")


def test_the_synthetic_run_itself_gives_statistics_and_a_report(runner, run_dir):
    result = _stats(runner, run_dir)
    assert result.exit_code == 0, result.output
    body = json.loads((run_dir / "stats" / "stats.json").read_text())
    assert body["window"]["snapshots"] == 2 and body["cells"] == 16 and body["skipped"] == {}
    assert _report(runner, run_dir).exit_code == 0 and (run_dir / "stats" / "report.md").is_file()


# ---- summary.json, stats.json, sweep-point.json ------------------------------------------------

@pytest.mark.parametrize("command", ["stats", "report", "compare"])
def test_a_summary_json_nested_200000_deep_is_refused_in_one_line(runner, run_dir, command):
    (run_dir / "summary.json").write_bytes(b"[" * 200_000 + b"]" * 200_000)
    extra = ["--reference", "ji2013"] if command == "report" else []
    result = _invoke(runner, command, run_dir, *extra)
    _refused(result, "summary.json: got ", "JSON nested 200000 deep")


@pytest.mark.parametrize("content, problem", [
    (JUNK, "which is not JSON"),
    (b"[1, 2, 3]", "JSON whose top level is list"),
    (b'{"status": "done"}', "whose status is 'done'; accepted: one of running, completed"),
    (b"{}", "whose status is 'absent'"),
    (b'{"status": "completed", "phases": [{"name": "run", "start": 0, "end": "x"}]}', "whose phases[0].end is 'x'"),
    (b'{"status": "completed", "cells": "7"}', "whose cells is '7'; accepted: an integer >= 0 or null"),
    (b'{"status": "completed", "drive": {"gradient_applied": [1]}}', "whose drive.gradient_applied is list"),
    (b'{"status": "completed", "drive": 3}', "whose drive is 3; accepted: an object"),
    (b'{"status": "completed", "sim_time": NaN}', "whose sim_time is nan"),
])
def test_a_summary_json_of_junk_a_list_or_wrong_types_is_refused_not_read_as_empty(runner, run_dir, content,
                                                                                  problem):
    (run_dir / "summary.json").write_bytes(content)
    _refused(_stats(runner, run_dir), "summary.json: got ", problem)
    assert not (run_dir / "stats" / "stats.json").exists()


@pytest.mark.parametrize("kind", ["fifo", "dev_zero"])
def test_a_summary_json_that_is_a_fifo_or_a_link_to_dev_zero_is_refused_at_once(runner, run_dir, kind):
    path = run_dir / "summary.json"
    path.unlink()
    os.mkfifo(path) if kind == "fifo" else path.symlink_to("/dev/zero")
    _refused(_stats(runner, run_dir), "summary.json: got ", "a FIFO" if kind == "fifo" else "a character device")


def test_a_stats_json_that_is_an_empty_object_is_refused_by_report(runner, run_dir):
    assert _stats(runner, run_dir).exit_code == 0
    (run_dir / "stats" / "stats.json").write_text("{}")
    _refused(_report(runner, run_dir), "stats.json: got ", "which has no run, scene, window")
    assert not (run_dir / "stats" / "report.md").exists()


@pytest.mark.parametrize("spoil, problem", [
    (lambda body: b"{" * 200_000, "JSON nested 200000 deep"),
    (lambda body: b"[]", "JSON whose top level is list"),
    (lambda body: json.dumps({**body, "u_tau": 3}).encode(), "whose u_tau is 3; accepted: an object"),
    (lambda body: json.dumps({**body, "window": {**body["window"], "snapshots": -1}}).encode(),
     "whose window.snapshots is -1"),
    (lambda body: json.dumps({**body, "q_s": "many"}).encode(), "whose q_s is 'many'"),
    (lambda body: json.dumps({**body, "files": {"figure": 5}}).encode(), "whose files.figure is 5"),
])
def test_a_stats_json_nested_a_list_or_of_wrong_types_is_refused_by_report(runner, run_dir, spoil, problem):
    assert _stats(runner, run_dir).exit_code == 0
    path = run_dir / "stats" / "stats.json"
    path.write_bytes(spoil(json.loads(path.read_text())))
    _refused(_report(runner, run_dir), "stats.json: got ", problem)


def test_a_stats_json_of_another_scene_is_refused_by_report(runner, run_dir):
    assert _stats(runner, run_dir).exit_code == 0
    path = run_dir / "stats" / "stats.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), "scene": "tencate-e4"}))
    _refused(_report(runner, run_dir), "the statistics of scene 'tencate-e4' while the run's scene.yaml is "
                                       "'fixed-sphere-re20'")


@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "directory"])
def test_a_stats_json_that_is_not_a_regular_file_is_refused_by_report_not_recomputed(runner, run_dir, kind):
    assert _stats(runner, run_dir).exit_code == 0
    path = run_dir / "stats" / "stats.json"
    path.unlink()
    {"fifo": lambda: os.mkfifo(path), "dev_zero": lambda: path.symlink_to("/dev/zero"),
     "directory": path.mkdir}[kind]()
    _refused(_report(runner, run_dir), "stats: got ", "stats.json")


def test_a_sweep_point_json_nested_or_junk_reads_as_no_overrides(run_dir):
    (run_dir / "sweep-point.json").write_bytes(b"[" * 200_000 + b"]" * 200_000)
    assert RunRecord(run_dir).sweep_point() is None
    (run_dir / "sweep-point.json").write_text('["mesh.cells_per_diameter=8", 3]')
    assert RunRecord(run_dir).sweep_point() is None
    (run_dir / "sweep-point.json").write_text('["mesh.cells_per_diameter=8"]')
    assert RunRecord(run_dir).sweep_point() == ["mesh.cells_per_diameter=8"]


def test_the_lenient_summary_of_a_run_still_writing_reads_a_damaged_one_as_empty(run_dir):
    (run_dir / "summary.json").write_bytes(b"[" * 200_000 + b"]" * 200_000)
    assert RunRecord(run_dir).summary == {}


# ---- stats/ --------------------------------------------------------------------------------------

def test_stats_that_is_a_regular_file_is_refused_before_anything_is_computed(runner, run_dir):
    shutil.rmtree(run_dir / "stats")
    (run_dir / "stats").write_text("not a directory")
    _refused(_stats(runner, run_dir), "stats: got ", "which is not a directory")
    _refused(_report(runner, run_dir), "stats: got ", "which is not a directory")
    assert (run_dir / "stats").read_text() == "not a directory" and not (run_dir / "logs" / "postProcess.log").exists()


@pytest.mark.parametrize("name", ["profiles.csv", "fluid.png", "report.md", "stats.h5"])
def test_a_fifo_where_stats_writes_a_file_is_refused_not_waited_on(runner, run_dir, name):
    os.mkfifo(run_dir / "stats" / name)
    _refused(_stats(runner, run_dir) if name != "report.md" else _report(runner, run_dir), "stats: got ", name,
             "which is not a regular file")


def test_a_link_in_stats_mesh_is_refused_not_written_through(runner, run_dir, tmp_path):
    target = tmp_path / "elsewhere"
    target.write_text("keep")
    (run_dir / "stats" / "mesh" / "0" / "C").unlink()
    (run_dir / "stats" / "mesh" / "0" / "C").symlink_to(target)
    _refused(_stats(runner, run_dir), "stats: got ", "which is a link")
    assert target.read_text() == "keep"


# ---- particles.h5 ----------------------------------------------------------------------------------

@pytest.mark.parametrize("spoil", ["truncated", "junk", "empty"])
def test_a_truncated_or_non_hdf5_particles_h5_is_refused_in_one_line(runner, run_dir, spoil):
    path = run_dir / "particles.h5"
    data = path.read_bytes()
    path.write_bytes({"truncated": data[: len(data) // 2], "junk": JUNK * 100, "empty": b""}[spoil])
    _refused(_stats(runner, run_dir), "particles.h5: got ", "which HDF5 cannot open")


@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "loop"])
def test_a_particles_h5_that_is_a_fifo_a_link_to_dev_zero_or_a_loop_is_refused_at_once(runner, run_dir, kind):
    path = run_dir / "particles.h5"
    path.unlink()
    {"fifo": lambda: os.mkfifo(path), "dev_zero": lambda: path.symlink_to("/dev/zero"),
     "loop": lambda: path.symlink_to("particles.h5")}[kind]()
    _refused(_stats(runner, run_dir), "particles.h5: got ")


@pytest.mark.parametrize("rows, problem", [(-1, "whose rows attribute is -1"), (10**9, "whose rows attribute is"),
                                           (1.5, "whose rows attribute is 1.5"), ("3", "whose rows attribute is")])
def test_a_particles_h5_rows_attribute_out_of_range_is_refused(runner, run_dir, rows, problem):
    with h5py.File(run_dir / "particles.h5", "r+") as history:
        history.attrs["rows"] = rows
    _refused(_stats(runner, run_dir), "particles.h5: got ", problem, "rows an integer from 0 to the 3 rows")


def test_a_particles_h5_whose_layout_is_not_the_projects_is_refused(runner, run_dir):
    with h5py.File(run_dir / "particles.h5", "r+") as history:
        del history["particles/velocity"]
        history.create_dataset("particles/velocity", data=np.zeros((3, 1, 2)))
    _refused(_stats(runner, run_dir), "particles.h5: got ", "whose particles/velocity has the shape (3, 1, 2)")
    with h5py.File(run_dir / "particles.h5", "r+") as history:
        del history["particles/velocity"]
        history.create_dataset("particles/velocity", shape=(10**11, 1, 3), dtype="f8")  # declared, no data
    _refused(_stats(runner, run_dir), "particles.h5: got ", "whose particles/velocity declares 2400000000000 bytes")
    with h5py.File(run_dir / "particles.h5", "r+") as history:
        del history["particles/velocity"]
        history.create_dataset("particles/velocity", data=np.zeros((3, 1, 3)))
        history["time"][0] = np.nan
    _refused(_stats(runner, run_dir), "particles.h5: got ", "a time that is not finite")


def test_a_particles_h5_of_another_scene_is_refused(runner, run_dir, tmp_path):
    other = synthetic_run(tmp_path / "other", scene_name="moving-sphere")
    shutil.copy2(other / "particles.h5", run_dir / "particles.h5")
    _refused(_stats(runner, run_dir), "particles.h5: got ", "written by another scene than the run's scene.yaml")


# ---- case fields -------------------------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "loop", "directory"])
def test_a_field_file_that_is_not_a_regular_file_is_refused_naming_it_not_skipped(runner, run_dir, kind):
    # before: the only written U a FIFO, and the statistics were silently those of the initial field
    path = run_dir / "case" / "0.02" / "U"
    path.unlink()
    {"fifo": lambda: os.mkfifo(path), "dev_zero": lambda: path.symlink_to("/dev/zero"),
     "loop": lambda: path.symlink_to("U"), "directory": path.mkdir}[kind]()
    _refused(_stats(runner, run_dir), f"U: got {str(path)!r}")
    assert not (run_dir / "stats" / "stats.json").exists()


@pytest.mark.parametrize("content", [JUNK * 50, b"FoamFile { format ascii; }\ninternalField nonuniform List<vector> "
                                                  b"3 ((1 2 3) (" + JUNK + b"));\n"])
def test_a_corrupt_field_file_is_refused_naming_it_without_its_bytes(runner, run_dir, content):
    path = run_dir / "case" / "0.01" / "U"
    path.write_bytes(content)
    line = _refused(_stats(runner, run_dir), f"U: got {str(path)!r}")
    assert "\\x" not in line  # not even escaped


def test_a_field_of_the_wrong_cell_count_or_with_nan_is_refused_naming_it(runner, run_dir):
    path = run_dir / "case" / "0.01" / "U"
    write_field(path, np.zeros((15, 3)))
    _refused(_stats(runner, run_dir), f"U: got {str(path)!r}, which holds 15 values; accepted: a vector field "
                                      f"file of 16 cells")
    values = np.zeros((16, 3))
    values[3, 0] = np.nan
    write_field(path, values)
    _refused(_stats(runner, run_dir), f"U: got {str(path)!r}, which holds a value that is not finite")


def test_a_gzip_bomb_field_is_refused_before_it_inflates(runner, run_dir):
    path = run_dir / "case" / "0.01" / "U"
    path.unlink()
    with gzip.open(path.with_name("U.gz"), "wb") as packed:  # 64 MiB of zeros: 64 KiB on disk
        for _ in range(64):
            packed.write(bytes(1 << 20))
    assert path.with_name("U.gz").stat().st_size < 1 << 20
    _refused(_stats(runner, run_dir), "U: got ", "which inflates past its bound")


@pytest.mark.parametrize("name", ["1_0", "\u0663", " 3"])
def test_a_time_directory_name_that_is_not_openfoams_is_not_a_written_time(run_dir, name):
    write_field(run_dir / "case" / name / "U", np.zeros((16, 3)))
    assert list(RunRecord(run_dir).written_times) == ["0", "0.01", "0.02"]


def test_two_time_directories_of_one_time_are_refused(runner, run_dir):
    shutil.copytree(run_dir / "case" / "0.01", run_dir / "case" / "0.010")
    _refused(_stats(runner, run_dir), "two time directories of t = 0.01 s")


def test_a_time_directory_without_u_is_named_as_skipped(runner, run_dir):
    (run_dir / "case" / "0.02" / "U").unlink()
    result = _stats(runner, run_dir)
    assert result.exit_code == 0
    assert "entrain: skipped case/0.02: a time directory without U" in result.stderr
    body = json.loads((run_dir / "stats" / "stats.json").read_text())
    assert body["skipped"] == {"case/0.02": "a time directory without U (a write cut short): not averaged"}
    assert body["window"]["snapshots"] == 1


@pytest.mark.parametrize("name, content, problem", [
    ("constant/transportProperties", b"nu [0 2 -1 0 0 0 0] -1;", "whose nu is not a number > 0"),
    ("constant/transportProperties", JUNK, "transportProperties: got "),
    ("constant/polyMesh/points", JUNK, "points: got "),
    ("constant/polyMesh/points", b"FoamFile { format ascii; }\n2 (1 2)\n", "points: got "),
])
def test_a_damaged_case_dictionary_is_refused_naming_it(runner, run_dir, name, content, problem):
    path = run_dir / "case" / name
    path.write_bytes(content)
    os.utime(path, (1_000_000_000, 1_000_000_000))  # the stored cell centres stay newer: no postProcess
    _refused(_stats(runner, run_dir), problem)


# ---- what a run must hold; whose run it is -----------------------------------------------------------

def test_a_directory_with_only_a_scene_yaml_a_junk_summary_and_a_one_line_controldict_is_refused(runner, tmp_path,
                                                                                                 run_dir):
    bare = tmp_path / "bare"
    (bare / "case" / "system").mkdir(parents=True)
    shutil.copy2(run_dir / "scene.yaml", bare / "scene.yaml")
    (bare / "summary.json").write_bytes(JUNK)
    (bare / "case" / "system" / "controlDict").write_text("application pimpleFoam;\n")
    for command in (_stats, _report):
        _refused(command(runner, bare), "has no case/ with system/controlDict and constant/polyMesh")
    (bare / "case" / "constant" / "polyMesh").mkdir(parents=True)
    (bare / "case" / "constant" / "polyMesh" / "owner").write_text("")
    _refused(_stats(runner, bare), "summary.json: got ", "which is not JSON")
    (bare / "summary.json").write_text('{"status": "completed"}')
    _refused(_stats(runner, bare), "a run of 1 spheres that took steps, with no particles.h5")
    assert not (bare / "stats").exists()


def test_a_scene_yaml_of_another_run_is_refused(runner, run_dir, tmp_path):
    other = synthetic_run(tmp_path / "other", scene_name="moving-sphere")
    saved = (run_dir / "scene.yaml").read_text()
    shutil.copy2(other / "scene.yaml", run_dir / "scene.yaml")
    _refused(_stats(runner, run_dir), "scene.yaml: got ", "whose scene is 'moving-sphere' while summary.json records "
                                      "'fixed-sphere-re20'")
    _refused(_report(runner, run_dir), "scene.yaml: got ", "summary.json records 'fixed-sphere-re20'")
    # the same scene at another resolution (no cells in the summary): particles.h5's scene attribute tells
    (run_dir / "scene.yaml").write_text(saved.replace("cells_per_diameter: 12", "cells_per_diameter: 14"))
    assert (run_dir / "scene.yaml").read_text() != saved
    _refused(_stats(runner, run_dir), "particles.h5: got ", "written by another scene than the run's scene.yaml")
    # the run's own scene.yaml, a summary of its cells, a mesh of other cells
    summary = json.loads((run_dir / "summary.json").read_text())
    (run_dir / "scene.yaml").write_text(saved)
    cells = RunRecord(run_dir).scene.derived.cells
    (run_dir / "summary.json").write_text(json.dumps({**summary, "cells": cells}))
    _refused(_stats(runner, run_dir), "case: got ", f"a mesh of 16 cells while summary.json records {cells}")


# ---- compare -------------------------------------------------------------------------------------------

def test_compare_refuses_a_damaged_particles_h5_in_one_line(runner, run_dir, tmp_path):
    data = (run_dir / "particles.h5").read_bytes()
    (run_dir / "particles.h5").write_bytes(data[: len(data) // 3])
    _refused(_invoke(runner, "compare", run_dir, "--plot", tmp_path / "c.png"), "particles.h5: got ")
    assert not (tmp_path / "c.png").exists()


def test_compare_refuses_a_fifo_plot_path_at_once(runner, run_dir, tmp_path):
    os.mkfifo(tmp_path / "c.png")
    _refused(_invoke(runner, "compare", run_dir, "--plot", tmp_path / "c.png"), "--plot: got ",
             "which is not a regular file")


@pytest.mark.parametrize("kind", ["fifo", "dev_zero"])
def test_a_mesh_file_that_is_not_a_regular_file_is_refused_before_postprocess(runner, run_dir, kind):
    path = run_dir / "case" / "constant" / "polyMesh" / "faces"
    os.mkfifo(path) if kind == "fifo" else path.symlink_to("/dev/zero")
    _refused(_stats(runner, run_dir), f"case: got {str(path)!r}, which is not a regular file")
    assert not (run_dir / "logs" / "postProcess.log").exists()


def test_a_summary_whose_results_error_says_why_there_is_none_is_read():
    # the coupler writes a string there when the metric cannot be computed (a run that covers
    # none of a curve's measured times: tests/test_stats_every_scene.py's short tencate-e4)
    from workflow.run_layout import check_summary

    body = {"status": "completed", "results": {"error": "curve_l2_error: the run covers none of the measured times"}}
    assert check_summary(body, "summary.json") is body
    with pytest.raises(SceneError, match="results.error is"):
        check_summary({"status": "completed", "results": {"error": [1]}}, "summary.json")
