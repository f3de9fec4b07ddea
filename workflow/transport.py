"""The coupler's end of the exchange with the fluid library (``docs/wire-format.md``).

The coupler is the server. ``SocketTransport`` listens on a Unix-domain socket
``<run_dir>/entrain.sock`` (mode 0600) or on TCP 127.0.0.1 (ephemeral port,
never another address); ``FileTransport`` exchanges one file per message in an
exchange directory. Both offer the same methods:

    transport.address               # ENTRAIN_EXCHANGE for the library
    transport.token                 # ENTRAIN_TOKEN for the library (never on disk)
    transport.accept(timeout, alive)               # HELLO(token) both ways
    transport.send_states(step, time, states, final)
    transport.receive_forces(step, timeout, alive) -> HydroForces
    transport.send_stop(step, time)
    transport.close()

A particle participant that is a program of its own (YADE) speaks the same
protocol with the roles of the fluid reversed; the coupler is the server
there too, on a socket of another name (``socket_name``):

    transport.send_forces(step, time, forces)
    transport.receive_states(step, time, timeout, alive) -> ParticleStates

Every wait is bounded by a timeout and, through ``alive()``, by the life of
the peer process: a dead peer is reported within ~0.2 s, not after the
timeout. ``waiting_s`` accumulates the time spent waiting for the peer (its
compute time, seen from here), as opposed to moving and decoding bytes.
Nothing received is unpickled or evaluated: messages are decoded by
``workflow.wire`` only.
"""

from __future__ import annotations

import hmac
import logging
import os
import secrets
import select
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Literal

from adapters.base import HydroForces, ParticleStates
from workflow import wire
from workflow.errors import CouplingError, PeerTimeout

__all__ = [
    "Transport",
    "SocketTransport",
    "FileTransport",
    "open_transport",
    "new_token",
    "SOCKET_NAME",
    "EXCHANGE_DIR_NAME",
]

log = logging.getLogger(__name__)

SOCKET_NAME = "entrain.sock"
EXCHANGE_DIR_NAME = "exchange"
_POLL_S = 0.2
_UNIX_PATH_MAX = 107  # sun_path is 108 bytes including the terminating NUL
_FILE_SLEEP_FIRST_S = 0.002
_FILE_SLEEP_MAX_S = 0.05

Alive = Callable[[], bool]


def new_token() -> str:
    """A fresh per-run token: 32 hex characters."""
    return secrets.token_hex(16)


