"""Unit tests of the entrainment statistics (workflow/statistics/entrainment.py).

Planted answers: spheres set moving at known rows after a planted sweep (Q4) at their probes,
spheres at rest, clusters; and the vectorised counts against a plain loop over spheres and rows.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from workflow.statistics.entrainment import (
    entrainment_events, entrainment_statistics, episode_reach, event_clusters, lookback_mean, quadrant,
)
from workflow.statistics.particle_scene import ParticleScene

D, U_TAU, DT = 0.01, 0.05, 0.01  # D / u_tau = 0.2 s = 20 rows: default lookback 10 rows, cluster time 20


def numbers(**kw):
    base = dict(fluid_density=1000.0, particle_density=2650.0, gravity=[0, 0, -9.81], domain_min=[0, 0, 0],
                domain_max=[0.2, 0.1, 0.1], periodic=[True, True, False], diameter=D, u_tau=U_TAU)
    return ParticleScene(**(base | kw))


def mean_flow(height):
    """The mean fluid velocity the tests plant: U = 20 u_tau z / 0.1 m along x, none across."""
    height = np.asarray(height, dtype=float)
    return np.stack([20 * U_TAU * height / 0.1, np.zeros_like(height), np.zeros_like(height)], axis=-1)


def resting_bed(rows=300, spheres=24, seed=2, noise=0.2):
    """Spheres at rest on a 6 x 4 lattice (spacing 3 D) at z = 0.02 m, probes reading the mean flow
    plus Gaussian noise of ``noise`` u_tau in u and w (random quadrants)."""
    rng = np.random.default_rng(seed)
    lattice = np.stack(np.meshgrid(np.arange(6) * 3 * D + D, np.arange(4) * 2.5 * D + D, indexing="ij"), -1)
    xy = lattice.reshape(-1, 2)[:spheres]
    position = np.zeros((rows, spheres, 3))
    position[..., :2] = xy
    position[..., 2] = 0.02
    probe = mean_flow(position[..., 2] + 0.65 * D)
    probe[..., 0] += noise * U_TAU * rng.standard_normal((rows, spheres))
    probe[..., 2] += noise * U_TAU * rng.standard_normal((rows, spheres))
    return {"time": DT * np.arange(1, rows + 1), "id": np.arange(spheres) + 100, "radius": np.full(spheres, D / 2),
            "position": position, "velocity": np.zeros((rows, spheres, 3)), "probe_velocity": probe,
            "fixed": np.zeros(spheres, bool)}


def plant(history, sphere, row, sweep_rows=8):
    """Sphere ``sphere`` moves from ``row`` on (0.5 u_tau along x, its centre carried with it: 0.025 D a
    row, past 0.5 D 20 rows on), after a strong sweep at its probe (u' = +1 u_tau, w' = -1 u_tau) over
    the ``sweep_rows`` rows up to and including ``row``."""
    history["velocity"][row:, sphere, 0] = 0.5 * U_TAU
    history["position"][row:, sphere, 0] += 0.5 * U_TAU * DT * np.arange(1, history["time"].size - row + 1)
    z = history["position"][0, sphere, 2] + 0.65 * D
    history["probe_velocity"][row - sweep_rows + 1: row + 1, sphere] = mean_flow(z) + np.array([1, 0, -1]) * U_TAU


def test_quadrants_and_the_lookback_mean():
    assert quadrant(np.array([1, -1, -1, 1, np.nan]), np.array([1, 1, -1, -1, 0.0])).tolist() == [1, 2, 3, 4, 0]
    values = np.array([[1.0], [3.0], [np.nan], [7.0]])
    mean = lookback_mean(values, np.array([1.0, 2.0, 3.0, 4.0]), np.array([1.0, 1.0, 1.0, 2.0]), lookback=1.0)
    # Row 3 averages rows 2 and 3 (t >= 3): NaN left out, so 7; row 1 averages 1 and 3 -> 2 (exact).
    assert mean[:, 0].tolist() == [1.0, 2.0, 3.0, 7.0]


def test_no_events_when_every_sphere_rests():
    stats = entrainment_statistics(resting_bed(), numbers(), mean_fluid_velocity=mean_flow)
    assert stats.events.count == 0 and stats.cluster_sizes.size == 0
    assert stats.entrainment_probability == 0.0 and stats.entrainment_rate == 0.0
    assert stats.event_probability == 0.0 and (stats.moving_fraction == 0).all()
    assert math.isnan(stats.fraction_preceded_by_sweep) and math.isnan(stats.sweep_correlation)
    assert stats.threshold == pytest.approx(0.1 * U_TAU, rel=1e-15)
    scalars = stats.scalars()
    assert scalars["sweep_correlation"] is None and scalars["entrainment_events"] == 0
    assert scalars["largest_cluster"] == 0 and scalars["entrainment_probability"] == 0.0


def test_a_planted_sweep_before_each_planted_entrainment_is_found():
    history = resting_bed()
    planted = {0: 40, 5: 90, 11: 150, 17: 200, 23: 260}  # far apart in time: no clusters
    for sphere, row in planted.items():
        plant(history, sphere, row)
    stats = entrainment_statistics(history, numbers(), mean_fluid_velocity=mean_flow)
    found = dict(zip(stats.events.column.tolist(), stats.events.row.tolist()))
    assert found == planted
    assert stats.events.id.tolist() == [100 + s for s in planted]
    assert (stats.events.quadrant_before == 4).all() and (stats.events.quadrant_at_event == 4).all()
    assert stats.fraction_preceded_by_sweep == 1.0
    assert np.allclose(stats.events.u_fluctuation, U_TAU, rtol=1e-9) and np.allclose(stats.events.w_fluctuation, -U_TAU)
    # Every event follows a sweep while background sweeps (noise, about a quarter of the samples)
    # rarely do: P(E | Q4) well above P(E) (measured ratio 4.0; bound 2).
    assert stats.sweep_correlation > 2.0
    assert stats.event_probability_given_quadrant[:3].tolist() == [0.0, 0.0, 0.0]
    assert stats.entrainment_probability == pytest.approx(5 / 24, rel=1e-15)
    assert stats.entrainment_rate == pytest.approx(5 / (24 * 300 * DT), rel=1e-12)
    assert stats.cluster_sizes.tolist() == [1] * 5
    # The rest before each event is the time since the start: rows 0..row-1 at DT each.
    assert np.allclose(stats.events.rest_duration, [DT * r for r in planted.values()], rtol=1e-12)
    # Without a fluid profile the probes' own mean stands in: the planted sweeps are still Q4.
    fallback = entrainment_statistics(history, numbers())
    assert (fallback.events.quadrant_before == 4).all()


def test_clusters_are_connected_components_in_time_and_space():
    history = resting_bed(rows=200)
    # Sphere k sits at x = (k // 4) 3 D + D, y = (k % 4) 2.5 D + D: 0, 1, 2 a chain 2.5 D apart each
    # (0 and 2 are 5 D apart), 20 is 15 D from 0, 9 is set moving 90 rows later.
    for sphere, row in {0: 50, 1: 55, 2: 60, 20: 52, 9: 150}.items():
        plant(history, sphere, row, sweep_rows=5)
    stats = entrainment_statistics(history, numbers(), mean_fluid_velocity=mean_flow, cluster_distance=2.6)
    by_sphere = dict(zip(stats.events.column.tolist(), stats.events.cluster.tolist()))
    assert by_sphere[0] == by_sphere[1] == by_sphere[2]  # linked through 1 though 0 and 2 are 5 D apart
    assert len({by_sphere[0], by_sphere[20], by_sphere[9]}) == 3  # 20 is 15 D away; 9 is 90 rows later
    assert sorted(stats.cluster_sizes.tolist()) == [1, 1, 3]


def test_clusters_link_across_a_periodic_face_and_not_one_spheres_events():
    labels = event_clusters(np.array([0.0, 0.1, 0.2]), np.array([[0.001, 0, 0], [0.199, 0, 0], [0.1, 0, 0]]),
                            np.array([0, 1, 2]), max_time=1.0, max_distance=0.01, period=np.array([0.2, 0, 0]))
    assert labels.tolist() == [0, 0, 1]  # 0.002 apart through the face at x = 0.2
    bounded = event_clusters(np.array([0.0, 0.1]), np.array([[0.001, 0, 0], [0.199, 0, 0]]), np.array([0, 1]),
                             max_time=1.0, max_distance=0.01)
    assert bounded.tolist() == [0, 1]
    same = event_clusters(np.array([0.0, 0.1]), np.zeros((2, 3)), np.array([7, 7]), max_time=1.0, max_distance=1.0)
    assert same.tolist() == [0, 1]
    # A long chain (each link 1 apart, 1000 events, shuffled): one cluster.
    rng = np.random.default_rng(0)
    order = rng.permutation(1000)
    x = np.zeros((1000, 3))
    x[:, 0] = order
    chain = event_clusters(order.astype(float) * 0.0, x, np.arange(1000), max_time=0.0, max_distance=1.0)
    assert (chain == 0).all()


def test_a_minimum_rest_ignores_a_sphere_flickering_about_the_threshold():
    moving = np.zeros((12, 1), bool)
    moving[[5, 7, 9], 0] = True  # rests of 5, 1 and 1 rows before rows 5, 7 and 9
    weight = np.full(12, 0.5)
    candidate, event, rest = entrainment_events(moving, weight, min_rest=0.0)
    assert np.flatnonzero(event[:, 0]).tolist() == [5, 7, 9]
    assert rest[[5, 7, 9], 0].tolist() == [2.5, 0.5, 0.5]
    _, long_rest, _ = entrainment_events(moving, weight, min_rest=1.0)
    assert np.flatnonzero(long_rest[:, 0]).tolist() == [5]


def loop_reference(history, threshold, lookback, min_rest, min_displacement=0.0, period=(0.2, 0.1, 0.0)):
    """A plain loop over spheres and rows of the module doc's definitions (the oracle)."""
    time, v, p = history["time"], history["velocity"], history["probe_velocity"]
    rows, spheres = time.size, v.shape[1]
    w = np.diff(time, prepend=0.0)
    events, candidates = [], []
    for i in range(spheres):
        z = history["position"][0, i, 2] + 0.65 * D
        u = p[:, i, 0] - mean_flow(z)[0]
        ww = p[:, i, 2]
        moving = [math.sqrt(sum(c * c for c in v[n, i])) > threshold for n in range(rows)]
        for n in range(1, rows):
            if moving[n - 1]:
                continue
            k, rest = n - 1, 0.0
            while k >= 0 and not moving[k]:
                rest += w[k]
                k -= 1
            if rest < min_rest - 1e-12:
                continue
            inside = [m for m in range(n + 1) if time[m] >= time[n] - lookback - 1e-12]
            q = int(quadrant(np.array(sum(w[m] * u[m] for m in inside) / sum(w[m] for m in inside)),
                             np.array(sum(w[m] * ww[m] for m in inside) / sum(w[m] for m in inside))))
            candidates.append(q)
            reach, m = 0.0, n
            while m < rows and moving[m]:
                step = [history["position"][m, i, c] - history["position"][n - 1, i, c] for c in range(3)]
                step = [d - L * round(d / L) if L > 0 else d for d, L in zip(step, period)]
                reach = max(reach, math.sqrt(sum(d * d for d in step)))
                m += 1
            if moving[n] and reach >= min_displacement * D * (1 - 1e-12):
                events.append((n, i, q))
    return sorted(events), candidates


