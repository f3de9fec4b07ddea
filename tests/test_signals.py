"""Fault injection: signals to the coupler and its death; no child outlives it (issue 9).

Fast tests (fakes, small Python children) pin the logic: the parent-death
signal armed in every child and its race check, the deferral of SIGINT and
SIGTERM once clean-up has begun, a signal held across a program's start, and
the exit codes 128 + signum. The system tests (``-m system``) run
``entrain run`` as a user would, on the small settling sphere of
tests/test_failures.py (pimpleFoam + YADE, 24^3 cells, ~0.1 s per step), and
strike it: SIGKILL of the coupler on every transport and with --np 2, two
SIGINTs or SIGTERMs with the second inside the clean-up, and an interrupt
while blockMesh runs and while YADE starts.

A run's processes are found through /proc by their working directory: every
program entrain starts runs in the run directory or its ``case/``
(blockMesh, decomposePar, mpirun and its ranks, pimpleFoam, the YADE client).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import types
from pathlib import Path

import pytest
from click.testing import CliRunner
from fakes.participants import FakeFluid, stand_in_scene
from test_coupler import InterruptedAt, assert_nothing_left
from test_failures import CliRun, last_fluid_step
from test_processes import gone_soon, python, running

from adapters.base import ParticleParticipant
from adapters.prescribed import PrescribedMotion
from workflow import cli as cli_module
from workflow import processes
from workflow.coupler import run_scene

SIGINT, SIGTERM = signal.SIGINT, signal.SIGTERM
NOTHING_LEFT_WITHIN_S = 10.0
"""The brief: no process of the run left 10 s after the coupler's SIGKILL."""
SLEEPER = python("import time; time.sleep(60)")


def wait_for(condition, timeout: float, what: str, poll: float = 0.01):
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        assert time.monotonic() < deadline, f"no {what} within {timeout} s"
        time.sleep(poll)


def signal_later(seconds: float, *signums: int) -> threading.Timer:
    """Send ``signums`` to this process after ``seconds``, as a user at a terminal would."""

    def send() -> None:
        for signum in signums:
            os.kill(os.getpid(), signum)

    timer = threading.Timer(seconds, send)
    timer.start()
    return timer


# --------------------------------------------------------------------------- parent death


_PR_GET_PDEATHSIG = 2
REPORT_PDEATHSIG = (
    "import ctypes, os\n"
    "value = ctypes.c_int(-1)\n"
    f"ctypes.CDLL(None).prctl({_PR_GET_PDEATHSIG}, ctypes.byref(value), 0, 0, 0)\n"
    "print(value.value, os.environ.get('ENTRAIN_COUPLER_PID'), os.getppid())\n"
)


def test_parent_death_signal_is_armed_in_every_program(tmp_path):
    program = processes.Program("probe", python(REPORT_PDEATHSIG), tmp_path, tmp_path / "probe.log").start()
    assert program.wait(10) == 0, program.log_tail()
    armed, coupler, parent = program.log_tail().split()
    assert int(armed) == processes.PARENT_DEATH_SIGNAL == SIGTERM
    assert int(coupler) == int(parent) == os.getpid()


def test_parent_death_signal_reaches_run_to_completion_programs_too(tmp_path):
    # blockMesh and decomposePar go through run_to_completion: the same Program.start
    program = processes.run_to_completion("blockMesh", python(REPORT_PDEATHSIG), tmp_path, tmp_path)
    assert int(program.log_tail().split()[0]) == SIGTERM


def test_child_of_a_coupler_that_died_before_exec_exits_at_once(tmp_path):
    # The race: the coupler dies between fork and prctl, the child is re-parented
    # and the parent-death signal would never come. The check sees a parent pid
    # that is not the coupler's and exits before exec: the program never runs.
    marker = tmp_path / "ran"
    not_our_parent = os.getpid() + 1_000_000  # beyond pid_max's default: no process has it
    child = subprocess.Popen(
        python(f"open({str(marker)!r}, 'w').write('ran')"),
        preexec_fn=processes._die_with(not_our_parent),
    )
    assert child.wait(10) == 128 + SIGTERM
    assert not marker.exists()