class Transport:
    """What the socket and file transports share: the protocol on top of moving bytes."""

    address: str

    def __init__(self, token: str | None, timeout: float, peer: str) -> None:
        self.token = token if token is not None else new_token()
        self.timeout = float(timeout)
        self.peer = peer
        self.waiting_s = 0.0

    def __enter__(self) -> Transport:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # --- the protocol -----------------------------------------------------------

    def accept(self, timeout: float | None = None, alive: Alive | None = None) -> None:
        """Wait for the peer's ``HELLO`` with the right token and answer it.

        A ``HELLO`` with a wrong token (or a first message that is no
        ``HELLO``) is logged and dropped, and the wait goes on.
        """
        timeout = self.timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        while True:
            try:
                message = self._receive_hello(deadline, alive, timeout)
            except PeerTimeout:
                raise
            except CouplingError as error:
                if alive is not None and not alive():
                    raise
                log.warning("dropped a connection to %s: %s", self.address, error)
                self._drop_peer()
                continue
            if message.kind is wire.Kind.HELLO and hmac.compare_digest(
                message.text.encode(), self.token.encode()
            ):
                break
            log.warning(
                "refused a %s on %s: %s",
                message.kind.name,
                self.address,
                "wrong token" if message.kind is wire.Kind.HELLO else "not a HELLO",
            )
            self._drop_peer()
        self._send("hello-coupler.bin", wire.encode_hello(self.token))
        self._accepted()
        log.info("%s connected over %s", self.peer, self.address)

    def send_states(
        self, step: int, time: float, states: ParticleStates, final: bool = False
    ) -> None:
        self._send(f"states-{step:08d}.bin", wire.encode_states(step, time, states, final))

    def receive_forces(
        self, step: int, timeout: float | None = None, alive: Alive | None = None
    ) -> HydroForces:
        """The ``FORCES(step)`` of the peer; a ``STOP`` or ``ERROR`` instead raises."""
        timeout = self.timeout if timeout is None else timeout
        what = f"FORCES({step})"
        message = self._receive(
            [f"forces-{step:08d}.bin", "stop-library.bin", "error-library.bin"], what, timeout, alive
        )
        return self._expected(message, wire.Kind.FORCES, step, what).forces

    def send_forces(self, step: int, time: float, forces: HydroForces) -> None:
        """``FORCES(step)`` to a particle participant: the load to hold up to ``time``."""
        self._send(f"forces-{step:08d}.bin", wire.encode_forces(step, time, forces))

    def receive_states(
        self, step: int, time: float, timeout: float | None = None, alive: Alive | None = None
    ) -> ParticleStates:
        """The ``STATES(step)`` of a particle participant at ``time``.

        ``time`` is checked to round-off; a ``STOP`` or ``ERROR`` instead raises.
        """
        timeout = self.timeout if timeout is None else timeout
        what = f"STATES({step})"
        message = self._receive(
            [f"states-{step:08d}.bin", "stop-library.bin", "error-library.bin"], what, timeout, alive
        )
        self._expected(message, wire.Kind.STATES, step, what)
        if abs(message.time - time) > 1e-12 * max(1.0, abs(time)):
            raise wire.WireError("time", f"got {message.time!r} s in {what}; expected {time!r} s")
        return message.states

    def _expected(self, message: wire.Message, kind: wire.Kind, step: int, what: str) -> wire.Message:
        """``message`` if it is the ``kind`` of ``step``; a ``STOP`` or ``ERROR`` instead raises."""
        if message.kind is wire.Kind.ERROR:
            raise CouplingError(f"{self.peer} reported at step {message.step}: {message.text}")
        if message.kind is wire.Kind.STOP:
            raise CouplingError(f"{self.peer} sent STOP at step {message.step} instead of {what}")
        if message.kind is not kind:
            raise wire.WireError("kind", f"got {message.kind.name} while waiting for {what}")
        if message.step != step:
            raise wire.WireError("step", f"got {message.step} while waiting for {what}")
        return message

    def send_stop(self, step: int = 0, time: float = 0.0) -> None:
        """Tell the peer to stop (``STOP``); quietly does nothing if it is gone."""
        try:
            self._send("stop-coupler.bin", wire.encode_stop(step, time))
        except (CouplingError, OSError) as error:
            log.info("could not send STOP to %s: %s", self.peer, error)

    def close(self) -> None:
        raise NotImplementedError

    # --- moving bytes, per transport -------------------------------------------------

    def _receive_hello(self, deadline: float, alive: Alive | None, timeout: float) -> wire.Message:
        raise NotImplementedError

    def _receive(
        self, names: list[str], what: str, timeout: float, alive: Alive | None
    ) -> wire.Message:
        raise NotImplementedError

    def _send(self, name: str, message: bytes) -> None:
        raise NotImplementedError

    def _drop_peer(self) -> None:
        """Forget the connection that sent a refused message."""

    def _accepted(self) -> None:
        """The handshake is done: no further peer will be accepted."""

    def _check_alive(self, alive: Alive | None, what: str) -> None:
        if alive is not None and not alive():
            raise CouplingError(f"{self.peer} exited while the coupler waited for {what}")

    def _timed_out(self, what: str, timeout: float) -> PeerTimeout:
        return PeerTimeout(f"{self.peer} sent no {what} within {timeout:g} s (coupling.timeout)")


class SocketTransport(Transport):
    """Messages back to back on one stream: Unix-domain (default) or TCP on 127.0.0.1.

    The Unix socket is ``run_dir/socket_name`` (``entrain.sock`` by default);
    it is removed once the peer's ``HELLO`` has been accepted.
    """

    def __init__(
        self,
        run_dir: Path,
        family: Literal["unix", "tcp"] = "unix",
        token: str | None = None,
        timeout: float = 120.0,
        peer: str = "pimpleFoam",
        socket_name: str = SOCKET_NAME,
    ) -> None:
        super().__init__(token, timeout, peer)
        self._connection: socket.socket | None = None
        self._socket_path: Path | None = None
        if family == "unix":
            path = Path(run_dir).resolve() / socket_name
            if len(os.fsencode(path)) > _UNIX_PATH_MAX:
                raise CouplingError(
                    f"unix socket path {path} is longer than {_UNIX_PATH_MAX} bytes; "
                    "use a shorter run directory or coupling.socket: tcp"
                )
            path.unlink(missing_ok=True)
            self._listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            self._listener.bind(str(path))
            os.chmod(path, 0o600)  # before listen(): nobody can connect in between
            self._socket_path = path
            self.address = f"unix:{path}"
        elif family == "tcp":
            self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self._listener.bind(("127.0.0.1", 0))
            self.address = f"tcp:127.0.0.1:{self._listener.getsockname()[1]}"
        else:
            raise ValueError(f"coupling.socket: got {family!r}; accepted: 'unix', 'tcp'")
        self.family = family
        self._listener.listen(1)

    def close(self) -> None:
        self._drop_peer()
        self._accepted()

    def _accepted(self) -> None:
        if self._listener is not None:
            self._listener.close()
            self._listener = None
        if self._socket_path is not None:
            self._socket_path.unlink(missing_ok=True)
            self._socket_path = None

    def _receive_hello(self, deadline: float, alive: Alive | None, timeout: float) -> wire.Message:
        what = "HELLO"
        while self._connection is None:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise PeerTimeout(
                    f"{self.peer} did not connect to {self.address} and send HELLO "
                    f"within {timeout:g} s (coupling.timeout)"
                )
            self._listener.settimeout(min(_POLL_S, remaining))
            try:
                connection, _ = self._listener.accept()
            except socket.timeout:
                self._check_alive(alive, what)
                continue
            if self.family == "tcp":
                connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._connection = connection
        return self._read_message(what, deadline, alive, timeout)

    def _receive(
        self, names: list[str], what: str, timeout: float, alive: Alive | None
    ) -> wire.Message:
        return self._read_message(what, time.monotonic() + timeout, alive, timeout)

    def _send(self, name: str, message: bytes) -> None:
        if self._connection is None:
            raise CouplingError(f"no connection to {self.peer} to send {name}")
        self._connection.settimeout(self.timeout)
        try:
            self._connection.sendall(message)
        except socket.timeout:
            raise PeerTimeout(
                f"{self.peer} did not read {name} within {self.timeout:g} s"
            ) from None
        except OSError as error:
            raise CouplingError(f"could not send to {self.peer}: {error}") from error

    def _drop_peer(self) -> None:
        if self._connection is not None:
            self._connection.close()
            self._connection = None

    def _read_message(
        self, what: str, deadline: float, alive: Alive | None, timeout: float
    ) -> wire.Message:
        self._wait_readable(what, deadline, alive, timeout)
        header = wire.read_header(self._read_exact(wire.HEADER_SIZE, what, deadline, timeout))
        payload = self._read_exact(header.payload_bytes, what, deadline, timeout)
        return wire.decode_payload(header, payload)

    def _wait_readable(self, what: str, deadline: float, alive: Alive | None, timeout: float) -> None:
        started = time.monotonic()
        try:
            while True:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise self._timed_out(what, timeout)
                readable, _, _ = select.select([self._connection], [], [], min(_POLL_S, remaining))
                if readable:
                    return
                self._check_alive(alive, what)
        finally:
            self.waiting_s += time.monotonic() - started

    def _read_exact(self, size: int, what: str, deadline: float, timeout: float) -> bytearray:
        buffer = bytearray(size)
        view = memoryview(buffer)
        received = 0
        while received < size:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise self._timed_out(what, timeout)
            self._connection.settimeout(remaining)
            try:
                count = self._connection.recv_into(view[received:])
            except socket.timeout:
                raise self._timed_out(what, timeout) from None
            except OSError as error:
                raise CouplingError(f"connection to {self.peer} broke: {error}") from error
            if count == 0:
                raise CouplingError(
                    f"{self.peer} closed the connection while the coupler waited for {what}"
                )
            received += count
        return buffer


