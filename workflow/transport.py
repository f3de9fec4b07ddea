"""The coupler's end of the exchange with the fluid library (``docs/wire-format.md``).

The coupler is the server. ``SocketTransport`` listens on a Unix-domain socket
``<run_dir>/entrain.sock`` (mode 0600) or on TCP 127.0.0.1 (ephemeral port,
never another address); ``FileTransport`` exchanges one file per message in an
exchange directory. Both offer the same methods:

    transport.address               # ENTRAIN_EXCHANGE for the library
    transport.token                 # ENTRAIN_TOKEN for the library (never on disk)
    transport.accept(timeout, alive)               # HELLO(token) both ways
    transport.send_states(step, time, states, final, write)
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
``workflow.exchange`` only.

The handshake is bounded (docs/wire-format.md, "Handshake"). A socket
connection must deliver its whole ``HELLO`` (at most 48 + 256 bytes; a
header announcing more, or another kind, is refused before its payload is
read) within ``HELLO_DEADLINE_S`` of connecting, or it is dropped; pending
connections are multiplexed (``selectors``), each with its own deadline, so
silent, slow or oversized clients do not keep the real peer out, whose own
deadline stays ``coupling.timeout``. After the handshake a message must
carry as many records as the particles last sent (``FORCES`` answer
``STATES`` one for one), checked from its header before its payload is
read, and a payload is read in chunks of at most 1 MiB, never allocated
ahead of the bytes that arrive.

Over files the token never touches the disk: each side's ``HELLO`` carries
``exchange.hello_proof`` (HMAC-SHA256 of the token), the exchange directory is
created afresh with mode 0700 (an existing one is used only if it is a real
directory of ours with mode 0700), and every message file is created 0600
with ``O_EXCL | O_NOFOLLOW``; a message file that is a symbolic link is
refused, never followed.
"""

from __future__ import annotations

import errno
import hmac
import logging
import os
import secrets
import select
import selectors
import socket
import stat
import time
from collections.abc import Callable
from pathlib import Path
from typing import Literal

from workflow import exchange
from workflow.errors import CouplingError, PeerTimeout
from workflow.exchange import HydroForces, ParticleStates

__all__ = [
    "Transport",
    "SocketTransport",
    "FileTransport",
    "open_transport",
    "new_token",
    "SOCKET_NAME",
    "EXCHANGE_DIR_NAME",
    "HELLO_DEADLINE_S",
    "MAX_PENDING_CONNECTIONS",
]

log = logging.getLogger(__name__)

SOCKET_NAME = "entrain.sock"
EXCHANGE_DIR_NAME = "exchange"
_STOP_SEND_TIMEOUT_S = 1.0
"""STOP is sent during clean-up: a peer that does not read it within this is stopped by its signal."""
_POLL_S = 0.2
_UNIX_PATH_MAX = 107  # sun_path is 108 bytes including the terminating NUL
_FILE_SLEEP_FIRST_S = 0.002
_FILE_SLEEP_MAX_S = 0.05
_RECEIVE_CHUNK = 1 << 20  # bytes: the most read (and allocated) ahead of what arrived
_FILE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC

