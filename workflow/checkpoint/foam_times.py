"""OpenFOAM's time directories of a step: found by their ``uniform/time`` index, copied, restored.

A time directory's name has 12 digits (``timePrecision``); which fluid step it
holds is in its ``uniform/time`` (``index``, written by ``Time::writeTimeDict``),
in ``case/`` or, decomposed, in every ``processor*/``.

A checkpoint's copy is judged before a resume uses it (``contents.py``):
``read_time_dict`` (bounded text), ``read_ibm_state`` (the IBM library's
``uniform/entrainIBM.state``, parsed as ``core/RestartState.C`` reads it) and
``check_foam_header`` (an OpenFOAM file of its name).
"""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np

from workflow.errors import SceneError
from workflow.safe_read import UnreadableFile, open_regular, read_bytes, read_text

__all__ = [
    "step_directories", "copy_step", "restore_step", "time_dict", "FLUID", "read_time_dict", "read_ibm_state",
    "check_foam_header", "is_time_name",
]

FLUID = "fluid"
"""The checkpoint's folder for the fluid's time directories (as under case/)."""
_ENTRY = re.compile(r"^\s*(\w+)\s+([^;]+);", re.MULTILINE)
_TIME_DICT_BYTES = 64 << 10  # uniform/time is ~1 KiB
_IBM_MAGIC = b"ENTRIBM1"
_IBM_STATE_BYTES = 1 << 40  # bounded by the manifest's size; read through numpy views, never copied per sphere
_HEADER_BYTES = 4096


def read_time_dict(directory: Path, key: str = "uniform/time") -> dict[str, str]:
    """The entries of ``directory/uniform/time`` as text; ``UnreadableFile`` (naming ``key``) if it
    is not a regular text file of at most 64 KiB."""
    text = read_text(Path(directory) / "uniform" / "time", f"{key}/uniform/time", _TIME_DICT_BYTES,
                     "OpenFOAM's uniform/time")
    return {name: value.strip().strip('"') for name, value in _ENTRY.findall(text)}


def time_dict(directory: Path) -> dict[str, str]:
    """The entries of ``directory/uniform/time`` as text ({} when there is none or it is unreadable)."""
    try:
        return read_time_dict(directory)
    except UnreadableFile:
        return {}


def is_time_name(name: str) -> bool:
    """A time directory's name: a finite number >= 0."""
    try:
        value = float(name)
    except ValueError:
        return False
    return math.isfinite(value) and value >= 0


def read_ibm_state(path: Path, key: str, step: int, time_s: float, ids: np.ndarray) -> None:
    """``uniform/entrainIBM.state`` (``core/RestartState.C``'s layout) judged: the magic, the
    step, the clock, every sphere of ``ids`` in order with finite values, every count within
    the file, no byte after the end. ``SceneError`` naming ``key`` otherwise."""
    data = read_bytes(path, key, _IBM_STATE_BYTES, "the IBM library's state")
    view = memoryview(data)

    def refuse(problem: str) -> SceneError:
        return SceneError(f"{key}: got a file {problem}; accepted: the IBM library's state (ENTRIBM1)")

    if data[:8] != _IBM_MAGIC:
        raise refuse("of another kind (no ENTRIBM1 magic)")
    at = 8

    def take(dtype: str, count: int) -> np.ndarray:
        nonlocal at
        size = np.dtype(dtype).itemsize * count
        if count < 0 or len(data) - at < size:
            raise refuse(f"truncated at byte {at}")
        values = np.frombuffer(view[at:at + size], dtype=dtype)
        at += size
        return values

    def count() -> int:
        value = int(take("<i8", 1)[0])
        if value < 0 or value > len(data) - at:
            raise refuse(f"with the count {value} at byte {at - 8}")
        return value

    saved_step = int(take("<i8", 1)[0])
    previous_dt, saved_time = (float(v) for v in take("<f8", 2))
    if saved_step != step:
        raise refuse(f"of step {saved_step} (the checkpoint's is {step})")
    if not (math.isfinite(previous_dt) and previous_dt > 0 and math.isfinite(saved_time)
            and abs(saved_time - time_s) <= 1e-9 * max(abs(time_s), 1e-300)):
        raise refuse(f"whose clock is {saved_time!r} s, step {previous_dt!r} s (the checkpoint's time is {time_s!r} s)")
    spheres = count()
    # each sphere: id, flags, radius, the count 3, three vectors: 13 eight-byte words
    record = take("<i8", 13 * spheres).reshape(spheres, 13) if spheres else np.zeros((0, 13), "<i8")
    if spheres != len(ids) or not np.array_equal(record[:, 0], ids) or not (record[:, 3] == 3).all():
        raise refuse("whose spheres are not the scene's (ids, in order)")
    values = record[:, [2, *range(4, 13)]].copy().view("<f8")
    if not np.isfinite(values).all():
        raise refuse("with a sphere's value that is not finite")
    for _ in range(3):  # u(n-1) of the local cells, the solid momenta
        if not np.isfinite(take("<f8", 3 * count())).all():
            raise refuse("with a value that is not finite")
    for _ in range(count()):  # the local spheres' markers (a loop over spheres: once per resume)
        take("<i8", 1)
        if not np.isfinite(take("<f8", 3 * count())).all():
            raise refuse("with a forcing that is not finite")
    if at != len(data):
        raise refuse(f"with {len(data) - at} bytes after its end")


