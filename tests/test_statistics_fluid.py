"""Fluid-phase statistics on synthetic data with known answers (issue 13): the stresses of the
double average (turbulent and dispersive), u_tau from the drive and from the total-stress line,
the rough-wall log-law fit of the bed (y_b, k_s) and the quadrant split of <u'w'>.

Axes: flow along x, span y, wall-normal z (the study's y)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workflow.statistics import (
    QUADRANTS,
    CellGeometry,
    QuadrantAccumulator,
    drive_friction_velocity,
    fit_log_law,
    log_law,
    log_law_bulk_velocity,
    plane_time_average,
    quadrant_profiles,
    stress_friction_velocity,
)

ROUND_OFF = 1e-12


def uniform_mesh(nx=8, ny=4, nz=6, lengths=(2.0, 1.0, 1.5)):
    """Cell centres and volumes of a uniform box, x fastest; and the layers' centre heights."""
    edges = [np.linspace(0, length, n + 1) for n, length in zip((nx, ny, nz), lengths)]
    cx, cy, cz = (0.5 * (e[1:] + e[:-1]) for e in edges)
    z, y, x = np.meshgrid(cz, cy, cx, indexing="ij")
    centres = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    volume = np.prod([length / n for n, length in zip((nx, ny, nz), lengths)])
    return CellGeometry(centres=centres, volumes=np.full(len(centres), volume)), cz


# --------------------------------------------------------------------------- stresses


def _bed_like_snapshots(geometry, solid=None, steps=4):
    """A time-mean field varying along x (ū = U + A cos, w̄ = Bw cos) and temporal fluctuations
    whose time mean is zero in every cell (their sign flips every snapshot)."""
    x, y, z = geometry.centres.T
    wave = np.cos(2 * np.pi * x / 2.0)                # a whole period over the 8 cells along x
    mean_u, amp_u, amp_w = 1.0 + z, 0.2 * z, 0.1 * (2 - z)
    fluct = np.where(np.arange(len(x)) % 2 == 0, 1.0, -1.0)  # alternates with x
    snapshots = []
    for step in range(steps):
        sign = 1.0 if step % 2 == 0 else -1.0
        u = mean_u + amp_u * wave + sign * 0.05 * fluct
        w = amp_w * wave + sign * 0.03 * fluct
        velocity = np.column_stack([u, np.zeros_like(u), w])
        if solid is not None:
            velocity[solid >= 1] = 1e3                # inside the spheres: never counted
        snapshots.append((velocity, solid))
    return snapshots


def test_the_dispersive_stress_is_the_plane_covariance_of_the_time_mean_field():
    geometry, cz = uniform_mesh()
    solid = np.where(geometry.centres[:, 1] < 0.25, 1.0, 0.0)  # the row y = 1/8: all solid
    profiles = plane_time_average(_bed_like_snapshots(geometry, solid), geometry, nu=1e-3, wall=0.0)
    # <ũw̃> = A Bw <cos²> = 0.2 z 0.1 (2 - z) / 2 (equispaced points over a period: <cos²> = 1/2
    # exactly); <u'w'> temporal = 0.05 * 0.03; the total is their sum. Round-off.
    dispersive = 0.2 * cz * 0.1 * (2 - cz) / 2
    np.testing.assert_allclose(profiles.dispersive_shear_stress, dispersive, rtol=1e-11)
    np.testing.assert_allclose(profiles.turbulent_shear_stress, 0.05 * 0.03, rtol=1e-10)
    np.testing.assert_allclose(profiles.reynolds_shear_stress, dispersive + 0.05 * 0.03, rtol=1e-11)
    # <ũũ> = A²/2, <u'u'> = 0.05²: the decomposition holds for every component
    np.testing.assert_allclose(profiles.dispersive_covariance[:, 0, 0], (0.2 * cz) ** 2 / 2, rtol=1e-11)
    np.testing.assert_allclose(profiles.turbulent_covariance[:, 0, 0], 0.05**2, rtol=1e-10)
    np.testing.assert_allclose(profiles.streamwise_velocity, 1.0 + cz, rtol=ROUND_OFF)
    # total = nu dU/dz - <u'w'> - <ũw̃>, nu dU/dz = 1e-3 (exact for a straight line)
    np.testing.assert_allclose(profiles.total_shear_stress, 1e-3 - dispersive - 0.05 * 0.03, rtol=1e-10)
    assert profiles.fluid_fraction == pytest.approx(np.full(cz.size, 0.75), rel=ROUND_OFF)