HELLO_DEADLINE_S = 3.0
"""s: how long a new socket connection has to deliver its whole HELLO.

The library sends HELLO as soon as it has connected (the YADE client too),
so a real peer needs milliseconds; three seconds leave room for a loaded
machine and still drop a silent or trickling client long before
``coupling.timeout``."""
MAX_PENDING_CONNECTIONS = 32
"""Connections that may wait for their HELLO at once; beyond, the oldest is dropped."""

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
        self._records: int | None = None  # particles last sent: the records expected back

    def expect_records(self, count: int) -> None:
        """The next ``STATES``/``FORCES`` must carry ``count`` records (before anything was sent)."""
        self._records = int(count)

    def __enter__(self) -> Transport:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # --- the protocol -----------------------------------------------------------

    def accept(self, timeout: float | None = None, alive: Alive | None = None) -> None:
        """Wait for the peer's ``HELLO`` proving the token, and answer it.

        A ``HELLO`` with a wrong token, a first message that is no ``HELLO``,
        a malformed or oversized one, or (socket) one not complete within
        ``HELLO_DEADLINE_S`` is logged and dropped, and the wait goes on, up
        to ``timeout`` (``coupling.timeout``) in all.
        """
        timeout = self.timeout if timeout is None else timeout
        self._await_hello(time.monotonic() + timeout, alive, timeout)
        self._send("hello-coupler.bin", exchange.encode_hello(self._hello_text("coupler")))
        self._accepted()
        log.info("%s connected over %s", self.peer, self.address)

    def _proves_token(self, message: exchange.Message) -> bool:
        """Whether ``message`` is the peer's ``HELLO`` with this run's token (or its proof)."""
        return message.kind is exchange.Kind.HELLO and hmac.compare_digest(
            message.text.encode("ascii"), self._hello_text("library").encode("ascii")
        )

    def _hello_text(self, side: str) -> str:
        """What a ``HELLO`` from ``side`` carries: the token itself (sockets)."""
        return self.token

    def send_states(
        self, step: int, time: float, states: ParticleStates, final: bool = False, write: bool = False
    ) -> None:
        self._send(f"states-{step:08d}.bin", exchange.encode_states(step, time, states, final, write))
        self._records = len(states)

    def receive_forces(
        self, step: int, timeout: float | None = None, alive: Alive | None = None
    ) -> HydroForces:
        """The ``FORCES(step)`` of the peer; a ``STOP`` or ``ERROR`` instead raises."""
        timeout = self.timeout if timeout is None else timeout
        what = f"FORCES({step})"
        message = self._receive(
            [f"forces-{step:08d}.bin", "stop-library.bin", "error-library.bin"], what, timeout, alive
        )
        return self._expected(message, exchange.Kind.FORCES, step, what).forces

    def send_forces(self, step: int, time: float, forces: HydroForces, write: bool = False) -> None:
        """``FORCES(step)`` to a particle participant: the load to hold up to ``time``;
        ``write``: it saves its state at ``time`` (a checkpoint, ``WRITE``)."""
        self._send(f"forces-{step:08d}.bin", exchange.encode_forces(step, time, forces, write=write))
        self._records = len(forces)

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
        self._expected(message, exchange.Kind.STATES, step, what)
        if abs(message.time - time) > 1e-12 * max(1.0, abs(time)):
            raise exchange.WireError("time", f"got {message.time!r} s in {what}; expected {time!r} s")
        return message.states

    def _expected(self, message: exchange.Message, kind: exchange.Kind, step: int, what: str) -> exchange.Message:
        """``message`` if it is the ``kind`` of ``step``; a ``STOP`` or ``ERROR`` instead raises."""
        if message.kind is exchange.Kind.ERROR:
            raise CouplingError(f"{self.peer} reported at step {message.step}: {message.text}")
        if message.kind is exchange.Kind.STOP:
            raise CouplingError(f"{self.peer} sent STOP at step {message.step} instead of {what}")
        if message.kind is not kind:
            raise exchange.WireError("kind", f"got {message.kind.name} while waiting for {what}")
        if message.step != step:
            raise exchange.WireError("step", f"got {message.step} while waiting for {what}")
        return message

    def send_stop(self, step: int = 0, time: float = 0.0) -> None:
        """Tell the peer to stop (``STOP``); quietly does nothing if it is gone."""
        try:
            self._send("stop-coupler.bin", exchange.encode_stop(step, time), timeout=_STOP_SEND_TIMEOUT_S)
        except (CouplingError, OSError) as error:
            log.info("could not send STOP to %s: %s", self.peer, error)

    def close(self) -> None:
        raise NotImplementedError

    def _check_records(self, header: exchange.Header, what: str) -> bool:
        """Refuse, from its header, a ``STATES``/``FORCES`` that is not one record per particle sent;
        whether the payload's size is thereby vouched for (the records expected are known)."""
        if header.kind not in (exchange.Kind.STATES, exchange.Kind.FORCES) or self._records is None:
            return False
        if header.count != self._records:
            raise exchange.WireError(
                "count",
                f"got {header.count} records in {header.kind.name}({header.step}) while waiting "
                f"for {what}; expected {self._records}, one per particle sent",
            )
        return True

    # --- moving bytes, per transport -------------------------------------------------

    def _await_hello(self, deadline: float, alive: Alive | None, timeout: float) -> None:
        """Return once a peer has proved the token (``_proves_token``); refuse the others."""
        raise NotImplementedError

    def _receive(
        self, names: list[str], what: str, timeout: float, alive: Alive | None
    ) -> exchange.Message:
        raise NotImplementedError

    def _send(self, name: str, message: bytes, timeout: float | None = None) -> None:
        """Send one message; ``timeout`` (default ``coupling.timeout``) bounds a peer that does not read."""
        raise NotImplementedError

    def _accepted(self) -> None:
        """The handshake is done: no further peer will be accepted."""

    def _check_alive(self, alive: Alive | None, what: str) -> None:
        if alive is not None and not alive():
            raise CouplingError(f"{self.peer} exited while the coupler waited for {what}")

    def _timed_out(self, what: str, timeout: float) -> PeerTimeout:
        return PeerTimeout(f"{self.peer} sent no {what} within {timeout:g} s (coupling.timeout)")


