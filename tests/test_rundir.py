"""Nothing is deleted that entrain did not create (workflow/rundir.py, issue 9).

Unit tier: through ``workflow.cli`` with click's CliRunner and a stand-in
coupler (nothing is launched), and through ``workflow.rundir`` and
``workflow.sweep`` directly. Every refusal must leave the directory it
refused byte-for-byte as it was: the trees are hashed before and after.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest
from click.testing import CliRunner
from fakes.cli import one_error_line
from hypothesis import given
from hypothesis import strategies as st

from workflow import rundir
from workflow.cli import cli
from workflow.errors import SceneError
from workflow.sweep import _LABEL_MAX, Sweep, parse_param, plan


def tree_hash(root: Path) -> str:
    """SHA-256 over every path under ``root`` (links by their target, not followed), its mode
    and its content: any change of the tree changes it."""
    digest = hashlib.sha256()
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        dirnames.sort()
        for name in sorted(dirnames + filenames):
            path = Path(dirpath, name)
            info = path.lstat()
            digest.update(f"{path.relative_to(root)}\0{info.st_mode}\0".encode())
            if path.is_symlink():
                digest.update(os.readlink(path).encode())
            elif path.is_file():
                digest.update(path.read_bytes())
    return digest.hexdigest()


def precious(root: Path) -> Path:
    """A directory of someone's work, with a file named scene.yaml among it."""
    root.mkdir(parents=True)
    (root / "thesis.tex").write_text("\\chapter{Results}\n")
    (root / "scene.yaml").write_text("name: not-entrains\n")
    (root / "figures").mkdir()
    (root / "figures" / "f1.pdf").write_bytes(b"%PDF-1.4 precious")
    return root







# ---------------------------------------------------------------- the marker


@pytest.mark.parametrize("command", ["case", "run"])
def test_a_run_dir_entrain_makes_carries_the_marker(runner, tmp_path, command, fake_coupler):
    out = tmp_path / "out"
    result = runner.invoke(cli, [command, "moving-sphere", "--out", str(out)])
    assert result.exit_code == 0, result.stderr
    marker = json.loads((out / ".entrain-run").read_text())
    assert marker["made_by"] == "entrain" and marker["kind"] == "run"
    assert set(marker) == {"made_by", "kind", "entrain_version", "created"}
    assert rundir.read_marker(out) == marker


@pytest.mark.parametrize("command", ["case", "run"])
def test_overwrite_empties_a_marked_run_dir_in_place(runner, tmp_path, command, fake_coupler):
    out = tmp_path / "out"
    assert runner.invoke(cli, [command, "moving-sphere", "--out", str(out)]).exit_code == 0
    inode = out.stat().st_ino
    (out / "stale.h5").write_text("old")
    (out / "old-logs").mkdir()
    (out / "old-logs" / "x.log").write_text("old")
    result = runner.invoke(cli, [command, "sphere-at-rest", "--out", str(out), "--overwrite"])
    assert result.exit_code == 0, result.stderr
    assert not (out / "stale.h5").exists() and not (out / "old-logs").exists()
    assert out.stat().st_ino == inode, "the checked directory is the one emptied, kept and re-marked"
    assert rundir.read_marker(out)["kind"] == "run"


# ---------------------------------------------------------------- refusals leave the tree intact


@pytest.mark.parametrize("command", ["case", "run"])
def test_overwrite_of_a_foreign_directory_holding_scene_yaml_is_refused_and_intact(
        runner, tmp_path, command, fake_coupler):
    home = precious(tmp_path / "thesis")
    before = tree_hash(home)
    message = one_error_line(runner.invoke(cli, [command, "moving-sphere", "--out", str(home), "--overwrite"]))
    assert message.startswith(f"--out: got '{home}', which holds no .entrain-run marker")
    assert "choose another --out, or remove it yourself" in message
    assert tree_hash(home) == before and fake_coupler.calls == []