def test_a_smooth_channel_has_no_dispersive_stress():
    geometry, cz = uniform_mesh()
    snapshots = []
    for step in range(6):  # every cell's time mean is its layer's: the plane is homogeneous
        sign = 1.0 if step % 2 == 0 else -1.0
        x = geometry.centres[:, 0]
        u = 3.0 + geometry.centres[:, 2] + sign * 0.1 * np.sin(2 * np.pi * x / 2.0)
        w = sign * -0.04 * np.sin(2 * np.pi * x / 2.0)
        snapshots.append((np.column_stack([u, 0 * u, w]), None))
    profiles = plane_time_average(snapshots, geometry, nu=1e-3, wall=0.0)
    # round-off beside <u'w'> = -0.1 * 0.04 / 2
    np.testing.assert_allclose(profiles.dispersive_shear_stress, 0.0, atol=1e-15)
    np.testing.assert_allclose(profiles.turbulent_shear_stress, -0.002, rtol=1e-11)
    np.testing.assert_allclose(profiles.turbulent_shear_stress, profiles.reynolds_shear_stress, rtol=1e-12)


# --------------------------------------------------------------------------- u_tau


def test_u_tau_from_the_drive_is_the_column_above_the_level():
    drive = {"kind": "friction_velocity", "gradient_applied": 0.00405}
    # closed channel: sqrt(G delta) = sqrt(0.00405 * 0.02) = 0.009 (the channel-les scene's), exact
    assert drive_friction_velocity(drive, top=0.02, level=0.0) == pytest.approx(0.009, rel=ROUND_OFF)
    # over a bed: the column from y_b to the lid, sqrt(G (d - y_b))
    assert drive_friction_velocity(drive, top=0.04, level=0.01) == pytest.approx(math.sqrt(0.00405 * 0.03),
                                                                              rel=ROUND_OFF)
    assert math.isnan(drive_friction_velocity(None, 1.0, 0.0))
    assert math.isnan(drive_friction_velocity({"gradient_applied": None}, 1.0, 0.0))
    with pytest.raises(ValueError, match=r"^top: got 0.0; accepted: a height above the level 0.5"):
        drive_friction_velocity(drive, top=0.0, level=0.5)


def test_u_tau_from_the_total_stress_line_extrapolated_to_the_bed():
    y_b, depth, u_tau = 0.25, 1.0, 0.03
    z = np.linspace(0.0, 1.25, 51)
    stress = u_tau**2 * (1 - (z - y_b) / depth)
    stress[z < 0.35] *= 0.3  # inside the roughness the fluid stress falls away: outside the range
    found = stress_friction_velocity(z, stress, level=y_b, fit_range=(0.4, 1.0))
    # the line is exact above the bed: round-off
    assert found.u_tau == pytest.approx(u_tau, rel=1e-12)
    assert found.slope == pytest.approx(-u_tau**2 / depth, rel=1e-10)
    assert found.points == int(((z >= 0.4) & (z <= 1.0)).sum()) and found.fit_range == (0.4, 1.0)
    with pytest.raises(ValueError, match=r"^fit_range: got \(0.4, 0.41\); accepted: low < high"):
        stress_friction_velocity(z, stress, level=y_b, fit_range=(0.4, 0.41))


# --------------------------------------------------------------------------- the bed


