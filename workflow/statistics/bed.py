"""The bed's effective level y_b and equivalent roughness k_s from the rough-wall log law.

Ji et al. (2013, Phys. Fluids 25, 056601; their y is up, ours z) fit the
double-averaged streamwise velocity above a rough bed by the fully rough log
law with two free parameters, the zero-plane displacement (the effective bed
level) y_b and the equivalent sand roughness k_s:

    U(z) / u_tau = (1/kappa) ln((z − y_b) / k_s) + B,   kappa = 0.41, B = 8.5

(REFERENCE.md §7; kappa and B are options, for a transitionally rough bed).
:func:`fit_log_law` is that fit, nonlinear least squares in (y_b, k_s) by
``scipy.optimize.curve_fit`` (trust-region reflective, y_b bounded below the
lowest height fitted and k_s above zero) over the layers inside a stated
range of heights; the standard uncertainties are the square roots of the
diagonal of the fit's covariance, scaled by the residual variance
(``absolute_sigma=False``: the profile's points carry no error bars of their
own). The residual is the rms of U/u_tau − log law over the points fitted.

:func:`log_law_bulk_velocity` is the mean of the log law over the fluid depth
h = top − y_b (the study's flow region y_b .. d), for checking a fit against
the study's U_b (Table I: 8.578 u_tau with y_b = 0.84 k, k_s = 0.807 k):

    U_b / u_tau = (1/h) ∫_{y_b}^{top} max(0, U/u_tau) dz

integrated analytically. Below z0 = k_s exp(−kappa B) above y_b the log law
is negative; ``clip=True`` (the default) counts it as zero there (no reverse
flow: the flow region then starts at y_b + z0), ``clip=False`` integrates the
log law as it is. The two differ by z0 / (kappa h) (0.024 for the study's
numbers: U_b = 8.837 clipped, 8.812 not).

:func:`fit_bed` joins the fit and u_tau, which need each other: the log law
is scaled by u_tau, and u_tau (the study's) is the total stress at y_b. It
starts from the total-stress line extrapolated to the bottom of the fit range
(:func:`~.wall_units.stress_friction_velocity`), fits y_b, extrapolates the
line to that y_b, and repeats until y_b moves by less than 1e-9 of the fit
range (a few rounds: the stress line is shallow, so y_b's effect on u_tau is
weak). ``u_tau_from="drive"`` uses the drive's sqrt(G (top − y_b)) instead,
"given" a number; both other estimates are reported either way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .wall_units import StressFrictionVelocity, drive_friction_velocity, stress_friction_velocity

__all__ = ["BedFit", "BedStatistics", "KAPPA", "ROUGH_ADDITIVE", "fit_bed", "fit_log_law", "log_law",
           "log_law_bulk_velocity"]

KAPPA = 0.41
"""von Kármán's constant of the study's fit (Ji et al. 2013)."""
ROUGH_ADDITIVE = 8.5
"""The fully rough log law's additive constant B (Ji et al. 2013; Nikuradse's sand roughness)."""


@dataclass(frozen=True)
class BedFit:
    """The fitted bed: ``y_b`` and ``k_s`` (m, y_b along the wall-normal axis as the heights given),
    their standard uncertainties ``y_b_error``, ``k_s_error`` (m), the ``fit_range`` (m) and the
    ``points`` inside it, the ``residual`` (rms of U/u_tau − log law), ``kappa``, ``additive`` (B)
    and the ``u_tau`` (m/s) the velocities were scaled by."""

    y_b: float
    k_s: float
    y_b_error: float
    k_s_error: float
    fit_range: tuple[float, float]
    points: int
    residual: float
    kappa: float
    additive: float
    u_tau: float

    def velocity_plus(self, height: np.ndarray) -> np.ndarray:
        """The fitted log law's U/u_tau at ``height`` (NaN at and below y_b)."""
        return log_law(height, self.y_b, self.k_s, self.kappa, self.additive)


