"""The bounded handshake and the token off the disk (issue 9; docs/wire-format.md, "Handshake").

Socket side: bad clients (silent, oversized, garbage, trickling, wrong token,
another kind first) connect before the real peer, which must still get in at
once; none of them makes the coupler allocate what it announces. File side:
the token never reaches the disk, the exchange directory is ours alone (0700),
every message file 0600, and nothing is followed through a symbolic link.
"""

from __future__ import annotations

import logging
import os
import socket
import stat
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from fakes.participants import FakeFluid, stand_in_scene

from workflow import transport as transport_module
from workflow import exchange
from workflow.exchange import HydroForces, ParticleStates
from workflow.coupler import run_scene
from workflow.errors import CouplingError, PeerTimeout
from workflow.transport import FileTransport, SocketTransport

GIB = 1 << 30
FAMILIES = ["unix", "tcp"]


# --------------------------------------------------------------------------- clients


def connect(address: str, timeout: float = 5.0) -> socket.socket:
    scheme, _, rest = address.partition(":")
    if scheme == "unix":
        client = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        client.settimeout(timeout)
        client.connect(rest)
    else:
        host, _, port = rest.rpartition(":")
        client = socket.create_connection((host, int(port)), timeout=timeout)
    client.settimeout(timeout)
    return client


def raw_header(kind: int, count: int, payload_bytes: int) -> bytes:
    record = np.zeros(1, exchange.HEADER_DTYPE)
    record["magic"], record["version"], record["kind"] = exchange.MAGIC, exchange.VERSION, kind
    record["count"], record["payload_bytes"] = count, payload_bytes
    return record.tobytes()


def closed_by_server(client: socket.socket, within: float) -> bool:
    """Whether the server closes ``client`` within ``within`` s (EOF or reset, no HELLO reply)."""
    client.settimeout(within)
    try:
        return client.recv(1) == b""
    except ConnectionResetError:
        return True
    except socket.timeout:
        return False


class RealPeer(threading.Thread):
    """The library's side of the handshake, started after ``delay`` s."""

    def __init__(self, address: str, token: str, delay: float = 0.0) -> None:
        super().__init__(daemon=True)
        self.address, self.token, self.delay = address, token, delay
        self.reply: str | None = None
        self.error: BaseException | None = None
        self.connection: socket.socket | None = None

    def run(self) -> None:
        time.sleep(self.delay)
        try:
            self.connection = connect(self.address)
            self.connection.sendall(exchange.encode_hello(self.token))
            reader = self.connection.makefile("rb")
            self.reply = exchange.decode(reader.read(exchange.HEADER_SIZE + len(self.token))).text
        except BaseException as error:  # noqa: BLE001 - reported by the test
            self.error = error


def real_peer_gets_in(transport, delay: float) -> float:
    """A real peer connects ``delay`` s from now: the seconds ``accept`` took, once it answered it."""
    peer = RealPeer(transport.address, transport.token, delay=delay)
    peer.start()
    started = time.monotonic()
    transport.accept(timeout=30.0)
    waited = time.monotonic() - started
    peer.join(5.0)
    assert peer.reply == transport.token, peer.error
    return waited


@pytest.fixture(params=FAMILIES)
def listening(request, tmp_path):
    made = SocketTransport(tmp_path, request.param, timeout=30.0, peer="library")
    yield made
    made.close()


# --------------------------------------------------------------------------- sockets


def test_oversized_hello_announced_by_a_tcp_client_is_dropped_without_allocating(tmp_path, caplog):
    transport = SocketTransport(tmp_path, "tcp", timeout=30.0, peer="library")
    bad = connect(transport.address)
    bad.sendall(raw_header(exchange.Kind.HELLO, GIB, GIB))  # 1 GiB announced, nothing follows
    worse = connect(transport.address)
    worse.sendall(raw_header(exchange.Kind.HELLO, 256, 256) + b"f" * 100)  # in bounds, never finished
    peer = RealPeer(transport.address, transport.token, delay=0.2)
    tracemalloc.start()
    try:
        peer.start()
        transport.accept(timeout=30.0)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    peer.join(5.0)
    try:
        assert peer.error is None and peer.reply == transport.token
        # Before the fix the coupler allocated the announced 1 GiB (1.1 GB resident);
        # now a pending HELLO holds at most 48 + 256 bytes. 4 MB is the room for the
        # selector, logging and the peer thread's own allocations.
        assert peak < 4e6, f"{peak / 1e6:.1f} MB traced during accept"
        assert closed_by_server(bad, within=1.0)
        assert closed_by_server(worse, within=1.0)  # closed once the real peer was accepted
        assert "count: got 1073741824 for HELLO; accepted: 1 to 256" in caplog.text
    finally:
        bad.close()
        worse.close()
        transport.close()


