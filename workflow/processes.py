"""The one place where entrain starts external programs.

Every program gets its own log, ``logs/<name>.log`` (stdout and stderr
together, in order), and its own process group, so that stopping it also
stops what it started (``mpirun`` and its ranks). A failure surfaces as
``ProgramFailed`` carrying the tail of that log.

No child outlives the coupler:

- inside ``supervised()`` SIGINT and SIGTERM raise ``Interrupted`` (the first
  one), every program started in the block is stopped when the block exits,
  whatever the reason, and once clean-up has begun further SIGINT/SIGTERM are
  recorded, not raised, so that no stop is skipped (``Supervision``);
- every program gets the parent-death signal (``PARENT_DEATH_SIGNAL``): if
  the coupler dies without cleaning up (SIGKILL, the OOM killer), the kernel
  sends it to each child at once;
- an ``atexit`` hook stops any program still running at interpreter exit.

Each program's environment carries ``ENTRAIN_COUPLER_PID``, this process's
pid, for a participant that wants to check its parent itself (the YADE
client; the file transport's C++ side).
"""

from __future__ import annotations

import atexit
import ctypes
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager, nullcontext
from pathlib import Path

from workflow.errors import ProgramFailed

__all__ = [
    "Program",
    "Interrupted",
    "Supervision",
    "run_to_completion",
    "supervised",
    "exit_code",
    "PARENT_DEATH_SIGNAL",
    "STOP_GRACE_S",
    "COUPLER_PID_VARIABLE",
]

_TAIL_BYTES = 64 * 1024

STOP_GRACE_S = 2.0
"""How long ``Program.stop`` waits after SIGTERM before SIGKILL. Everything we
start ends on SIGTERM at once (pimpleFoam, blockMesh, decomposePar and the YADE
client install no handler for it; mpirun forwards it to its ranks and exits
when they have), so the grace matters only for a program that is stuck, e.g.
SIGSTOPped; it bounds how long a deferred Ctrl-C waits (``Supervision``)."""

PARENT_DEATH_SIGNAL = signal.SIGTERM
"""What the kernel sends a child when the coupler dies (``prctl(PR_SET_PDEATHSIG)``).

SIGTERM rather than SIGKILL: the signal reaches only the program we started,
not its process group, and ``mpirun`` must get a signal it can forward to its
ranks (SIGKILL would leave the ranks running); the other programs end on
SIGTERM just as surely, since none of them handles it."""

COUPLER_PID_VARIABLE = "ENTRAIN_COUPLER_PID"
"""Set in every child's environment to the coupler's pid."""

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
_ORPHAN_EXIT = 128 + int(PARENT_DEATH_SIGNAL)
"""Exit code of a child whose coupler died before its parent-death signal was armed."""


class Interrupted(KeyboardInterrupt):
    """The coupler received SIGINT (Ctrl-C) or SIGTERM; ``signum`` says which."""

    def __init__(self, signum: int) -> None:
        name = signal.Signals(signum).name
        super().__init__(f"interrupted by {name}{' (Ctrl-C)' if signum == signal.SIGINT else ''}")
        self.signum = int(signum)

    @property
    def exit_code(self) -> int:
        """The conventional exit status of a command ended by this signal: 128 + signum."""
        return 128 + self.signum


def exit_code(error: BaseException) -> int:
    """128 + signum for an ``Interrupted``; 130 (SIGINT's) for any other ``KeyboardInterrupt``."""
    return error.exit_code if isinstance(error, Interrupted) else 128 + int(signal.SIGINT)


# --- the parent-death signal ------------------------------------------------------


def _load_prctl() -> Callable[..., int] | None:
    """libc's ``prctl``, loaded once in the parent (never between fork and exec); None off Linux."""
    if not sys.platform.startswith("linux"):
        return None
    prctl = ctypes.CDLL(None, use_errno=True).prctl
    prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
    prctl.restype = ctypes.c_int
    return prctl


