"""Where a centre of the class being placed can still go: a coarse mask of live cells, for random addition.

Near phi 0.3 random sequential addition draws hundreds of candidates per
sphere placed: under 1 % of the box is still free. A candidate drawn
uniformly over a region that holds every free point, and judged as before,
is uniform on the free region once it is free: the spheres keep the
distribution of random sequential addition, and the candidates drawn where
no centre can go are not drawn, or are dropped before they are judged.

- The box is cut into cells of side at most ``smallest / CELLS_PER_DIAMETER``
  (``smallest``: the class's smallest diameter), one byte each, 0 live, 1 dead.
- A cell is dead when one placed sphere's exclusion ball (radius: its
  diameter / 2 + ``smallest`` / 2; no centre of the class lies inside) holds
  the whole cell, or when the whole cell lies within ``smallest`` / 2 of a
  closed face. A cell that only a union of balls covers stays live (its
  candidates are rejected by the overlap test, as before): a free point is
  never in a dead cell.
- A placed sphere marks a fixed stencil of cell offsets, precomputed for the
  sub-cell (one of ``SUBCELLS``^3 of its cell) that holds its centre: the
  cells whose farthest corner lies within the radius wherever in that
  sub-cell the centre is: a compiled loop over the spheres and their
  stencil's offsets (``cover_marks`` in workflow/_placing.c), wrapped
  along a periodic axis, cut along a closed one.
- ``dead_at`` drops candidates drawn uniformly over the box that lie in dead
  cells; once most do, ``list_live`` lists the live cells and ``draw`` draws
  uniformly in them (a listed cell, then a point inside it), the list cut to
  the cells still live when half its draws land in dead ones.

Chosen by measurement (3 to 8 cells per diameter, 1 to 4 sub-cells; 20 000
and 200 000 spheres at phi 0.3): a quarter diameter with 4 sub-cells leaves
17 % of the box live at the end (the free part: 0.25 %; 27 % with 2 sub-cells,
51 % with 1), six times fewer candidates there, for about 120 marks a sphere;
finer cuts the candidates further (6 %, 3.5 % at 6, 8) but the marks grow as
the cube of the cells per diameter and cost more than they save; 3 is slower.

Memory: a byte a cell (about 110 a sphere at phi 0.3) and four a listed cell,
at most ``MAX_CELLS_PER_SPHERE`` cells a sphere of the class (``affordable``).
"""

from __future__ import annotations

from itertools import product

import numpy as np

from .._placing import cover_marks

__all__ = ["LiveCells", "CELLS_PER_DIAMETER", "SUBCELLS", "MAX_CELLS_PER_SPHERE"]

CELLS_PER_DIAMETER = 4
"""Cells per smallest diameter of the class, at least: the cells' side is at most d_min / 4."""
SUBCELLS = 4
"""Sub-cells per axis of the cell holding a placed centre, each with its own stencil of covered cells (for a
ball of at most ``_FINE_REACH`` cells; beyond, one stencil for the whole cell: the sub-cells gain little)."""
MAX_CELLS_PER_SPHERE = 1024
"""Cells of the mask per sphere of the class above which it is not used (beyond a fixed 2^20)."""
_FINE_REACH = 8
"""Radius in cells up to which a ball has a stencil per sub-cell (64 stencils of about 120 offsets at 4)."""
_SAFE = 1.0 - 1e-9
"""A cell counts as covered when its farthest corner lies within this fraction of the radius (rounding)."""