def test_silent_client_does_not_keep_the_real_peer_out(listening):
    silent = connect(listening.address)
    try:
        waited = real_peer_gets_in(listening, delay=0.2)
        # The real peer is served beside the silent one, not after its HELLO deadline
        assert waited < min(2.0, transport_module.HELLO_DEADLINE_S)
    finally:
        silent.close()


def test_several_bad_clients_at_once_do_not_keep_the_real_peer_out(listening, caplog):
    caplog.set_level(logging.WARNING)
    clients = []
    silent = connect(listening.address)
    oversized = connect(listening.address)
    oversized.sendall(raw_header(exchange.Kind.HELLO, GIB, GIB))
    garbage = connect(listening.address)
    garbage.sendall(b"NOT A MESSAGE, just 48 bytes of garbage, padded!")
    wrong_token = connect(listening.address)
    wrong_token.sendall(exchange.encode_hello("f" * 32))
    states_first = connect(listening.address)
    states_first.sendall(raw_header(exchange.Kind.STATES, 1000, 96_000))
    half_then_gone = connect(listening.address)
    half_then_gone.sendall(exchange.encode_hello(listening.token)[:20])
    half_then_gone.close()
    loris = connect(listening.address)
    clients += [silent, oversized, garbage, wrong_token, states_first, loris]
    stop = threading.Event()

    def trickle():  # the right HELLO, one byte every 0.2 s: whole only after 14 s
        for byte in exchange.encode_hello(listening.token):
            if stop.wait(0.2):
                return
            try:
                loris.send(bytes([byte]))
            except OSError:
                return

    trickler = threading.Thread(target=trickle, daemon=True)
    trickler.start()
    try:
        waited = real_peer_gets_in(listening, delay=0.3)
        assert waited < 2.0
        for client in (oversized, garbage, wrong_token, states_first):
            assert closed_by_server(client, within=1.0)
        for reason in (
            "count: got 1073741824 for HELLO",
            "magic: got b'NOT '",
            "HELLO with a wrong token",
            "kind: got STATES as the first message; expected HELLO",
            "before its HELLO was whole",
        ):
            assert reason in caplog.text
    finally:
        stop.set()
        trickler.join(2.0)
        for client in clients:
            client.close()


def test_slow_loris_is_dropped_at_its_hello_deadline(tmp_path, monkeypatch, caplog):
    monkeypatch.setattr(transport_module, "HELLO_DEADLINE_S", 0.5)
    transport = SocketTransport(tmp_path, "unix", timeout=30.0, peer="library")
    outcome = {}

    def accept():
        try:
            transport.accept(timeout=2.0)
        except PeerTimeout as error:
            outcome["timeout"] = (str(error), time.monotonic())

    loris = connect(transport.address)
    started = time.monotonic()
    waiter = threading.Thread(target=accept)
    waiter.start()
    closed_at = None
    for byte in exchange.encode_hello(transport.token):
        try:
            loris.send(bytes([byte]))
        except OSError:
            closed_at = time.monotonic()
            break
        if closed_by_server(loris, within=0.1):
            closed_at = time.monotonic()
            break
    waiter.join(5.0)
    loris.close()
    transport.close()
    assert closed_at is not None
    # dropped at its own 0.5 s deadline (one 0.2 s poll of slack), long before the 2 s of the wait
    assert 0.4 < closed_at - started < 1.0
    message, ended = outcome["timeout"]
    assert "did not connect" in message and "within 2 s (coupling.timeout)" in message
    assert 1.9 < ended - started < 3.0
    assert "no whole HELLO within 0.5 s of connecting" in caplog.text


def test_wrong_token_is_dropped_without_an_answer(listening, caplog):
    wrong = connect(listening.address)
    wrong.sendall(exchange.encode_hello("0" * 32))
    try:
        real_peer_gets_in(listening, delay=0.3)
        assert closed_by_server(wrong, within=1.0)  # no HELLO came back: EOF at once
        assert "HELLO with a wrong token" in caplog.text
    finally:
        wrong.close()


