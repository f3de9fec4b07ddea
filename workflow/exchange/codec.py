"""Encode and decode the coupling messages of ``docs/wire-format.md`` (version 3).

A message is a 48-byte header and a payload. Records are numpy structured
arrays with explicit little-endian fields, so a ``STATES`` message of a few
thousand particles is one ``tobytes()`` and a ``FORCES`` message one
``frombuffer``. Every check a receiver makes raises ``WireError`` whose
``field`` is the verdict of ``docs/wire-format.md`` ("Verdicts"): the first
check that fails, in the order of ``VERDICTS``. ``verdict(buffer)`` gives it
for a whole message; the C++ codec gives the same.

This is the one Python codec: the coupler (the project's venv) and the YADE
client (Debian's ``/usr/bin/python3``) both use it, so it imports only the
standard library and numpy. The C++ side
(``openfoam_case/src/entrainIBM/wire/WireFormat.C``) implements the same
layout; both test against ``tests/data/wire/``.
"""

from __future__ import annotations

import enum
import hashlib
import hmac
from dataclasses import dataclass

import numpy as np

from .errors import WireError
from .records import HydroForces, ParticleStates

__all__ = [
    "MAGIC",
    "VERSION",
    "FLAG_FINAL",
    "FLAG_WRITE",
    "MAX_PAYLOAD_BYTES",
    "MAX_HELLO_BYTES",
    "MAX_ERROR_BYTES",
    "VERDICTS",
    "HEADER_DTYPE",
    "STATE_DTYPE",
    "FORCE_DTYPE",
    "HEADER_SIZE",
    "Kind",
    "Header",
    "Message",
    "encode_hello",
    "encode_states",
    "encode_state_records",
    "encode_forces",
    "encode_stop",
    "encode_error",
    "read_header",
    "decode_payload",
    "decode",
    "verdict",
    "max_count",
    "hello_proof",
]

MAGIC = b"ENTR"
VERSION = 3
FLAG_FINAL = 1
"""Header ``flags`` bit 0: in ``STATES``, the last step of the run."""
FLAG_WRITE = 2
"""Header ``flags`` bit 1: in ``STATES(n)``, the fluid writes step n (a checkpoint)."""
MAX_PAYLOAD_BYTES = 1 << 30
"""No payload is longer than 1 GiB (about 11 million particles of ``STATES``)."""
MAX_HELLO_BYTES = 256
"""A ``HELLO`` carries 1 to 256 bytes (a 32-character token or a 64-character proof)."""
MAX_ERROR_BYTES = 1 << 16
"""An ``ERROR`` text is at most 64 KiB: a reason, not a log."""
VERDICTS = ("header", "magic", "version", "kind", "count", "payload_bytes", "length", "text")
"""The checks of a whole message, in the order they are made; ``"ok"`` when none fails."""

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
        ("courant", "<f8"),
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
        ("probe_velocity", "<f8", (3,)),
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


def max_count(kind: Kind) -> int:
    """The largest ``count`` a ``kind`` may carry."""
    if kind is Kind.HELLO:
        return MAX_HELLO_BYTES
    if kind is Kind.ERROR:
        return MAX_ERROR_BYTES
    if kind is Kind.STOP:
        return 0
    return MAX_PAYLOAD_BYTES // _RECORD_BYTES[kind]


def _min_count(kind: Kind) -> int:
    return 1 if kind is Kind.HELLO else 0


@dataclass(frozen=True)
class Header:
    """The 48-byte header; ``time`` is t(step), the end of that fluid step, in s.

    ``courant`` is, in ``FORCES``, the largest cell Courant number of that
    step (the coupler picks the next step from it); 0 in every other kind.
    """

    kind: Kind
    step: int
    time: float
    count: int
    payload_bytes: int
    flags: int = 0
    version: int = VERSION
    courant: float = 0.0

    @property
    def final(self) -> bool:
        return bool(self.flags & FLAG_FINAL)

    @property
    def write(self) -> bool:
        return bool(self.flags & FLAG_WRITE)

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
        record["courant"] = self.courant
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


def _message(
    kind: Kind, step: int, time: float, count: int, payload: bytes, flags: int = 0, courant: float = 0.0
) -> bytes:
    header = Header(kind, step, time, count, len(payload), flags, courant=courant)
    return header.to_bytes() + payload


def encode_hello(token: str) -> bytes:
    """``HELLO`` carrying ``token`` (ASCII), step 0, time 0.

    Over a socket ``token`` is the per-run token itself; over files it is
    ``hello_proof(token, side, address)``, so that the token never reaches the disk.
    """
    payload = token.encode("ascii")
    return _message(Kind.HELLO, 0, 0.0, len(payload), payload)


def hello_proof(token: str, side: str, address: str) -> str:
    """The ``HELLO`` payload over the file transport: proof of the token without the token.

    HMAC-SHA256 keyed with the token's ASCII bytes over
    ``"entrain HELLO <side> <address>"``, in 64 lower-case hex characters;
    ``side`` is ``library`` or ``coupler`` (the sender), ``address`` the
    ``ENTRAIN_EXCHANGE`` string (``file:/abs/dir``). Python's own ``hmac``
    and ``hashlib``; the library computes the same with OpenSSL's libcrypto.
    """
    if side not in ("library", "coupler"):
        raise ValueError(f"side: got {side!r}; accepted: 'library', 'coupler'")
    label = f"entrain HELLO {side} {address}".encode()
    return hmac.new(token.encode("ascii"), label, hashlib.sha256).hexdigest()


