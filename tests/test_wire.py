"""Unit tests of the codec and records of workflow/exchange against the example bytes of tests/data/wire/.

The expected values are the ones listed in tests/data/wire/README.md (written
by make_examples.py with plain ``struct``, independent of the codec). Debian's
``/usr/bin/python3`` runs the same package: tests/test_exchange.py.
"""

import subprocess
from pathlib import Path

import numpy as np
import pytest

from workflow import exchange
from workflow.exchange import FLAG_FIXED, HydroForces, ParticleStates
from workflow.errors import CouplingError

EXAMPLES = Path(__file__).parent / "data" / "wire"


def example(name: str) -> bytes:
    return (EXAMPLES / name).read_bytes()


def test_record_sizes_match_the_document():
    assert exchange.HEADER_SIZE == 48
    assert exchange.VERSION == 3
    assert exchange.HEADER_DTYPE.fields["courant"][1] == 40  # float64 at offset 40
    assert exchange.STATE_DTYPE.itemsize == 96
    assert exchange.FORCE_DTYPE.itemsize == 88
    assert exchange.FORCE_DTYPE.fields["probe_velocity"][1] == 64  # 3 x float64 at offset 64


def test_hello_example():
    message = exchange.decode(example("hello.bin"))
    assert message.kind is exchange.Kind.HELLO
    assert (message.step, message.time, message.header.flags) == (0, 0.0, 0)
    assert message.header.count == 32
    assert message.text == "0123456789abcdef0123456789abcdef"
    assert exchange.encode_hello(message.text) == example("hello.bin")


def example_states() -> ParticleStates:
    return ParticleStates(
        id=[7, 42],
        flags=[0, FLAG_FIXED],
        radius=[0.0075, 0.0005],
        position=[[0.01, -0.02, 0.03], [-1.5, 2.25, 0.001]],
        velocity=[[0.1, 0.0, -0.25], [0.0, 0.0, 0.0]],
        angular_velocity=[[0.0, 5.0, 0.0], [0.0, 0.0, 0.0]],
    )


def test_states_example():
    message = exchange.decode(example("states.bin"))
    expected = example_states()
    assert message.kind is exchange.Kind.STATES
    assert (message.step, message.time) == (12, 0.006)
    assert message.header.final
    states = message.states
    np.testing.assert_array_equal(states.id, expected.id)
    np.testing.assert_array_equal(states.flags, expected.flags)
    np.testing.assert_array_equal(states.fixed, [False, True])
    for field in ("radius", "position", "velocity", "angular_velocity"):
        np.testing.assert_array_equal(getattr(states, field), getattr(expected, field))
    assert exchange.encode_states(12, 0.006, expected, final=True) == example("states.bin")
    assert not message.header.write


def test_states_write_example():
    """Bit 1 WRITE: the fluid writes step n (a checkpoint); FINAL unset."""
    message = exchange.decode(example("states-write.bin"))
    assert (message.step, message.time, message.header.flags) == (11, 0.0055, exchange.FLAG_WRITE)
    assert message.header.write and not message.header.final
    np.testing.assert_array_equal(message.states.id, example_states().id)
    assert exchange.encode_states(11, 0.0055, example_states(), write=True) == example("states-write.bin")
    both = exchange.decode(exchange.encode_states(11, 0.0055, example_states(), final=True, write=True))
    assert both.header.flags == exchange.FLAG_FINAL | exchange.FLAG_WRITE


