"""Seeded arrangements of spheres: a (jittered) lattice, and random non-overlapping spheres.

Pure functions, numbers in and arrays out, vectorised (numpy; the random
arrangement checks its candidates in batches against the class being placed
in a dense occupancy grid, workflow/scene/occupancy.py, and against cell
lists of the larger classes, workflow/scene/neighbours.py, and draws them,
once most land where no centre can go, only in the live cells of
workflow/scene/live_cells.py). Each raises
``ValueError`` with the "accepted" text; workflow/scene/sources.py puts the
key in front.
"""

from __future__ import annotations

import math

import numpy as np

from .live_cells import LiveCells
from .neighbours import CellList, pair_distance, size_classes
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
    "diameters wide and 0.34 in a periodic one (0.28 and 0.30 with a decade of diameters), less in a smaller box"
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
    """The spheres placed so far: the class being placed, and one cell list per class placed before.

    The class being placed is held in a dense occupancy grid (workflow/scene/
    occupancy.py) when that grid is O(its spheres) in cells; otherwise (a few
    spheres in a large box, where nearly every candidate is free) its
    spheres come in rounds, each round's one more cell list, the last two
    lists merged while the last is at least half the other (so O(log n)
    lists, each sphere rebuilt O(log n) times). A list's cells are its
    class's largest diameter wide: a candidate of that class or a smaller
    one is within reach of a listed sphere only in the 27 cells around it.
    """

    def __init__(self, low: np.ndarray, length: np.ndarray, period: np.ndarray):
        self.low, self.length, self.period = low, length, period
        self.lists: list[tuple[CellList, np.ndarray, float]] = []  # (cells, diameters, cell width)
        self.grid: OccupancyGrid | None = None
        self.centres: list[np.ndarray] = []
        self.diameters: list[np.ndarray] = []

    def open_class(self, pending: np.ndarray) -> None:
        """Begin a class (``pending``: its diameters, largest first)."""
        largest, smallest = float(pending[0]), float(pending[-1])
        self.grid = None
        if OccupancyGrid.affordable(self.length, smallest, largest, len(pending)):
            self.grid = OccupancyGrid(self.low, self.length, self.period, smallest, largest, len(pending))

    def clashes(self, points: np.ndarray, size: np.ndarray) -> np.ndarray:
        """Which candidates (centres ``points``, diameters ``size``) overlap a placed sphere."""
        clash = self.grid.clashes(points, size) if self.grid is not None else np.zeros(len(points), dtype=bool)
        for cells, diameters, _ in self.lists:
            todo = np.flatnonzero(~clash)
            asked = points[todo]
            for q, j in cells.near(asked):
                gap = pair_distance(asked, q, j, self.period, cells.points) - 0.5 * (size[todo[q]] + diameters[j])
                clash[todo[q[gap < 0]]] = True
        return clash

    def live_cells(self, smallest: float) -> LiveCells:
        """The live-cell mask of the class being placed (``smallest``: its smallest diameter still wanted),
        with the cells every sphere placed so far covers marked dead."""
        live = LiveCells(self.low, self.length, self.period, smallest)
        for cells, diameters, _ in self.lists:  # the larger classes, each by its smallest diameter
            live.cover(cells.points, float(diameters.min()))
        live.cover(self.grid.placed()[0], smallest)
        return live

    def add(self, points: np.ndarray, size: np.ndarray, width: float) -> None:
        self.centres.append(points)
        self.diameters.append(size)
        if self.grid is not None:
            self.grid.add(points, size)
            return
        self.lists.append((CellList(points, width, self.low, self.period), size, width))
        while len(self.lists) > 1 and self.lists[-2][2] == width and (
            2 * len(self.lists[-1][1]) >= len(self.lists[-2][1])
            or len(self.lists[-1][1]) + len(self.lists[-2][1]) <= _REBUILT_AT_ONCE
        ):
            self._merge_last()

    def close_class(self, width: float) -> None:
        """The class just placed into one cell list (queried by every smaller class)."""
        if self.grid is not None:
            centres, diameters = self.grid.placed()
            if len(diameters):
                self.lists.append((CellList(centres, width, self.low, self.period), diameters, width))
            self.grid = None
        while len(self.lists) > 1 and self.lists[-2][2] == self.lists[-1][2]:
            self._merge_last()

    def _merge_last(self) -> None:
        (a, da, width), (b, db, _) = self.lists[-2], self.lists[-1]
        merged = np.concatenate((a.points, b.points))
        self.lists[-2:] = [(CellList(merged, width, self.low, self.period), np.concatenate((da, db)), width)]


_RATE_ROUNDS = 8
"""Rounds over which the rate of free candidates is measured, to give up early."""
_REBUILT_AT_ONCE = 1 << 16
"""Spheres of a class below which its lists are rebuilt as one every round (a few ms)."""


def random_spheres(
    low: np.ndarray, high: np.ndarray, periodic: np.ndarray, fraction: float | None,
    count: int | None, diameter: float | None, diameter_range: tuple[float, float] | None,
    seed: int, max_spheres: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Centres and diameters of non-overlapping spheres in the box ``[low, high]``.

    Random sequential addition, largest first, class by class (diameters by
    powers of 2, workflow/scene/neighbours.py): each round draws a batch of
    candidates for the class's spheres still wanted (uniform over the box; once
    three in four land in cells where no centre of the class can go, uniform
    over the live cells, which hold every free point: the same distribution
    of the spheres placed, workflow/scene/live_cells.py), drops those in a
    dead cell or that overlap a placed sphere (looked up in the class's
    occupancy grid and the larger classes' cell lists, no loop over spheres),
    takes the first free
    candidate of each sphere wanted, and keeps those that overlap no earlier
    one kept (sequential addition within the round, ``first_come``). Along a ``periodic`` axis a sphere may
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
    for members in size_classes(diameters):
        pending = diameters[members]  # largest first
        width = float(pending[0])
        placed.open_class(pending)
        stalled = 0
        live = None
        recent: list[tuple[int, int]] = []  # (candidates, free ones) of each round of this class
        while len(pending) and stalled < RANDOM_STALL_ROUNDS and tries < budget:
            batch = min(RANDOM_BATCH, 4096 + RANDOM_PER_PENDING * len(pending), budget - tries)
            if live is None and placed.grid is not None and placed.grid.count \
                    and LiveCells.affordable(length, float(pending[-1]), len(pending) + placed.grid.count):
                live = placed.live_cells(float(pending[-1]))  # from the second round: the grid holds spheres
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
            chosen = chosen[first_come(candidates[chosen], size[chosen], width, low, period)]
            if len(chosen):
                placed.add(candidates[chosen], size[chosen], width)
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
        placed.close_class(width)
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