def log_law(height: np.ndarray, y_b: float, k_s: float, kappa: float = KAPPA,
            additive: float = ROUGH_ADDITIVE) -> np.ndarray:
    """U/u_tau = (1/kappa) ln((height − y_b)/k_s) + B, NaN at and below y_b."""
    distance = np.asarray(height, dtype=float) - y_b
    with np.errstate(invalid="ignore", divide="ignore"):
        value = np.log(distance / k_s) / kappa + additive
    return np.where(distance > 0, value, np.nan)


def _checked_constants(kappa: float, additive: float) -> None:
    if not (math.isfinite(kappa) and kappa > 0):
        raise ValueError(f"kappa: got {kappa!r}; accepted: a number > 0 (the study: 0.41)")
    if not math.isfinite(additive):
        raise ValueError(f"additive: got {additive!r}; accepted: a finite number (the study: 8.5)")


def fit_log_law(height: np.ndarray, velocity: np.ndarray, u_tau: float, fit_range: tuple[float, float],
                kappa: float = KAPPA, additive: float = ROUGH_ADDITIVE) -> BedFit:
    """Fit y_b and k_s to the mean streamwise ``velocity`` (m/s) at ``height`` (m) over ``fit_range``.

    ``u_tau`` (m/s) scales the velocity; ``fit_range`` (low, high), m,
    inclusive, must hold at least three finite points. Bad arguments: ValueError
    in one line. The fit starts from y_b at the lowest height of the profile
    below the range (or a range's width below it) and the k_s that makes the
    log law's mean match the points' for that y_b.
    """
    from scipy.optimize import curve_fit  # deferred: scipy.optimize, only for the bed's fit

    _checked_constants(kappa, additive)
    if not (math.isfinite(u_tau) and u_tau > 0):
        raise ValueError(f"u_tau: got {u_tau!r}; accepted: a friction velocity > 0 (m/s)")
    height, velocity = np.asarray(height, dtype=float), np.asarray(velocity, dtype=float)
    low, high = (float(v) for v in fit_range)
    inside = (height >= low) & (height <= high) & np.isfinite(velocity)
    if not low < high or inside.sum() < 3:
        raise ValueError(f"fit_range: got {fit_range!r}; accepted: low < high (m) holding at least three "
                         f"layers of the profile")
    z, u_plus = height[inside], velocity[inside] / u_tau
    lowest = float(z.min())
    below = height[height < lowest]
    y_b0 = float(below.min()) if below.size else lowest - (high - low)
    k_s0 = float(np.exp(np.mean(np.log(z - y_b0) - kappa * (u_plus - additive))))

    def model(z_, y_b, k_s):
        return np.log((z_ - y_b) / k_s) / kappa + additive

    span = high - low
    parameters, covariance = curve_fit(
        model, z, u_plus, p0=(y_b0, k_s0),
        bounds=((-np.inf, 1e-12 * span), (lowest - 1e-9 * span, np.inf)),
        method="trf", x_scale=(span, span), absolute_sigma=False,
    )
    y_b, k_s = (float(v) for v in parameters)
    errors = np.sqrt(np.clip(np.diag(covariance), 0.0, None)) if np.all(np.isfinite(covariance)) else (
        np.full(2, np.nan))
    residual = float(np.sqrt(np.mean((u_plus - model(z, y_b, k_s)) ** 2)))
    return BedFit(y_b=y_b, k_s=k_s, y_b_error=float(errors[0]), k_s_error=float(errors[1]),
                  fit_range=(low, high), points=int(z.size), residual=residual, kappa=float(kappa),
                  additive=float(additive), u_tau=float(u_tau))