def test_the_vectorised_counts_match_a_loop_over_spheres_and_rows():
    rng = np.random.default_rng(11)
    history = resting_bed(rows=60, spheres=8, seed=4, noise=1.0)
    # Random motion: each sphere moves at random rows (speeds about the threshold).
    history["velocity"][..., 0] = rng.uniform(0.0, 0.2 * U_TAU, (60, 8))
    # Centres carried by the velocities (0 to 0.01 D a row) and wandering across (up to 0.004 D a row).
    history["position"][..., 0] += np.cumsum(history["velocity"][..., 0] * DT, axis=0)
    history["position"][..., 1] += np.cumsum(rng.uniform(-4e-5, 4e-5, (60, 8)), axis=0)
    for min_rest, min_displacement in ((0.0, 0.0), (2.5 * DT, 0.0), (0.0, 0.012), (2.5 * DT, 0.012)):
        stats = entrainment_statistics(history, numbers(), mean_fluid_velocity=mean_flow, min_rest=min_rest,
                                       min_displacement=min_displacement, lookback=3 * DT)
        events, candidates = loop_reference(history, 0.1 * U_TAU, 3 * DT, min_rest, min_displacement)
        assert len(events) > 5
        assert list(zip(stats.events.row.tolist(), stats.events.column.tolist(),
                        stats.events.quadrant_before.tolist())) == events
        candidates = np.array(candidates)
        event_q = np.array([q for _, _, q in events])
        assert stats.event_probability == pytest.approx(len(events) / len(candidates), rel=1e-12)
        p4 = (event_q == 4).sum() / (candidates == 4).sum()
        assert stats.event_probability_given_quadrant[3] == pytest.approx(p4, rel=1e-12)
        assert stats.fraction_preceded_by_sweep == pytest.approx((event_q == 4).mean(), rel=1e-12)


