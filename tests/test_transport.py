"""Integration tests of workflow/transport.py against tests/fakes/fake_fluid.py."""

import os
import socket
import stat
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from workflow import exchange, processes
from workflow.exchange import HydroForces, ParticleStates
from workflow.errors import CouplingError, PeerTimeout
from workflow.transport import FileTransport, SocketTransport, open_transport

FAKE_FLUID = Path(__file__).parent / "fakes" / "fake_fluid.py"


def states_of(count: int = 3) -> ParticleStates:
    rng = np.random.default_rng(7)
    return ParticleStates(
        id=np.arange(10, 10 + count),
        flags=np.zeros(count),
        radius=np.full(count, 0.005),
        position=rng.random((count, 3)),
        velocity=rng.random((count, 3)),
        angular_velocity=rng.random((count, 3)),
    )


def start_fake(transport, tmp_path: Path, *options: str) -> processes.Program:
    env = {**os.environ, "ENTRAIN_EXCHANGE": transport.address, "ENTRAIN_TOKEN": transport.token}
    return processes.Program(
        "fake_fluid", [sys.executable, str(FAKE_FLUID), *options], tmp_path,
        tmp_path / "fake_fluid.log", env,
    ).start()


@pytest.fixture(params=["unix", "tcp", "file"])
def transport(request, tmp_path):
    if request.param == "file":
        made = open_transport("file", tmp_path, timeout=10.0, peer="fake_fluid")
    else:
        made = open_transport("socket", tmp_path, request.param, timeout=10.0, peer="fake_fluid")
    yield made
    made.close()


def test_two_steps_of_linear_drag(transport, tmp_path):
    with processes.supervised(grace=1.0):
        fake = start_fake(transport, tmp_path, "--drag", "0.25")
        transport.accept(alive=fake.alive)
        states = states_of(4)
        for step in (1, 2):
            transport.send_states(step, step * 1e-3, states, final=step == 2)
            forces = transport.receive_forces(step, alive=fake.alive)
            np.testing.assert_array_equal(forces.id, states.id)
            np.testing.assert_allclose(forces.force, -0.25 * states.velocity, rtol=1e-15)
            np.testing.assert_allclose(forces.slip_rms, step * 1e-6)
        assert fake.wait(5) == 0
    assert transport.waiting_s > 0


@pytest.mark.parametrize("kind", ["unix", "tcp"])
def test_a_peer_slow_to_read_a_large_message_counts_as_waiting(kind, tmp_path):
    """STATES of 60 000 spheres (about 6 MB, beyond a socket's buffers) sent to a fluid that
    reads 0.5 s late: the coupler's send blocks for it, and that time is the fluid's
    (``waiting_s``, the time split's ``fluid``), not the exchange's. Measured: the whole
    exchange's time less ``waiting_s`` is the copying, well under 0.25 s."""
    transport = open_transport("socket", tmp_path, kind, timeout=10.0, peer="fake_fluid")
    try:
        with processes.supervised(grace=1.0):
            fake = start_fake(transport, tmp_path, "--late-read-s", "0.5")
            transport.accept(alive=fake.alive)
            states = states_of(60_000)
            started, waited = time.perf_counter(), transport.waiting_s
            transport.send_states(1, 1e-3, states, final=True)
            transport.receive_forces(1, alive=fake.alive)
            elapsed, waiting = time.perf_counter() - started, transport.waiting_s - waited
            assert fake.wait(5) == 0
    finally:
        transport.close()
    assert elapsed >= 0.5
    assert waiting >= 0.45, (elapsed, waiting)  # the late read, less the scheduler's slack
    assert elapsed - waiting < 0.25, (elapsed, waiting)


def test_addresses_and_permissions(tmp_path):
    unix = SocketTransport(tmp_path, "unix")
    assert unix.address == f"unix:{tmp_path.resolve() / 'entrain.sock'}"
    assert stat.S_IMODE(os.stat(tmp_path / "entrain.sock").st_mode) == 0o600
    unix.close()
    assert not (tmp_path / "entrain.sock").exists()

    tcp = SocketTransport(tmp_path, "tcp")
    host, port = tcp._listener.getsockname()
    assert host == "127.0.0.1" and tcp.address == f"tcp:127.0.0.1:{port}"
    tcp.close()

    files = FileTransport(tmp_path / "exchange")
    assert files.address == f"file:{(tmp_path / 'exchange').resolve()}"
    assert len(files.token) == 32 and int(files.token, 16) >= 0
    files.close()


def test_token_is_fresh_per_transport_and_never_written(tmp_path):
    one, two = FileTransport(tmp_path / "a"), FileTransport(tmp_path / "b")
    assert one.token != two.token
    for path in tmp_path.rglob("*"):
        if path.is_file():
            assert one.token.encode() not in path.read_bytes()


def test_wrong_token_is_refused_and_the_wait_goes_on(transport, tmp_path, caplog):
    with processes.supervised(grace=1.0):
        fake = start_fake(transport, tmp_path, "--bad-token", "--retry")
        transport.accept(alive=fake.alive)  # the second HELLO, with the right token
        transport.send_states(1, 1e-3, states_of(), final=True)
        transport.receive_forces(1, alive=fake.alive)
        assert fake.wait(5) == 0
    assert "wrong token" in caplog.text
    assert "HELLO with a wrong token refused" in fake.log_tail()


def test_a_peer_that_dies_is_reported_at_once_not_after_the_timeout(transport):
    started = time.monotonic()
    with pytest.raises(CouplingError, match="exited while the coupler waited"):
        transport.accept(timeout=30, alive=lambda: False)
    assert time.monotonic() - started < 1.0


