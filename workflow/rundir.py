"""Run and sweep directories: made with a marker, and only marked ones are ever emptied.

Every directory entrain fills (``entrain run`` and ``entrain case``: a run
directory; ``entrain sweep``: the sweep directory, and a run directory per
combination under it) gets a marker file when entrain makes it or first fills
it: ``.entrain-run`` or ``.entrain-sweep``, a small JSON object

    {"made_by": "entrain", "kind": "run", "entrain_version": "0.1.0",
     "created": "2026-05-09T07:35:25Z"}

``--overwrite`` empties only a directory that holds a valid marker of its own
kind (a regular file, ``made_by`` entrain); anything else is refused with one
line, and is left as it was: a foreign directory (even one holding a
``scene.yaml``), a run directory written before markers existed, a sweep
directory given to ``run``. ``--out`` itself must not be a symbolic link
(refused whatever it points to); symbolic links further up the path are
followed (``/home`` or ``runs/`` linked to a scratch disk is common, and what
is emptied is still only the marked directory at the end of the path).

Emptying is done through one descriptor of the directory, opened with
``O_NOFOLLOW``: the directory whose marker was read is the one emptied, even
if the path is swapped meanwhile; links inside it are removed, never followed
(``shutil.rmtree`` with ``dir_fd``, whose descriptor-based walk resists
symlink races); the marker goes last, so an interrupted removal leaves a
directory that can be overwritten again. The directory itself is kept and
marked afresh.
"""

from __future__ import annotations

import errno
import importlib.metadata
import json
import os
import shutil
import stat
import time
from pathlib import Path
from typing import Literal

from .errors import SceneError
from .safe_read import shown
from .prelaunch import ROOM_INSIDE_RUN_DIR, check_creatable, check_path_limits

__all__ = ["RUN_MARKER", "SWEEP_MARKER", "Kind", "check", "create", "entries", "read_marker", "marker_name"]

Kind = Literal["run", "sweep"]

_LOCK_NAME = ".entrain-lock"
"""workflow.checkpoint.runlock's lock file: --overwrite keeps it (its holder keeps holding it)."""
RUN_MARKER = ".entrain-run"
SWEEP_MARKER = ".entrain-sweep"
_MARKER_MAX_BYTES = 4096  # a marker is ~120 bytes; a bigger file is not one of ours
_OPEN_DIR = os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC


def marker_name(kind: Kind) -> str:
    return RUN_MARKER if kind == "run" else SWEEP_MARKER