STAND_IN_COUPLER = """
import sys, time
from pathlib import Path
from workflow import processes
with processes.supervised():
    program = processes.Program("sleeper", [sys.executable, "-c", "import time; time.sleep(60)"],
                                Path(sys.argv[1]), Path(sys.argv[1]) / "sleeper.log").start()
    print(program.pid, flush=True)
    time.sleep(60)
"""


def test_sigkill_of_the_coupler_stops_its_children_within_a_second(tmp_path):
    coupler = subprocess.Popen(
        [sys.executable, "-c", STAND_IN_COUPLER, str(tmp_path)],
        stdout=subprocess.PIPE, text=True, cwd=Path(__file__).parents[1],
    )
    try:
        child = int(coupler.stdout.readline())
        assert running(child)
        started = time.monotonic()
        coupler.kill()  # SIGKILL: no handler, no atexit, no clean-up of its own
        coupler.wait()
        assert gone_soon(child, within=NOTHING_LEFT_WITHIN_S)
        # measured: 1-20 ms; the kernel sends the signal as the coupler exits
        assert time.monotonic() - started < 1.0
    finally:
        coupler.kill()


# The YADE client's own watch, without the parent-death signal: a stand-in
# coupler starts it with plain subprocess (no prctl) and is SIGKILLed.
WATCHED_CLIENT = """
import os, subprocess, sys
client = subprocess.Popen([sys.argv[1], "-c", (
    "import os, sys, time; sys.path.insert(0, sys.argv[1]); import entrain_yade_client as c; "
    "c.watch_parent(c.coupler_pid(), poll_s=0.1); time.sleep(60)"), sys.argv[2]],
    env={**os.environ, "ENTRAIN_COUPLER_PID": str(os.getpid())}, stderr=open(sys.argv[3], "w"))
print(client.pid, flush=True)
client.wait()
"""


def test_yade_client_exits_when_its_coupler_is_gone_even_without_the_death_signal(tmp_path):
    from workflow.paths import YADE_PYTHON, yade_client

    log = tmp_path / "client.log"
    coupler = subprocess.Popen(
        [sys.executable, "-c", WATCHED_CLIENT, YADE_PYTHON, str(yade_client().parent), str(log)],
        stdout=subprocess.PIPE, text=True,
    )
    try:
        client = int(coupler.stdout.readline())
        time.sleep(0.5)  # imports done, the watch running
        assert running(client), log.read_text()
        coupler.kill()
        coupler.wait()
        # the watch polls every 0.1 s here (PARENT_POLL_S = 0.5 s in a run)
        assert gone_soon(client, within=3.0), log.read_text()
        assert "is gone; exiting" in log.read_text()
    finally:
        coupler.kill()


# --------------------------------------------------------------------------- deferral


def test_signals_during_cleanup_are_deferred_and_the_first_is_raised_after_it(tmp_path):
    steps = []
    with pytest.raises(processes.Interrupted) as caught:
        with processes.supervised(grace=1.0) as supervision:
            program = processes.Program("sleeper", SLEEPER, tmp_path, tmp_path / "s.log").start()
            try:
                os.kill(os.getpid(), SIGINT)
                time.sleep(5)  # the handler raises before this ends
            except KeyboardInterrupt:
                for _ in range(10):  # any number of Ctrl-C and SIGTERM: recorded, not raised
                    os.kill(os.getpid(), SIGTERM)
                    os.kill(os.getpid(), SIGINT)
                    time.sleep(0.01)
                steps.append("clean-up ran to its end")
    assert steps == ["clean-up ran to its end"]
    assert caught.value.signum == SIGINT and caught.value.exit_code == 130
    assert supervision.signals[0] == SIGINT and len(supervision.signals) >= 2
    assert not program.alive() and gone_soon(program.pid)


