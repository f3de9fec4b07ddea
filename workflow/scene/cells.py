"""A mesh given by its cell counts (``mesh.cells``): channels, and periodic boxes of spheres.

``mesh.cells_per_diameter`` grades the mesh around the spheres (workflow/mesh.py);
``mesh.cells: [nx, ny, nz]`` instead cuts the domain evenly, and along the
wall-normal axis of a channel (workflow/scene/flow.py, ``wall_normal``) may
stretch the cells towards the no-slip walls by ``mesh.wall_stretching``.
Spheres need cubic uniform cells around them (the IBM lattice): with
``mesh.cells`` the whole domain is then the uniform box, so the cells must be
cubes and unstretched. A scene without spheres has no uniform box at all (the
IBM library is told so: ``uniformBox no``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..errors import SceneError
from ..mesh import AxisGrading, stretched_axis
from .arrays import ParticleArrays
from .flow import boundary_kinds, bulk_velocity_estimate, wall_normal
from .messages import _fmt

if TYPE_CHECKING:
    from .models import Scene

__all__ = ["check_cells_mesh", "cells_mesh", "flow_speed_scale", "CellsMesh"]

_AXES = "xyz"
_CUBE_TOLERANCE = 1e-9  # relative: cells this close in size are cubes


class CellsMesh:
    """The mesh of ``mesh.cells``: its grading, the smallest cell and the uniform box (or none)."""

    def __init__(self, grading: tuple[AxisGrading, AxisGrading, AxisGrading], cell_size: float,
                 box: tuple[np.ndarray, np.ndarray], uniform_box: bool) -> None:
        self.grading, self.cell_size, self.box, self.uniform_box = grading, cell_size, box, uniform_box


def check_cells_mesh(scene: Scene) -> None:
    """What can be judged of ``mesh.cells`` before the spheres are built."""
    mesh, kinds = scene.mesh, boundary_kinds(scene)
    normal = wall_normal(kinds)
    if mesh.wall_stretching != 1:
        if normal is None:
            raise SceneError(
                f"mesh.wall_stretching: got {_fmt(mesh.wall_stretching)}; accepted: 1 when no axis "
                "has a no-slip wall facing a wall or a slip lid (nothing to stretch towards)"
            )
        axis, walls = normal
        if len(walls) == 2 and mesh.cells[axis] % 2:
            raise SceneError(
                f"mesh.cells: got {_fmt(list(mesh.cells))}; accepted: an even count along {_AXES[axis]} "
                f"with mesh.wall_stretching between two walls (two mirrored halves)"
            )
    cells = math.prod(mesh.cells)
    if cells > 2**31 - 1:
        raise SceneError(
            f"mesh.cells: got {_fmt(list(mesh.cells))}, {cells} cells; accepted: at most 2^31 - 1 cells"
        )


def cells_mesh(scene: Scene, particles: ParticleArrays) -> CellsMesh:
    """The grading of ``mesh.cells``; refuses spheres on cells that are not uniform cubes."""
    mesh, domain = scene.mesh, scene.domain
    kinds = boundary_kinds(scene)
    normal = wall_normal(kinds)
    grading = []
    for axis in range(3):
        lo, hi, n = domain.min[axis], domain.max[axis], mesh.cells[axis]
        ratio, wall_lo, wall_hi = 1.0, False, False
        if normal is not None and normal[0] == axis:
            ratio = mesh.wall_stretching
            wall_lo = f"{_AXES[axis]}min" in normal[1]
            wall_hi = f"{_AXES[axis]}max" in normal[1]
        grading.append(stretched_axis(lo, hi, n, ratio, wall_lo, wall_hi))
    sizes = np.subtract(domain.max, domain.min) / np.asarray(mesh.cells, dtype=float)
    smallest = min(float(g.cell_sizes.min()) for g in grading)
    lo = np.asarray(domain.min, dtype=float)
    if particles.count == 0:
        return CellsMesh(tuple(grading), smallest, (lo, lo + smallest), uniform_box=False)  # type: ignore[arg-type]
    if mesh.wall_stretching != 1 or float(np.ptp(sizes)) > _CUBE_TOLERANCE * float(sizes.max()):
        raise SceneError(
            f"mesh.cells: got {_fmt(list(mesh.cells))}, cells of {_fmt([float(s) for s in sizes])} m; "
            "accepted: with spheres, cubic cells (domain lengths over cells equal on every axis) and "
            "mesh.wall_stretching 1: the immersed boundary needs uniform cubes around every sphere"
        )
    h = float(sizes[0])
    per_diameter = float(particles.diameter.min()) / h
    if per_diameter < 6 - 1e-9:
        raise SceneError(
            f"mesh.cells: got {_fmt(list(mesh.cells))}, {per_diameter:.3g} cells across the smallest "
            "sphere; accepted: at least 6 cells per diameter (the IBM kernel)"
        )
    hi = np.asarray(domain.max, dtype=float)
    return CellsMesh(tuple(grading), h, (lo, hi), uniform_box=True)  # type: ignore[arg-type]


def flow_speed_scale(scene: Scene, particles: ParticleArrays) -> float:
    """The flow's own velocity scale (m/s) for the time step, 0 without a drive:
    1.5 times the bulk velocity the drive gives (the laminar peak over the mean), or the
    turbulent start's if faster, plus the start's perturbations; in a box with no wall, the Stokes slip that balances the
    drive on the spheres (G V / (N 3 pi nu D); an upper bound, the drag only rises above Stokes')."""
    drive = scene.flow.drive
    if drive is None:
        return 0.0
    bulk = bulk_velocity_estimate(scene)
    initial = scene.flow.initial
    amplitude = initial.amplitude if initial.kind == "turbulent" else 0.0
    if bulk is not None and initial.kind == "turbulent" and initial.bulk_velocity is not None:
        bulk = max(bulk, float(initial.bulk_velocity))  # a faster start sets the first steps
    if bulk is not None:
        return bulk * (1.5 + amplitude)
    if particles.count == 0:
        raise SceneError(
            f"flow.drive: got {drive.kind}; accepted: null in a box with neither a no-slip wall nor a "
            "sphere (nothing resists the drive: the flow would accelerate without end)"
        )
    volume = float(np.prod(np.subtract(scene.domain.max, scene.domain.min)))
    nu = scene.fluid.kinematic_viscosity
    return drive.gradient * volume / (particles.count * 3 * math.pi * nu * float(particles.diameter.mean()))