def log_law_bulk_velocity(y_b: float, k_s: float, top: float, kappa: float = KAPPA,
                          additive: float = ROUGH_ADDITIVE, clip: bool = True) -> float:
    """U_b / u_tau: the log law's mean over the fluid depth h = top − y_b (module docstring).

    With η = z − y_b and z0 = k_s exp(−kappa B), ∫_0^h U/u_tau dη = (h/kappa)(ln(h/k_s) − 1) + B h,
    and clipping adds back the negative part below z0, z0/kappa (for h > z0).
    """
    _checked_constants(kappa, additive)
    depth = top - y_b
    if not (depth > 0 and k_s > 0):
        raise ValueError(f"top: got {top!r}; accepted: above y_b {y_b!r}, with k_s > 0 (got {k_s!r})")
    z0 = k_s * math.exp(-kappa * additive)
    if clip and depth <= z0:
        return 0.0
    mean = (math.log(depth / k_s) - 1.0) / kappa + additive
    return mean + (z0 / (kappa * depth) if clip else 0.0)


@dataclass(frozen=True)
class BedStatistics:
    """The bed fit with the u_tau it used (``u_tau_from``: total_stress, drive or given) and the two
    estimates at the fitted y_b: ``u_tau_stress`` (the total-stress line) and ``u_tau_drive``
    (sqrt(G (top − y_b)), NaN without a drive), m/s; ``rounds`` of the fit."""

    fit: BedFit
    u_tau_from: str
    u_tau_stress: StressFrictionVelocity
    u_tau_drive: float
    rounds: int


_ROUNDS = 50
_U_TAU_SOURCES = ("total_stress", "drive", "given")


def fit_bed(height: np.ndarray, velocity: np.ndarray, total_stress: np.ndarray, top: float,
            fit_range: tuple[float, float], stress_range: tuple[float, float], drive: dict | None = None,
            u_tau_from: str = "total_stress", u_tau: float | None = None, kappa: float = KAPPA,
            additive: float = ROUGH_ADDITIVE) -> BedStatistics:
    """y_b, k_s and u_tau of a double-averaged profile (module docstring).

    ``height`` (m), the mean streamwise ``velocity`` (m/s) and ``total_stress``
    (m²/s²) per layer; ``top`` the lid or centre plane (m); ``fit_range`` the
    log-law fit's heights, ``stress_range`` the stress line's (m); ``drive``
    ``summary.json``'s ``drive``; ``u_tau`` with ``u_tau_from="given"``.
    """
    if u_tau_from not in _U_TAU_SOURCES:
        raise ValueError(f"u_tau_from: got {u_tau_from!r}; accepted: {', '.join(_U_TAU_SOURCES)}")
    if u_tau_from == "given" and not (u_tau is not None and math.isfinite(u_tau) and u_tau > 0):
        raise ValueError(f"u_tau: got {u_tau!r}; accepted: a friction velocity > 0 (m/s) with u_tau_from given")
    level = float(fit_range[0])
    for rounds in range(1, _ROUNDS + 1):
        stress = stress_friction_velocity(height, total_stress, level, stress_range)
        from_drive = drive_friction_velocity(drive, top, level) if drive is not None else float("nan")
        used = {"total_stress": stress.u_tau, "drive": from_drive, "given": u_tau}[u_tau_from]
        if not (used is not None and math.isfinite(used) and used > 0):
            raise ValueError(f"u_tau_from: got {u_tau_from!r}; accepted: a source that gives a u_tau > 0 here "
                             f"(total stress {stress.u_tau:.4g}, drive {from_drive:.4g} m/s)")
        fit = fit_log_law(height, velocity, used, fit_range, kappa, additive)
        moved = abs(fit.y_b - level)
        level = fit.y_b
        if moved <= 1e-9 * (fit_range[1] - fit_range[0]) or u_tau_from == "given":
            break
    stress = stress_friction_velocity(height, total_stress, fit.y_b, stress_range)
    from_drive = drive_friction_velocity(drive, top, fit.y_b) if drive is not None else float("nan")
    return BedStatistics(fit=fit, u_tau_from=u_tau_from, u_tau_stress=stress, u_tau_drive=from_drive,
                         rounds=rounds)
