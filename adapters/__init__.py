"""Participants of a coupled run, one module per external code, all behind the
interfaces of ``adapters.base``:

- ``adapters.openfoam.OpenFOAMFluid``: pimpleFoam with the entrainIBM fv::option;
- ``adapters.prescribed.PrescribedMotion``: particles that move as the scene says;
- ``adapters.yade.YadeParticipant``: particles that YADE moves.

``OpenFOAMFluid`` and ``YadeParticipant`` are imported on first use: they pull
in the transport and wire modules, which themselves import ``adapters.base``.
"""

from adapters.base import (
    FLAG_FIXED,
    FluidParticipant,
    HydroForces,
    ParticleParticipant,
    ParticleStates,
)
from adapters.prescribed import PrescribedMotion

__all__ = [
    "FLAG_FIXED",
    "FluidParticipant",
    "HydroForces",
    "OpenFOAMFluid",
    "ParticleParticipant",
    "ParticleStates",
    "PrescribedMotion",
    "YadeParticipant",
]


def __getattr__(name: str) -> object:
    if name == "OpenFOAMFluid":
        from adapters.openfoam import OpenFOAMFluid

        return OpenFOAMFluid
    if name == "YadeParticipant":
        from adapters.yade import YadeParticipant

        return YadeParticipant
    raise AttributeError(f"module 'adapters' has no attribute {name!r}")
