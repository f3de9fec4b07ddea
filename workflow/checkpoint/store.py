"""``RUN/checkpoints/``: checkpoints written atomically, verified by their manifests, rotated.

A checkpoint of step n is built in ``checkpoints/.partial-<n>/`` (every file
written and fsynced there), sealed by its manifest, ``manifest.json``,
written last (temporary file, fsync, rename), and only then renamed to
``checkpoints/step-<n, 8 digits>/`` (the directory fsynced after each
rename). The manifest lists every other file of the checkpoint with its size
and SHA-256; a checkpoint counts only when its manifest parses and every file
matches it (``verify``). A directory without a manifest, a partial one, or
one whose file was truncated or changed is skipped, with its reason, in
favour of the one before (``latest``). ``rotate`` keeps the newest ``keep``.

``verify`` judges the directory whole, without following a link or blocking on
a FIFO: the manifest is read through ``workflow.safe_read`` (a regular file,
bounded, JSON of bounded depth, an object), each of its entries has a plain
relative path, an integer size and a SHA-256; the directory holds exactly the
files it lists (no file missing, none unlisted, no link, FIFO or device), and
the files every checkpoint has (``CORE_FILES``) are among them; each file is
hashed through a descriptor judged regular, reading no more than its stated
size. What the files hold is judged by ``contents.py``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shutil
import stat
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from workflow.safe_read import UnreadableFile, open_regular, read_json, shown

__all__ = [
    "CHECKPOINTS",
    "MANIFEST",
    "MANIFEST_FORMAT",
    "Checkpoint",
    "begin",
    "seal",
    "verify",
    "checkpoints",
    "latest",
    "rotate",
    "set_aside_after",
    "step_name",
    "CORE_FILES",
]

CHECKPOINTS = "checkpoints"
MANIFEST = "manifest.json"
MANIFEST_FORMAT = ("entrain-checkpoint", 1)
_PARTIAL = ".partial-"
_SKIPPED = ".skipped-"
_STEP = re.compile(r"step-(\d{8,})")
_CHUNK = 1 << 20
MANIFEST_MAX_BYTES = 16 << 20
"""A manifest lists ~12 files per rank in ~150 bytes each: 16 MiB is thousands of ranks."""
CORE_FILES = ("coupler.json", "states.npz", "scene.yaml", "particles-tail.npz")
"""The files of every checkpoint (``state.py``, ``writer.py``, ``ParticleHistory.save_tail``)."""
_SHA256 = re.compile(r"[0-9a-f]{64}")
_ANY_SIZE = 1 << 62  # the size is compared with the manifest's, and no more than it is read


@dataclass(frozen=True)
class Checkpoint:
    """A sealed checkpoint: its directory and what its manifest says."""

    path: Path
    step: int
    time: float
    dt: float
    manifest: dict


def step_name(step: int) -> str:
    return f"step-{step:08d}"


def _fsync_path(path: Path, directory: bool = False) -> None:
    fd = os.open(path, os.O_RDONLY | (os.O_DIRECTORY if directory else 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def _files(root: Path) -> Iterable[Path]:
    """Every regular file under ``root`` (links are not followed), sorted."""
    found = []
    for directory, names, files in os.walk(root):
        names.sort()
        for name in files:
            path = Path(directory) / name
            if path.is_file() and not path.is_symlink():
                found.append(path)
    return sorted(found)


def begin(root: Path, step: int) -> Path:
    """A fresh ``root/checkpoints/.partial-<step>/`` (one left by an earlier attempt is removed)."""
    partial = Path(root) / CHECKPOINTS / f"{_PARTIAL}{step}"
    if partial.exists():
        shutil.rmtree(partial)
    partial.mkdir(parents=True)
    return partial


def seal(partial: Path, step: int, time_s: float, dt: float) -> Checkpoint:
    """fsync every file of ``partial``, write its manifest last, rename it to ``step-<step>``."""
    partial = Path(partial)
    entries = []
    for path in _files(partial):
        if path.name == MANIFEST:
            continue
        _fsync_path(path)
        entries.append(
            {"path": path.relative_to(partial).as_posix(), "bytes": path.stat().st_size, "sha256": _sha256(path)}
        )
    for directory, _, _ in os.walk(partial):
        _fsync_path(Path(directory), directory=True)
    manifest = {
        "format": MANIFEST_FORMAT[0],
        "version": MANIFEST_FORMAT[1],
        "step": int(step),
        "time": float(time_s),
        "dt": float(dt),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "files": entries,
    }
    temporary = partial / f".{MANIFEST}.tmp"
    with open(temporary, "w", encoding="utf-8") as f:
        json.dump(manifest, f, indent=1)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(temporary, partial / MANIFEST)
    _fsync_path(partial, directory=True)
    final = partial.parent / step_name(step)
    if final.exists():  # a checkpoint of this step from a run resumed before it: replaced
        shutil.rmtree(final)
    os.replace(partial, final)
    _fsync_path(partial.parent, directory=True)
    return Checkpoint(final, int(step), float(time_s), float(dt), manifest)


def verify(path: Path) -> Checkpoint | str:
    """The checkpoint at ``path``, or the reason it does not count (one line)."""
    path = Path(path)
    match = _STEP.fullmatch(path.name)
    if match is None:
        return f"{path.name}: not a checkpoint directory name (step-NNNNNNNN)"
    try:
        os.lstat(path / MANIFEST)
    except FileNotFoundError:
        return f"{path.name}: no {MANIFEST} (partial)"
    except OSError as error:
        return f"{path.name}: {MANIFEST} unreadable ({error.strerror})"
    try:
        manifest = read_json(path / MANIFEST, MANIFEST, MANIFEST_MAX_BYTES, "a checkpoint manifest")
    except UnreadableFile as error:
        return f"{path.name}: {MANIFEST} unreadable ({_problem(error, MANIFEST, path / MANIFEST)})"
    if (manifest.get("format"), manifest.get("version")) != MANIFEST_FORMAT:
        return f"{path.name}: {MANIFEST} is not an {MANIFEST_FORMAT[0]} version {MANIFEST_FORMAT[1]} manifest"
    header = _header(manifest)
    if isinstance(header, str):
        return f"{path.name}: {MANIFEST} {header}"
    step, time_s, dt, files = header
    if step != int(match.group(1)):
        return f"{path.name}: {MANIFEST} is of step {step}"
    for core in CORE_FILES:
        if core not in files:
            return f"{path.name}: {MANIFEST} lists no {core} (every checkpoint has one)"
    found = _tree(path, limit=len(files) + 1)
    if isinstance(found, str):
        return f"{path.name}: {found}"
    for name in sorted(files):
        if name not in found:
            return f"{path.name}: {name} is missing"
    for name in sorted(found - set(files)):
        return f"{path.name}: {name} is not in the manifest"
    for name, (size, digest) in sorted(files.items()):
        problem = _check_file(path / name, name, size, digest)
        if problem is not None:
            return f"{path.name}: {problem}"
    return Checkpoint(path, step, time_s, dt, manifest)


def _problem(error: UnreadableFile, key: str, path: Path) -> str:
    """What a safe_read refusal of ``path`` (read as ``key``) says is wrong, without the key and path."""
    text, prefix = str(error), f"{key}: got {shown(path)}, "
    return text[len(prefix):] if text.startswith(prefix) else text


def _header(manifest: dict) -> tuple[int, float, float, dict[str, tuple[int, str]]] | str:
    """step, time, dt and {path: (bytes, sha256)} of a manifest, or what is wrong with them."""
    step, time_s, dt, entries = (manifest.get(k) for k in ("step", "time", "dt", "files"))
    if type(step) is not int or step < 1:
        return f"has the step {step!r}; accepted: an integer of at least 1"
    for key, value in (("time", time_s), ("dt", dt)):
        if type(value) not in (int, float) or not math.isfinite(value) or value < 0 or (key == "dt" and value == 0):
            return f"has the {key} {value!r}; accepted: a finite number, positive"
    if not isinstance(entries, list):
        return f"has files of type {type(entries).__name__}; accepted: a list"
    files: dict[str, tuple[int, str]] = {}
    for index, entry in enumerate(entries):
        if not isinstance(entry, dict) or set(entry) != {"path", "bytes", "sha256"}:
            return f"files.{index} is not an object of path, bytes and sha256"
        name, size, digest = entry["path"], entry["bytes"], entry["sha256"]
        if not _plain_path(name) or name == MANIFEST:
            return f"files.{index}.path is not a plain relative path of the checkpoint"
        if type(size) is not int or size < 0:
            return f"files.{index}.bytes is not a size in bytes"
        if not isinstance(digest, str) or _SHA256.fullmatch(digest) is None:
            return f"files.{index}.sha256 is not a SHA-256 (64 hex digits)"
        if name in files:
            return f"lists {name} twice"
        files[name] = (size, digest)
    return int(step), float(time_s), float(dt), files


def _plain_path(name: object) -> bool:
    """A relative POSIX path without '.', '..', empty parts or control characters."""
    if not isinstance(name, str) or not name or len(name) > 4096 or any(ord(c) < 32 for c in name):
        return False
    parts = name.split("/")
    return not PurePosixPath(name).is_absolute() and all(p not in ("", ".", "..") for p in parts)


def _tree(root: Path, limit: int) -> set[str] | str:
    """The regular files under ``root`` (relative, POSIX), or the first entry that is neither
    a directory nor a regular file (a link, a FIFO, a device); at most ``limit`` files."""
    found: set[str] = set()
    pending = [(root, "")]
    while pending:
        directory, prefix = pending.pop()
        try:
            entries = list(os.scandir(directory))
        except OSError as error:
            return f"{prefix or '.'} cannot be listed ({error.strerror})"
        for entry in entries:
            name = prefix + entry.name
            try:
                mode = entry.stat(follow_symlinks=False).st_mode
            except OSError as error:
                return f"{name} cannot be read ({error.strerror})"
            if stat.S_ISDIR(mode):
                pending.append((Path(entry.path), name + "/"))
            elif not stat.S_ISREG(mode):
                kind = "a symbolic link" if stat.S_ISLNK(mode) else "not a regular file"
                return f"{name} is {kind}"
            elif name != MANIFEST:
                found.add(name)
                if len(found) > limit:
                    return f"holds more files than its {MANIFEST} lists"
    return found


def _check_file(path: Path, name: str, size: int, digest: str) -> str | None:
    """Why the regular file ``path`` is not of ``size`` bytes and SHA-256 ``digest``; None if it is.
    Read through a descriptor judged regular, never more than ``size`` + 1 bytes."""
    try:
        with open_regular(path, name, _ANY_SIZE, "a file of the checkpoint") as handle:
            actual = os.fstat(handle.fileno()).st_size
            if actual != size:
                return f"{name} has {actual} bytes; the manifest says {size}"
            hashing = hashlib.sha256()
            left = size + 1
            while left > 0 and (chunk := handle.read(min(_CHUNK, left))):
                hashing.update(chunk)
                left -= len(chunk)
    except UnreadableFile as error:
        return f"{name}: {_problem(error, name, path)}"
    except OSError as error:
        return f"{name} cannot be read ({error.strerror})"
    if left <= 0:
        return f"{name} grew past the {size} bytes the manifest says"
    if hashing.hexdigest() != digest:
        return f"{name} does not match its SHA-256 in the manifest"
    return None


def checkpoints(root: Path) -> list[Path]:
    """The ``step-*`` directories of ``root/checkpoints``, oldest first (not verified; links ignored)."""
    directory = Path(root) / CHECKPOINTS
    if not directory.is_dir():
        return []
    found = []
    for entry in os.scandir(directory):
        if _STEP.fullmatch(entry.name) and entry.is_dir(follow_symlinks=False):
            found.append(Path(entry.path))
    return sorted(found, key=lambda p: int(_STEP.fullmatch(p.name).group(1)))


def latest(root: Path) -> tuple[Checkpoint | None, list[str]]:
    """The newest checkpoint that verifies, and the reasons of those after it that did not."""
    skipped: list[str] = []
    for path in reversed(checkpoints(root)):
        found = verify(path)
        if isinstance(found, Checkpoint):
            return found, skipped
        skipped.append(found)
    return None, skipped


def _set_aside(root: Path) -> list[tuple[int, Path]]:
    directory = Path(root) / CHECKPOINTS
    if not directory.is_dir():
        return []
    found = []
    for entry in os.scandir(directory):
        match = _STEP.fullmatch(entry.name[len(_SKIPPED):]) if entry.name.startswith(_SKIPPED) else None
        if match and entry.is_dir(follow_symlinks=False):
            found.append((int(match.group(1)), Path(entry.path)))
    return found


def rotate(root: Path, keep: int) -> list[Path]:
    """Remove all but the newest ``keep`` checkpoints, any partial one, and the checkpoints a
    resume set aside (``set_aside_after``) that the newest sealed one has overtaken; the removed."""
    removed = []
    directory = Path(root) / CHECKPOINTS
    found = checkpoints(root)
    for path in found[:-keep] if keep > 0 else found:
        shutil.rmtree(path)
        removed.append(path)
    if directory.is_dir():
        for partial in directory.glob(f"{_PARTIAL}*"):
            shutil.rmtree(partial)
            removed.append(partial)
        for saved in directory.glob(".dem-*"):  # a DEM scene of a checkpoint that failed
            saved.unlink()
            removed.append(saved)
        newest = int(_STEP.fullmatch(found[-1].name).group(1)) if found else -1
        for step, aside in _set_aside(root):
            if step <= newest:
                shutil.rmtree(aside)
                removed.append(aside)
    return removed


def set_aside_after(root: Path, step: int) -> list[Path]:
    """A resume from ``step``: the checkpoints after it (which did not verify) renamed
    ``.skipped-step-<n>`` (kept until the resumed run seals a checkpoint past them:
    ``rotate``), every partial one removed; the paths set aside or removed."""
    moved = []
    for path in checkpoints(root):
        if int(_STEP.fullmatch(path.name).group(1)) > step:
            aside = path.with_name(_SKIPPED + path.name)
            if aside.is_dir() and not aside.is_symlink():
                shutil.rmtree(aside)  # set aside by an earlier resume, and damaged again
            os.replace(path, aside)
            moved.append(aside)
    directory = Path(root) / CHECKPOINTS
    if directory.is_dir():
        for partial in directory.glob(f"{_PARTIAL}*"):
            shutil.rmtree(partial)
            moved.append(partial)
    return moved
