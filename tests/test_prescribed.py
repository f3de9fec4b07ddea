"""Unit tests of adapters/prescribed.py against the closed-form motion of each kind."""

from types import SimpleNamespace

import numpy as np
import pytest

from workflow.exchange import HydroForces
from adapters.prescribed import PrescribedMotion
from workflow.scene import ConstantMotion, FixedMotion, ParticleArrays, SineMotion, TableMotion


def particle(pid, kind, position=(0.0, 0.0, 0.0), fixed=False, **fields):
    """One sphere's record: its id, centre, fixed flag and a real motion model of ``kind``."""
    models = {"fixed": FixedMotion, "constant": ConstantMotion, "sine": SineMotion, "table": TableMotion}
    if kind in models:
        given = {k: (tuple(map(tuple, v)) if k == "table" else tuple(v)) if k != "frequency" else v
                 for k, v in fields.items()}
        motion = models[kind](kind=kind, **given)
    else:
        motion = SimpleNamespace(kind=kind)
    return pid, position, fixed, motion


def scene_of(*particles):
    """The spheres as the scene's arrays (what PrescribedMotion reads)."""
    ids, positions, fixed, motions = zip(*particles)
    return ParticleArrays.of(positions, 0.01, 2500.0, fixed=fixed, id=ids, motions=motions)


DT = 1e-3