_prctl = _load_prctl()


def _die_with(coupler_pid: int, signum: int = PARENT_DEATH_SIGNAL) -> Callable[[], None] | None:
    """What the child runs between fork and exec: arm the parent-death signal, then check the race.

    The kernel sends ``signum`` when the *thread* that forked the child
    exits, not the process: the coupler starts every program from its main
    thread, whose end is the coupler's end. If the coupler died before
    ``prctl`` ran, the child has already been re-parented and the signal would
    never come: ``getppid()`` is then no longer ``coupler_pid``, and the child
    exits at once. The setting survives ``exec`` (none of our programs is
    set-uid) and is not inherited by the program's own children (mpirun's
    ranks): SIGTERM makes mpirun end those itself.
    """
    if _prctl is None:
        return None

    def in_child() -> None:
        if _prctl(_PR_SET_PDEATHSIG, int(signum), 0, 0, 0) != 0:
            os.write(2, b"[entrain] prctl(PR_SET_PDEATHSIG) failed; not starting without it\n")
            os._exit(127)
        if os.getppid() != coupler_pid:
            os._exit(_ORPHAN_EXIT)

    return in_child


# --- one program ------------------------------------------------------------------


class Program:
    """One external program, its log and its process group.

    ``Program(name, argv, cwd, log_path, env)`` prepares; ``start()`` launches.
    ``env`` None means this process's environment; either way the child also
    gets ``ENTRAIN_COUPLER_PID``.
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
        coupler = os.getpid()
        env = {**(self.env if self.env is not None else os.environ), COUPLER_PID_VARIABLE: str(coupler)}
        # A signal that lands between the fork and the registration below is
        # held until both are done: no program can escape its supervision.
        with _signals_held(), open(self.log_path, "ab") as log:
            try:
                self._process = subprocess.Popen(
                    self.argv,
                    cwd=self.cwd,
                    env=env,
                    stdin=subprocess.DEVNULL,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,
                    preexec_fn=_die_with(coupler),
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

    def stop(self, grace: float = STOP_GRACE_S, reason: str | None = None) -> None:
        """SIGTERM the process group, SIGKILL it after ``grace`` s; safe to repeat.

        Takes at most ``grace`` s plus the moment the kernel needs after SIGKILL.
        """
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
    runs past ``timeout`` s, in which case it is stopped first. Interrupted,
    it is stopped before the interrupt goes on.
    """
    program = Program(name, argv, cwd, Path(log_dir) / f"{name}.log", env)
    try:
        program.start()
        code = program.wait(timeout)
        if code is None:
            program.stop(reason=f"still running after the {timeout:g} s timeout")
            raise ProgramFailed(name, program.returncode, program.argv, program.log_path,
                                program.log_tail())
    except KeyboardInterrupt as interrupt:
        program.stop(reason=str(interrupt))
        raise
    finally:
        program.stop()
    program.check()
    return program


# --- supervision: no child left behind, no stop skipped ----------------------------------


