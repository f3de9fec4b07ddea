"""The wire format of docs/wire-format.md (version 2), YADE's side: codec and connection.

The YADE client runs under Debian's Python, without the project's venv, so it
cannot use ``workflow/wire.py``; this is its own implementation of the same
document, in the standard library and numpy only, tested against the same
example bytes (``tests/data/wire/``) as ``workflow/wire.py`` and the C++
``WireFormat``. Every problem raises ``ClientError`` with one line naming
the header field that is wrong, or what was waited for; a malformed message
raises its subclass ``WireError``, whose ``field`` is the verdict of
docs/wire-format.md ("Verdicts"), the same the other two decoders give.

    /usr/bin/python3 entrain_wire.py FILE...   # one verdict per file, for the tests
"""

from __future__ import annotations

import socket
import struct
import sys
import time

import numpy as np

__all__ = [
    "ClientError",
    "WireError",
    "Link",
    "HELLO", "STATES", "FORCES", "STOP", "ERROR", "KIND_NAMES",
    "STATE_RECORD", "FORCE_RECORD",
    "encode", "encode_hello", "encode_states", "encode_error",
    "decode_header", "decode_payload", "decode", "verdict",
]

MAGIC = b"ENTR"
VERSION = 2
HELLO, STATES, FORCES, STOP, ERROR = 1, 2, 3, 4, 5
KIND_NAMES = {HELLO: "HELLO", STATES: "STATES", FORCES: "FORCES", STOP: "STOP", ERROR: "ERROR"}
HEADER = struct.Struct("<4sHHIIqdQd")  # magic version kind flags count step time payload_bytes courant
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
MAX_COUNT = {
    HELLO: 256,
    STATES: MAX_PAYLOAD_BYTES // STATE_RECORD.itemsize,
    FORCES: MAX_PAYLOAD_BYTES // FORCE_RECORD.itemsize,
    STOP: 0,
    ERROR: 1 << 16,
}
MIN_COUNT = {HELLO: 1, STATES: 0, FORCES: 0, STOP: 0, ERROR: 0}
RECEIVE_CHUNK = 1 << 20
"""Bytes asked of recv at a time: a header announcing more than arrives costs a chunk, not its size."""


class ClientError(Exception):
    """What stops this client; ``str()`` is the one line reported."""


class WireError(ClientError):
    """A malformed message; ``field`` is its verdict (header, magic, ..., text)."""

    def __init__(self, field: str, text: str) -> None:
        super().__init__(f"wire format: {field}: {text}")
        self.field = field


def encode(
    kind: int, step: int, time_s: float, count: int, payload: bytes, flags: int = 0, courant: float = 0.0
) -> bytes:
    """A whole message; the DEM side sends ``courant`` 0 (the field is the fluid's)."""
    return HEADER.pack(MAGIC, VERSION, kind, flags, count, step, time_s, len(payload), courant) + payload


def encode_hello(token: str) -> bytes:
    payload = token.encode("ascii")
    return encode(HELLO, 0, 0.0, len(payload), payload)


def encode_states(step: int, time_s: float, records: np.ndarray) -> bytes:
    return encode(STATES, step, time_s, len(records), records.astype(STATE_RECORD).tobytes())


def encode_error(step: int, time_s: float, text: str) -> bytes:
    payload = text.encode("utf-8")
    return encode(ERROR, step, time_s, len(payload), payload)


def decode_header(data: bytes) -> dict:
    """The checked fields of a 48-byte header; ``WireError`` naming the first check that fails."""
    if len(data) < HEADER.size:
        raise WireError("header", f"{len(data)} bytes, shorter than the {HEADER.size}-byte header")
    magic, version, kind, flags, count, step, time_s, payload_bytes, courant = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise WireError("magic", f"got {magic!r}; expected {MAGIC!r}")
    if version != VERSION:
        raise WireError("version", f"got {version}; this client reads {VERSION}")
    if kind not in KIND_NAMES:
        raise WireError("kind", f"got {kind}; known: 1 to 5")
    if not MIN_COUNT[kind] <= count <= MAX_COUNT[kind]:
        raise WireError(
            "count", f"got {count} for {KIND_NAMES[kind]}; accepted: {MIN_COUNT[kind]} to {MAX_COUNT[kind]}"
        )
    expected = count * RECORD_BYTES[kind]
    if payload_bytes != expected:
        raise WireError(
            "payload_bytes",
            f"got {payload_bytes} for count {count} of {KIND_NAMES[kind]}; expected {expected}",
        )
    return {"kind": kind, "flags": flags, "count": count, "step": step, "time": time_s,
            "payload_bytes": payload_bytes, "courant": courant}


def decode_payload(header: dict, payload: bytes) -> bytes:
    """``payload`` if its length matches ``header`` and its text (HELLO, ERROR) decodes."""
    if len(payload) != header["payload_bytes"]:
        raise WireError(
            "length", f"header announces {header['payload_bytes']} payload bytes; {len(payload)} follow it"
        )
    if header["kind"] in (HELLO, ERROR):
        encoding = "ascii" if header["kind"] == HELLO else "utf-8"
        try:
            payload.decode(encoding)
        except UnicodeDecodeError as error:
            raise WireError(
                "text", f"{KIND_NAMES[header['kind']]} text is not {encoding} (byte {error.start})"
            ) from None
    return payload


def decode(data: bytes) -> tuple[dict, bytes]:
    """A whole message: its header fields and its payload."""
    header = decode_header(data[: HEADER.size])
    return header, decode_payload(header, bytes(data[HEADER.size:]))


def verdict(data: bytes) -> str:
    """``"ok"``, or the name of the first check that ``data`` fails as one whole message."""
    try:
        decode(data)
    except WireError as error:
        return error.field
    return "ok"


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
        return header, decode_payload(header, self._read(header["payload_bytes"], what, deadline))

    def _read(self, size: int, what: str, deadline: float) -> bytes:
        chunks, received = [], 0
        while received < size:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise ClientError(f"no {what} from the coupler within {self.timeout:g} s")
            self.socket.settimeout(remaining)
            try:
                chunk = self.socket.recv(min(size - received, RECEIVE_CHUNK))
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


if __name__ == "__main__":
    for name in sys.argv[1:]:
        with open(name, "rb") as message:
            print(verdict(message.read()))