def _version() -> str:
    try:
        return importlib.metadata.version("entrain")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _marker_text(kind: Kind) -> str:
    return json.dumps({
        "made_by": "entrain",
        "kind": kind,
        "entrain_version": _version(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }, indent=1) + "\n"


def _open_dir(out: Path, key: str) -> int:
    """A descriptor of the directory ``out`` itself, never of a link's target."""
    try:
        return os.open(out, _OPEN_DIR)
    except OSError as error:
        if os.path.islink(out):
            raise SceneError(
                f"{key}: got {shown(out)}, a symbolic link (to {shown(os.readlink(out))}); "
                f"accepted: a real directory (entrain never writes or deletes through a link): "
                f"give the link's target as {key}, or choose another"
            ) from None
        if error.errno == errno.ENOTDIR:
            raise SceneError(
                f"{key}: got {shown(out)}; accepted: a directory path (this is a file)"
            ) from None
        raise SceneError(
            f"{key}: got {shown(out)}; accepted: a directory entrain can open ({error.strerror})"
        ) from None


def _read_marker_at(fd: int, name: str) -> dict | None:
    """The marker ``name`` inside the directory ``fd``, or None if there is no valid one."""
    try:
        marker = os.open(name, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, dir_fd=fd)
    except OSError:
        return None
    try:
        info = os.fstat(marker)
        if not stat.S_ISREG(info.st_mode) or info.st_size > _MARKER_MAX_BYTES:
            return None
        content = json.loads(os.read(marker, _MARKER_MAX_BYTES + 1).decode("utf-8"))
    except (OSError, ValueError):
        return None
    finally:
        os.close(marker)
    return content if isinstance(content, dict) and content.get("made_by") == "entrain" else None


def read_marker(directory: str | os.PathLike[str], kind: Kind = "run") -> dict | None:
    """The marker of ``directory`` (not followed if it is a link), or None."""
    try:
        fd = os.open(directory, _OPEN_DIR)
    except OSError:
        return None
    try:
        found = _read_marker_at(fd, marker_name(kind))
    finally:
        os.close(fd)
    return found if found is not None and found.get("kind") == kind else None


def _go_ahead(key: str) -> str:
    return f"choose another {key}, or remove it yourself"


def _judge(fd: int, out: Path, kind: Kind, overwrite: bool, key: str) -> bool:
    """Whether the open directory holds entries to remove; SceneError if it
    holds any that entrain may not remove."""
    try:
        names = [name for name in os.listdir(fd) if name != _LOCK_NAME]  # a lock alone: empty
    except OSError as error:
        raise SceneError(f"{key}: got {shown(out)}; accepted: a directory entrain can read ({error.strerror})") from None
    if not names:
        return False
    if not overwrite:
        raise SceneError(
            f"{key}: got {shown(out)}, which is not empty; accepted: a new or empty directory, "
            f"or --overwrite (for a directory entrain made)"
        )
    marker = _read_marker_at(fd, marker_name(kind))
    if marker is not None and marker.get("kind") == kind:
        return True
    if kind == "run" and _read_marker_at(fd, SWEEP_MARKER) is not None:
        why = "an entrain sweep directory, not a run directory"
    elif "scene.yaml" in names or "sweep.json" in names:
        why = (f"which holds no {marker_name(kind)} marker (a directory entrain made before markers "
               f"existed, or one it did not make)")
    else:
        why = f"which holds no {marker_name(kind)} marker (entrain did not make it)"
    raise SceneError(
        f"{key}: got {shown(out)}, {why}; accepted with --overwrite: only a directory entrain "
        f"made and marked: {_go_ahead(key)}"
    )


def entries(out: str | os.PathLike[str], key: str = "--out") -> list[str] | None:
    """The names in the directory ``out`` (None if it does not exist); SceneError
    if it is a link, a file, or unreadable, or if its path exceeds the system's limits."""
    out = Path(out)
    check_path_limits(key, out, room=ROOM_INSIDE_RUN_DIR)
    if not os.path.lexists(out):
        check_creatable(key, out)
        return None
    fd = _open_dir(out, key)
    try:
        return os.listdir(fd)
    except OSError as error:
        raise SceneError(f"{key}: got {shown(out)}; accepted: a directory entrain can read ({error.strerror})") from None
    finally:
        os.close(fd)


def check(out: str | os.PathLike[str], kind: Kind = "run", overwrite: bool = False, key: str = "--out") -> None:
    """Refuse ``out`` unless a run could be made there; writes nothing."""
    out = Path(out)
    check_path_limits(key, out, room=ROOM_INSIDE_RUN_DIR)
    if not os.path.lexists(out):
        check_creatable(key, out)
        return
    fd = _open_dir(out, key)
    try:
        _judge(fd, out, kind, overwrite, key)
    finally:
        os.close(fd)


def _empty(fd: int, out: Path, kind: Kind, key: str, keep: tuple[str, ...] = ()) -> None:
    """Remove every entry of the open directory but ``keep``, links unfollowed; the marker last."""
    marker = marker_name(kind)
    try:
        with os.scandir(fd) as entries:
            for entry in list(entries):
                if entry.name in (marker, _LOCK_NAME, *keep):  # the lock the caller holds stays
                    continue
                if entry.is_dir(follow_symlinks=False):
                    shutil.rmtree(entry.name, dir_fd=fd)
                else:
                    os.unlink(entry.name, dir_fd=fd)
        os.unlink(marker, dir_fd=fd)
    except OSError as error:
        raise SceneError(
            f"{key}: got {shown(out)}; accepted: a directory entrain can empty "
            f"({error.strerror}: {error.filename!r}): {_go_ahead(key)}"
        ) from None


def create(out: str | os.PathLike[str], kind: Kind = "run", overwrite: bool = False, key: str = "--out",
           keep: tuple[str, ...] = ()) -> Path:
    """Make ``out`` (and its parents) or empty it if ``overwrite`` and marked (all but the entries
    named in ``keep``: a staged run's scene.yaml and precursor/, workflow/stages.py), then mark it;
    SceneError (one line) if it may not be used. Returns ``out``."""
    out = Path(out)
    check(out, kind, overwrite, key)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        os.mkdir(out)
    except FileExistsError:
        pass
    except OSError as error:
        raise SceneError(
            f"{key}: got {shown(out)}; accepted: a directory that can be created ({error.strerror})"
        ) from None
    fd = _open_dir(out, key)
    try:
        if _judge(fd, out, kind, overwrite, key):
            _empty(fd, out, kind, key, keep)
        marker = os.open(marker_name(kind), os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC,
                         0o644, dir_fd=fd)
        with os.fdopen(marker, "w", encoding="utf-8") as f:
            f.write(_marker_text(kind))
    except FileExistsError:
        raise SceneError(
            f"{key}: got {shown(out)}, which changed while entrain prepared it; accepted: a "
            f"directory nothing else writes into: {_go_ahead(key)}"
        ) from None
    finally:
        os.close(fd)
    return out
