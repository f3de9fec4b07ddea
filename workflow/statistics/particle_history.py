"""The particle history the particle-phase statistics read, and the rows of a time window.

:func:`read_particle_history` is :func:`workflow.run_record.read_history` (the
written rows of ``particles.h5``, ``probe_velocity``, ``fixed``, ``density`` and
``step`` among them). A mapping of arrays is accepted wherever a
history is, so synthetic data go through the same functions as a run.

:class:`HistoryWindow` is the rows of a time window and the time each row
stands for, the weights every particle statistic averages with: row n (the
state at t(n) and the forces of step n) stands for t(n) − t(n−1), from the
previous row's time to its own (the first row of the file from 0), as
``workflow.metrics`` weights its averages, so a coarse ``run.output_every`` or
an adaptive step weighs rows by the time they cover. Equal spacings give every
row the same weight.

A window (t_a, t_b) holds the rows with t_a <= t <= t_b (either side None:
open); a :class:`~workflow.statistics.run_profiles.TimeWindow` with
``start_exclusive`` (a phase, ``start < t <= end``: ``docs/outputs.md``,
"Phases and statistics windows") is honoured too. Unlike the fluid's written
times, row 0 of ``particles.h5`` is a completed step, not the initial state,
so an open window takes every row.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..run_record import History, read_history
from .run_profiles import TimeWindow

__all__ = ["HistoryWindow", "SPHERE_SETS", "WindowLike", "finite_or_none", "history_window", "read_particle_history",
           "require", "sphere_columns_of"]

WindowLike = TimeWindow | tuple[float | None, float | None] | None
"""What a statistics function accepts as its window: a TimeWindow, (t_a, t_b) in s, or None (every row)."""

def read_particle_history(source: Path | str | History) -> History:
    """The arrays of ``particles.h5`` (its written rows) for the particle statistics: the
    metrics' :func:`workflow.run_record.read_history` (one reader of the file); a mapping as is."""
    return read_history(source)


def require(history: History, keys: tuple[str, ...], what: str) -> None:
    """ValueError in one line naming the first of ``keys`` the history lacks."""
    for key in keys:
        if key not in history:
            raise ValueError(
                f"{what}: got a particle history without {key!r}; accepted: one with "
                f"{', '.join(keys)} (workflow.statistics.read_particle_history reads them all)"
            )


@dataclass(frozen=True)
class HistoryWindow:
    """The rows of a window: ``rows`` (indices into the history), ``time`` (s) and ``weight``
    (s: the time each row stands for; uniform ones when the spacings are equal or not all positive)."""

    rows: np.ndarray
    time: np.ndarray
    weight: np.ndarray

    @property
    def start(self) -> float:
        return float(self.time[0] - self.weight[0]) if self.rows.size else float("nan")

    @property
    def end(self) -> float:
        return float(self.time[-1]) if self.rows.size else float("nan")

    @property
    def duration(self) -> float:
        """The time the window's rows stand for, s (the sum of the spacings)."""
        return float(self.weight.sum())


def _bounds(window: WindowLike) -> tuple[float | None, float | None, bool]:
    if window is None:
        return None, None, False
    if isinstance(window, TimeWindow):
        return window.start, window.end, window.start_exclusive
    start, end = window
    return start, end, False


def history_window(history: History, window: WindowLike = None) -> HistoryWindow:
    """The rows of ``history`` inside ``window`` and their weights; ValueError in one line when
    the window holds no row."""
    time = np.asarray(history["time"], dtype=float)
    start, end, exclusive = _bounds(window)
    slack = 1e-9 * max(float(np.abs(time).max()) if time.size else 1.0, 1e-300)
    inside = np.ones(time.shape, dtype=bool)
    if start is not None:
        inside &= (time > start + slack) if exclusive else (time >= start - slack)
    if end is not None:
        inside &= time <= end + slack
    rows = np.flatnonzero(inside)
    if rows.size == 0:
        span = f"{time[0]:.6g} to {time[-1]:.6g} s" if time.size else "none: the history holds no row"
        raise ValueError(f"window: got {start}:{end}; accepted: a window holding rows of the history ({span})")
    spacing = np.diff(time, prepend=0.0)[rows]
    if (spacing > 0).all() and not np.allclose(spacing, spacing[0], rtol=1e-12, atol=0):
        weight = spacing
    else:
        # Equal spacings weigh every row alike; the duration stays the time the rows cover.
        weight = np.full(rows.size, spacing.mean() if (spacing > 0).all() else 1.0)
    return HistoryWindow(rows=rows, time=time[rows], weight=weight)


SPHERE_SETS = ("all", "free")
"""Which spheres a statistic counts: every one, or the free ones (``particles/fixed`` false)."""


def sphere_columns_of(history: History, spheres: str) -> np.ndarray:
    """The columns of the spheres of set ``spheres`` (``SPHERE_SETS``); without ``fixed`` in the
    history every sphere is free. ValueError in one line for another name."""
    if spheres not in SPHERE_SETS:
        raise ValueError(f"spheres: got {spheres!r}; accepted: {' or '.join(SPHERE_SETS)}")
    count = len(np.asarray(history["radius"]))
    if spheres == "all" or "fixed" not in history:
        return np.arange(count)
    return np.flatnonzero(~np.asarray(history["fixed"], dtype=bool).reshape(count))


def finite_or_none(value: float) -> float | None:
    """``value`` as a float, None when it is not finite (so a JSON scalar is valid JSON)."""
    value = float(value)
    return value if np.isfinite(value) else None