def test_deferring_set_by_the_cleanup_records_a_sigterm_and_raises_it_at_the_end(tmp_path):
    reached = []
    with pytest.raises(processes.Interrupted) as caught:
        with processes.supervised(grace=1.0) as supervision:
            supervision.deferring = True  # what the coupler does first in its clean-up
            os.kill(os.getpid(), SIGTERM)
            time.sleep(0.2)
            reached.append(True)
    assert reached == [True]
    assert caught.value.signum == SIGTERM and caught.value.exit_code == 143
    assert supervision.signals == [SIGTERM]


def test_handlers_are_restored_after_an_interrupted_block():
    before = signal.getsignal(SIGINT), signal.getsignal(SIGTERM)
    with pytest.raises(processes.Interrupted):
        with processes.supervised():
            os.kill(os.getpid(), SIGTERM)
            time.sleep(5)
    assert (signal.getsignal(SIGINT), signal.getsignal(SIGTERM)) == before


def test_signal_during_a_program_start_is_held_until_it_is_registered(tmp_path, monkeypatch):
    # A Ctrl-C that lands right after the fork, before the Program is registered,
    # would leave the child outside every supervision; it is held until then.
    real_popen = subprocess.Popen

    def popen_then_ctrl_c(*args, **kwargs):
        child = real_popen(*args, **kwargs)
        os.kill(os.getpid(), SIGINT)
        time.sleep(0.1)  # the handler has run by now
        return child

    with pytest.raises(processes.Interrupted):
        with processes.supervised(grace=1.0) as supervision:
            monkeypatch.setattr(processes.subprocess, "Popen", popen_then_ctrl_c)
            program = processes.Program("sleeper", SLEEPER, tmp_path, tmp_path / "s.log")
            try:
                program.start()
            finally:
                monkeypatch.undo()
    assert supervision.programs == [program]
    assert not program.alive() and gone_soon(program.pid)


def test_interrupted_meshing_stops_the_mesher_before_the_interrupt_goes_on(tmp_path):
    with pytest.raises(processes.Interrupted):
        with processes.supervised():
            signal_later(0.3, SIGINT)
            processes.run_to_completion("blockMesh", SLEEPER, tmp_path, tmp_path, timeout=30)
    log = (tmp_path / "blockMesh.log").read_text()
    assert "[entrain] blockMesh stopped by entrain: interrupted by SIGINT (Ctrl-C)" in log


# --------------------------------------------------------------------------- the coupler, with fakes


class SlowStopFluid(FakeFluid):
    """The fake fluid, whose stop() is slow and is hit by more signals while it runs."""

    def __init__(self, scene, derived, signums, *options):
        super().__init__(scene, derived, *options)
        self.signums = signums

    def stop(self):
        for signum in self.signums:
            os.kill(os.getpid(), signum)
            time.sleep(0.05)  # each one reaches the handler inside the stop
        time.sleep(0.3)
        super().stop()


class RecordedStop(InterruptedAt):
    """Prescribed motion interrupted at a step, recording that its own stop ran."""

    stopped = False

    def stop(self):
        self.stopped = True
        super().stop()


def run_with(tmp_path, fluid_class, particles, *args, **scene_options):
    scene, derived = stand_in_scene(**scene_options)
    pid_file = tmp_path / "pids"
    fluid = fluid_class(scene, derived, *args, "--pid-file", str(pid_file))
    return run_scene(scene, tmp_path / "run", fluid=fluid, particles=particles, progress=False,
                     derived=derived)


def summary_of(tmp_path) -> dict:
    return json.loads((tmp_path / "run" / "summary.json").read_text())