def test_the_log_law_fit_recovers_the_bed_level_and_roughness():
    # the study's numbers (Ji et al. 2013, Table I): y_b = 0.84 k, k_s = 0.807 k, k = 0.3 d; d = 1
    d, k, u_tau = 1.0, 0.3, 0.05
    y_b, k_s = 0.84 * k, 0.807 * k
    z = np.linspace(0.31, 0.7, 40)                 # the crests (k) to 0.7 d
    noise = 0.02 * np.random.default_rng(3).standard_normal(z.size)  # 0.02 u_tau: about 0.2 % of U
    velocity = u_tau * (log_law(z, y_b, k_s) + noise)
    fit = fit_log_law(z, velocity, u_tau, fit_range=(0.3, 0.7))
    # recovered within 1 % (the test; measured +0.04 % and -0.02 %)
    assert fit.y_b == pytest.approx(y_b, rel=0.01) and fit.k_s == pytest.approx(k_s, rel=0.01)
    # the uncertainties are those of the noise: the errors within 3 standard uncertainties
    assert abs(fit.y_b - y_b) < 3 * fit.y_b_error and abs(fit.k_s - k_s) < 3 * fit.k_s_error
    assert 0 < fit.y_b_error < 0.01 * y_b
    # the residual is the noise's rms (0.02) within 20 % (40 points, two parameters)
    assert fit.residual == pytest.approx(np.sqrt(np.mean(noise**2)), rel=0.2)
    assert (fit.fit_range, fit.points, fit.kappa, fit.additive) == ((0.3, 0.7), 40, 0.41, 8.5)
    # without noise: to the optimiser's tolerance (1e-8 relative)
    exact = fit_log_law(z, u_tau * log_law(z, y_b, k_s), u_tau, fit_range=(0.3, 0.7))
    assert exact.y_b == pytest.approx(y_b, rel=1e-6) and exact.k_s == pytest.approx(k_s, rel=1e-6)
    assert exact.residual < 1e-8


def test_kappa_and_the_constant_are_options_for_a_transitionally_rough_bed():
    z = np.linspace(0.02, 0.2, 25)
    velocity = 0.01 * log_law(z, 0.005, 0.002, kappa=0.40, additive=6.0)
    fit = fit_log_law(z, velocity, 0.01, fit_range=(0.0, 1.0), kappa=0.40, additive=6.0)
    assert fit.y_b == pytest.approx(0.005, rel=1e-6) and fit.k_s == pytest.approx(0.002, rel=1e-6)
    # the same profile read with the study's constants gives another bed: the options matter
    other = fit_log_law(z, velocity, 0.01, fit_range=(0.0, 1.0))
    assert abs(other.k_s / 0.002 - 1) > 0.1


@pytest.mark.parametrize("kwargs, message", [
    ({"fit_range": (0.5, 0.3)}, r"^fit_range: got \(0.5, 0.3\); accepted: low < high"),
    ({"fit_range": (0.3, 0.31)}, r"^fit_range: got \(0.3, 0.31\); accepted: .*at least three layers"),
    ({"u_tau": 0.0}, r"^u_tau: got 0.0; accepted: a friction velocity > 0"),
    ({"kappa": -1.0}, r"^kappa: got -1.0; accepted: a number > 0"),
])
def test_a_bad_fit_is_refused_in_one_line(kwargs, message):
    z = np.linspace(0.3, 0.7, 20)
    arguments = {"u_tau": 1.0, "fit_range": (0.3, 0.7), **kwargs}
    with pytest.raises(ValueError, match=message):
        fit_log_law(z, log_law(z, 0.25, 0.24), **arguments)


