"""Laminar (viscous) bed load: the clear-fluid height, the Shields number and the flow rates of a mobile bed.

The numbers of Aussillous et al. (2013) and Biegert et al. (2017) (REFERENCE.md
section 6), for pressure-driven laminar flow over a thick bed between two
no-slip walls, the flow rate set:

- the bed surface: the height above which the mean solid fraction (the slot
  concentration of :mod:`.slots`, time-averaged) falls below
  ``CLEAR_FLUID_THRESHOLD`` = 0.05, found from the top down and interpolated
  linearly between the centres of the two slots either side of the threshold;
  the clear-fluid height h_f is the top wall's height minus it;
- the Galileo number Ga = sqrt((s − 1) g D³) / ν;
- the bulk Reynolds number Re_b = q_f / ν, q_f the fluid flow rate per unit
  width: the mixture's flow rate per unit width (what the drive sets: the
  volume-averaged velocity over every cell, solid ones included, times the
  height) less the particles', q_f = q − q_p;
- the Shields number of a Poiseuille flow in the clear fluid, Sh = (6 Re_b /
  Ga²)(D / h_f)² (the wall stress 6 μ q_f / h_f² over (ρ_p − ρ_f) g D);
- the particle flow rate per unit width q_p = < Σ_i V_i u_i,x > / A (the
  particle sum of :mod:`.transport`, equal to Biegert's ∫ u_p φ dy over the
  bed), the ratio q_p / q_f, and the viscous flux number q* = q_p / (Ga² ν),
  which Biegert's runs put at 1.1 Sh³ (within about 15 %): ``flux_over_cube``
  is q* / Sh³;
- the transient: q_p row by row (:func:`particle_flux_series`).

SI units; the wall-normal axis, the streamwise axis and the plane's area are
the :class:`.ParticleScene`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..run_record import History
from .particle_history import WindowLike, finite_or_none, history_window, require, sphere_columns_of
from .particle_scene import ParticleScene
from .slots import SlotProfiles, slot_statistics

__all__ = [
    "CLEAR_FLUID_THRESHOLD", "ViscousBedload", "bed_surface_height", "galileo_number", "particle_flux_series",
    "viscous_bedload_statistics", "viscous_shields_number",
]

CLEAR_FLUID_THRESHOLD = 0.05
"""The mean solid fraction below which the fluid counts as clear (Biegert et al. 2017)."""


def bed_surface_height(profiles: SlotProfiles, threshold: float = CLEAR_FLUID_THRESHOLD) -> float:
    """The height (m, in the slots' coordinate) above which every slot's concentration is below
    ``threshold``: linear between the centres of the highest slot at or above it and the slot above
    (the top edge when that slot is the last; the lowest edge when no slot reaches it)."""
    concentration = np.asarray(profiles.concentration, dtype=float)
    above = np.flatnonzero(concentration >= threshold)
    if not above.size:
        return float(profiles.edges[0])
    k = int(above[-1])
    if k == len(concentration) - 1:
        return float(profiles.edges[-1])
    centres = profiles.centres
    c0, c1 = concentration[k], concentration[k + 1]
    return float(centres[k] + (c0 - threshold) / (c0 - c1) * (centres[k + 1] - centres[k]))


def galileo_number(density_ratio: float, g: float, diameter: float, viscosity: float) -> float:
    """Ga = sqrt((s − 1) g D³) / ν; NaN when (s − 1) g <= 0."""
    reduced = (density_ratio - 1.0) * g
    return math.sqrt(reduced * diameter**3) / viscosity if reduced > 0 else float("nan")


def viscous_shields_number(bulk_reynolds: float, galileo: float, diameter: float, clear_height: float) -> float:
    """Sh = (6 Re_b / Ga²)(D / h_f)²: the wall stress of a Poiseuille flow of Re_b in the clear fluid
    over the submerged weight per area of a grain layer."""
    return 6.0 * bulk_reynolds / galileo**2 * (diameter / clear_height) ** 2


def particle_flux_series(velocity: np.ndarray, volume: np.ndarray, plane_area: float, streamwise: int) -> np.ndarray:
    """q_p row by row, (rows,) m²/s: Σ_i V_i u_i,streamwise / A (``velocity`` rows x spheres x 3)."""
    return np.asarray(velocity, dtype=float)[:, :, streamwise] @ np.asarray(volume, dtype=float) / plane_area


@dataclass(frozen=True)
class ViscousBedload:
    """A window's laminar bed-load numbers (module doc; lengths m, flow rates m²/s per unit width)."""

    bed_surface: float  # m above the bottom face
    clear_height: float  # h_f, m
    diameter: float
    galileo: float
    flow_rate: float  # q, the mixture's (the drive's)
    particle_flow_rate: float  # q_p, the particle sum
    fluid_flow_rate: float  # q_f = q - q_p
    bulk_reynolds: float  # Re_b = q_f / nu
    shields: float
    flux_number: float  # q* = q_p / (Ga^2 nu)
    start: float
    end: float
    rows: int
    profiles: SlotProfiles
    time: np.ndarray  # every row's time, s (the transient)
    flux_series: np.ndarray  # q_p of every row, m^2/s

    @property
    def flow_rate_ratio(self) -> float:
        return self.particle_flow_rate / self.fluid_flow_rate

    @property
    def flux_over_cube(self) -> float:
        """q* / Sh³ (Biegert et al. 2017: about 1.1)."""
        return self.flux_number / self.shields**3

    def scalars(self) -> dict[str, float | None]:
        """JSON-plain scalars, lengths over D where named ``_over_d``."""
        return {key: finite_or_none(value) for key, value in {
            "clear_height_over_d": self.clear_height / self.diameter,
            "bed_surface_over_d": self.bed_surface / self.diameter, "galileo": self.galileo,
            "bulk_reynolds": self.bulk_reynolds, "shields": self.shields, "flow_rate": self.flow_rate,
            "fluid_flow_rate": self.fluid_flow_rate, "particle_flow_rate": self.particle_flow_rate,
            "flow_rate_ratio": self.flow_rate_ratio, "flux_number": self.flux_number,
            "flux_over_cube": self.flux_over_cube, "start": self.start, "end": self.end,
        }.items()} | {"rows": self.rows}


def viscous_bedload_statistics(history: History, scene: ParticleScene, viscosity: float, flow_rate: float,
                               window: WindowLike = None, slot_height: float = 0.1) -> ViscousBedload:
    """The laminar bed-load numbers of a run (``history`` as for :func:`.slot_statistics`) over ``window``:
    ``viscosity`` ν (m²/s), ``flow_rate`` q the mixture's flow rate per unit width the drive sets (m²/s),
    slots ``slot_height`` D high for the solid fraction; the flux series over every row of the history."""
    require(history, ("time", "radius", "position", "velocity"), "viscous_bedload_statistics")
    rows = history_window(history, window)
    profiles = slot_statistics(history, scene, window, slot_height=slot_height, spheres="all")
    surface = bed_surface_height(profiles)
    columns = sphere_columns_of(history, "all")
    radius = np.asarray(history["radius"], dtype=float)[columns]
    volume = 4.0 / 3.0 * np.pi * radius**3
    velocity = np.asarray(history["velocity"])
    series = particle_flux_series(velocity[:, columns], volume, scene.plane_area, scene.streamwise)
    weight = rows.weight / rows.weight.sum()
    q_p = float(weight @ series[rows.rows])
    density = scene.densities(history, len(np.asarray(history["radius"])))[columns]
    s = float(volume @ density / volume.sum()) / scene.fluid_density
    galileo = galileo_number(s, scene.g, scene.diameter, viscosity)
    clear = float(scene.domain_max[scene.axis]) - surface
    surface -= float(scene.domain_min[scene.axis])
    q_f = flow_rate - q_p
    bulk_reynolds = q_f / viscosity
    shields = viscous_shields_number(bulk_reynolds, galileo, scene.diameter, clear)
    return ViscousBedload(
        bed_surface=surface, clear_height=clear, diameter=scene.diameter, galileo=galileo, flow_rate=flow_rate,
        particle_flow_rate=q_p, fluid_flow_rate=q_f, bulk_reynolds=bulk_reynolds, shields=shields,
        flux_number=q_p / (galileo**2 * viscosity), start=rows.start, end=rows.end, rows=int(rows.rows.size),
        profiles=profiles, time=np.asarray(history["time"], dtype=float), flux_series=series,
    )