class FileTransport(Transport):
    """One file per message in ``exchange_dir``, written as ``.NAME.tmp`` then renamed."""

    def __init__(
        self,
        exchange_dir: Path,
        token: str | None = None,
        timeout: float = 120.0,
        peer: str = "pimpleFoam",
    ) -> None:
        super().__init__(token, timeout, peer)
        self.directory = Path(exchange_dir).resolve()
        self.directory.mkdir(mode=0o700, parents=True, exist_ok=True)
        for stale in [*self.directory.glob("*.bin"), *self.directory.glob(".*.tmp")]:
            stale.unlink()
        self.address = f"file:{self.directory}"

    def close(self) -> None:
        try:
            self.directory.rmdir()  # only if every message was consumed
        except OSError:
            pass

    def _receive_hello(self, deadline: float, alive: Alive | None, timeout: float) -> wire.Message:
        remaining = max(0.0, deadline - time.monotonic())
        return self._receive(["hello-library.bin"], "HELLO", remaining, alive)

    def _receive(
        self, names: list[str], what: str, timeout: float, alive: Alive | None
    ) -> wire.Message:
        path = self._wait_for_any(names, what, timeout, alive)
        data = path.read_bytes()
        path.unlink()
        return wire.decode(data)

    def _send(self, name: str, message: bytes) -> None:
        temporary = self.directory / f".{name}.tmp"
        temporary.write_bytes(message)
        os.replace(temporary, self.directory / name)

    def _wait_for_any(
        self, names: list[str], what: str, timeout: float, alive: Alive | None
    ) -> Path:
        candidates = [self.directory / name for name in names]
        started = time.monotonic()
        deadline = started + timeout
        pause = _FILE_SLEEP_FIRST_S
        try:
            while True:
                for path in candidates:
                    if path.exists():
                        return path
                self._check_alive(alive, what)
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise self._timed_out(what, timeout)
                time.sleep(min(pause, remaining))
                pause = min(pause * 1.5, _FILE_SLEEP_MAX_S)
        finally:
            self.waiting_s += time.monotonic() - started


def open_transport(
    kind: Literal["socket", "file"],
    run_dir: Path,
    socket_family: Literal["unix", "tcp"] = "unix",
    timeout: float = 120.0,
    peer: str = "pimpleFoam",
    token: str | None = None,
) -> Transport:
    """The transport ``coupling.transport`` names, placed in ``run_dir``."""
    if kind == "socket":
        return SocketTransport(run_dir, socket_family, token, timeout, peer)
    if kind == "file":
        return FileTransport(Path(run_dir) / EXCHANGE_DIR_NAME, token, timeout, peer)
    raise ValueError(f"coupling.transport: got {kind!r}; accepted: 'socket', 'file'")