def check_foam_header(path: Path, key: str, name: str) -> None:
    """``path`` begins as an OpenFOAM file whose header names ``object name``."""
    with open_regular(path, key, 1 << 62, "an OpenFOAM field") as handle:  # its size judged by the manifest
        head = handle.read(_HEADER_BYTES)
    header = re.search(rb"FoamFile\s*\{([^}]*)\}", head)
    found = re.search(rb"\bobject\s+([^;\s]+)\s*;", header.group(1)) if header else None
    if found is None or found.group(1).strip(b'"') != name.encode():
        raise SceneError(f"{key}: got a file without the FoamFile header of {name}; accepted: OpenFOAM's field {name}")


def _roots(case_dir: Path) -> list[Path]:
    processors = sorted(case_dir.glob("processor[0-9]*"), key=lambda p: int(p.name[9:]))
    return processors or [case_dir]


def _times(root: Path) -> list[tuple[float, Path]]:
    found = []
    for path in root.iterdir():
        try:
            value = float(path.name)
        except ValueError:
            continue
        if path.is_dir():
            found.append((value, path))
    return sorted(found)


def step_directories(case_dir: Path, step: int) -> list[Path]:
    """The time directories holding ``step`` (one per processor), relative to ``case_dir``;
    ValueError when one of the roots has none."""
    case_dir = Path(case_dir)
    found = []
    for root in _roots(case_dir):
        matches = [p for _, p in _times(root) if time_dict(p).get("index") == str(step)]
        if not matches:
            raise ValueError(f"{root}: no time directory of step {step} (uniform/time index)")
        found.append(matches[-1].relative_to(case_dir))
    return found


def copy_step(case_dir: Path, step: int, into: Path) -> list[Path]:
    """Copy the time directories of ``step`` into ``into/fluid/`` (as they lie under case/)."""
    copied = []
    for relative in step_directories(case_dir, step):
        target = Path(into) / FLUID / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copytree(Path(case_dir) / relative, target)
        copied.append(relative)
    return copied


def restore_step(case_dir: Path, checkpoint: Path) -> float:
    """Make the checkpoint's time the latest of the case: later time directories removed (in
    ``case/`` and every ``processor*/``), the checkpoint's copied back over its own. Returns
    that time (from the directory name)."""
    case_dir, saved = Path(case_dir), Path(checkpoint) / FLUID
    relatives = sorted(p.relative_to(saved) for p in saved.rglob("*") if p.is_dir() and _is_time(p.name)
                       and (p.parent == saved or p.parent.parent == saved))
    if not relatives:
        raise ValueError(f"{saved}: no time directory")
    start = float(relatives[0].name)
    for root in {case_dir, *_roots(case_dir)}:
        for value, path in _times(root):
            if value > 0 and value >= start:
                shutil.rmtree(path)
    for relative in relatives:
        shutil.copytree(saved / relative, case_dir / relative)
    return start


def _is_time(name: str) -> bool:
    try:
        float(name)
    except ValueError:
        return False
    return True
