"""The random source's occupancy grid and first-come thinning (workflow/scene/occupancy.py), and what the
random source built on them guarantees: no two spheres overlap (periodic images included, sizes spread
over a decade), the same seed gives the same spheres, and a dense source costs well under issue 22's 2 s.

The oracle is the O(N^2) gap of every pair by minimum image (exact up to rounding: the grid and the
oracle agree on every candidate not within 1e-12 of touching)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from workflow.scene.generators import random_spheres, solid_fraction
from workflow.scene.live_cells import LiveCells
from workflow.scene import cell_hash
from workflow.scene.cell_hash import CellHash
from workflow.scene.occupancy import OccupancyGrid, first_come

CHECK_BOUND_S = 2.0  # issue 22: `entrain check` answers within 2 s whatever the sphere source


def oracle_gaps(a: np.ndarray, da: np.ndarray, b: np.ndarray, db: np.ndarray, period: np.ndarray) -> np.ndarray:
    """|x_a - x_b| - (d_a + d_b) / 2 for every pair (len(a) x len(b)), by minimum image."""
    delta = a[:, None, :] - b[None, :, :]
    wrap = np.where(period > 0, period, np.inf)
    delta -= np.where(period > 0, period * np.round(delta / wrap), 0.0)
    return np.sqrt(np.sum(delta * delta, axis=2)) - 0.5 * (da[:, None] + db[None, :])


@pytest.mark.parametrize("periodic", [(False, False, False), (True, True, True), (True, False, True)])
@pytest.mark.parametrize("smallest, largest", [(0.1, 0.1), (0.05, 0.1), (0.071, 0.1)])
def test_the_grid_finds_exactly_the_candidates_that_overlap_a_held_sphere(periodic, smallest, largest):
    rng = np.random.default_rng(7)
    low, length = np.array([0.0, -0.5, 1.0]), np.array([1.0, 0.7, 0.45])  # 0.45: a period under 5 cells
    period = np.where(periodic, length, 0.0)
    grid = OccupancyGrid(low, length, period, smallest, largest, 400)
    held, held_d = np.empty((0, 3)), np.empty(0)
    for _ in range(4):  # fill in rounds, as the source does, each round judged against the oracle
        points = low + rng.uniform(0, 1, (2000, 3)) * length
        size = rng.uniform(smallest, largest, 2000)
        clash = grid.clashes(points, size)
        truth = (oracle_gaps(points, size, held, held_d, period) < 0).any(axis=1) if len(held_d) else False
        np.testing.assert_array_equal(clash, truth)
        free = np.flatnonzero(~clash)
        keep = free[first_come(points[free], size[free], largest, low, period)][:100]
        grid.add(points[keep], size[keep])
        held, held_d = np.vstack([held, points[keep]]), np.append(held_d, size[keep])
    centres, diameters = grid.placed()
    np.testing.assert_array_equal(centres, held)
    np.testing.assert_array_equal(diameters, held_d)
    gaps = oracle_gaps(held, held_d, held, held_d, period)
    assert gaps[np.triu_indices(len(held_d), 1)].min() >= 0.0


def test_first_come_keeps_a_candidate_that_overlaps_only_a_dropped_one():
    # a chain a - b - c (each overlapping the next, a and c apart): sequential addition keeps a and c
    points = np.array([[0.0, 0.0, 0.0], [0.9, 0.0, 0.0], [1.8, 0.0, 0.0], [5.0, 5.0, 5.0]])
    np.testing.assert_array_equal(first_come(points, np.ones(4), 1.0, np.zeros(3), np.zeros(3)),
                                  [True, False, True, True])
    rng = np.random.default_rng(3)  # many, through the cell list (above 256): the kept are apart, the
    points = rng.uniform(0, 4, (3000, 3))  # dropped each overlap a kept earlier one
    size = rng.uniform(0.1, 0.2, 3000)
    period = np.full(3, 4.0)
    kept = first_come(points, size, 0.2, np.zeros(3), period)
    gaps = oracle_gaps(points, size, points, size, period)
    assert gaps[np.ix_(kept, kept)][np.triu_indices(int(kept.sum()), 1)].min() >= 0.0
    earlier_kept = np.tril(gaps < 0, -1) & kept[None, :]
    np.testing.assert_array_equal(earlier_kept.any(axis=1), ~kept)


def test_the_grid_is_not_used_where_it_would_not_be_o_of_the_spheres():
    # 10 spheres of 1 mm in a 100 m box: 5e15 cells; 20 000 at phi 0.3: about 9 cells a sphere
    assert not OccupancyGrid.affordable(np.full(3, 100.0), 0.001, 0.001, 10)
    side = (20_000 * np.pi / 6 * 1e-9 / 0.3) ** (1 / 3)
    assert OccupancyGrid.affordable(np.full(3, side), 0.001, 0.001, 20_000)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_periodic_spheres_of_a_decade_never_overlap(seed):
    # 1 to 10 mm at phi 0.25 in a periodic 0.12 m cube (about 1700 spheres, every class populated)
    low, high, period = np.zeros(3), np.full(3, 0.12), np.full(3, 0.12)
    centres, diameters = random_spheres(low, high, np.ones(3, bool), 0.25, None, None, (0.001, 0.01), seed, 10**5)
    assert diameters.min() < 0.002 and diameters.max() > 0.009
    assert solid_fraction(diameters, low, high) == pytest.approx(0.25, abs=np.pi / 6 * 0.01**3 / 0.12**3)
    assert np.all((centres >= low) & (centres <= high))
    gaps = oracle_gaps(centres, diameters, centres, diameters, period)
    assert gaps[np.triu_indices(len(diameters), 1)].min() >= 0.0  # exact: no image of any pair overlaps
    again, _ = random_spheres(low, high, np.ones(3, bool), 0.25, None, None, (0.001, 0.01), seed, 10**5)
    np.testing.assert_array_equal(centres, again)


def test_twenty_thousand_random_spheres_at_phi_0_3_cost_well_under_2_s():
    # benchmarks/results/overlap_search.md, "random source cost": 0.3 to 0.4 CPU s here (2.0 before)
    side = (20_000 * np.pi / 6 * 1e-9 / 0.3) ** (1 / 3)
    started = time.process_time()
    centres, diameters = random_spheres(np.zeros(3), np.full(3, side), np.ones(3, bool), 0.3, None, 0.001, None,
                                        0, 10**6)
    elapsed = time.process_time() - started
    assert len(diameters) == 20_000 and elapsed < CHECK_BOUND_S / 2, elapsed


# The live cells (workflow/scene/live_cells.py): candidates drawn only where a centre can still go.

@pytest.mark.parametrize("periodic", [(False, False, False), (True, True, True), (True, False, True)])
def test_the_live_mask_never_marks_a_free_point_dead(periodic):
    # spheres of 0.1 at phi ~0.25 and a few of 0.25 (a larger class) in a small box; 200 000 points judged
    # by brute force: every point in a dead cell is closer than (d + 0.1) / 2 to some centre, or within 0.05
    # of a closed face (no centre of diameter >= 0.1 can go there)
    low, high = np.array([0.0, -0.3, 0.2]), np.array([1.0, 0.5, 1.1])
    length = high - low
    period = np.where(periodic, length, 0.0)
    big, big_d = random_spheres(low, high, np.array(periodic), None, 6, 0.25, None, 3, 10**5)
    small, small_d = random_spheres(low, high, np.array(periodic), 0.25, None, 0.1, None, 4, 10**5)
    keep = (oracle_gaps(small, small_d, big, big_d, period) >= 0).all(axis=1)  # a valid two-class set
    small, small_d = small[keep], small_d[keep]
    live = LiveCells(low, length, period, 0.1)
    live.cover(big, 0.25)
    live.cover(small, 0.1)
    points = low + np.random.default_rng(5).uniform(0, 1, (200_000, 3)) * length
    dead = live.dead_at(points)
    near = np.zeros(len(points), dtype=bool)
    for first in range(0, len(points), 20_000):
        chunk = points[first:first + 20_000]
        size = np.full(len(chunk), 0.1)
        near[first:first + 20_000] = (oracle_gaps(chunk, size, small, small_d, period) < 0).any(axis=1) | (
            oracle_gaps(chunk, size, big, big_d, period) < 0).any(axis=1)
    closed = ~np.array(periodic)
    walled = np.any(((points - low < 0.05) | (high - points < 0.05)) & closed, axis=1)
    assert not np.any(dead & ~near & ~walled)  # exact: a dead cell holds no free point
    # and the mask is worth its bytes: most excluded points are in dead cells (measured 0.73 to 0.86)
    assert dead.sum() > 0.5 * near.sum(), (dead.sum(), near.sum())


def test_live_cells_are_drawn_uniformly_and_only_where_live():
    # one sphere of 0.2 in a periodic unit cube: cells of 0.025; the live ones drawn alike (chi-square over the
    # 40 cells along x of the draws, 39 degrees of freedom: below 80 at p < 1e-4), none in a dead cell
    live = LiveCells(np.zeros(3), np.ones(3), np.ones(3), 0.1)
    live.cover(np.array([[0.5, 0.5, 0.5]]), 0.2)
    live.list_live()
    assert len(live.listed) == int(np.sum(live.dead == 0)) < len(live.dead)
    points = live.draw(np.random.default_rng(1), 400_000)
    assert len(points) == 400_000 and not live.dead_at(points).any()
    # points per slab of x against the live volume of the slab
    slab = np.floor(points[:, 0] / 0.025).astype(int)
    live_per_slab = np.sum(live.dead.reshape(40, 40, 40) == 0, axis=(1, 2))
    expected = 400_000 * live_per_slab / live_per_slab.sum()
    chi2 = np.sum((np.bincount(slab, minlength=40) - expected) ** 2 / expected)
    assert chi2 < 80, chi2


@pytest.mark.parametrize("periodic, fraction", [(True, 0.32), (False, 0.29)])
def test_a_dense_random_source_drawn_in_the_live_cells_never_overlaps(monkeypatch, periodic, fraction):
    # 2 to 3 thousand spheres near the dense end: the draws move into the live cells (counted), the spheres
    # are apart by the O(N^2) oracle, inside the box, and the same seed gives them bit for bit
    listed = []
    real = LiveCells.list_live
    monkeypatch.setattr(LiveCells, "list_live", lambda self: listed.append(1) or real(self))
    low, high = np.zeros(3), np.full(3, 0.013)
    centres, diameters = random_spheres(low, high, np.full(3, periodic), fraction, None, 0.001, None, 2, 10**5)
    assert listed and len(diameters) == round(fraction * 0.013**3 / (np.pi / 6 * 1e-9))
    gaps = oracle_gaps(centres, diameters, centres, diameters, np.full(3, 0.013 if periodic else 0.0))
    assert gaps[np.triu_indices(len(diameters), 1)].min() >= 0.0
    margin = 0.0 if periodic else 0.0005
    assert np.all((centres >= low + margin) & (centres <= high - margin))
    again, _ = random_spheres(low, high, np.full(3, periodic), fraction, None, 0.001, None, 2, 10**5)
    np.testing.assert_array_equal(centres, again)


# The compiled loops (workflow/_placing.c): the same answers as the definitions, and bad buffers refused.

@pytest.mark.parametrize("period", [(0.0, 0.0, 0.0), (0.3, 0.45, 0.7), (0.3, 0.0, 0.25)])
def test_first_come_matches_sequential_addition_where_a_period_holds_few_cells(period):
    # width 0.2: a period of 0.25 or 0.3 is one cell, 0.45 two, 0.7 three (each neighbour cell judged once)
    rng = np.random.default_rng(11)
    period = np.array(period)
    box = np.where(period > 0, period, 0.8)
    points = rng.uniform(0, 1, (600, 3)) * box
    size = rng.uniform(0.05, 0.2, 600)
    kept = first_come(points, size, 0.2, np.zeros(3), period)
    gaps = oracle_gaps(points, size, points, size, period)
    oracle = np.ones(600, dtype=bool)
    for i in range(600):  # the definition, one candidate at a time
        oracle[i] = not np.any((gaps[i, :i] < 0) & oracle[:i])
    np.testing.assert_array_equal(kept, oracle)


@pytest.mark.parametrize("dense", [True, False])
@pytest.mark.parametrize("period", [(0.0, 0.0, 0.0), (0.3, 0.45, 0.7), (1.0, 0.0, 1.0)])
def test_the_cell_hash_finds_exactly_the_candidates_that_overlap_a_held_sphere(monkeypatch, dense, period):
    # a class of 0.1 to 0.2 held, candidates of 0.02 to 0.2 (a smaller class's and its own), judged against
    # the O(N^2) oracle; the table dense (a slot a cell) or hashed, periods of 1 to 10 cells
    monkeypatch.setattr(cell_hash, "_DENSE_PER_SPHERE", 8 if dense else 0)
    monkeypatch.setattr(cell_hash, "_DENSE_ALWAYS", 1 << 16 if dense else 0)
    rng = np.random.default_rng(5)
    period = np.array(period)
    low, length = np.array([0.0, -0.5, 1.0]), np.where(period > 0, period, 1.0)
    held = CellHash(low, length, period, 0.2, 300)
    assert (held.geometry[15] > 0) == dense
    points = low + rng.uniform(0, 1, (300, 3)) * length
    size = rng.uniform(0.1, 0.2, 300)
    kept = held.add(points, size, only_free=True)
    gaps = oracle_gaps(points, size, points, size, period)
    oracle = np.ones(300, dtype=bool)
    for i in range(300):  # sequential addition, one at a time
        oracle[i] = not np.any((gaps[i, :i] < 0) & oracle[:i])
    np.testing.assert_array_equal(kept, oracle)
    centres, diameters = held.placed()
    np.testing.assert_array_equal(centres, points[kept])
    asked = low + rng.uniform(0, 1, (3000, 3)) * length
    asked_size = rng.uniform(0.02, 0.2, 3000)
    truth = (oracle_gaps(asked, asked_size, centres, diameters, period) < 0).any(axis=1)
    np.testing.assert_array_equal(held.clashes(asked, asked_size).astype(bool), truth)


def test_the_compiled_loops_refuse_buffers_of_the_wrong_kind_or_length():
    from workflow import _placing
    held = CellHash(np.zeros(3), np.ones(3), np.zeros(3), 0.1, 4)
    arrays = held._arrays()
    clash = np.zeros(2, dtype=np.uint8)
    with pytest.raises(ValueError, match="points"):
        _placing.hash_clashes(*arrays, np.zeros((2, 3), dtype=np.float32), np.full(2, 0.1), clash)
    with pytest.raises(ValueError, match="clash"):
        _placing.hash_clashes(*arrays, np.zeros((2, 3)), np.full(2, 0.1), np.zeros(1, dtype=np.uint8))
    with pytest.raises(ValueError, match="diameter"):  # larger than the table's cells reach
        _placing.hash_clashes(*arrays, np.zeros((2, 3)), np.full(2, 0.3), clash)
    with pytest.raises(ValueError, match="far from the box"):
        _placing.hash_clashes(*arrays, np.full((2, 3), 1e300), np.full(2, 0.1), clash)
    with pytest.raises(ValueError, match="geometry"):
        _placing.hash_clashes(*arrays[:4], arrays[4][:-1], arrays[5], np.zeros((2, 3)), np.full(2, 0.1), clash)
    with pytest.raises(ValueError, match="capacity"):
        held.add(np.random.default_rng(0).uniform(0, 1, (5, 3)), np.full(5, 0.01))
    with pytest.raises(ValueError, match="outside the cells"):  # a dense table covers the box only
        held.add(np.array([[2.0, 0.5, 0.5]]), np.array([0.1]))
    assert held.count == 0 and np.all(held.slot_first == -1)  # nothing stored by a refused call
    dead = np.zeros(27, dtype=np.uint8)
    cells, period = np.full(3, 3, dtype=np.int64), np.zeros(3)
    offsets, starts = np.zeros((1, 3), dtype=np.int64), np.array([0, 1], dtype=np.int64)
    with pytest.raises(ValueError, match="cells"):
        _placing.cover_marks(np.zeros(26, np.uint8), cells, period, np.zeros((1, 3), np.int64),
                             np.zeros(1, np.int64), offsets, starts)
    with pytest.raises(ValueError, match="sphere 0"):
        _placing.cover_marks(dead, cells, period, np.full((1, 3), 3, np.int64), np.zeros(1, np.int64),
                             offsets, starts)
    with pytest.raises(ValueError, match="starts"):
        _placing.cover_marks(dead, cells, period, np.zeros((1, 3), np.int64), np.zeros(1, np.int64),
                             offsets, np.array([0, 2], dtype=np.int64))
    grid = OccupancyGrid(np.zeros(3), np.ones(3), np.zeros(3), 0.1, 0.1, 10)
    grid.add(np.array([[0.5, 0.5, 0.5]]), np.array([0.1]))
    far = np.array([len(grid.table) - 1], dtype=np.int64)  # a stencil reaching past the table's end
    with pytest.raises(ValueError, match="out of range"):
        _placing.occupancy_free(grid.table, grid.centres, grid.centres.shape[1], grid.diameters, far,
                                np.zeros(1, np.int64), grid.steps, np.zeros((1, 3)), np.full(1, 0.1),
                                np.zeros(3), np.zeros(3), True, 1.0, np.empty(1, np.uint8))
    assert not dead.any()
