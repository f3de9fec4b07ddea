"""Regression tests of the cell list (workflow/scene/neighbours.py) on a bounded axis one cell thick.

Found while reusing it for the entrainment clusters: with every point within one cutoff of the
corner along a bounded axis (one cell along it), no pair at all was returned, so two overlapping
spheres in a flat layer on the floor passed the scene's overlap check.
"""

from __future__ import annotations

import numpy as np
import pytest

from workflow.errors import SceneError
from workflow.scene import validate_scene
from workflow.scene.neighbours import close_pairs, first_overlaps


@pytest.mark.parametrize("period", [None, np.array([0.2, 0.0, 0.0])])
def test_pairs_are_found_when_a_bounded_axis_holds_one_cell(period):
    points = np.array([[0.001, 0.0, 0.0], [0.005, 0.0, 0.0], [0.199, 0.0, 0.0]])
    i, j, distance = close_pairs(points, 0.01, np.zeros(3), period)
    found = {(int(a), int(b)): float(d) for a, b, d in zip(i, j, distance)}
    expected = {(0, 1): 0.004} if period is None else {(0, 1): 0.004, (0, 2): 0.002, (1, 2): 0.006}
    assert found.keys() == expected.keys()
    assert all(found[k] == pytest.approx(v, rel=1e-9) for k, v in expected.items())


def test_overlapping_spheres_in_a_layer_on_the_floor_are_refused():
    data = {
        "name": "layer", "domain": {"min": [0, 0, 0], "max": [0.1, 0.1, 0.1]}, "gravity": [0.0, 0.0, -9.81],
        "fluid": {"density": 1000.0, "kinematic_viscosity": 1e-4},
        "particles": {"defaults": {"diameter": 0.01, "density": 2000.0},
                      "spheres": [{"position": [0.02, 0.05, 0.006]}, {"position": [0.025, 0.05, 0.006]}]},
        "mesh": {"cells_per_diameter": 8}, "run": {"end_time": 0.005, "time_step": 0.0005},
    }
    with pytest.raises(SceneError, match="got spheres that overlap"):
        validate_scene(data)


def _brute_close(points: np.ndarray, cutoff: float, period: np.ndarray) -> set[tuple[int, int]]:
    delta = points[None, :, :] - points[:, None, :]
    delta = np.where(period > 0, delta - period * np.round(delta / np.where(period > 0, period, 1.0)), delta)
    distance = np.linalg.norm(delta, axis=2)
    return {(int(a), int(b)) for a, b in zip(*np.nonzero(distance < cutoff)) if a < b}


@pytest.mark.parametrize("periodic", [False, True])
def test_pairs_of_a_tight_cluster_in_a_huge_box_are_found_by_ranked_cells(periodic):
    # 1 um cells across 2 km on three axes: 8e27 cells, past an int64 key; the cells are keyed
    # by their rank along each axis (issue 22: memory O(points) whatever the box)
    from workflow.scene.neighbours import CellList, first_overlaps

    rng = np.random.default_rng(5)
    cluster = 1e-5 * rng.random((300, 3))
    corners = np.array([[1999.0, 0.0, 0.0], [0.0, 1999.0, 0.0], [0.0, 0.0, 1999.0], [1999.0, 1999.0, 1999.999999]])
    points = np.vstack([cluster, corners])
    period = np.full(3, 2000.0) if periodic else np.zeros(3)
    assert not CellList(points, 1e-6, np.zeros(3), period).linear
    i, j, _ = close_pairs(points, 1e-6, np.zeros(3), period)
    expected = _brute_close(points, 1e-6, period)
    assert len(expected) > 50 and set(zip(i.tolist(), j.tolist())) == expected
    radius = np.full(len(points), 2e-7)
    found, _, _ = first_overlaps(points, radius, np.zeros(3), period)
    assert bool(len(found)) == bool(_brute_close(points, 4e-7, period))


def test_first_overlaps_of_centres_beyond_the_cell_hash_range_falls_back_to_the_cell_lists():
    # a centre 1e300 m away: no integer cell index for the hash; the numpy lists still find the pair at 0
    points = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1e300, 0.0, 0.0]])
    i, j, gap = first_overlaps(points, np.full(3, 0.5), np.zeros(3))
    assert (i.tolist(), j.tolist()) == ([0], [1]) and gap[0] == pytest.approx(-0.5)
    assert not len(first_overlaps(points[[0, 2]], np.full(2, 0.5), np.zeros(3))[0])
