"""The particle phase of a run for ``stats.json`` and ``stats.h5``, from the package's particle modules.

``particle_statistics(record, window, u_tau, profiles, why)`` runs
:func:`.slots.slot_statistics`, :func:`.transport.transport_statistics`,
:func:`.forces.force_statistics` and :func:`.entrainment.entrainment_statistics`
(``docs/statistics-particles.md``, their defaults: slots and force bins of
0.1 D, the lift band 0.25 to 0.35 of the depth, free spheres for the forces
and entrainment) on ``particles.h5`` as the run's record reads it, over the
window's rows (a phase: start < t <= end; an open window: every row). It
returns the scalars (``phi``, ``q_s``, ``entrainment_probability`` at the top,
``transport``, ``forces``, ``entrainment`` beside them), the sections of
``stats.h5`` (``slots``, ``forces``, ``entrainment``) and the figures
(``concentration_flux.png``, ``forces.png``).

Entrainment needs a friction velocity (a sphere moves above 0.1 u_tau): the
``--u-tau`` given, or the one of a channel flow (a drive with a no-slip wall);
in a box without one it is null, with its reason. The fluid profile, when
there is one, is the mean the probe velocities' fluctuations are taken about.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .entrainment import entrainment_statistics
from .figures import plot_series
from .forces import force_statistics
from .particle_scene import ParticleScene
from .profiles import FluidProfiles
from .run_profiles import TimeWindow
from .slots import slot_statistics
from .transport import transport_statistics

if TYPE_CHECKING:
    from workflow.run_record import RunRecord

    from .run_statistics import StatsSection

__all__ = ["particle_statistics"]


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def particle_statistics(record: RunRecord, window: TimeWindow, u_tau: float | None, channel_u_tau: bool,
                        profiles: FluidProfiles | None, why: dict,
                        ) -> tuple[dict, list[StatsSection], dict[str, Callable[[Path], Path]]]:
    """(scalars, stats.h5 sections, figures) of the particle phase; see the module doc."""
    from .run_statistics import StatsSection

    keys = ("phi", "q_s", "entrainment_probability", "transport", "forces", "entrainment")
    scene = record.scene
    if not scene.derived.particles.count or not record.has_particles:
        reason = "the run has no spheres" if not scene.derived.particles.count else "the run has no particles.h5"
        why.update({key: reason for key in keys})
        return dict.fromkeys(keys), [], {}
    history = record.particles
    chosen = None if window.is_open else window
    numbers = ParticleScene.of_scene(scene, u_tau=u_tau)
    transport = transport_statistics(history, numbers, chosen)
    slots = transport.profiles
    forces = force_statistics(history, numbers, chosen)
    scalars: dict = {
        "q_s": _finite(transport.q_s_particles),
        "phi": _finite(transport.phi_particles),
        "transport": {
            "q_s_profile": transport.q_s_profile, "q_s_particles": transport.q_s_particles,
            "phi_profile": transport.phi_profile, "phi_particles": transport.phi_particles,
            "relative_difference": transport.relative_difference, "density_ratio": transport.density_ratio,
            "scale": transport.scale, "start_time": transport.start, "end_time": transport.end,
            "rows": transport.rows,
        },
    }
    if scalars["phi"] is None:
        why["phi"] = why["transport.phi_profile"] = why["transport.phi_particles"] = why["transport.scale"] = \
            "no submerged weight to scale by ((s - 1) g <= 0: no gravity, or spheres as light as the fluid)"
    band = forces.band
    drag = forces.profiles.drag_mean
    peak = int(np.nanargmax(drag)) if np.isfinite(drag).any() else None
    edges = forces.profiles.edges
    scalars["forces"] = {
        "unit": forces.unit, "spheres": forces.spheres, "rows": forces.rows,
        "band": {"low": band.low, "high": band.high, "samples": band.samples, "mean_lift": band.mean,
                 "lift_std": band.std, "exceedance": band.exceedance,
                 "exceedance_standard_error": band.exceedance_standard_error},
        "peak_mean_drag": float(drag[peak]) if peak is not None else None,
        "peak_mean_drag_height": float(0.5 * (edges[peak] + edges[peak + 1])) if peak is not None else None,
    }
    if band.samples == 0:
        why["forces.band"] = (f"no {forces.spheres} sphere's centre in the band {band.low:.4g} to "
                              f"{band.high:.4g} m (0.25 to 0.35 of the depth)")
    if peak is None:
        why["forces.peak_mean_drag"] = why["forces.peak_mean_drag_height"] = "no force sample"
    sections = [
        StatsSection("slots", {"edges": slots.edges, "concentration": slots.concentration,
                               "mean_velocity": slots.mean_velocity, "flux_density": slots.flux_density,
                               "solid_volume": slots.solid_volume},
                     {"edges": "m", "concentration": "1", "mean_velocity": "m/s", "flux_density": "m/s",
                      "solid_volume": "m3"},
                     {"plane_area": slots.plane_area, "duration": slots.duration,
                      "description": "solid concentration, mean particle velocity (x, y, z) and flux density "
                                     "in slots of 0.1 D between edges (coordinates along the wall-normal axis)"}),
        StatsSection("forces", {"edges": edges, "samples": forces.profiles.samples, "drag_mean": drag,
                                "drag_std": forces.profiles.drag_std, "lift_mean": forces.profiles.lift_mean,
                                "lift_std": forces.profiles.lift_std, "lift_pdf_edges": band.pdf_edges,
                                "lift_pdf_density": band.pdf_density},
                     {"edges": "m", "samples": "1", "drag_mean": forces.unit, "drag_std": forces.unit,
                      "lift_mean": forces.unit, "lift_std": forces.unit, "lift_pdf_edges": forces.unit,
                      "lift_pdf_density": f"1/{forces.unit}"},
                     {"spheres": forces.spheres, "band_low": band.low, "band_high": band.high,
                      "description": "drag and lift over the submerged weight G against height (bins between "
                                     "edges), and the PDF of the lift fluctuation in the band"}),
    ]
    figures = {"concentration_figure": lambda out: _concentration_figure(out, slots, record.name),
               "forces_figure": lambda out: _forces_figure(out, forces, record.name)}
    if u_tau is None or not channel_u_tau:
        reason = ("no friction velocity of a channel flow (a drive with a no-slip wall) to call a sphere moving "
                  "by (0.1 u_tau): give --u-tau")
        why["entrainment_probability"] = why["entrainment"] = reason
        scalars.update(entrainment_probability=None, entrainment=None)
        return scalars, sections, figures
    mean_fluid = (profiles.height, profiles.mean_velocity) if profiles is not None else None
    found = entrainment_statistics(history, numbers, chosen, mean_fluid_velocity=mean_fluid, u_tau=u_tau)
    events = found.events
    scalars["entrainment_probability"] = _finite(found.entrainment_probability)
    scalars["entrainment"] = {
        "threshold": found.threshold, "u_tau": found.u_tau, "spheres": found.spheres,
        "sphere_count": found.sphere_count, "events": int(events.count), "clusters": int(found.cluster_sizes.size),
        "entrainment_probability": found.entrainment_probability, "entrainment_rate": found.entrainment_rate,
        "fraction_preceded_by_sweep": found.fraction_preceded_by_sweep,
        "quadrant_fractions": list(found.quadrant_fractions), "event_probability": found.event_probability,
        "event_probability_given_quadrant": list(found.event_probability_given_quadrant),
        "sweep_correlation": found.sweep_correlation, "lookback": found.lookback,
        "cluster_time": found.cluster_time, "cluster_distance": found.cluster_distance,
    }
    if events.count == 0:
        for key in ("fraction_preceded_by_sweep", "quadrant_fractions", "sweep_correlation"):
            why[f"entrainment.{key}"] = "no entrainment event in the window"
    if not math.isfinite(found.event_probability):
        why["entrainment.event_probability"] = why["entrainment.event_probability_given_quadrant"] = \
            "no free sphere at rest with a sampled probe"
    sections.append(StatsSection(
        "entrainment",
        {"time": found.time, "moving_fraction": found.moving_fraction, "cluster_sizes": found.cluster_sizes,
         "event_time": events.time, "event_id": events.id, "event_position": events.position,
         "event_rest_duration": events.rest_duration, "event_u_fluctuation": events.u_fluctuation,
         "event_w_fluctuation": events.w_fluctuation, "event_quadrant_at_event": events.quadrant_at_event,
         "event_quadrant_before": events.quadrant_before, "event_cluster": events.cluster},
        {"time": "s", "moving_fraction": "1", "cluster_sizes": "1", "event_time": "s", "event_id": "1",
         "event_position": "m", "event_rest_duration": "s", "event_u_fluctuation": "m/s",
         "event_w_fluctuation": "m/s", "event_quadrant_at_event": "1", "event_quadrant_before": "1",
         "event_cluster": "1"},
        {"threshold": found.threshold, "u_tau": found.u_tau, "spheres": found.spheres,
         "description": "the share of spheres moving per row; entrainment events (rest to motion above "
                        "threshold u_tau), the probe's fluctuation and quadrant (1 to 4; 0 not sampled) at "
                        "and before each, its cluster"}))
    return scalars, sections, figures


def _concentration_figure(out: Path, slots, name: str) -> Path:
    centres = 0.5 * (slots.edges[1:] + slots.edges[:-1])
    return plot_series([
        ("solid concentration", "height, m", {"c": (slots.concentration, centres)}),
        ("flux density c u_p, m/s", "height, m", {"x": (slots.flux_density[:, 0], centres)}),
    ], out / "concentration_flux.png", title=f"{name}: the particle phase in slots of 0.1 D")


def _forces_figure(out: Path, forces, name: str) -> Path:
    centres = 0.5 * (forces.profiles.edges[1:] + forces.profiles.edges[:-1])
    filled = forces.profiles.samples > 0
    band = forces.band
    pdf_centres = 0.5 * (band.pdf_edges[1:] + band.pdf_edges[:-1])
    return plot_series([
        (f"mean force, {forces.unit}", "height, m",
         {"drag": (forces.profiles.drag_mean[filled], centres[filled]),
          "lift": (forces.profiles.lift_mean[filled], centres[filled])}),
        (f"standard deviation, {forces.unit}", "height, m",
         {"drag": (forces.profiles.drag_std[filled], centres[filled]),
          "lift": (forces.profiles.lift_std[filled], centres[filled])}),
        (f"lift fluctuation in the band, {forces.unit}", "PDF", {"lift": (pdf_centres, band.pdf_density)}),
    ], out / "forces.png", title=f"{name}: hydrodynamic forces ({forces.spheres} spheres)")
