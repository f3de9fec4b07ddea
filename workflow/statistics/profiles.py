"""Fluid profiles averaged over the homogeneous plane and over time, counting only the fluid.

Cells are grouped in layers by their wall-normal centre coordinate
(:func:`height_layers`: exact for a structured mesh, whose layers are planes).
Every average is over the cells of a layer and the snapshots of the window,
each cell weighted by its fluid volume w = (1 − alphaSolid) V:

- mean velocity  U_i(y) = Σ w u_i / Σ w
- covariance     <u_i' u_j'>(y) = Σ w (u_i − U_i)(u_j − U_j) / Σ w,
  the fluctuation taken about the plane-and-time mean of its layer;
  rms u_i' = sqrt(<u_i' u_i'>), the Reynolds shear stress <u_s' u_n'>
  (s streamwise, n wall-normal)
- viscous shear stress  nu dU_s/dy (second-order differences across layers)
- total shear stress    nu dU_s/dy − <u_s' u_n'>, per unit density
- fluid fraction        Σ (1 − alphaSolid) V / Σ V (time mean)

Double averaging (Nikora et al. 2007's decomposition, applied with the fluid
weights): each cell's time mean first, ū_c = Σ_t w u / Σ_t w, then the plane
average of the layer, <ū> = Σ_c W_c ū_c / Σ_c W_c with W_c = Σ_t w (the cell's
fluid weight summed over the snapshots) — the same number as the plane-and-time
mean U above. The covariance about this double average splits exactly into a
turbulent (temporal) and a form-induced (dispersive) part,

    <u_i' u_j'>_total = <(u_i − ū_i)(u_j − ū_j)> + <ũ_i ũ_j>,   ũ = ū_c − <ū>,

since Σ_t w (u − ū_c) = 0 in every cell. ``covariance`` is the total,
``dispersive_covariance`` the second term, ``turbulent_covariance`` their
difference. Over a homogeneous plane (a smooth channel) the dispersive part
is zero in the limit of a long window; from N independent snapshots it holds
the time means' sampling noise, about 1/N of the turbulent covariance, which
is why ``reynolds_shear_stress`` stays the total about the double average
(the plane's Reynolds stress, converged with every snapshot's cells) and
``turbulent_shear_stress`` and ``dispersive_shear_stress`` split it over a
bed, where the mean flow varies in the plane. The total shear stress is the
same either way: nu d<ū>/dy − <u'v'> − <ũṽ>.

The sums are accumulated snapshot by snapshot (:class:`ProfileAccumulator`),
about the first snapshot's layer means as a shift, so that the one-pass
variance does not lose the fluctuations to round-off beside a large mean
(Chan, Golub & LeVeque 1983: the shifted sums' error scales with the distance
of the shift from the mean, not with the mean).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..case_fields import CellGeometry

__all__ = ["AXES", "FluidProfiles", "ProfileAccumulator", "height_layers", "plane_time_average"]

AXES = "xyz"
_LAYER_TOLERANCE = 1e-9
"""Centres closer than this fraction of the mesh's extent are in one layer."""


def axis_index(name: str, key: str = "axis") -> int:
    if name not in AXES:
        raise ValueError(f"{key}: got {name!r}; accepted: x, y or z")
    return AXES.index(name)


