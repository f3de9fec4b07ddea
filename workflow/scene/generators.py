"""Seeded arrangements of spheres: a (jittered) lattice, and random non-overlapping spheres.

Pure functions, numbers in and arrays out, vectorised (numpy; the random
arrangement checks its candidates in batches against the class being placed
in its occupancy grid, workflow/scene/occupancy.py, and one cell hash per
class placed before, workflow/scene/cell_hash.py, compiled loops, and draws them,
once most land where no centre can go, only in the live cells of
workflow/scene/live_cells.py). Each raises
``ValueError`` with the "accepted" text; workflow/scene/sources.py puts the
key in front.
"""

from __future__ import annotations

import math

import numpy as np

from .live_cells import LiveCells
from .cell_hash import CellHash
from .neighbours import size_classes
from .occupancy import OccupancyGrid, first_come

__all__ = [
    "lattice_centres", "random_spheres", "RANDOM_ROUNDS", "RANDOM_BATCH", "RANDOM_PER_PENDING", "RANDOM_STALL_ROUNDS",
    "solid_fraction",
]

RANDOM_ROUNDS = 250
"""Candidates the random arrangement draws in all, at most: RANDOM_ROUNDS x max(spheres, 4096)."""
RANDOM_BATCH = 65536
"""Candidates drawn per round, at most: 4096 + RANDOM_PER_PENDING per sphere still wanted, up to this."""
RANDOM_PER_PENDING = 64
"""Candidates drawn per round for each sphere still wanted, beyond the first 4096 (up to RANDOM_BATCH)."""
RANDOM_STALL_ROUNDS = 40
"""Rounds in a row that place no sphere of a size class, after which the arrangement is given up."""
RANDOM_REACH = (
    "random sequential addition jams near 0.38 in bulk; in practice it reaches 0.32 in a closed box 15 "
    "diameters wide and 0.34 in a periodic one (0.37 with a decade of diameters), less in a smaller box"
)
"""What the refusal says the arrangement reaches (measured: benchmarks/results/overlap_search.md)."""


def lattice_centres(
    low: np.ndarray, high: np.ndarray, diameter: float, spacing: np.ndarray | None,
    counts: np.ndarray | None, jitter: float, seed: int, max_spheres: int,
) -> np.ndarray:
    """Centres of a lattice of spheres of ``diameter`` inside the box ``[low, high]``.

    With ``spacing`` (per axis, at least the diameter): as many as fit along
    each axis, the lattice centred in the box. With ``counts``: the box cut
    into that many equal cells per axis, one sphere at the centre of each
    (the cell must hold the diameter). ``jitter`` moves each centre by up to
    that fraction of the free gap ``(spacing - diameter) / 2`` per axis,
    uniformly at random (seeded), so that no two spheres can touch and none
    leaves the box.
    """
    length = high - low
    if counts is not None:  # judged as Python integers before any array is made from them
        counts = [int(c) for c in counts]
        if min(counts) < 1 or math.prod(counts) > max_spheres:
            raise ValueError(f"counts >= 1 whose product is at most {max_spheres} (the spheres of a scene)")
        counts = np.array(counts, dtype=np.int64)
    if spacing is not None:
        if np.any(spacing < diameter):
            raise ValueError(f"a spacing of at least the diameter {diameter:.6g} m on every axis")
        if np.any(length < diameter):
            raise ValueError(f"a box at least one diameter ({diameter:.6g} m) long on every axis")
        counts = np.floor((length - diameter) / spacing * (1 + 1e-12)).astype(np.int64) + 1
        pitch = spacing
        first = low + 0.5 * (length - (counts - 1) * spacing)
    else:
        pitch = length / counts
        if np.any(pitch < diameter * (1 - 1e-12)):
            axis = int(np.argmax(pitch < diameter))
            raise ValueError(
                f"counts whose cells hold the diameter {diameter:.6g} m (along {'xyz'[axis]}: at most "
                f"{int(length[axis] // diameter)} spheres)"
            )
        first = low + 0.5 * pitch
    total = math.prod(int(c) for c in counts)
    if total > max_spheres:
        raise ValueError(f"a lattice of at most {max_spheres} spheres (this one has {total})")
    grids = np.meshgrid(*[first[a] + pitch[a] * np.arange(counts[a]) for a in range(3)], indexing="ij")
    centres = np.stack([g.ravel() for g in grids], axis=1)
    if jitter > 0:
        gap = np.maximum(0.0, 0.5 * (pitch - diameter))
        rng = np.random.default_rng(seed)
        centres = centres + rng.uniform(-1.0, 1.0, centres.shape) * jitter * gap
    return centres


