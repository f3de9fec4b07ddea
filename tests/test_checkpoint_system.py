"""Checkpoints and resume with the real programs (``-m system``): pimpleFoam with the IBM library,
YADE, and ``entrain run`` as a user starts it, stopped by SIGTERM or killed by SIGKILL.

Reference of every comparison: the same scene run uninterrupted. Tolerance: 1e-12 of the largest
magnitude of each dataset of particles.h5 (round-off: docs/reliability.md, "Resume"; measured 0,
the resumed runs give the uninterrupted bits). The YADE runs use the small settling sphere of
tests/test_failures.py (24^3 cells, ~0.1 s a step); the prescribed one ``moving-sphere``.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from test_failures import ENTRAIN, SETTLING, SMALL, last_fluid_step
from test_outputs import damage_chunk

from workflow.checkpoint import store

pytestmark = pytest.mark.system

DATASETS = ("time", "step", "time_step", "courant", "particles/position", "particles/velocity",
            "particles/angular_velocity", "particles/hydro_force", "particles/hydro_torque",
            "particles/slip_rms", "particles/probe_velocity")
ROUND_OFF = 1e-12
YADE_END = "run.end_time=0.008"  # 16 steps of 0.5 ms


def entrain(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    return subprocess.run([ENTRAIN, *args], capture_output=True, text=True, timeout=timeout)


def settling(out: Path, *overrides: str, options: tuple[str, ...] = ()) -> list[str]:
    argv = ["run", SETTLING, "--out", str(out), "--quiet", *options]
    for override in [*SMALL, *overrides]:
        argv += ["--set", override]
    return argv


def assert_same_history(got: Path, expected: Path) -> None:
    with h5py.File(got) as a, h5py.File(expected) as b:
        assert a["time"].shape == b["time"].shape
        for name in DATASETS:
            x, y = a[name][:], b[name][:]
            scale = np.nanmax(np.abs(y)) if np.isfinite(y).any() else 0.0
            np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=name)
            difference = np.nanmax(np.abs(x - y)) if x.size else 0.0
            # reference: the uninterrupted run; tolerance 1e-12 of the dataset's largest value
            assert difference <= ROUND_OFF * scale, f"{name}: {difference} against {scale}"


def as_killed(run_dir: Path) -> None:
    """A completed run's summary.json made to say ``running``, as a coupler killed by SIGKILL leaves
    it: a completed run is resumed only with a later end time (nothing of it is changed otherwise)."""
    summary = json.loads((run_dir / "summary.json").read_text())
    (run_dir / "summary.json").write_text(json.dumps(dict(summary, status="running")))


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> Path:
    """The small settling sphere (YADE) over 16 steps in one go."""
    out = tmp_path_factory.mktemp("uninterrupted") / "run"
    done = entrain(*settling(out, YADE_END))
    assert done.returncode == 0, done.stderr
    return out / "particles.h5"


@pytest.mark.parametrize("options", [(), ("--set", "run.adaptive_time_step=true"), ("--np", "2")],
                         ids=["fixed-step", "adaptive-step", "np2"])
def test_prescribed_motion_resumed_equals_the_run_in_one_go(tmp_path, options):
    """moving-sphere in one go with checkpoints every 3 steps; its particles.h5 kept, every
    checkpoint but step 3's removed and the run resumed from step 3 to the end. Adaptive: the
    fluid's clock and the step the library set come back exactly; --np 2: processor*/ and the
    library's state per rank."""
    import shutil

    run_dir = tmp_path / "run"
    straight = entrain("run", "moving-sphere", "--out", str(run_dir), "--quiet",
                       "--set", "run.checkpoint.every=3", *options)
    assert straight.returncode == 0, straight.stderr
    shutil.copy(run_dir / "particles.h5", tmp_path / "straight.h5")
    found = store.checkpoints(run_dir)
    assert [p.name for p in found[:2]] == ["step-00000003", "step-00000006"]
    for later in found[1:]:
        shutil.rmtree(later)
    completed = entrain("run", "--resume", str(run_dir))  # completed, its end time not extended
    assert completed.returncode == 2 and "and the run completed at 0.1 s" in completed.stderr
    as_killed(run_dir)
    np_options = options if options[:1] == ("--np",) else ()
    if not options:
        # a longer run would widen the prescribed path's uniform box: refused, nothing touched
        longer = entrain("run", "--resume", str(run_dir), "--set", "run.end_time=0.2")
        assert longer.returncode == 2
        assert longer.stderr.startswith("entrain: error: run.end_time: got 0.2, which changes the case")
        other_np = entrain("run", "--resume", str(run_dir), "--np", "2")
        assert other_np.returncode == 2
        assert other_np.stderr.strip() == ("entrain: error: --np: got 2; accepted: 1, the ranks of the "
                                           "checkpointed run")
    resumed = entrain("run", "--resume", str(run_dir), "--quiet", *np_options)
    assert resumed.returncode == 0, resumed.stderr
    assert "resuming moving-sphere from step-00000003" in resumed.stdout
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["resumed_from"]["step"] == 3
    log = (run_dir / "logs" / "pimpleFoam.log").read_text()
    assert "entrainIBM: resumed after step 3" in log
    assert_same_history(run_dir / "particles.h5", tmp_path / "straight.h5")


