"""The DEM step: the contact law's limit and the substeps of a fluid step.

Pure functions of the scene and its spheres' arrays (no derivation of their
own); workflow/scene/derived.py calls them and re-exports the public ones.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..errors import SceneError
from .arrays import ParticleArrays

if TYPE_CHECKING:
    from .models import Scene

__all__ = ["STEPS_PER_CONTACT", "MAX_DEM_STEPS", "MAX_CONTACT_OVERLAP", "impact_speed_bound", "dem_step_limit",
           "dem_steps", "check_contact_softness", "shortest_yade_period"]

STEPS_PER_CONTACT = 20
"""A DEM step resolves a contact with at least this many steps (REFERENCE.md section 8)."""
MAX_DEM_STEPS = 10**10
"""DEM steps in one run."""
MAX_CONTACT_OVERLAP = 0.5
"""A linear contact lets two spheres that meet at the scene's speed overlap by at most this
fraction of the smaller radius (beyond it the DEM's spheres pass half through each other while
the fluid sees them whole: the contact time is wrong, not the grains)."""


def shortest_yade_period(largest_diameter: float, smallest_diameter: float) -> float:
    """The length a periodic axis of YADE's cell must exceed, m: twice a sphere's bounding box.

    YADE's ``InsertionSortCollider`` (verletDist -0.5: each box reaches 0.5 of the smallest
    radius beyond its sphere) finds a pair across a periodic face only while every box is under
    half the cell; ``allowBiggerThanPeriod``, which the client's walls need, turns YADE's own
    check of that off, and the pairs go unseen: a bed settled in a cell 2.9 D wide held 26 pairs
    of spheres through each other, at 3.1 D none (``entrain bed``, 25 spheres). So each periodic
    length must exceed 2 (D_max + 0.5 D_min): 3 D for equal spheres."""
    return 2.0 * (float(largest_diameter) + 0.5 * float(smallest_diameter))


def impact_speed_bound(scene: Scene, particles: ParticleArrays) -> float:
    """An upper bound of a contact's impact speed, m/s: the scene's velocity scale, or free fall
    in vacuum over the domain's extent along gravity if that is larger."""
    g = np.asarray(scene.gravity, dtype=float)
    extent = np.asarray(scene.domain.max, dtype=float) - np.asarray(scene.domain.min, dtype=float)
    fall = math.sqrt(2.0 * float(np.abs(g) @ extent)) if g.any() else 0.0
    initial = float(np.linalg.norm(particles.initial_velocity, axis=1).max())
    speed = max(fall, initial, scene.flow.inflow_velocity or 0.0)
    return max(speed, 1e-3)


def dem_step_limit(scene: Scene, particles: ParticleArrays) -> tuple[float, str]:
    """The largest DEM step the contact law allows, s, and the reason as text.

    ``linear``: contact_time / STEPS_PER_CONTACT. ``hertz`` (REFERENCE.md section 8):
    the smaller of 0.2 dt_R, the Rayleigh time dt_R = pi R sqrt(rho / G) /
    (0.1631 nu + 0.8766), G = E / (2 (1 + nu)), and t_H / STEPS_PER_CONTACT, the Hertz
    contact time t_H = 2.87 (m*^2 / (R* Y*^2 v))^0.2 of two equal spheres (m* = m / 2,
    R* = R / 2, Y* = E / (2 (1 - nu^2))) at the impact-speed bound v (the shortest,
    since t_H falls with v). With many spheres: the smallest limit over the materials in
    use, each at the smallest radius and density among its spheres (both shorten either
    time).
    """
    found = [_material_step_limit(scene, particles, index) for index in particles.used_materials()]
    return min(found, key=lambda item: item[0])[:2]


def _limiting_material(scene: Scene, particles: ParticleArrays) -> int:
    found = [(_material_step_limit(scene, particles, i)[0], i) for i in particles.used_materials()]
    return min(found)[1]


def _material_step_limit(scene: Scene, particles: ParticleArrays, index: int) -> tuple[float, str, int]:
    material, name = particles.materials[index], particles.material_names[index]
    key = f"particles.materials.{name}"
    if material.model == "linear":
        limit = material.contact_time / STEPS_PER_CONTACT
        return limit, (
            f"contact_time / {STEPS_PER_CONTACT} = {limit:.6g} s, so that a contact of "
            f"{key}.contact_time {material.contact_time:.6g} s takes at least "
            f"{STEPS_PER_CONTACT} DEM steps"
        ), index
    mine = particles.material == index
    R, density = float(particles.radius[mine].min()), float(particles.density[mine].min())
    E, nu = material.young_modulus, material.poisson_ratio
    shear = E / (2.0 * (1.0 + nu))
    rayleigh = math.pi * R * math.sqrt(density / shear) / (0.1631 * nu + 0.8766)
    mass = density * 4.0 / 3.0 * math.pi * R**3
    v = impact_speed_bound(scene, particles)
    hertz = 2.87 * ((mass / 2) ** 2 / ((R / 2) * (E / (2 * (1 - nu**2))) ** 2 * v)) ** 0.2
    limit = min(0.2 * rayleigh, hertz / STEPS_PER_CONTACT)
    return limit, (
        f"{limit:.6g} s: the smaller of 0.2 x the Rayleigh time {rayleigh:.6g} s and the Hertz "
        f"contact time {hertz:.6g} s (at an impact speed of {v:.3g} m/s) / {STEPS_PER_CONTACT}"
    ), index


