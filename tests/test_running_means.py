"""Profiles of OpenFOAM's running means (workflow/statistics/running_means.py), on synthetic fields."""

from __future__ import annotations

import numpy as np
import pytest

from workflow.statistics import CellGeometry, profiles_of_running_means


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
