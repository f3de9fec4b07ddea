"""The particle backends (``dem.backend``): one table, read by the schema, the scene checks, the
pre-launch checks, the checkpoints and the coupler.

Each entry says what the rest of the project needs to know of a backend
without importing it: whether it moves the particles (a DEM code) or plays
the scene's motions, the Unix socket its client binds in the run directory,
the files of its part of a checkpoint, and where its participant lives
(``adapters/``; imported when a run starts, by :func:`participant_class`).
A new backend (LIGGGHTS) is a row here and a participant there.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

__all__ = ["BACKENDS", "Backend", "participant_class"]


@dataclass(frozen=True)
class Backend:
    name: str
    label: str  # the program's name in messages
    moves_particles: bool  # a DEM code moves the free spheres; else the scene's motions are played
    participant: str  # "module:Class" of its participant (``for_scene(scene, derived)``)
    socket: str | None = None  # the Unix socket its client binds in the run directory
    checkpoint_files: tuple[str, ...] = ()  # its part of a checkpoint (relative to the checkpoint)


BACKENDS: dict[str, Backend] = {backend.name: backend for backend in (
    Backend("prescribed", "the prescribed motion", False, "adapters.prescribed:PrescribedMotion"),
    Backend("yade", "YADE", True, "adapters.yade:YadeParticipant",
            socket="yade.sock", checkpoint_files=("dem/yade-scene.yade",)),
)}
"""Every backend, by the name ``dem.backend`` takes."""


def participant_class(backend: Backend) -> type:
    """The participant class of ``backend``."""
    module, _, name = backend.participant.partition(":")
    return getattr(importlib.import_module(module), name)
