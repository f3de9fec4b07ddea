"""Write the example messages of docs/wire-format.md with plain `struct`.

Run once; the .bin files are committed and both the Python and the C++ side
test against them. Independent of workflow/wire.py on purpose.
"""
import struct
from pathlib import Path

HERE = Path(__file__).parent
HEADER = struct.Struct("<4sHHIIqdQ")


def message(kind, flags, count, step, time, payload):
    return HEADER.pack(b"ENTR", 1, kind, flags, count, step, time, len(payload)) + payload


token = b"0123456789abcdef0123456789abcdef"
(HERE / "hello.bin").write_bytes(message(1, 0, len(token), 0, 0.0, token))


states = [
    (7, 0, 0, 0.0075, (0.01, -0.02, 0.03), (0.1, 0.0, -0.25), (0.0, 5.0, 0.0)),
    (42, 1, 0, 0.0005, (-1.5, 2.25, 1e-3), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
]
payload = b"".join(
    struct.pack("<qIId3d3d3d", i, f, r, rad, *p, *v, *w) for i, f, r, rad, p, v, w in states
)
(HERE / "states.bin").write_bytes(message(2, 1, 2, 12, 0.006, payload))

forces = [
    (7, (1.25e-3, -2.5e-4, 3.0), (1e-7, -2e-7, 0.0), 1.5e-4),
    (42, (0.0, 0.0, -9.80665), (0.0, 0.0, 0.0), 0.0),
]
payload = b"".join(struct.pack("<q3d3dd", i, *f, *t, s) for i, f, t, s in forces)
(HERE / "forces.bin").write_bytes(message(3, 0, 2, 12, 0.006, payload))

(HERE / "stop.bin").write_bytes(message(4, 0, 0, 13, 0.0065, b""))
text = "DEM: particle 7 left the domain".encode()
(HERE / "error.bin").write_bytes(message(5, 0, len(text), 13, 0.0065, text))
