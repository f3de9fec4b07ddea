"""Write the example messages of docs/wire-format.md with plain `struct`.

Run once (`python3 tests/data/wire/make_examples.py`); the .bin files are
committed and every implementation tests against them. Independent of
the codecs (workflow/exchange/ and WireFormat.C) on purpose:
the layouts and the verdicts below are written from the document, by hand.

- `*.bin` here: well-formed messages (README.md lists their contents);
- `hello-file.bin`: the library's HELLO over the file transport, whose payload
  is the HMAC-SHA256 proof of the token (computed here with `hmac` directly);
- `malformed/*.bin` and `malformed/verdicts.txt`: one message per line of the
  manifest, with the verdict every decoder must give (the name of the first
  check that fails, in the order of docs/wire-format.md, or `ok`).
"""
import hashlib
import hmac
import struct
from pathlib import Path

HERE = Path(__file__).parent
MALFORMED = HERE / "malformed"
HEADER = struct.Struct("<4sHHIIqdQd")  # versions 2 and 3: courant at offset 40
FORCE = struct.Struct("<q3d3dd3d")  # version 3: id force torque slip_rms probe_velocity, 88 bytes
FORCE_V2 = struct.Struct("<q3d3dd")  # version 2: no probe_velocity, 64 bytes
HEADER_V1 = struct.Struct("<4sHHIIqdQ")  # version 1, 40 bytes: refused
GIB = 1 << 30


def header(kind, flags, count, step, time, payload_bytes, magic=b"ENTR", version=3, courant=0.0):
    return HEADER.pack(magic, version, kind, flags, count, step, time, payload_bytes, courant)


def message(kind, flags, count, step, time, payload, courant=0.0, version=3):
    return header(kind, flags, count, step, time, len(payload), courant=courant, version=version) + payload


token = b"0123456789abcdef0123456789abcdef"
(HERE / "hello.bin").write_bytes(message(1, 0, len(token), 0, 0.0, token))

address = b"file:/run/exchange"
proof = hmac.new(token, b"entrain HELLO library " + address, hashlib.sha256).hexdigest().encode()
(HERE / "hello-file.bin").write_bytes(message(1, 0, len(proof), 0, 0.0, proof))