@pytest.mark.parametrize(("first", "code"), [(SIGINT, 130), (SIGTERM, 143)], ids=["sigint", "sigterm"])
def test_second_signal_in_a_slow_cleanup_skips_no_stop_and_the_summary_says_interrupted(tmp_path, first, code):
    scene, derived = stand_in_scene()
    particles = RecordedStop(derived.particles, 1e-3, step=3, signum=first)
    started = time.monotonic()
    with pytest.raises(processes.Interrupted) as caught:
        run_with(tmp_path, SlowStopFluid, particles, [first, SIGINT, SIGTERM, SIGINT])
    assert time.monotonic() - started < 10
    assert caught.value.signum == first and caught.value.exit_code == code
    summary = summary_of(tmp_path)
    name = "SIGINT (Ctrl-C)" if first == SIGINT else "SIGTERM"
    # the first signal (at step 3, in the loop): a checkpoint of step 4, sealed after step 5, then the stop
    assert summary["status"] == "interrupted"
    assert summary["reason"].startswith(f"interrupted by {name} at step 5; resumable from step-00000004")
    assert particles.stopped  # the stop after the slow one ran
    log = (tmp_path / "run" / "logs" / "fake_fluid.log").read_text()
    assert "STOP received before step 6" in log  # the slow stop itself went through
    assert_nothing_left(tmp_path / "pids")


def test_ctrl_c_in_the_cleanup_of_a_failed_run_keeps_failed_and_is_raised(tmp_path):
    scene, derived = stand_in_scene()
    with pytest.raises(processes.Interrupted) as caught:
        run_with(tmp_path, SlowStopFluid, PrescribedMotion(derived.particles, 1e-3), [SIGINT], "--crash-at", "4")
    assert caught.value.signum == SIGINT
    summary = summary_of(tmp_path)
    assert summary["status"] == "failed"  # what ended the run came first
    assert summary["reason"].startswith("fake_fluid failed (exit 3)")
    assert_nothing_left(tmp_path / "pids")


def test_ctrl_c_in_the_cleanup_of_a_completed_run_keeps_completed_and_is_raised(tmp_path):
    scene, derived = stand_in_scene()
    with pytest.raises(processes.Interrupted):
        run_with(tmp_path, SlowStopFluid, PrescribedMotion(derived.particles, 1e-3), [SIGINT])
    summary = summary_of(tmp_path)
    assert (summary["status"], summary["steps"]) == ("completed", 12)
    assert_nothing_left(tmp_path / "pids")


class MeshingFluid(FakeFluid):
    """The fake fluid whose prepare() meshes with a slow stand-in for blockMesh."""

    def prepare(self, run_dir):
        super().prepare(run_dir)
        processes.run_to_completion("blockMesh", SLEEPER, self.case_dir, self.log_dir, timeout=30)


class SlowStartParticles(PrescribedMotion):
    """Particles whose start() launches a program and waits for it, as YADE's does for HELLO."""

    def start(self):
        self.program = processes.Program("yade", SLEEPER, Path.cwd(), self.log_path).start()
        self.program.wait(30)

    def stop(self):
        self.program.stop(reason="the coupler stopped the run")


@pytest.mark.parametrize("signum", [SIGINT, SIGTERM], ids=["sigint", "sigterm"])
def test_interrupt_while_meshing_leaves_nothing_and_interrupted(tmp_path, signum):
    scene, derived = stand_in_scene()
    signal_later(0.5, signum)
    with pytest.raises(processes.Interrupted) as caught:
        run_with(tmp_path, MeshingFluid, PrescribedMotion(derived.particles, 1e-3))
    assert caught.value.signum == signum
    summary = summary_of(tmp_path)
    assert summary["status"] == "interrupted"
    assert summary["reason"].endswith("while starting (meshing, launching the participants; before step 1)")
    log = (tmp_path / "run" / "logs" / "blockMesh.log").read_text()
    assert "[entrain] blockMesh stopped by entrain: interrupted by SIG" in log
    assert not (tmp_path / "pids").exists()  # the fluid itself never started


def test_interrupt_while_the_particle_code_starts_leaves_nothing_and_interrupted(tmp_path):
    scene, derived = stand_in_scene()
    particles = SlowStartParticles(derived.particles, 1e-3)
    particles.log_path = tmp_path / "yade.log"
    signal_later(0.5, SIGTERM, SIGINT)
    with pytest.raises(processes.Interrupted):
        run_with(tmp_path, FakeFluid, particles)
    assert summary_of(tmp_path)["status"] == "interrupted"
    assert not particles.program.alive() and gone_soon(particles.program.pid)
    assert "yade stopped by entrain" in particles.log_path.read_text()


