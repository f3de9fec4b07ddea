"""One group of ``stats.h5`` as the statistics build it (written by workflow/statistics/run_statistics.py)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["StatsSection"]


@dataclass(frozen=True)
class StatsSection:
    """One group of ``stats.h5``: arrays by name, each one's unit, and the group's attributes."""

    name: str
    arrays: dict[str, np.ndarray]
    units: dict[str, str]
    attrs: dict = field(default_factory=dict)
