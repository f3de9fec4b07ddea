"""Seeded arrangements of spheres: a (jittered) lattice, and random non-overlapping spheres.

Pure functions, numbers in and arrays out, vectorised (numpy; the random
arrangement checks its candidates in batches against a cell list,
workflow/scene/neighbours.py). Each raises ``ValueError`` with the
"accepted" text; workflow/scene/sources.py puts the key in front.
"""

from __future__ import annotations

import math

import numpy as np

from .neighbours import separation

__all__ = ["lattice_centres", "random_spheres", "RANDOM_ROUNDS", "RANDOM_BATCH", "RANDOM_STALL_ROUNDS", "solid_fraction"]

RANDOM_ROUNDS = 250
"""Batches of candidates the random arrangement draws before it gives up."""
RANDOM_BATCH = 4096
"""Candidates drawn per round at least (as many as the spheres still wanted, if more)."""
RANDOM_STALL_ROUNDS = 40
"""Rounds in a row that place no sphere, after which the arrangement is given up."""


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
    total = int(np.prod(counts.astype(float)))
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


class _Occupancy:
    """A dense grid of cells of side ``d_min / sqrt(3)``: no two non-overlapping centres
    share a cell, so each cell holds at most one sphere's index (-1: none).

    The grid is padded by ``reach`` cells on every side; along a periodic axis
    the padding holds the images of the spheres near the opposite face, so the
    cells around any point are one gather at fixed flat offsets.
    """

    def __init__(self, low: np.ndarray, length: np.ndarray, periodic: np.ndarray, smallest: float, largest: float):
        self.low, self.periodic = low, periodic
        side = smallest / math.sqrt(3.0) * (1 - 1e-9)
        whole = np.maximum(1, np.floor(length / side)).astype(np.int64)
        self.shape = np.where(periodic, whole, np.ceil(length / side).astype(np.int64))
        self.shape = np.maximum(self.shape, 1)
        # along a periodic axis whole cells: the side shrinks a little to fit them
        self.sides = np.where(periodic, length / self.shape, side)
        self.reach = int(math.ceil(largest / float(self.sides.min())))
        self.padded = self.shape + 2 * self.reach
        self.strides = np.array([self.padded[1] * self.padded[2], self.padded[2], 1], dtype=np.int64)
        # int32 throughout: at most MAX_OCCUPANCY_CELLS cells and MAX_SPHERES spheres
        self.cells = np.full(int(np.prod(self.padded)), -1, dtype=np.int32)
        span = np.arange(-self.reach, self.reach + 1)
        offsets = np.array(np.meshgrid(span, span, span, indexing="ij")).reshape(3, -1).T
        # cells whose nearest points are a largest diameter apart or more cannot hold a neighbour
        gap = np.maximum(np.abs(offsets) - 1, 0) * self.sides
        offsets = offsets[np.linalg.norm(gap, axis=1) < largest]
        self.flat_offsets = (offsets @ self.strides).astype(np.int32)
        images = np.array(np.meshgrid(*[[-1, 0, 1] if p else [0] for p in periodic], indexing="ij")).reshape(3, -1).T
        self.images = images * self.shape

    @staticmethod
    def size(length: np.ndarray, smallest: float, largest: float) -> float:
        side = smallest / math.sqrt(3.0)
        pad = 2 * math.ceil(largest / side) + 1
        return float(np.prod(np.ceil(length / side) + pad))

    def _cell(self, points: np.ndarray) -> np.ndarray:
        cell = np.floor((points - self.low) / self.sides).astype(np.int64)
        return np.where(self.periodic, np.mod(cell, self.shape), np.clip(cell, 0, self.shape - 1))

    def own(self, points: np.ndarray) -> np.ndarray:
        """The flat index of each point's own cell."""
        return ((self._cell(points) + self.reach) @ self.strides).astype(np.int32)

    def neighbours(self, points: np.ndarray, cells: np.ndarray | None = None) -> np.ndarray:
        """(M, K) indices of the spheres in the cells around each point (-1: none)."""
        cells = self.cells if cells is None else cells
        return cells[self.own(points)[:, None] + self.flat_offsets[None, :]]

    def put(self, points: np.ndarray, index: np.ndarray, cells: np.ndarray | None = None) -> np.ndarray:
        """Write ``index`` into the cell of each point (and its periodic images); a later
        point of the same cell overwrites an earlier one. Returns the flat cells written."""
        cells = self.cells if cells is None else cells
        cell = self._cell(points) + self.reach
        written = []
        for image in self.images:  # 1, 3, 9 or 27 of them: the periodic copies in the padding
            shifted = cell + image
            inside = np.all((shifted >= 0) & (shifted < self.padded), axis=1)
            flat = shifted[inside] @ self.strides
            cells[flat] = index[inside]
            written.append(flat)
        return np.concatenate(written)


MAX_OCCUPANCY_CELLS = 1 << 24
"""Cells of the occupancy grid at most (128 MiB); a sparser arrangement is refused."""


