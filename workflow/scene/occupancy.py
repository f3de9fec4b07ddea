"""A dense occupancy grid of the size class being placed, and first-come thinning of a round's candidates.

The random arrangement (workflow/scene/generators.py) judges tens of
candidates per sphere it places near phi 0.3 (random sequential addition:
most land in the exclusion shell of a placed sphere). Against the sphere's
own class it looks them up here:

- the box is cut into cells less than ``d_min / sqrt(3)`` wide (``d_min``
  the class's smallest diameter), so that a cell holds at most one centre
  (two centres in one cell are closer than its diagonal, hence overlap): the
  grid is one dense int32 array, the index of the centre in each cell or -1,
  padded with the stencil's reach (empty beyond a wall, the periodic images
  along a periodic axis), so that a neighbour cell is the candidate's cell
  plus a fixed flat offset;
- a candidate is judged against its own cell, then the cells of a fixed
  stencil for the octant of its cell it lies in (those whose nearest point
  is closer than the class's largest diameter to that octant: 91 for one
  diameter, where the whole cell's would be 117; the other octants' are its
  mirror images), nearest first, and dropped at the first centre it
  overlaps: a compiled loop per candidate (``occupancy_free`` in
  workflow/_placing.c; as numpy passes, a block of cells at a time, it
  was half the source's time at 200 000 spheres), no sort and no search; an
  empty grid judges nothing;
- a centre is written into its cell, and into its images when it lies near
  the face of a periodic axis, as it is placed.

Memory: the grid's cells, about 2.7 / phi per sphere of the class
(9 at phi 0.3); ``affordable`` says when that stays O(spheres).
"""

from __future__ import annotations

import math
from itertools import product

import numpy as np

from .._placing import occupancy_free
from .cell_hash import CellHash

__all__ = ["OccupancyGrid", "first_come"]

_CELLS_PER_SPHERE = 64
"""Grid cells per sphere of the class above which the grid is not used (beyond a fixed 2^20)."""
_MARGIN = 1.0 + 1e-12
"""Squared distance over squared contact below which two spheres count as overlapping."""


class OccupancyGrid:
    """The spheres of one size class (diameters ``smallest`` to ``largest``) in the box ``low + [0, length]``.

    ``period``: the length of each periodic axis, 0 on the others (a sphere
    may straddle the faces of a periodic axis). ``capacity``: the spheres
    the class can hold at most.
    """

    def __init__(self, low: np.ndarray, length: np.ndarray, period: np.ndarray, smallest: float, largest: float,
                 capacity: int):
        self.low, self.period = np.asarray(low, float), np.asarray(period, float)
        self.cells, self.side = _cells(length, smallest)
        self.stencil = _stencil(self.side, largest)  # (S, 3) cell offsets from the low octant, nearest first
        self.pad = np.max(np.abs(self.stencil), axis=0)
        shape = self.cells + 2 * self.pad
        self.strides = np.array([shape[1] * shape[2], shape[2], 1], dtype=np.int64)
        # per octant of the cell (bits x, y, z: the upper half), the stencil mirrored, each offset a step in
        # the flat padded grid (walked nearest first, in _placing.c: most candidates go at the first cells)
        mirrors = np.array([[-1 if octant & bit else 1 for bit in (4, 2, 1)] for octant in range(8)])
        self.steps = np.ascontiguousarray(
            [(self.stencil[1:] * mirror) @ self.strides for mirror in mirrors], dtype=np.int64)
        self.table = np.full(int(np.prod(shape)), -1, dtype=np.int32)
        self.centres = np.empty((3, capacity))  # axis by axis: contiguous gathers
        self.diameters = np.empty(capacity)
        self.count = 0
        self.single = smallest == largest  # one diameter: the contact distance is that diameter

    @staticmethod
    def affordable(length: np.ndarray, smallest: float, largest: float, spheres: int) -> bool:
        """Whether the padded grid of such a class holds at most O(spheres) cells."""
        cells, side = _cells(length, smallest, judged=False)
        reach = np.ceil(largest / side) + 1
        return float(np.prod(cells + 2 * reach)) <= _CELLS_PER_SPHERE * spheres + (1 << 20)

    def clashes(self, points: np.ndarray, size: np.ndarray) -> np.ndarray:
        """Which candidates (centres ``points``, diameters ``size``) overlap a sphere of the grid."""
        if not self.count:
            return np.zeros(len(points), dtype=bool)
        scaled = (points - self.low) / self.side
        index = np.floor(scaled).astype(np.int64)
        np.clip(index, 0, self.cells - 1, out=index)
        octant = (scaled - index >= 0.5) @ np.array([4, 2, 1], dtype=np.int64)
        at = (index + self.pad) @ self.strides
        inverse = np.where(self.period > 0, 1.0 / np.where(self.period > 0, self.period, 1.0), 0.0)
        single = self.single and bool(np.all(size == self.diameters[0]))
        # each candidate against its own cell, then its octant's stencil nearest first, dropped at the first
        # centre it overlaps: closer than the sum of the radii, by a margin (1e-12 of it) that keeps every
        # pair accepted apart by a gap >= 0 however the gap is rounded; in the order of their cells (the
        # walks of neighbours share the cache: faster at 200 000 spheres when tried while choosing)
        order = np.argsort(at)
        judged = np.empty(len(points), dtype=np.uint8)
        occupancy_free(self.table, self.centres, self.centres.shape[1], self.diameters, at[order],
                       octant[order], self.steps, np.ascontiguousarray(points[order], dtype=float),
                       np.ascontiguousarray(size[order], dtype=float), self.period, inverse, single, _MARGIN,
                       judged)
        free = np.empty(len(points), dtype=np.uint8)
        free[order] = judged
        return free == 0

    def add(self, points: np.ndarray, size: np.ndarray) -> None:
        """Place spheres that overlap none of the grid nor each other."""
        first, count = self.count, len(points)
        self.centres[:, first:first + count] = points.T
        self.diameters[first:first + count] = size
        self.count += count
        ids = np.arange(first, first + count, dtype=np.int32)
        index = np.clip(np.floor((points - self.low) / self.side).astype(np.int64), 0, self.cells - 1)
        index += self.pad
        flat = index @ self.strides
        self.table[flat] = ids
        images = []  # per axis, the shifts in whole periods that land in the padded grid, and whose
        for axis in range(3):
            wraps = int(math.ceil(self.pad[axis] / self.cells[axis])) if self.period[axis] > 0 else 0
            moved = [(shift, index[:, axis] + shift * self.cells[axis]) for shift in range(-wraps, wraps + 1) if shift]
            span = self.cells[axis] + 2 * self.pad[axis]
            images.append([(0, None)] + [(shift, (cell >= 0) & (cell < span)) for shift, cell in moved])
        for shifts in product(*images):
            which = [inside for _, inside in shifts if inside is not None]
            if not which:
                continue  # the cell itself, written above
            near = np.flatnonzero(np.logical_and.reduce(which))
            step = sum(shift * self.cells[axis] * self.strides[axis] for axis, (shift, _) in enumerate(shifts))
            self.table[flat[near] + step] = ids[near]

    def placed(self) -> tuple[np.ndarray, np.ndarray]:
        """Centres (N x 3) and diameters of the spheres placed."""
        return self.centres[:, :self.count].T.copy(), self.diameters[:self.count].copy()


