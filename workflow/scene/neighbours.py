"""Pairs of spheres closer than their reach: cell lists by size class, in numpy, periodic axes by minimum image.

The search behind the entrainment clusters (``close_pairs``); the overlap
check (``first_overlaps``) takes the same size classes into the compiled cell
hashes of workflow/scene/cell_hash.py (each class's spheres held as they are
judged: no list of candidate pairs), and falls back to these lists only for
centres beyond the hash's index range:

- spheres are sorted into size classes by powers of 2 of their reach (as in
  hierarchical grids): class L holds reaches in (r_max / 2^(L+1), r_max / 2^L];
- each class has its own cell list, cells as wide as its largest diameter, so
  a cell holds a bounded number of spheres that do not overlap whatever the
  spread of sizes (one big sphere does not coarsen the grid of the small ones);
- pairs within a class come from the cell and its 13 "forward" neighbours
  (each pair once); a sphere of a smaller class is looked up in the 27 cells
  around it in each larger class's list (its reach is below that class's);
- a cell list is kept sparse (the occupied cells sorted by key; no array over
  the empty cells), so memory is O(spheres) whatever the box;
- candidate pairs come in chunks of at most ``CHUNK`` pairs, judged as they
  come: the overlap search stops at the first chunk holding an overlap, so
  20 000 spheres at one point cost one chunk, not 2 x 10^8 pairs.

Time and memory O(N log N) for spheres that do not overlap (a bounded number
of candidates per sphere and class); the loops in Python are over classes,
the 27 cell offsets and chunks, never over spheres.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from .cell_hash import CellHash

__all__ = [
    "CHUNK", "CellList", "candidate_pairs", "close_pairs", "first_overlaps", "pair_distance", "separation",
    "size_classes",
]

FIRST_PAIRS = 1 << 12
"""Overlapping pairs the overlap search reports at most (it stops there: a set where every pair overlaps
costs this many, not N^2)."""
CHUNK = 1 << 18
"""Candidate pairs judged at a time (about 80 bytes of work arrays each: ~20 MiB)."""

_OFFSETS = np.array(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij")).reshape(3, -1).T
_FORWARD = _OFFSETS[[tuple(o) > (0, 0, 0) for o in _OFFSETS]]  # 13: one of each pair o, -o
_EMPTY = np.empty(0, dtype=np.int64)


def separation(a: np.ndarray, b: np.ndarray, period: np.ndarray) -> np.ndarray:
    """``b - a`` row by row, by minimum image along axes with ``period`` > 0."""
    delta = b - a
    periodic = period > 0
    if periodic.any():
        wrapped = delta[:, periodic]
        wrapped -= period[periodic] * np.round(wrapped / period[periodic])
        delta[:, periodic] = wrapped
    return delta


def pair_distance(
    points: np.ndarray, i: np.ndarray, j: np.ndarray, period: np.ndarray, others: np.ndarray | None = None
) -> np.ndarray:
    """|x_j - x_i| by minimum image, ``x_i`` of ``points`` and ``x_j`` of ``others`` (default: ``points``),
    one axis at a time (work arrays of len(i), not len(i) x 3)."""
    others = points if others is None else others
    total = np.zeros(len(i))
    for axis in range(3):
        delta = others[j, axis] - points[i, axis]
        if period[axis] > 0:
            delta -= period[axis] * np.round(delta / period[axis])
        total += delta * delta
    return np.sqrt(total)


def _runs(query: np.ndarray, start: np.ndarray, stop: np.ndarray, order: np.ndarray) -> Iterator[tuple]:
    """``(query[k], order[p])`` for p in ``start[k]..stop[k]-1``, in chunks of about ``CHUNK`` pairs."""
    counts = stop - start
    keep = counts > 0
    query, start, counts = query[keep], start[keep], counts[keep]
    if not len(counts):
        return
    total = np.cumsum(counts)
    first = 0
    while first < len(counts):
        done = total[first - 1] if first else 0
        last = max(int(np.searchsorted(total, done + CHUNK, side="right")), first + 1)
        c = counts[first:last]
        base = np.repeat(start[first:last] - (np.cumsum(c) - c), c)
        yield np.repeat(query[first:last], c), order[np.arange(int(c.sum())) + base]
        first = last


class CellList:
    """``points`` (N x 3) binned in cubic cells about ``cell`` wide, sparse (occupied cells only).

    Along a periodic axis (``period`` > 0; points in ``[low, low + period]``)
    the period is cut into whole cells, at least ``cell`` wide; fewer than 3 of
    them become one (so that no cell is its own neighbour twice). Cells are
    keyed linearly over the occupied range (with a dense table of where each
    cell's points start when that range holds few cells more than points), or
    by rank along each axis when the range does not fit in an int64 (points
    clustered in a huge box): memory O(N) either way.
    """

    def __init__(self, points: np.ndarray, cell: float, low: np.ndarray, period: np.ndarray):
        self.points = points
        self.low = np.asarray(low, dtype=float)
        period = np.asarray(period, dtype=float)
        periodic = period > 0
        span = float(np.max(np.where(periodic, period, np.ptp(points, axis=0) if len(points) else 0.0)))
        cell = max(float(cell), span * 2.0**-40, 1e-300)  # cell indices stay below 2^41
        whole = np.floor(np.where(periodic, period, 0.0) / cell).astype(np.int64)
        self.wrap = np.where(periodic, np.where(whole < 3, 1, whole), 0)  # cells along periodic axes
        self.side = np.where(periodic, period / np.maximum(self.wrap, 1), cell)
        index = self.cells_of(points)
        if len(points):  # the occupied range and one cell around it; along a periodic axis all of it
            self.lowest = np.where(periodic, 0, index.min(axis=0) - 1)
            self.extent = np.where(periodic, self.wrap, index.max(axis=0) + 2 - self.lowest)
        else:
            self.lowest, self.extent = np.zeros(3, dtype=np.int64), np.ones(3, dtype=np.int64)
        cells = float(np.prod(self.extent.astype(float)))
        self.linear = cells < 2.0**62
        if not self.linear:
            self.axes = [np.unique(index[:, a]) for a in range(3)]
            ranks = [np.searchsorted(self.axes[a], index[:, a]) for a in range(3)]
            self.planes = np.unique(ranks[0] * len(self.axes[1]) + ranks[1])
        key = self.keys(index)
        self.order = np.argsort(key, kind="stable")
        self.sorted_key = key[self.order]
        self.head = None  # where each cell's points start in ``order``, when that table is small
        if self.linear and cells <= 8 * len(points) + 65536:
            self.head = np.searchsorted(self.sorted_key, np.arange(int(cells) + 1))
        single = self.wrap == 1  # along it every offset is the cell itself
        self.forward = _FORWARD[~np.any(_FORWARD[:, single] != 0, axis=1)]
        self.around = _OFFSETS[~np.any(_OFFSETS[:, single] != 0, axis=1)]

    def cells_of(self, points: np.ndarray) -> np.ndarray:
        """(M, 3) int64 cell indices of ``points`` (wrapped along periodic axes)."""
        index = np.floor((points - self.low) / self.side).astype(np.int64)
        return np.where(self.wrap > 0, np.mod(index, np.maximum(self.wrap, 1)), index)

    def keys(self, index: np.ndarray) -> np.ndarray:
        """The key of each cell index (M, 3), -1 where no point of the list can be."""
        if self.linear:
            shifted = index - self.lowest
            inside = np.all((shifted >= 0) & (shifted < self.extent), axis=1)
            key = (shifted[:, 0] * self.extent[1] + shifted[:, 1]) * self.extent[2] + shifted[:, 2]
            return np.where(inside, key, -1)
        found = np.ones(len(index), dtype=bool)
        ranks = []
        for axis, values in enumerate(self.axes):
            rank = np.minimum(np.searchsorted(values, index[:, axis]), len(values) - 1)
            found &= values[rank] == index[:, axis]
            ranks.append(rank)
        plane = ranks[0] * len(self.axes[1]) + ranks[1]
        at = np.minimum(np.searchsorted(self.planes, plane), len(self.planes) - 1)
        found &= self.planes[at] == plane
        return np.where(found, at * len(self.axes[2]) + ranks[2], -1)

    def _spans(self, key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where the points of each cell (by key, -1: none) lie in ``order``: ``start`` to ``stop``."""
        missing = key < 0
        if self.head is not None:
            key = np.where(missing, 0, key)
            start, stop = self.head[key], self.head[key + 1]
        else:
            start = np.searchsorted(self.sorted_key, key, side="left")
            stop = np.searchsorted(self.sorted_key, key, side="right")
        stop[missing] = start[missing]
        return start, stop

    def _offset_spans(self, index: np.ndarray, offsets: np.ndarray) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """For each offset, the spans of the cells ``index + offset`` (wrapped along periodic axes)."""
        if not self.linear:
            for offset in offsets:
                moved = index + offset
                moved = np.where(self.wrap > 0, np.mod(moved, np.maximum(self.wrap, 1)), moved)
                yield self._spans(self.keys(moved))
            return
        shifted = index - self.lowest
        strides = (self.extent[1] * self.extent[2], self.extent[2], 1)
        inside = np.all((shifted >= 0) & (shifted < self.extent), axis=1)
        base = (shifted[:, 0] * self.extent[1] + shifted[:, 1]) * self.extent[2] + shifted[:, 2]
        for offset in offsets:  # one axis at a time, only those the offset moves along
            key, valid = base.copy(), inside.copy()
            for axis in np.flatnonzero(offset):
                step = int(offset[axis])
                if self.wrap[axis] > 0:
                    column = shifted[:, axis]
                    key += (np.mod(column + step, self.wrap[axis]) - column) * strides[axis]
                else:
                    moved = shifted[:, axis] + step
                    valid &= (moved >= 0) & (moved < self.extent[axis])
                    key += step * strides[axis]
            key[~valid] = -1
            yield self._spans(key)

    def pairs(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Chunks ``(i, j)`` of the pairs of points in the same or neighbouring cells, each pair once:
        those of a cell first, then those of the 13 forward neighbours."""
        if len(self.order) < 2:
            return
        ordered = self.order
        _, stop = self._spans(self.sorted_key)
        yield from _runs(ordered, np.arange(len(ordered)) + 1, stop, ordered)
        for start, stop in self._offset_spans(self.cells_of(self.points[ordered]), self.forward):
            yield from _runs(ordered, start, stop, ordered)

    def near(self, points: np.ndarray) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Chunks ``(q, j)``: each query point q with the listed points j of the 27 cells around it."""
        if not len(self.order) or not len(points):
            return
        index = self.cells_of(points)
        query = np.lexsort(index.T[::-1])  # by cell: the look-ups run in order
        for start, stop in self._offset_spans(index[query], self.around):
            yield from _runs(query, start, stop, self.order)


def size_classes(reach: np.ndarray, ratio: float = 2.0) -> list[np.ndarray]:
    """Indices of ``reach`` (> 0) by class, largest first: class L holds (r_max / q^(L+1), r_max / q^L],
    q = ``ratio``."""
    with np.errstate(divide="ignore", over="ignore"):
        level = np.floor(np.log2(float(reach.max()) / reach) / np.log2(ratio))
    level = np.clip(np.nan_to_num(level, nan=0.0, posinf=4096.0), 0, 4096).astype(np.int64)
    order = np.argsort(-reach, kind="stable")  # classes contiguous and by decreasing reach, whatever log2 rounds
    level = np.maximum.accumulate(level[order])
    cuts = np.flatnonzero(np.diff(level)) + 1
    return np.split(order, cuts)


def candidate_pairs(
    points: np.ndarray, reach: np.ndarray, low: np.ndarray, period: np.ndarray
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Chunks ``(i, j)`` of pairs of ``points`` that may be closer than ``reach[i] + reach[j]``: every such
    pair once (among others), class by class, largest first; a class's own pairs before those of the
    smaller spheres near it. Non-finite points pair with nothing."""
    usable = np.flatnonzero(np.all(np.isfinite(points), axis=1) & (reach > 0))
    if len(usable) < 2:
        return
    classes = [usable[c] for c in size_classes(reach[usable])]
    for level, members in enumerate(classes):
        largest = float(reach[members].max())
        smaller = np.concatenate(classes[level + 1:]) if level + 1 < len(classes) else _EMPTY
        below = float(reach[smaller].max()) if len(smaller) else 0.0
        grid = CellList(points[members], largest + max(largest, below), low, period)
        for a, b in grid.pairs():
            yield members[a], members[b]
        for q, b in grid.near(points[smaller]):
            yield smaller[q], members[b]


def first_overlaps(
    points: np.ndarray, radius: np.ndarray, low: np.ndarray, period: np.ndarray | None = None,
    tolerance: float | np.ndarray = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The overlapping pairs ``(i, j, gap)`` found in the first size class that holds any (empty arrays: no
    two spheres overlap), at most ``FIRST_PAIRS``. Spheres overlap when their gap, ``distance - (r_i +
    r_j)``, is below ``-tolerance * (r_i + r_j)`` (touching is not overlapping; a negative ``tolerance`` asks
    for a clearance); ``tolerance`` one number, or one per sphere (a pair takes the smaller of its two).

    Class by class, largest first (``size_classes``), each class's spheres held in a cell hash
    (workflow/scene/cell_hash.py) as they are judged, against the class's earlier ones and every larger
    class: a compiled loop, O(spheres) whatever the spread, stopping at the class that holds an overlap
    (or at ``FIRST_PAIRS`` pairs). Non-finite points pair with nothing; a set with a centre too far from
    the others for the cells' integer index (beyond 10^12 of its largest diameters) is searched by the
    numpy cell lists instead (``candidate_pairs``)."""
    points = np.asarray(points, dtype=float)
    radius = np.asarray(radius, dtype=float)
    period = np.zeros(3) if period is None else np.asarray(period, dtype=float)
    tolerance = np.broadcast_to(np.asarray(tolerance, dtype=float), radius.shape)
    lowest = float(tolerance.min()) if tolerance.size else 0.0
    scale = max(1.0, 1.0 - lowest)
    usable = np.flatnonzero(np.all(np.isfinite(points), axis=1) & (radius > 0))
    if len(usable) < 2:
        return _EMPTY, _EMPTY, np.empty(0)
    held = points[usable]
    start = np.where(period > 0, np.asarray(low, dtype=float), held.min(axis=0))
    length = np.where(period > 0, period, held.max(axis=0) - start)
    largest = 2.0 * float(radius[usable].max()) * scale
    if np.any(np.abs(held - start) > 1e12 * largest):
        return _first_overlaps_by_cell_lists(points, radius, low, period, tolerance, scale)
    classes: list[CellHash] = []
    for members in size_classes(radius[usable]):
        ids = usable[members]
        own = CellHash(start, length, period, 2.0 * float(radius[ids].max()) * scale, len(ids))
        ids = ids[own.cell_order(points[ids])]  # cell by cell: neighbours one after another share the cache
        size = 2.0 * radius[ids]
        found = [other.pairs(points[ids], size, ids, tolerance[ids], scale, False, FIRST_PAIRS) for other in classes]
        found.append(own.pairs(points[ids], size, ids, tolerance[ids], scale, True, FIRST_PAIRS))
        i, j, gap = (np.concatenate(part)[:FIRST_PAIRS] for part in zip(*found))
        if len(i):
            return np.minimum(i, j), np.maximum(i, j), gap  # each pair as (lower id, higher id)
        classes.append(own)
    return _EMPTY, _EMPTY, np.empty(0)


def _first_overlaps_by_cell_lists(points: np.ndarray, radius: np.ndarray, low: np.ndarray, period: np.ndarray,
                                  tolerance: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``first_overlaps`` by the numpy cell lists, for centres beyond the cell hash's index range."""
    for i, j in candidate_pairs(points, radius * scale, low, period):
        contact = radius[i] + radius[j]
        gap = pair_distance(points, i, j, period) - contact
        bad = gap < -np.minimum(tolerance[i], tolerance[j]) * contact
        if bad.any():
            return i[bad], j[bad], gap[bad]
    return _EMPTY, _EMPTY, np.empty(0)


def close_pairs(
    points: np.ndarray, cutoff: float, low: np.ndarray, period: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every pair ``i < j`` of ``points`` (N x 3) closer than ``cutoff``.

    ``low`` is a corner below every point; ``period`` the length of each
    periodic axis (0 on the others; points of a periodic axis in
    ``[low, low + period]``). Returns ``(i, j, distance)``. Work and memory
    follow the points and the pairs found (candidates are judged in chunks).
    """
    points = np.asarray(points, dtype=float)
    period = np.zeros(3) if period is None else np.asarray(period, dtype=float)
    found_i, found_j, found_d = [_EMPTY], [_EMPTY], [np.empty(0)]
    if cutoff > 0 and len(points) >= 2:
        for i, j in candidate_pairs(points, np.full(len(points), 0.5 * float(cutoff)), low, period):
            distance = pair_distance(points, i, j, period)
            close = distance < cutoff
            found_i.append(np.minimum(i[close], j[close]))
            found_j.append(np.maximum(i[close], j[close]))
            found_d.append(distance[close])
    return np.concatenate(found_i), np.concatenate(found_j), np.concatenate(found_d)