def test_a_run_dir_from_before_markers_is_refused_for_overwrite_with_a_line_saying_so(
        runner, tmp_path, fake_coupler):
    old = tmp_path / "runs" / "old"
    old.mkdir(parents=True)
    for name in ("scene.yaml", "summary.json", "particles.h5"):
        (old / name).write_text("from an earlier entrain")
    before = tree_hash(old)
    message = one_error_line(runner.invoke(cli, ["run", "moving-sphere", "--out", str(old), "--overwrite"]))
    assert "holds no .entrain-run marker (a directory entrain made before markers existed" in message
    assert tree_hash(old) == before and fake_coupler.calls == []


@pytest.mark.parametrize("command", ["case", "run"])
@pytest.mark.parametrize("overwrite", [[], ["--overwrite"]])
def test_symlink_out_is_one_line_exit_2_and_the_target_intact(runner, tmp_path, command, overwrite, fake_coupler):
    target = precious(tmp_path / "target")
    rundir.create(tmp_path / "marked")  # even a link to a directory entrain marked is refused
    for link, points_to in (("link", target), ("link-to-marked", tmp_path / "marked")):
        (tmp_path / link).symlink_to(points_to)
        before = tree_hash(points_to)
        message = one_error_line(runner.invoke(cli, [command, "moving-sphere", "--out", str(tmp_path / link),
                                                     *overwrite]))
        assert message.startswith(f"--out: got '{tmp_path / link}', a symbolic link (to '{points_to}')")
        assert tree_hash(points_to) == before and (tmp_path / link).is_symlink()
    assert fake_coupler.calls == []


def test_a_dangling_symlink_out_is_refused_and_nothing_is_created(runner, tmp_path):
    (tmp_path / "link").symlink_to(tmp_path / "nowhere")
    message = one_error_line(runner.invoke(cli, ["case", "moving-sphere", "--out", str(tmp_path / "link")]))
    assert "a symbolic link" in message
    assert not (tmp_path / "nowhere").exists()


def test_symlink_inside_a_marked_run_dir_is_removed_not_followed(runner, tmp_path, fake_coupler):
    target = precious(tmp_path / "target")
    before = tree_hash(target)
    out = tmp_path / "run"
    assert runner.invoke(cli, ["run", "moving-sphere", "--out", str(out)]).exit_code == 0
    (out / "link-to-dir").symlink_to(target)
    (out / "link-to-file").symlink_to(target / "thesis.tex")
    (out / "case" / "deep").mkdir(parents=True, exist_ok=True)
    (out / "case" / "deep" / "link").symlink_to(target)
    result = runner.invoke(cli, ["run", "moving-sphere", "--out", str(out), "--overwrite"])
    assert result.exit_code == 0, result.stderr
    assert not os.path.lexists(out / "link-to-dir") and not os.path.lexists(out / "link-to-file")
    assert tree_hash(target) == before


def test_a_sweep_directory_is_not_overwritten_as_a_run_dir(runner, tmp_path, fake_coupler):
    sweep_dir = tmp_path / "sweep"
    rundir.create(sweep_dir, "sweep")
    (sweep_dir / "sweep.json").write_text("{}")
    before = tree_hash(sweep_dir)
    message = one_error_line(runner.invoke(cli, ["run", "moving-sphere", "--out", str(sweep_dir), "--overwrite"]))
    assert "an entrain sweep directory, not a run directory" in message
    assert tree_hash(sweep_dir) == before