def test_yade_resumed_from_the_previous_checkpoint_when_the_last_is_corrupted(tmp_path, uninterrupted):
    """12 of the 16 steps, checkpoints at 4 and 8; step 8's pressure field truncated: the resume
    says so, starts from step 4, and ends where the uninterrupted run ended."""
    run_dir = tmp_path / "run"
    short = entrain(*settling(run_dir, "run.end_time=0.006", "run.checkpoint.every=4"))
    assert short.returncode == 0, short.stderr
    newest = store.checkpoints(run_dir)[-1]
    assert newest.name == "step-00000008"
    (field,) = newest.glob("fluid/*/p")
    os.truncate(field, field.stat().st_size // 2)
    resumed = entrain("run", "--resume", str(run_dir), "--set", YADE_END, "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert f"entrain: skipped checkpoint step-00000008: fluid/{field.parent.name}/p has" in resumed.stderr
    assert "resuming settling-sphere from step-00000004" in resumed.stdout
    yade_log = (run_dir / "logs" / "yade.log").read_text()
    assert "resumed after step 4" in yade_log
    assert_same_history(run_dir / "particles.h5", uninterrupted)


class Started:
    """``entrain run`` in its own session, as a user starts it."""

    def __init__(self, argv: list[str], output: Path) -> None:
        self.output = output
        with open(output, "wb") as out:
            self.process = subprocess.Popen([ENTRAIN, *argv], stdout=out, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, start_new_session=True)

    def wait_for_step(self, run_dir: Path, step: int, timeout: float = 120.0) -> None:
        deadline = time.monotonic() + timeout
        while last_fluid_step(run_dir) < step:
            assert self.process.poll() is None, self.output.read_text(errors="replace")
            assert time.monotonic() < deadline, f"no step {step} within {timeout} s"
            time.sleep(0.05)

    @classmethod
    def terminated_at(cls, argv: list[str], output: Path, run_dir: Path, step: int) -> None:
        """Start ``entrain ARGV``, send SIGTERM once ``run_dir`` has completed fluid step ``step``; it must
        exit 128 + SIGTERM within 60 s (its checkpoint written)."""
        started = cls(argv, output)
        try:
            started.wait_for_step(run_dir, step)
            started.process.send_signal(signal.SIGTERM)
            assert started.process.wait(60) == 128 + signal.SIGTERM
        finally:
            started.close()

    def close(self) -> None:
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()


def test_sigterm_checkpoints_at_the_next_step_boundary_and_resumes_to_the_same_end(tmp_path, uninterrupted):
    run_dir = tmp_path / "run"
    Started.terminated_at(settling(run_dir, YADE_END), tmp_path / "run.out", run_dir, 5)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["reason"].startswith("interrupted by SIGTERM at step ")
    step = summary["checkpoint"]["step"]
    assert 5 <= step < 16 and f"resumable from step-{step:08d}" in summary["reason"]
    checkpoint, skipped = store.latest(run_dir)
    assert checkpoint.step == step and skipped == []
    resumed = entrain("run", "--resume", str(run_dir), "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads((run_dir / "summary.json").read_text())["status"] == "completed"
    assert_same_history(run_dir / "particles.h5", uninterrupted)


def test_a_killed_coupler_resumes_from_its_last_checkpoint(tmp_path, uninterrupted):
    run_dir = tmp_path / "run"
    started = Started(settling(run_dir, YADE_END, "run.checkpoint.every=3"), tmp_path / "run.out")
    try:
        started.wait_for_step(run_dir, 9)
        started.process.send_signal(signal.SIGKILL)  # the coupler only: its programs get SIGTERM
        started.process.wait(10)
    finally:
        started.close()
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["status"] == "running"  # nothing of the clean-up ran
    checkpoint, _ = store.latest(run_dir)
    assert checkpoint is not None and checkpoint.step in (6, 9)
    time.sleep(1.0)  # the programs end on their parent-death signal
    # what a kill in the middle of a write can do: the open chunk (rows 0-255 of the scalar
    # datasets) unreadable; it comes back from the checkpoint. A chunk before it (rows 0-3 of
    # the positions, never rewritten) damaged as well: refused in one line, the file kept
    damage_chunk(run_dir / "particles.h5", "time", 0)
    shutil.copytree(run_dir, tmp_path / "copy")
    damage_chunk(tmp_path / "copy" / "particles.h5", "particles/position", 0)
    before = (tmp_path / "copy" / "particles.h5").read_bytes()
    refused = entrain("run", "--resume", str(tmp_path / "copy"), "--quiet")
    assert refused.returncode == 2
    (line,) = refused.stderr.strip().splitlines()
    assert line.startswith(f"entrain: error: --resume: got '{tmp_path / 'copy'}', whose particles.h5: its "
                           f"rows up to the checkpoint cannot be read (Can't synchronously read data")
    assert line.endswith(f"; accepted: a run directory whose particles.h5 holds the rows of "
                         f"{checkpoint.path.name} unharmed")
    assert (tmp_path / "copy" / "particles.h5").read_bytes() == before
    resumed = entrain("run", "--resume", str(run_dir), "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert f"from step-{checkpoint.step:08d}" in resumed.stdout
    assert_same_history(run_dir / "particles.h5", uninterrupted)


# (delta, tolerance as a fraction of the field's largest value): the cube-root delta resumes to
# round-off (measured 0); the van Driest delta does not (a state OpenFOAM neither writes nor
# rebuilds identically, docs/reliability.md): measured 0.7 % of max |U|, bounded at 2 %
LES_RESUME = [("cubeRootVol", ROUND_OFF), ("vanDriest", 0.02)]


@pytest.mark.parametrize("delta, tolerance", LES_RESUME)
def test_an_les_channel_resumed_ends_with_the_uninterrupted_fields(tmp_path, delta, tolerance):
    """channel-les (no spheres: backward, adaptive step, WALE) on 8 x 8 x 12 cells: resumed from
    step 5, its fields at the end are the uninterrupted run's (U_0 and phi_0 come back with the
    time directory; the library restores the clock and deltaT0): to round-off with the cube-root
    delta, within 2 % of the largest value with van Driest's."""
    import shutil

    from foamlib import FoamFieldFile

    run_dir = tmp_path / "run"
    sets = ["solver.les.model=WALE", f"solver.les.delta={delta}", "mesh.cells=[8, 8, 12]",
            "mesh.wall_stretching=4", "run.end_time=0.2", "run.average_from=null",
            "run.write_interval=0.2", "run.checkpoint.every=5"]
    argv = ["run", "channel-les", "--out", str(run_dir), "--quiet"]
    for override in sets:
        argv += ["--set", override]
    straight = entrain(*argv)
    assert straight.returncode == 0, straight.stderr
    shutil.copytree(run_dir / "case" / "0.2", tmp_path / "straight")
    for later in store.checkpoints(run_dir)[1:]:
        shutil.rmtree(later)
    as_killed(run_dir)
    resumed = entrain("run", "--resume", str(run_dir), "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert "resuming channel-les from step-00000005" in resumed.stdout
    for name in ("U", "p", "nut", "phi") if delta == "cubeRootVol" else ("U",):
        got = np.asarray(FoamFieldFile(run_dir / "case" / "0.2" / name).internal_field, dtype=float)
        expected = np.asarray(FoamFieldFile(tmp_path / "straight" / name).internal_field, dtype=float)
        # reference: the uninterrupted run; tolerance (LES_RESUME) of the field's largest value
        assert np.max(np.abs(got - expected)) <= tolerance * np.max(np.abs(expected)), name


def test_running_means_of_a_moving_sphere_resume_to_the_uninterrupted_ones(tmp_path):
    """moving-sphere with running means from 0.02 s (fieldAverage's UMean and the fluid moments
    the library keeps: fluidUMean, fluidUUMean, alphaSolidMean), checkpoints every 3 steps, resumed
    from step 3: the means of the last time are those of the run in one go, to 1e-12 of each
    field's largest value (fieldAverage reads its means back from the checkpoint's time; the
    library recomputes fluidU and fluidUU every step)."""
    import shutil

    from workflow.statistics import CaseFields, cell_geometry

    run_dir = tmp_path / "run"
    straight = entrain("run", "moving-sphere", "--out", str(run_dir), "--quiet",
                       "--set", "run.checkpoint.every=3", "--set", "run.average_from=0.02")
    assert straight.returncode == 0, straight.stderr
    names = {"UMean": 3, "alphaSolidMean": 1, "fluidUMean": 3, "fluidUUMean": 6}

    def last_means() -> dict[str, np.ndarray]:
        geometry = cell_geometry(run_dir / "case", tmp_path / "mesh", tmp_path / "logs")
        fields = CaseFields(run_dir / "case", geometry.cells)
        last = list(fields.times)[-1]
        assert fields.times[last] == pytest.approx(0.1)
        return {name: fields.read(last, name, n) for name, n in names.items()}

    expected = last_means()
    assert all(v is not None for v in expected.values()), [k for k, v in expected.items() if v is None]
    for later in store.checkpoints(run_dir)[1:]:
        shutil.rmtree(later)
    as_killed(run_dir)
    resumed = entrain("run", "--resume", str(run_dir), "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    got = last_means()
    for name, value in expected.items():
        np.testing.assert_allclose(got[name], value, rtol=0, atol=ROUND_OFF * np.abs(value).max(), err_msg=name)


def test_a_yade_run_resumed_after_its_release_equals_the_run_in_one_go(tmp_path):
    """The settling sphere held until 1 ms (2 steps), checkpointed at step 4 (after the release) and resumed to
    step 16: YADE answers the resume with the coupler's t(4) and the loaded, moving sphere (a client that took
    its holding from the input answered with the input's sphere at rest, then released it again)."""
    release = "run.release_time=0.001"
    whole = entrain(*settling(tmp_path / "whole", YADE_END, release))
    assert whole.returncode == 0, whole.stderr
    run_dir = tmp_path / "run"
    short = entrain(*settling(run_dir, "run.end_time=0.0025", "run.checkpoint.every=4", release))  # 5 steps
    assert short.returncode == 0, short.stderr
    resumed = entrain("run", "--resume", str(run_dir), "--set", YADE_END, "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    yade_log = (run_dir / "logs" / "yade.log").read_text()
    assert "resumed after step 4" in yade_log and "released" not in yade_log.split("resumed after step 4")[1]
    with h5py.File(run_dir / "particles.h5") as h:
        assert np.abs(h["particles/velocity"][5]).max() > 0  # moving after the resume (a falling sphere)
    assert_same_history(run_dir / "particles.h5", tmp_path / "whole" / "particles.h5")