class _PendingHello:
    """A socket connection that has not yet delivered its whole ``HELLO``.

    ``feed`` never asks ``recv`` for more than the rest of the 48-byte header
    or, once the header is checked (a ``HELLO`` of at most 256 bytes), the
    rest of its payload: at most 296 bytes per connection in all.
    """

    def __init__(self, connection: socket.socket, deadline: float) -> None:
        self.connection = connection
        self.deadline = deadline
        self.buffer = bytearray()
        self.header: exchange.Header | None = None

    def feed(self) -> exchange.Message | None:
        """Read what has arrived; the message once it is whole, else None; raise if refused."""
        size = exchange.HEADER_SIZE + (self.header.payload_bytes if self.header else 0)
        try:
            data = self.connection.recv(size - len(self.buffer))
        except (BlockingIOError, InterruptedError):
            return None
        if not data:
            raise CouplingError(f"closed after {len(self.buffer)} bytes, before its HELLO was whole")
        self.buffer += data
        if self.header is None and len(self.buffer) == exchange.HEADER_SIZE:
            self.header = exchange.read_header(self.buffer)  # bounds the payload before it is read
            if self.header.kind is not exchange.Kind.HELLO:
                raise exchange.WireError(
                    "kind", f"got {self.header.kind.name} as the first message; expected HELLO"
                )
        if self.header is not None and len(self.buffer) == exchange.HEADER_SIZE + self.header.payload_bytes:
            return exchange.decode(self.buffer)
        return None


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
        self._listener.listen(MAX_PENDING_CONNECTIONS)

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

    def _await_hello(self, deadline: float, alive: Alive | None, timeout: float) -> None:
        """Serve every pending connection at once until one proves the token."""
        pending: dict[socket.socket, _PendingHello] = {}
        self._listener.setblocking(False)
        with selectors.DefaultSelector() as selector:
            selector.register(self._listener, selectors.EVENT_READ)
            try:
                while self._connection is None:
                    now = time.monotonic()
                    if now >= deadline:
                        raise PeerTimeout(
                            f"{self.peer} did not connect to {self.address} and send HELLO "
                            f"within {timeout:g} s (coupling.timeout)"
                        )
                    wake = min([deadline, now + _POLL_S, *(p.deadline for p in pending.values())])
                    for key, _ in selector.select(max(0.0, wake - now)):
                        if key.fileobj is self._listener:
                            self._admit(selector, pending)
                        else:
                            self._serve(selector, pending, pending[key.fileobj])
                        if self._connection is not None:
                            break
                    now = time.monotonic()
                    for waiting in [p for p in pending.values() if p.deadline <= now]:
                        self._refuse(
                            selector, pending, waiting,
                            f"no whole HELLO within {HELLO_DEADLINE_S:g} s of connecting "
                            f"({len(waiting.buffer)} bytes)",
                        )
                    if self._connection is None:
                        self._check_alive(alive, "HELLO")
            finally:
                for waiting in pending.values():
                    waiting.connection.close()
        self._connection.setblocking(True)

    def _admit(self, selector: selectors.BaseSelector, pending: dict) -> None:
        try:
            connection, _ = self._listener.accept()
        except (BlockingIOError, InterruptedError):
            return
        connection.setblocking(False)
        if self.family == "tcp":
            connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        if len(pending) >= MAX_PENDING_CONNECTIONS:
            oldest = min(pending.values(), key=lambda p: p.deadline)
            self._refuse(selector, pending, oldest, f"{MAX_PENDING_CONNECTIONS} others wait")
        pending[connection] = _PendingHello(connection, time.monotonic() + HELLO_DEADLINE_S)
        selector.register(connection, selectors.EVENT_READ)

    def _serve(self, selector: selectors.BaseSelector, pending: dict, waiting: _PendingHello) -> None:
        try:
            message = waiting.feed()
        except (CouplingError, OSError) as error:
            self._refuse(selector, pending, waiting, str(error))
            return
        if message is None:
            return
        if not self._proves_token(message):
            self._refuse(selector, pending, waiting, "HELLO with a wrong token")
            return
        selector.unregister(waiting.connection)
        del pending[waiting.connection]
        self._connection = waiting.connection

    def _refuse(
        self, selector: selectors.BaseSelector, pending: dict, waiting: _PendingHello, reason: str
    ) -> None:
        log.warning("dropped a connection to %s: %s", self.address, reason)
        selector.unregister(waiting.connection)
        del pending[waiting.connection]
        waiting.connection.close()

    def _receive(
        self, names: list[str], what: str, timeout: float, alive: Alive | None
    ) -> exchange.Message:
        return self._read_message(what, time.monotonic() + timeout, alive, timeout)

    def _send(self, name: str, message: bytes, timeout: float | None = None) -> None:
        if self._connection is None:
            raise CouplingError(f"no connection to {self.peer} to send {name}")
        timeout = self.timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        view = memoryview(message)
        try:
            while view:
                # A message larger than the socket's buffer waits for the peer to read it
                # (still finishing its step): that time is the peer's, not the exchange's
                if not self._ready(deadline, write=True):
                    raise PeerTimeout(f"{self.peer} did not read {name} within {timeout:g} s")
                self._connection.settimeout(max(deadline - time.monotonic(), 1e-3))
                view = view[self._connection.send(view):]
        except socket.timeout:
            raise PeerTimeout(
                f"{self.peer} did not read {name} within {timeout:g} s"
            ) from None
        except OSError as error:
            raise CouplingError(f"could not send to {self.peer}: {error}") from error

    def _ready(self, deadline: float, write: bool) -> bool:
        """Whether the connection can be written (or read) before ``deadline``; the time
        spent waiting for it counts in ``waiting_s`` (the peer's compute, seen from here)."""
        started = time.monotonic()
        try:
            remaining = deadline - started
            if remaining <= 0:
                return False
            connection = [self._connection]
            readable, writable, _ = select.select([] if write else connection, connection if write else [],
                                                  [], remaining)
            return bool(readable or writable)
        finally:
            self.waiting_s += time.monotonic() - started

    def _drop_peer(self) -> None:
        if self._connection is not None:
            self._connection.close()
            self._connection = None

    def _read_message(
        self, what: str, deadline: float, alive: Alive | None, timeout: float
    ) -> exchange.Message:
        self._wait_readable(what, deadline, alive, timeout)
        header = exchange.read_header(self._read_exact(exchange.HEADER_SIZE, what, deadline, timeout))
        counted = self._check_records(header, what)
        payload = self._read_exact(header.payload_bytes, what, deadline, timeout, counted)
        return exchange.decode_payload(header, payload)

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

    def _read_exact(
        self, size: int, what: str, deadline: float, timeout: float, counted: bool = False
    ) -> bytearray:
        """``size`` bytes. A size the coupler vouches for (``counted``: one record per particle
        it sent, or at most a chunk) is allocated at once and filled in place (the per-step
        path: no copy); any other is grown a chunk at a time as the bytes arrive, so a header
        that announces more than follows costs at most ``_RECEIVE_CHUNK``."""
        buffer = bytearray(size if counted or size <= _RECEIVE_CHUNK else 0)
        received = 0
        while received < size:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise self._timed_out(what, timeout)
            if received == len(buffer):
                buffer.extend(bytes(min(size - received, _RECEIVE_CHUNK)))
            if not self._ready(deadline, write=False):  # the rest not sent yet: the peer's time
                raise self._timed_out(what, timeout)
            self._connection.settimeout(max(deadline - time.monotonic(), 1e-3))
            try:
                count = self._connection.recv_into(memoryview(buffer)[received:])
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
    """One file per message in ``exchange_dir``, written as ``.NAME.tmp`` then renamed.

    ``exchange_dir`` is created with mode 0700; one that exists already is
    used only if it is a real directory (no symbolic link) of this user with
    mode 0700, and its stale message files are removed; anything else is
    refused with ``CouplingError`` before any peer is started on it.
    """

    def __init__(
        self,
        exchange_dir: Path,
        token: str | None = None,
        timeout: float = 120.0,
        peer: str = "pimpleFoam",
    ) -> None:
        super().__init__(token, timeout, peer)
        self.directory = _owner_only_directory(Path(exchange_dir))
        for stale in [*self.directory.glob("*.bin"), *self.directory.glob(".*.tmp")]:
            stale.unlink()
        self.address = f"file:{self.directory}"

    def close(self) -> None:
        try:
            self.directory.rmdir()  # only if every message was consumed
        except OSError:
            pass

    def _hello_text(self, side: str) -> str:
        """Over files a ``HELLO`` carries the HMAC proof of the token, never the token."""
        return exchange.hello_proof(self.token, side, self.address)

    def _await_hello(self, deadline: float, alive: Alive | None, timeout: float) -> None:
        while True:
            remaining = max(0.0, deadline - time.monotonic())
            try:
                message = self._receive(["hello-library.bin"], "HELLO", remaining, alive)
            except exchange.WireError as error:
                log.warning("dropped a HELLO file in %s: %s", self.directory, error)
                continue
            if self._proves_token(message):
                return
            log.warning("dropped a HELLO file in %s: HELLO with a wrong token", self.directory)

    def _receive(
        self, names: list[str], what: str, timeout: float, alive: Alive | None
    ) -> exchange.Message:
        path = self._wait_for_any(names, what, timeout, alive)
        return self._read_file(path, what)

    def _read_file(self, path: Path, what: str) -> exchange.Message:
        """The message in ``path``, consumed: header checked before the payload is read."""
        try:
            descriptor = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
        except OSError as error:
            path.unlink(missing_ok=True)  # a link itself, never what it points to
            raise CouplingError(
                f"{path}: got a symbolic link; accepted: a message file of {self.peer}"
                if error.errno == errno.ELOOP
                else f"cannot read {path}: {error.strerror}"
            ) from None
        try:
            path.unlink()  # consumed, whatever it holds
            info = os.fstat(descriptor)
            if not stat.S_ISREG(info.st_mode):
                raise CouplingError(f"{path}: not a regular file; accepted: a message file of {self.peer}")
            header = exchange.read_header(os.read(descriptor, exchange.HEADER_SIZE))
            self._check_records(header, what)
            if info.st_size - exchange.HEADER_SIZE != header.payload_bytes:
                raise exchange.WireError(
                    "length",
                    f"file {path.name} holds {info.st_size - exchange.HEADER_SIZE} payload bytes; "
                    f"its header announces {header.payload_bytes}",
                )
            # the file's own size bounds the read (checked above): one read, no chunks
            payload = os.read(descriptor, header.payload_bytes)
            if len(payload) != header.payload_bytes:
                raise exchange.WireError("length", f"file {path.name} shrank while it was read")
            return exchange.decode_payload(header, payload)
        finally:
            os.close(descriptor)

    def _send(self, name: str, message: bytes, timeout: float | None = None) -> None:
        temporary = self.directory / f".{name}.tmp"
        try:
            descriptor = os.open(temporary, _FILE_FLAGS, 0o600)
        except FileExistsError:  # left by a run that died while writing
            temporary.unlink()
            descriptor = os.open(temporary, _FILE_FLAGS, 0o600)
        with os.fdopen(descriptor, "wb") as stream:
            os.fchmod(descriptor, 0o600)  # whatever the umask
            stream.write(message)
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
                    if os.path.lexists(path):
                        return path
                self._check_alive(alive, what)
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise self._timed_out(what, timeout)
                time.sleep(min(pause, remaining))
                pause = min(pause * 1.5, _FILE_SLEEP_MAX_S)
        finally:
            self.waiting_s += time.monotonic() - started