def _cells(length: np.ndarray, smallest: float, judged: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Cells per axis and their width: strictly below ``smallest / sqrt(3)``, the box cut evenly."""
    per_axis = np.floor(np.asarray(length, float) * math.sqrt(3.0) / smallest * (1 + 1e-9)) + 1
    if not judged:
        return per_axis, np.asarray(length, float) / per_axis
    cells = per_axis.astype(np.int64)
    return cells, np.asarray(length, float) / cells


def _stencil(side: np.ndarray, largest: float) -> np.ndarray:
    """Cell offsets whose nearest point lies closer than ``largest`` (by a margin of 1e-9) to some point of the
    low octant of the cell (``[0, side / 2]`` on each axis), nearest first; another octant's: these mirrored."""
    reach = np.ceil(largest / side).astype(np.int64) + 1
    offsets = np.array(list(product(*[range(-r, r + 1) for r in reach])), dtype=np.int64)
    gap = np.where(offsets >= 1, offsets - 0.5, np.maximum(-offsets - 1, 0)) * side  # per axis, nearest faces
    nearest = np.sum(gap * gap, axis=1)
    within = nearest < (largest * (1 + 1e-9)) ** 2
    offsets, nearest = offsets[within], nearest[within]
    order = np.lexsort((np.sum(offsets * offsets, axis=1), nearest))
    return offsets[order]


def first_come(points: np.ndarray, size: np.ndarray, width: float, low: np.ndarray, period: np.ndarray) -> np.ndarray:
    """Which candidates to keep, in their order: each kept unless it overlaps an earlier one that is kept.

    Random sequential addition within the round (a candidate that overlaps
    only dropped ones is kept): the candidates added in order to an empty
    cell hash of cells ``width`` wide (at least every candidate's diameter;
    workflow/scene/cell_hash.py), each only if it overlaps none held.
    """
    points = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
    if len(size) != len(points):
        raise ValueError("first_come: a diameter per candidate")
    period = np.asarray(period, dtype=float)
    if not len(points):
        return np.zeros(0, dtype=bool)
    start = np.where(period > 0, low, np.minimum(low, points.min(axis=0)))  # the cells cover every candidate
    length = np.where(period > 0, period, points.max(axis=0) - start)
    return CellHash(start, length, period, width, len(points)).add(points, size, only_free=True)
