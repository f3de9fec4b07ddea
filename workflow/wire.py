"""Encode and decode the coupling messages of ``docs/wire-format.md`` (version 1).

A message is a 40-byte header and a payload. Records are numpy structured
arrays with explicit little-endian fields, so a ``STATES`` message of a few
thousand particles is one ``tobytes()`` and a ``FORCES`` message one
``frombuffer``. Every check a receiver makes raises ``WireError`` naming the
header field that is wrong.

The C++ side (``openfoam_case/src/entrainIBM/wire/WireFormat.C``) implements
the same layout; both test against ``tests/data/wire/``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from adapters.base import HydroForces, ParticleStates
from workflow.errors import CouplingError

__all__ = [
    "MAGIC",
    "VERSION",
    "FLAG_FINAL",
    "MAX_PAYLOAD_BYTES",
    "HEADER_DTYPE",
    "STATE_DTYPE",
    "FORCE_DTYPE",
    "HEADER_SIZE",
    "Kind",
    "Header",
    "Message",
    "WireError",
    "encode_hello",
    "encode_states",
    "encode_forces",
    "encode_stop",
    "encode_error",
    "read_header",
    "decode_payload",
    "decode",
]

MAGIC = b"ENTR"
VERSION = 1
FLAG_FINAL = 1
"""Header ``flags`` bit 0: in ``STATES``, the last step of the run."""
MAX_PAYLOAD_BYTES = 1 << 30
"""A receiver refuses a payload longer than 1 GiB."""

HEADER_DTYPE = np.dtype(
    [
        ("magic", "S4"),
        ("version", "<u2"),
        ("kind", "<u2"),
        ("flags", "<u4"),
        ("count", "<u4"),
        ("step", "<i8"),
        ("time", "<f8"),
        ("payload_bytes", "<u8"),
    ]
)
STATE_DTYPE = np.dtype(
    [
        ("id", "<i8"),
        ("flags", "<u4"),
        ("reserved", "<u4"),
        ("radius", "<f8"),
        ("position", "<f8", (3,)),
        ("velocity", "<f8", (3,)),
        ("angular_velocity", "<f8", (3,)),
    ]
)
FORCE_DTYPE = np.dtype(
    [
        ("id", "<i8"),
        ("hydro_force", "<f8", (3,)),
        ("hydro_torque", "<f8", (3,)),
        ("slip_rms", "<f8"),
    ]
)
HEADER_SIZE = HEADER_DTYPE.itemsize


class Kind(enum.IntEnum):
    HELLO = 1
    STATES = 2
    FORCES = 3
    STOP = 4
    ERROR = 5


_RECORD_BYTES = {
    Kind.HELLO: 1,
    Kind.STATES: STATE_DTYPE.itemsize,
    Kind.FORCES: FORCE_DTYPE.itemsize,
    Kind.STOP: 0,
    Kind.ERROR: 1,
}


class WireError(CouplingError):
    """A message that breaks the wire format; ``field`` names the culprit."""

    def __init__(self, field: str, text: str) -> None:
        super().__init__(f"wire format: {field}: {text}")
        self.field = field


@dataclass(frozen=True)
class Header:
    """The 40-byte header; ``time`` is t(step), the end of that fluid step, in s."""

    kind: Kind
    step: int
    time: float
    count: int
    payload_bytes: int
    flags: int = 0
    version: int = VERSION

    @property
    def final(self) -> bool:
        return bool(self.flags & FLAG_FINAL)

    def to_bytes(self) -> bytes:
        record = np.zeros(1, HEADER_DTYPE)
        record["magic"] = MAGIC
        record["version"] = self.version
        record["kind"] = int(self.kind)
        record["flags"] = self.flags
        record["count"] = self.count
        record["step"] = self.step
        record["time"] = self.time
        record["payload_bytes"] = self.payload_bytes
        return record.tobytes()


@dataclass(frozen=True)
class Message:
    """A decoded message: the header and, by kind, one payload.

    ``text`` is the token of a ``HELLO`` or the text of an ``ERROR``;
    ``states`` belongs to ``STATES``, ``forces`` to ``FORCES``.
    """

    header: Header
    text: str | None = None
    states: ParticleStates | None = None
    forces: HydroForces | None = None

    @property
    def kind(self) -> Kind:
        return self.header.kind

    @property
    def step(self) -> int:
        return self.header.step

    @property
    def time(self) -> float:
        return self.header.time


def _message(kind: Kind, step: int, time: float, count: int, payload: bytes, flags: int = 0) -> bytes:
    header = Header(kind, step, time, count, len(payload), flags)
    return header.to_bytes() + payload


def encode_hello(token: str) -> bytes:
    """``HELLO`` carrying the per-run token (ASCII), step 0, time 0."""
    payload = token.encode("ascii")
    return _message(Kind.HELLO, 0, 0.0, len(payload), payload)


def encode_states(step: int, time: float, states: ParticleStates, final: bool = False) -> bytes:
    """``STATES(step)``: the states the fluid imposes from t(step − 1) to ``time``."""
    records = np.zeros(len(states), STATE_DTYPE)
    records["id"] = states.id
    records["flags"] = states.flags
    records["radius"] = states.radius
    records["position"] = states.position
    records["velocity"] = states.velocity
    records["angular_velocity"] = states.angular_velocity
    return _message(
        Kind.STATES, step, time, len(states), records.tobytes(), FLAG_FINAL if final else 0
    )


def encode_forces(step: int, time: float, forces: HydroForces) -> bytes:
    """``FORCES(step)``: the hydrodynamic load of that step, in the order of the states."""
    records = np.zeros(len(forces), FORCE_DTYPE)
    records["id"] = forces.id
    records["hydro_force"] = forces.force
    records["hydro_torque"] = forces.torque
    records["slip_rms"] = forces.slip_rms
    return _message(Kind.FORCES, step, time, len(forces), records.tobytes())


def encode_stop(step: int, time: float) -> bytes:
    return _message(Kind.STOP, step, time, 0, b"")


def encode_error(step: int, time: float, text: str) -> bytes:
    payload = text.encode("utf-8")
    return _message(Kind.ERROR, step, time, len(payload), payload)


def read_header(buffer: bytes | bytearray | memoryview) -> Header:
    """Decode and check the first 40 bytes of ``buffer``; the payload is not needed."""
    if len(buffer) < HEADER_SIZE:
        raise WireError("header", f"{len(buffer)} bytes, shorter than the {HEADER_SIZE}-byte header")
    record = np.frombuffer(buffer, HEADER_DTYPE, count=1)[0]
    magic = bytes(record["magic"])
    if magic != MAGIC:
        raise WireError("magic", f"got {magic!r}; expected {MAGIC!r}")
    version = int(record["version"])
    if version != VERSION:
        raise WireError("version", f"got {version}; this coupler reads version {VERSION}")
    raw_kind = int(record["kind"])
    try:
        kind = Kind(raw_kind)
    except ValueError:
        known = ", ".join(f"{k.value} {k.name}" for k in Kind)
        raise WireError("kind", f"got {raw_kind}; known: {known}") from None
    count = int(record["count"])
    payload_bytes = int(record["payload_bytes"])
    if payload_bytes > MAX_PAYLOAD_BYTES:
        raise WireError("payload_bytes", f"got {payload_bytes}, above the 1 GiB limit")
    expected = count * _RECORD_BYTES[kind]
    if payload_bytes != expected or (kind is Kind.STOP and count != 0):
        raise WireError(
            "payload_bytes",
            f"got {payload_bytes} for count {count} of {kind.name} "
            f"({_RECORD_BYTES[kind]}-byte records): expected {expected}",
        )
    return Header(
        kind=kind,
        step=int(record["step"]),
        time=float(record["time"]),
        count=count,
        payload_bytes=payload_bytes,
        flags=int(record["flags"]),
        version=version,
    )


def decode_payload(header: Header, payload: bytes | bytearray | memoryview) -> Message:
    """The message of a checked ``header`` and the ``payload`` that followed it."""
    if len(payload) != header.payload_bytes:
        raise WireError(
            "payload_bytes",
            f"header announces {header.payload_bytes} bytes; {len(payload)} follow it",
        )
    if header.kind in (Kind.HELLO, Kind.ERROR):
        encoding = "ascii" if header.kind is Kind.HELLO else "utf-8"
        try:
            text = bytes(payload).decode(encoding)
        except UnicodeDecodeError:
            raise WireError("payload", f"{header.kind.name} text is not {encoding}") from None
        return Message(header, text=text)
    if header.kind is Kind.STATES:
        records = np.frombuffer(payload, STATE_DTYPE, count=header.count)
        states = ParticleStates(
            id=records["id"],
            flags=records["flags"],
            radius=records["radius"],
            position=records["position"],
            velocity=records["velocity"],
            angular_velocity=records["angular_velocity"],
        )
        return Message(header, states=states)
    if header.kind is Kind.FORCES:
        records = np.frombuffer(payload, FORCE_DTYPE, count=header.count)
        forces = HydroForces(
            id=records["id"],
            force=records["hydro_force"],
            torque=records["hydro_torque"],
            slip_rms=records["slip_rms"],
        )
        return Message(header, forces=forces)
    return Message(header)


def decode(buffer: bytes | bytearray | memoryview) -> Message:
    """Decode one whole message (header and payload, nothing after it)."""
    header = read_header(buffer)
    return decode_payload(header, memoryview(buffer)[HEADER_SIZE:])
