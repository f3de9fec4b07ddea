"""Differential fuzzing of the wire decoders (docs/wire-format.md, "Verdicts").

hypothesis builds batches of messages, well-formed ones mutated at random
(header fields set to edge values, bytes flipped, truncated, extended,
payloads replaced by near-UTF-8 bytes), writes each batch to a directory and
asks every decoder for its verdict on every file:

- ``workflow/exchange`` (the one Python codec), in this process (the venv's
  Python and numpy);
- the same package under Debian's ``/usr/bin/python3`` and numpy, as the YADE
  client runs it (``python3 -m workflow.exchange FILE...``);
- ``WireFormat.C`` (the library), through ``build/bin/wireVerdict``.

All three must give the same verdict on every message. A batch is one
example, so that each example costs two process starts (about 0.15 s) for up
to 40 messages: the ``ci`` profile's 60 examples take ~10 s.
"""

from __future__ import annotations

import struct
import subprocess
import tempfile
from pathlib import Path

import pytest
from hypothesis import event, given
from hypothesis import strategies as st

from workflow import exchange

ROOT = Path(__file__).parents[1]
YADE_PYTHON = "/usr/bin/python3"
YADE_CODEC = ["-m", "workflow.exchange"]  # run with PYTHONPATH = ROOT, as the client finds it
WIRE_VERDICT = ROOT / "build" / "bin" / "wireVerdict"

VERSION = 3
HEADER = struct.Struct("<4sHHIIqdQd")  # written from the document, not from the codec
RECORD = {1: 1, 2: 96, 3: 88, 4: 0, 5: 1}
FIELD_OFFSETS = {"magic": (0, "4s"), "version": (4, "H"), "kind": (6, "H"),
                 "count": (12, "I"), "payload_bytes": (32, "Q")}
EDGE_COUNTS = [0, 1, 2, 3, 255, 256, 257, 65535, 65536, 65537,
               (1 << 30) // 96, (1 << 30) // 96 + 1, (1 << 30) // 88, (1 << 30) // 88 + 1,
               1 << 30, (1 << 32) - 1]
EDGE_PAYLOAD_BYTES = [0, 1, 63, 64, 87, 88, 95, 96, 176, 192, 256, 257, 1 << 16, 1 << 30, (1 << 30) + 1,
                      (1 << 63), (1 << 64) - 1]
NEAR_UTF8 = [b"\x80", b"\xbf", b"\xc0\xaf", b"\xc2", b"\xc2\xb5", b"\xe0\x80\xaf", b"\xe0\xa0\x80",
             b"\xe2\x82", b"\xe2\x82\xac", b"\xed\x9f\xbf", b"\xed\xa0\x80", b"\xef\xbf\xbf",
             b"\xf0\x8f\xbf\xbf", b"\xf0\x9f\x98\x80", b"\xf4\x8f\xbf\xbf", b"\xf4\x90\x80\x80",
             b"\xf5\x80\x80\x80", b"\xff", b"\x00", b"a", b"\x7f"]


@st.composite
def well_formed(draw) -> bytearray:
    kind = draw(st.sampled_from([1, 2, 3, 4, 5]))
    if kind == 1:
        payload = draw(st.text(st.characters(max_codepoint=127), min_size=1, max_size=64)).encode("ascii")
        count = len(payload)
    elif kind == 5:
        payload = draw(st.text(max_size=40)).encode("utf-8")
        count = len(payload)
    elif kind == 4:
        payload, count = b"", 0
    else:
        count = draw(st.integers(0, 3))
        payload = draw(st.binary(min_size=count * RECORD[kind], max_size=count * RECORD[kind]))
    flags = draw(st.integers(0, (1 << 32) - 1))
    step = draw(st.integers(-(1 << 63), (1 << 63) - 1))
    time = draw(st.floats(allow_nan=True, allow_infinity=True))
    courant = draw(st.floats(allow_nan=True, allow_infinity=True))
    return bytearray(HEADER.pack(b"ENTR", VERSION, kind, flags, count, step, time, len(payload), courant) + payload)


def _kind_of(data: bytearray) -> int:
    return struct.unpack_from("<H", data, 6)[0] if len(data) >= 8 else 0


