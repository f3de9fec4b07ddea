"""The coupler's part of a checkpoint: ``coupler.json`` (counters) and ``states.npz`` (the next STATES).

At the end of fluid step n the coupler holds, besides the programs' own state,
the step counter and clock (n, t(n), dt(n), and what the next step is chosen
from: FORCES(n)'s Courant number and the particles' surface speed), the adaptive step's extremes so far, the rows of
``particles.h5`` and the ``.vtp`` files written, the output intervals, and the
particle states it sends in ``STATES(n + 1)``. ``save`` writes them into a
checkpoint being built, ``load`` reads them back, exactly (JSON floats by
``repr``, the states as ``.npy`` arrays), through ``workflow.safe_read`` and
judged before use: every key of ``CouplerState`` present, of its type and in
its range (``state_from``), the states' arrays of their kinds and shapes for
the checkpoint's ``count`` spheres and finite (``states_from``). A refusal is
an ``UnreadableFile`` naming the file and the key.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from workflow.exchange import ParticleStates
from workflow.safe_read import UnreadableFile, load_npz, read_json, shown

__all__ = ["COUPLER_FILE", "STATES_FILE", "CouplerState", "save", "load", "state_from", "states_from"]

COUPLER_FILE = "coupler.json"
STATES_FILE = "states.npz"
_FIELDS = ("id", "flags", "radius", "position", "velocity", "angular_velocity")
COUPLER_MAX_BYTES = 64 << 20
"""coupler.json: ~100 bytes a .vtp file listed; 64 MiB is half a million of them."""
MAX_RANKS = 1 << 16
"""The most MPI ranks a checkpoint may name (its fluid folders are judged one per rank)."""
_VTP_FILE = re.compile(r"particles/particles_\d{8,}\.vtp")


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


def load(directory: Path, count: int | None = None) -> tuple[CouplerState, ParticleStates]:
    """The counters and next states of the checkpoint in ``directory``, judged (``count``: the
    spheres of the checkpoint's scene; None takes the states' own). ``UnreadableFile`` if not."""
    directory = Path(directory)
    path = directory / COUPLER_FILE
    state = state_from(read_json(path, COUPLER_FILE, COUPLER_MAX_BYTES, "a checkpoint's coupler.json"), path)
    states_path = directory / STATES_FILE
    limit = max(1 << 20, 256 * (count or 0) + (1 << 16))  # ~100 bytes a sphere, and the zip's own
    arrays = load_npz(states_path, STATES_FILE, limit, _FIELDS, "a checkpoint's states.npz")
    return state, states_from(arrays, states_path, count)


class _Said(str):
    """A description of what was found (shown as it is, not quoted as a value)."""


def _refuse(path: Path, key: str, value: Any, accepted: str) -> UnreadableFile:
    text = str(value) if isinstance(value, _Said) else shown(value) if isinstance(value, str) else repr(value)
    if len(text) > 80:
        text = text[:80] + "..."
    return UnreadableFile(f"{path.name} {key}: got {text}; accepted: {accepted}")


def _number(raw: dict, key: str, path: Path, *, positive: bool = False, optional: bool = False) -> float | None:
    value = raw[key]
    if value is None and optional:
        return None
    if type(value) not in (int, float) or not math.isfinite(value) or value < 0 or (positive and value == 0):
        raise _refuse(path, key, value, ("a finite number > 0" if positive else "a finite number >= 0")
                      + (", or null" if optional else ""))
    return float(value)


def _count(raw: dict, key: str, path: Path, least: int, most: int | None = None) -> int:
    value = raw[key]
    if type(value) is not int or value < least or (most is not None and value > most):
        raise _refuse(path, key, value, f"an integer of at least {least}" if most is None
                      else f"an integer from {least} to {most}")
    return value


def state_from(raw: dict, path: Path) -> CouplerState:
    """A ``CouplerState`` from coupler.json's object, every key of its type and range."""
    names = [f.name for f in fields(CouplerState)]
    missing = [n for n in names if n not in raw]
    unknown = sorted(set(raw) - set(names), key=str)
    if missing or unknown:
        key = missing[0] if missing else unknown[0]
        raise _refuse(path, key, _Said("nothing (missing)" if missing else "an unknown key"), "the keys " + ", ".join(names))
    step = _count(raw, "step", path, 1)
    rows = _count(raw, "rows", path, 0)
    if rows > step:
        raise _refuse(path, "rows", rows, f"at most the step, {step}")
    vtp = raw["vtp"]
    if not isinstance(vtp, list) or len(vtp) > step:
        raise _refuse(path, "vtp", _Said(f"a {type(vtp).__name__}" if not isinstance(vtp, list) else f"{len(vtp)} entries"),
                      f"a list of at most {step} [time, file] pairs")
    time_s = _number(raw, "time", path)
    for index, entry in enumerate(vtp):
        if (not isinstance(entry, list) or len(entry) != 2 or type(entry[0]) not in (int, float)
                or not math.isfinite(entry[0]) or not 0 <= entry[0] <= time_s
                or not isinstance(entry[1], str) or _VTP_FILE.fullmatch(entry[1]) is None):
            raise _refuse(path, f"vtp.{index}", entry,
                          "[time up to the checkpoint's, 'particles/particles_<step>.vtp']")
    for key in ("fluid", "particle_participant"):
        if not isinstance(raw[key], str) or not raw[key]:
            raise _refuse(path, key, raw[key], "a participant's name")
    dt_min = _number(raw, "dt_min", path, positive=True, optional=True)
    dt_max = _number(raw, "dt_max", path, positive=True, optional=True)
    if (dt_min is None) != (dt_max is None) or (dt_min is not None and dt_min > dt_max):
        raise _refuse(path, "dt_min", dt_min, f"null with dt_max null, or at most dt_max ({dt_max!r})")
    return CouplerState(
        step=step, time=time_s, dt=_number(raw, "dt", path, positive=True),
        courant=_number(raw, "courant", path), speed=_number(raw, "speed", path), rows=rows,
        vtp=[[float(t), f] for t, f in vtp], output_every=_count(raw, "output_every", path, 1),
        vtp_every=_count(raw, "vtp_every", path, 1), dt_min=dt_min, dt_max=dt_max,
        n_procs=_count(raw, "n_procs", path, 1, MAX_RANKS), fluid=raw["fluid"], particle_participant=raw["particle_participant"],
    )


