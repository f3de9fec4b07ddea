"""Quadrant analysis of the Reynolds shear stress against height, with a hole size H.

The fluctuations u' (streamwise) and w' (wall-normal, away from the wall; the
study's and Moser, Kim & Mansour's v', their y being up) are taken about
the layer's double-averaged mean (:mod:`.profiles`: plane and time, fluid
weighted). Each fluid sample falls in one quadrant (Lu & Willmarth 1973):

    Q1  u' > 0, w' > 0  (outward interaction)
    Q2  u' < 0, w' > 0  (ejection)
    Q3  u' < 0, w' < 0  (inward interaction)
    Q4  u' > 0, w' < 0  (sweep)

(a zero component counts on the positive side). With the hole size H only the
samples with |u'w'| > H u_rms w_rms count (u_rms, w_rms the layer's rms about
the same mean); H = 0 keeps every sample. Per layer and hole size:

- ``contribution`` <u'w'>_q,H = Σ w u'w' [q, outside the hole] / Σ w, m²/s²,
  the sums over the layer's cells and the snapshots, w = (1 − alphaSolid) V;
  at H = 0 the four add up to the layer's <u'w'>;
- ``fraction`` = <u'w'>_q,H / <u'w'>: the share of −<u'w'> each quadrant
  carries (positive for Q2 and Q4 in a wall flow, negative for Q1, Q3);
- ``time_fraction``: the fluid-weighted share of samples in the quadrant and
  outside the hole.

:class:`QuadrantAccumulator` takes snapshot after snapshot (vectorised over
cells with ``np.bincount``), given the layers' mean and rms from a first pass
(:func:`quadrant_profiles` does both passes over a list of snapshots).
:func:`channel_quadrant_reference` is Moser, Kim & Mansour's split at
Re_tau 587 (no hole), from the project's reference data.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from ..reference_data import load_columns
from ..case_fields import CellGeometry
from .profiles import FluidProfiles, axis_index, fluid_weighted, height_layers

__all__ = ["QUADRANTS", "QuadrantAccumulator", "QuadrantProfiles", "QuadrantReference", "channel_quadrant_reference",
           "quadrant_profiles"]

QUADRANTS = ("Q1", "Q2", "Q3", "Q4")


@dataclass(frozen=True)
class QuadrantProfiles:
    """Per hole size and layer: ``contribution`` and ``time_fraction`` (holes, layers, 4: Q1..Q4),
    ``reynolds_shear_stress`` (layers,) the layer's <u'w'> (m²/s²); ``height`` (m), ``holes`` (H)."""

    axis: str
    streamwise: str
    height: np.ndarray
    holes: tuple[float, ...]
    contribution: np.ndarray
    time_fraction: np.ndarray
    reynolds_shear_stress: np.ndarray
    snapshots: int

    @property
    def fraction(self) -> np.ndarray:
        """<u'w'>_q,H / <u'w'> (holes, layers, 4): each quadrant's share of −<u'w'>."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.contribution / self.reynolds_shear_stress[None, :, None]


class QuadrantAccumulator:
    """``QuadrantAccumulator(geometry, mean_velocity, rms_velocity, axis, streamwise, holes)``;
    ``add(velocity, solid_fraction)`` per snapshot; ``result()``.

    ``mean_velocity`` and ``rms_velocity`` are (layers, 3), x, y, z, m/s, one
    row per layer of ``geometry`` along ``axis`` (:func:`~.profiles.height_layers`,
    lowest first), as :class:`~.profiles.FluidProfiles` holds them.
    """

    def __init__(self, geometry: CellGeometry, mean_velocity: np.ndarray, rms_velocity: np.ndarray,
                 axis: str = "z", streamwise: str = "x", holes: Sequence[float] = (0.0,)) -> None:
        self.normal, self.stream = axis_index(axis, "axis"), axis_index(streamwise, "streamwise")
        if self.normal == self.stream:
            raise ValueError(f"streamwise: got {streamwise!r}; accepted: an axis other than the wall-normal {axis!r}")
        self.axis, self.streamwise = axis, streamwise
        holes = tuple(float(h) for h in holes)
        # the layer's <u'w'> (the fractions' denominator) needs every sample: H = 0 first
        if not holes or holes[0] != 0 or any(not (np.isfinite(h) and h >= 0) for h in holes):
            raise ValueError(f"holes: got {holes!r}; accepted: hole sizes H >= 0, the first 0")
        self.holes = holes
        self.volumes = np.asarray(geometry.volumes, dtype=float)
        self.layer, self.height = height_layers(geometry.centres[:, self.normal])
        self.layers = self.height.size
        mean, rms = np.asarray(mean_velocity, dtype=float), np.asarray(rms_velocity, dtype=float)
        if mean.shape != (self.layers, 3) or rms.shape != (self.layers, 3):
            raise ValueError(f"mean_velocity: got shapes {mean.shape} and {rms.shape}; expected "
                             f"({self.layers}, 3), the mesh's layers along {axis}")
        self.mean_u, self.mean_w = mean[self.layer, self.stream], mean[self.layer, self.normal]
        self.scale = (rms[:, self.stream] * rms[:, self.normal])[self.layer]  # u_rms w_rms per cell
        self.snapshots = 0
        self._weight = np.zeros(self.layers)
        self._contribution = np.zeros((len(holes), self.layers * 4))
        self._count = np.zeros((len(holes), self.layers * 4))

    def add(self, velocity: np.ndarray, solid_fraction: np.ndarray | None = None) -> None:
        velocity, weight = fluid_weighted(velocity, solid_fraction, self.volumes)
        u = velocity[:, self.stream] - self.mean_u
        w = velocity[:, self.normal] - self.mean_w
        product = u * w
        # Q1 (u >= 0, w >= 0) 0, Q2 (u < 0, w >= 0) 1, Q3 (u < 0, w < 0) 2, Q4 (u >= 0, w < 0) 3
        quadrant = np.where(w >= 0, np.where(u >= 0, 0, 1), np.where(u < 0, 2, 3))
        bins = self.layer * 4 + quadrant
        for k, hole in enumerate(self.holes):
            outside = weight if hole == 0 else weight * (np.abs(product) > hole * self.scale)
            self._contribution[k] += np.bincount(bins, weights=outside * product, minlength=self.layers * 4)
            self._count[k] += np.bincount(bins, weights=outside, minlength=self.layers * 4)
        self._weight += np.bincount(self.layer, weights=weight, minlength=self.layers)
        self.snapshots += 1

    def result(self) -> QuadrantProfiles:
        if self.snapshots == 0:
            raise ValueError("no snapshots were added")
        shape = (len(self.holes), self.layers, 4)
        with np.errstate(invalid="ignore", divide="ignore"):
            contribution = self._contribution.reshape(shape) / self._weight[None, :, None]
            time_fraction = self._count.reshape(shape) / self._weight[None, :, None]
            total = self._contribution[0].reshape(self.layers, 4).sum(axis=1) / self._weight
        return QuadrantProfiles(axis=self.axis, streamwise=self.streamwise, height=self.height.copy(),
                                holes=self.holes, contribution=contribution, time_fraction=time_fraction,
                                reynolds_shear_stress=total, snapshots=self.snapshots)


def quadrant_profiles(snapshots: Sequence[tuple[np.ndarray, np.ndarray | None]], geometry: CellGeometry,
                      profiles: FluidProfiles, holes: Iterable[float] = (0.0,)) -> QuadrantProfiles:
    """The quadrant split of ``snapshots`` ((velocity, solid_fraction) pairs, the same that made
    ``profiles``) about ``profiles``' layer means and rms; ``holes`` must start with 0."""
    accumulator = QuadrantAccumulator(geometry, profiles.mean_velocity, profiles.rms_velocity,
                                      profiles.axis, profiles.streamwise, tuple(holes))
    for velocity, solid_fraction in snapshots:
        accumulator.add(velocity, solid_fraction)
    return accumulator.result()


MKM590_QUADRANTS_FILE = "mkm1999_chan590_uv_quadrants.csv"


@dataclass(frozen=True)
class QuadrantReference:
    """A reference split: ``y_plus`` (n,), ``contribution`` (n, 4: Q1..Q4, <u'v'>_q / u_tau²),
    ``reynolds_shear_stress`` (n,, <u'v'>+), and ``fraction`` their ratio (NaN where it is 0)."""

    name: str
    y_plus: np.ndarray
    contribution: np.ndarray
    reynolds_shear_stress: np.ndarray

    @property
    def fraction(self) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.reynolds_shear_stress[:, None] != 0,
                            self.contribution / self.reynolds_shear_stress[:, None], np.nan)


def channel_quadrant_reference() -> QuadrantReference:
    """Moser, Kim & Mansour (1999) at Re_tau 587, no hole (``workflow/reference_data/``)."""
    column = load_columns(MKM590_QUADRANTS_FILE)
    return QuadrantReference(
        name="Moser, Kim & Mansour (1999), Re_tau 587", y_plus=column["y_plus"],
        contribution=np.stack([column[f"Ruv_{q}"] for q in QUADRANTS], axis=1),
        reynolds_shear_stress=column["Ruv"],
    )