def test_rocking_in_a_pocket_is_no_entrainment_and_leaving_it_is():
    history = resting_bed(rows=200, spheres=2, noise=0.0)
    # Sphere 0 rocks: its speed crosses the threshold every other row, its centre stays within 0.01 D.
    history["velocity"][1::2, 0, 0] = 0.3 * U_TAU
    history["position"][1::2, 0, 0] += 0.01 * D
    plant(history, 1, 100)  # sphere 1 leaves: 0.025 D a row from row 100 on
    stats = entrainment_statistics(history, numbers(), mean_fluid_velocity=mean_flow)
    # reference: the module doc's rule (an event's motion reaches 0.5 D from the rest); exact
    assert list(zip(stats.events.column.tolist(), stats.events.row.tolist())) == [(1, 100)]
    assert stats.events.reach[0] == pytest.approx(100 * 0.5 * U_TAU * DT, rel=1e-12)  # the farthest, row 199
    assert stats.scalars()["entrainment_min_displacement"] == pytest.approx(0.5 * D, rel=1e-15)
    every = entrainment_statistics(history, numbers(), mean_fluid_velocity=mean_flow, min_displacement=0.0)
    assert every.events.count == 100 + 1  # the rocking sphere's every transition (rows 1, 3, .., 199), sphere 1's