def test_forces_example():
    message = exchange.decode(example("forces.bin"))
    assert message.kind is exchange.Kind.FORCES
    assert (message.step, message.time, message.header.flags) == (12, 0.006, 0)
    assert message.header.courant == 0.4375
    forces = message.forces
    np.testing.assert_array_equal(forces.id, [7, 42])
    np.testing.assert_array_equal(forces.force, [[1.25e-3, -2.5e-4, 3.0], [0.0, 0.0, -9.80665]])
    np.testing.assert_array_equal(forces.torque, [[1e-7, -2e-7, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(forces.slip_rms, [1.5e-4, 0.0])
    np.testing.assert_array_equal(forces.probe_velocity[0], [0.0625, -0.125, 2.5e-3])
    assert np.isnan(forces.probe_velocity[1]).all()  # the example's probe outside the domain
    assert forces.courant == 0.4375  # the header's, carried by the decoded load
    assert exchange.encode_forces(12, 0.006, forces) == example("forces.bin")
    forces.courant = 0.0
    assert exchange.decode(exchange.encode_forces(12, 0.006, forces)).header.courant == 0.0


def test_stop_and_error_examples():
    stop = exchange.decode(example("stop.bin"))
    assert (stop.kind, stop.step, stop.time, stop.header.count) == (exchange.Kind.STOP, 13, 0.0065, 0)
    assert exchange.encode_stop(13, 0.0065) == example("stop.bin")

    error = exchange.decode(example("error.bin"))
    assert (error.kind, error.step, error.time) == (exchange.Kind.ERROR, 13, 0.0065)
    assert error.text == "DEM: particle 7 left the domain"
    assert exchange.encode_error(13, 0.0065, error.text) == example("error.bin")


def test_many_particles_round_trip():
    count = 6355
    rng = np.random.default_rng(1)
    states = ParticleStates(
        id=np.arange(count),
        flags=rng.integers(0, 2, count),
        radius=rng.random(count),
        position=rng.random((count, 3)),
        velocity=rng.random((count, 3)),
        angular_velocity=rng.random((count, 3)),
    )
    buffer = exchange.encode_states(3, 1.5e-3, states)
    assert len(buffer) == 48 + 96 * count
    decoded = exchange.decode(buffer).states
    np.testing.assert_array_equal(decoded.position, states.position)
    np.testing.assert_array_equal(decoded.flags, states.flags)

    forces = HydroForces(states.id, states.velocity, states.angular_velocity, states.radius,
                         probe_velocity=states.position)
    buffer = exchange.encode_forces(3, 1.5e-3, forces)
    assert len(buffer) == 48 + 88 * count
    decoded_forces = exchange.decode(buffer).forces
    np.testing.assert_array_equal(decoded_forces.torque, forces.torque)
    np.testing.assert_array_equal(decoded_forces.probe_velocity, forces.probe_velocity)
    np.testing.assert_array_equal(decoded_forces.id, forces.id)


def test_state_records_encode_as_the_states_do():
    states = example_states()
    records = np.zeros(len(states), exchange.STATE_DTYPE)
    for field in ("id", "flags", "radius", "position", "velocity", "angular_velocity"):
        records[field] = getattr(states, field)
    assert exchange.encode_state_records(12, 0.006, records, final=True) == example("states.bin")


def test_forces_without_a_probe_sample_carry_nan():
    forces = HydroForces.zeros([3, 4])
    assert forces.probe_velocity.shape == (2, 3) and np.isnan(forces.probe_velocity).all()
    decoded = exchange.decode(exchange.encode_forces(1, 1e-3, forces)).forces
    assert np.isnan(decoded.probe_velocity).all()
    with pytest.raises(ValueError, match=r"probe_velocity: expected shape \(2, 3\), got \(2,\)"):
        HydroForces([3, 4], np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(2), probe_velocity=np.zeros(2))


def patched(buffer: bytes, field: str, value) -> bytes:
    header = np.frombuffer(buffer[:48], exchange.HEADER_DTYPE).copy()
    header[field] = value
    return header.tobytes() + buffer[48:]


@pytest.mark.parametrize(
    "field, value, named",
    [
        ("magic", b"ENTX", "magic"),
        ("version", 1, "version"),
        ("version", 2, "version"),
        ("version", 4, "version"),
        ("kind", 9, "kind"),
        ("count", 3, "payload_bytes"),
        ("payload_bytes", 100, "payload_bytes"),
        ("payload_bytes", (1 << 30) + 96, "payload_bytes"),
    ],
)
def test_malformed_header_is_refused_naming_the_field(field, value, named):
    buffer = patched(example("states.bin"), field, value)
    with pytest.raises(exchange.WireError) as caught:
        exchange.decode(buffer)
    assert caught.value.field == named
    assert named in str(caught.value)
    assert isinstance(caught.value, CouplingError)


def test_oversize_is_named_as_such():
    buffer = patched(example("stop.bin"), "payload_bytes", (1 << 30) + 1)
    with pytest.raises(exchange.WireError, match="1 GiB"):
        exchange.read_header(buffer)


def test_short_buffers_are_refused():
    with pytest.raises(exchange.WireError) as caught:
        exchange.read_header(example("states.bin")[:20])
    assert caught.value.field == "header"
    with pytest.raises(exchange.WireError) as caught:
        exchange.decode(example("states.bin")[:-8])
    assert caught.value.field == "length"


def test_versions_1_and_2_are_refused_naming_version():
    # A version-1 message (40-byte header, no courant) long enough to fill a header.
    v1 = example("malformed/v1-states.bin")
    with pytest.raises(exchange.WireError, match=r"version: got 1; this codec reads version 3"):
        exchange.decode(v1)
    # A version-2 FORCES: 64-byte records without probe_velocity
    with pytest.raises(exchange.WireError, match=r"version: got 2; this codec reads version 3"):
        exchange.decode(example("malformed/v2-forces.bin"))


def test_stop_with_a_count_is_refused_naming_count():
    # Before the verdicts were fixed, Python called this payload_bytes and C++ accepted it.
    with pytest.raises(exchange.WireError) as caught:
        exchange.decode(patched(example("stop.bin"), "count", 1))
    assert caught.value.field == "count"


def test_trailing_bytes_are_refused_naming_length():
    with pytest.raises(exchange.WireError) as caught:
        exchange.decode(example("stop.bin") + b"\0")
    assert caught.value.field == "length"


def test_hello_announcing_1gib_is_refused_from_its_header_alone():
    header = patched(example("hello.bin"), "count", 1 << 30)
    header = patched(header, "payload_bytes", 1 << 30)[: exchange.HEADER_SIZE]
    with pytest.raises(exchange.WireError, match=r"count: got 1073741824 for HELLO; accepted: 1 to 256"):
        exchange.read_header(header)


def test_hello_and_error_text_are_checked():
    with pytest.raises(exchange.WireError) as caught:
        exchange.decode(exchange.encode_error(1, 0.0, "x") [:-1] + b"\xff")
    assert caught.value.field == "text"
    assert exchange.decode(exchange.encode_error(1, 0.0, "µ ü 😀")).text == "µ ü 😀"


# --------------------------------------------------------------------------- the malformed corpus

MALFORMED = EXAMPLES / "malformed"


def manifest() -> list[tuple[str, str]]:
    """(file, verdict) of tests/data/wire/malformed/verdicts.txt (written by make_examples.py)."""
    rows = []
    for line in (MALFORMED / "verdicts.txt").read_text(encoding="utf-8").splitlines():
        if line and not line.startswith("#"):
            name, verdict, _why = line.split(" ", 2)
            rows.append((name, verdict))
    return rows


def test_malformed_corpus_covers_every_verdict():
    verdicts = {verdict for _, verdict in manifest()}
    assert verdicts == {*exchange.VERDICTS, "ok"}
    assert len(manifest()) >= 50


@pytest.mark.parametrize("name, expected", manifest())
def test_malformed_corpus_verdicts_python(name, expected):
    assert exchange.verdict((MALFORMED / name).read_bytes()) == expected


WIRE_VERDICT = Path(__file__).parents[1] / "build" / "bin" / "wireVerdict"


def test_malformed_corpus_verdicts_cpp_driver():
    # build/bin/wireVerdict is built by make setup (openfoam_case/src/entrainIBM/tests/Makefile)
    names = [name for name, _ in manifest()]
    result = subprocess.run(
        [str(WIRE_VERDICT), *names], cwd=MALFORMED, capture_output=True, text=True, timeout=60, check=True
    )
    assert list(zip(names, result.stdout.split())) == manifest()


def test_file_hello_carries_the_hmac_proof_of_the_example():
    # hello-file.bin: make_examples.py's own HMAC (hmac module) of the documented label
    token, address = "0123456789abcdef0123456789abcdef", "file:/run/exchange"
    proof = exchange.hello_proof(token, "library", address)
    assert exchange.encode_hello(proof) == example("hello-file.bin")
    assert token not in proof and len(proof) == 64
    assert exchange.hello_proof(token, "coupler", address) != proof