class LiveCells:
    """The live cells of the box ``low + [0, length]`` for centres of spheres of diameter at least ``smallest``.

    ``period``: the length of each periodic axis, 0 on the others (there a
    centre keeps ``smallest / 2`` from the faces).
    """

    def __init__(self, low: np.ndarray, length: np.ndarray, period: np.ndarray, smallest: float):
        self.low, self.length = np.asarray(low, float), np.asarray(length, float)
        self.period = np.asarray(period, float)
        self.smallest = float(smallest)
        self.cells, self.side = _cells(self.length, self.smallest)
        self.strides = np.array([self.cells[1] * self.cells[2], self.cells[2], 1], dtype=np.int64)
        self.dead = np.zeros(int(np.prod(self.cells)), dtype=np.uint8)
        self.listed: np.ndarray | None = None  # the cells listed live, once drawn from (``list_live``)
        self._own = _flat(_stencils(self.side, self.smallest))  # the ball of a sphere of the class's smallest diameter
        self._mark_walls()

    @staticmethod
    def affordable(length: np.ndarray, smallest: float, spheres: int) -> bool:
        """Whether the mask of such a class holds at most O(spheres) cells."""
        cells = np.ceil(np.asarray(length, float) * CELLS_PER_DIAMETER / smallest * (1 - 1e-12))
        return float(np.prod(np.maximum(cells, 1))) <= MAX_CELLS_PER_SPHERE * spheres + (1 << 20)

    def cover(self, points: np.ndarray, diameter: float) -> None:
        """Mark dead the cells that the exclusion balls of spheres at ``points`` (diameters at least
        ``diameter``) hold whole."""
        if not len(points):
            return
        radius = 0.5 * (float(diameter) + self.smallest)
        offsets, starts = self._own if float(diameter) == self.smallest else _flat(_stencils(self.side, radius))
        scaled = (np.asarray(points, float) - self.low) / self.side
        index = np.clip(np.floor(scaled), 0, self.cells - 1).astype(np.int64)
        parts = round((len(starts) - 1) ** (1 / 3))
        sub = np.clip(((scaled - index) * parts).astype(np.int64), 0, parts - 1)
        which = (sub[:, 0] * parts + sub[:, 1]) * parts + sub[:, 2]
        # each sphere's stencil marked, wrapped along a periodic axis, cut along a closed one (_placing.c)
        cover_marks(self.dead, self.cells, self.period, index, which, offsets, starts)

    def dead_at(self, points: np.ndarray) -> np.ndarray:
        """Whether each of ``points`` (in the box) lies in a dead cell: no centre of the class can go there."""
        index = np.clip(np.floor((points - self.low) / self.side), 0, self.cells - 1).astype(np.int64)
        return self.dead[index @ self.strides].astype(bool)

    def list_live(self) -> None:
        """List the live cells, to draw from them (``draw``) from now on."""
        self.listed = _live_list(self.dead)

    def draw(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """Up to ``count`` points uniformly over the live cells (none when no cell is live): ``count`` listed
        cells drawn, those that died since they were listed dropped."""
        if self.listed is None:
            raise RuntimeError("draw before list_live")
        while len(self.listed):
            cell = self.listed[rng.integers(0, len(self.listed), count)]
            alive = self.dead[cell] == 0
            if 2 * np.count_nonzero(alive) >= count:
                break
            self.listed = self.listed[self.dead[self.listed] == 0]  # most died since: cut the list, again
        else:
            return np.empty((0, 3))
        cell = cell[alive].astype(np.int64)
        index = np.empty((len(cell), 3))
        index[:, 0], rest = np.divmod(cell, self.strides[0])
        index[:, 1], index[:, 2] = np.divmod(rest, self.strides[1])
        index += rng.random(index.shape)
        index *= self.side
        index += self.low
        return index

    def _mark_walls(self) -> None:
        """Cells wholly within ``smallest / 2`` of a closed face: no centre of the class lies there."""
        view = self.dead.reshape(tuple(self.cells))
        for axis in np.flatnonzero(self.period <= 0):
            edges = np.arange(self.cells[axis] + 1) * self.side[axis]
            margin = 0.5 * self.smallest * _SAFE
            band = (edges[1:] < margin) | (self.length[axis] - edges[:-1] < margin)  # the far face within it
            np.moveaxis(view, axis, 0)[band] = 1


def _cells(length: np.ndarray, smallest: float) -> tuple[np.ndarray, np.ndarray]:
    """Cells per axis and their side: at most ``smallest / CELLS_PER_DIAMETER``, the box cut evenly."""
    cells = np.maximum(np.ceil(length * CELLS_PER_DIAMETER / smallest * (1 - 1e-12)), 1).astype(np.int64)
    return cells, length / cells


def _stencils(side: np.ndarray, radius: float) -> list[np.ndarray]:
    """Per sub-cell s of a cell (x slowest), the offsets o of the cells that lie in the ball of ``radius``
    about every point of s: per axis the farthest distance between the cell and the sub-cell, in squares."""
    reach = np.floor(radius / side).astype(np.int64) + 1
    parts = SUBCELLS if np.all(reach <= _FINE_REACH) else 1
    offsets = np.array(list(product(*[range(-r, r + 1) for r in reach])), dtype=np.int64)
    result = []
    for sub in product(range(parts), repeat=3):
        start = np.array(sub) / parts  # the sub-cell spans [start, start + 1 / parts] of its cell
        far = np.maximum(np.abs(offsets + 1 - start), np.abs(offsets - start - 1.0 / parts)) * side
        result.append(offsets[np.sum(far * far, axis=1) <= (radius * _SAFE) ** 2])
    return result


def _flat(stencils: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The stencils as one (M, 3) array of offsets and the start of each (len(stencils) + 1)."""
    starts = np.concatenate(([0], np.cumsum([len(offsets) for offsets in stencils]))).astype(np.int64)
    return np.ascontiguousarray(np.concatenate(stencils), dtype=np.int64), starts


def _live_list(dead: np.ndarray) -> np.ndarray:
    """The flat indices of the live cells (int32 while they fit), a slab at a time: no int64 array over every
    cell."""
    kind = np.int32 if len(dead) < 2**31 else np.int64
    slab = 1 << 22
    parts = [(np.flatnonzero(dead[first:first + slab] == 0) + first).astype(kind)
             for first in range(0, len(dead), slab)]
    return np.concatenate(parts) if parts else np.empty(0, dtype=kind)