# --------------------------------------------------------------------------- exit codes


@pytest.mark.parametrize(("error", "code"), [
    (processes.Interrupted(SIGINT), 130),
    (processes.Interrupted(SIGTERM), 143),
    (KeyboardInterrupt(), 130),
], ids=["sigint", "sigterm", "keyboard-interrupt"])
def test_an_interrupted_command_exits_128_plus_the_signal(error, code, capsys):
    group = cli_module._EntrainGroup(name="entrain")

    @group.command()
    def stand_in() -> None:
        raise error

    with pytest.raises(SystemExit) as exited:
        group.main(["stand-in"])
    assert exited.value.code == code
    lines = [line for line in capsys.readouterr().err.splitlines() if line]
    assert lines == [f"entrain: error: {str(error) or 'interrupted by SIGINT (Ctrl-C)'}"]


@pytest.mark.parametrize(("signum", "code"), [(SIGINT, 130), (SIGTERM, 143)], ids=["sigint", "sigterm"])
def test_interrupted_run_exits_128_plus_the_signal_naming_its_summary(tmp_path, monkeypatch, signum, code):
    module = types.ModuleType("workflow.coupler")

    def run_scene(scene, run_dir, n_procs=1, **_):  # what the coupler leaves: a summary, then the raise
        reason = f"interrupted by {signal.Signals(signum).name} at step 7"
        (Path(run_dir) / "summary.json").write_text(json.dumps({"status": "interrupted", "reason": reason}))
        raise processes.Interrupted(signum)

    module.run_scene = run_scene
    monkeypatch.setitem(sys.modules, "workflow.coupler", module)
    out = tmp_path / "run"
    result = CliRunner().invoke(cli_module.cli, ["run", "fixed-sphere-re20", "--out", str(out)])
    assert result.exit_code == code, (result.stdout, result.stderr)
    lines = [line for line in result.stderr.splitlines() if line]
    assert lines == [f"entrain: error: interrupted by {signal.Signals(signum).name} at step 7 "
                     f"(see {out / 'summary.json'})"]


# --------------------------------------------------------------------------- the real programs


def processes_under(run_dir: Path) -> dict[int, str]:
    """Live (non-zombie) processes whose working directory is ``run_dir`` or below: pid → name."""
    found = {}
    root = str(run_dir)
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cwd = os.readlink(entry / "cwd")
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
            name = (entry / "comm").read_text().strip()
        except (OSError, IndexError):
            continue
        if state != "Z" and (cwd == root or cwd.startswith(root + os.sep)):
            found[int(entry.name)] = name
    return found


def nothing_left_within(run_dir: Path, seconds: float) -> tuple[dict[int, str], float]:
    """Poll until no process of the run is left, at most ``seconds``: (what is left, seconds taken)."""
    started = time.monotonic()
    while True:
        left = processes_under(run_dir)
        elapsed = time.monotonic() - started
        if not left or elapsed > seconds:
            return left, elapsed
        time.sleep(0.05)


@pytest.fixture
def cli_run(tmp_path):
    """Start ``entrain run`` on the small settling sphere; nothing of it outlives the test."""
    started: list[CliRun] = []

    def start(*overrides: str, np: int = 1) -> CliRun:
        run = CliRun(tmp_path / "run", *overrides, options=("--np", str(np)) if np > 1 else ())
        started.append(run)
        return run

    yield start
    for run in started:
        run.kill()
        for pid in processes_under(run.run_dir):
            for signum in (signal.SIGCONT, signal.SIGKILL):
                try:
                    os.kill(pid, signum)
                except ProcessLookupError:
                    pass


def coupler_log(run: CliRun) -> str:
    try:
        return (run.run_dir / "logs" / "coupler.log").read_text()
    except FileNotFoundError:
        return ""


@pytest.mark.system
@pytest.mark.parametrize(("transport", "np"), [("socket", 1), ("file", 1), ("socket", 2)],
                         ids=["socket", "file", "socket-np2"])