def test_handshake_still_times_out_at_coupling_timeout_with_only_bad_clients(listening):
    silent = connect(listening.address)
    started = time.monotonic()
    with pytest.raises(PeerTimeout, match=r"within 1 s \(coupling.timeout\)"):
        listening.accept(timeout=1.0)
    assert 1.0 <= time.monotonic() - started < 1.6
    silent.close()


def test_a_flood_of_connections_is_capped_and_the_real_peer_gets_in(listening, caplog):
    flood = []

    def open_many():
        for _ in range(2 * transport_module.MAX_PENDING_CONNECTIONS):
            try:
                flood.append(connect(listening.address, timeout=2.0))
            except OSError:
                pass

    flooder = threading.Thread(target=open_many, daemon=True)
    flooder.start()
    try:
        waited = real_peer_gets_in(listening, delay=0.5)
        assert waited < 3.0
        assert f"{transport_module.MAX_PENDING_CONNECTIONS} others wait" in caplog.text
    finally:
        flooder.join(5.0)
        for client in flood:
            client.close()


def states_of(count: int) -> ParticleStates:
    return ParticleStates(
        id=np.arange(count), flags=np.zeros(count), radius=np.full(count, 0.005),
        position=np.zeros((count, 3)), velocity=np.zeros((count, 3)),
        angular_velocity=np.zeros((count, 3)),
    )


def shaken_hands(transport) -> socket.socket:
    peer = RealPeer(transport.address, transport.token)
    peer.start()
    transport.accept(timeout=10.0)
    peer.join(5.0)
    return peer.connection


def test_forces_with_another_count_than_the_particles_sent_are_refused_from_the_header(tmp_path):
    transport = SocketTransport(tmp_path, "unix", timeout=10.0, peer="library")
    peer = shaken_hands(transport)
    try:
        transport.send_states(1, 1e-3, states_of(3))
        # the most records of 88 bytes within the codec's 1 GiB bound, not 3
        count = exchange.max_count(exchange.Kind.FORCES)
        peer.sendall(raw_header(exchange.Kind.FORCES, count, count * exchange.FORCE_DTYPE.itemsize))
        tracemalloc.start()
        try:
            started = time.monotonic()
            with pytest.raises(exchange.WireError) as caught:
                transport.receive_forces(1, timeout=5.0)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        assert caught.value.field == "count"
        assert "expected 3, one per particle sent" in str(caught.value)
        assert time.monotonic() - started < 1.0  # from the header, not after the 5 s wait
        assert peak < 1e6
    finally:
        peer.close()
        transport.close()


def test_a_payload_is_grown_as_it_arrives_not_allocated_from_the_header(tmp_path):
    # STATES(0) of a particle participant comes before any particle was sent, so only the
    # codec's 1 GiB bounds its count; a peer that announces it and stalls costs a chunk.
    transport = SocketTransport(tmp_path, "unix", timeout=10.0, peer="particles")
    peer = shaken_hands(transport)
    try:
        count = exchange.max_count(exchange.Kind.STATES)
        peer.sendall(raw_header(exchange.Kind.STATES, count, count * 96) + bytes(1000))
        tracemalloc.start()
        try:
            with pytest.raises(PeerTimeout):
                transport.receive_states(0, 0.0, timeout=0.5)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        # the 1 MiB receive chunk and its bytes object, not the announced 1 GiB
        assert peak < 4e6, f"{peak / 1e6:.1f} MB"
    finally:
        peer.close()
        transport.close()


# --------------------------------------------------------------------------- files


def test_file_hello_files_carry_the_proof_not_the_token(tmp_path):
    transport = FileTransport(tmp_path / "exchange", timeout=10.0, peer="library")
    seen = {}

    def library():
        directory = transport.directory
        # written under a temporary name and renamed, as the library does: the coupler
        # polls meanwhile and must never see half a file
        (directory / ".hello-library.bin.tmp").write_bytes(
            exchange.encode_hello(exchange.hello_proof(transport.token, "library", transport.address))
        )
        os.replace(directory / ".hello-library.bin.tmp", directory / "hello-library.bin")
        deadline = time.monotonic() + 5.0
        while not (directory / "hello-coupler.bin").exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        seen["bytes"] = (directory / "hello-coupler.bin").read_bytes()
        seen["mode"] = stat.S_IMODE(os.stat(directory / "hello-coupler.bin").st_mode)

    thread = threading.Thread(target=library)
    thread.start()
    transport.accept(timeout=10.0)
    thread.join(6.0)
    reply = exchange.decode(seen["bytes"]).text
    assert reply == exchange.hello_proof(transport.token, "coupler", transport.address)
    assert transport.token.encode() not in seen["bytes"]
    assert seen["mode"] == 0o600


