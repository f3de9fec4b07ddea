"""The coupler's part of a checkpoint: ``coupler.json`` (counters) and ``states.npz`` (the next STATES).

At the end of fluid step n the coupler holds, besides the programs' own state,
the step counter and clock (n, t(n), dt(n), and what the next step is chosen
from: FORCES(n)'s Courant number and the particles' surface speed), the adaptive step's extremes so far, the rows of
``particles.h5`` and the ``.vtp`` files written, the output intervals, and the
particle states it sends in ``STATES(n + 1)``. ``save`` writes them into a
checkpoint being built, ``load`` reads them back, exactly (JSON floats by
``repr``, the states as ``.npy`` arrays).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from workflow.exchange import ParticleStates

__all__ = ["COUPLER_FILE", "STATES_FILE", "CouplerState", "save", "load"]

COUPLER_FILE = "coupler.json"
STATES_FILE = "states.npz"
_FIELDS = ("id", "flags", "radius", "position", "velocity", "angular_velocity")


@dataclass
class CouplerState:
    step: int
    time: float
    dt: float
    courant: float
    """FORCES(n)'s Courant number and the particles' surface speed: what step n + 1 is chosen from."""
    speed: float
    rows: int
    vtp: list = field(default_factory=list)
    output_every: int = 1
    vtp_every: int = 1
    dt_min: float | None = None
    dt_max: float | None = None
    n_procs: int = 1
    fluid: str = ""
    particle_participant: str = ""


def save(directory: Path, state: CouplerState, next_states: ParticleStates) -> None:
    directory = Path(directory)
    (directory / COUPLER_FILE).write_text(json.dumps(asdict(state), indent=1) + "\n", encoding="utf-8")
    np.savez(directory / STATES_FILE, **{name: np.asarray(getattr(next_states, name)) for name in _FIELDS})


def load(directory: Path) -> tuple[CouplerState, ParticleStates]:
    directory = Path(directory)
    raw = json.loads((directory / COUPLER_FILE).read_text(encoding="utf-8"))
    state = CouplerState(**raw)
    with np.load(directory / STATES_FILE) as arrays:
        states = ParticleStates(**{name: arrays[name] for name in _FIELDS})
    return state, states