states = [
    (7, 0, 0, 0.0075, (0.01, -0.02, 0.03), (0.1, 0.0, -0.25), (0.0, 5.0, 0.0)),
    (42, 1, 0, 0.0005, (-1.5, 2.25, 1e-3), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
]
state_payload = b"".join(
    struct.pack("<qIId3d3d3d", i, f, r, rad, *p, *v, *w) for i, f, r, rad, p, v, w in states
)
(HERE / "states.bin").write_bytes(message(2, 1, 2, 12, 0.006, state_payload))
# WRITE (bit 1): the fluid writes step 11 (a checkpoint); not the last step
(HERE / "states-write.bin").write_bytes(message(2, 2, 2, 11, 0.0055, state_payload))

nan = float("nan")
forces = [
    (7, (1.25e-3, -2.5e-4, 3.0), (1e-7, -2e-7, 0.0), 1.5e-4, (0.0625, -0.125, 2.5e-3)),
    (42, (0.0, 0.0, -9.80665), (0.0, 0.0, 0.0), 0.0, (nan, nan, nan)),  # probe outside the domain
]
force_payload = b"".join(FORCE.pack(i, *f, *t, s, *u) for i, f, t, s, u in forces)
force_payload_v2 = b"".join(FORCE_V2.pack(i, *f, *t, s) for i, f, t, s, _ in forces)
(HERE / "forces.bin").write_bytes(message(3, 0, 2, 12, 0.006, force_payload, courant=0.4375))

(HERE / "stop.bin").write_bytes(message(4, 0, 0, 13, 0.0065, b""))
text = "DEM: particle 7 left the domain".encode()
(HERE / "error.bin").write_bytes(message(5, 0, len(text), 13, 0.0065, text))

# ---------------------------------------------------------------- the malformed corpus
# (name, bytes, verdict, why). The order of the checks: header, magic, version,
# kind, count, payload_bytes, length, text; a message failing several gets the first.
good_states = (HERE / "states.bin").read_bytes()
good_stop = (HERE / "stop.bin").read_bytes()
CASES = [
    ("empty", b"", "header", "no bytes at all"),
    ("short-header", good_states[:20], "header", "20 of the 48 header bytes"),
    ("header-47", good_states[:47], "header", "one byte short of a header"),
    ("v1-stop", HEADER_V1.pack(b"ENTR", 1, 4, 0, 0, 13, 0.0065, 0), "header",
     "a version-1 STOP: its 40-byte header is short of 48"),
    ("bad-magic", b"ENTX" + good_states[4:], "magic", "magic ENTX"),
    ("lowercase-magic", b"entr" + good_stop[4:], "magic", "magic is case-sensitive"),
    ("magic-and-version", header(2, 0, 0, 1, 0.0, 0, magic=b"XXXX", version=9), "magic",
     "both wrong: magic comes first"),
    ("version-0", header(4, 0, 0, 1, 0.0, 0, version=0), "version", "version 0"),
    ("version-1", header(4, 0, 0, 1, 0.0, 0, version=1), "version", "version 1, refused"),
    ("v1-states", HEADER_V1.pack(b"ENTR", 1, 2, 1, 2, 12, 0.006, len(state_payload)) + state_payload,
     "version", "a version-1 STATES (40-byte header)"),
    ("version-2", header(4, 0, 0, 1, 0.0, 0, version=2), "version", "version 2, refused"),
    ("v2-forces", message(3, 0, 2, 12, 0.006, force_payload_v2, courant=0.4375, version=2), "version",
     "a version-2 FORCES (64-byte records without probe_velocity)"),
    ("version-4", header(4, 0, 0, 1, 0.0, 0, version=4), "version", "version 4"),
    ("version-and-kind", header(9, 0, 0, 1, 0.0, 0, version=0xFFFF), "version",
     "both wrong: version comes first"),
    ("kind-0", header(0, 0, 0, 1, 0.0, 0), "kind", "kind 0"),
    ("kind-6", header(6, 0, 0, 1, 0.0, 0), "kind", "kind 6"),
    ("kind-65535", header(0xFFFF, 0, 0, 1, 0.0, 0), "kind", "kind 65535"),
    ("kind-and-short-payload", header(7, 0, 3, 1, 0.0, 3) + b"ab", "kind",
     "unknown kind and a payload short by one: kind comes first"),
    ("stop-count-1", header(4, 0, 1, 13, 0.0, 0), "count", "STOP carries no records"),
    ("stop-count-1-payload-1", header(4, 0, 1, 13, 0.0, 1) + b"x", "count",
     "STOP with a record of a byte"),
    ("hello-empty", header(1, 0, 0, 0, 0.0, 0), "count", "HELLO without a token"),
    ("hello-257", message(1, 0, 257, 0, 0.0, b"a" * 257), "count",
     "HELLO one byte over the 256-byte bound"),
    ("hello-1gib-announced", header(1, 0, GIB, 0, 0.0, GIB), "count",
     "HELLO announcing 1 GiB, nothing following (must not be allocated)"),
    ("error-64kib-plus-1", header(5, 0, (1 << 16) + 1, 1, 0.0, (1 << 16) + 1), "count",
     "ERROR text one byte over 64 KiB, nothing following"),
    ("states-count-max", header(2, 0, 0xFFFFFFFF, 1, 0.0, 0xFFFFFFFF * 96), "count",
     "STATES of 2^32 - 1 records: over 1 GiB"),
    ("forces-count-over-1gib", header(3, 0, GIB // 88 + 1, 1, 0.0, (GIB // 88 + 1) * 88), "count",
     "FORCES one record over 1 GiB"),
    ("count-and-payload-bytes", header(4, 0, 2, 1, 0.0, 5), "count",
     "both wrong: count comes first"),
    ("states-payload-bytes-100", header(2, 1, 2, 12, 0.006, 100) + state_payload, "payload_bytes",
     "2 STATES records announced as 100 bytes"),
    ("states-count-3", header(2, 1, 3, 12, 0.006, 192) + state_payload, "payload_bytes",
     "count 3 with the payload_bytes of 2"),
    ("forces-payload-bytes-max", header(3, 0, 2, 1, 0.0, 0xFFFFFFFFFFFFFFFF) + force_payload,
     "payload_bytes", "payload_bytes 2^64 - 1"),
    ("forces-v2-record-size", header(3, 0, 2, 12, 0.006, 128) + force_payload_v2, "payload_bytes",
     "2 FORCES records of the version-2 size (64 bytes) in a version-3 header"),
    ("stop-payload-bytes-1", header(4, 0, 0, 13, 0.0, 1) + b"x", "payload_bytes",
     "STOP with one payload byte"),
    ("hello-payload-bytes-and-length", header(1, 0, 32, 0, 0.0, 31) + token + b"tail",
     "payload_bytes", "both wrong: payload_bytes comes first"),
    ("states-truncated", good_states[:-8], "length", "the last 8 bytes missing"),
    ("states-trailing-byte", good_states + b"\0", "length", "one byte after the payload"),
    ("stop-trailing-byte", good_stop + b"\0", "length", "one byte after a STOP"),
    ("two-stops", good_stop + good_stop, "length", "two messages back to back are not one"),
    ("hello-no-payload", header(1, 0, 32, 0, 0.0, 32), "length", "the token announced, not sent"),
    ("hello-not-ascii", message(1, 0, 32, 0, 0.0, b"0123456789abcdef0123456789abcde\x80"), "text",
     "HELLO byte 0x80"),
    ("hello-utf8", message(1, 0, 2, 0, 0.0, "µ".encode()), "text", "HELLO in UTF-8, not ASCII"),
    ("hello-text-and-trailing", message(1, 0, 1, 0, 0.0, b"\xff") + b"x", "length",
     "bad text and a trailing byte: length comes first"),
    ("error-invalid-byte", message(5, 0, 3, 1, 0.0, b"a\xffb"), "text", "byte 0xff is never UTF-8"),
    ("error-overlong", message(5, 0, 2, 1, 0.0, b"\xc0\xaf"), "text", "overlong '/'"),
    ("error-overlong-3", message(5, 0, 3, 1, 0.0, b"\xe0\x80\xaf"), "text", "overlong '/' in 3 bytes"),
    ("error-surrogate", message(5, 0, 3, 1, 0.0, b"\xed\xa0\x80"), "text", "UTF-16 surrogate D800"),
    ("error-above-10ffff", message(5, 0, 4, 1, 0.0, b"\xf4\x90\x80\x80"), "text", "U+110000"),
    ("error-f5", message(5, 0, 4, 1, 0.0, b"\xf5\x80\x80\x80"), "text", "lead byte 0xf5"),
    ("error-truncated-sequence", message(5, 0, 3, 1, 0.0, b"a\xe2\x82"), "text",
     "a 3-byte sequence cut after 2"),
    ("error-lone-continuation", message(5, 0, 2, 1, 0.0, b"a\x80"), "text", "continuation byte alone"),
    # well-formed: content is judged above the codec (docs/wire-format.md)
    ("ok-states", good_states, "ok", "the example STATES"),
    ("ok-stop", good_stop, "ok", "the example STOP"),
    ("ok-hello-nul", message(1, 0, 3, 0, 0.0, b"a\0b"), "ok", "NUL is ASCII"),
    ("ok-hello-256", message(1, 0, 256, 0, 0.0, b"f" * 256), "ok", "HELLO at its bound"),
    ("ok-error-utf8", message(5, 0, len("µ ü € 😀".encode()), 1, 0.0, "µ ü € 😀".encode()), "ok",
     "2-, 3- and 4-byte UTF-8"),
    ("ok-error-max-code-point", message(5, 0, 4, 1, 0.0, b"\xf4\x8f\xbf\xbf"), "ok", "U+10FFFF"),
    ("ok-error-empty", message(5, 0, 0, 1, 0.0, b""), "ok", "an empty ERROR text"),
    ("ok-states-empty", message(2, 0, 0, 1, 0.0, b""), "ok", "STATES of no particles"),
    ("ok-forces-probe-nan", message(3, 0, 1, 1, 0.0, FORCE.pack(7, *[0.0] * 7, nan, nan, nan)), "ok",
     "a NaN probe velocity: the probe point outside the domain or the uniform cells"),
    ("ok-forces-nan", message(3, 0, 1, 1, 0.0, FORCE.pack(7, nan, 0, 0, 0, 0, 0, 0, 0, 0, 0)),
     "ok", "a NaN force is the fluid diverging, judged by workflow/stability.py"),
    ("ok-states-negative-radius",
     message(2, 0, 1, 1, 0.0, struct.pack("<qIId3d3d3d", 7, 0, 0, -1.0, *[0.0] * 9)), "ok",
     "the radius is the receiver's to judge"),
    ("ok-unknown-flags", message(4, 0xFFFFFFFF, 0, 1, 0.0, b""), "ok", "reserved flag bits are ignored"),
    ("ok-step-negative-time-nan", message(4, 0, 0, -5, nan, b""), "ok",
     "step and time are the receiver's to check"),
    ("ok-courant-nan-in-stop", message(4, 0, 0, 1, 0.0, b"", courant=nan), "ok",
     "courant is the receiver's to judge, in any kind"),
]

MALFORMED.mkdir(exist_ok=True)
for stale in MALFORMED.glob("*.bin"):
    stale.unlink()
lines = [
    "# file verdict why  (written by make_examples.py; docs/wire-format.md, 'Verdicts')",
]
for name, data, verdict, why in CASES:
    (MALFORMED / f"{name}.bin").write_bytes(data)
    lines.append(f"{name}.bin {verdict} {why}")
(MALFORMED / "verdicts.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
