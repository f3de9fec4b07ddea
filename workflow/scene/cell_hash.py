"""Spheres held in a hash of cells, for random addition: which candidates overlap one, and adding more.

The random arrangement (workflow/scene/generators.py) keeps each size class
of the spheres it has placed in one of these, and judges every candidate
against each class:

- the cells are a little over the class's largest diameter wide (along a
  periodic axis, a whole number of them to the period), so a candidate no
  larger than that overlaps a held sphere only in the 27 cells around its
  own (fewer where a period holds under 3 cells): time per candidate
  independent of the spread of sizes and of the box;
- where the box holds at most ``_DENSE_PER_SPHERE`` cells a sphere of the
  class (a dense class), the table is a slot a cell; otherwise only the
  cells holding a sphere are stored, in an open-addressed table of at least
  twice the class's spheres: memory O(spheres), not O(box);
- two spheres overlap when the squared distance by minimum image is below
  the squared sum of the radii times ``MARGIN`` (1 + 1e-12: every pair
  accepted is apart by a gap >= 0 however the gap is rounded);
- the loops are compiled (``hash_clashes``, ``hash_insert`` in
  workflow/_placing.c); adding with ``only_free`` keeps each candidate
  unless it overlaps a held sphere or one kept before it in the same call
  (random sequential addition within a round).
"""

from __future__ import annotations

import numpy as np

from .._placing import hash_clashes, hash_insert, hash_pairs

__all__ = ["CellHash", "MARGIN"]

MARGIN = 1.0 + 1e-12
"""Squared distance over squared contact below which two spheres count as overlapping."""
_DENSE_PER_SPHERE = 8
"""Cells per sphere of the capacity up to which the table is dense (a slot a cell), beyond
``_DENSE_ALWAYS``."""
_DENSE_ALWAYS = 1 << 16
"""Cells up to which the table is dense whatever its spheres (512 KiB)."""
_WIDER = 1.0 + 1e-9
"""Cells this much wider than the largest diameter: a pair closer than it is never two cells apart, rounded."""


class CellHash:
    """At most ``capacity`` spheres of diameter at most ``largest`` in the box ``low + [0, length]``.

    ``period``: the length of each periodic axis, 0 on the others (a sphere may straddle the faces of a
    periodic axis; candidates are judged by minimum image).
    """

    def __init__(self, low: np.ndarray, length: np.ndarray, period: np.ndarray, largest: float, capacity: int):
        low, length, period = (np.asarray(v, dtype=float) for v in (low, length, period))
        side = np.full(3, float(largest) * _WIDER)
        # whole cells to a period, at most 2^29 (wider cells than that only hold more spheres each)
        divisions = np.where(period > 0, np.clip(np.floor(period / side), 1.0, float(1 << 29)), 0.0)
        side = np.where(period > 0, period / np.where(period > 0, divisions, 1.0), side)
        inverse = np.where(period > 0, 1.0 / np.where(period > 0, period, 1.0), 0.0)
        cells = np.where(period > 0, divisions, np.floor(length / side) + 1)  # a centre at the far face too
        dense = float(np.prod(cells)) <= _DENSE_PER_SPHERE * max(int(capacity), 1) + _DENSE_ALWAYS
        self.geometry = np.concatenate([low, side, period, inverse, divisions, cells if dense else np.zeros(3),
                                        [float(largest)]])
        self.largest = float(largest)
        if dense:  # a slot per cell: no key to compare (a dense box of spheres)
            slots = int(np.prod(cells))
        else:
            slots = 16
            while slots < 2 * max(int(capacity), 1):
                slots <<= 1
        self.slot_cell = np.zeros((1 if dense else slots, 3), dtype=np.int64)
        self.slot_first = np.full(slots, -1, dtype=np.int64)
        self.next = np.full(max(int(capacity), 1), -1, dtype=np.int64)
        self.spheres = np.empty((len(self.next), 4))  # centre and diameter: one cache line a sphere
        self.count = 0
        self.ids = np.empty(0, dtype=np.int64)  # for ``pairs``: each held sphere's id and tolerance
        self.tolerance = np.empty(0)

    def _arrays(self) -> tuple:
        return self.slot_cell, self.slot_first, self.next, self.spheres, self.geometry, MARGIN

    def clashes(self, points: np.ndarray, size: np.ndarray, clash: np.ndarray | None = None) -> np.ndarray:
        """Which candidates (centres ``points``, diameters ``size``, each at most the cells' diameter) overlap
        a held sphere; with ``clash`` (uint8, updated in place), only those not yet marked are judged."""
        points = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
        flags = np.zeros(len(points), dtype=np.uint8) if clash is None else clash
        if self.count:
            hash_clashes(*self._arrays(), points, np.ascontiguousarray(size, dtype=float), flags)
        return flags

    def cell_order(self, points: np.ndarray) -> np.ndarray:
        """An order of ``points`` cell by cell (x slowest)."""
        cell = np.floor((points - self.geometry[:3]) / self.geometry[3:6]).astype(np.int64)
        cell -= cell.min(axis=0) if len(cell) else 0
        span = cell.max(axis=0) + 1 if len(cell) else np.ones(3, dtype=np.int64)
        return np.argsort((cell[:, 0] * span[1] + cell[:, 1]) * span[2] + cell[:, 2])

    def add(self, points: np.ndarray, size: np.ndarray, only_free: bool = False) -> np.ndarray:
        """Hold the spheres (in order); with ``only_free``, each only if it overlaps no sphere held before it.
        Returns which were kept."""
        points = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
        kept = np.empty(len(points), dtype=np.uint8)
        self.count = hash_insert(*self._arrays(), self.count, points, np.ascontiguousarray(size, dtype=float),
                                 only_free, kept)
        return kept.astype(bool)

    def pairs(self, points: np.ndarray, size: np.ndarray, ids: np.ndarray, tolerance: np.ndarray, scale: float,
              insert: bool, max_pairs: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The held spheres each of ``points`` (diameters ``size``, ids, tolerances) overlaps beyond the pair's
        tolerance (the smaller of the two): ``(id, held id, gap)``, at most ``max_pairs`` (the search stops
        there); with ``insert``, each is held after it is judged. ``scale``: the table's largest over the
        largest diameter held (>= 1, the reach of a clearance)."""
        if not len(self.ids):
            self.ids = np.full(len(self.next), -1, dtype=np.int64)
            self.tolerance = np.zeros(len(self.next))
        out_i, out_j = np.empty(max_pairs, dtype=np.int64), np.empty(max_pairs, dtype=np.int64)
        out_gap = np.empty(max_pairs)
        arrays = self._arrays()[:5]
        found, self.count = hash_pairs(
            *arrays, self.ids, self.tolerance, self.count, np.ascontiguousarray(points, dtype=float).reshape(-1, 3),
            np.ascontiguousarray(size, dtype=float), np.ascontiguousarray(ids, dtype=np.int64),
            np.ascontiguousarray(tolerance, dtype=float), float(scale), bool(insert), int(max_pairs),
            out_i, out_j, out_gap)
        return out_i[:found], out_j[:found], out_gap[:found]

    def placed(self) -> tuple[np.ndarray, np.ndarray]:
        """Centres (N x 3) and diameters of the spheres held, in the order they came."""
        return self.spheres[:self.count, :3].copy(), self.spheres[:self.count, 3].copy()