def test_file_hello_with_the_token_itself_is_refused(tmp_path, caplog):
    # The old file HELLO (the token in clear) no longer proves anything.
    transport = FileTransport(tmp_path / "exchange", timeout=1.0, peer="library")
    (transport.directory / "hello-library.bin").write_bytes(exchange.encode_hello(transport.token))
    with pytest.raises(PeerTimeout):
        transport.accept(timeout=1.0)
    assert "HELLO with a wrong token" in caplog.text


def test_oversized_hello_file_is_dropped_from_its_header(tmp_path, caplog):
    transport = FileTransport(tmp_path / "exchange", timeout=1.0, peer="library")
    (transport.directory / "hello-library.bin").write_bytes(raw_header(exchange.Kind.HELLO, GIB, GIB))
    with pytest.raises(PeerTimeout):
        transport.accept(timeout=1.0)
    assert "count: got 1073741824 for HELLO" in caplog.text
    assert not (transport.directory / "hello-library.bin").exists()  # consumed


class RecordingFakeFluid(FakeFluid):
    """The fake fluid, remembering the token it was given (to look for it on disk)."""

    tokens: list[str] = []

    def environment(self, transport):
        RecordingFakeFluid.tokens.append(transport.token)
        return super().environment(transport)


def test_token_never_touches_the_disk_with_the_file_transport(tmp_path):
    scene, derived = stand_in_scene(transport="file", steps=4)
    RecordingFakeFluid.tokens = []
    run_dir = tmp_path / "run"
    summary = run_scene(
        scene, run_dir, fluid=RecordingFakeFluid(scene, derived), progress=False, derived=derived
    )
    assert summary["status"] == "completed", summary.get("reason")
    (token,) = RecordingFakeFluid.tokens
    scanned = 0
    for path in run_dir.rglob("*"):
        if path.is_file() and not path.is_symlink():
            data = path.read_bytes()
            assert token.encode() not in data, path
            assert token.upper().encode() not in data, path
            scanned += 1
    assert scanned >= 5  # scene.yaml, logs, particles.h5, summary.json, ...


def test_exchange_dir_is_0700_and_files_0600_whatever_the_umask(tmp_path):
    old = os.umask(0)  # a umask that would leave everything open
    try:
        transport = FileTransport(tmp_path / "exchange", timeout=1.0)
        transport.send_states(1, 1e-3, states_of(2))
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.lstat(tmp_path / "exchange").st_mode) == 0o700
    (message,) = list((tmp_path / "exchange").iterdir())
    assert message.name == "states-00000001.bin"
    assert stat.S_IMODE(os.lstat(message).st_mode) == 0o600


def test_existing_exchange_dir_with_mode_0777_is_refused_and_left_alone(tmp_path):
    directory = tmp_path / "exchange"
    directory.mkdir()
    directory.chmod(0o777)
    (directory / "notes.txt").write_text("someone's")
    with pytest.raises(CouplingError, match=r"exchange directory .*: got mode 0777; accepted: none"):
        FileTransport(directory)
    assert stat.S_IMODE(directory.stat().st_mode) == 0o777
    assert (directory / "notes.txt").read_text() == "someone's"


def test_exchange_dir_that_is_a_symlink_is_refused_and_its_target_left_alone(tmp_path):
    target = tmp_path / "elsewhere"
    target.mkdir(mode=0o700)
    (target / "forces-00000001.bin").write_bytes(b"not ours to delete")
    (tmp_path / "exchange").symlink_to(target)
    with pytest.raises(CouplingError, match=r"got a symbolic link to .*elsewhere; accepted"):
        FileTransport(tmp_path / "exchange")
    assert (target / "forces-00000001.bin").read_bytes() == b"not ours to delete"


def test_exchange_path_that_is_a_file_is_refused(tmp_path):
    (tmp_path / "exchange").write_text("a file")
    with pytest.raises(CouplingError, match="got a file, not a directory"):
        FileTransport(tmp_path / "exchange")


@pytest.mark.skipif(os.geteuid() != 0, reason="giving a directory to another user needs root")
def test_exchange_dir_of_another_user_is_refused(tmp_path):
    directory = tmp_path / "exchange"
    directory.mkdir(mode=0o700)
    os.chown(directory, 65534, 65534)
    with pytest.raises(CouplingError, match="got one owned by uid 65534"):
        FileTransport(directory)


