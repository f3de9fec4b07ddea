"""Unit tests of workflow/wire.py against the example bytes of tests/data/wire/.

The expected values are the ones listed in tests/data/wire/README.md (written
by make_examples.py with plain ``struct``, independent of workflow/wire.py).
"""

import subprocess
from pathlib import Path

import numpy as np
import pytest

from adapters.base import FLAG_FIXED, HydroForces, ParticleStates
from workflow import wire
from workflow.errors import CouplingError

EXAMPLES = Path(__file__).parent / "data" / "wire"


def example(name: str) -> bytes:
    return (EXAMPLES / name).read_bytes()


def test_record_sizes_match_the_document():
    assert wire.HEADER_SIZE == 48
    assert wire.VERSION == 2
    assert wire.HEADER_DTYPE.fields["courant"][1] == 40  # float64 at offset 40
    assert wire.STATE_DTYPE.itemsize == 96
    assert wire.FORCE_DTYPE.itemsize == 64


def test_hello_example():
    message = wire.decode(example("hello.bin"))
    assert message.kind is wire.Kind.HELLO
    assert (message.step, message.time, message.header.flags) == (0, 0.0, 0)
    assert message.header.count == 32
    assert message.text == "0123456789abcdef0123456789abcdef"
    assert wire.encode_hello(message.text) == example("hello.bin")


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
    message = wire.decode(example("states.bin"))
    expected = example_states()
    assert message.kind is wire.Kind.STATES
    assert (message.step, message.time) == (12, 0.006)
    assert message.header.final
    states = message.states
    np.testing.assert_array_equal(states.id, expected.id)
    np.testing.assert_array_equal(states.flags, expected.flags)
    np.testing.assert_array_equal(states.fixed, [False, True])
    for field in ("radius", "position", "velocity", "angular_velocity"):
        np.testing.assert_array_equal(getattr(states, field), getattr(expected, field))
    assert wire.encode_states(12, 0.006, expected, final=True) == example("states.bin")


