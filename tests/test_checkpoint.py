"""Checkpoints, resume and the run-directory lock without OpenFOAM: the store's manifests and
rotation, the lock, the schedule, the resume checks, and a coupled run (the fake fluid) that is
checkpointed, resumed and compared with the same run uninterrupted.

The real programs (pimpleFoam, YADE, SIGTERM and SIGKILL of the CLI) are in
tests/test_checkpoint_system.py.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from workflow.checkpoint import runlock, store
from workflow.checkpoint.resume import first_difference
from workflow.checkpoint.schedule import Schedule
from workflow.cli import cli
from workflow.errors import SceneError


# ------------------------------------------------------------------ the store


_CORE = {name: b"{}" for name in store.CORE_FILES}


def _make(root, step, files=None):
    partial = store.begin(root, step)
    for name, content in (files or {**_CORE, "fluid/0.1/U": bytes(range(256)) * 8}).items():
        (partial / name).parent.mkdir(parents=True, exist_ok=True)
        (partial / name).write_bytes(content)
    return store.seal(partial, step, step * 0.1, 0.1)


def test_a_sealed_checkpoint_lists_every_file_with_size_and_sha256(tmp_path):
    sealed = _make(tmp_path, 7)
    assert sealed.path == tmp_path / "checkpoints" / "step-00000007"
    assert not list((tmp_path / "checkpoints").glob(".partial-*"))
    manifest = json.loads((sealed.path / "manifest.json").read_text())
    assert (manifest["step"], manifest["time"], manifest["dt"]) == (7, 7 * 0.1, 0.1)
    entries = {e["path"]: e for e in manifest["files"]}
    assert set(entries) == {*store.CORE_FILES, "fluid/0.1/U"}
    assert entries["fluid/0.1/U"]["bytes"] == 2048
    import hashlib

    assert entries["fluid/0.1/U"]["sha256"] == hashlib.sha256(bytes(range(256)) * 8).hexdigest()
    found = store.verify(sealed.path)
    assert isinstance(found, store.Checkpoint) and found.step == 7


@pytest.mark.parametrize("damage, reason", [
    ("truncate", "fluid/0.1/U has 1000 bytes; the manifest says 2048"),
    ("flip", "fluid/0.1/U does not match its SHA-256 in the manifest"),
    ("delete-file", "fluid/0.1/U is missing"),
    ("delete-manifest", "no manifest.json (partial)"),
    ("garble-manifest", "manifest.json unreadable"),
])
def test_a_damaged_checkpoint_is_skipped_with_its_reason_and_the_previous_used(tmp_path, damage, reason):
    _make(tmp_path, 3)
    newest = _make(tmp_path, 6).path
    field = newest / "fluid" / "0.1" / "U"
    if damage == "truncate":
        os.truncate(field, 1000)
    elif damage == "flip":
        data = bytearray(field.read_bytes())
        data[100] ^= 1
        field.write_bytes(bytes(data))
    elif damage == "delete-file":
        field.unlink()
    elif damage == "delete-manifest":
        (newest / "manifest.json").unlink()
    else:
        (newest / "manifest.json").write_text("{not json")
    found, skipped = store.latest(tmp_path)
    assert found.step == 3
    assert len(skipped) == 1 and skipped[0].startswith("step-00000006: ") and reason in skipped[0]


def test_a_partial_directory_never_counts_and_none_at_all_is_none(tmp_path):
    assert store.latest(tmp_path) == (None, [])
    partial = store.begin(tmp_path, 4)
    (partial / "coupler.json").write_text("{}")
    assert store.latest(tmp_path) == (None, [])  # .partial-4 is not a checkpoint


def test_rotation_keeps_the_newest_and_removes_partials(tmp_path):
    for step in (2, 4, 6, 8):
        _make(tmp_path, step)
    store.begin(tmp_path, 10)
    removed = store.rotate(tmp_path, keep=2)
    assert [p.name for p in store.checkpoints(tmp_path)] == ["step-00000006", "step-00000008"]
    assert {p.name for p in removed} == {"step-00000002", "step-00000004", ".partial-10"}
    store.set_aside_after(tmp_path, 6)  # a resume from step 6: step 8 set aside, kept
    assert [p.name for p in store.checkpoints(tmp_path)] == ["step-00000006"]
    assert (tmp_path / "checkpoints" / ".skipped-step-00000008").is_dir()
    _make(tmp_path, 8)  # the resumed run seals step 8: the one set aside goes at the rotation
    store.rotate(tmp_path, keep=2)
    assert not (tmp_path / "checkpoints" / ".skipped-step-00000008").exists()


def test_a_manifest_of_another_step_is_refused(tmp_path):
    sealed = _make(tmp_path, 5)
    other = sealed.path.with_name("step-00000009")
    sealed.path.rename(other)
    assert store.verify(other) == "step-00000009: manifest.json is of step 5"


def test_first_difference_names_the_dotted_key():
    assert first_difference({"a": {"b": [1, 2]}}, {"a": {"b": [1, 3]}}) == ("a.b.1", 2, 3)
    assert first_difference({"a": 1}, {"a": 1}) is None
    assert first_difference({"a": 1}, {"b": 1}) == ("a", 1, None)


# ------------------------------------------------------------------ the schedule


def test_schedule_every_steps_wall_time_and_signal():
    now = [0.0]
    every = Schedule(5, None, first_step=1, clock=lambda: now[0])
    assert [n for n in range(1, 21) if every.wants(n, final=n == 20)] == [5, 10, 15]  # not the last
    resumed = Schedule(5, None, first_step=11)
    assert not resumed.wants(10, False) and not resumed.wants(11, False, signalled=True)  # a launch's first
    assert resumed.wants(12, False, signalled=True)
    wall = Schedule(None, 60.0, first_step=1, clock=lambda: now[0])
    assert not wall.wants(2, False)
    now[0] = 61.0
    assert wall.wants(3, False)
    wall.taken()
    assert not wall.wants(4, False)
    assert not Schedule(None, None, 1).wants(7, False)


# ------------------------------------------------------------------ the lock


def test_the_lock_refuses_a_second_holder_until_released(tmp_path):
    held = runlock.acquire(tmp_path)
    with pytest.raises(SceneError) as refused:
        runlock.acquire(tmp_path, "--resume")
    message = str(refused.value)
    assert message.startswith("--resume: got ") and f"(pid {os.getpid()})" in message
    assert "\n" not in message
    held.release()
    runlock.acquire(tmp_path).release()


def test_the_kernel_releases_the_lock_of_a_killed_holder(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import sys, time
            from workflow.checkpoint import runlock
            lock = runlock.acquire({str(tmp_path)!r})
            print("held", flush=True)
            time.sleep(60)
        """)],
        stdout=subprocess.PIPE, text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(SceneError):
            runlock.acquire(tmp_path)
        holder.send_signal(signal.SIGKILL)
        holder.wait(10)
        runlock.acquire(tmp_path).release()  # released by the kernel at once
    finally:
        holder.kill()
        holder.wait()


