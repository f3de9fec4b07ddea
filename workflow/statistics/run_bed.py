"""The bed of a run for ``stats.json``: y_b and k_s from :func:`.bed.fit_bed`, and the study's Table I numbers.

The bed applies to a channel flow (a drive and a no-slip wall) with spheres;
elsewhere ``bed`` is null with its reason. The heights are distances from the
profile's wall (the domain's bottom face: the study's y = 0) and the top the
drive's depth d (the lid, or the centre plane between two walls). The
ranges, chosen here (``docs/outputs.md``):

- the start: the lower of the profile's crest (the lowest layer above which
  every layer is clear fluid, fluid fraction at least ``CLEAR_FLUID``:
  ``fit_from`` ``crest``) and the bed's crest as made, k (the highest sphere
  top above the bottom face as the scene gives the spheres: ``bed``), or the
  height given (``entrain stats --fit-from``: ``given``); the first layer at
  or above it;
- the fit range and the stress line's range alike: from the start to it plus
  ``FIT_SHARE`` of the depth above it (the lower half: the log region and
  the linear total stress of the flow over the bed, below the lid's or the
  centre plane's outer flow), with at least three layers.

Over a fixed bed the two crests are one (within a layer). Over a released
bed the profile's crest is the top of the bed-load layer (a grain that hops
high leaves solid in a layer's time mean): starting there put the fit in the
outer flow (``ji2013-mini``'s first pass: from 1.66 k, y_b 1.23 k; from k,
0.92 k: ``docs/statistics.md``), so the bed as made bounds it. The study
fitted its released bed from a height it chose (k = 0.35 d against its fixed
crest 0.3 d, Table II): ``--fit-from`` gives that choice. ``y_b_over_k`` and
``k_s_over_k`` are the study's Table I ratios (0.84, 0.807) on k.

A fit whose y_b lies outside the bed (below the bottom face or above the
crest) or whose k_s exceeds the depth is no bed (a flow still developing, or
too short a window): null, with the fit's numbers in the reason. From the
fit (u_tau the total stress at y_b, the study's): ``k_s_plus`` =
k_s u_tau / nu, ``h`` = d − y_b, ``re_h_plus`` = h u_tau / nu,
``bulk_velocity_plus`` the fluid-weighted mean streamwise velocity of the
layers above y_b over u_tau (the study's U_b over its flow region), and
``log_law_bulk_velocity_plus`` the log law's (:func:`.bed.log_law_bulk_velocity`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .bed import fit_bed, log_law_bulk_velocity
from .profiles import FluidProfiles

if TYPE_CHECKING:
    from workflow.run_record import RunRecord

__all__ = ["CLEAR_FLUID", "FIT_SHARE", "bed_statistics"]

CLEAR_FLUID = 0.999
"""A layer with at least this fluid fraction holds no sphere (alphaSolid's round-off aside)."""
FIT_SHARE = 0.5
"""The share of the clear depth above the crest that the log law and the stress line are fitted over."""


def _ranges(profiles: FluidProfiles, top: float, fit_from: float | None = None,
            bed_crest: float | None = None) -> tuple[float, float, str] | str:
    """(low, high, where low comes from) of the fit, or why there is none: from ``fit_from`` (``given``),
    else the lower of the profile's crest (``crest``) and the bed's as made, ``bed_crest`` (``bed``)."""
    y = profiles.wall_distance
    if fit_from is not None:
        if not fit_from < top:
            raise ValueError(f"--fit-from: got {fit_from!r}; accepted: a height above the bottom face below the "
                             f"depth {top:.6g} m")
        start, source = fit_from, "given"
    else:
        solid = np.flatnonzero(profiles.fluid_fraction < CLEAR_FLUID)
        if solid.size == 0:
            return "no layer holds solid: no bed under the flow"
        clear = np.flatnonzero((np.arange(y.size) > solid.max()) & (y < top))
        start, source = (float(y[clear[0]]), "crest") if clear.size else (math.inf, "crest")
        if bed_crest is not None and bed_crest < start:
            start, source = bed_crest, "bed"
    above = np.flatnonzero((y >= start) & (y < top))
    if above.size < 3:
        return {"given": f"fewer than three layers from --fit-from {start:.6g} m to the depth",
                "crest": "fewer than three clear-fluid layers above the spheres",
                "bed": f"fewer than three layers from the bed's crest {start:.6g} m to the depth"}[source]
    low = float(y[above[0]])
    high = low + FIT_SHARE * (top - low)
    inside = above[y[above] <= high]
    if inside.size < 3:
        high = float(y[above[2]])
    return low, high, source


def bed_statistics(record: RunRecord, profiles: FluidProfiles | None, why: dict,
                   fit_from: float | None = None) -> dict | None:
    """``stats.json``'s ``bed``: the fit and the numbers of the study's Table I; None (why) where none.
    ``fit_from`` (m above the bottom face): the fit's lower end (None: the lower of the profile's crest
    and the bed's as made, the scene's highest sphere top); ValueError
    in one line naming ``--fit-from`` at or above the depth."""

    scene = record.scene
    d = scene.derived.depth
    if scene.flow.drive is None or d is None:
        why["bed"] = "not a channel flow (no flow.drive with a no-slip wall): no bed to fit"
        return None
    if not scene.derived.particles.count:
        why["bed"] = "no spheres: no bed"
        return None
    if profiles is None:
        why["bed"] = "no fluid profile"
        return None
    shields = scene.derived.shields
    crest = shields.crest if shields is not None else None
    found_range = _ranges(profiles, d, fit_from, crest)
    if isinstance(found_range, str):
        why["bed"] = found_range
        return None
    ranges, source = (found_range[0], found_range[1]), found_range[2]
    try:
        found = fit_bed(profiles.wall_distance, profiles.streamwise_velocity, profiles.total_shear_stress, d,
                        ranges, ranges, drive=record.summary.get("drive"))
    except (ValueError, RuntimeError) as error:  # curve_fit's RuntimeError: no convergence
        why["bed"] = f"the log-law fit failed: {error}"
        return None
    fit, u_tau, nu = found.fit, found.fit.u_tau, profiles.nu
    if not (0.0 <= fit.y_b < ranges[0] and 0.0 < fit.k_s < d):
        why["bed"] = (f"the log-law fit gives y_b {fit.y_b:.4g} m, k_s {fit.k_s:.4g} m, outside the bed (y_b from "
                      f"the bottom face to the crest at {ranges[0]:.4g} m, k_s below the depth {d:.4g} m): the "
                      f"profile is no rough-wall log law (a developing flow, or too short a window)")
        return None
    h = d - fit.y_b
    above = profiles.wall_distance > fit.y_b
    weight = profiles.fluid_fraction[above] * profiles.cells_per_layer[above]
    bulk = float(np.sum(weight * profiles.streamwise_velocity[above]) / np.sum(weight)) if weight.sum() else math.nan
    return {
        "y_b": fit.y_b, "k_s": fit.k_s, "y_b_error": fit.y_b_error, "k_s_error": fit.k_s_error,
        "fit_range": list(fit.fit_range), "points": fit.points, "residual": fit.residual,
        "kappa": fit.kappa, "additive": fit.additive, "rounds": found.rounds,
        "u_tau": u_tau, "u_tau_from": found.u_tau_from, "u_tau_total_stress": found.u_tau_stress.u_tau,
        "u_tau_drive": found.u_tau_drive,
        "k_s_plus": fit.k_s * u_tau / nu, "h": h, "re_h_plus": h * u_tau / nu,
        "bulk_velocity_plus": bulk / u_tau,
        "log_law_bulk_velocity_plus": log_law_bulk_velocity(fit.y_b, fit.k_s, d, fit.kappa, fit.additive),
        "fit_from": source,
        "k": crest, "y_b_over_k": fit.y_b / crest if crest else None, "k_s_over_k": fit.k_s / crest if crest else None,
    }
