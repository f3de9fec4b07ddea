"""YADE with many spheres: the sphere arrays of the input, contacts between spheres, fixed spheres, ids.

Unit tier: the spheres' arrays rendered into the client's input (adapters/yade.py) and the
client's own check of them (yade_scripts/entrain_dem.py). System
tier (``-m system``): the real client in Debian's YADE, driven alone as the
coupler would (``test_yade.Alone``), in vacuum (gravity 0) or with a
prescribed hydrodynamic load.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess

import numpy as np
import pytest
from test_yade import alone, realised_restitution, scene_and_derived  # noqa: F401 - alone is a fixture

from workflow.exchange import FLAG_FIXED, HydroForces
from adapters.yade import render_input
from workflow.scene.arrays import ParticleArrays
from workflow.paths import YADE_PYTHON, yade_client

VACUUM = ("gravity=[0, 0, 0]",)


def spheres(position, velocity=None, fixed=None, density=2000.0, radius=0.005, ids=None, materials=None,
            material=None):
    """``ParticleArrays`` at ``position`` (n, 3), of the settling scene's material by default."""
    position = np.asarray(position, dtype=float)
    count = len(position)
    if materials is None:
        materials = [scene_and_derived()[1].particles.materials[0]]
    arrays = ParticleArrays.of(position, 2 * np.asarray(radius, dtype=float), density,
                               False if fixed is None else fixed, velocity, ids)
    return dataclasses.replace(
        arrays, materials=tuple(materials), material_names=tuple(f"m{k}" for k in range(len(materials))),
        material=np.zeros(count, np.int64) if material is None else np.asarray(material, np.int64),
    )


# --------------------------------------------------------------------------- rendering (unit)


def test_the_scenes_particle_renders_as_arrays_of_one():
    scene, derived = scene_and_derived("particles.defaults.initial_velocity=[0.01, 0, -0.02]")
    arrays = render_input(scene, derived)["spheres"]
    assert arrays["count"] == 1 and arrays["fixed"] == [False]
    np.testing.assert_array_equal(arrays["velocity"], [[0.01, 0.0, -0.02]])
    np.testing.assert_array_equal(arrays["angular_velocity"], [[0.0, 0.0, 0.0]])


def test_many_spheres_render_as_arrays_with_a_materials_table():
    scene, derived = scene_and_derived()
    material = derived.particles.materials[0]
    soft = material.model_copy(update={"restitution": 0.5})
    many = spheres([[0, 0, 0], [0.012, 0, 0], [0, 0.012, 0]], fixed=[False, True, False], ids=[7, 3, 11],
                   materials=[material, soft], material=[0, 1, 1])
    spec = render_input(scene, derived, many)
    assert [m["restitution"] for m in spec["materials"]] == [0.9, 0.5]
    arrays = spec["spheres"]
    assert arrays["count"] == 3 and arrays["id"] == [7, 3, 11]
    assert arrays["fixed"] == [False, True, False] and arrays["material"] == [0, 1, 1]
    assert np.shape(arrays["position"]) == (3, 3) and np.shape(arrays["angular_velocity"]) == (3, 3)
    json.dumps(spec)  # plain JSON types only


@pytest.mark.parametrize("change, message", [
    ({"radius": [0.005, 0.005]}, r"input spheres.radius: got shape \(2,\); accepted: \(3,\)"),
    ({"material": [0, 0, 1]}, "input spheres.material: got an index outside 0 to 0"),
    ({"id": [1, 1, 2]}, "input spheres.id: got repeated ids"),
    ({"density": [2000.0, 0.0, 2000.0]}, "input spheres.density: got 0.0; accepted: > 0"),
])
def test_the_client_refuses_bad_sphere_arrays_naming_the_array(change, message):
    """The client's check of its input (yade_scripts/entrain_dem.py, before it connects)."""
    import sys

    sys.path.insert(0, str(yade_client().parent))
    from entrain_dem import spheres_from_input

    from workflow.exchange import CouplingError

    scene, derived = scene_and_derived()
    spec = render_input(scene, derived, spheres(np.zeros((3, 3)) + [[0, 0, 0], [0.012, 0, 0], [0, 0.012, 0]]))
    spheres_from_input(spec)  # as rendered: accepted
    spec["spheres"].update(change)
    with pytest.raises(CouplingError, match=message):
        spheres_from_input(spec)


