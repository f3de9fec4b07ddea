"""The friction velocity of a profile, and the profile in wall units.

Two estimates of u_tau (per unit density, tau_w = u_tau²):

- ``wall_shear``: nu dU/dy at the wall as the finite-volume solver has it,
  nu U_1 / y_1 (the first layer's mean over its centre's distance: the
  no-slip patch's snGrad, which OpenFOAM's wallShearStress and the drive's
  wall monitors report). For a solver's discrete solution it is the wall
  flux the momentum balance holds: the laminar channel's gives u_tau =
  sqrt(G h) exactly, where the parabola through the wall and the first two
  layers would be 1.65 % high on 20 layers (``tests/test_statistics_channel.py``);
  in a resolved turbulent flow the first layer lies in the viscous sublayer
  (U+ = y+ to 1e-4 at y+ 0.05, Moser, Kim & Mansour);
- ``total_stress``: the total shear stress nu dU/dy − <u'v'> fitted by a
  straight line in y (least squares, every layer but the first and the last,
  whose one-sided differences are less accurate) and extrapolated to the wall;
  in a pressure-driven channel at equilibrium it is exactly linear,
  u_tau² (1 − y/δ) (e.g. Pope 2000, eq. 7.14).

:func:`in_wall_units` scales a profile by the u_tau given (or the
``wall_shear`` estimate): y+ = y u_tau / nu, U+ = U / u_tau,
u_i'+ = u_i' / u_tau, <u'v'>+ = <u'v'> / u_tau².
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .profiles import AXES, FluidProfiles

__all__ = ["FrictionVelocity", "WallProfiles", "friction_velocity", "in_wall_units"]


@dataclass(frozen=True)
class FrictionVelocity:
    """u_tau estimates, m/s (NaN where the profile cannot give one)."""

    wall_shear: float
    total_stress: float


def _root(tau: float) -> float:
    return math.sqrt(tau) if math.isfinite(tau) and tau >= 0 else float("nan")


def friction_velocity(profiles: FluidProfiles) -> FrictionVelocity:
    y, u = profiles.wall_distance, profiles.streamwise_velocity
    wall_shear = float("nan")
    if y.size >= 1 and y[0] > 0:
        wall_shear = _root(profiles.nu * u[0] / y[0])
    total = float("nan")
    inner = slice(1, -1) if y.size >= 4 else slice(None)
    ys, taus = y[inner], profiles.total_shear_stress[inner]
    finite = np.isfinite(taus)
    if finite.sum() >= 2:
        slope, intercept = np.polyfit(ys[finite], taus[finite], 1)
        total = _root(float(intercept))
    return FrictionVelocity(wall_shear=wall_shear, total_stress=total)


@dataclass(frozen=True)
class WallProfiles:
    """A profile in wall units: ``y_plus``, ``u_plus`` (streamwise mean), ``rms_plus`` (layers, 3 in
    streamwise, wall-normal, spanwise order), ``uv_plus`` (the Reynolds shear stress), ``bulk_plus``."""

    u_tau: float
    y_plus: np.ndarray
    u_plus: np.ndarray
    rms_plus: np.ndarray
    uv_plus: np.ndarray
    total_stress_plus: np.ndarray
    bulk_plus: float


def component_order(profiles: FluidProfiles) -> list[int]:
    """The indices of the streamwise, wall-normal and spanwise components."""
    stream, normal = AXES.index(profiles.streamwise), AXES.index(profiles.axis)
    return [stream, normal, 3 - stream - normal]


def in_wall_units(profiles: FluidProfiles, u_tau: float | None = None) -> WallProfiles:
    """``profiles`` scaled by ``u_tau`` (default: the ``wall_shear`` estimate)."""
    if u_tau is None:
        u_tau = friction_velocity(profiles).wall_shear
    if not (math.isfinite(u_tau) and u_tau > 0):
        raise ValueError(f"u_tau: got {u_tau}; accepted: a friction velocity > 0 (give one when the profile has no wall shear)")
    order = component_order(profiles)
    return WallProfiles(
        u_tau=float(u_tau),
        y_plus=profiles.wall_distance * u_tau / profiles.nu,
        u_plus=profiles.streamwise_velocity / u_tau,
        rms_plus=profiles.rms_velocity[:, order] / u_tau,
        uv_plus=profiles.reynolds_shear_stress / u_tau**2,
        total_stress_plus=profiles.total_shear_stress / u_tau**2,
        bulk_plus=profiles.bulk_velocity / u_tau,
    )
