"""The particle phase of a run for ``stats.json`` and ``stats.h5``, from the package's particle modules.

``particle_statistics(record, window, u_tau, channel_u_tau, profiles, why)`` runs
:func:`.transport.transport_statistics` (its slots those of :func:`.slots.slot_statistics`),
:func:`.forces.force_statistics` and :func:`.entrainment.entrainment_statistics`
(``docs/statistics-particles.md``, their defaults: slots and force bins of
0.1 D, the lift band 0.25 to 0.35 of the depth, the moving spheres for the
forces (free ones faster than 0.1 u_tau at that row: ``--force-spheres``),
the free spheres for entrainment, an event a rest-to-motion transition
reaching 0.5 D from the rest: ``--min-rest``, ``--min-displacement``) on ``particles.h5`` as the run's record reads it, over the
window's rows (a phase: start < t <= end; an open window: every row). It
returns the scalars (the results' own ``scalars()``, flat: ``q_s``, ``phi``,
``lift_exceeds_weight_probability``, ``entrainment_probability``, ...; with
``particle_window`` and ``lift_band_range``), the sections of
``stats.h5`` (``slots``, ``forces``, ``entrainment``) and the figures
(``concentration_flux.png``, ``forces.png``).

Entrainment and the moving set of the forces need a friction velocity (a
sphere moves above 0.1 u_tau): the ``--u-tau`` given, or the one of a channel
flow (a drive with a no-slip wall); in a box without one entrainment is null,
with its reason, and the forces count the free spheres (``force_spheres``
says so, ``why.force_spheres`` why). The fluid profile, when
there is one, is the mean the probe velocities' fluctuations are taken about.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from .choices import StatisticsChoices
from .entrainment import entrainment_statistics
from .figures import plot_series
from .forces import force_statistics
from .particle_scene import ParticleScene
from .profiles import FluidProfiles
from .run_profiles import TimeWindow
from .sections import StatsSection
from .transport import transport_statistics

if TYPE_CHECKING:
    from workflow.run_record import RunRecord

__all__ = ["ENTRAINMENT_KEYS", "FORCE_KEYS", "TRANSPORT_KEYS", "particle_statistics"]

TRANSPORT_KEYS = ("q_s", "phi", "q_s_profile", "phi_profile", "q_s_relative_difference", "density_ratio")
FORCE_KEYS = ("force_unit", "force_spheres", "force_spheres_requested", "force_moving_threshold", "lift_band_mean",
              "lift_band_std", "lift_exceeds_weight_probability", "lift_exceeds_weight_probability_error",
              "lift_band_samples", "lift_band_free_mean", "lift_band_free_std", "lift_exceeds_weight_probability_free",
              "lift_band_free_samples", "drag_mean_peak", "drag_mean_peak_height", "lift_band_range")
ENTRAINMENT_KEYS = ("entrainment_probability", "entrainment_rate", "entrainment_events", "entrainment_clusters",
                    "largest_cluster", "fraction_preceded_by_sweep", "sweep_correlation", "event_probability",
                    "moving_fraction", "moving_threshold", "entrainment_min_rest", "entrainment_min_displacement")
"""stats.json's particle keys: the results' own ``scalars()`` (``docs/statistics-particles.md``), and the band."""


def particle_statistics(record: RunRecord, window: TimeWindow, u_tau: float | None, channel_u_tau: bool,
                        profiles: FluidProfiles | None, why: dict, choices: StatisticsChoices = StatisticsChoices(),
                        ) -> tuple[dict, list[StatsSection], dict[str, Callable[[Path], Path]]]:
    """(scalars, stats.h5 sections, figures) of the particle phase; see the module doc. ``choices``:
    the set the force statistics count and the entrainment criteria (:mod:`.choices`)."""
    scene = record.scene
    if not scene.derived.particles.count or not record.has_particles:
        reason = "the run has no spheres" if not scene.derived.particles.count else "the run has no particles.h5"
        why.update({key: reason for key in (*TRANSPORT_KEYS, *FORCE_KEYS, *ENTRAINMENT_KEYS, "particle_window")})
        return dict.fromkeys((*TRANSPORT_KEYS, *FORCE_KEYS, *ENTRAINMENT_KEYS, "particle_window")), [], {}
    history = record.particles
    chosen = None if window.is_open else window
    numbers = ParticleScene.of_scene(scene, u_tau=u_tau)
    transport = transport_statistics(history, numbers, chosen)
    slots = transport.profiles
    # The moving set needs the friction velocity entrainment uses: a channel's, or one given.
    known = u_tau is not None and channel_u_tau
    forces = force_statistics(history, replace(numbers, u_tau=u_tau if known else None), chosen,
                              spheres=choices.force_spheres)
    band = forces.band
    scalars: dict = {
        "particle_window": {"start_time": transport.start, "end_time": transport.end, "rows": transport.rows},
        **transport.scalars(),
        **forces.scalars(),
        "lift_band_range": [band.low, band.high],
    }
    if scalars["phi"] is None:
        for key in ("phi", "phi_profile"):
            why[key] = "no submerged weight to scale by ((s - 1) g <= 0: no gravity, or spheres as light as the fluid)"
    if forces.threshold is None:  # not the moving set: the set asked for, or why it fell back
        fallback = ("" if forces.spheres == forces.requested else
                    " (moving asked for: no free sphere)" if forces.spheres == "all" else
                    " (moving asked for: no friction velocity of a channel flow to call a sphere moving by: "
                    "give --u-tau)")
        why["force_moving_threshold"] = f"the force statistics count the {forces.spheres} spheres{fallback}"
    if band.samples == 0:
        for key in ("lift_band_mean", "lift_band_std", "lift_exceeds_weight_probability",
                    "lift_exceeds_weight_probability_error"):
            why[key] = (f"no {forces.spheres} sphere's centre in the lift band {band.low:.4g} to {band.high:.4g} m "
                        f"(0.25 to 0.35 of the depth)")
    if forces.free_band is None:
        for key in ("lift_band_free_mean", "lift_band_free_std", "lift_exceeds_weight_probability_free",
                    "lift_band_free_samples"):
            why[key] = "the force statistics' own set is not the moving spheres: no second band over every free one"
    elif forces.free_band.samples == 0:
        for key in ("lift_band_free_mean", "lift_band_free_std", "lift_exceeds_weight_probability_free"):
            why[key] = f"no free sphere's centre in the lift band {band.low:.4g} to {band.high:.4g} m"
    if scalars["drag_mean_peak"] is None:
        why["drag_mean_peak"] = why["drag_mean_peak_height"] = "no force sample"
    drag, edges = forces.profiles.drag_mean, forces.profiles.edges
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
                     {"spheres": forces.spheres, "spheres_requested": forces.requested,
                      "moving_threshold": forces.threshold if forces.threshold is not None else float("nan"),
                      "band_low": band.low, "band_high": band.high,
                      "description": "drag and lift over the submerged weight G against height (bins between "
                                     "edges), and the PDF of the lift fluctuation in the band"}),
    ]
    figures = {"concentration_figure": lambda out: _concentration_figure(out, slots, record.name),
               "forces_figure": lambda out: _forces_figure(out, forces, record.name)}
    if u_tau is None or not channel_u_tau:
        reason = ("no friction velocity of a channel flow (a drive with a no-slip wall) to call a sphere moving "
                  "by (0.1 u_tau): give --u-tau")
        why.update({key: reason for key in ENTRAINMENT_KEYS})
        scalars.update(dict.fromkeys(ENTRAINMENT_KEYS))
        return scalars, sections, figures
    mean_fluid = (profiles.height, profiles.mean_velocity) if profiles is not None else None
    found = entrainment_statistics(history, numbers, chosen, mean_fluid_velocity=mean_fluid, u_tau=u_tau,
                                   min_rest=choices.min_rest, min_displacement=choices.min_displacement)
    events = found.events
    scalars.update(found.scalars())
    if events.count == 0:
        for key in ("fraction_preceded_by_sweep", "sweep_correlation"):
            why[key] = "no entrainment event in the window"
    if scalars.get("event_probability") is None:
        why["event_probability"] = "no free sphere at rest with a sampled probe"
    if scalars.get("sweep_correlation") is None and "sweep_correlation" not in why:
        why["sweep_correlation"] = "P(E) or P(E | Q4) undefined (no event, or no sweep before a rest)"
    sections.append(StatsSection(
        "entrainment",
        {"time": found.time, "moving_fraction": found.moving_fraction, "cluster_sizes": found.cluster_sizes,
         "event_time": events.time, "event_id": events.id, "event_position": events.position,
         "event_rest_duration": events.rest_duration, "event_reach": events.reach,
         "event_u_fluctuation": events.u_fluctuation,
         "event_w_fluctuation": events.w_fluctuation, "event_quadrant_at_event": events.quadrant_at_event,
         "event_quadrant_before": events.quadrant_before, "event_cluster": events.cluster},
        {"time": "s", "moving_fraction": "1", "cluster_sizes": "1", "event_time": "s", "event_id": "1",
         "event_position": "m", "event_rest_duration": "s", "event_reach": "m", "event_u_fluctuation": "m/s",
         "event_w_fluctuation": "m/s", "event_quadrant_at_event": "1", "event_quadrant_before": "1",
         "event_cluster": "1"},
        {"threshold": found.threshold, "u_tau": found.u_tau, "spheres": found.spheres,
         "min_rest": found.min_rest, "min_displacement": found.min_displacement,
         "description": "the share of spheres moving per row; entrainment events (rest to motion above "
                        "threshold, after min_rest s at rest, reaching min_displacement m from the rest), "
                        "the probe's fluctuation and quadrant (1 to 4; 0 not sampled) at and before each, "
                        "its reach and cluster"}))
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
        (f"lift fluctuation in the band ({band.samples} samples), {forces.unit}", "PDF",
         {"lift": (pdf_centres, band.pdf_density)}),
    ], out / "forces.png", title=f"{name}: hydrodynamic forces ({forces.spheres} spheres)")