def test_the_studys_bed_gives_its_bulk_velocity():
    # Ji et al. (2013) Table I: y_b = 0.84 k, k_s = 0.807 k, k = 0.3 d, U_b = 8.578 u_tau over the fluid
    # depth h = d - y_b = 2.493 k (REFERENCE.md §1). The log law from y_b to the lid, its mean over h:
    k = 0.3
    y_b, k_s = 0.84 * k, 0.807 * k
    unclipped = log_law_bulk_velocity(y_b, k_s, top=1.0, clip=False)
    # within 3 % (the test): measured +2.73 % (the log law overshoots near the lid: its
    # surface value 11.25 against the study's U_c 10.80)
    assert unclipped == pytest.approx(8.578, rel=0.03)
    # checked against the mean of the profile integrated numerically (midpoint rule, 2e5 points)
    h = 1.0 - y_b
    eta = (np.arange(200_000) + 0.5) * h / 200_000
    profile = np.log(eta / k_s) / 0.41 + 8.5
    assert unclipped == pytest.approx(profile.mean(), rel=1e-6)
    # clipped at zero below z0 = k_s exp(-0.41 * 8.5): + z0/(kappa h) = 0.0242, i.e. 8.837 (+3.01 %)
    clipped = log_law_bulk_velocity(y_b, k_s, top=1.0)
    assert clipped == pytest.approx(np.clip(profile, 0, None).mean(), rel=1e-6)
    assert clipped - unclipped == pytest.approx(k_s * math.exp(-0.41 * 8.5) / (0.41 * h), rel=1e-12)
    assert clipped == pytest.approx(8.578, rel=0.031)


# --------------------------------------------------------------------------- quadrants

# Four planted (u', w') values, one per quadrant, each on a quarter of the fluid samples of every
# layer: their means are zero (1 - 2 - 0.5 + 1.5 = 0; 0.5 + 1 - 0.5 - 1 = 0), so the layer mean is
# the planted U(z), and <u'w'>_q = product / 4. Total <u'w'> = (0.5 - 2 + 0.25 - 1.5) / 4 = -0.6875.
_PLANTED = np.array([[1.0, 0.5], [-2.0, 1.0], [-0.5, -0.5], [1.5, -1.0]])  # Q1, Q2, Q3, Q4


