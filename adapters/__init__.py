"""Participants of a coupled run, one module per external code, all behind the
interfaces of ``adapters.base``:

- ``adapters.openfoam.OpenFOAMFluid``: pimpleFoam with the entrainIBM fv::option;
- ``adapters.prescribed.PrescribedMotion``: particles that move as the scene says;
- ``adapters.yade.YadeParticipant``: particles that YADE moves.

The records they exchange (``ParticleStates``, ``HydroForces``) live in the
leaf package ``workflow.exchange``.
"""

from adapters.base import FluidParticipant, ParticleParticipant
from adapters.openfoam import OpenFOAMFluid
from adapters.prescribed import PrescribedMotion
from adapters.yade import YadeParticipant

__all__ = [
    "FluidParticipant",
    "OpenFOAMFluid",
    "ParticleParticipant",
    "PrescribedMotion",
    "YadeParticipant",
]