def test_one_contact_model_per_scene():
    scene, derived = scene_and_derived()
    material = derived.particles.materials[0]
    hertz = material.model_copy(update={"model": "hertz", "young_modulus": 1e8, "poisson_ratio": 0.3})
    mixed = spheres([[0, 0, 0], [0.012, 0, 0]], materials=[material, hertz], material=[0, 1])
    with pytest.raises(ValueError, match="particles.materials: got models hertz, linear; accepted: one model"):
        render_input(scene, derived, mixed)


@pytest.mark.system
def test_client_refuses_a_bad_sphere_array_with_exit_2(tmp_path):
    scene, derived = scene_and_derived()
    spec = render_input(scene, derived)
    spec["spheres"]["radius"] = [0.005, 0.005]
    (tmp_path / "in.json").write_text(json.dumps(spec))
    result = subprocess.run(
        [YADE_PYTHON, str(yade_client()), "--input", str(tmp_path / "in.json"), "--socket", str(tmp_path / "none")],
        env={**os.environ, "ENTRAIN_TOKEN": "0" * 32}, capture_output=True, text=True, timeout=30,
    )
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [
        "Error: input spheres.radius: got shape (2,); accepted: (1,) (count 1)"
    ]


# --------------------------------------------------------------------------- YADE (system)


@pytest.mark.system
def test_two_free_spheres_collide_and_part_with_the_materials_restitution(alone):
    scene, derived = scene_and_derived(*VACUUM)
    # Head on along x, 0.4 mm apart, closing at 0.1 m/s: they touch at 4 ms and part ~1 ms later.
    pair = spheres([[-0.0052, 0, 0], [0.0052, 0, 0]], velocity=[[0.05, 0, 0], [-0.05, 0, 0]])
    driven = alone(scene, derived, spheres=pair)
    final = driven.advance(20)  # 10 ms
    # Reference: equal masses, m* = m/2; the relative motion is the linear
    # spring-dashpot of contact time 1 ms and restitution 0.9 with YADE's cut
    # of the attractive force (realised_restitution, 0.90203): each leaves at
    # 0.05 e. Tolerance 1 %, the error of 20 DEM steps per contact: measured
    # 0.9095 here; 0.9030 and 0.9018 at 100 and 500 steps per contact.
    # Momentum is conserved to round-off.
    e = realised_restitution(0.9, 1e-3)
    assert final.velocity[0, 0] == pytest.approx(-0.05 * e, rel=1e-2)
    assert final.velocity[1, 0] == pytest.approx(0.05 * e, rel=1e-2)
    assert abs(final.velocity[:, 0].sum()) < 1e-15
    np.testing.assert_array_equal(final.velocity[:, 1:], 0.0)
    assert (final.flags == 0).all()


@pytest.mark.system
def test_fixed_sphere_stays_put_while_a_free_one_bounces_off_it(alone):
    scene, derived = scene_and_derived(*VACUUM)
    pair = spheres([[-0.0052, 0, 0], [0.0052, 0, 0]], velocity=[[0.1, 0, 0], [0, 0, 0]], fixed=[False, True])
    driven = alone(scene, derived, spheres=pair)

    def load(states):  # a load on the fixed sphere too, which YADE must ignore
        forces = HydroForces.zeros(states.id)
        forces.force[1] = [1.0, -2.0, 3.0]
        forces.torque[1] = [1e-3, 0.0, 0.0]
        return forces

    final = driven.advance(20, load)
    # The fixed sphere: flagged FIXED, exactly where it started, at rest (blocked DOFs).
    for states in driven.states:
        assert states.flags.tolist() == [0, FLAG_FIXED]
        np.testing.assert_array_equal(states.position[1], [0.0052, 0.0, 0.0])
        np.testing.assert_array_equal(states.velocity[1], 0.0)
        np.testing.assert_array_equal(states.angular_velocity[1], 0.0)
    # The free one bounces as off a wall: a fixed sphere weighs 1e20 heaviest spheres,
    # so m* = m and the realised restitution is the material's (0.90203; tolerance
    # 1 %, 20 DEM steps per contact: measured 0.9095, the two free spheres' value;
    # 0.9011 and 0.9022 at 100 and 500 steps per contact). A fixed sphere of its
    # own mass would give m* = m/2 and e = 0.929.
    assert final.velocity[0, 0] == pytest.approx(-0.1 * realised_restitution(0.9, 1e-3), rel=1e-2)