def test_the_reach_takes_the_minimum_image_across_a_periodic_face():
    moving = np.array([[False], [True], [True], [False]])
    position = np.zeros((4, 1, 3))
    position[:, 0, 0] = [0.199, 0.001, 0.004, 0.004]  # across x = 0.2 m: 2 mm, then 5 mm from the rest
    reach = episode_reach(moving, position, np.array([0.2, 0.1, 0.0]))
    assert reach[:, 0] == pytest.approx([0.0, 0.005, 0.0, 0.0], abs=1e-15)
    unwrapped = episode_reach(moving, position)
    assert unwrapped[1, 0] == pytest.approx(0.198, rel=1e-12)


def test_without_a_friction_velocity_it_is_refused_in_one_line():
    with pytest.raises(ValueError, match=r"^u_tau: got None; accepted: a friction velocity > 0"):
        entrainment_statistics(resting_bed(rows=5), numbers(u_tau=None))
    stats = entrainment_statistics(resting_bed(rows=5), numbers(u_tau=None), u_tau=U_TAU)
    assert stats.u_tau == U_TAU


def test_clusters_of_random_events_match_the_components_of_every_pair_checked_by_hand():
    rng = np.random.default_rng(8)
    count = 300
    time = rng.uniform(0, 1, count)
    position = rng.uniform(0, 1, (count, 3))
    sphere = rng.integers(0, 50, count)
    labels = event_clusters(time, position, sphere, 0.1, 0.15, period=np.array([1.0, 0, 0]))
    # Oracle: every pair tested directly (minimum image along x), components by repeated merging.
    gap = position[:, None, :] - position[None, :, :]
    gap[..., 0] -= np.round(gap[..., 0])
    linked = ((np.abs(time[:, None] - time[None, :]) <= 0.1) & (np.linalg.norm(gap, axis=-1) <= 0.15)
              & (sphere[:, None] != sphere[None, :]))
    component = np.arange(count)
    for _ in range(count):
        merged = np.where(linked, component[None, :], count).min(axis=1)
        new = np.minimum(component, merged)
        if np.array_equal(new, component):
            break
        component = new
    same_by_hand = component[:, None] == component[None, :]
    assert np.array_equal(labels[:, None] == labels[None, :], same_by_hand)
    assert 1 < np.unique(labels).size < count  # some linked, not all