class Supervision:
    """What ``supervised()`` yields: the programs started in its block and the signals it got.

    The first SIGINT or SIGTERM raises ``Interrupted`` where the coupler is,
    unless ``checkpointing`` is set (the step loop): then it is only recorded
    in ``requested`` and the coupler stops at the next step boundary after a
    checkpoint, raising ``Interrupted`` itself; a second one raises at once;
    from then on, or from the moment the coupler sets ``deferring`` (a plain
    attribute, so that setting it cannot itself be interrupted: the first
    statement of its clean-up), every further one is only recorded in
    ``signals`` and a one-line note goes to stderr. When the block ends, after
    every program is stopped, a block that received a signal raises
    ``Interrupted`` for the first one: no interrupt is lost, and none skips a
    stop. The wait this imposes is bounded: each ``Program.stop`` takes at
    most its grace (``STOP_GRACE_S``) before SIGKILL.
    """

    def __init__(self, handling: bool = False) -> None:
        self.programs: list[Program] = []
        self.handling = handling
        """Whether this block's handlers are installed (only in the main thread)."""
        self.signals: list[int] = []
        self.deferring = False
        self.checkpointing = False
        """While True (the coupler's step loop), the first signal only sets ``requested``:
        the coupler checkpoints at the next step boundary, then stops; a second one raises."""
        self.requested: int | None = None
        self._held = 0
        self._pending: int | None = None
        self._noted = False

    @property
    def interrupted(self) -> int | None:
        """The first signal received in the block, or None."""
        return self.signals[0] if self.signals else None

    def _on_signal(self, signum: int, frame: object) -> None:
        self.signals.append(signum)
        if self.checkpointing and self.requested is None and not self.deferring:
            self.requested = signum
            _say(f"entrain: {signal.Signals(signum).name} received: checkpoint at the next step "
                 f"boundary, then stop (send it again to stop at once, without one)\n")
            return
        if self.deferring:
            if not self._noted:  # one note, however many follow
                self._noted = True
                _say(f"entrain: {signal.Signals(signum).name} received while stopping the "
                     f"programs; it takes effect once they are stopped\n")
            return
        self.deferring = True  # everything from here on is clean-up
        if self._held:
            self._pending = signum  # raised when the held section ends
            return
        raise Interrupted(signum)


def _say(text: str) -> None:
    """A line on stderr from a signal handler: os.write, since the interrupted code may be inside print."""
    try:
        os.write(2, text.encode())
    except OSError:
        pass


_live: set[Program] = set()
_scopes: list[Supervision] = []
_lock = threading.Lock()


def _register(program: Program) -> None:
    with _lock:
        _live.add(program)
        for scope in _scopes:
            scope.programs.append(program)


def _unregister(program: Program) -> None:
    with _lock:
        _live.discard(program)


def _innermost() -> Supervision | None:
    """The supervision whose handlers are installed: the innermost, in the main thread only."""
    if threading.current_thread() is not threading.main_thread():
        return None
    with _lock:
        handling = [scope for scope in _scopes if scope.handling]
    return handling[-1] if handling else None


@contextmanager
def _signals_held() -> Iterator[None]:
    """Hold a first SIGINT/SIGTERM until the block is done, then raise it."""
    supervision = _innermost()
    if supervision is None:
        yield
        return
    supervision._held += 1
    try:
        yield
    finally:
        supervision._held -= 1
    if not supervision._held and supervision._pending is not None:
        signum, supervision._pending = supervision._pending, None
        raise Interrupted(signum)


@contextmanager
def supervised(grace: float = STOP_GRACE_S) -> Iterator[Supervision]:
    """Stop, on exit from the block, every program started inside it.

    Yields the ``Supervision``. In the main thread SIGINT and SIGTERM raise
    ``Interrupted`` for the duration of the block (the first one; later ones
    are deferred, see ``Supervision``), so a terminated coupler unwinds and
    cleans up like one that got Ctrl-C; the previous handlers come back at the
    end. Elsewhere only the stops apply.
    """
    supervision = Supervision(handling=threading.current_thread() is threading.main_thread())
    previous = {}
    with _lock:
        _scopes.append(supervision)
    try:
        if supervision.handling:  # inside the try: a signal right now still restores them
            for signum in _SIGNALS:
                previous[signum] = signal.signal(signum, supervision._on_signal)
        yield supervision
    finally:
        supervision.deferring = True  # whatever arrives now waits for the stops
        with _lock:
            _scopes.remove(supervision)
        for program in reversed(supervision.programs):
            program.stop(grace, reason="the coupler is exiting")
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    if supervision.interrupted is not None:
        raise Interrupted(supervision.interrupted)


@atexit.register
def _stop_everything() -> None:
    for program in list(_live):
        program.stop(grace=STOP_GRACE_S, reason="the Python interpreter is exiting")