def test_fixed_particle_never_moves_and_is_flagged():
    motion = PrescribedMotion(scene_of(particle(3, "fixed", (0.1, 0.2, 0.3))), time_step=DT)
    states = motion.initial_states()
    np.testing.assert_array_equal(states.position, [[0.1, 0.2, 0.3]])
    np.testing.assert_array_equal(states.velocity, [[0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(states.fixed, [True])
    later = motion.advance(500, 500 * DT, DT, HydroForces.zeros(states.id))
    np.testing.assert_array_equal(later.position, states.position)


def test_constant_velocity_and_spin():
    p = particle(1, "constant", (1.0, 0.0, 0.0), velocity=(0.2, -0.1, 0.0), angular_velocity=(0, 0, 3.0))
    motion = PrescribedMotion(scene_of(p), time_step=DT)
    # states of step n are those at t(n) = n dt: step 1 at 1 ms, step 11 after advance(10)
    np.testing.assert_allclose(motion.initial_states().position, [[1.0002, -0.0001, 0.0]], rtol=1e-14)
    states = motion.advance(10, 10 * DT, DT, HydroForces.zeros([1]))
    np.testing.assert_allclose(states.position, [[1.0 + 0.2 * 0.011, -0.1 * 0.011, 0.0]], rtol=1e-14)
    np.testing.assert_array_equal(states.velocity, [[0.2, -0.1, 0.0]])
    np.testing.assert_array_equal(states.angular_velocity, [[0.0, 0.0, 3.0]])
    np.testing.assert_array_equal(states.fixed, [False])


def test_sine_motion_matches_closed_form():
    amplitude, frequency = np.array([0.0, 0.004, 0.0]), 2.5
    motion = PrescribedMotion(
        scene_of(particle(2, "sine", (0.0, 0.01, 0.0), amplitude=amplitude, frequency=frequency)),
        time_step=DT,
    )
    for t in (0.0, 0.037, 0.1, 0.25):
        states = motion.states_at(t)
        omega = 2 * np.pi * frequency
        np.testing.assert_allclose(states.position[0], [0, 0.01, 0] + amplitude * np.sin(omega * t), atol=1e-15)
        np.testing.assert_allclose(states.velocity[0], omega * amplitude * np.cos(omega * t), atol=1e-15)


def test_table_velocity_is_piecewise_linear_and_position_its_exact_integral():
    # v_x: 0 at t=0, ramps to 1 m/s at t=1 s, held at 1 until t=2 s, then held (end of table)
    table = [[0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, -0.5], [2.0, 1.0, 0.0, -0.5]]
    motion = PrescribedMotion(scene_of(particle(5, "table", (0.0, 0.0, 1.0), table=table)), time_step=DT)

    def exact_x(t):  # ∫ v dt of the ramp-then-hold profile
        return 0.5 * t**2 if t <= 1.0 else 0.5 + (t - 1.0)

    for t in (0.0, 0.3, 1.0, 1.7, 2.0, 3.5):
        states = motion.states_at(t)
        np.testing.assert_allclose(states.velocity[0, 0], min(t, 1.0), rtol=1e-14)
        np.testing.assert_allclose(states.position[0, 0], exact_x(t), rtol=1e-14, atol=1e-16)
        np.testing.assert_allclose(states.position[0, 2], 1.0 - 0.5 * exact_x(t), rtol=1e-14)


def test_mixed_kinds_keep_their_order_and_ids():
    scene = scene_of(
        particle(10, "sine", amplitude=(0.001, 0, 0), frequency=1.0),
        particle(11, "fixed"),
        particle(12, "constant", velocity=(0, 0, 1.0)),
        particle(13, "constant", fixed=True, velocity=(0, 0, 1.0)),
    )
    states = PrescribedMotion(scene, time_step=DT).states_at(0.5)
    np.testing.assert_array_equal(states.id, [10, 11, 12, 13])
    np.testing.assert_array_equal(states.fixed, [False, True, False, True])
    np.testing.assert_allclose(states.position[:, 2], [0.0, 0.0, 0.5, 0.0])


def test_unknown_kind_is_refused_naming_the_key():
    with pytest.raises(ValueError, match="motion.kind"):
        PrescribedMotion(scene_of(particle(1, "spiral")), time_step=DT)


@pytest.mark.parametrize(
    "motion",
    [
        "{kind: fixed}",
        "{kind: constant, velocity: [0.05, 0, -0.01], angular_velocity: [0, 0, 2]}",
        "{kind: sine, amplitude: [0.002, 0, 0.001], frequency: 5}",
        "{kind: table, table: [[0, 0, 0, 0], [0.04, 0.05, 0, 0], [0.08, -0.02, 0.01, 0]]}",
    ],
    ids=["fixed", "constant", "sine", "table"],
)
def test_motion_of_a_real_scene_matches_the_scene_model(motion):
    from workflow.scene import load_scene

    scene = load_scene("moving-sphere", [f"particles.defaults.motion={motion}", "run.time_step=0.005"])
    particles = scene.derived.particles
    prescribed = PrescribedMotion(particles, scene.derived.time_step)
    assert prescribed.time_step == 0.005
    spec, origin = particles.motions[0], particles.position[0]
    for t in (0.0, 0.013, 0.05, 0.1):
        states = prescribed.states_at(t)
        np.testing.assert_allclose(states.position[0], spec.position_at(origin, t), rtol=1e-13, atol=1e-16)
        np.testing.assert_allclose(states.velocity[0], spec.velocity_at(t), rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(prescribed.initial_states().position[0],
                               spec.position_at(origin, 0.005), rtol=1e-13, atol=1e-16)


def test_many_spheres_sharing_kinds_match_each_ones_scene_model():
    # 300 spheres: 100 of their own constant velocity, 100 of their own sine, 100
    # sharing one table; each against its motion model's closed form (to 1e-13).
    rng = np.random.default_rng(7)
    table = ((0.0, 0.0, 0.0, 0.0), (0.05, 0.02, -0.01, 0.0), (0.1, 0.0, 0.0, 0.03))
    shared = TableMotion(kind="table", table=table)
    motions = (
        [ConstantMotion(kind="constant", velocity=tuple(v)) for v in rng.uniform(-0.1, 0.1, (100, 3))]
        + [SineMotion(kind="sine", amplitude=tuple(a), frequency=float(f))
           for a, f in zip(rng.uniform(-1e-3, 1e-3, (100, 3)), rng.uniform(0.5, 5.0, 100))]
        + [shared] * 100
    )
    positions = rng.uniform(-1.0, 1.0, (300, 3))
    prescribed = PrescribedMotion(ParticleArrays.of(positions, 0.01, motions=motions), DT)
    assert len(prescribed.tables) == 1  # the shared table is integrated once per step
    for t in (0.0, 0.03, 0.07, 0.2):
        states = prescribed.states_at(t)
        expected = np.array([m.position_at(x, t) for m, x in zip(motions, positions)])
        np.testing.assert_allclose(states.position, expected, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(states.velocity, [m.velocity_at(t) for m in motions], rtol=1e-13, atol=1e-15)
