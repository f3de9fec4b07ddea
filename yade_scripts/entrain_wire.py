"""The wire format of docs/wire-format.md (version 1), YADE's side: codec and connection.

The YADE client runs under Debian's Python, without the project's venv, so it
cannot use ``workflow/wire.py``; this is its own implementation of the same
document, in the standard library and numpy only, tested against the same
example bytes (``tests/data/wire/``) as ``workflow/wire.py`` and the C++
``WireFormat``. Every problem raises ``ClientError`` with one line naming
the header field that is wrong, or what was waited for.
"""

from __future__ import annotations

import socket
import struct
import time

import numpy as np

__all__ = [
    "ClientError",
    "Link",
    "HELLO", "STATES", "FORCES", "STOP", "ERROR", "KIND_NAMES",
    "STATE_RECORD", "FORCE_RECORD",
    "encode", "encode_hello", "encode_states", "encode_error",
    "decode_header", "decode",
]

MAGIC = b"ENTR"
VERSION = 1
HELLO, STATES, FORCES, STOP, ERROR = 1, 2, 3, 4, 5
KIND_NAMES = {HELLO: "HELLO", STATES: "STATES", FORCES: "FORCES", STOP: "STOP", ERROR: "ERROR"}
HEADER = struct.Struct("<4sHHIIqdQ")  # magic version kind flags count step time payload_bytes
STATE_RECORD = np.dtype(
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
FORCE_RECORD = np.dtype(
    [
        ("id", "<i8"),
        ("hydro_force", "<f8", (3,)),
        ("hydro_torque", "<f8", (3,)),
        ("slip_rms", "<f8"),
    ]
)
RECORD_BYTES = {HELLO: 1, STATES: STATE_RECORD.itemsize, FORCES: FORCE_RECORD.itemsize, STOP: 0, ERROR: 1}
MAX_PAYLOAD_BYTES = 1 << 30


class ClientError(Exception):
    """What stops this client; ``str()`` is the one line reported."""


def encode(kind: int, step: int, time_s: float, count: int, payload: bytes, flags: int = 0) -> bytes:
    return HEADER.pack(MAGIC, VERSION, kind, flags, count, step, time_s, len(payload)) + payload


def encode_hello(token: str) -> bytes:
    payload = token.encode("ascii")
    return encode(HELLO, 0, 0.0, len(payload), payload)


def encode_states(step: int, time_s: float, records: np.ndarray) -> bytes:
    return encode(STATES, step, time_s, len(records), records.astype(STATE_RECORD).tobytes())


def encode_error(step: int, time_s: float, text: str) -> bytes:
    payload = text.encode("utf-8")
    return encode(ERROR, step, time_s, len(payload), payload)


def decode_header(data: bytes) -> dict:
    """The checked fields of a 40-byte header; ``ClientError`` naming the field that is wrong."""
    magic, version, kind, flags, count, step, time_s, payload_bytes = HEADER.unpack(data)
    if magic != MAGIC:
        raise ClientError(f"wire format: magic: got {magic!r}; expected {MAGIC!r}")
    if version != VERSION:
        raise ClientError(f"wire format: version: got {version}; this client reads {VERSION}")
    if kind not in KIND_NAMES:
        raise ClientError(f"wire format: kind: got {kind}; known: 1 to 5")
    expected = count * RECORD_BYTES[kind]
    if payload_bytes > MAX_PAYLOAD_BYTES or payload_bytes != expected:
        raise ClientError(
            f"wire format: payload_bytes: got {payload_bytes} for count {count} of "
            f"{KIND_NAMES[kind]}; expected {expected}"
        )
    return {"kind": kind, "flags": flags, "count": count, "step": step, "time": time_s,
            "payload_bytes": payload_bytes}


def decode(data: bytes) -> tuple[dict, bytes]:
    """A whole message: its header fields and its payload."""
    header = decode_header(data[: HEADER.size])
    payload = data[HEADER.size:]
    if len(payload) != header["payload_bytes"]:
        raise ClientError(
            f"wire format: payload_bytes: header announces {header['payload_bytes']}; "
            f"{len(payload)} follow it"
        )
    return header, payload


class Link:
    """The connection to the coupler's Unix socket; every receive has a deadline."""

    def __init__(self, path: str, timeout: float) -> None:
        self.timeout = timeout
        self.socket = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.socket.settimeout(timeout)
        try:
            self.socket.connect(path)
        except OSError as error:
            self.socket.close()
            raise ClientError(f"cannot connect to the coupler at {path}: {error}") from None

    def send(self, message: bytes) -> None:
        self.socket.settimeout(self.timeout)
        try:
            self.socket.sendall(message)
        except OSError as error:
            raise ClientError(f"cannot send to the coupler: {error}") from None

    def receive(self, what: str) -> tuple[dict, bytes]:
        deadline = time.monotonic() + self.timeout
        header = decode_header(self._read(HEADER.size, what, deadline))
        return header, self._read(header["payload_bytes"], what, deadline)

    def _read(self, size: int, what: str, deadline: float) -> bytes:
        chunks, received = [], 0
        while received < size:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise ClientError(f"no {what} from the coupler within {self.timeout:g} s")
            self.socket.settimeout(remaining)
            try:
                chunk = self.socket.recv(size - received)
            except socket.timeout:
                raise ClientError(f"no {what} from the coupler within {self.timeout:g} s") from None
            except OSError as error:
                raise ClientError(f"connection to the coupler broke: {error}") from None
            if not chunk:
                raise ClientError(f"the coupler closed the connection while this client waited for {what}")
            chunks.append(chunk)
            received += len(chunk)
        return b"".join(chunks)

    def close(self) -> None:
        self.socket.close()