def test_symlinked_message_file_is_refused_not_followed(tmp_path):
    transport = FileTransport(tmp_path / "exchange", timeout=2.0)
    target = tmp_path / "target.bin"
    forces = exchange.encode_forces(1, 1e-3, HydroForces.zeros(np.arange(2)))
    target.write_bytes(forces)
    (transport.directory / "forces-00000001.bin").symlink_to(target)
    with pytest.raises(CouplingError, match="got a symbolic link; accepted: a message file"):
        transport.receive_forces(1)
    assert target.read_bytes() == forces  # read through nothing, deleted nothing
    assert not os.path.lexists(transport.directory / "forces-00000001.bin")


def test_run_with_a_symlinked_exchange_dir_fails_before_the_fluid_starts(tmp_path):
    scene, derived = stand_in_scene(transport="file")
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir(mode=0o700)
    (run_dir / "exchange").symlink_to(elsewhere)
    pid_file = tmp_path / "pids"
    fluid = FakeFluid(scene, derived, "--pid-file", str(pid_file))
    summary = run_scene(scene, run_dir, fluid=fluid, progress=False, derived=derived)
    assert summary["status"] == "failed"
    assert "exchange directory" in summary["reason"] and "symbolic link" in summary["reason"]
    assert not pid_file.exists()  # the fake fluid was never started


# --------------------------------------------------------------------------- the real library


@pytest.mark.system
def test_real_pimplefoam_over_files_completes_without_the_token_on_disk(tmp_path):
    from adapters.openfoam import OpenFOAMFluid
    from workflow.scene.derived import derive
    from workflow.scene import load_scene

    tokens = []

    class Recording(OpenFOAMFluid):
        def environment(self, transport):
            tokens.append(transport.token)
            return super().environment(transport)

    scene = load_scene("sphere-at-rest", overrides=["coupling.transport=file"])
    derived = derive(scene)
    run_dir = tmp_path / "run"
    summary = run_scene(scene, run_dir, fluid=Recording(scene, derived), progress=False, derived=derived)
    assert summary["status"] == "completed", summary.get("reason")
    (token,) = tokens
    for path in run_dir.rglob("*"):
        if path.is_file() and not path.is_symlink():
            assert token.encode() not in path.read_bytes(), path
    assert "connected to the coupler at file:" in (run_dir / "logs" / "pimpleFoam.log").read_text()


@pytest.mark.system
def test_real_pimplefoam_connects_past_a_silent_and_an_oversized_tcp_client(tmp_path):
    from adapters.openfoam import OpenFOAMFluid
    from workflow.scene.derived import derive
    from workflow.scene import load_scene

    intruders = []

    class Crowded(OpenFOAMFluid):
        def start(self, transport):  # the bad clients connect first, then pimpleFoam starts
            intruders.append(connect(transport.address))
            oversized = connect(transport.address)
            oversized.sendall(raw_header(exchange.Kind.HELLO, GIB, GIB))
            intruders.append(oversized)
            super().start(transport)

    scene = load_scene("sphere-at-rest", overrides=["coupling.socket=tcp"])
    derived = derive(scene)
    try:
        summary = run_scene(
            scene, tmp_path / "run", fluid=Crowded(scene, derived), progress=False, derived=derived
        )
    finally:
        for client in intruders:
            client.close()
    assert summary["status"] == "completed", summary.get("reason")
    coupler_log = (tmp_path / "run" / "logs" / "coupler.log").read_text()
    assert "count: got 1073741824 for HELLO" in coupler_log


def test_initial_states_with_another_count_than_the_scene_are_refused_from_the_header(tmp_path):
    # The YADE participant knows its spheres before STATES(0) (expect_records): a client
    # announcing 2^20 of them is refused from the header, not read.
    transport = SocketTransport(tmp_path, "unix", timeout=10.0, peer="yade")
    peer = shaken_hands(transport)
    try:
        transport.expect_records(2)
        peer.sendall(raw_header(exchange.Kind.STATES, 1 << 20, (1 << 20) * exchange.STATE_DTYPE.itemsize))
        with pytest.raises(exchange.WireError) as caught:
            transport.receive_states(0, 0.0, timeout=5.0)
        assert caught.value.field == "count"
        assert "expected 2" in str(caught.value)
    finally:
        peer.close()
        transport.close()