@pytest.mark.parametrize("forgery", ["symlink", "not-json", "other-maker", "fifo", "huge"])
def test_a_forged_marker_does_not_make_a_directory_overwritable(tmp_path, forgery):
    home = precious(tmp_path / "home")
    marker = home / ".entrain-run"
    real = json.dumps({"made_by": "entrain", "kind": "run"})
    if forgery == "symlink":  # a link to a real marker elsewhere
        (tmp_path / "elsewhere").write_text(real)
        marker.symlink_to(tmp_path / "elsewhere")
    elif forgery == "not-json":
        marker.write_text("entrain made this, honest")
    elif forgery == "other-maker":
        marker.write_text(json.dumps({"made_by": "someone", "kind": "run"}))
    elif forgery == "fifo":
        os.mkfifo(marker)
    else:
        marker.write_text(real[:-1] + ', "pad": "' + "x" * 5000 + '"}')
    before = tree_hash(home)
    with pytest.raises(SceneError, match="holds no .entrain-run marker"):
        rundir.create(home, overwrite=True)
    assert tree_hash(home) == before


def test_out_swapped_for_a_link_after_the_check_is_refused_and_the_target_intact(tmp_path, monkeypatch):
    """TOCTOU: create() re-judges the directory through an O_NOFOLLOW descriptor."""
    target = precious(tmp_path / "target")
    out = tmp_path / "run"
    rundir.create(out)
    (out / "old.txt").write_text("ours")
    checked = rundir.check

    def check_then_swap(path, *args, **kwargs):
        checked(path, *args, **kwargs)  # passes: a marked run dir
        Path(path).rename(tmp_path / "moved")
        Path(path).symlink_to(target)

    monkeypatch.setattr(rundir, "check", check_then_swap)
    before = tree_hash(target)
    with pytest.raises(SceneError, match="a symbolic link"):
        rundir.create(out, overwrite=True)
    assert tree_hash(target) == before


def test_out_swapped_for_a_foreign_directory_after_the_check_is_refused_and_intact(tmp_path, monkeypatch):
    out = tmp_path / "run"
    rundir.create(out)
    (out / "old.txt").write_text("ours")
    checked = rundir.check

    def check_then_swap(path, *args, **kwargs):
        checked(path, *args, **kwargs)
        Path(path).rename(tmp_path / "moved")
        precious(Path(path))

    monkeypatch.setattr(rundir, "check", check_then_swap)
    with pytest.raises(SceneError, match="holds no .entrain-run marker"):
        rundir.create(out, overwrite=True)
    assert (out / "thesis.tex").read_text() == "\\chapter{Results}\n"


# ---------------------------------------------------------------- sweeps


class StandInRuns:
    """Writes the summary a run would; records which run directories ran."""

    def __init__(self):
        self.calls = []

    def __call__(self, scene, run_dir):
        self.calls.append(run_dir.name)
        summary = {"status": "completed", "steps": 1, "cells": 1, "wall_s": {"total": 1.0}, "cpu_s": 1.0}
        (run_dir / "summary.json").write_text(json.dumps(summary))
        return summary


def _safe(label: str) -> bool:
    raw = label.encode("utf-8", "surrogatepass")
    return (label not in (".", "..") and "/" not in label and "\0" not in label
            and not label.startswith(("-", ".")) and 0 < len(raw) <= _LABEL_MAX)


DANGEROUS = [".", "..", "a/b", "../..", "/etc", "-rf", "--help", "x\0y", "é" * 200, "a" * 300, "...", ".hidden"]


def test_sweep_values_dot_dotdot_and_slash_get_safe_distinct_labels():
    points = plan([parse_param("reference.source=" + ",".join(DANGEROUS))])
    labels = [p.label for p in points]
    assert all(_safe(label) for label in labels), labels
    assert len(set(labels)) == len(labels)
    assert labels[2] == "a-b", "a safe value keeps its readable label"
    assert [p.label for p in plan([parse_param("reference.source=" + ",".join(DANGEROUS))])] == labels
    # a value's label does not depend on the other values beside it (resuming finds it)
    assert plan([parse_param("reference.source=..")])[0].label == labels[1]