def states_from(arrays: dict[str, np.ndarray], path: Path, count: int | None = None) -> ParticleStates:
    """``ParticleStates`` from states.npz's arrays: ids and flags integers, radii finite and
    positive, vectors finite, all of one length (``count`` when given)."""
    ids = arrays["id"]
    count = ids.shape[0] if count is None and ids.ndim == 1 else count
    for name in _FIELDS:
        value = arrays[name]
        shape = (count, 3) if name in ("position", "velocity", "angular_velocity") else (count,)
        kind = "iu" if name in ("id", "flags") else "f"
        if value.shape != shape or value.dtype.kind not in kind:
            raise _refuse(path, name, _Said(f"{value.dtype} {value.shape}"),
                          f"{'integers' if kind == 'iu' else 'floats'} of the shape {shape}")
        if kind == "f" and not np.isfinite(value).all():
            raise _refuse(path, name, _Said("a value that is not finite"), "finite values")
    if ((arrays["flags"] < 0) | (arrays["flags"] > np.iinfo(np.uint32).max)).any():
        raise _refuse(path, "flags", _Said("a value outside 32 bits"), "unsigned 32-bit flags")
    if (arrays["radius"] <= 0).any():
        raise _refuse(path, "radius", _Said("a radius <= 0"), "positive radii")
    return ParticleStates(**{name: arrays[name] for name in _FIELDS})
