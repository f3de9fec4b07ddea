"""The bed of a run for ``stats.json``: y_b and k_s from :func:`.bed.fit_bed`, and the study's Table I numbers.

The bed applies to a channel flow (a drive and a no-slip wall) with spheres;
elsewhere ``bed`` is null with its reason. The heights are distances from the
profile's wall (the domain's bottom face: the study's y = 0) and the top the
drive's depth d (the lid, or the centre plane between two walls). The
ranges, chosen here (``docs/outputs.md``):

- the crest: the lowest layer above which every layer is clear fluid (fluid
  fraction at least ``CLEAR_FLUID``), above the highest layer holding solid;
- the fit range and the stress line's range alike: from the crest to the
  crest plus ``FIT_SHARE`` of the clear depth above it (the lower half: the
  log region and the linear total stress of the flow over the bed, below the
  lid's or the centre plane's outer flow), with at least three layers.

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


def _ranges(profiles: FluidProfiles, top: float) -> tuple[float, float] | str:
    """(low, high) of the fit, or why there is none."""
    y = profiles.wall_distance
    solid = np.flatnonzero(profiles.fluid_fraction < CLEAR_FLUID)
    if solid.size == 0:
        return "no layer holds solid: no bed under the flow"
    above = np.flatnonzero((np.arange(y.size) > solid.max()) & (y < top))
    if above.size < 3:
        return "fewer than three clear-fluid layers above the spheres"
    crest = float(y[above[0]])
    high = crest + FIT_SHARE * (top - crest)
    inside = above[y[above] <= high]
    if inside.size < 3:
        high = float(y[above[2]])
    return crest, high


def bed_statistics(record: RunRecord, profiles: FluidProfiles | None, why: dict) -> dict | None:
    """``stats.json``'s ``bed``: the fit and the numbers of the study's Table I; None (why) where none."""
    from workflow.scene.flow import depth

    scene = record.scene
    d = depth(scene)
    if scene.flow.drive is None or d is None:
        why["bed"] = "not a channel flow (no flow.drive with a no-slip wall): no bed to fit"
        return None
    if not scene.derived.particles.count:
        why["bed"] = "no spheres: no bed"
        return None
    if profiles is None:
        why["bed"] = "no fluid profile"
        return None
    ranges = _ranges(profiles, d)
    if isinstance(ranges, str):
        why["bed"] = ranges
        return None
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
    }