def encode_states(
    step: int, time: float, states: ParticleStates, final: bool = False, write: bool = False
) -> bytes:
    """``STATES(step)``: the states the fluid imposes from t(step − 1) to ``time``.

    ``final``: the last step (``FINAL``); ``write``: the fluid writes this step (``WRITE``).
    """
    records = np.zeros(len(states), STATE_DTYPE)
    records["id"] = states.id
    records["flags"] = states.flags
    records["radius"] = states.radius
    records["position"] = states.position
    records["velocity"] = states.velocity
    records["angular_velocity"] = states.angular_velocity
    return encode_state_records(step, time, records, final, write)


def encode_state_records(
    step: int, time: float, records: np.ndarray, final: bool = False, write: bool = False
) -> bytes:
    """``STATES(step)`` of rows already in ``STATE_DTYPE`` (a participant that builds them itself)."""
    payload = np.ascontiguousarray(records, STATE_DTYPE).tobytes()
    flags = (FLAG_FINAL if final else 0) | (FLAG_WRITE if write else 0)
    return _message(Kind.STATES, step, time, len(records), payload, flags)


def encode_forces(
    step: int, time: float, forces: HydroForces, write: bool = False
) -> bytes:
    """``FORCES(step)``: the hydrodynamic load of that step, in the order of the states.

    The header's ``courant`` is ``forces.courant`` (the library's largest cell
    Courant number; a particle participant's forces carry 0). ``write`` (``WRITE``, from the coupler to a
    particle participant): save your state once advanced to ``time`` (a checkpoint).
    """
    records = np.zeros(len(forces), FORCE_DTYPE)
    records["id"] = forces.id
    records["hydro_force"] = forces.force
    records["hydro_torque"] = forces.torque
    records["slip_rms"] = forces.slip_rms
    records["probe_velocity"] = forces.probe_velocity
    return _message(
        Kind.FORCES, step, time, len(forces), records.tobytes(), FLAG_WRITE if write else 0, courant=forces.courant
    )


def encode_stop(step: int, time: float) -> bytes:
    return _message(Kind.STOP, step, time, 0, b"")


def encode_error(step: int, time: float, text: str) -> bytes:
    payload = text.encode("utf-8")
    return _message(Kind.ERROR, step, time, len(payload), payload)


def read_header(buffer: bytes | bytearray | memoryview) -> Header:
    """Decode and check the first 48 bytes of ``buffer``; the payload is not needed.

    The checks ``header`` to ``payload_bytes`` of ``VERDICTS``, in that order:
    a receiver knows from these alone how many bytes follow, and that they are
    few enough to read, before it reads or allocates any of them.
    """
    if len(buffer) < HEADER_SIZE:
        raise WireError("header", f"{len(buffer)} bytes, shorter than the {HEADER_SIZE}-byte header")
    record = np.frombuffer(buffer, HEADER_DTYPE, count=1)[0]
    magic = bytes(record["magic"])
    if magic != MAGIC:
        raise WireError("magic", f"got {magic!r}; expected {MAGIC!r}")
    version = int(record["version"])
    if version != VERSION:
        raise WireError("version", f"got {version}; this codec reads version {VERSION}")
    raw_kind = int(record["kind"])
    try:
        kind = Kind(raw_kind)
    except ValueError:
        known = ", ".join(f"{k.value} {k.name}" for k in Kind)
        raise WireError("kind", f"got {raw_kind}; known: {known}") from None
    count = int(record["count"])
    if not _min_count(kind) <= count <= max_count(kind):
        raise WireError(
            "count", f"got {count} for {kind.name}; accepted: {_min_count(kind)} to {max_count(kind)}"
        )
    payload_bytes = int(record["payload_bytes"])
    expected = count * _RECORD_BYTES[kind]
    if payload_bytes != expected:
        above = ", above the 1 GiB limit" if payload_bytes > MAX_PAYLOAD_BYTES else ""
        raise WireError(
            "payload_bytes",
            f"got {payload_bytes}{above} for count {count} of {kind.name} "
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
        courant=float(record["courant"]),
    )


def decode_payload(header: Header, payload: bytes | bytearray | memoryview) -> Message:
    """The message of a checked ``header`` and the ``payload`` that followed it.

    The checks ``length`` and ``text`` of ``VERDICTS``. The numbers in the
    records are not judged here: a non-finite force is the fluid diverging
    (``workflow/stability.py`` says so), not a malformed message.
    """
    if len(payload) != header.payload_bytes:
        raise WireError(
            "length",
            f"header announces {header.payload_bytes} payload bytes; {len(payload)} follow it",
        )
    if header.kind in (Kind.HELLO, Kind.ERROR):
        encoding = "ascii" if header.kind is Kind.HELLO else "utf-8"
        try:
            text = bytes(payload).decode(encoding)
        except UnicodeDecodeError as error:
            raise WireError(
                "text", f"{header.kind.name} text is not {encoding} (byte {error.start})"
            ) from None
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
            probe_velocity=records["probe_velocity"],
            courant=header.courant,
        )
        return Message(header, forces=forces)
    return Message(header)


def decode(buffer: bytes | bytearray | memoryview) -> Message:
    """Decode one whole message (header and payload, nothing after it)."""
    header = read_header(buffer)
    return decode_payload(header, memoryview(buffer)[HEADER_SIZE:])


def verdict(buffer: bytes | bytearray | memoryview) -> str:
    """``"ok"``, or the first of ``VERDICTS`` that ``buffer`` fails as one whole message."""
    try:
        decode(buffer)
    except WireError as error:
        return error.field
    return "ok"
