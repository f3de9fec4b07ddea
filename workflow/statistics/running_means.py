"""Profiles from OpenFOAM's running means (``run.average_from``: ``UMean``, ``UPrime2Mean``).

fieldAverage keeps, at every cell, the time mean of U and the variance about
it over its window, every step: far more samples than written snapshots
give. Averaged over the periodic plane per layer of cells (volume-weighted,
:func:`~.profiles.height_layers`), the Reynolds stress of a layer is the
plane mean of ``UPrime2Mean`` plus the plane variance of ``UMean`` (the part
of the fluctuation that a finite window leaves in the mean field):

    <u_i' u_j'> = <R_ij> + <U_i U_j> - <U_i><U_j>,   <.> the plane average.

``fold=True`` (a closed channel, walls at both ends of the wall-normal axis)
averages the upper half onto the lower, the wall-normal mean and the shear
stress mirrored in sign; the two halves' largest U difference (y+ > 5) says
how converged the window is. Wall units use the u_tau given (for a
statistically steady pressure-driven channel, sqrt(G d) by the force
balance). These are fluid-only averages only without solid cells: the running
means carry no solid fraction (issue 13 adds ``alphaSolidMean``), so
:func:`running_mean_profiles` refuses a case with spheres.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .foam_fields import CaseFields, CellGeometry, cell_geometry, lowest_point
from .profiles import height_layers
from .wall_units import WallProfiles

__all__ = ["RunningMeanProfiles", "profiles_of_running_means", "running_mean_profiles"]

# symmTensor components of UPrime2Mean
_XX, _XY, _XZ, _YY, _YZ, _ZZ = range(6)
_FOLD_FROM_Y_PLUS = 5.0


@dataclass(frozen=True)
class RunningMeanProfiles:
    """The profiles in wall units, the time of the means, and (folded) the halves' difference."""

    wall: WallProfiles
    time: float | None
    halves_difference: float | None  # max |U_lower - U_upper| / their mean, y+ > 5; None unfolded


def profiles_of_running_means(geometry: CellGeometry, mean: np.ndarray, prime2: np.ndarray, u_tau: float,
                              nu: float, fold: bool, wall: float = 0.0) -> tuple[WallProfiles, float | None]:
    """Wall-unit profiles along z (streamwise x, spanwise y) from UMean (n, 3) and UPrime2Mean (n, 6);
    ``wall`` is the lower wall's z."""
    z = geometry.centres[:, 2]
    layer, heights = height_layers(z)
    weight = np.bincount(layer, weights=geometry.volumes)

    def plane(values: np.ndarray) -> np.ndarray:
        return np.bincount(layer, weights=values * geometry.volumes) / weight

    u = [plane(mean[:, c]) for c in range(3)]
    stress = {
        "uu": plane(prime2[:, _XX]) + plane(mean[:, 0] ** 2) - u[0] ** 2,
        "vv": plane(prime2[:, _YY]) + plane(mean[:, 1] ** 2) - u[1] ** 2,
        "ww": plane(prime2[:, _ZZ]) + plane(mean[:, 2] ** 2) - u[2] ** 2,
        "uw": plane(prime2[:, _XZ]) + plane(mean[:, 0] * mean[:, 2]) - u[0] * u[2],
    }
    bulk = float(np.sum(u[0] * weight) / weight.sum())
    y = heights - wall
    halves = None
    if fold:
        n = len(heights)
        half = n // 2
        lower, upper = slice(0, half), slice(n - 1, n - 1 - half, -1)
        judged = y[lower] * u_tau / nu > _FOLD_FROM_Y_PLUS
        mean_u = 0.5 * (u[0][lower] + u[0][upper])
        halves = float(np.max(np.abs(u[0][lower] - u[0][upper])[judged] / mean_u[judged])) if judged.any() else None
        y = y[lower]
        u = [0.5 * (c[lower] + c[upper]) for c in u]
        stress = {k: 0.5 * (v[lower] + (-1 if k == "uw" else 1) * v[upper]) for k, v in stress.items()}
    rms = np.sqrt(np.clip(np.stack([stress["uu"], stress["ww"], stress["vv"]], axis=1), 0, None)) / u_tau
    profiles = WallProfiles(
        u_tau=float(u_tau), y_plus=y * u_tau / nu, u_plus=u[0] / u_tau, rms_plus=rms,
        uv_plus=stress["uw"] / u_tau**2,
        total_stress_plus=(np.gradient(u[0], y) * nu - stress["uw"]) / u_tau**2,
        bulk_plus=bulk / u_tau,
    )
    return profiles, halves


def running_mean_profiles(case_dir: Path, work_dir: Path, u_tau: float, nu: float, fold: bool) -> RunningMeanProfiles:
    """The profiles of the last written time holding ``UMean`` and ``UPrime2Mean`` of ``case_dir``."""
    geometry = cell_geometry(case_dir, work_dir, work_dir)
    fields = CaseFields(case_dir, geometry.cells)
    for name in reversed(list(fields.times)):
        mean = fields.read(name, "UMean", 3)
        prime2 = fields.read(name, "UPrime2Mean", 6)
        if mean is not None and prime2 is not None:
            break
    else:
        raise FileNotFoundError(f"{case_dir}: no written time holds UMean and UPrime2Mean (run.average_from)")
    alpha = fields.read(name, "alphaSolid", 1)
    if alpha is not None and np.any(alpha > 0):
        raise ValueError(f"{case_dir}: solid cells; the running means carry no solid fraction (issue 13)")
    wall, halves = profiles_of_running_means(geometry, mean, prime2, u_tau, nu, fold,
                                             wall=lowest_point(case_dir, "z"))
    return RunningMeanProfiles(wall=wall, time=fields.times[name], halves_difference=halves)
