"""A dense occupancy grid of one size class of spheres, and first-come thinning of a round's candidates.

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
  mirror images), nearest first, a block of 1, 1, 2, 4, ... cells at a time,
  and dropped at the first centre it overlaps: one gather of the grid per
  cell and survivor, no sort and no search; an empty grid judges nothing;
- a centre is written into its cell, and into its images when it lies near
  the face of a periodic axis, as it is placed.

Memory: the grid's cells, about 2.7 / phi per sphere of the class
(9 at phi 0.3); ``affordable`` says when that stays O(spheres).
"""

from __future__ import annotations

import math
from itertools import product

import numpy as np

from .neighbours import CellList, pair_distance

__all__ = ["OccupancyGrid", "first_come"]

_CELLS_PER_SPHERE = 64
"""Grid cells per sphere of the class above which the grid is not used (beyond a fixed 2^20)."""
_MARGIN = 1.0 + 1e-12
"""Squared distance over squared contact below which two spheres count as overlapping."""
_SMALL = 256
"""Candidates below which first_come compares every pair (fewer calls than a cell list)."""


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
        # the flat padded grid, in blocks (a few gathers per numpy call; most candidates still go early)
        self.blocks = []
        for octant in range(8):
            mirror = np.array([-1 if octant & bit else 1 for bit in (4, 2, 1)])
            steps = (self.stencil[1:] * mirror) @ self.strides
            self.blocks.append([steps[None, a:b] for a, b in _blocks(len(steps))])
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
        octant = (scaled - index >= 0.5) @ np.array([4, 2, 1])
        at = (index + self.pad) @ self.strides
        axes = [np.ascontiguousarray(points[:, a]) for a in range(3)]
        inverse = np.where(self.period > 0, 1.0 / np.where(self.period > 0, self.period, 1.0), 0.0)
        single = self.single and bool(np.all(size == self.diameters[0]))
        alive = np.flatnonzero(self.table[at] < 0)  # a centre in its own cell is closer than the cell's diagonal
        octant = octant[alive]
        free = [self._walk(group, at[group], self.blocks[which], axes, size, inverse, single)
                for which in range(8) for group in [alive[octant == which]]]
        clash = np.ones(len(points), dtype=bool)
        clash[np.concatenate(free)] = False
        return clash

    def _walk(self, alive: np.ndarray, at: np.ndarray, blocks: list[np.ndarray], axes: list[np.ndarray],
              size: np.ndarray, inverse: np.ndarray, single: bool) -> np.ndarray:
        """The candidates ``alive`` (in the cells ``at``) that overlap no centre in the cells ``blocks`` steps
        away, judged block by block and dropped at the first overlap."""
        for steps in blocks:
            if not len(alive):
                break
            held = self.table[at[:, None] + steps]
            r, c = np.nonzero(held >= 0)
            if not len(r):
                continue
            j, k = held[r, c], alive[r]
            total = np.zeros(len(r))
            for axis in range(3):  # by minimum image
                delta = self.centres[axis][j] - axes[axis][k]
                if inverse[axis]:
                    delta -= self.period[axis] * np.round(delta * inverse[axis])
                total += delta * delta
            # closer than the sum of the radii, by a margin (1e-12 of it) that keeps every pair accepted
            # apart by a gap >= 0 however the gap is rounded
            contact = self.diameters[0] if single else 0.5 * (size[k] + self.diameters[j])
            hit = total < contact * contact * _MARGIN
            if hit.any():
                keep = np.ones(len(alive), dtype=bool)
                keep[r[hit]] = False
                alive, at = alive[keep], at[keep]
        return alive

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


def _blocks(count: int) -> list[tuple[int, int]]:
    """The stencil's steps ``0..count`` in blocks of 1, 1, 2, 4, 8, ... (nearest first)."""
    edges = [0] + [1 << k for k in range(count.bit_length()) if 1 << k < count] + [count]
    return list(zip(edges[:-1], edges[1:]))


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
    only dropped ones is kept), decided for all at once: a candidate with no
    undecided or kept earlier neighbour is kept, one with a kept earlier
    neighbour dropped, until none is left undecided (each pass decides at
    least the first undecided one). ``width``: at least every candidate's
    diameter.
    """
    count = len(points)
    if count < 2:
        return np.ones(count, dtype=bool)
    if count <= _SMALL:
        a, b = np.triu_indices(count, 1)
        chunks = [(a, b)]
    else:
        chunks = CellList(points, width, low, period).pairs()
    earlier, later = [], []
    for a, b in chunks:
        overlap = pair_distance(points, a, b, period) < 0.5 * (size[a] + size[b])
        earlier.append(np.minimum(a, b)[overlap])
        later.append(np.maximum(a, b)[overlap])
    if not earlier or not sum(len(e) for e in earlier):
        return np.ones(count, dtype=bool)
    earlier, later = np.concatenate(earlier), np.concatenate(later)
    undecided, kept, dropped = 0, 1, 2
    state = np.zeros(count, dtype=np.int8)
    while np.any(state == undecided):
        blocked = np.zeros(count, dtype=bool)
        blocked[later[state[earlier] != dropped]] = True
        state[(state == undecided) & ~blocked] = kept
        beaten = np.zeros(count, dtype=bool)
        beaten[later[state[earlier] == kept]] = True
        state[(state == undecided) & beaten] = dropped
    return state == kept