def _planted_snapshots(geometry, steps=4, seed=5, half_solid_sweeps=False):
    rng = np.random.default_rng(seed)
    z = geometry.centres[:, 2]
    scale = 1.0 + z  # the fluctuations grow with height: fractions stay, stresses scale by scale²
    cells = len(z)
    layer_cells = [np.flatnonzero(np.isclose(z, h)) for h in np.unique(z)]
    snapshots = []
    for _ in range(steps):
        quadrant = np.empty(cells, dtype=int)
        for ids in layer_cells:  # a quarter of each layer's cells in each quadrant, shuffled
            quadrant[ids] = rng.permutation(np.repeat(np.arange(4), ids.size // 4))
        solid = np.zeros(cells)
        if half_solid_sweeps:
            solid[quadrant == 3] = 0.5  # each sweep sample's cell half solid: half its weight
        u = 4.0 + z + scale * _PLANTED[quadrant, 0]
        w = scale * _PLANTED[quadrant, 1]
        velocity = np.column_stack([u, rng.standard_normal(cells), w])
        snapshots.append((velocity, solid))
    return snapshots


def test_the_quadrant_split_of_a_planted_distribution():
    geometry, cz = uniform_mesh(nx=8, ny=4, nz=5)  # 32 cells a layer
    snapshots = _planted_snapshots(geometry)
    fluid = [(velocity, None) for velocity, _ in snapshots]
    profiles = plane_time_average(fluid, geometry, nu=1e-6, wall=0.0)
    split = quadrant_profiles(fluid, geometry, profiles, holes=(0.0, 0.4, 1.0, 2.5))
    products = _PLANTED[:, 0] * _PLANTED[:, 1]
    scale2 = (1 + cz) ** 2
    # the layer's <u'w'> is the profile's (round-off) and the planted one
    np.testing.assert_allclose(split.reynolds_shear_stress, profiles.reynolds_shear_stress, rtol=1e-12)
    np.testing.assert_allclose(split.reynolds_shear_stress, products.sum() / 4 * scale2, rtol=1e-12)
    # H = 0: contributions product/4 each, fractions product / sum: Q1 -0.182, Q2 0.727, Q3 -0.091,
    # Q4 0.545; they add up to 1. Round-off.
    np.testing.assert_allclose(split.contribution[0], np.outer(scale2, products / 4), rtol=1e-12)
    np.testing.assert_allclose(split.fraction[0], np.tile(products / products.sum(), (cz.size, 1)), rtol=1e-12)
    np.testing.assert_allclose(split.fraction[0].sum(axis=1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(split.time_fraction[0], 0.25, rtol=1e-12)
    # holes: u_rms w_rms = sqrt(1.875 * 0.625) = 1.0825 (scaled); |u'w'| = 0.5, 2, 0.25, 1.5 (scaled)
    # H 0.4 (0.433): Q3 drops out; H 1 (1.0825): only Q2 and Q4 are left; H 2.5 (2.71): nothing
    kept = {1: [True, True, False, True], 2: [False, True, False, True], 3: [False, False, False, False]}
    for k, mask in kept.items():
        expected = np.where(mask, products / products.sum(), 0.0)
        np.testing.assert_allclose(split.fraction[k], np.tile(expected, (cz.size, 1)), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(split.time_fraction[k], np.tile(np.where(mask, 0.25, 0), (cz.size, 1)))
    assert split.holes == (0.0, 0.4, 1.0, 2.5) and split.snapshots == 4 and QUADRANTS[1] == "Q2"


def test_the_quadrant_split_counts_the_fluid_only():
    geometry, cz = uniform_mesh(nx=8, ny=4, nz=5)
    snapshots = _planted_snapshots(geometry, half_solid_sweeps=True)
    # sweep cells half solid: Q4 carries half the weight it had, and the others keep theirs. With
    # weights 1, 1, 1, 1/2 the layer mean moves, so compare with the weighted sums computed here.
    profiles = plane_time_average(snapshots, geometry, nu=1e-6, wall=0.0)
    split = quadrant_profiles(snapshots, geometry, profiles)
    np.testing.assert_allclose(split.reynolds_shear_stress, profiles.reynolds_shear_stress, rtol=1e-12)
    np.testing.assert_allclose(split.fraction[0].sum(axis=1), 1.0, rtol=1e-12)
    weights = np.array([1.0, 1.0, 1.0, 0.5])
    mean = (weights * _PLANTED.T).sum(axis=1) / weights.sum()
    fluct = _PLANTED - mean
    contribution = weights * fluct[:, 0] * fluct[:, 1] / weights.sum()
    # the shifted points stay in their quadrants (mean u' 0.15, w' 0.14: smaller than every |value|)
    assert (np.sign(fluct) == np.sign(_PLANTED)).all()
    np.testing.assert_allclose(split.fraction[0], np.tile(contribution / contribution.sum(), (cz.size, 1)),
                               rtol=1e-12)
    np.testing.assert_allclose(split.time_fraction[0], np.tile(weights / weights.sum(), (cz.size, 1)),
                               rtol=1e-12)
    # a solid cell holds garbage that must not count: all-solid cells with huge velocities
    velocity, solid = snapshots[0]
    solid = solid.copy()
    garbage = velocity.copy()
    extra = np.zeros(len(solid), dtype=bool)
    extra[::7] = True
    garbage[extra] = 1e6
    accumulator = QuadrantAccumulator(geometry, profiles.mean_velocity, profiles.rms_velocity)
    accumulator.add(garbage, np.where(extra, 1.0, solid))
    assert np.isfinite(accumulator.result().contribution).all()
    assert np.abs(accumulator.result().contribution).max() < 100


@pytest.mark.parametrize("holes, message", [
    ((0.4,), r"^holes: got \(0.4,\); accepted: hole sizes H >= 0, the first 0"),
    ((0.0, -1.0), r"^holes: got \(0.0, -1.0\); accepted"),
])
def test_bad_holes_are_refused_in_one_line(holes, message):
    geometry, cz = uniform_mesh()
    with pytest.raises(ValueError, match=message):
        QuadrantAccumulator(geometry, np.zeros((cz.size, 3)), np.ones((cz.size, 3)), holes=holes)


def test_the_quadrant_reference_is_moser_kim_mansour_at_re_tau_587():
    from workflow.statistics import channel_quadrant_reference

    reference = channel_quadrant_reference()
    assert reference.y_plus[-1] == pytest.approx(587.19) and reference.y_plus.size == 129
    # the four contributions add up to R_uv (the file's 6 digits: within 2e-5 u_tau²)
    np.testing.assert_allclose(reference.contribution.sum(axis=1), reference.reynolds_shear_stress, atol=2e-5)
    # sweeps carry more than ejections near the wall, ejections more further out (REFERENCE.md §7)
    at = {y: int(np.argmin(np.abs(reference.y_plus - y))) for y in (5, 30)}
    assert reference.fraction[at[5], 3] > reference.fraction[at[5], 1]
    assert reference.fraction[at[30], 1] > reference.fraction[at[30], 3]


def test_the_bed_and_u_tau_are_found_together():
    from workflow.statistics import fit_bed

    # an open channel of depth 1 over the study's bed: the log law above y_b, scaled by u_tau, and the
    # total stress u_tau² (d - z)/(d - y_b) (the force balance of a steady drive G = u_tau²/(d - y_b))
    d, y_b, k_s, u_tau = 1.0, 0.252, 0.2421, 0.05
    z = np.linspace(0.005, 0.995, 100)
    velocity = np.nan_to_num(u_tau * log_law(z, y_b, k_s))
    stress = np.where(z > 0.3, u_tau**2 * (d - z) / (d - y_b), 0.5 * u_tau**2)  # the bed below: off the line
    drive = {"gradient_applied": u_tau**2 / (d - y_b)}
    found = fit_bed(z, velocity, stress, top=d, fit_range=(0.3, 0.6), stress_range=(0.35, 0.9), drive=drive)
    # to the optimiser's tolerance (1e-6); the stress line starts at the range's bottom (u_tau 3.3 %
    # low there) and the rounds bring it to y_b (measured 9 rounds)
    assert found.fit.y_b == pytest.approx(y_b, rel=1e-6) and found.fit.k_s == pytest.approx(k_s, rel=1e-6)
    assert found.fit.u_tau == pytest.approx(u_tau, rel=1e-7) and found.rounds > 2
    assert found.u_tau_stress.u_tau == pytest.approx(u_tau, rel=1e-7)
    assert found.u_tau_drive == pytest.approx(u_tau, rel=1e-7) and found.u_tau_from == "total_stress"
    by_drive = fit_bed(z, velocity, stress, top=d, fit_range=(0.3, 0.6), stress_range=(0.35, 0.9), drive=drive,
                       u_tau_from="drive")
    assert by_drive.fit.y_b == pytest.approx(y_b, rel=1e-6) and by_drive.u_tau_from == "drive"
    given = fit_bed(z, velocity, stress, top=d, fit_range=(0.3, 0.6), stress_range=(0.35, 0.9),
                    u_tau_from="given", u_tau=u_tau)
    assert given.fit.k_s == pytest.approx(k_s, rel=1e-6) and given.rounds == 1 and math.isnan(given.u_tau_drive)
    with pytest.raises(ValueError, match="^u_tau_from: got 'wall'; accepted: total_stress, drive, given"):
        fit_bed(z, velocity, stress, top=d, fit_range=(0.3, 0.6), stress_range=(0.35, 0.9), u_tau_from="wall")
    with pytest.raises(ValueError, match="^u_tau_from: got 'drive'; accepted: a source that gives"):
        fit_bed(z, velocity, stress, top=d, fit_range=(0.3, 0.6), stress_range=(0.35, 0.9), u_tau_from="drive")
