"""A participant's connection to the coupler's Unix socket (the YADE client's side).

The coupler is the server (``workflow/transport.py``); a participant that is a
program of its own connects, sends and receives whole messages of
``docs/wire-format.md``. Every receive has a deadline, the header is checked
before its payload is read, and a payload is read in chunks of at most
``RECEIVE_CHUNK`` bytes, so a header announcing more than arrives costs a
chunk, not its size. Every failure raises ``CouplingError`` (``WireError`` for
a malformed message) with one line saying what was waited for.
"""

from __future__ import annotations

import socket
import time

from .codec import HEADER_SIZE, Message, decode_payload, read_header
from .errors import CouplingError

__all__ = ["Link", "RECEIVE_CHUNK"]

RECEIVE_CHUNK = 1 << 20
"""Bytes asked of recv at a time."""


class Link:
    """The connection to the coupler's Unix socket ``path``; every receive waits at most ``timeout`` s."""

    def __init__(self, path: str, timeout: float) -> None:
        self.timeout = timeout
        self.socket = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.socket.settimeout(timeout)
        try:
            self.socket.connect(path)
        except OSError as error:
            self.socket.close()
            raise CouplingError(f"cannot connect to the coupler at {path}: {error}") from None

    def send(self, message: bytes) -> None:
        self.socket.settimeout(self.timeout)
        try:
            self.socket.sendall(message)
        except OSError as error:
            raise CouplingError(f"cannot send to the coupler: {error}") from None

    def receive(self, what: str) -> Message:
        """The next whole message; ``what`` names it in the errors (``"FORCES(3)"``)."""
        deadline = time.monotonic() + self.timeout
        header = read_header(self._read(HEADER_SIZE, what, deadline))
        return decode_payload(header, self._read(header.payload_bytes, what, deadline))

    def _read(self, size: int, what: str, deadline: float) -> bytes:
        chunks, received = [], 0
        while received < size:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise CouplingError(f"no {what} from the coupler within {self.timeout:g} s")
            self.socket.settimeout(remaining)
            try:
                chunk = self.socket.recv(min(size - received, RECEIVE_CHUNK))
            except socket.timeout:
                raise CouplingError(f"no {what} from the coupler within {self.timeout:g} s") from None
            except OSError as error:
                raise CouplingError(f"connection to the coupler broke: {error}") from None
            if not chunk:
                raise CouplingError(f"the coupler closed the connection while this client waited for {what}")
            chunks.append(chunk)
            received += len(chunk)
        return b"".join(chunks)

    def close(self) -> None:
        self.socket.close()
