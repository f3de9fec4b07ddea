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
from workflow.scene.neighbours import close_pairs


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