def _diameters_for(
    rng: np.random.Generator, volume: float, fraction: float | None, count: int | None,
    diameter: float | None, diameter_range: tuple[float, float] | None, max_spheres: int,
) -> np.ndarray:
    """The diameters to place, largest first: ``count`` of them, or enough for ``fraction``."""
    if diameter_range is None:
        single = np.pi / 6.0 * diameter**3
        if count is None:
            count = max(1, round(fraction * volume / single))
            if count > max_spheres:
                raise ValueError(
                    f"a random arrangement of at most {max_spheres} spheres (solid fraction {fraction:.6g} "
                    f"of this box takes {count})"
                )
        return np.full(count, float(diameter))
    low, high = diameter_range
    if count is not None:
        drawn = rng.uniform(low, high, count)
    else:
        target = fraction * volume
        mean = np.pi / 6.0 * (high**4 - low**4) / (4.0 * (high - low)) if high > low else np.pi / 6 * low**3
        expected = target / mean
        if expected > max_spheres:
            raise ValueError(
                f"a random arrangement of at most {max_spheres} spheres (solid fraction {fraction:.6g} "
                f"of this box takes about {expected:.3g})"
            )
        drawn = rng.uniform(low, high, int(1.5 * expected) + 16)
        reached = np.searchsorted(np.cumsum(np.pi / 6.0 * drawn**3), target)
        drawn = drawn[: max(1, min(len(drawn), reached + 1))]
    return np.sort(drawn)[::-1]


class _Placed:
    """The spheres placed so far: one cell hash per size class placed (workflow/scene/cell_hash.py), and the
    class being placed in a dense occupancy grid (workflow/scene/occupancy.py) when that grid is O(its
    spheres) in cells (a few spheres in a large box: in its cell hash). The grid's walk is the faster for
    the class being placed (a cell holds at most one centre; the faster of the two at 200 000 spheres when
    tried while choosing, not a committed benchmark), the hash for the classes placed before (a smaller candidate searches
    only the cells within its reach). A candidate is judged against every class; a candidate of a later class is smaller."""

    def __init__(self, low: np.ndarray, length: np.ndarray, period: np.ndarray):
        self.low, self.length, self.period = low, length, period
        self.classes: list[CellHash] = []
        self.grid: OccupancyGrid | None = None
        self.largest = 0.0  # of the class being placed
        self.centres: list[np.ndarray] = []
        self.diameters: list[np.ndarray] = []

    def open_class(self, pending: np.ndarray) -> None:
        """Begin a class (``pending``: its diameters, largest first)."""
        self.close_class()
        largest, smallest = float(pending[0]), float(pending[-1])
        self.largest = largest
        if OccupancyGrid.affordable(self.length, smallest, largest, len(pending)):
            self.grid = OccupancyGrid(self.low, self.length, self.period, smallest, largest, len(pending))
        else:
            self.classes.append(CellHash(self.low, self.length, self.period, largest, len(pending)))

    def close_class(self) -> None:
        """The class in the grid, if any, into a cell hash (queried by every smaller class)."""
        if self.grid is not None:
            centres, diameters = self.grid.placed()
            held = CellHash(self.low, self.length, self.period, self.largest, max(len(diameters), 1))
            held.add(centres, diameters)
            self.classes.append(held)
            self.grid = None

    @property
    def count(self) -> int:
        """Spheres of the class being placed so far."""
        return self.grid.count if self.grid is not None else self.classes[-1].count

    def clashes(self, points: np.ndarray, size: np.ndarray) -> np.ndarray:
        """Which candidates (centres ``points``, diameters ``size``) overlap a placed sphere."""
        clash = self.grid.clashes(points, size) if self.grid is not None else np.zeros(len(points), dtype=bool)
        todo = np.flatnonzero(~clash)
        if not len(todo) or not self.classes:
            return clash
        order = todo[self.classes[-1].cell_order(points[todo])]  # neighbours one after another share the cache
        asked, asked_size = np.ascontiguousarray(points[order]), np.ascontiguousarray(size[order])
        found = np.zeros(len(order), dtype=np.uint8)
        reach = float(size.max())
        # the class whose spheres exclude the most volume from these candidates first: most are dropped there
        # (a decade of diameters: the largest class holds three quarters of the solid)
        for held in sorted(self.classes, key=lambda h: -h.count * (h.largest + reach) ** 3):
            held.clashes(asked, asked_size, found)
        clash[order] = found.astype(bool)
        return clash

    def live_cells(self, smallest: float) -> LiveCells:
        """The live-cell mask of the class being placed (``smallest``: its smallest diameter still wanted),
        with the cells every sphere placed so far covers marked dead."""
        live = LiveCells(self.low, self.length, self.period, smallest)
        current = self.classes[-1] if self.grid is None else None
        for held in self.classes:  # the larger classes, each by its smallest diameter
            if held is not current:
                centres, diameters = held.placed()
                if len(diameters):
                    live.cover(centres, float(diameters.min()))
        live.cover(self.grid.placed()[0] if current is None else current.placed()[0], smallest)
        return live

    def add(self, points: np.ndarray, size: np.ndarray) -> np.ndarray:
        """Place the candidates, in order, each unless it overlaps one placed before it (they overlap none
        placed before this call): random sequential addition within the round. Returns which were placed."""
        if self.grid is not None:
            kept = first_come(points, size, self.largest, self.low, self.period)
            self.grid.add(points[kept], size[kept])
        else:
            kept = self.classes[-1].add(points, size, only_free=True)
        self.centres.append(points[kept])
        self.diameters.append(size[kept])
        return kept