@st.composite
def mutated(draw) -> bytes:
    data = draw(well_formed())
    for _ in range(draw(st.integers(0, 3))):
        how = draw(st.sampled_from(["field", "field", "truncate", "append", "flip", "payload"]))
        if how == "field" and len(data) >= HEADER.size:
            field = draw(st.sampled_from(sorted(FIELD_OFFSETS)))
            offset, code = FIELD_OFFSETS[field]
            if field == "magic":
                value = draw(st.sampled_from([b"ENTR", b"ENTX", b"entr", b"\0\0\0\0"]) | st.binary(min_size=4, max_size=4))
            elif field == "version":
                value = draw(st.sampled_from([0, 1, 2, 3, 4, 65535]))
            elif field == "kind":
                value = draw(st.sampled_from([0, 1, 2, 3, 4, 5, 6, 7, 65535]))
            elif field == "count":
                value = draw(st.sampled_from(EDGE_COUNTS) | st.integers(0, (1 << 32) - 1))
            else:
                count = struct.unpack_from("<I", data, 12)[0]
                exact = count * RECORD.get(_kind_of(data), 1)
                value = draw(
                    st.sampled_from([exact, exact + 1, max(exact - 1, 0), *EDGE_PAYLOAD_BYTES])
                    | st.integers(0, (1 << 64) - 1)
                )
                value = min(value, (1 << 64) - 1)
            struct.pack_into("<" + code, data, offset, value)
        elif how == "truncate":
            data = data[: draw(st.integers(0, len(data)))]
        elif how == "append":
            data += draw(st.binary(min_size=1, max_size=8))
        elif how == "flip" and data:
            index = draw(st.integers(0, len(data) - 1))
            data[index] ^= draw(st.integers(1, 255))
        elif how == "payload" and len(data) >= HEADER.size:
            payload = b"".join(draw(st.lists(st.sampled_from(NEAR_UTF8), max_size=6)))
            data = data[: HEADER.size] + payload
            if draw(st.booleans()):  # a consistent HELLO or ERROR header, to reach the text check
                struct.pack_into("<H", data, 6, draw(st.sampled_from([1, 5, _kind_of(data)])))
                struct.pack_into("<I", data, 12, len(payload))
                struct.pack_into("<Q", data, 32, len(payload) * RECORD.get(_kind_of(data), 1))
    return bytes(data)


@st.composite
def near_text(draw) -> bytes:
    """A consistent HELLO or ERROR header over bytes near the edges of ASCII and UTF-8."""
    kind = draw(st.sampled_from([1, 5]))
    payload = b"".join(draw(st.lists(st.sampled_from(NEAR_UTF8), min_size=1, max_size=8)))
    return HEADER.pack(b"ENTR", VERSION, kind, 0, len(payload), 1, 0.0, len(payload), 0.0) + payload


def verdicts_of(command: list[str], names: list[str], cwd: Path) -> list[str]:
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)}
    result = subprocess.run(
        [*command, *names], cwd=cwd, env=env, capture_output=True, text=True, timeout=60, check=True
    )
    return result.stdout.split()


@pytest.mark.fuzz
@given(st.lists(mutated() | near_text(), min_size=1, max_size=40))
def test_three_decoders_give_the_same_verdict_on_mutated_messages(messages):
    with tempfile.TemporaryDirectory(prefix="entrain-fuzz-wire-") as directory:
        where = Path(directory)
        names = []
        for index, data in enumerate(messages):
            name = f"{index:03d}.bin"
            (where / name).write_bytes(data)
            names.append(name)
        python = [exchange.verdict(data) for data in messages]
        yade = verdicts_of([YADE_PYTHON, *YADE_CODEC], names, where)
        cpp = verdicts_of([str(WIRE_VERDICT)], names, where)
    for verdict in python:
        event(verdict)
        assert verdict in {*exchange.VERDICTS, "ok"}
    for data, p, y, c in zip(messages, python, yade, cpp):
        assert p == y == c, f"python {p}, yade {y}, c++ {c} on {data.hex()}"
    assert len(yade) == len(cpp) == len(messages)
