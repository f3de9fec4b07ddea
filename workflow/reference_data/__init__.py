"""Reference data shipped with entrain (see README.md here for their sources): curves (CSV) and the
numbers of reference studies (``<name>.json``: ``load_study``)."""

from __future__ import annotations

from pathlib import Path

import json

import numpy as np

__all__ = ["available", "load_columns", "load_curve", "load_study", "studies"]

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


def load_columns(name: str) -> dict[str, np.ndarray]:
    """Every column of a table by its name (lines starting with '#' skipped, then a name row)."""
    lines = [line for line in (_HERE / name).read_text(encoding="utf-8").splitlines()
             if line and not line.startswith("#")]
    names = lines[0].split(",")
    table = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    return {column: table[:, i] for i, column in enumerate(names)}


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def studies() -> list[str]:
    """Names of the studies whose numbers are shipped (``<name>.json``), e.g. ``ji2013``."""
    return sorted(p.stem for p in _HERE.glob("*.json"))


def load_study(name: str) -> dict:
    """A study's numbers with their source (``name``, ``doi``, ``source``, tables); ValueError in one
    line naming ``--reference`` for a name not shipped."""
    if name not in studies():
        raise ValueError(f"--reference: got {name!r}; accepted: {', '.join(studies())}")
    return json.loads((_HERE / f"{name}.json").read_text(encoding="utf-8"))