CLASS_RATIO = math.sqrt(2.0)
"""Largest over smallest diameter of a size class, at most: the occupancy grid's stencil and the live cells
are for the class's extremes, and lose their edge as they spread (a decade of diameters at 193 000
spheres: 2.36 CPU s in classes of sqrt 2 against 7.21 for d8176d8's classes of 2 and numpy loops,
benchmarks/overlap_search.py; classes of 2 in the compiled code measured slower while choosing)."""
_LIVE_BELOW = 0.125
"""The live-cell mask of a class is made once a round finds fewer than this fraction of its candidates free
(random addition starving), not before: early in a class most candidates are free and the mask's marks cost
more than the candidates it saves. Tried while choosing (whole processes in turn, medians of 5, CPU s against
the mask from the second round; not a committed benchmark): 0.91 at 200 000 spheres of 1 mm at phi 0.3, 0.89
for a decade of diameters at 193 000, 0.88 for a decade at phi 0.38 (20 803 spheres), 1.00 for 1 to 2 mm at
0.38; 1/16 measured alike. The cost it is judged by: benchmarks/overlap_search.py, check_time.py.
"""
_RATE_ROUNDS = 8
"""Rounds over which the rate of free candidates is measured, to give up early."""


def random_spheres(
    low: np.ndarray, high: np.ndarray, periodic: np.ndarray, fraction: float | None,
    count: int | None, diameter: float | None, diameter_range: tuple[float, float] | None,
    seed: int, max_spheres: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Centres and diameters of non-overlapping spheres in the box ``[low, high]``.

    Random sequential addition, largest first, class by class (diameters in
    classes of ``CLASS_RATIO``, workflow/scene/neighbours.py): each round draws a batch of
    candidates for the class's spheres still wanted (uniform over the box; once
    three in four land in cells where no centre of the class can go, uniform
    over the live cells, which hold every free point: the same distribution
    of the spheres placed, workflow/scene/live_cells.py), drops those in a
    dead cell or that overlap a placed sphere (looked up in each class's cell
    hash, a compiled loop), takes the first free candidate of each sphere
    wanted, and places those that overlap no earlier one placed (sequential
    addition within the round, in the class's hash as they come). Along a ``periodic`` axis a sphere may
    straddle the box's faces (the box is then the whole periodic length).
    Reproducible by ``seed``. Time and memory O(spheres) whatever the spread
    of diameters: at most ``RANDOM_ROUNDS`` x max(spheres, 4096)
    candidates in all. Raises ValueError when the spheres wanted cannot be
    placed so (too dense for random addition), or a class places nothing in
    ``RANDOM_STALL_ROUNDS`` rounds in a row.
    """
    rng = np.random.default_rng(seed)
    length = high - low
    volume = float(np.prod(length))
    diameters = _diameters_for(rng, volume, fraction, count, diameter, diameter_range, max_spheres)
    wanted = len(diameters)
    if np.any(length < diameters[0]):
        raise ValueError(f"a box at least one largest diameter ({diameters[0]:.6g} m) long on every axis")
    period = np.where(periodic, length, 0.0)
    placed = _Placed(low, length, period)
    budget = RANDOM_ROUNDS * max(wanted, 4096)
    tries = 0
    missing = 0
    for members in size_classes(diameters, CLASS_RATIO):
        pending = diameters[members]  # largest first
        placed.open_class(pending)
        stalled = 0
        live = None
        recent: list[tuple[int, int]] = []  # (candidates, free ones) of each round of this class
        while len(pending) and stalled < RANDOM_STALL_ROUNDS and tries < budget:
            batch = min(RANDOM_BATCH, 4096 + RANDOM_PER_PENDING * len(pending), budget - tries)
            if live is None and placed.count and _LIVE_BELOW * recent[-1][0] > recent[-1][1] \
                    and LiveCells.affordable(length, float(pending[-1]), len(pending) + placed.count):
                live = placed.live_cells(float(pending[-1]))  # once starving (_LIVE_BELOW), the class holding spheres
            if live is not None and live.listed is not None:
                candidates = live.draw(rng, batch)  # uniform over the live cells
                if not len(candidates):
                    break  # no point of the box is free
                batch = len(candidates)
                owner = np.arange(batch) % len(pending)  # which sphere wanted each candidate stands for
                size = pending[owner]
                clash = np.zeros(batch, dtype=bool)
                for axis in np.flatnonzero(~periodic):  # inside the walls along a closed axis
                    column = candidates[:, axis]
                    clash |= (column < low[axis] + 0.5 * size) | (column > high[axis] - 0.5 * size)
            else:
                owner = np.arange(batch) % len(pending)
                size = pending[owner]
                candidates = rng.random((batch, 3))
                for axis in range(3):  # uniform over the box; inside the walls along a closed axis
                    column = candidates[:, axis]
                    if periodic[axis]:
                        column *= length[axis]
                        column += low[axis]
                    else:
                        column *= length[axis] - size
                        column += low[axis] + 0.5 * size
                clash = live.dead_at(candidates) if live is not None else np.zeros(batch, dtype=bool)
                if live is not None and 4 * np.count_nonzero(clash) > 3 * batch:
                    live.list_live()  # three in four drawn where no centre can go: draw in the live cells
            tries += batch
            judged = np.flatnonzero(~clash)
            clash[judged] = placed.clashes(candidates[judged], size[judged])
            free = np.flatnonzero(~clash)
            recent.append((batch, len(free)))  # the rate at which a candidate misses the placed spheres
            _, first = np.unique(owner[free], return_index=True)  # the first free candidate of each sphere
            chosen = np.sort(free[first])
            chosen = chosen[placed.add(candidates[chosen], size[chosen])]
            if len(chosen):
                if live is not None:
                    live.cover(candidates[chosen], live.smallest)
            taken = np.zeros(len(pending), dtype=bool)
            taken[owner[chosen]] = True
            pending = pending[~taken]
            stalled = 0 if len(chosen) else stalled + 1
            drawn, found = (sum(r) for r in zip(*recent[-_RATE_ROUNDS:]))
            if len(recent) >= _RATE_ROUNDS and len(pending) * drawn > (found + 1) * (budget - tries):
                break  # each sphere still wanted needs a candidate that misses the placed ones; even at
                # the recent rounds' rate (it only falls) the tries left cannot give them: refused now
        missing += len(pending)
        if missing:
            break
    placed_d = np.concatenate(placed.diameters) if placed.diameters else np.empty(0)
    if missing or len(placed_d) < wanted:
        reached = float(np.sum(np.pi / 6.0 * placed_d**3)) / volume
        raise ValueError(
            f"an arrangement random addition can reach: placed {len(placed_d)} of {wanted} spheres "
            f"(solid fraction {reached:.3g}) in {tries} tries; {RANDOM_REACH}: ask for fewer spheres or use a lattice"
        )
    placed_at = np.concatenate(placed.centres)
    order = rng.permutation(len(placed_d))  # ids not sorted by size
    return placed_at[order], placed_d[order]


def solid_fraction(diameters: np.ndarray, low: np.ndarray, high: np.ndarray) -> float:
    """Volume of the spheres over that of the box."""
    return float(np.sum(np.pi / 6.0 * np.asarray(diameters) ** 3) / math.prod((high - low).tolist()))