def _owner_only_directory(directory: Path) -> Path:
    """``directory`` (its parent resolved, itself not), created 0700 or checked to be ours and 0700."""
    parent = directory.parent.resolve()
    parent.mkdir(parents=True, exist_ok=True)
    path = parent / directory.name
    accepted = (
        "accepted: none (the coupler creates it) or a directory of this user with mode 0700; "
        "remove it and run again"
    )
    try:
        os.mkdir(path, 0o700)
    except FileExistsError:
        info = os.lstat(path)
        if stat.S_ISLNK(info.st_mode):
            raise CouplingError(
                f"exchange directory {path}: got a symbolic link to {os.readlink(path)}; {accepted}"
            ) from None
        if not stat.S_ISDIR(info.st_mode):
            raise CouplingError(f"exchange directory {path}: got a file, not a directory; {accepted}") from None
        if info.st_uid != os.geteuid():
            raise CouplingError(
                f"exchange directory {path}: got one owned by uid {info.st_uid}; {accepted}"
            ) from None
        if stat.S_IMODE(info.st_mode) != 0o700:
            raise CouplingError(
                f"exchange directory {path}: got mode {stat.S_IMODE(info.st_mode):04o}; {accepted}"
            ) from None
        return path
    descriptor = os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    try:
        os.fchmod(descriptor, 0o700)  # the umask may have taken owner bits off
    finally:
        os.close(descriptor)
    return path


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
