"""Profiles of OpenFOAM's running means (workflow/statistics/running_means.py), on synthetic fields."""

from __future__ import annotations

import numpy as np
import pytest

from workflow.statistics import CellGeometry, fluid_moments, profiles_of_running_means


def channel(nz: int = 8):
    """A 4 x 3 x nz grid of unit-volume cells between walls at z = 0 and nz."""
    x, y, z = np.meshgrid(np.arange(4) + 0.5, np.arange(3) + 0.5, np.arange(nz) + 0.5, indexing="ij")
    centres = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    return CellGeometry(centres=centres, volumes=np.ones(len(centres))), centres


def test_plane_stress_is_the_mean_variance_plus_the_mean_fields_spread():
    geometry, c = channel()
    profile = c[:, 2] * (8 - c[:, 2])  # U(z)
    wiggle = 0.3 * np.cos(2 * np.pi * c[:, 1] / 3)  # a mean-field part that varies across the span
    mean = np.stack([profile + wiggle, np.zeros(len(c)), 0.1 * np.sin(2 * np.pi * c[:, 0] / 4)], axis=1)
    prime2 = np.zeros((len(c), 6))
    prime2[:, 0], prime2[:, 3], prime2[:, 5], prime2[:, 2] = 2.0, 0.5, 0.25, -0.4  # xx, yy, zz, xz
    wall, halves = profiles_of_running_means(geometry, mean, prime2, u_tau=1.0, nu=1.0, fold=False)
    z = np.arange(8) + 0.5
    np.testing.assert_allclose(wall.y_plus, z)
    np.testing.assert_allclose(wall.u_plus, z * (8 - z), rtol=1e-12)  # the wiggle averages out
    # <u'u'> = <R_xx> + the wiggle's plane variance (0.3^2 / 2 over a whole period)
    np.testing.assert_allclose(wall.rms_plus[:, 0] ** 2, 2.0 + 0.045, rtol=1e-12)
    np.testing.assert_allclose(wall.rms_plus[:, 1] ** 2, 0.25 + 0.005, rtol=1e-12)  # wall-normal: zz + (0.1^2/2)
    np.testing.assert_allclose(wall.rms_plus[:, 2] ** 2, 0.5, rtol=1e-12)  # spanwise
    np.testing.assert_allclose(wall.uv_plus, -0.4, atol=1e-12)  # the wiggle and w are uncorrelated
    assert wall.bulk_plus == pytest.approx(np.mean(z * (8 - z)), rel=1e-12) and halves is None


def test_a_closed_channel_folds_its_halves_and_says_how_far_apart_they_are():
    geometry, c = channel()
    z = c[:, 2]
    lower = z < 4
    u = np.where(lower, z, 8 - z) * np.where(lower, 1.0, 1.1)  # the upper half 10 % faster
    mean = np.stack([u, np.zeros(len(c)), np.zeros(len(c))], axis=1)
    prime2 = np.zeros((len(c), 6))
    prime2[:, 2] = np.where(lower, -1.0, 1.0)  # uw changes sign across the centre plane
    wall, halves = profiles_of_running_means(geometry, mean, prime2, u_tau=1.0, nu=0.01, fold=True)
    np.testing.assert_allclose(wall.y_plus, (np.arange(4) + 0.5) * 100)
    np.testing.assert_allclose(wall.u_plus, (np.arange(4) + 0.5) * 1.05, rtol=1e-12)
    np.testing.assert_allclose(wall.uv_plus, -1.0, atol=1e-12)
    assert halves == pytest.approx(0.1 / 1.05, rel=1e-12)


def test_solid_cells_of_alpha_solid_mean_do_not_count():
    geometry, c = channel()
    z = c[:, 2]
    alpha = np.zeros(len(c))
    alpha[(c[:, 0] < 1) & (z < 2)] = 1.0      # a solid block in the two lowest layers: 3 of 12 cells
    alpha[(c[:, 0] > 3) & (z < 1)] = 0.5      # and 3 half-solid cells in the lowest layer
    mean = np.stack([z, np.zeros(len(c)), np.zeros(len(c))], axis=1)
    mean[alpha == 1.0, 0] = 1e3               # garbage inside the solid: weight 0
    mean[alpha == 0.5, 0] = 2 * z[alpha == 0.5]  # twice as fast, at half the weight
    prime2 = np.zeros((len(c), 6))
    prime2[:, 0] = np.where(alpha == 1.0, 1e6, 1.0)
    wall, _ = profiles_of_running_means(geometry, mean, prime2, u_tau=1.0, nu=1.0, fold=False,
                                        solid_fraction=alpha)
    # lowest layer: weights 6 x 1 and 3 x 0.5 of u = 0.5 and 1.0: (3 + 0.75) / 7.5 = 0.5 (1 + 1/5)
    assert wall.u_plus[0] == pytest.approx((6 * 0.5 + 1.5 * 1.0) / 7.5, rel=1e-12)
    np.testing.assert_allclose(wall.u_plus[1:], np.arange(1, 8) + 0.5, rtol=1e-12)
    # <u'u'> = <R_xx> + the mean field's plane variance about the weighted mean (exact)
    u0 = (6 * 0.5 + 1.5 * 1.0) / 7.5
    spread = (6 * (0.5 - u0) ** 2 + 1.5 * (1.0 - u0) ** 2) / 7.5
    assert wall.rms_plus[0, 0] ** 2 == pytest.approx(1.0 + spread, rel=1e-12)
    np.testing.assert_allclose(wall.rms_plus[1:, 0], 1.0, rtol=1e-12)


