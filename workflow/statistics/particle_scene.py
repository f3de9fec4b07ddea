"""The scene's numbers the particle-phase statistics need, in one frozen record.

:class:`ParticleScene` holds plain numbers and arrays (no pydantic model), so
the statistics can be fed a run's scene (:meth:`ParticleScene.of_scene`) or
synthetic numbers alike.

Axes. entrain's channels flow along +x (``streamwise`` 0), span y and have the
bed at the bottom of the wall-normal axis ``axis`` (default z, 2: "up" is +z,
against gravity). The reference study (Ji et al. 2013) names the wall-normal
axis y and the span z: its y/d is our wall-normal coordinate over the depth,
its v' our w' (the velocity along ``axis``), its lift the force along
+``axis``. Heights are measured from ``domain_min[axis]``, the bottom face
on which the bed rests (the study's y = 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from workflow.scene.flow import friction_velocity_estimate

if TYPE_CHECKING:
    from workflow.scene import Scene

__all__ = ["ParticleScene"]


@dataclass(frozen=True)
class ParticleScene:
    """The numbers of a scene the particle statistics use (SI units).

    ``particle_density`` is one density per sphere (or one for all), used where
    the history carries none; ``diameter`` the reference D (slot height,
    Phi, the cluster distance); ``u_tau`` the friction velocity (None: not
    known; the entrainment threshold then needs an explicit speed);
    ``probe_offset`` the probe point from each centre in its diameters
    (``ibm.probe_offset``).
    """

    fluid_density: float
    particle_density: np.ndarray | float
    gravity: np.ndarray
    domain_min: np.ndarray
    domain_max: np.ndarray
    periodic: np.ndarray
    diameter: float
    u_tau: float | None = None
    axis: int = 2
    streamwise: int = 0
    probe_offset: np.ndarray = field(default_factory=lambda: np.array([-0.75, 0.0, 0.65]))

    def __post_init__(self) -> None:
        for name in ("gravity", "domain_min", "domain_max", "probe_offset"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float).reshape(3))
        object.__setattr__(self, "periodic", np.asarray(self.periodic, dtype=bool).reshape(3))
        if self.axis not in (0, 1, 2) or self.streamwise not in (0, 1, 2) or self.axis == self.streamwise:
            raise ValueError(
                f"axis: got axis {self.axis}, streamwise {self.streamwise}; accepted: two different axes of 0, 1, 2"
            )
        if not (np.isfinite(self.diameter) and self.diameter > 0):
            raise ValueError(f"diameter: got {self.diameter}; accepted: a diameter > 0, m")

    @property
    def lengths(self) -> np.ndarray:
        return self.domain_max - self.domain_min

    @property
    def depth(self) -> float:
        """The domain's length along the wall-normal axis, m (the study's d)."""
        return float(self.lengths[self.axis])

    @property
    def plane_area(self) -> float:
        """The area of the plane normal to the wall-normal axis, m² (L_x L_y)."""
        return float(np.prod(np.delete(self.lengths, self.axis)))

    @property
    def span(self) -> int:
        return 3 - self.axis - self.streamwise

    @property
    def g(self) -> float:
        """|gravity|, m/s²."""
        return float(np.linalg.norm(self.gravity))

    @classmethod
    def of_scene(cls, scene: Scene, u_tau: float | None = None) -> ParticleScene:
        """The numbers of ``scene``. The wall-normal axis is the channel's (``workflow.scene.flow.wall_normal``),
        else the axis gravity lies along, else z; D the mean diameter of the free spheres (of all
        without free ones); u_tau the given one, else the drive's estimate (sqrt(G d), or Dean's
        correlation for a bulk-velocity drive; None without a drive). ValueError in one line for a
        scene without spheres."""

        particles = scene.derived.particles
        if particles.count == 0:
            raise ValueError("particles: got none; accepted: a scene with spheres (the particle statistics need some)")
        normal = scene.derived.wall_normal
        gravity = np.asarray(scene.gravity, dtype=float)
        if normal is not None:
            axis = normal[0]
        elif np.count_nonzero(gravity) == 1:
            axis = int(np.flatnonzero(gravity)[0])
        else:
            axis = 2
        return cls(
            fluid_density=float(scene.fluid.density),
            particle_density=np.asarray(particles.density, dtype=float),
            gravity=gravity,
            domain_min=np.asarray(scene.domain.min, dtype=float),
            domain_max=np.asarray(scene.domain.max, dtype=float),
            periodic=np.asarray(scene.domain.periodic, dtype=bool),
            diameter=scene.derived.reference_diameter,
            u_tau=u_tau if u_tau is not None else friction_velocity_estimate(scene),
            axis=axis,
            streamwise=0 if axis != 0 else 1,
            probe_offset=np.asarray(scene.ibm.probe_offset, dtype=float),
        )

    def densities(self, history: dict | None, count: int) -> np.ndarray:
        """One particle density per sphere: the history's ``density`` if it has one, else this scene's."""
        if history is not None and "density" in history:
            return np.asarray(history["density"], dtype=float).reshape(count)
        return np.broadcast_to(np.asarray(self.particle_density, dtype=float), (count,)).copy()
