"""Unit tests of the particle statistics' inputs: the scene's numbers and the rows of a window
(workflow/statistics/particle_scene.py, particle_history.py)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from workflow.scene import load_scene, validate_scene
from workflow.statistics.particle_history import history_window, sphere_columns_of
from workflow.statistics.particle_scene import ParticleScene
from workflow.statistics.run_profiles import TimeWindow
from workflow.statistics.run_statistics import _scales


def channel_with_bed():
    return validate_scene({
        "name": "bed", "domain": {"min": [0, 0, 0], "max": [0.06, 0.032, 0.05], "periodic": [True, True, False]},
        "gravity": [0.0, 0.0, -9.81], "fluid": {"density": 1000.0, "kinematic_viscosity": 1e-6},
        "boundaries": {"zmax": "slip"},
        "flow": {"drive": {"kind": "friction_velocity", "friction_velocity": 0.02}},
        "particles": {"defaults": {"diameter": 0.01, "density": 2650.0},
                      "spheres": [{"position": [0.01, 0.015, 0.005], "fixed": True},
                                  {"position": [0.03, 0.015, 0.005], "diameter": 0.008},
                                  {"position": [0.05, 0.015, 0.006], "diameter": 0.012}]},
        "mesh": {"cells_per_diameter": 6}, "run": {"end_time": 0.01, "time_step": 0.001},
    })


def test_the_numbers_of_a_channel_scene():
    numbers = ParticleScene.of_scene(channel_with_bed())
    # The channel's wall is the zmin face: z is the wall-normal axis, x the streamwise one.
    assert (numbers.axis, numbers.streamwise, numbers.span) == (2, 0, 1)
    assert numbers.u_tau == 0.02  # the drive's friction velocity
    assert numbers.diameter == pytest.approx(0.01, rel=1e-12)  # the free spheres' mean, 8 and 12 mm
    assert numbers.depth == pytest.approx(0.05) and numbers.plane_area == pytest.approx(0.06 * 0.032)
    assert numbers.periodic.tolist() == [True, True, False] and numbers.g == pytest.approx(9.81)
    assert numbers.probe_offset.tolist() == [-0.75, 0.0, 0.65]
    assert ParticleScene.of_scene(channel_with_bed(), u_tau=0.5).u_tau == 0.5
    # A box with neither walls nor gravity: z by default, no u_tau.
    fixed = ParticleScene.of_scene(load_scene("fixed-sphere-re20"))
    assert fixed.axis == 2 and fixed.u_tau is None
    with pytest.raises(ValueError, match="^particles: got none; accepted: a scene with spheres"):
        ParticleScene.of_scene(load_scene("channel-les"))
    with pytest.raises(ValueError, match="^axis: got axis 2, streamwise 2"):
        ParticleScene(1000.0, 2650.0, [0, 0, -9.81], [0, 0, 0], [1, 1, 1], [0, 0, 0], 0.01, axis=2, streamwise=2)


def test_window_rows_and_their_weights():
    time = np.array([0.5, 1.0, 2.0, 4.0])
    history = {"time": time, "radius": np.ones(3), "fixed": np.array([True, False, False])}
    every = history_window(history)
    # Each row stands for the time since the row before (the first since 0): 0.5, 0.5, 1, 2 s.
    assert every.rows.tolist() == [0, 1, 2, 3] and every.weight.tolist() == [0.5, 0.5, 1.0, 2.0]
    assert every.duration == 4.0 and every.start == 0.0 and every.end == 4.0
    closed = history_window(history, (1.0, 2.0))
    assert closed.rows.tolist() == [1, 2] and closed.start == 0.5  # the first row stands for (0.5, 1]
    phase = history_window(history, TimeWindow(1.0, 4.0, start_exclusive=True, phase="released"))
    assert phase.rows.tolist() == [2, 3]
    equal = history_window({"time": np.array([0.1, 0.2, 0.3]), "radius": np.ones(1)})
    assert np.allclose(equal.weight, 0.1, rtol=1e-12) and math.isclose(equal.duration, 0.3, rel_tol=1e-12)
    assert sphere_columns_of(history, "free").tolist() == [1, 2]
    assert sphere_columns_of({"radius": np.ones(2)}, "free").tolist() == [0, 1]  # no fixed: all free
    with pytest.raises(ValueError, match=r"^window: got 5.0:6.0; accepted: a window holding rows"):
        history_window(history, (5.0, 6.0))


def test_one_reference_diameter_and_one_channel_for_every_statistic():
    # A fixed 4 mm sphere under free ones of 8 and 12 mm: D is the free spheres' mean, 10 mm (not the
    # 8 mm of all three), the same in the scene's derived numbers, the particle statistics and the
    # Shields number (stats.json's scales.diameter reads the derived one); the channel's faces, wall
    # normal and depth are computed once, with the scene (workflow/scene/derived.py).
    raw = {
        "name": "bed", "domain": {"min": [0, 0, 0], "max": [0.06, 0.032, 0.05], "periodic": [True, True, False]},
        "gravity": [0.0, 0.0, -9.81], "fluid": {"density": 1000.0, "kinematic_viscosity": 1e-6},
        "boundaries": {"zmax": "slip"},
        "flow": {"drive": {"kind": "friction_velocity", "friction_velocity": 0.02}},
        "particles": {"defaults": {"diameter": 0.01, "density": 2650.0},
                      "spheres": [{"position": [0.01, 0.015, 0.002], "fixed": True, "diameter": 0.004},
                                  {"position": [0.03, 0.015, 0.005], "diameter": 0.008},
                                  {"position": [0.05, 0.015, 0.006], "diameter": 0.012}]},
        "mesh": {"cells_per_diameter": 6}, "run": {"end_time": 0.01, "time_step": 0.001},
        "dem": {"backend": "yade"},  # the free spheres move (without a DEM every sphere is fixed)
    }
    derived = validate_scene(raw).derived
    assert derived.reference_diameter == pytest.approx(0.010, rel=1e-12)  # (8 + 12) / 2 mm
    assert derived.shields is not None and derived.shields.diameter == derived.reference_diameter
    assert ParticleScene.of_scene(validate_scene(raw)).diameter == derived.reference_diameter
    scales = _scales(SimpleNamespace(scene=validate_scene(raw)), {})  # stats.json's scales (took all three's: 8 mm)
    assert scales["diameter"] == derived.reference_diameter
    assert scales["density_ratio"] == pytest.approx(derived.shields.density_ratio, rel=1e-12)
    assert derived.boundary_kinds == {"xmin": "periodic", "xmax": "periodic", "ymin": "periodic",
                                      "ymax": "periodic", "zmin": "wall", "zmax": "slip"}
    assert derived.wall_normal == (2, ["zmin"]) and derived.depth == pytest.approx(0.05)  # the gap under a lid
    assert load_scene("fixed-sphere-re20").derived.wall_normal is None  # no channel: no depth either
    assert load_scene("fixed-sphere-re20").derived.depth is None