def test_sweep_with_values_dot_dotdot_and_slash_leaves_the_sweep_directory_intact(tmp_path):
    parent = tmp_path / "work"
    parent.mkdir()
    (parent / "notes.txt").write_text("mine")
    out = parent / "sweep"
    param = parse_param("reference.source=.,..,a/b,../..")
    runs = StandInRuns()
    Sweep("fixed-sphere-re20", [param], ["run.end_time=0.05"], out).run(run_one=runs, say=lambda _: None)
    made = sorted(p.name for p in (out / "runs").iterdir())
    assert len(made) == 4 and all(_safe(name) for name in made), made
    assert sorted(runs.calls) == made
    assert {p.name for p in out.iterdir()} == {".entrain-sweep", "sweep.json", "runs", "sweep.csv"}
    assert (parent / "notes.txt").read_text() == "mine" and sorted(p.name for p in parent.iterdir()) == [
        "notes.txt", "sweep"]
    for name in made:
        assert rundir.read_marker(out / "runs" / name)["kind"] == "run"
    assert rundir.read_marker(out, "sweep")["kind"] == "sweep"

    # resumed: the same labels are found, nothing runs again, nothing is removed
    before = tree_hash(out / "runs")
    again = StandInRuns()
    Sweep("fixed-sphere-re20", [param], ["run.end_time=0.05"], out).run(run_one=again, say=lambda _: None)
    assert again.calls == [] and tree_hash(out / "runs") == before


def test_sweep_rerun_of_an_unmarked_run_dir_is_refused_before_any_run(tmp_path):
    out = tmp_path / "sweep"
    param = parse_param("mesh.cells_per_diameter=6,8")
    Sweep("fixed-sphere-re20", [param], [], out).run(run_one=StandInRuns(), say=lambda _: None)
    old = out / "runs" / "8"
    (old / ".entrain-run").unlink()  # as a run directory from before markers
    (old / "summary.json").write_text(json.dumps({"status": "failed"}))  # so it is to be re-run
    (old / "thesis.tex").write_text("precious")
    before = tree_hash(out)
    runs = StandInRuns()
    sweep = Sweep("fixed-sphere-re20", [param], [], out)
    with pytest.raises(SceneError) as caught:
        sweep.run(run_one=runs, say=lambda _: None)
    message = str(caught.value)
    assert message.startswith(f"--out: got '{old}', which holds no .entrain-run marker")
    assert "(in the combination mesh.cells_per_diameter=8)" in message and "\n" not in message
    assert runs.calls == [] and tree_hash(out) == before


def test_sweep_out_that_is_a_symlink_is_refused_and_the_target_intact(tmp_path):
    target = precious(tmp_path / "target")
    (tmp_path / "link").symlink_to(target)
    before = tree_hash(target)
    result = CliRunner().invoke(cli, ["sweep", "fixed-sphere-re20", "--param", "mesh.cells_per_diameter=6",
                                      "--out", str(tmp_path / "link")])
    assert one_error_line(result).startswith(f"--out: got '{tmp_path / 'link'}', a symbolic link")
    assert tree_hash(target) == before


def test_sweep_json_that_is_a_symlink_is_not_resumed_through(tmp_path):
    out = tmp_path / "sweep"
    out.mkdir()
    (tmp_path / "elsewhere.json").write_text(json.dumps({"scene": "fixed-sphere-re20", "set": []}))
    (out / "sweep.json").symlink_to(tmp_path / "elsewhere.json")
    with pytest.raises(SceneError, match="holds no sweep.json"):
        Sweep("fixed-sphere-re20", [parse_param("mesh.cells_per_diameter=6")], [], out).validate()


@pytest.mark.fuzz
@given(st.lists(st.text(min_size=1, max_size=300).filter(lambda v: "," not in v and v.strip() == v
                                                          and not any(c in v for c in "[]{}()")),
                min_size=1, max_size=6, unique=True))
def test_any_sweep_values_give_safe_distinct_deterministic_labels(values):
    param = parse_param("reference.source=" + ",".join(values))
    labels = [p.label for p in plan([param])]
    assert all(_safe(label) for label in labels), labels
    assert len(set(labels)) == len(labels)
    assert [p.label for p in plan([param])] == labels
