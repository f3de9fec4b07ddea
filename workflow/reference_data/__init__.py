"""Reference curves shipped with entrain (see README.md here for their sources)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["available", "load_curve"]

_HERE = Path(__file__).parent


def available() -> list[str]:
    """File names of the shipped curves."""
    return sorted(p.name for p in _HERE.glob("*.csv"))


def load_curve(name: str) -> tuple[np.ndarray, np.ndarray]:
    """The two columns of a curve (header lines start with '#', then a name row)."""
    rows = []
    for line in (_HERE / name).read_text().splitlines():
        fields = line.split(",")
        if line.startswith("#") or len(fields) < 2 or not _is_number(fields[0]):
            continue
        rows.append((float(fields[0]), float(fields[1])))
    numbers = np.array(rows)
    return numbers[:, 0], numbers[:, 1]


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
