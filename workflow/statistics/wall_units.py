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

Over a rough bed the wall is the effective bed level y_b (:mod:`.bed`), and two
more estimates are reported there (Ji et al. 2013 report u_tau at y_b):

- :func:`drive_friction_velocity`: the drive's, sqrt(G (top − level)), G the
  applied kinematic gradient (``summary.json`` ``drive.gradient_applied``),
  top the lid (open channel) or the centre plane (closed channel): the force
  per unit area that the body force puts into the column above the level,
  carried across it by the total stress at equilibrium. The drive acts in
  every cell, the spheres' too, so the part on the sphere caps above the level
  reaches the bed through their drag rather than the fluid stress: over a bed
  this estimate is an upper bound of the fluid's;
- :func:`stress_friction_velocity`: the total stress fitted by a least-squares
  line over a stated range of heights above the bed and extrapolated to the
  level (sqrt of the line's value there), with the fit's range and points.

:func:`in_wall_units` scales a profile by the u_tau given (or the
``wall_shear`` estimate): y+ = y u_tau / nu, U+ = U / u_tau,
u_i'+ = u_i' / u_tau, <u'v'>+ = <u'v'> / u_tau².
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .profiles import AXES, FluidProfiles

__all__ = ["FrictionVelocity", "StressFrictionVelocity", "WallProfiles", "drive_friction_velocity",
           "friction_velocity", "in_wall_units", "stress_friction_velocity"]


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


def drive_friction_velocity(drive: Mapping | None, top: float, level: float) -> float:
    """sqrt(G (top − level)) from ``summary.json``'s ``drive`` (its ``gradient_applied``, m/s²), m/s.

    NaN when the run had no drive or recorded no gradient; ``top`` above
    ``level`` (m) or ValueError in one line.
    """
    if not top > level:
        raise ValueError(f"top: got {top!r}; accepted: a height above the level {level!r} (m)")
    gradient = (drive or {}).get("gradient_applied")
    if gradient is None or not math.isfinite(float(gradient)):
        return float("nan")
    return _root(float(gradient) * (top - level))


@dataclass(frozen=True)
class StressFrictionVelocity:
    """u_tau from the total-stress line: ``u_tau`` (m/s), the line's ``slope`` (m/s²) and its
    value at the level, ``stress_at_level`` (m²/s²), the ``fit_range`` (m) and ``points`` fitted."""

    u_tau: float
    stress_at_level: float
    slope: float
    fit_range: tuple[float, float]
    points: int


def stress_friction_velocity(height: np.ndarray, total_stress: np.ndarray, level: float,
                             fit_range: tuple[float, float]) -> StressFrictionVelocity:
    """The total stress (m²/s², per layer at ``height``, m) fitted by a straight line over the
    layers inside ``fit_range`` (m, inclusive) and extrapolated to ``level`` (m).

    Fewer than two finite points inside the range: ValueError in one line.
    """
    height, total_stress = np.asarray(height, dtype=float), np.asarray(total_stress, dtype=float)
    low, high = (float(v) for v in fit_range)
    inside = (height >= low) & (height <= high) & np.isfinite(total_stress)
    if not low < high or inside.sum() < 2:
        raise ValueError(f"fit_range: got {fit_range!r}; accepted: low < high (m) holding at least two layers")
    slope, intercept = np.polyfit(height[inside], total_stress[inside], 1)
    at_level = float(intercept + slope * level)
    return StressFrictionVelocity(u_tau=_root(at_level), stress_at_level=at_level, slope=float(slope),
                                  fit_range=(low, high), points=int(inside.sum()))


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
