"""The Shields number a channel scene sets, before it runs (``Derived.shields``, printed by ``entrain check``).

For a channel (a drive and a no-slip bottom face) with spheres and gravity:

- u_tau the drive's (``flow.friction_velocity_estimate``: sqrt(G d) of a
  pressure-gradient or friction-velocity drive, Dean's correlation for a
  bulk-velocity drive: an estimate of a smooth channel's);
- k the crest: the highest sphere top above the bottom face, and the
  effective bed level estimated as y_b = 0.84 k (the study's Table I ratio,
  ``workflow.shields.BED_LEVEL_OVER_CREST``); ``entrain stats`` recovers y_b
  from the run's log-law fit instead;
- D and s of the spheres that can move: the free ones' mean diameter and
  volume-weighted mean density (of all spheres when none is free), as the
  particle statistics take D;
- theta = u_tau² (1 − y_b/d) / ((s − 1) g D) (``workflow.shields``), D* and
  theta_c of Soulsby & Whitehouse (1997) at it, and theta / theta_c.

None where any of these is missing (no channel, no spheres, no submerged
weight, or a crest at 0.84 k above the depth).
"""

from __future__ import annotations

import math

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..shields import BED_LEVEL_OVER_CREST, critical_shields_number, dimensionless_grain_size, shields_number
from .arrays import ParticleArrays
from .flow import boundary_kinds, depth, friction_velocity_estimate, wall_normal

if TYPE_CHECKING:
    from .models import Scene

__all__ = ["SceneShields", "scene_shields"]

_AXES = "xyz"


@dataclass(frozen=True)
class SceneShields:
    """The Shields number a scene sets and what it is made of (SI units; module doc)."""

    theta: float
    critical: float  # theta_c, Soulsby & Whitehouse (1997) at d_star
    d_star: float
    u_tau: float  # m/s, the drive's estimate
    u_tau_from: str  # "drive" (sqrt(G d)), "Dean's correlation" (a bulk-velocity drive) or plane Poiseuille
    crest: float  # k, m above the bottom face
    bed_level: float  # y_b = 0.84 k, m above the bottom face
    depth: float  # d, m
    diameter: float  # D, m
    density_ratio: float  # s
    g: float  # |gravity|, m/s2
    laminar: bool = False  # the stress is plane Poiseuille's over the clear fluid (a laminar flow rate over a bed)

    @property
    def ratio(self) -> float:
        """theta / theta_c."""
        return self.theta / self.critical


LAMINAR_FLOW_RATE_REYNOLDS = 1000.0
"""A laminar scene with a bulk-velocity drive below this Re = U_b H / nu takes its bed stress from plane
Poiseuille flow over the clear fluid (the viscous bed-load cases run at 0.3-0.4)."""


def scene_shields(scene: Scene, particles: ParticleArrays) -> SceneShields | None:
    """The Shields number ``scene`` sets with ``particles`` (module doc), or None."""
    normal = wall_normal(boundary_kinds(scene))
    u_tau, d = friction_velocity_estimate(scene), depth(scene)
    if normal is None or u_tau is None or d is None or particles.count == 0:
        return None
    axis, walls = normal
    if f"{_AXES[axis]}min" not in walls:  # the bed rests on the bottom face
        return None
    g = float(np.linalg.norm(scene.gravity))
    diameter = particles.reference_diameter()
    density_ratio = particles.reference_density() / float(scene.fluid.density)
    crest = float((particles.position[:, axis] + particles.radius).max() - scene.domain.min[axis])
    bed_level = BED_LEVEL_OVER_CREST * crest
    drive = scene.flow.drive
    u_tau_from = "Dean's correlation" if drive is not None and drive.kind == "bulk_velocity" else "drive"
    nu = float(scene.fluid.kinematic_viscosity)
    height = float(scene.domain.max[axis] - scene.domain.min[axis])
    clear = height - crest
    laminar = (drive is not None and drive.kind == "bulk_velocity" and scene.solver.turbulence == "laminar"
               and clear > 0 and drive.velocity * height / nu < LAMINAR_FLOW_RATE_REYNOLDS)
    if laminar:
        # A laminar flow rate over a bed (the viscous bed load of REFERENCE.md section 6): plane
        # Poiseuille over the clear fluid h_f above the crest, the whole flow rate q = U_b H through
        # it, stress 6 mu q / h_f^2 under a no-slip lid (3 mu q / h_f^2 under a slip one), on the bed
        # itself (no 1 - y_b/d): theta = (6 Re_b / Ga^2)(D / h_f)^2 with Re_b = q / nu
        lid = 6.0 if len(walls) == 2 else 3.0
        u_tau = math.sqrt(lid * nu * drive.velocity * height / clear**2)
        bed_level, d, u_tau_from = crest, height, "plane Poiseuille over the clear fluid (laminar)"
        theta = u_tau**2 / ((density_ratio - 1.0) * g * diameter)
    else:
        theta = shields_number(u_tau, bed_level, d, density_ratio, g, diameter)
    if not (np.isfinite(theta) and theta > 0 and bed_level < d):
        return None
    d_star = dimensionless_grain_size(diameter, density_ratio, g, nu)
    return SceneShields(
        theta=theta, critical=critical_shields_number(d_star), d_star=d_star, u_tau=u_tau,
        u_tau_from=u_tau_from,
        crest=crest, bed_level=bed_level, depth=float(d), diameter=diameter, density_ratio=density_ratio, g=g,
        laminar=laminar,
    )
