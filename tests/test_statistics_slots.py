"""Unit tests of the slot profiles and the particle flux (workflow/statistics/slots.py, transport.py).

Synthetic spheres with known answers: the spherical-cap volumes (exact formulas), the fluxes of
spheres given velocities, Phi = q_s / sqrt((s − 1) g D³) (REFERENCE.md §6).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from workflow.statistics.particle_history import history_window
from workflow.statistics.particle_scene import ParticleScene
from workflow.statistics.slots import (
    cap_volume_below, slot_edges, slot_profiles, slot_statistics, sphere_slot_volumes,
)
from workflow.statistics.transport import particle_sum_flux, profile_flux, transport_scale, transport_statistics


def sphere_volume(r):
    return 4.0 / 3.0 * math.pi * np.asarray(r) ** 3


def test_slot_edges_cover_the_range_and_the_last_slot_is_shorter_when_the_height_does_not_divide_it():
    edges = slot_edges(0.0, 1.0, 0.3)
    assert np.allclose(edges, [0.0, 0.3, 0.6, 0.9, 1.0], rtol=0, atol=1e-15)
    exact = slot_edges(0.0, 1.0, 0.1)
    assert exact.size == 11 and exact[-1] == 1.0
    with pytest.raises(ValueError, match="slot_height: got 0"):
        slot_edges(0.0, 1.0, 0.0)


def test_cap_volumes_are_the_textbook_ones():
    r = 0.5
    # Below the centre plane: half the sphere; below the top: all; below the bottom: none (exact formulas).
    assert cap_volume_below(0.0, 0.0, r) == pytest.approx(sphere_volume(r) / 2, rel=1e-15)
    assert cap_volume_below(r, 0.0, r) == pytest.approx(sphere_volume(r), rel=1e-15)
    assert cap_volume_below(-r, 0.0, r) == 0.0
    # A cap of height h = r/2: pi h^2 (3r - h) / 3 = pi (1/16)(1.25)/3 for r = 0.5.
    assert cap_volume_below(-0.25, 0.0, r) == pytest.approx(math.pi * 0.0625 * 1.25 / 3, rel=1e-15)


def test_slot_volumes_of_random_spheres_sum_to_their_volumes():
    rng = np.random.default_rng(1)
    radius = rng.uniform(0.05, 0.3, 500)
    centre = rng.uniform(0.3, 1.7, 500)  # every sphere inside [0, 2]
    for height in (0.01, 0.037, 0.1, 0.45):
        volumes = sphere_slot_volumes(centre, radius, slot_edges(0.0, 2.0, height))
        # Reference: 4/3 pi r^3; tolerance 1e-12 relative (round-off of the cap differences).
        assert np.allclose(volumes.sum(axis=1), sphere_volume(radius), rtol=1e-12, atol=0)
        assert (volumes >= -1e-18).all()


def test_a_sphere_cut_by_a_non_periodic_wall_counts_only_its_part_inside():
    r, centre = 0.5, 0.2  # reaches 0.3 below the bottom face at 0
    volumes = sphere_slot_volumes(np.array([centre]), np.array([r]), slot_edges(0.0, 2.0, 0.1))
    outside = cap_volume_below(0.0, centre, r)  # the cap of height 0.3 below the wall
    assert outside == pytest.approx(math.pi * 0.09 * (1.5 - 0.3) / 3, rel=1e-14)
    # Reference: the sphere less its cap below the wall, to 1e-12.
    assert volumes.sum() == pytest.approx(sphere_volume(r) - outside, rel=1e-12)


def test_a_sphere_crossing_a_periodic_face_is_wrapped_into_the_top_slots():
    r, low, length = 0.25, 0.0, 2.0
    edges = slot_edges(low, low + length, 0.1)
    for centre in (0.1, -0.1, 1.95, 2.1, 4.1):  # crossing the bottom, wrapped from below, crossing the top, images
        volumes = sphere_slot_volumes(np.array([centre]), np.array([r]), edges, period=(low, length))[0]
        # The whole sphere is in the domain once (reference 4/3 pi r^3 to 1e-12)...
        assert volumes.sum() == pytest.approx(sphere_volume(r), rel=1e-12)
        # ...and its slots are those of the sphere at the wrapped centre on an unbounded axis, folded.
        wrapped = low + (centre - low) % length
        wide = slot_edges(low - length, low + 2 * length, 0.1)
        unfolded = sphere_slot_volumes(np.array([wrapped]), np.array([r]), wide)[0].reshape(3, -1).sum(axis=0)
        assert np.allclose(volumes, unfolded, rtol=0, atol=1e-14 * sphere_volume(r))
    # Bounded, the same sphere at 0.1 loses its part below the face.
    bounded = sphere_slot_volumes(np.array([0.1]), np.array([r]), edges)[0]
    assert bounded.sum() < sphere_volume(r) * 0.9
    with pytest.raises(ValueError, match="periodic slots"):
        sphere_slot_volumes(np.array([0.5]), np.array([1.5]), edges, period=(low, length))


def test_slot_profiles_of_a_layer_give_its_concentration_velocity_and_flux():
    # 9 spheres r = 0.1 centred at z = 0.5 in a 1 x 1 plane, moving at 2 m/s along x; one slot from
    # 0.3 to 0.7 holds them whole: c = 9 (4/3 pi r^3) / (1 x 0.4), u_p = 2, c u_p = 2 c (exact).
    count, r = 9, 0.1
    centre = np.full((1, count), 0.5)
    velocity = np.zeros((1, count, 3))
    velocity[..., 0] = 2.0
    profiles = slot_profiles(centre, np.full(count, r), velocity, np.array([0.0, 0.3, 0.7, 1.0]), 1.0)
    c = count * sphere_volume(r) / 0.4
    assert profiles.concentration == pytest.approx([0.0, c, 0.0], rel=1e-12, abs=0)
    assert profiles.mean_velocity[1] == pytest.approx([2.0, 0.0, 0.0], rel=1e-12)
    assert np.isnan(profiles.mean_velocity[0]).all()  # no solid there
    assert profiles.flux_density[:, 0] == pytest.approx([0.0, 2.0 * c, 0.0], rel=1e-12, abs=0)
    assert np.allclose(profiles.centres, [0.15, 0.5, 0.85]) and np.allclose(profiles.height, [0.3, 0.4, 0.3])


def test_slot_mean_velocity_is_weighted_by_volume_in_the_slot_and_by_time():
    # Two rows: a sphere at u = 1 for 3 s, then u = 5 for 1 s; the time-weighted mean is 2 (exact).
    centre = np.full((2, 1), 0.5)
    velocity = np.array([[[1.0, 0, 0]], [[5.0, 0, 0]]])
    profiles = slot_profiles(centre, np.array([0.1]), velocity, np.array([0.0, 1.0]), 1.0, weight=np.array([3.0, 1.0]))
    assert profiles.mean_velocity[0, 0] == pytest.approx(2.0, rel=1e-14)
    assert profiles.duration == 4.0
    # Two spheres in one slot, volumes 1 : 8 (r 0.1 and 0.2), velocities 9 and 0: mean 9 / 9 = 1.
    two = slot_profiles(np.array([[0.5, 0.5]]), np.array([0.1, 0.2]), np.array([[[9.0, 0, 0], [0, 0, 0]]]),
                        np.array([0.0, 1.0]), 1.0)
    assert two.mean_velocity[0, 0] == pytest.approx(1.0, rel=1e-12)


def numbers(**kw):
    base = dict(fluid_density=1000.0, particle_density=2650.0, gravity=[0, 0, -9.81], domain_min=[0, 0, 0],
                domain_max=[1.0, 0.5, 0.4], periodic=[True, True, False], diameter=0.02)
    return ParticleScene(**(base | kw))


def test_phi_of_spheres_with_a_known_flux_both_ways():
    # 50 spheres D = 0.02 in a 1 x 0.5 plane (A = 0.5 m^2), all at u_x = 0.3 m/s: Σ V u / A =
    # 50 (pi D^3 / 6) 0.3 / 0.5; Phi = that / sqrt(1.65 g D^3) (REFERENCE.md §6), exact to 1e-12.
    rng = np.random.default_rng(3)
    count, rows = 50, 4
    position = np.stack([rng.uniform(0, 1, (rows, count)), rng.uniform(0, 0.5, (rows, count)),
                         rng.uniform(0.011, 0.389, (rows, count))], axis=-1)
    velocity = np.zeros((rows, count, 3))
    velocity[..., 0] = 0.3
    history = {"time": 0.01 * np.arange(1, rows + 1), "radius": np.full(count, 0.01), "position": position,
               "velocity": velocity}
    q = count * math.pi * 0.02**3 / 6 * 0.3 / 0.5
    phi = q / math.sqrt(1.65 * 9.81 * 0.02**3)
    result = transport_statistics(history, numbers())
    assert result.q_s_particles == pytest.approx(q, rel=1e-12)
    assert result.q_s_profile == pytest.approx(q, rel=1e-12)
    assert result.phi_particles == pytest.approx(phi, rel=1e-12)
    assert result.phi_profile == pytest.approx(phi, rel=1e-12)
    assert result.density_ratio == pytest.approx(2.65, rel=1e-15)
    assert result.rows == rows and result.start == pytest.approx(0.0) and result.end == pytest.approx(0.04)


def test_profile_integral_and_particle_sum_agree_on_a_random_moving_bed():
    # Random sizes, heights (a periodic wall-normal axis, so spheres cross its faces), velocities
    # varying with height and time, uneven row spacing: the two fluxes agree within the 5 %
    # (measured: to round-off, 1e-15, since the slots hold every sphere whole).
    rng = np.random.default_rng(7)
    count, rows = 400, 30
    time = np.cumsum(rng.uniform(0.5, 2.0, rows))
    radius = rng.uniform(0.006, 0.012, count)
    position = np.stack([rng.uniform(0, 1, (rows, count)), rng.uniform(0, 0.5, (rows, count)),
                         rng.uniform(-0.05, 0.45, (rows, count))], axis=-1)
    velocity = rng.normal(0.0, 0.05, (rows, count, 3))
    velocity[..., 0] += 3.0 * position[..., 2] ** 2
    history = {"time": time, "radius": radius, "position": position, "velocity": velocity,
               "fixed": np.zeros(count, bool), "density": np.full(count, 2650.0)}
    scene = numbers(periodic=[True, True, True])
    result = transport_statistics(history, scene, window=(time[5], time[-3]))
    assert result.rows == rows - 7
    assert abs(result.relative_difference) < 0.05
    assert abs(result.relative_difference) < 1e-12  # what the slots' definition gives (module doc)
    # The particle sum, by hand, with the window's time weights (the spacing before each row).
    window = history_window(history, (time[5], time[-3]))
    by_hand = sum(w * (sphere_volume(radius) @ velocity[n, :, 0]) for n, w in zip(window.rows, window.weight))
    assert result.q_s_particles == pytest.approx(by_hand / window.weight.sum() / 0.5, rel=1e-12)
    assert np.allclose(window.weight, np.diff(time, prepend=0.0)[5:rows - 2], rtol=1e-15)


def test_free_spheres_only_and_the_scale_without_gravity():
    count = 4
    history = {"time": np.array([1.0]), "radius": np.full(count, 0.01),
               "position": np.array([[[0.5, 0.2, 0.05]] * count]), "velocity": np.ones((1, count, 3)),
               "fixed": np.array([True, False, False, True])}
    free = slot_statistics(history, numbers(), spheres="free")
    every = slot_statistics(history, numbers(), spheres="all")
    assert free.solid_volume.sum() == pytest.approx(every.solid_volume.sum() / 2, rel=1e-12)
    assert math.isnan(transport_scale(2650.0, 1000.0, 0.0, 0.02))
    assert math.isnan(transport_statistics(history, numbers(gravity=[0, 0, 0])).phi_profile)
    with pytest.raises(ValueError, match="spheres: got 'mobile'"):
        slot_statistics(history, numbers(), spheres="mobile")
    with pytest.raises(ValueError, match="window: got 2.0:3.0"):
        slot_statistics(history, numbers(), window=(2.0, 3.0))


def test_particle_sum_and_profile_flux_helpers():
    velocity = np.array([[[1.0, 2.0, 3.0]], [[3.0, 2.0, 1.0]]])
    assert particle_sum_flux(velocity, np.array([2.0]), 4.0) == pytest.approx([1.0, 1.0, 1.0])
    profiles = slot_profiles(np.array([[0.5]]), np.array([0.1]), velocity[:1], np.array([0.0, 0.5, 1.0]), 2.0)
    assert profile_flux(profiles) == pytest.approx(sphere_volume(0.1) * np.array([1.0, 2.0, 3.0]) / 2.0, rel=1e-12)


@pytest.mark.parametrize("periodic", [False, True])
def test_slot_profiles_agree_with_the_dense_table_of_slot_volumes(periodic):
    # Two implementations: the profiles' passes over the slots each sphere spans, and the dense
    # per-plane table; random spheres and velocities, uneven slots, to 1e-12 of the largest value.
    rng = np.random.default_rng(12)
    rows, count = 7, 300
    radius = rng.uniform(0.004, 0.03, count)
    centre = rng.uniform(-0.1, 0.5, (rows, count)) if periodic else rng.uniform(0.0, 0.4, (rows, count))
    velocity = rng.normal(0, 1, (rows, count, 3))
    weight = rng.uniform(0.1, 1.0, rows)
    edges = np.array([0.0, 0.013, 0.05, 0.051, 0.2, 0.33, 0.4])
    period = (0.0, 0.4) if periodic else None
    profiles = slot_profiles(centre, radius, velocity, edges, 2.0, weight, period)
    table = sphere_slot_volumes(centre, np.broadcast_to(radius, centre.shape), edges, period)  # (rows, count, slots)
    fraction = weight / weight.sum()
    solid = np.einsum("r,rns->s", fraction, table)
    momentum = np.einsum("r,rns,rnc->sc", fraction, table, velocity)
    assert np.allclose(profiles.solid_volume, solid, rtol=0, atol=1e-12 * solid.max())
    assert np.allclose(profiles.flux_density * 2.0 * np.diff(edges)[:, None], momentum, rtol=0,
                       atol=1e-12 * np.abs(momentum).max())
