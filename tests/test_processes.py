"""Unit tests of workflow/processes.py with small Python child programs."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from workflow import processes
from workflow.errors import ProgramFailed


def running(pid: int) -> bool:
    """Whether ``pid`` is a live process (a zombie awaiting its reaper counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state != "Z"


def gone_soon(pid: int, within: float = 3.0) -> bool:
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        if not running(pid):
            return True
        time.sleep(0.02)
    return False


def python(code: str) -> list[str]:
    return [sys.executable, "-c", code]


def test_run_to_completion_logs_stdout_and_stderr(tmp_path):
    program = processes.run_to_completion(
        "hello", python("import sys; print('out'); print('err', file=sys.stderr)"),
        tmp_path, tmp_path / "logs",
    )
    assert program.returncode == 0
    text = (tmp_path / "logs" / "hello.log").read_text()
    assert "out" in text and "err" in text


def test_failure_raises_program_failed_with_the_log_tail(tmp_path):
    code = "import sys\nfor i in range(50): print('line', i)\nsys.exit('boom: mesh is inverted')"
    with pytest.raises(ProgramFailed) as caught:
        processes.run_to_completion("blockMesh", python(code), tmp_path, tmp_path / "logs")
    failed = caught.value
    assert isinstance(failed, subprocess.CalledProcessError)
    assert failed.program == "blockMesh" and failed.returncode == 1
    assert failed.log_path == tmp_path / "logs" / "blockMesh.log"
    assert "boom: mesh is inverted" in failed.log_tail
    assert "line 49" in failed.log_tail and "line 5\n" not in failed.log_tail  # 40 lines
    assert str(failed) == "blockMesh failed (exit 1): boom: mesh is inverted"


def test_missing_program_is_a_program_failed(tmp_path):
    with pytest.raises(ProgramFailed, match="could not start"):
        processes.run_to_completion("nothing", ["/nonexistent/solver"], tmp_path, tmp_path)


def test_timeout_stops_the_program(tmp_path):
    started = time.monotonic()
    with pytest.raises(ProgramFailed, match="timeout"):
        processes.run_to_completion(
            "sleeper", python("import time; time.sleep(60)"), tmp_path, tmp_path, timeout=0.5
        )
    assert time.monotonic() - started < 5


def test_stop_kills_the_whole_group_even_if_sigterm_is_ignored(tmp_path):
    pid_file = tmp_path / "pids"
    code = (
        "import os, signal, subprocess, sys, time\n"
        "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
        "child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])\n"
        f"open({str(pid_file)!r}, 'w').write(f'{{os.getpid()}} {{child.pid}}')\n"
        "time.sleep(60)\n"
    )
    program = processes.Program("stubborn", python(code), tmp_path, tmp_path / "stubborn.log")
    program.start()
    deadline = time.monotonic() + 5
    while not pid_file.exists() or len(pid_file.read_text().split()) < 2:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    leader, child = map(int, pid_file.read_text().split())
    assert program.alive()
    program.stop(grace=0.3, reason="test")
    assert not program.alive() and program.returncode == -signal.SIGKILL
    assert gone_soon(leader) and gone_soon(child)
    assert "stopped by entrain: test" in program.log_tail()


def test_supervised_stops_every_program_on_an_exception(tmp_path):
    with pytest.raises(RuntimeError, match="coupler broke"):
        with processes.supervised(grace=1.0) as supervision:
            program = processes.Program(
                "sleeper", python("import time; time.sleep(60)"), tmp_path, tmp_path / "s.log"
            ).start()
            assert supervision.programs == [program]
            raise RuntimeError("coupler broke")
    assert not program.alive()
    assert gone_soon(program.pid)


def test_sigterm_inside_supervised_unwinds_and_stops_programs(tmp_path):
    with pytest.raises(processes.Interrupted) as caught:
        with processes.supervised(grace=1.0):
            program = processes.Program(
                "sleeper", python("import time; time.sleep(60)"), tmp_path, tmp_path / "s.log"
            ).start()
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises before this ends
    assert caught.value.signum == signal.SIGTERM
    assert isinstance(caught.value, KeyboardInterrupt)
    assert not program.alive()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # pytest's own, restored


def test_check_raises_only_after_a_nonzero_exit(tmp_path):
    program = processes.Program("quick", python("raise SystemExit(7)"), tmp_path, tmp_path / "q.log")
    program.check()  # not started: nothing to report
    program.start()
    assert program.wait(5) == 7
    with pytest.raises(ProgramFailed) as caught:
        program.check()
    assert caught.value.returncode == 7
