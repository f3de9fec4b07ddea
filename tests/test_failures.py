"""System tests of failure handling with the real programs: pimpleFoam and YADE, no fakes.

The brief: either program exiting non-zero, crashing, or silent past
``coupling.timeout`` makes the coupler stop the other, write ``summary.json``
with ``status: failed``, the reason and the failing program's log tail, exit
non-zero, keep ``particles.h5`` readable up to the last completed step, and
leave no process behind; killing YADE or pimpleFoam mid-run gives that
failure within 30 s.

Each failure test runs ``entrain run`` as a subprocess on a small version of
the settling-sphere scene (a 4 D box at 6 cells per diameter, 24^3 cells,
~0.1 s per fluid step on 2 cores; 400 steps planned, so the run is still
going when the test strikes), waits until pimpleFoam has logged a few steps,
then SIGKILLs or SIGSTOPs one program, found through /proc by its command
line and its working directory. The last test compares the socket and the
file transports on the same short coupled run.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from workflow.coupler import run_scene
from workflow.scene.derived import derive
from workflow.scene import load_scene

pytestmark = pytest.mark.system

SETTLING = str(Path(__file__).parent / "data" / "scenes" / "settling-sphere.yaml")
ENTRAIN = str(Path(sys.executable).with_name("entrain"))

SMALL = [
    "domain.min=[-0.02, -0.02, -0.02]",
    "domain.max=[0.02, 0.02, 0.02]",
    "mesh.cells_per_diameter=6",
]
"""24^3 cells: ~0.1 s per fluid step."""
LONG = ["run.end_time=0.2"]
"""400 steps, ~40 s: far longer than any test waits before it strikes."""

STEPS_BEFORE_STRIKE = 5
"""pimpleFoam has logged this fluid step when the test kills or stops a program."""
FAILURE_WITHIN_S = 30.0
"""The brief: the documented failure within 30 s of the kill."""
_STEP_LINE = re.compile(rb"entrainIBM: step (\d+) ")


# --------------------------------------------------------------------------- /proc


def _state(pid: int) -> str | None:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return None


def programs_of(run_dir: Path) -> dict[str, list[int]]:
    """Live (non-zombie) pimpleFoam, mpirun and YADE-client processes of the run in ``run_dir``.

    pimpleFoam and mpirun are recognised by their command line and their
    working directory, ``run_dir/case``; the YADE client by its script and its
    working directory, ``run_dir``.
    """
    run_dir, case_dir = str(run_dir), str(run_dir / "case")
    found: dict[str, list[int]] = {"pimpleFoam": [], "mpirun": [], "yade": []}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        pid = int(entry.name)
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
            cwd = os.readlink(entry / "cwd")
        except OSError:
            continue
        if _state(pid) in (None, "Z"):
            continue
        names = {os.path.basename(part.decode(errors="replace")) for part in argv if part}
        if cwd == case_dir and "pimpleFoam" in names:
            found["pimpleFoam"].append(pid)
        if cwd == case_dir and names & {"mpirun", "orterun", "prterun"}:
            found["mpirun"].append(pid)
        if cwd == run_dir and "entrain_yade_client.py" in names:
            found["yade"].append(pid)
    return found


def nothing_left_soon(run_dir: Path, within: float = 5.0) -> dict[str, list[int]]:
    """Poll /proc for up to ``within`` s; what is still running of the run (empty lists if none)."""
    deadline = time.monotonic() + within
    while True:
        left = programs_of(run_dir)
        if not any(left.values()) or time.monotonic() > deadline:
            return left
        time.sleep(0.05)


def _the_one(run_dir: Path, program: str) -> int:
    pids = programs_of(run_dir)[program]
    assert len(pids) == 1, f"expected one {program} process of {run_dir}, found {pids}"
    return pids[0]


# --------------------------------------------------------------------------- driving a run


def last_fluid_step(run_dir: Path) -> int:
    """The last step pimpleFoam has summed forces for (``entrainIBM: step N`` in its log)."""
    try:
        text = (run_dir / "logs" / "pimpleFoam.log").read_bytes()
    except FileNotFoundError:
        return 0
    steps = _STEP_LINE.findall(text)
    return int(steps[-1]) if steps else 0


class CliRun:
    """``entrain run`` on the small settling sphere, in its own session, as a user would start it."""

    def __init__(self, run_dir: Path, *overrides: str, options: tuple[str, ...] = ()) -> None:
        self.run_dir = run_dir
        argv = [ENTRAIN, "run", SETTLING, "--out", str(run_dir), *options]
        for override in [*SMALL, *LONG, *overrides]:
            argv += ["--set", override]
        self.output = run_dir.with_name(run_dir.name + ".out")
        with open(self.output, "wb") as out:
            self.process = subprocess.Popen(
                argv, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                start_new_session=True,
            )

    def wait_for_step(self, step: int, timeout: float = 90.0) -> int:
        """Wait until pimpleFoam has logged ``step``; the step it has logged by then."""
        deadline = time.monotonic() + timeout
        while True:
            seen = last_fluid_step(self.run_dir)
            if seen >= step:
                return seen
            assert self.process.poll() is None, (
                f"entrain run exited ({self.process.returncode}) before step {step}:\n"
                + self.output.read_text(errors="replace")
            )
            assert time.monotonic() < deadline, f"no step {step} within {timeout} s"
            time.sleep(0.05)

    def wait(self, timeout: float) -> int | None:
        try:
            return self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def kill(self) -> None:
        """End the CLI's session (the test's clean-up; the programs it started have their own)."""
        if self.process.poll() is None:
            try:
                os.killpg(self.process.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.process.wait()

    def summary(self) -> dict:
        return json.loads((self.run_dir / "summary.json").read_text())


@pytest.fixture
def cli_run(tmp_path):
    """Start ``entrain run``; whatever happens, nothing of it outlives the test."""
    started: list[CliRun] = []

    def start(*overrides: str) -> CliRun:
        run = CliRun(tmp_path / "run", *overrides)
        started.append(run)
        return run

    yield start
    for run in started:
        run.kill()
        for pids in programs_of(run.run_dir).values():
            for pid in pids:
                for signum in (signal.SIGCONT, signal.SIGKILL):
                    try:
                        os.kill(pid, signum)
                    except ProcessLookupError:
                        pass


def strike_and_time(run: CliRun, program: str, signum: int) -> tuple[int, int, float]:
    """Wait for a few fluid steps, signal ``program``; (rows completed before, exit code, seconds).

    When pimpleFoam logs the forces of step k it has received STATES(k), which
    the coupler sends only after it has appended row k − 1 to particles.h5:
    at least k − 1 rows are complete at the strike.
    """
    run.wait_for_step(STEPS_BEFORE_STRIKE)
    pid = _the_one(run.run_dir, program)
    seen = last_fluid_step(run.run_dir)
    os.kill(pid, signum)
    struck = time.monotonic()
    code = run.wait(timeout=60.0)
    elapsed = time.monotonic() - struck
    assert code is not None, f"entrain run still running 60 s after {signal.Signals(signum).name} to {program}"
    print(f"\n{program} {signal.Signals(signum).name} at fluid step {seen}: entrain run exited "
          f"{code} after {elapsed:.2f} s")
    return seen - 1, code, elapsed


def assert_failed_run(run: CliRun, code: int, elapsed: float, rows_before: int) -> dict:
    """What every failure must leave: exit 1, summary, log tail, a readable history, no process."""
    assert code == 1, run.output.read_text(errors="replace")  # RUN_FAILED (workflow/cli.py)
    assert elapsed < FAILURE_WITHIN_S
    summary = run.summary()
    assert summary["status"] == "failed"
    assert summary["log_tail"], summary
    left = nothing_left_soon(run.run_dir)
    assert not any(left.values()), f"left running: {left}"

    with h5py.File(run.run_dir / "particles.h5", "r") as history:
        steps = history["step"][:]
        rows = {name: history[name][:] for name in (
            "time", "particles/position", "particles/velocity", "particles/angular_velocity",
            "particles/hydro_force", "particles/hydro_torque", "particles/slip_rms")}
    assert len(steps) >= rows_before >= STEPS_BEFORE_STRIKE - 1
    assert len(steps) == summary["steps"]
    np.testing.assert_array_equal(steps, np.arange(1, len(steps) + 1))
    for name, values in rows.items():
        assert len(values) == len(steps), name
        assert np.isfinite(values).all(), name
    # no socket or exchange directory left behind either (docs/outputs.md)
    assert not (run.run_dir / "entrain.sock").exists() and not (run.run_dir / "exchange").exists()
    return summary


# --------------------------------------------------------------------------- crashes and hangs


def test_killed_pimplefoam_fails_the_run_naming_it_and_stops_yade(cli_run):
    run = cli_run()
    rows_before, code, elapsed = strike_and_time(run, "pimpleFoam", signal.SIGKILL)
    summary = assert_failed_run(run, code, elapsed, rows_before)
    assert summary["reason"].startswith("pimpleFoam was killed by SIGKILL"), summary["reason"]
    assert "entrainIBM: step" in summary["log_tail"]  # pimpleFoam's log, not YADE's
    # the coupler stopped YADE: it got STOP, or it was ended by the coupler
    yade_log = (run.run_dir / "logs" / "yade.log").read_text()
    assert "STOP after step" in yade_log or "yade stopped by entrain" in yade_log, yade_log[-2000:]


def test_killed_yade_fails_the_run_naming_it_and_stops_pimplefoam(cli_run):
    run = cli_run()
    rows_before, code, elapsed = strike_and_time(run, "yade", signal.SIGKILL)
    summary = assert_failed_run(run, code, elapsed, rows_before)
    assert summary["reason"].startswith("yade was killed by SIGKILL"), summary["reason"]
    assert "[entrain-yade]" in summary["log_tail"]  # YADE's log, not pimpleFoam's
    assert "entrainIBM" not in summary["log_tail"]
    # the coupler stopped pimpleFoam: the library got STOP, or the coupler ended it
    fluid_log = (run.run_dir / "logs" / "pimpleFoam.log").read_text()
    assert ("the coupler sent STOP" in fluid_log
            or "pimpleFoam stopped by entrain" in fluid_log), fluid_log[-2000:]


def test_stopped_pimplefoam_times_out_naming_it_and_stops_yade(cli_run):
    # After the timeout the coupler spends ~3 s ending the stopped solver
    # (STOP, 1 s, SIGTERM, which a stopped process does not act on,
    # processes.STOP_GRACE_S = 2 s, SIGKILL) before it turns to YADE, whose own
    # wait is 2 x coupling.timeout; 8 s leaves YADE ample time to get STOP.
    timeout = 8.0
    run = cli_run(f"coupling.timeout={timeout:g}")
    # SIGSTOP: pimpleFoam hangs, silent, alive; the fixture SIGCONTs and SIGKILLs what is left
    rows_before, code, elapsed = strike_and_time(run, "pimpleFoam", signal.SIGSTOP)
    summary = assert_failed_run(run, code, elapsed, rows_before)
    reason = summary["reason"]
    assert re.match(rf"^pimpleFoam sent no FORCES\(\d+\) within {timeout:g} s \(coupling.timeout\)",
                    reason), reason
    # the timeout is the coupler's: it cannot fire before coupling.timeout has passed
    assert elapsed >= timeout
    assert "entrainIBM: step" in summary["log_tail"]  # pimpleFoam's log
    assert "[entrain] pimpleFoam stopped by entrain" in (run.run_dir / "logs" / "pimpleFoam.log").read_text()
    yade_log = (run.run_dir / "logs" / "yade.log").read_text()
    assert "STOP after step" in yade_log, yade_log[-2000:]  # stopped by the coupler, not by its own wait


# --------------------------------------------------------------------------- transports


def test_socket_and_file_transports_give_the_same_yade_trajectory(tmp_path):
    trajectories = {}
    for transport in ("socket", "file"):
        scene = load_scene(SETTLING, [*SMALL, "run.end_time=0.005", f"coupling.transport={transport}"])
        derived = derive(scene)
        run_dir = tmp_path / transport
        summary = run_scene(scene, run_dir, progress=False, derived=derived)
        assert summary["status"] == "completed", summary["reason"]
        assert summary["transport"] == ("socket/unix" if transport == "socket" else "file")
        with h5py.File(run_dir / "particles.h5", "r") as history:
            trajectories[transport] = {
                "position": history["particles/position"][:],
                "velocity": history["particles/velocity"][:],
            }
    socket_run, file_run = trajectories["socket"], trajectories["file"]
    assert socket_run["position"].shape == (10, 1, 3)
    # the sphere really moved (the comparison is not of two rests)
    assert socket_run["velocity"][-1, 0, 2] < 0
    # Both transports carry binary float64 and nothing else differs, so the
    # trajectories should be bit-identical; asserted to round-off (rtol 1e-12).
    for name in ("position", "velocity"):
        np.testing.assert_allclose(file_run[name], socket_run[name], rtol=1e-12, atol=0)
    print("\nbit-identical:", all(np.array_equal(file_run[n], socket_run[n]) for n in ("position", "velocity")))