def test_sigkill_of_the_coupler_leaves_no_process_of_the_run_within_10_s(cli_run, transport, np):
    run = cli_run(f"coupling.transport={transport}", np=np)
    run.wait_for_step(3)
    before = processes_under(run.run_dir)
    names = sorted(before.values())
    assert names.count("pimpleFoam") == np and "python3" in names, before  # the YADE client
    os.kill(run.process.pid, signal.SIGKILL)
    left, elapsed = nothing_left_within(run.run_dir, NOTHING_LEFT_WITHIN_S)
    print(f"\n{transport} np {np}: {sorted(before.values())} gone {elapsed:.2f} s after SIGKILL")
    assert not left, f"left running {NOTHING_LEFT_WITHIN_S} s after the coupler's SIGKILL: {left}"


@pytest.mark.system
@pytest.mark.parametrize(("signum", "code"), [(SIGINT, 130), (SIGTERM, 143)], ids=["sigint", "sigterm"])
def test_two_signals_the_second_inside_the_cleanup_give_interrupted(cli_run, signum, code):
    run = cli_run()
    run.wait_for_step(3)
    os.kill(run.process.pid, signum)
    struck = time.monotonic()
    # the coupler logs the interruption as the first thing of its clean-up; the
    # second signal lands while it stops pimpleFoam and YADE (~0.5 s, measured)
    wait_for(lambda: "run interrupted" in coupler_log(run), 10, "clean-up", poll=0.002)
    os.kill(run.process.pid, signum)
    second = time.monotonic()
    assert run.wait(30) == code, run.output.read_text()
    ended = time.monotonic()
    print(f"\n{signal.Signals(signum).name} twice: exit {ended - struck:.2f} s after the first, "
          f"{ended - second:.2f} s after the second")
    # the deferred wait is bounded by the stops' graces: at most ~7 s (docs/architecture.md)
    assert ended - second < 8.0
    summary = run.summary()
    name = signal.Signals(signum).name
    assert summary["status"] == "interrupted"
    assert summary["reason"].startswith(f"interrupted by {name}"), summary["reason"]
    output = run.output.read_text()
    assert f"entrain: error: interrupted by {name}" in output
    assert f"entrain: {name} received while stopping the programs" in output  # it was deferred
    left, _ = nothing_left_within(run.run_dir, 2.0)
    assert not left, left


@pytest.mark.system
def test_interrupt_during_blockmesh_leaves_nothing_and_interrupted(cli_run):
    # 80^3 cells: blockMesh runs ~2 s, long enough to be struck
    run = cli_run("mesh.cells_per_diameter=20")

    def blockmesh_running():
        assert run.process.poll() is None, run.output.read_text()
        return any(name == "blockMesh" for name in processes_under(run.run_dir).values())

    wait_for(blockmesh_running, 60, "blockMesh")
    os.kill(run.process.pid, SIGINT)
    assert run.wait(30) == 130, run.output.read_text()
    summary = run.summary()
    assert summary["status"] == "interrupted"
    assert "before step 1" in summary["reason"]
    assert "blockMesh stopped by entrain: interrupted by SIGINT" in (
        run.run_dir / "logs" / "blockMesh.log").read_text()
    left, _ = nothing_left_within(run.run_dir, 2.0)
    assert not left, left


@pytest.mark.system
def test_interrupt_during_yade_start_leaves_nothing_and_interrupted(cli_run):
    run = cli_run()
    yade_log = run.run_dir / "logs" / "yade.log"
    def yade_starting():  # its log is created just before the client starts
        assert run.process.poll() is None, run.output.read_text()
        return yade_log.exists()

    wait_for(yade_starting, 60, "YADE start", poll=0.005)
    os.kill(run.process.pid, SIGTERM)
    assert run.wait(30) == 143, run.output.read_text()
    summary = run.summary()
    assert summary["status"] == "interrupted"
    assert summary["reason"].startswith("interrupted by SIGTERM while starting"), summary["reason"]
    assert last_fluid_step(run.run_dir) == 0 and not (run.run_dir / "logs" / "pimpleFoam.log").exists()
    left, _ = nothing_left_within(run.run_dir, 2.0)
    assert not left, left