def _marked_run(runner, tmp_path, fake_coupler):
    out = tmp_path / "out"
    result = runner.invoke(cli, ["run", "moving-sphere", "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out


def test_a_run_directory_in_use_is_refused_by_overwrite_and_resume_and_nothing_is_deleted(
    runner, tmp_path, fake_coupler
):
    out = _marked_run(runner, tmp_path, fake_coupler)
    before = sorted(p.name for p in out.iterdir())
    with runlock.acquire(out):  # as the coupler of a live run holds it
        for args, key in ((["run", "moving-sphere", "--out", str(out), "--overwrite"], "--out"),
                          (["run", "--resume", str(out)], "--resume"),
                          (["case", "moving-sphere", "--out", str(out), "--overwrite"], "--out")):
            result = runner.invoke(cli, args)
            assert result.exit_code == 2, result.output
            lines = result.stderr.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith(f"entrain: error: {key}: got ")
            assert "which another entrain run is using" in lines[0]
            assert sorted(p.name for p in out.iterdir()) == before
    # free again: --overwrite goes ahead, and the lock file stays
    result = runner.invoke(cli, ["run", "moving-sphere", "--out", str(out), "--overwrite"])
    assert result.exit_code == 0, result.output
    assert (out / runlock.LOCK_NAME).is_file()


def test_resume_of_a_directory_without_a_checkpoint_is_refused_in_one_line(runner, tmp_path, fake_coupler):
    out = _marked_run(runner, tmp_path, fake_coupler)
    result = runner.invoke(cli, ["run", "--resume", str(out)])
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == [
        f"entrain: error: --resume: got '{out}', which holds no complete checkpoint; accepted: a run "
        f"directory with one (run.checkpoint, or a run stopped by SIGINT/SIGTERM)"
    ]
    result = runner.invoke(cli, ["run", "--resume", str(tmp_path)])
    assert result.exit_code == 2
    assert "accepted: a run directory entrain made" in result.stderr
    result = runner.invoke(cli, ["run", "moving-sphere", "--resume", str(out)])
    assert result.exit_code == 2 and "SCENE: got 'moving-sphere' with --resume" in result.stderr


# ------------------------------------------------------------------ a coupled run, checkpointed and resumed


def _coupled(tmp_path, label, resume=None, end_time=None, **checkpoint):
    """The fake fluid and prescribed motion over 12 steps (the stand-in scene of test_coupler)."""
    from fakes.participants import FakeFluid, stand_in_scene

    from adapters.prescribed import PrescribedMotion
    from workflow.coupler import run_scene
    from workflow.scene.models import CheckpointSpec

    scene, derived = stand_in_scene()
    scene.run.checkpoint = CheckpointSpec(**checkpoint)
    fluid = FakeFluid(scene, derived)
    particles = PrescribedMotion(derived.particles, float(derived.time_step))
    run_dir = tmp_path / label
    summary = run_scene(scene, run_dir, fluid=fluid, particles=particles, progress=False, derived=derived,
                        resume=resume)
    return summary, run_dir


def _rows(path):
    with h5py.File(path) as h5:
        return {name: h5[name][:] for name in ("time", "step", "time_step", "courant", "particles/position",
                                               "particles/velocity", "particles/hydro_force",
                                               "particles/slip_rms")}


def test_a_resumed_coupled_run_writes_what_the_uninterrupted_one_wrote(tmp_path):
    """Checkpoints every 5 of 12 steps; resumed from step 10 (the coupler's state, the fake
    fluid's time directory), particles.h5 and the .vtp series come out bit for bit the same."""
    from workflow.checkpoint import state as coupler_state
    from workflow.checkpoint.resume import Resume

    straight, straight_dir = _coupled(tmp_path, "straight")
    assert straight["status"] == "completed"
    summary, run_dir = _coupled(tmp_path, "resumed", every=5, keep=3)
    assert summary["checkpoint"]["step"] == 10
    assert [p.name for p in store.checkpoints(run_dir)] == ["step-00000005", "step-00000010"]
    shutil.copy(run_dir / "particles.h5", tmp_path / "before.h5")
    checkpoint, skipped = store.latest(run_dir)
    state, next_states = coupler_state.load(checkpoint.path)
    assert (state.step, state.rows) == (10, 10)
    resumed, _ = _coupled(tmp_path, "resumed", resume=Resume(checkpoint, state, next_states, ()), every=5)
    assert resumed["status"] == "completed" and resumed["steps"] == 12
    assert resumed["resumed_from"]["step"] == 10
    log = (run_dir / "logs" / "fake_fluid.log").read_text()
    assert "fake fluid: resumed after step 10" in log
    expected, got = _rows(straight_dir / "particles.h5"), _rows(run_dir / "particles.h5")
    for name in expected:
        np.testing.assert_array_equal(got[name], expected[name], err_msg=name)  # bit for bit
    pvd = (run_dir / "particles.pvd").read_text()
    assert pvd == (straight_dir / "particles.pvd").read_text().replace(str(straight_dir), str(run_dir))


# ------------------------------------------------------------------ progress


def test_progress_says_step_fraction_wall_eta_and_courant_and_logs_periodically(caplog):
    import logging

    from workflow.coupler import _ProgressLine

    bar = _ProgressLine(100, 1.0, enabled=False)
    bar.started = 0.0
    # 10 s of wall for 0.1 of 1.0 s simulated: 90 s to go
    assert bar.text(10, 0.1, 0.42, now=10.0) == (
        "step 10/100 (10.0 %)  t = 1.000e-01 s  wall 0m10s  ETA 1m30s  Co 0.42")
    resumed = _ProgressLine(None, 2.0, enabled=False, first_step=50, first_time=1.0)
    resumed.started = 0.0
    # adaptive (no step count): the fraction of the simulated time; the ETA from this launch's rate
    assert resumed.text(60, 1.5, 0.3, now=3600.0) == (
        "step 60 (75.0 %)  t = 1.500e+00 s  wall 1h00m00s  ETA 1h00m00s  Co 0.3")
    logged = _ProgressLine(100, 1.0, enabled=False, log_every=0.0)
    with caplog.at_level(logging.INFO, logger="workflow.coupler"):
        logged.update(5, 0.05, 0.2)
    assert any(r.getMessage().startswith("progress: step 5/100 (5.0 %)") for r in caplog.records)
    quiet = _ProgressLine(100, 1.0, enabled=False, log_every=3600.0)
    with caplog.at_level(logging.INFO, logger="workflow.coupler"):
        caplog.clear()
        quiet.update(6, 0.06, 0.2)
    assert not caplog.records  # within its 30 s (here an hour) nothing more is logged


def test_a_checkpoint_that_cannot_be_written_is_reported_and_the_run_goes_on(tmp_path):
    run_dir = tmp_path / "full"
    run_dir.mkdir()
    (run_dir / "checkpoints").write_text("a file where the directory should be\n")
    summary, _ = _coupled(tmp_path, "full", every=5)
    assert summary["status"] == "completed" and summary["steps"] == 12
    assert "checkpoint" not in summary
    errors = summary["checkpoint_errors"]
    assert [e.split(":")[0] for e in errors] == ["step 5", "step 10"]
    assert all("FileExistsError" in e or "NotADirectoryError" in e for e in errors)
