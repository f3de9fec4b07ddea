"""The records that cross the wire: particle states one way, hydrodynamic forces back.

``ParticleStates`` travels coupler → fluid in ``STATES(n)`` (and YADE →
coupler); ``HydroForces`` comes back in ``FORCES(n)`` (``docs/wire-format.md``).
Both hold one row per particle, in the same order, as numpy columns in SI
units; the codec packs them into structured arrays in one vectorised copy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FLAG_FIXED", "ParticleStates", "HydroForces"]

FLAG_FIXED = 1
"""Bit 0 of ``ParticleStates.flags``: the particle never moves."""


def _column(values: object, dtype: type, name: str, count: int | None) -> np.ndarray:
    array = np.ascontiguousarray(values, dtype=dtype)
    if array.ndim != 1 or (count is not None and array.shape[0] != count):
        raise ValueError(f"{name}: expected shape ({count},), got {array.shape}")
    return array


def _vectors(values: object, name: str, count: int) -> np.ndarray:
    array = np.ascontiguousarray(values, dtype=np.float64)
    if array.shape != (count, 3):
        raise ValueError(f"{name}: expected shape ({count}, 3), got {array.shape}")
    return array


@dataclass
class ParticleStates:
    """Kinematic state of every particle at one instant (SI units).

    ``id`` int64 (n,); ``flags`` uint32 (n,), bit 0 ``FLAG_FIXED``;
    ``radius`` m (n,); ``position`` m, ``velocity`` m/s,
    ``angular_velocity`` rad/s, each (n, 3).
    """

    id: np.ndarray
    flags: np.ndarray
    radius: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray

    def __post_init__(self) -> None:
        self.id = _column(self.id, np.int64, "id", None)
        count = self.id.shape[0]
        self.flags = _column(self.flags, np.uint32, "flags", count)
        self.radius = _column(self.radius, np.float64, "radius", count)
        self.position = _vectors(self.position, "position", count)
        self.velocity = _vectors(self.velocity, "velocity", count)
        self.angular_velocity = _vectors(self.angular_velocity, "angular_velocity", count)

    def __len__(self) -> int:
        return self.id.shape[0]

    @property
    def fixed(self) -> np.ndarray:
        """Boolean (n,): the particles flagged ``FLAG_FIXED``."""
        return (self.flags & FLAG_FIXED) != 0


@dataclass
class HydroForces:
    """Hydrodynamic load on every particle over one fluid step (SI units).

    ``id`` int64 (n,); ``force`` N and ``torque`` N m about the particle
    centre, each (n, 3), fluid density included, no gravity or buoyancy;
    ``slip_rms`` m/s (n,): RMS of the velocity the forcing failed to impose;
    ``probe_velocity`` m/s (n, 3): the fluid velocity at each particle's probe
    point (``ibm.probe_offset``) at the end of the step, NaN where it was not
    sampled (outside the domain or the uniform cells; None gives all NaN).
    ``courant``: the fluid's largest cell Courant number of the step (from
    the ``FORCES`` header; 0 when not known), which the adaptive step follows.
    """

    id: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    slip_rms: np.ndarray
    probe_velocity: np.ndarray | None = None
    courant: float = 0.0

    def __post_init__(self) -> None:
        self.id = _column(self.id, np.int64, "id", None)
        count = self.id.shape[0]
        self.force = _vectors(self.force, "force", count)
        self.torque = _vectors(self.torque, "torque", count)
        self.slip_rms = _column(self.slip_rms, np.float64, "slip_rms", count)
        if self.probe_velocity is None:
            self.probe_velocity = np.full((count, 3), np.nan)
        self.probe_velocity = _vectors(self.probe_velocity, "probe_velocity", count)
        self.courant = float(self.courant)

    def __len__(self) -> int:
        return self.id.shape[0]

    @classmethod
    def zeros(cls, ids: np.ndarray) -> HydroForces:
        """No load on the particles ``ids`` (and no probe sample: NaN)."""
        count = len(ids)
        return cls(ids, np.zeros((count, 3)), np.zeros((count, 3)), np.zeros(count))
