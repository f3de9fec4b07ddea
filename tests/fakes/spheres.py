"""A scene with several spheres, until the scene itself holds a list of particles.

``SceneWithSpheres(scene, positions)`` is ``scene`` with its ``particle_list()``
replaced: the scene's own particle repeated at ``positions`` (ids 0, 1, ...),
everything else the scene's. Used by tests/test_system_spheres.py and
benchmarks/ibm_markers.py; give the scene a ``mesh.refined_box`` that holds
every sphere (its derived numbers see only the first).
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["SceneWithSpheres"]


class SceneWithSpheres:
    def __init__(self, scene, positions):
        self._scene = scene
        base = scene.particle_list()[0]
        self._particles = [
            dataclasses.replace(base, id=i, position=np.array(p, dtype=float)) for i, p in enumerate(positions)
        ]

    def __getattr__(self, name):
        return getattr(self._scene, name)

    def particle_list(self):
        return list(self._particles)
