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
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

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
    "discard_after",
    "step_name",
]

CHECKPOINTS = "checkpoints"
MANIFEST = "manifest.json"
MANIFEST_FORMAT = ("entrain-checkpoint", 1)
_PARTIAL = ".partial-"
_STEP = re.compile(r"step-(\d{8,})")
_CHUNK = 1 << 20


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
        manifest = json.loads((path / MANIFEST).read_text(encoding="utf-8"))
    except FileNotFoundError:
        return f"{path.name}: no {MANIFEST} (partial)"
    except (OSError, ValueError) as error:
        return f"{path.name}: {MANIFEST} unreadable ({error})"
    if not isinstance(manifest, dict) or (manifest.get("format"), manifest.get("version")) != MANIFEST_FORMAT:
        return f"{path.name}: {MANIFEST} is not an {MANIFEST_FORMAT[0]} version {MANIFEST_FORMAT[1]} manifest"
    try:
        step, time_s, dt = int(manifest["step"]), float(manifest["time"]), float(manifest["dt"])
        files = [(str(e["path"]), int(e["bytes"]), str(e["sha256"])) for e in manifest["files"]]
    except (KeyError, TypeError, ValueError) as error:
        return f"{path.name}: {MANIFEST} lacks {error}"
    if step != int(match.group(1)):
        return f"{path.name}: {MANIFEST} is of step {step}"
    for name, size, digest in files:
        file = path / name
        if ".." in Path(name).parts or not file.is_file():
            return f"{path.name}: {name} is missing"
        actual = file.stat().st_size
        if actual != size:
            return f"{path.name}: {name} has {actual} bytes; the manifest says {size}"
        if _sha256(file) != digest:
            return f"{path.name}: {name} does not match its SHA-256 in the manifest"
    return Checkpoint(path, step, time_s, dt, manifest)


def checkpoints(root: Path) -> list[Path]:
    """The ``step-*`` directories of ``root/checkpoints``, oldest first (not verified)."""
    directory = Path(root) / CHECKPOINTS
    if not directory.is_dir():
        return []
    found = [p for p in directory.iterdir() if p.is_dir() and _STEP.fullmatch(p.name)]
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


def rotate(root: Path, keep: int) -> list[Path]:
    """Remove all but the newest ``keep`` checkpoints, and any partial one; the removed."""
    removed = []
    directory = Path(root) / CHECKPOINTS
    for path in checkpoints(root)[:-keep] if keep > 0 else checkpoints(root):
        shutil.rmtree(path)
        removed.append(path)
    if directory.is_dir():
        for partial in directory.glob(f"{_PARTIAL}*"):
            shutil.rmtree(partial)
            removed.append(partial)
        for saved in directory.glob(".dem-*"):  # a DEM scene of a checkpoint that failed
            saved.unlink()
            removed.append(saved)
    return removed


def discard_after(root: Path, step: int) -> list[Path]:
    """Remove the checkpoints after ``step`` and every partial one (a resume from ``step``)."""
    removed = []
    for path in checkpoints(root):
        if int(_STEP.fullmatch(path.name).group(1)) > step:
            shutil.rmtree(path)
            removed.append(path)
    directory = Path(root) / CHECKPOINTS
    if directory.is_dir():
        for partial in directory.glob(f"{_PARTIAL}*"):
            shutil.rmtree(partial)
            removed.append(partial)
    return removed
