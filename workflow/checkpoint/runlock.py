"""The lock of a run directory in use: ``RUN/.entrain-lock``, held by the coupler for the run's life.

``fcntl.flock`` on the lock file, exclusive and non-blocking: a second
``entrain run --out RUN --overwrite`` or ``entrain run --resume RUN`` is
refused with one line while the first holds it. The kernel releases it when
the holder's descriptor closes, also when the coupler is killed (SIGKILL), so
a killed run's directory can be resumed at once; the file itself stays (an
``--overwrite`` leaves it in place, ``workflow/rundir.py``). The descriptor is
not inherited by the programs the coupler starts (Python opens it
close-on-exec), so pimpleFoam or YADE outliving the coupler for a moment does
not hold the lock.
"""

from __future__ import annotations

import errno
import fcntl
import os
import stat
from pathlib import Path

from workflow.errors import SceneError
from workflow.safe_read import shown

__all__ = ["LOCK_NAME", "RunLock", "acquire"]

LOCK_NAME = ".entrain-lock"


class RunLock:
    """A held lock; ``release()`` (or the ``with`` block, or process exit) lets it go."""

    def __init__(self, path: Path, fd: int, created: bool = False) -> None:
        self.path = path
        self._fd: int | None = fd
        self.created = created
        """Whether ``acquire`` made the file (it did not exist)."""

    def announce(self) -> None:
        """Write this process's pid into the lock file (what a refused second run names)."""
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)

    def release(self, undo: bool = False) -> None:
        """Let the lock go; ``undo``: remove the file too if ``acquire`` made it (a refused resume)."""
        if self._fd is not None:
            if undo and self.created:
                try:
                    os.unlink(self.path)
                except OSError:
                    pass
            os.close(self._fd)
            self._fd = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def __enter__(self) -> RunLock:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.release()


def _holder(fd: int) -> str:
    try:
        text = os.pread(fd, 64, 0).decode("ascii", errors="replace").strip()
    except OSError:
        return ""
    return f" (pid {text})" if text.isdigit() else ""


def acquire(run_dir: Path, key: str = "--out", announce: bool = True) -> RunLock:
    """Lock ``run_dir`` (which must exist) or raise SceneError naming ``key`` (one line).

    ``announce``: write the pid at once (``RunLock.announce``)."""
    path = Path(run_dir) / LOCK_NAME
    flags = os.O_RDWR | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK
    created = False
    try:
        try:
            fd = os.open(path, flags)
        except FileNotFoundError:
            fd = os.open(path, flags | os.O_CREAT | os.O_EXCL, 0o644)
            created = True
    except OSError as error:
        raise SceneError(
            f"{key}: got {shown(run_dir)}; accepted: a run directory whose lock file "
            f"{LOCK_NAME} can be opened ({error.strerror})"
        ) from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = "a FIFO" if stat.S_ISFIFO(mode) else "not a regular file"
        raise SceneError(
            f"{key}: got {shown(run_dir)}, whose lock file {LOCK_NAME} is {kind}; accepted: a run "
            f"directory whose {LOCK_NAME} is a regular file (remove it)"
        )
    os.set_blocking(fd, True)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as error:
        holder = _holder(fd)
        os.close(fd)
        if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            raise SceneError(
                f"{key}: got {shown(run_dir)}, which another entrain run is using{holder}; "
                f"accepted: a run directory not in use (wait for it, or stop it first)"
            ) from None
        raise SceneError(
            f"{key}: got {shown(run_dir)}; accepted: a run directory that can be locked "
            f"({error.strerror})"
        ) from None
    lock = RunLock(path, fd, created)
    if announce:
        lock.announce()
    return lock