def test_silence_is_a_peer_timeout_naming_peer_and_step(transport, tmp_path):
    with processes.supervised(grace=1.0):
        fake = start_fake(transport, tmp_path, "--hang-at", "1")
        transport.accept(alive=fake.alive)
        transport.send_states(1, 1e-3, states_of())
        started = time.monotonic()
        with pytest.raises(PeerTimeout, match=r"fake_fluid sent no FORCES\(1\) within 0.5 s"):
            transport.receive_forces(1, timeout=0.5, alive=fake.alive)
        assert 0.5 <= time.monotonic() - started < 2.0


def test_garbage_is_a_wire_error(transport, tmp_path):
    with processes.supervised(grace=1.0):
        fake = start_fake(transport, tmp_path, "--garbage")
        transport.accept(alive=fake.alive)
        transport.send_states(1, 1e-3, states_of())
        with pytest.raises(exchange.WireError) as caught:
            transport.receive_forces(1, alive=fake.alive)
        assert caught.value.field == "magic"


def test_error_message_from_the_library_is_raised_with_its_text(tmp_path):
    transport = FileTransport(tmp_path / "exchange", timeout=2.0)
    (transport.directory / "stop-library.bin").write_bytes(
        exchange.encode_error(3, 3e-3, "entrainIBM: particle 0 left the uniform box")
    )
    with pytest.raises(CouplingError, match="particle 0 left the uniform box"):
        transport.receive_forces(3)


def test_file_transport_clears_stale_messages_and_consumes_what_it_reads(tmp_path):
    directory = tmp_path / "exchange"
    directory.mkdir(mode=0o700)  # a directory of ours, left by a run that died
    (directory / "forces-00000001.bin").write_bytes(b"stale")
    (directory / ".states-00000001.bin.tmp").write_bytes(b"stale")
    transport = FileTransport(directory, timeout=2.0)
    assert list(directory.iterdir()) == []
    transport.send_states(1, 1e-3, states_of())
    assert [p.name for p in directory.iterdir()] == ["states-00000001.bin"]
    (directory / "forces-00000001.bin").write_bytes(exchange.encode_forces(1, 1e-3, zero_forces()))
    transport.receive_forces(1)
    assert not (directory / "forces-00000001.bin").exists()


def zero_forces() -> HydroForces:
    return HydroForces.zeros(states_of().id)


def test_wrong_step_is_refused_naming_the_step(tmp_path):
    transport = FileTransport(tmp_path / "exchange", timeout=2.0)
    # a FORCES(2) body in the file of step 1
    (transport.directory / "forces-00000001.bin").write_bytes(
        exchange.encode_forces(2, 2e-3, zero_forces())
    )
    with pytest.raises(exchange.WireError) as caught:
        transport.receive_forces(1)
    assert caught.value.field == "step"


def test_unix_socket_path_too_long_is_refused_with_the_way_out(tmp_path):
    deep = tmp_path / ("d" * 100)
    deep.mkdir()
    with pytest.raises(CouplingError, match="coupling.socket: tcp"):
        SocketTransport(deep, "unix")


def test_tcp_refuses_other_addresses_only_listens_on_loopback(tmp_path):
    transport = SocketTransport(tmp_path, "tcp")
    port = int(transport.address.rsplit(":", 1)[1])
    try:
        external = [
            info[4][0]
            for info in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)
            if not info[4][0].startswith("127.")
        ]
    except socket.gaierror:
        external = []
    for address in external:
        with pytest.raises(OSError):
            socket.create_connection((address, port), timeout=1.0)
    transport.close()


def test_particle_side_roles_reversed_over_a_named_socket(tmp_path):
    # A particle participant (YADE) connects to its own socket and sends STATES;
    # the coupler sends FORCES. A peer in a thread plays the particle side.
    transport = SocketTransport(tmp_path, "unix", timeout=5.0, peer="particles", socket_name="dem.sock")
    assert transport.address == f"unix:{tmp_path.resolve() / 'dem.sock'}"
    states = states_of(2)
    received = {}

    def particle_side():
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as peer:
            peer.connect(str(tmp_path / "dem.sock"))
            peer.settimeout(5.0)
            peer.sendall(exchange.encode_hello(transport.token))
            reader = peer.makefile("rb")
            received["hello"] = exchange.decode(reader.read(exchange.HEADER_SIZE + 32)).text
            peer.sendall(exchange.encode_states(0, 0.0, states))
            header = exchange.read_header(reader.read(exchange.HEADER_SIZE))
            received["forces"] = exchange.decode_payload(header, reader.read(header.payload_bytes))
            peer.sendall(exchange.encode_states(1, 0.001 + 1e-6, states))  # the wrong time

    thread = threading.Thread(target=particle_side)
    thread.start()
    try:
        transport.accept()
        assert not (tmp_path / "dem.sock").exists()  # removed once accepted
        initial = transport.receive_states(0, 0.0)
        np.testing.assert_array_equal(initial.position, states.position)
        transport.send_forces(1, 0.001, HydroForces.zeros(states.id))
        with pytest.raises(exchange.WireError, match=r"time: got 0.001001 s in STATES\(1\); expected 0.001 s"):
            transport.receive_states(1, 0.001)
    finally:
        thread.join(5.0)
        transport.close()
    assert received["hello"] == transport.token
    assert (received["forces"].kind, received["forces"].step) == (exchange.Kind.FORCES, 1)