@pytest.mark.system
def test_a_hundred_spheres_get_their_own_forces_back_by_id(alone):
    scene, derived = scene_and_derived(*VACUUM)
    grid = np.stack(np.meshgrid(*[np.arange(n) for n in (5, 5, 4)], indexing="ij"), -1).reshape(-1, 3)
    position = (grid - grid.max(axis=0) / 2) * 0.011
    rng = np.random.default_rng(11)
    ids = 1000 + 7 * rng.permutation(100)  # neither sorted nor contiguous
    density = 1000.0 + 10.0 * np.arange(100)
    hundred = spheres(position, ids=ids, density=density)
    driven = alone(scene, derived, spheres=hundred)

    def load(states):  # a load that names the sphere: F = 1e-4 N x (id, -id/2, 1) / 1000
        forces = HydroForces.zeros(states.id)
        forces.force[:] = 1e-7 * np.stack([states.id, -0.5 * states.id, np.full(100, 1000)], -1)
        forces.torque[:] = 1e-10 * np.stack([np.zeros(100), states.id, np.ones(100)], -1)
        return forces

    final = driven.advance(1, load)
    np.testing.assert_array_equal(final.id, ids)
    np.testing.assert_allclose(final.radius, 0.005)
    # Reference: from rest under a constant load, v = F dt / m and w = T dt / I
    # after one fluid step dt (leapfrog is exact for a constant acceleration);
    # m and I = 2/5 m R^2 of each sphere's own density. Tolerance 1e-12 relative.
    mass = density * 4 / 3 * math.pi * 0.005**3
    force, torque = load(final).force, load(final).torque
    dt = derived.time_step
    np.testing.assert_allclose(final.velocity, force * dt / mass[:, None], rtol=1e-12)
    np.testing.assert_allclose(final.angular_velocity, torque * dt / (0.4 * mass * 0.005**2)[:, None], rtol=1e-12)
    # and they moved from where they were, each by its own a t (t + dt_DEM) / 2
    expected = position + 0.5 * force / mass[:, None] * dt * (dt + derived.dem_time_step)
    np.testing.assert_allclose(final.position, expected, rtol=1e-12, atol=1e-15)


@pytest.mark.system
def test_two_spheres_collide_across_a_periodic_boundary(alone):
    scene, derived = scene_and_derived(*VACUUM, "domain.periodic=[true, false, false]")
    # x is periodic over [-0.03, 0.03): 0.4 mm apart across the face at x = ±0.03, closing at 0.1 m/s.
    pair = spheres([[0.0248, 0, 0], [-0.0248, 0, 0]], velocity=[[0.05, 0, 0], [-0.05, 0, 0]])
    driven = alone(scene, derived, spheres=pair)
    final = driven.advance(20)
    # Reference: the head-on collision above, through the periodic cell: the same
    # restitution, measured the same (0.9095 at 20 DEM steps per contact; 1 %),
    # and both stay reported inside the cell.
    e = realised_restitution(0.9, 1e-3)
    assert final.velocity[0, 0] == pytest.approx(-0.05 * e, rel=1e-2)
    assert final.velocity[1, 0] == pytest.approx(0.05 * e, rel=1e-2)
    x = np.array([s.position[:, 0] for s in driven.states])
    assert ((x >= -0.03) & (x < 0.03)).all()


def test_only_the_materials_in_use_go_to_the_client_and_the_walls_take_the_first():
    # An unused Hertz entry beside the spheres' linear one: the client (one contact model a run)
    # and the walls (material 0) see the linear one alone, re-indexed
    scene, derived = scene_and_derived()
    linear = derived.particles.materials[0]
    hertz = linear.model_copy(update={"model": "hertz", "young_modulus": 1e8, "poisson_ratio": 0.3})
    pair = spheres([[0, 0, 0], [0.012, 0, 0]], materials=[hertz, linear], material=[1, 1])
    spec = render_input(scene, derived, pair)
    assert [m["model"] for m in spec["materials"]] == ["linear"] and spec["wall_material"] == 0
    assert spec["spheres"]["material"] == [0, 0]