def _samples(c, steps, seed, moving):
    """Per-step velocity (steps, n, 3) and solid fraction (steps, n) on the grid of ``channel``:
    random velocities; a solid fraction that moves along x from step to step (or stands still)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(steps, len(c), 3)) + np.stack([c[:, 2], 0 * c[:, 2], 0 * c[:, 2]], axis=1)
    alpha = np.zeros((steps, len(c)))
    for t in range(steps):
        shift = t if moving else 0
        alpha[t] = np.where(((c[:, 0] - 0.5 - shift) % 4 < 1) & (c[:, 2] < 2), 1.0, 0.0)
        alpha[t][(c[:, 0] > 2) & (c[:, 2] < 1)] = rng.uniform(0.2, 0.8) if moving else 0.5
    return u, alpha


@pytest.mark.parametrize("moving", [True, False])
def test_fluid_moments_give_the_fluid_only_double_average_of_every_sample(moving):
    # What fieldAverage keeps of the library's fluidU and fluidUU: the time means of (1 - a) u and
    # (1 - a) u u; the reference is the plane-and-time average over every fluid sample, weighted
    # by its fluid volume (1 - a) V, computed here directly
    geometry, c = channel()
    u, alpha = _samples(c, steps=6, seed=3, moving=moving)
    fluid = 1.0 - alpha
    fluid_u_mean = (fluid[..., None] * u).mean(axis=0)
    pairs = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
    fluid_uu_mean = np.stack([(fluid * u[..., i] * u[..., j]).mean(axis=0) for i, j in pairs], axis=1)
    mean, covariance = fluid_moments(fluid_u_mean, fluid_uu_mean, alpha.mean(axis=0))
    wall, _ = profiles_of_running_means(geometry, mean, covariance, u_tau=1.0, nu=1.0, fold=False,
                                        solid_fraction=alpha.mean(axis=0))
    layer = np.round(c[:, 2] - 0.5).astype(int)
    for k in range(8):
        w = fluid[:, layer == k]                 # every sample of the layer, weighted by its fluid
        ux, uz = u[:, layer == k, 0], u[:, layer == k, 2]
        U, W = (w * ux).sum() / w.sum(), (w * uz).sum() / w.sum()
        assert wall.u_plus[k] == pytest.approx(U, rel=1e-12)
        assert wall.uv_plus[k] == pytest.approx((w * ux * uz).sum() / w.sum() - U * W, rel=1e-10, abs=1e-12)
        assert wall.rms_plus[k, 0] ** 2 == pytest.approx((w * ux**2).sum() / w.sum() - U**2, rel=1e-10)
    if not moving:
        # a solid standing still: the same as UMean and UPrime2Mean weighted by (1 - alphaSolidMean) V
        u_mean = u.mean(axis=0)
        prime2 = np.stack([(u[..., i] * u[..., j]).mean(axis=0) - u_mean[:, i] * u_mean[:, j] for i, j in pairs],
                          axis=1)
        old, _ = profiles_of_running_means(geometry, u_mean, prime2, u_tau=1.0, nu=1.0, fold=False,
                                           solid_fraction=alpha.mean(axis=0))
        np.testing.assert_allclose(wall.u_plus, old.u_plus, rtol=1e-12)
        np.testing.assert_allclose(wall.uv_plus, old.uv_plus, rtol=1e-9, atol=1e-12)


def test_fluid_moments_of_a_cell_solid_throughout_are_zero():
    mean, covariance = fluid_moments(np.ones((2, 3)), np.ones((2, 6)), np.array([1.0, 0.5]))
    np.testing.assert_array_equal(mean[0], 0.0)
    np.testing.assert_array_equal(covariance[0], 0.0)
    np.testing.assert_allclose(mean[1], 2.0)  # <(1 - a) u> / <1 - a> = 1 / 0.5
    np.testing.assert_allclose(covariance[1], 2.0 - 4.0)
