"""The grid in wall units: what `entrain check` says of a channel's resolution.

With a drive and a no-slip wall the friction velocity is known before the run
(workflow/scene/flow.py, ``friction_velocity_estimate``), so the cells can be
measured in viscous lengths nu / u_tau: streamwise, spanwise, and the first
cell at the wall along the wall-normal axis. A scene with ``solver.turbulence:
laminar`` whose friction Reynolds number is turbulent is a DNS, and a DNS must
resolve the smallest eddies: on a second-order finite-volume grid about
dx+ <= 12, dz+ (spanwise) <= 7 and a first cell of at most 2 at the wall (the
target study ran 6.25 in all directions, REFERENCE.md section 1; Moin &
Mahesh 1998, Annu. Rev. Fluid Mech. 30, for spectral grids about 10 and 5).
Below Re_tau = 100 a channel stays laminar and nothing is said. A wall-resolved
LES (``solver.turbulence: les``; the wall is resolved, no wall model) is coarser but
has limits too: about dx+ <= 100, dz+ <= 40 and a first cell of at most 2 at the
wall (Piomelli & Chasnov 1996; Georgiadis, Rizzetta & Fureby 2010, AIAA J. 48,
give 50-150, 15-40 and < 1-2); beyond them `entrain check` says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from .flow import boundary_kinds, depth, friction_velocity_estimate, wall_normal

if TYPE_CHECKING:
    from .derived import Derived
    from .models import Scene

__all__ = ["WallUnits", "wall_units", "DNS_LIMITS", "LES_LIMITS", "TURBULENT_RE_TAU"]

# (streamwise, spanwise, first cell at the wall) of a resolved DNS, in wall units
DNS_LIMITS = (12.0, 7.0, 2.0)
LES_LIMITS = (100.0, 40.0, 2.0)  # the same, of a wall-resolved LES
TURBULENT_RE_TAU = 100.0  # below it a channel relaminarises (Re_tau ~ 60-80 is the lowest sustained)
_AXES = "xyz"


@dataclass(frozen=True)
class WallUnits:
    friction_velocity: float  # m/s, the estimate of the drive
    re_tau: float  # u_tau depth / nu
    wall_axis: int  # the wall-normal axis
    span_axis: int
    dx_plus: float  # streamwise (x) cell, largest
    span_plus: float  # spanwise cell, largest
    wall_plus: float  # the first cell at the wall, along the wall-normal axis
    core_plus: float  # the largest cell along the wall-normal axis

    def unresolved(self, limits: tuple[float, float, float] = DNS_LIMITS) -> list[str]:
        """What a DNS (``limits``: a wall-resolved LES's, ``LES_LIMITS``) on this grid misses
        (empty: resolved, or not turbulent)."""
        if self.re_tau < TURBULENT_RE_TAU:
            return []
        named = ((f"dx+ {self.dx_plus:.3g}", self.dx_plus, limits[0]),
                 (f"d{_AXES[self.span_axis]}+ {self.span_plus:.3g}", self.span_plus, limits[1]),
                 (f"first cell d{_AXES[self.wall_axis]}+ {self.wall_plus:.3g}", self.wall_plus, limits[2]))
        return [f"{text} > {limit:g}" for text, value, limit in named if value > limit]


def wall_units(scene: Scene, derived: Derived) -> WallUnits | None:
    """The grid in wall units, or None without a drive or a no-slip wall."""
    normal = wall_normal(boundary_kinds(scene))
    u_tau = friction_velocity_estimate(scene)
    if normal is None or u_tau is None:
        return None
    axis, walls = normal
    nu = scene.fluid.kinematic_viscosity
    plus = u_tau / nu
    span = 1 if axis == 2 else 2
    sizes = [g.cell_sizes for g in derived.grading]
    wall_sizes = sizes[axis]
    first = min(float(wall_sizes[0]) if f"{_AXES[axis]}min" in walls else float("inf"),
                float(wall_sizes[-1]) if f"{_AXES[axis]}max" in walls else float("inf"))
    return WallUnits(
        friction_velocity=u_tau,
        re_tau=u_tau * float(depth(scene)) / nu,
        wall_axis=axis,
        span_axis=span,
        dx_plus=float(sizes[0].max()) * plus,
        span_plus=float(sizes[span].max()) * plus,
        wall_plus=first * plus,
        core_plus=float(wall_sizes.max()) * plus,
    )