def dem_steps(scene: Scene, particles: ParticleArrays, fluid_step: float, steps: int) -> tuple[float | None, int | None]:
    """The DEM time step and the DEM steps per fluid step; (None, None) without a DEM.

    ``dem.time_step`` must divide the fluid step a whole number of times,
    ``dem.substeps`` gives that number directly, and by default it is the
    fewest steps within the contact law's limit (``dem_step_limit``). Either way
    the DEM step is at most that limit.
    """
    dem = scene.dem
    if not dem.moves_particles:
        return None, None
    limit, resolves = dem_step_limit(scene, particles)
    if dem.time_step is not None:
        ratio = fluid_step / dem.time_step
        substeps = round(ratio)
        if substeps < 1 or abs(ratio - substeps) > 1e-9 * ratio:
            raise SceneError(
                f"dem.time_step: got {dem.time_step:.6g} s; accepted: a step that divides the "
                f"fluid time step {fluid_step:.6g} s a whole number of times (the ratio is "
                f"{ratio:.6g})"
            )
        if dem.time_step > limit * (1 + 1e-12):
            raise SceneError(f"dem.time_step: got {dem.time_step:.6g} s; accepted: at most {resolves}")
    elif dem.substeps is not None:
        substeps = dem.substeps
        if fluid_step / substeps > limit * (1 + 1e-12):
            needed = math.ceil(fluid_step / limit * (1 - 1e-12))
            raise SceneError(
                f"dem.substeps: got {substeps}; accepted: at least {needed} with the fluid time "
                f"step {fluid_step:.6g} s (a DEM step of at most {resolves})"
            )
    else:
        substeps = max(1, math.ceil(fluid_step / limit * (1 - 1e-12)))
    total = substeps * steps
    if total > MAX_DEM_STEPS:
        index = _limiting_material(scene, particles)
        material, name = particles.materials[index], particles.material_names[index]
        if dem.time_step is not None:
            key, value = "dem.time_step", f"{dem.time_step:.6g} s"
        elif dem.substeps is not None:
            key, value = "dem.substeps", f"{dem.substeps}"
        elif material.model == "linear":
            key, value = f"particles.materials.{name}.contact_time", f"{material.contact_time:.6g} s"
        else:
            key, value = f"particles.materials.{name}.young_modulus", f"{material.young_modulus:.6g} Pa"
        raise SceneError(
            f"{key}: got {value}, which takes {float(total):.3g} DEM steps ({substeps} per fluid "
            f"step, {steps} fluid steps); accepted: at most {MAX_DEM_STEPS:.0e} DEM steps in a run "
            f"(a longer DEM step, or a shorter run.end_time)"
        )
    return fluid_step / substeps, substeps


def check_contact_softness(scene: Scene, particles: ParticleArrays, speed: float) -> None:
    """A linear contact stiff enough for the grains it holds, at the scene's ``speed``, m/s.

    Two spheres meeting head-on at a relative speed v on a linear spring of contact
    time t_c overlap at most v t_c / pi (the undamped half-period; damping lowers it:
    REFERENCE.md section 8's k_n). ``speed`` is the larger of the scene's velocity
    scale and the terminal settling speed of its free spheres (``Derived.speed_estimate``);
    refused when that overlap passes ``MAX_CONTACT_OVERLAP`` of the smallest radius of
    the material's spheres. ten Cate's E4 (0.02 s at 0.12 m/s): 0.10 of the radius.
    """
    if not scene.dem.moves_particles or speed <= 0.0:
        return
    for index in particles.used_materials():
        material, name = particles.materials[index], particles.material_names[index]
        if material.model != "linear":
            continue
        radius = float(particles.radius[particles.material == index].min())
        overlap = speed * material.contact_time / math.pi
        if overlap > MAX_CONTACT_OVERLAP * radius:
            longest = MAX_CONTACT_OVERLAP * radius * math.pi / speed
            raise SceneError(
                f"particles.materials.{name}.contact_time: got {material.contact_time:.6g} s, which lets two "
                f"spheres meeting at {speed:.3g} m/s overlap by {overlap / radius:.3g} of their radius "
                f"{radius:.6g} m; accepted: at most {longest:.3g} s (an overlap v t_c / pi of at most "
                f"{MAX_CONTACT_OVERLAP:g} of the radius)"
            )
