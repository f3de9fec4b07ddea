"""Pairs of points closer than a cutoff: a cell list in numpy, periodic axes by minimum image.

O(N + pairs) memory and time, no Python loop over points (the loop is over
the 27 neighbouring cells). The project's environment has numpy and no
scipy; for the few thousand to a hundred thousand spheres of a scene this is
as fast as a k-d tree (10 000 spheres: a few ms).
"""

from __future__ import annotations

import numpy as np

__all__ = ["close_pairs", "separation"]

_MAX_CELLS = 1 << 21  # cells of the list: memory O(points + this)


def separation(a: np.ndarray, b: np.ndarray, period: np.ndarray) -> np.ndarray:
    """``b - a`` row by row, by minimum image along axes with ``period`` > 0."""
    delta = b - a
    periodic = period > 0
    if periodic.any():
        wrapped = delta[:, periodic]
        wrapped -= period[periodic] * np.round(wrapped / period[periodic])
        delta[:, periodic] = wrapped
    return delta


def close_pairs(
    points: np.ndarray, cutoff: float, low: np.ndarray, period: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every pair ``i < j`` of ``points`` (N x 3) closer than ``cutoff``.

    ``low`` is a corner below every point; ``period`` the length of each
    periodic axis (0 on the others; points of a periodic axis in
    ``[low, low + period]``). Returns ``(i, j, distance)``.
    """
    points = np.asarray(points, dtype=float)
    count = len(points)
    empty = (np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64), np.empty(0))
    if count < 2:
        return empty
    period = np.zeros(3) if period is None else np.asarray(period, dtype=float)
    periodic = period > 0
    extent = points.max(axis=0) - low
    extent = np.where(periodic, period, extent)
    size = max(cutoff, float(extent.max()) / (_MAX_CELLS ** (1 / 3)), 1e-300)
    cells = np.maximum(1, np.floor(extent / size).astype(np.int64))
    cells = np.where(periodic, cells, np.floor(extent / size).astype(np.int64) + 1)
    # A periodic axis of fewer than 3 cells would visit a cell twice; use 1 (all in one).
    cells = np.where(periodic & (cells < 3), 1, cells)
    size_axis = np.where(periodic, period / cells, size)
    index = np.floor((points - low) / size_axis).astype(np.int64)
    index = np.where(periodic, np.mod(index, cells), np.clip(index, 0, cells - 1))
    strides = np.array([cells[1] * cells[2], cells[2], 1], dtype=np.int64)
    key = index @ strides
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    found_i, found_j = [], []
    offsets = np.array(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij")).reshape(3, -1).T
    seen: set[tuple[int, ...]] = set()
    for offset in offsets:
        # Along an axis of one cell every offset is the cell itself (bounded axes too: an offset
        # of -1 there would look outside and find nothing).
        effective = np.where(cells == 1, 0, offset)
        if tuple(effective) in seen:
            continue
        seen.add(tuple(effective))
        neighbour = index + effective
        if periodic.any():
            neighbour = np.where(periodic, np.mod(neighbour, cells), neighbour)
        inside = np.all((neighbour >= 0) & (neighbour < cells), axis=1)
        points_in = np.nonzero(inside)[0]
        target = neighbour[points_in] @ strides
        start = np.searchsorted(sorted_key, target, side="left")
        stop = np.searchsorted(sorted_key, target, side="right")
        counts = stop - start
        if not counts.any():
            continue
        first = np.repeat(points_in, counts)
        # positions start..stop-1 of each run, flattened without a loop
        runs = np.repeat(start - np.concatenate(([0], np.cumsum(counts)[:-1])), counts)
        second = order[np.arange(counts.sum()) + runs]
        keep = first < second
        found_i.append(first[keep])
        found_j.append(second[keep])
    if not found_i:
        return empty
    i = np.concatenate(found_i)
    j = np.concatenate(found_j)
    if (cells == 1).any() or (periodic & (cells < 3)).any():
        pairs = np.unique(np.stack((i, j), axis=1), axis=0)
        i, j = pairs[:, 0], pairs[:, 1]
    distance = np.linalg.norm(separation(points[i], points[j], period), axis=1)
    close = distance < cutoff
    return i[close], j[close], distance[close]