def test_forces_example():
    message = wire.decode(example("forces.bin"))
    assert message.kind is wire.Kind.FORCES
    assert (message.step, message.time, message.header.flags) == (12, 0.006, 0)
    assert message.header.courant == 0.4375
    forces = message.forces
    np.testing.assert_array_equal(forces.id, [7, 42])
    np.testing.assert_array_equal(forces.force, [[1.25e-3, -2.5e-4, 3.0], [0.0, 0.0, -9.80665]])
    np.testing.assert_array_equal(forces.torque, [[1e-7, -2e-7, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(forces.slip_rms, [1.5e-4, 0.0])
    assert wire.encode_forces(12, 0.006, forces, courant=0.4375) == example("forces.bin")
    assert wire.decode(wire.encode_forces(12, 0.006, forces)).header.courant == 0.0


def test_stop_and_error_examples():
    stop = wire.decode(example("stop.bin"))
    assert (stop.kind, stop.step, stop.time, stop.header.count) == (wire.Kind.STOP, 13, 0.0065, 0)
    assert wire.encode_stop(13, 0.0065) == example("stop.bin")

    error = wire.decode(example("error.bin"))
    assert (error.kind, error.step, error.time) == (wire.Kind.ERROR, 13, 0.0065)
    assert error.text == "DEM: particle 7 left the domain"
    assert wire.encode_error(13, 0.0065, error.text) == example("error.bin")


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
    buffer = wire.encode_states(3, 1.5e-3, states)
    assert len(buffer) == 48 + 96 * count
    decoded = wire.decode(buffer).states
    np.testing.assert_array_equal(decoded.position, states.position)
    np.testing.assert_array_equal(decoded.flags, states.flags)

    forces = HydroForces(states.id, states.velocity, states.angular_velocity, states.radius)
    decoded_forces = wire.decode(wire.encode_forces(3, 1.5e-3, forces)).forces
    np.testing.assert_array_equal(decoded_forces.torque, forces.torque)


def patched(buffer: bytes, field: str, value) -> bytes:
    header = np.frombuffer(buffer[:48], wire.HEADER_DTYPE).copy()
    header[field] = value
    return header.tobytes() + buffer[48:]


@pytest.mark.parametrize(
    "field, value, named",
    [
        ("magic", b"ENTX", "magic"),
        ("version", 1, "version"),
        ("version", 3, "version"),
        ("kind", 9, "kind"),
        ("count", 3, "payload_bytes"),
        ("payload_bytes", 100, "payload_bytes"),
        ("payload_bytes", (1 << 30) + 96, "payload_bytes"),
    ],
)
def test_malformed_header_is_refused_naming_the_field(field, value, named):
    buffer = patched(example("states.bin"), field, value)
    with pytest.raises(wire.WireError) as caught:
        wire.decode(buffer)
    assert caught.value.field == named
    assert named in str(caught.value)
    assert isinstance(caught.value, CouplingError)


def test_oversize_is_named_as_such():
    buffer = patched(example("stop.bin"), "payload_bytes", (1 << 30) + 1)
    with pytest.raises(wire.WireError, match="1 GiB"):
        wire.read_header(buffer)


def test_short_buffers_are_refused():
    with pytest.raises(wire.WireError) as caught:
        wire.read_header(example("states.bin")[:20])
    assert caught.value.field == "header"
    with pytest.raises(wire.WireError) as caught:
        wire.decode(example("states.bin")[:-8])
    assert caught.value.field == "length"


def test_version_1_is_refused_naming_version():
    # A version-1 message (40-byte header, no courant) long enough to fill a v2 header.
    v1 = example("malformed/v1-states.bin")
    with pytest.raises(wire.WireError, match=r"version: got 1; this coupler reads version 2"):
        wire.decode(v1)


def test_stop_with_a_count_is_refused_naming_count():
    # Before the verdicts were fixed, Python called this payload_bytes and C++ accepted it.
    with pytest.raises(wire.WireError) as caught:
        wire.decode(patched(example("stop.bin"), "count", 1))
    assert caught.value.field == "count"


def test_trailing_bytes_are_refused_naming_length():
    with pytest.raises(wire.WireError) as caught:
        wire.decode(example("stop.bin") + b"\0")
    assert caught.value.field == "length"


def test_hello_announcing_1gib_is_refused_from_its_header_alone():
    header = patched(example("hello.bin"), "count", 1 << 30)
    header = patched(header, "payload_bytes", 1 << 30)[: wire.HEADER_SIZE]
    with pytest.raises(wire.WireError, match=r"count: got 1073741824 for HELLO; accepted: 1 to 256"):
        wire.read_header(header)


def test_hello_and_error_text_are_checked():
    with pytest.raises(wire.WireError) as caught:
        wire.decode(wire.encode_error(1, 0.0, "x") [:-1] + b"\xff")
    assert caught.value.field == "text"
    assert wire.decode(wire.encode_error(1, 0.0, "µ ü 😀")).text == "µ ü 😀"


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
    assert verdicts == {*wire.VERDICTS, "ok"}
    assert len(manifest()) >= 50


@pytest.mark.parametrize("name, expected", manifest())
def test_malformed_corpus_verdicts_python(name, expected):
    assert wire.verdict((MALFORMED / name).read_bytes()) == expected


YADE_PYTHON = Path("/usr/bin/python3")
YADE_CODEC = Path(__file__).parents[1] / "yade_scripts" / "entrain_wire.py"


@pytest.mark.skipif(not YADE_PYTHON.exists(), reason="Debian's python3 (the YADE client's) is missing")
def test_malformed_corpus_verdicts_yade_codec_under_debian_python():
    # The YADE client's codec runs under Debian's python3, not this venv: ask it there.
    names = [name for name, _ in manifest()]
    result = subprocess.run(
        [str(YADE_PYTHON), str(YADE_CODEC), *names], cwd=MALFORMED,
        capture_output=True, text=True, timeout=60, check=True,
    )
    assert list(zip(names, result.stdout.split())) == manifest()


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
    proof = wire.hello_proof(token, "library", address)
    assert wire.encode_hello(proof) == example("hello-file.bin")
    assert token not in proof and len(proof) == 64
    assert wire.hello_proof(token, "coupler", address) != proof
