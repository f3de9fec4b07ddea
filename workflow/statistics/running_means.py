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
balance).

With spheres, fieldAverage also keeps ``alphaSolidMean`` (the IBM library
registers ``alphaSolid`` in the mesh's database; workflow/flowcase.py asks for
its mean when the scene has spheres), and every plane average above weighs a
cell by its mean fluid volume (1 − alphaSolidMean) V. With moving spheres the
fluid-weighted time mean of a cell is <(1 − alpha) u>_t / <1 − alpha>_t, and
OpenFOAM v1912 has no function object for the product (its fieldsExpression
family is add and subtract; Debian's build cannot compile a coded one), so the
IBM library keeps ``fluidU`` = (1 − alpha) U and ``fluidUU`` = (1 − alpha) U U
at the end of every step (its ``fluidMoments``, on whenever
``run.average_from`` meets spheres) and fieldAverage their means. From
``fluidUMean``, ``fluidUUMean`` and ``alphaSolidMean`` (:func:`fluid_moments`)
each cell's fluid-weighted mean and covariance make the plane averages above
the exact fluid-only double averages, the solid moving or not:

    <U> = sum V <(1 - a) u> / sum V <1 - a>,
    <u_i' u_j'> = sum V <(1 - a) u_i u_j> / sum V <1 - a> - <U_i><U_j>.

A case written before the library kept them falls back to UMean and
UPrime2Mean weighted by (1 − alphaSolidMean) V, exact only while the solid
stands still; :class:`RunningMeanProfiles` says which (``fluid_moments``) and
how far the solid moved: ``solid_change``, the largest |alphaSolid −
alphaSolidMean| at the written time (0 for a fixed bed). A case with solid
cells and no ``alphaSolidMean`` is refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..case_fields import CaseFields, CellGeometry, cell_geometry, lowest_point
from .profiles import AXES, FluidProfiles, axis_index, height_layers
from .wall_units import WallProfiles

if TYPE_CHECKING:
    from workflow.run_record import RunRecord

__all__ = ["RunningMeanProfiles", "fluid_moments", "profiles_of_running_means", "running_fluid_profiles",
           "running_mean_profiles"]

# symmTensor components of UPrime2Mean
_XX, _XY, _XZ, _YY, _YZ, _ZZ = range(6)
_FOLD_FROM_Y_PLUS = 5.0


@dataclass(frozen=True)
class RunningMeanProfiles:
    """The profiles in wall units, the time of the means, and (folded) the halves' difference;
    with spheres the layers' mean ``fluid_fraction`` (unfolded layers, lowest first) and
    ``solid_change`` (module docstring); None without."""

    wall: WallProfiles
    time: float | None
    halves_difference: float | None  # max |U_lower - U_upper| / their mean, y+ > 5; None unfolded
    fluid_fraction: np.ndarray | None = None
    solid_change: float | None = None
    fluid_moments: bool = False  # the means come from fluidUMean and fluidUUMean (module docstring)


def fluid_moments(fluid_u_mean: np.ndarray, fluid_uu_mean: np.ndarray,
                  solid_fraction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each cell's fluid-weighted time mean (n, 3) and covariance about it (n, 6, symmTensor
    order) from <(1 − a) u> (fluidUMean), <(1 − a) u u> (fluidUUMean) and <a> (alphaSolidMean);
    0 in a cell that was solid throughout (its weight is 0 too)."""
    fluid = np.clip(1.0 - np.asarray(solid_fraction, dtype=float), 0.0, 1.0)
    wet = fluid > 0
    inverse = np.divide(1.0, fluid, out=np.zeros_like(fluid), where=wet)[:, None]
    mean = np.asarray(fluid_u_mean, dtype=float) * inverse
    second = np.asarray(fluid_uu_mean, dtype=float) * inverse
    pairs = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))  # _XX .. _ZZ
    covariance = np.stack([second[:, k] - mean[:, i] * mean[:, j] for k, (i, j) in enumerate(pairs)], axis=1)
    return mean, covariance


def profiles_of_running_means(geometry: CellGeometry, mean: np.ndarray, prime2: np.ndarray, u_tau: float,
                              nu: float, fold: bool, wall: float = 0.0,
                              solid_fraction: np.ndarray | None = None) -> tuple[WallProfiles, float | None]:
    """Wall-unit profiles along z (streamwise x, spanwise y) from UMean (n, 3) and UPrime2Mean (n, 6);
    ``wall`` is the lower wall's z; ``solid_fraction`` (n,), alphaSolidMean, weighs each cell by
    (1 − alphaSolidMean) V (None: all fluid)."""
    z = geometry.centres[:, 2]
    layer, heights = height_layers(z)
    cell_weight = _fluid_volume(geometry, solid_fraction)
    weight = np.bincount(layer, weights=cell_weight)

    def plane(values: np.ndarray) -> np.ndarray:
        return np.bincount(layer, weights=values * cell_weight) / weight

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


def _fluid_volume(geometry: CellGeometry, solid_fraction: np.ndarray | None) -> np.ndarray:
    if solid_fraction is None:
        return np.asarray(geometry.volumes, dtype=float)
    return np.clip(1.0 - np.asarray(solid_fraction, dtype=float), 0.0, 1.0) * geometry.volumes


def _last_means(fields: CaseFields) -> tuple[str, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None,
                                              bool] | None:
    """The last written time holding ``UMean`` and ``UPrime2Mean``: (its name, each cell's mean and covariance,
    the fluid-weighted ones of :func:`fluid_moments` where the library's fluidUMean and fluidUUMean are
    there, ``alphaSolid``, ``alphaSolidMean``, whether the moments were used); None where no time holds them."""
    for name in reversed(list(fields.times)):
        mean = fields.read(name, "UMean", 3)
        prime2 = fields.read(name, "UPrime2Mean", 6)
        if mean is not None and prime2 is not None:
            break
    else:
        return None
    alpha = fields.read(name, "alphaSolid", 1)
    alpha_mean = fields.read(name, "alphaSolidMean", 1)
    fluid_u = fields.read(name, "fluidUMean", 3) if alpha_mean is not None else None
    fluid_uu = fields.read(name, "fluidUUMean", 6) if fluid_u is not None else None
    if fluid_uu is not None:
        mean, prime2 = fluid_moments(fluid_u, fluid_uu, alpha_mean)
    return name, mean, prime2, alpha, alpha_mean, fluid_uu is not None


def running_mean_profiles(case_dir: Path, work_dir: Path, u_tau: float, nu: float, fold: bool) -> RunningMeanProfiles:
    """The profiles of the last written time holding ``UMean`` and ``UPrime2Mean`` of ``case_dir``."""
    geometry = cell_geometry(case_dir, work_dir, work_dir)
    fields = CaseFields(case_dir, geometry.cells)
    found = _last_means(fields)
    if found is None:
        raise FileNotFoundError(f"{case_dir}: no written time holds UMean and UPrime2Mean (run.average_from)")
    name, mean, prime2, alpha, alpha_mean, moments = found
    if alpha_mean is None and alpha is not None and np.any(alpha > 0):
        raise ValueError(f"{case_dir}: solid cells at {name} and no alphaSolidMean beside UMean "
                         f"(run.average_from with spheres writes it)")
    wall, halves = profiles_of_running_means(geometry, mean, prime2, u_tau, nu, fold,
                                             wall=lowest_point(case_dir, "z"), solid_fraction=alpha_mean)
    fluid, change = None, None
    if alpha_mean is not None:
        layer, _ = height_layers(geometry.centres[:, 2])
        fluid = (np.bincount(layer, weights=_fluid_volume(geometry, alpha_mean))
                 / np.bincount(layer, weights=geometry.volumes))
        change = float(np.max(np.abs(alpha - alpha_mean))) if alpha is not None else None
    return RunningMeanProfiles(wall=wall, time=fields.times[name], halves_difference=halves,
                               fluid_fraction=fluid, solid_change=change, fluid_moments=moments)


def _symmetric(values: np.ndarray) -> np.ndarray:
    """(n, 6) symmTensor components (xx, xy, xz, yy, yz, zz) as (n, 3, 3)."""
    full = np.empty((values.shape[0], 3, 3))
    for k, (i, j) in enumerate(((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
        full[:, i, j] = full[:, j, i] = values[:, k]
    return full


def running_fluid_profiles(record: RunRecord, axis: str = "z", streamwise: str = "x") -> FluidProfiles:
    """The run's fluid profiles from OpenFOAM's running means at the last written time holding them
    (``entrain stats --means running``): the same double averages as the snapshots' (module doc), over
    every step from ``run.average_from`` on. Per layer, fluid-weighted by (1 − alphaSolidMean) V: the
    mean velocity, the covariance about it (the plane mean of each cell's covariance about its time mean,
    the turbulent part, plus the plane covariance of the cells' time means, the dispersive part), and
    nu d<U>/dy. FileNotFoundError (one line) where no written time holds the means."""
    normal = axis_index(axis, "--axis")
    if axis_index(streamwise, "streamwise") == normal:
        raise ValueError(f"--axis: got {axis!r}; accepted: an axis other than the streamwise {streamwise!r}")
    geometry = record.cell_geometry()
    fields = record.fields()
    found = _last_means(fields)
    if found is None:
        raise FileNotFoundError(f"--means: got 'running'; accepted: a run whose written times hold UMean and "
                                f"UPrime2Mean (run.average_from); {record.case_dir} has none")
    name, mean, prime2, alpha, alpha_mean, _ = found
    if alpha_mean is None and alpha is not None and np.any(alpha > 0):
        raise ValueError(f"--means: got 'running'; accepted: running means with alphaSolidMean beside UMean "
                         f"(solid cells at {name} of {record.case_dir} and none)")
    layer, height = height_layers(geometry.centres[:, normal])
    layers = height.size
    weight = _fluid_volume(geometry, alpha_mean)
    layer_weight = np.bincount(layer, weights=weight, minlength=layers)

    def plane(values: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.bincount(layer, weights=weight * values, minlength=layers) / layer_weight

    layer_mean = np.stack([plane(mean[:, i]) for i in range(3)], axis=1)
    spatial = mean - layer_mean[layer]  # each cell's time mean about its layer's
    turbulent, dispersive = _symmetric(prime2), np.zeros((layers, 3, 3))
    covariance = np.zeros((layers, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            dispersive[:, i, j] = dispersive[:, j, i] = plane(spatial[:, i] * spatial[:, j])
            covariance[:, i, j] = covariance[:, j, i] = plane(turbulent[:, i, j]) + dispersive[:, i, j]
    stream = layer_mean[:, AXES.index(streamwise)]
    gradient = (np.gradient(stream, height, edge_order=2) if layers >= 3 else
                np.gradient(stream, height) if layers == 2 else np.full(layers, np.nan))
    nu = record.viscosity
    layer_volume = np.bincount(layer, weights=geometry.volumes, minlength=layers)
    bulk = float(np.nansum(layer_weight * stream) / layer_weight.sum()) if layer_weight.sum() > 0 else float("nan")
    start = record.scene.run.average_from
    return FluidProfiles(
        axis=axis, streamwise=streamwise, wall=float(record.lowest_point(axis)), nu=float(nu),
        times=(float(fields.times[name]),), height=height, cells_per_layer=np.bincount(layer, minlength=layers),
        fluid_fraction=layer_weight / layer_volume, mean_velocity=layer_mean, covariance=covariance,
        viscous_shear_stress=nu * gradient, bulk_velocity=bulk, dispersive_covariance=dispersive,
        means="running", averaging_start=float(start) if start is not None else None,
    )
