"""The spheres of a scene as a struct of arrays: one array per property, one row per sphere.

Built once when the scene is loaded (workflow/scene/sources.py) and carried
in its derived numbers (``derive(scene).particles``); the coupler, the
participants and the outputs read these arrays, never a Python object per
sphere. Materials and prescribed motions are few and shared: each sphere
holds an index into ``materials`` and ``motions``.
"""

from __future__ import annotations

import builtins
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .motions import MaterialSpec, Motion

__all__ = ["ParticleArrays", "DEM_MOVED"]

DEM_MOVED = -1
"""``motion`` of a sphere that no prescribed motion moves (a DEM backend's)."""


@dataclass(frozen=True, eq=False)
class ParticleArrays:
    """Every sphere of a scene (SI units), ``count`` rows.

    ``source`` is the index of the ``particles.spheres`` entry a sphere came
    from and ``source_row`` its row within that entry (both for messages).
    """

    id: np.ndarray  # (N,) int64, 0..N-1 in source order
    position: np.ndarray  # (N, 3) centres at t = 0, m
    diameter: np.ndarray  # (N,) m
    density: np.ndarray  # (N,) kg/m3
    fixed: np.ndarray  # (N,) bool: held in place (by the prescribed motion or the DEM)
    initial_velocity: np.ndarray  # (N, 3) m/s
    material: np.ndarray  # (N,) int: index into materials
    materials: tuple[MaterialSpec, ...]
    material_names: tuple[str, ...]
    motion: np.ndarray  # (N,) int: index into motions, DEM_MOVED for none
    motions: tuple[Motion, ...]
    source: np.ndarray  # (N,) int
    source_row: np.ndarray  # (N,) int
    source_kinds: tuple[str, ...]  # per particles.spheres entry: inline, file, lattice or random

    @classmethod
    def of(
        cls,
        position: Sequence[Sequence[float]] | np.ndarray,
        diameter: Sequence[float] | np.ndarray | float,
        density: Sequence[float] | np.ndarray | float = 2650.0,
        fixed: Sequence[bool] | np.ndarray | bool = False,
        initial_velocity: np.ndarray | None = None,
        id: Sequence[int] | np.ndarray | None = None,
        material: MaterialSpec | None = None,
        motions: Sequence[Motion] | None = None,
    ) -> ParticleArrays:
        """Spheres from plain arrays (one material; ``motions``: one per sphere, the same object
        for spheres that share one, or none: DEM-moved)."""
        position = np.asarray(position, dtype=float).reshape(-1, 3)
        count = len(position)
        full = lambda value, dtype: np.broadcast_to(np.asarray(value, dtype=dtype), (count,)).copy()  # noqa: E731
        distinct: dict[int, int] = {}  # a motion object shared by spheres is kept once
        if motions is not None:
            motion = np.array([distinct.setdefault(builtins.id(m), len(distinct)) for m in motions], dtype=np.int64)
            kept = list({builtins.id(m): m for m in motions}.values())
        else:
            motion, kept = np.full(count, DEM_MOVED), []
        return cls(
            id=np.arange(count, dtype=np.int64) if id is None else np.asarray(id, dtype=np.int64),
            position=position,
            diameter=full(diameter, float),
            density=full(density, float),
            fixed=full(fixed, bool),
            initial_velocity=np.zeros((count, 3)) if initial_velocity is None
            else np.asarray(initial_velocity, dtype=float).reshape(count, 3),
            material=np.zeros(count, dtype=np.int64),
            materials=(material or MaterialSpec(),),
            material_names=("default",),
            motion=motion,
            motions=tuple(kept),
            source=np.zeros(count, dtype=np.int64),
            source_row=np.arange(count, dtype=np.int64),
            source_kinds=("inline",),
        )

    @property
    def count(self) -> int:
        return len(self.id)

    @property
    def radius(self) -> np.ndarray:
        return 0.5 * self.diameter

    @property
    def free(self) -> np.ndarray:
        return ~self.fixed

    def volume(self) -> np.ndarray:
        return np.pi / 6.0 * self.diameter**3

    @property
    def mobile(self) -> np.ndarray:
        """The spheres the sediment statistics take: the free ones, or all where none is free."""
        return self.free if self.free.any() else np.ones(self.count, dtype=bool)

    def reference_diameter(self) -> float:
        """D of the statistics and the Shields number: the mean diameter of the mobile spheres, m (0 without
        spheres)."""
        return float(self.diameter[self.mobile].mean()) if self.count else 0.0

    def reference_density(self) -> float:
        """The mobile spheres' density, volume-weighted, kg/m3 (0 without spheres)."""
        if not self.count:
            return 0.0
        volume = self.volume()[self.mobile]
        return float(volume @ self.density[self.mobile] / volume.sum())

    def used_materials(self) -> list[int]:
        """Indices of the materials some sphere has."""
        return sorted(set(np.unique(self.material).tolist()))

    def name(self, index: int) -> str:
        """How a message names sphere ``index``: ``particles.spheres[2] (lattice, sphere 5 of it; id 17)``."""
        source = int(self.source[index])
        kind = self.source_kinds[source]
        if kind == "inline":
            return f"particles.spheres[{source}] (id {int(self.id[index])})"
        return f"particles.spheres[{source}] ({kind} sphere {int(self.source_row[index])}; id {int(self.id[index])})"

    def key(self, index: int, field: str) -> str:
        """The scene key of sphere ``index``'s ``field``, with where in its source it is."""
        source = int(self.source[index])
        if self.source_kinds[source] == "inline":
            return f"particles.spheres[{source}].{field}"
        return f"particles.spheres[{source}].{field} ({self.source_kinds[source]} sphere {int(self.source_row[index])})"