def fluid_weighted(
    velocity: np.ndarray, solid_fraction: np.ndarray | None, volumes: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One snapshot's cell velocities (n, 3), checked, and their fluid weights (1 − α) V
    (α clipped to [0, 1]; no solid fraction: the cell volumes)."""
    velocity = np.asarray(velocity, dtype=float)
    if velocity.shape != (volumes.size, 3):
        raise ValueError(f"velocity: got shape {velocity.shape}; expected ({volumes.size}, 3)")
    fluid = np.ones(volumes.size) if solid_fraction is None else np.clip(1.0 - solid_fraction, 0.0, 1.0)
    return velocity, fluid * volumes


def height_layers(heights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each cell's layer (0 at the lowest) and each layer's height (the mean of its centres).

    Centres within 1e-9 of the extent of one another are one layer: a
    structured mesh's layers are planes to round-off (1e-16 relative), and
    two layers are a cell apart.
    """
    heights = np.asarray(heights, dtype=float)
    order = np.argsort(heights, kind="stable")
    ordered = heights[order]
    extent = float(ordered[-1] - ordered[0]) if ordered.size else 0.0
    starts = np.flatnonzero(np.diff(ordered) > _LAYER_TOLERANCE * max(extent, np.finfo(float).tiny)) + 1
    layer_of_sorted = np.zeros(ordered.size, dtype=np.int64)
    layer_of_sorted[starts] = 1
    layer_of_sorted = np.cumsum(layer_of_sorted)
    layer = np.empty_like(layer_of_sorted)
    layer[order] = layer_of_sorted
    count = int(layer_of_sorted[-1]) + 1 if ordered.size else 0
    layer_heights = np.bincount(layer, weights=heights, minlength=count) / np.bincount(layer, minlength=count)
    return layer, layer_heights


@dataclass(frozen=True)
class FluidProfiles:
    """Plane- and time-averaged fluid profiles, one row per layer (SI units, per unit density).

    ``height`` is the layers' wall-normal coordinate and ``wall`` the wall's,
    both m; ``phase`` the run's phase the window lies in, if one was asked
    for; ``mean_velocity`` and ``rms_velocity`` are (layers, 3) in x, y, z,
    m/s; ``covariance`` (layers, 3, 3), m²/s²; stresses m²/s².
    """

    axis: str
    streamwise: str
    wall: float
    nu: float
    times: tuple[float, ...]
    height: np.ndarray
    cells_per_layer: np.ndarray
    fluid_fraction: np.ndarray
    mean_velocity: np.ndarray
    covariance: np.ndarray
    viscous_shear_stress: np.ndarray
    bulk_velocity: float
    phase: str | None = None
    dispersive_covariance: np.ndarray | None = None
    means: str = "snapshots"  # or "running": OpenFOAM's running means over [averaging_start, times[-1]]
    averaging_start: float | None = None  # s, the running means' start (run.average_from)

    @property
    def wall_distance(self) -> np.ndarray:
        return self.height - self.wall

    @property
    def rms_velocity(self) -> np.ndarray:
        return np.sqrt(np.clip(np.einsum("kii->ki", self.covariance), 0.0, None))

    @property
    def reynolds_shear_stress(self) -> np.ndarray:
        return self.covariance[:, AXES.index(self.streamwise), AXES.index(self.axis)]

    @property
    def turbulent_covariance(self) -> np.ndarray:
        """The covariance about each cell's time mean, plane-averaged (the total less the dispersive)."""
        if self.dispersive_covariance is None:
            return self.covariance
        return self.covariance - self.dispersive_covariance

    @property
    def dispersive_shear_stress(self) -> np.ndarray:
        """<ũ_s ũ_n>: the form-induced stress, the plane covariance of the cells' time means, m²/s²."""
        if self.dispersive_covariance is None:
            return np.full(self.height.size, np.nan)
        return self.dispersive_covariance[:, AXES.index(self.streamwise), AXES.index(self.axis)]

    @property
    def turbulent_shear_stress(self) -> np.ndarray:
        """<u_s' u_n'> about each cell's time mean, plane-averaged, m²/s²."""
        return self.reynolds_shear_stress - self.dispersive_shear_stress

    @property
    def total_shear_stress(self) -> np.ndarray:
        return self.viscous_shear_stress - self.reynolds_shear_stress

    @property
    def streamwise_velocity(self) -> np.ndarray:
        return self.mean_velocity[:, AXES.index(self.streamwise)]


class ProfileAccumulator:
    """``ProfileAccumulator(geometry, axis="z", streamwise="x")``; ``add(velocity, solid_fraction)`` per snapshot.

    ``velocity`` is (cells, 3), ``solid_fraction`` (cells,) or None (no
    solid: a particle-free case); ``result(nu, wall, times)`` gives the
    :class:`FluidProfiles`. Vectorised over cells (``np.bincount`` per layer).
    """

    def __init__(self, geometry: CellGeometry, axis: str = "z", streamwise: str = "x") -> None:
        normal = axis_index(axis, "axis")
        if axis_index(streamwise, "streamwise") == normal:
            raise ValueError(f"streamwise: got {streamwise!r}; accepted: an axis other than the wall-normal {axis!r}")
        self.axis, self.streamwise = axis, streamwise
        self.volumes = np.asarray(geometry.volumes, dtype=float)
        self.layer, self.height = height_layers(geometry.centres[:, normal])
        self.layers = self.height.size
        self.cells_per_layer = np.bincount(self.layer, minlength=self.layers)
        self.layer_volume = np.bincount(self.layer, weights=self.volumes, minlength=self.layers)
        self.snapshots = 0
        self._shift: np.ndarray | None = None
        self._weight = np.zeros(self.layers)
        self._first = np.zeros((self.layers, 3))
        self._second = np.zeros((self.layers, 3, 3))
        self._cell_weight = np.zeros(self.volumes.size)  # Σ_t w per cell
        self._cell_first = np.zeros((self.volumes.size, 3))  # Σ_t w (u − shift) per cell

    def _sum(self, values: np.ndarray) -> np.ndarray:
        return np.bincount(self.layer, weights=values, minlength=self.layers)

    def add(self, velocity: np.ndarray, solid_fraction: np.ndarray | None = None) -> None:
        velocity, weight = fluid_weighted(velocity, solid_fraction, self.volumes)
        layer_weight = self._sum(weight)
        if self._shift is None:
            with np.errstate(invalid="ignore", divide="ignore"):
                means = np.stack([self._sum(weight * velocity[:, i]) for i in range(3)], axis=1)
                self._shift = np.nan_to_num(means / layer_weight[:, None])
        deviation = velocity - self._shift[self.layer]
        self._weight += layer_weight
        self._cell_weight += weight
        self._cell_first += weight[:, None] * deviation
        for i in range(3):
            weighted = weight * deviation[:, i]
            self._first[:, i] += self._sum(weighted)
            for j in range(i, 3):
                self._second[:, i, j] += self._sum(weighted * deviation[:, j])
        self.snapshots += 1

    def result(self, nu: float, wall: float, times: Iterable[float] = ()) -> FluidProfiles:
        if self.snapshots == 0:
            raise ValueError("no snapshots were added")
        with np.errstate(invalid="ignore", divide="ignore"):
            first = self._first / self._weight[:, None]
            second = self._second / self._weight[:, None, None]
        upper = second - first[:, :, None] * first[:, None, :]
        covariance = np.triu(upper) + np.triu(upper, 1).transpose(0, 2, 1)
        mean = self._shift + first
        dispersive = self._dispersive(first)
        stream = mean[:, AXES.index(self.streamwise)]
        if self.layers >= 3:
            gradient = np.gradient(stream, self.height, edge_order=2)
        elif self.layers == 2:
            gradient = np.gradient(stream, self.height)
        else:
            gradient = np.full(self.layers, np.nan)
        total_weight = self._weight.sum()
        bulk = float(np.nansum(self._weight * stream) / total_weight) if total_weight > 0 else float("nan")
        return FluidProfiles(
            axis=self.axis, streamwise=self.streamwise, wall=float(wall), nu=float(nu),
            times=tuple(float(t) for t in times), height=self.height.copy(),
            cells_per_layer=self.cells_per_layer.copy(),
            fluid_fraction=self._weight / (self.snapshots * self.layer_volume),
            mean_velocity=mean, covariance=covariance, viscous_shear_stress=nu * gradient,
            bulk_velocity=bulk, dispersive_covariance=dispersive,
        )

    def _dispersive(self, layer_first: np.ndarray) -> np.ndarray:
        """<ũ_i ũ_j> per layer: Σ_c W_c (ū_c − <ū>)_i (ū_c − <ū>)_j / Σ_c W_c (module docstring)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            cell_mean = np.nan_to_num(self._cell_first / self._cell_weight[:, None])  # ū_c − shift
        spatial = cell_mean - layer_first[self.layer]  # ũ_c (a never-fluid cell has W_c = 0)
        dispersive = np.zeros((self.layers, 3, 3))
        for i in range(3):
            weighted = self._cell_weight * spatial[:, i]
            for j in range(i, 3):
                dispersive[:, i, j] = dispersive[:, j, i] = self._sum(weighted * spatial[:, j])
        with np.errstate(invalid="ignore", divide="ignore"):
            return dispersive / self._weight[:, None, None]


def plane_time_average(
    snapshots: Iterable[tuple[np.ndarray, np.ndarray | None]],
    geometry: CellGeometry,
    nu: float,
    wall: float,
    axis: str = "z",
    streamwise: str = "x",
    times: Iterable[float] = (),
) -> FluidProfiles:
    """The :class:`FluidProfiles` of ``(velocity, solid_fraction)`` snapshots on ``geometry``."""
    accumulator = ProfileAccumulator(geometry, axis, streamwise)
    for velocity, solid_fraction in snapshots:
        accumulator.add(velocity, solid_fraction)
    return accumulator.result(nu, wall, times)
