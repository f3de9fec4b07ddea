"""The volumetric particle flux per unit width q_s and the dimensionless flux Phi, two ways.

- from the profile: q_s = ∫ c u_p dz = Σ_k c_k u_p,k Δz_k over the slots of
  :mod:`.slots` (streamwise component);
- from the particles: q_s = < Σ_i V_i u_i,x > / (L_x L_y), every sphere's volume
  times its streamwise velocity, over the plane's area (L_x L_y: the two axes
  other than the wall-normal one).

Both are averaged over the rows of a window, each row weighted by the time it
stands for (:mod:`.particle_history`, as ``workflow.metrics`` averages). The
two agree to round-off when the slots hold the whole of every sphere (the
slot profile's flux density is the solid phase's volume flux: ``slots``); they
differ by what lies outside the slots' range. The reference study reports
0.0111 (profile) and 0.0114 (particle sum) and the issue asks for agreement
within 5 %.

    Phi = q_s / sqrt((s − 1) g D³),  s = rho_p / rho_f

(REFERENCE.md §6), with rho_p the volume-weighted mean density of the spheres
counted, g = |gravity| and D the scene's reference diameter. Phi is NaN when
(s − 1) g <= 0: spheres as light as the fluid, or no gravity, have no
submerged weight to scale by. Units: q_s m²/s; Phi, s dimensionless.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..run_record import History
from .particle_history import WindowLike, finite_or_none, history_window, require, sphere_columns_of
from .particle_scene import ParticleScene
from .slots import SlotProfiles, slot_statistics

__all__ = ["SedimentTransport", "particle_sum_flux", "profile_flux", "transport_scale", "transport_statistics"]


def particle_sum_flux(
    velocity: np.ndarray, volume: np.ndarray, plane_area: float, weight: np.ndarray | None = None
) -> np.ndarray:
    """< Σ_i V_i u_i > / A, (3,) m²/s: ``velocity`` (rows, spheres, 3), ``volume`` (spheres) m³,
    ``plane_area`` A m², ``weight`` (rows) the time each row stands for (None: equal)."""
    velocity = np.asarray(velocity, dtype=float)
    rows = velocity.shape[0]
    weight = np.ones(rows) if weight is None else np.asarray(weight, dtype=float).reshape(rows)
    per_row = np.einsum("j,ijc->ic", np.asarray(volume, dtype=float), velocity)  # Σ_i V_i u_i per row
    return (weight / weight.sum()) @ per_row / plane_area


def profile_flux(profiles: SlotProfiles) -> np.ndarray:
    """∫ c u_p dz = Σ_k c_k u_p,k Δz_k, (3,) m²/s."""
    return profiles.height @ profiles.flux_density


def transport_scale(particle_density: float, fluid_density: float, g: float, diameter: float) -> float:
    """sqrt((s − 1) g D³), m²/s; NaN when (s − 1) g <= 0."""
    reduced = (particle_density / fluid_density - 1.0) * g
    return math.sqrt(reduced * diameter**3) if reduced > 0 else float("nan")


def _relative_difference(profile: float, particles: float) -> float:
    largest = max(abs(profile), abs(particles))
    return (profile - particles) / largest if largest > 0 else 0.0


@dataclass(frozen=True)
class SedimentTransport:
    """q_s (m²/s) and Phi both ways, the relative difference (profile − particles) over the larger
    magnitude of the two (0 when both are 0), s, the scale sqrt((s − 1) g D³) (m²/s), the window
    (``start``, ``end``, s; ``rows``), and the slot profiles the profile integral came from."""

    q_s_profile: float
    q_s_particles: float
    phi_profile: float
    phi_particles: float
    relative_difference: float
    density_ratio: float
    scale: float
    start: float
    end: float
    rows: int
    profiles: SlotProfiles

    def scalars(self) -> dict[str, float | None]:
        """The scalars for ``stats.json`` (None where not finite): ``q_s`` and ``phi`` are the
        particle sum's (it needs no slots), ``q_s_profile`` and ``phi_profile`` the profile's,
        ``q_s_relative_difference``, ``density_ratio``; m²/s and dimensionless."""
        return {key: finite_or_none(value) for key, value in {
            "q_s": self.q_s_particles, "phi": self.phi_particles, "q_s_profile": self.q_s_profile,
            "phi_profile": self.phi_profile, "q_s_relative_difference": self.relative_difference,
            "density_ratio": self.density_ratio,
        }.items()}


def transport_statistics(
    history: History,
    scene: ParticleScene,
    window: WindowLike = None,
    slot_height: float = 0.1,
    spheres: str = "all",
) -> SedimentTransport:
    """q_s and Phi of a run (``history`` as for :func:`.slot_statistics`) over ``window``, slots
    ``slot_height`` D high; ``spheres`` ``all`` (default: fixed spheres carry no flux, so ``free``
    gives the same q_s, but s then counts only the free spheres' density) or ``free``."""
    require(history, ("time", "radius", "position", "velocity"), "transport_statistics")
    rows = history_window(history, window)
    columns = sphere_columns_of(history, spheres)
    profiles = slot_statistics(history, scene, window, slot_height=slot_height, spheres=spheres)
    radius = np.asarray(history["radius"], dtype=float)[columns]
    volume = 4.0 / 3.0 * np.pi * radius**3
    velocity = np.asarray(history["velocity"])[rows.rows][:, columns]
    stream = scene.streamwise
    q_particles = float(particle_sum_flux(velocity, volume, scene.plane_area, rows.weight)[stream])
    q_profile = float(profile_flux(profiles)[stream])
    density = scene.densities(history, len(np.asarray(history["radius"])))[columns]
    rho_p = float(volume @ density / volume.sum()) if volume.size else float("nan")
    scale = transport_scale(rho_p, scene.fluid_density, scene.g, scene.diameter) if volume.size else float("nan")
    return SedimentTransport(
        q_s_profile=q_profile,
        q_s_particles=q_particles,
        phi_profile=q_profile / scale,
        phi_particles=q_particles / scale,
        relative_difference=_relative_difference(q_profile, q_particles),
        density_ratio=rho_p / scene.fluid_density,
        scale=scale,
        start=rows.start,
        end=rows.end,
        rows=int(rows.rows.size),
        profiles=profiles,
    )
