"""OpenFOAM's time directories of a step: found by their ``uniform/time`` index, copied, restored.

A time directory's name has 12 digits (``timePrecision``); which fluid step it
holds is in its ``uniform/time`` (``index``, written by ``Time::writeTimeDict``),
in ``case/`` or, decomposed, in every ``processor*/``.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

__all__ = ["step_directories", "copy_step", "restore_step", "time_dict", "FLUID"]

FLUID = "fluid"
"""The checkpoint's folder for the fluid's time directories (as under case/)."""
_ENTRY = re.compile(r"^\s*(\w+)\s+([^;]+);", re.MULTILINE)


def time_dict(directory: Path) -> dict[str, str]:
    """The entries of ``directory/uniform/time`` as text ({} when there is none)."""
    try:
        text = (Path(directory) / "uniform" / "time").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return {}
    return {key: value.strip().strip('"') for key, value in _ENTRY.findall(text)}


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
