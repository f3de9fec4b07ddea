"""The one place where entrain starts external programs.

Every program gets its own log, ``logs/<name>.log`` (stdout and stderr
together, in order), and its own process group, so that stopping it also
stops what it started (``mpirun`` and its ranks). A failure surfaces as
``ProgramFailed`` carrying the tail of that log.

No child outlives the coupler: inside ``supervised()`` SIGTERM is turned into
``Interrupted`` (SIGINT already raises ``KeyboardInterrupt``) and every program
started in the block is stopped when the block exits, whatever the reason;
an ``atexit`` hook stops any program still running at interpreter exit.
"""

from __future__ import annotations

import atexit
import os
import signal
import subprocess
import threading
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

from workflow.errors import ProgramFailed

__all__ = ["Program", "Interrupted", "run_to_completion", "supervised"]

_TAIL_BYTES = 64 * 1024


class Interrupted(KeyboardInterrupt):
    """The coupler received SIGTERM (or another terminating signal)."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum


class Program:
    """One external program, its log and its process group.

    ``Program(name, argv, cwd, log_path, env)`` prepares; ``start()`` launches.
    """

    def __init__(
        self,
        name: str,
        argv: Sequence[str],
        cwd: Path,
        log_path: Path,
        env: Mapping[str, str] | None = None,
    ) -> None:
        self.name = name
        self.argv = [str(part) for part in argv]
        self.cwd = Path(cwd)
        self.log_path = Path(log_path)
        self.env = dict(env) if env is not None else None
        self._process: subprocess.Popen[bytes] | None = None

    def __repr__(self) -> str:
        return f"Program({self.name!r}, pid={self.pid}, returncode={self.returncode})"

    @property
    def pid(self) -> int | None:
        return self._process.pid if self._process else None

    @property
    def returncode(self) -> int | None:
        """Exit code once it has exited (negative: killed by that signal), else None."""
        return self._process.poll() if self._process else None

    def start(self) -> Program:
        if self._process is not None:
            raise RuntimeError(f"{self.name} was already started")
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log_path, "ab") as log:
            try:
                self._process = subprocess.Popen(
                    self.argv,
                    cwd=self.cwd,
                    env=self.env,
                    stdin=subprocess.DEVNULL,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,
                )
            except OSError as error:
                log.write(f"[entrain] could not start {self.argv[0]}: {error}\n".encode())
                log.flush()
                raise ProgramFailed(
                    self.name, 127, self.argv, self.log_path, self.log_tail()
                ) from error
        _register(self)
        return self

    def alive(self) -> bool:
        return self._process is not None and self._process.poll() is None

    def wait(self, timeout: float | None = None) -> int | None:
        """Wait up to ``timeout`` s for the exit; the exit code, or None if still running."""
        if self._process is None:
            return None
        try:
            return self._process.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, grace: float = 5.0, reason: str | None = None) -> None:
        """SIGTERM the process group, SIGKILL it after ``grace`` s; safe to repeat."""
        if self._process is None:
            return
        if self.alive():
            if reason:
                self._note(f"stopped by entrain: {reason}")
            self._signal_group(signal.SIGTERM)
            if self.wait(grace) is None:
                self._signal_group(signal.SIGKILL)
                self._process.wait()
        # The leader is gone; anything it left in its group goes too.
        self._signal_group(signal.SIGKILL)
        _unregister(self)

    def log_tail(self, lines: int = 40) -> str:
        """The last ``lines`` lines of the log ("" if there is none yet)."""
        try:
            with open(self.log_path, "rb") as log:
                log.seek(0, os.SEEK_END)
                log.seek(max(0, log.tell() - _TAIL_BYTES))
                text = log.read().decode("utf-8", errors="replace")
        except FileNotFoundError:
            return ""
        return "\n".join(text.splitlines()[-lines:])

    def check(self) -> None:
        """Raise ``ProgramFailed`` if the program has exited with a non-zero code."""
        code = self.returncode
        if code is not None and code != 0:
            raise ProgramFailed(self.name, code, self.argv, self.log_path, self.log_tail())

    def _signal_group(self, signum: int) -> None:
        try:
            os.killpg(self._process.pid, signum)
        except (ProcessLookupError, PermissionError):
            pass

    def _note(self, text: str) -> None:
        with open(self.log_path, "a", encoding="utf-8") as log:
            log.write(f"\n[entrain] {self.name} {text}\n")


def run_to_completion(
    name: str,
    argv: Sequence[str],
    cwd: Path,
    log_dir: Path,
    env: Mapping[str, str] | None = None,
    timeout: float | None = None,
) -> Program:
    """Run a short program (blockMesh, decomposePar) and return it once it succeeded.

    Raises ``ProgramFailed`` (with the log tail) on a non-zero exit, or when it
    runs past ``timeout`` s, in which case it is stopped first.
    """
    program = Program(name, argv, cwd, Path(log_dir) / f"{name}.log", env).start()
    try:
        code = program.wait(timeout)
        if code is None:
            program.stop(reason=f"still running after the {timeout:g} s timeout")
            raise ProgramFailed(name, program.returncode, program.argv, program.log_path,
                                program.log_tail())
    finally:
        program.stop()
    program.check()
    return program


# --- supervision: no child left behind -------------------------------------------

_live: set[Program] = set()
_scopes: list[list[Program]] = []
_lock = threading.Lock()


def _register(program: Program) -> None:
    with _lock:
        _live.add(program)
        for scope in _scopes:
            scope.append(program)


def _unregister(program: Program) -> None:
    with _lock:
        _live.discard(program)


def _raise_interrupted(signum: int, frame: object) -> None:
    raise Interrupted(signum)


@contextmanager
def supervised(grace: float = 5.0) -> Iterator[list[Program]]:
    """Stop, on exit from the block, every program started inside it.

    Yields the list of those programs. In the main thread SIGTERM raises
    ``Interrupted`` for the duration of the block, so a terminated coupler
    unwinds (and cleans up) like one that got Ctrl-C.
    """
    started: list[Program] = []
    previous = None
    in_main_thread = threading.current_thread() is threading.main_thread()
    if in_main_thread:
        previous = signal.signal(signal.SIGTERM, _raise_interrupted)
    with _lock:
        _scopes.append(started)
    try:
        yield started
    finally:
        with _lock:
            _scopes.remove(started)
        for program in reversed(started):
            program.stop(grace, reason="the coupler is exiting")
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous)


@atexit.register
def _stop_everything() -> None:
    for program in list(_live):
        program.stop(grace=2.0, reason="the Python interpreter is exiting")