def random_spheres(
    low: np.ndarray, high: np.ndarray, periodic: np.ndarray, fraction: float | None,
    count: int | None, diameter: float | None, diameter_range: tuple[float, float] | None,
    seed: int, max_spheres: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Centres and diameters of non-overlapping spheres in the box ``[low, high]``.

    Random sequential addition, in rounds: each round draws a batch of
    candidates for the spheres still wanted (largest first), drops those that
    overlap a placed sphere (looked up on an occupancy grid, no loop over
    spheres) or an earlier candidate of the batch, and places at most one
    candidate per sphere wanted. Along a ``periodic`` axis a sphere may
    straddle the box's faces (the box is then the whole periodic length).
    Reproducible by ``seed``. Raises ValueError when the spheres wanted cannot
    be placed within ``RANDOM_ROUNDS`` rounds (too dense for random addition).
    """
    rng = np.random.default_rng(seed)
    length = high - low
    volume = float(np.prod(length))
    diameters = _diameters_for(rng, volume, fraction, count, diameter, diameter_range, max_spheres)
    wanted = len(diameters)
    if np.any(~periodic & (length < diameters[0])):
        raise ValueError(f"a box at least one largest diameter ({diameters[0]:.6g} m) long on every axis")
    if _Occupancy.size(length, float(diameters.min()), float(diameters.max())) > MAX_OCCUPANCY_CELLS:
        raise ValueError(
            f"a box of at most {MAX_OCCUPANCY_CELLS} cells of the smallest diameter / sqrt(3) "
            f"(a smaller box or larger spheres)"
        )
    grid = _Occupancy(low, length, periodic, float(diameters.min()), float(diameters.max()))
    period = np.where(periodic, length, 0.0)
    placed_at = np.empty((0, 3))
    placed_d = np.empty(0)
    pending = diameters  # largest first
    tries = stalled = 0
    # the batch's own grid, allocated once and cleared cell by cell after each round
    # (a round writes at most 27 cells per candidate, far fewer than the grid holds)
    scratch = np.full_like(grid.cells, -1)
    for _ in range(RANDOM_ROUNDS):
        if not len(pending) or stalled >= RANDOM_STALL_ROUNDS:
            break
        batch = max(len(pending), RANDOM_BATCH)
        owner = np.arange(batch) % len(pending)  # which sphere wanted each candidate stands for
        size = pending[owner]
        radius = 0.5 * size[:, None]
        span_lo = np.where(periodic, low, low + radius)
        span_hi = np.where(periodic, high, high - radius)
        candidates = rng.uniform(0.0, 1.0, (batch, 3)) * (span_hi - span_lo) + span_lo
        tries += batch
        # against the placed spheres
        near = grid.neighbours(candidates)
        has = near >= 0
        rows, slots = np.nonzero(has)
        others = near[rows, slots]
        gap = np.linalg.norm(separation(candidates[rows], placed_at[others], period), axis=1) \
            - 0.5 * (size[rows] + placed_d[others])
        clash = np.zeros(batch, dtype=bool)
        clash[rows[gap < 0]] = True
        free = np.flatnonzero(~clash)
        # among the batch, on a scratch grid: a candidate whose cell another took
        # overlaps it (a cell is smaller than any sphere); of two in nearby cells
        # that overlap, the later goes. Then one candidate per sphere wanted.
        written = grid.put(candidates[free], free, scratch)
        free = free[scratch[grid.own(candidates[free])] == free]
        near = grid.neighbours(candidates[free], scratch)
        scratch[written] = -1
        rows, slots = np.nonzero((near >= 0) & (near < free[:, None]))
        others = near[rows, slots]
        gap = np.linalg.norm(separation(candidates[free[rows]], candidates[others], period), axis=1) \
            - 0.5 * (size[free[rows]] + size[others])
        later = np.zeros(len(free), dtype=bool)
        later[rows[gap < 0]] = True
        free = free[~later]
        _, first = np.unique(owner[free], return_index=True)
        chosen = free[first]
        grid.put(candidates[chosen], np.arange(len(placed_d), len(placed_d) + len(chosen)))
        placed_at = np.vstack((placed_at, candidates[chosen]))
        placed_d = np.concatenate((placed_d, size[chosen]))
        taken = np.zeros(len(pending), dtype=bool)
        taken[owner[chosen]] = True
        pending = pending[~taken]
        stalled = 0 if len(chosen) else stalled + 1
    if len(pending):
        reached = float(np.sum(np.pi / 6.0 * placed_d**3)) / volume
        raise ValueError(
            f"an arrangement random addition can reach: placed {len(placed_d)} of {wanted} spheres "
            f"(solid fraction {reached:.3g}) in {tries} tries; random sequential addition jams near "
            f"0.38 (less in a small box or beside walls): ask for fewer spheres or use a lattice"
        )
    order = rng.permutation(len(placed_d))  # ids not sorted by size
    return placed_at[order], placed_d[order]


def solid_fraction(diameters: np.ndarray, low: np.ndarray, high: np.ndarray) -> float:
    """Volume of the spheres over that of the box."""
    return float(np.sum(np.pi / 6.0 * np.asarray(diameters) ** 3) / math.prod((high - low).tolist()))
