"""Property-based fuzzing of the sphere files a scene names (issue 22): spheres or one line, never else.

Four families of input, each loaded as ``entrain check`` loads it (the scene
validated with ``particles.spheres: [{file: ...}]``, spheres and checks
derived):

(a) CSV files built from parts: headers (valid, unknown, duplicate, missing
    or padded columns, a byte-order mark), cells (numbers in every notation a
    program writes, and the ones Python reads but a CSV user does not mean:
    ``1_0``, ``inf``, ``١``, hex, ...), line ends (LF, CRLF, CR, mixed),
    quotes, blank lines, then perhaps truncated or with random bytes spliced in;
(b) arbitrary bytes under a ``.csv`` name;
(c) HDF5 files from the project's own writer (``workflow.outputs.ParticleHistory``)
    damaged by a sequence of edits: datasets removed, reshaped, retyped or
    refilled with NaN, inf or huge values, the ``rows`` attribute changed,
    soft links, a gzip-bomb chunk, then perhaps truncated or with bytes flipped;
(d) arbitrary bytes under a ``.h5`` name.

The property: the load returns spheres whose arrays are finite and in their
ranges, or raises :class:`SceneError` whose message is one line, at most
``MAX_MESSAGE`` characters, ``KEY: got ...; accepted: ...`` with KEY a dotted key
(``particles.spheres[0].file`` for the file's own), no control character in it; never another exception;
each example within ``EXAMPLE_BOUND_S`` of CPU. Budget: the hypothesis profile
(tests/conftest.py: ``ci`` 60 examples each, ``long`` 3000 via benchmarks/fuzz.py);
``--hypothesis-show-statistics`` counts the outcomes (events).
"""

from __future__ import annotations

import re
import time
import zlib
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import event, given
from hypothesis import strategies as st

from test_hardening_sources import scene_data, write_history
from workflow.errors import SceneError
from workflow.scene import validate_scene

pytestmark = pytest.mark.fuzz

MAX_MESSAGE = 1000
EXAMPLE_BOUND_S = 2.0  # CPU s of this process: the bound for `entrain check`, a bound on runaway work
# a file's own refusals name particles.spheres[0].file; the scene's checks of what it read (a wall,
# an overlap, a mesh that the diameters read do not divide) name their own key
_KEY = re.compile(r"[a-z_]+(?:\.[a-z_]+|\[\d+\])*(?: \([^)]{0,80}\))?(?: and .{0,120})?")
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")


def spheres_or_one_line(base: Path, name: str, backend: str, at: float | None = None) -> str | None:
    """Load a scene whose one source is the file ``name`` (at time ``at``); check the property; the
    message if refused."""
    source = {"file": name} if at is None else {"file": name, "time": at}
    started = time.process_time()
    try:
        p = validate_scene(scene_data([source], backend), base).derived.particles
        message = None
    except SceneError as error:
        message = str(error)
        assert "\n" not in message and not _CONTROL.search(message), repr(message)
        assert len(message) <= MAX_MESSAGE, message
        key, got, _ = message.partition(": got ")
        assert got and _KEY.fullmatch(key), message
        assert "; accepted: " in message, message
    if message is None:
        assert p.count >= 1
        for values in (p.position, p.diameter, p.density, p.initial_velocity):
            assert np.isfinite(values).all()
        assert (np.abs(p.position) <= 1e3).all() and (np.abs(p.initial_velocity) <= 1e3).all()
        assert ((p.diameter >= 1e-6) & (p.diameter <= 1e3)).all()
        assert ((p.density >= 1e-3) & (p.density <= 1e5)).all()
    elapsed = time.process_time() - started
    assert elapsed < EXAMPLE_BOUND_S, f"{elapsed:.2f} s"
    event("accepted" if message is None else "refused: " + _what(message))
    return message


def _what(message: str) -> str:
    """A short class of a refusal for the statistics: its words after the path, numbers dropped."""
    rest = message.partition(": got ")[2].partition("; accepted")[0]
    rest = re.sub(r"'[^']*'|\[[^\]]*\]|\([^)]*\)", "_", rest)  # paths, cells, headers, reasons
    return re.sub(r"(?<![A-Za-z_])[-+]?(?:[0-9][0-9.e+-]*|inf|nan)", "N", rest)[:70]


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz-sources")


# --------------------------------------------------------------------------- (a), (b) CSV

COLUMNS = ["x", "y", "z", "diameter", "density", "fixed", "material", "vx", "vy", "vz"]
ODD_COLUMNS = ["X", "colour", " x", "z ", '"y"', "", "x\u00a0", "id", "vx"]
ODD_CELLS = st.sampled_from([
    "1_0", "inf", "-inf", "nan", "NaN", "infinity", "0x10", "١", "٠٫٥", "１", "1e999", "-1e999", "1e-999",
    "", " ", "--1", "1e", ".", "0b1", "1j", "\u00a00.01", "0.01\u2003", '"0.03"', '"0,03"', "'0.03'",
    "9" * 400, "0." + "1" * 5000, "true", "yes", "no", "1", "0", "2", "İ", "default", "glass", "x" * 70,
])
LINE_ENDS = st.sampled_from(["\n", "\r\n", "\r"])


GRID = [0.012 + 0.012 * i for i in range(4)]  # 64 centres 12 mm apart in the 60 mm box: no overlap


def _cell(draw, name: str, centre: float, odd: bool) -> str:
    if odd and draw(st.integers(0, 3)) == 0:
        return draw(ODD_CELLS)
    if name == "fixed":
        return draw(st.sampled_from(["true", "false", "0", "1", "Yes", "NO"]))
    if name == "material":
        return "default"
    if name in ("vx", "vy", "vz"):
        return draw(st.sampled_from(["0", "0.1", "-1e-3"]))
    if name == "diameter":
        return draw(st.sampled_from(["0.004", "0.006", "5e-3"]))
    if name == "density":
        return draw(st.sampled_from(["2500", "1.05e3"]))
    return draw(st.sampled_from([repr(centre), f"{centre:.3e}", f" {centre:.4f}\t", f"+{centre}", f"{centre:.5f}0"]))


@st.composite
def csv_texts(draw) -> bytes:
    if draw(st.integers(0, 3)):
        header = draw(st.sampled_from([["x", "y", "z"], ["x", "y", "z", "diameter"],
                                       ["x", "y", "z", "fixed", "material"], COLUMNS,
                                       ["z", "x", "y", "vx", "vy", "vz", "density"]]))
    else:
        header = draw(st.lists(st.sampled_from(COLUMNS + ODD_COLUMNS), min_size=0, max_size=12))
    odd = draw(st.booleans())  # a clean file (mostly accepted) or one with odd cells and widths
    spots = draw(st.lists(st.integers(0, 63), min_size=1 if draw(st.integers(0, 7)) else 0, max_size=12, unique=True))
    rows = []
    for spot in spots:
        centre = {"x": GRID[spot % 4], "y": GRID[spot // 4 % 4], "z": GRID[spot // 16]}
        width = len(header) + (draw(st.sampled_from([0, 0, 0, -1, 1])) if odd else 0)
        names = header + [""] * max(width - len(header), 0)
        rows.append(",".join(_cell(draw, name, centre.get(name, 0.03), odd) for name in names[: max(width, 0)]))
        if draw(st.integers(min_value=0, max_value=9)) == 0:
            rows.append(draw(st.sampled_from(["", "  ", ",,", "\t"])))
    end = draw(LINE_ENDS)
    lines = [",".join(header)] + rows
    text = "".join(line + (end if draw(st.integers(0, 5)) else draw(LINE_ENDS)) for line in lines)
    data = (b"\xef\xbb\xbf" if draw(st.integers(0, 9)) == 0 else b"") + text.encode("utf-8")
    damage = draw(st.sampled_from(["none", "none", "none", "truncate", "splice", "quote"]))
    if damage == "truncate" and data:
        data = data[: draw(st.integers(min_value=0, max_value=len(data)))]
    elif damage == "splice":
        at = draw(st.integers(min_value=0, max_value=len(data)))
        data = data[:at] + draw(st.binary(min_size=1, max_size=16)) + data[at:]
    elif damage == "quote":
        at = draw(st.integers(min_value=0, max_value=len(data)))
        data = data[:at] + b'"' + data[at:]
    return data


@given(data=csv_texts(), backend=st.sampled_from(["prescribed", "yade"]))
def test_any_generated_csv_gives_spheres_or_one_line(folder, data, backend):
    (folder / "bed.csv").write_bytes(data)
    spheres_or_one_line(folder, "bed.csv", backend)


@given(data=st.binary(max_size=2000))
def test_any_bytes_as_a_csv_give_spheres_or_one_line(folder, data):
    (folder / "bytes.csv").write_bytes(data)
    spheres_or_one_line(folder, "bytes.csv", "prescribed")


# --------------------------------------------------------------------------- (c), (d) particles.h5

DATASETS = ["time", "particles/id", "particles/radius", "particles/density", "particles/fixed",
            "particles/position", "particles/velocity", "particles"]
ODD_VALUES = [np.nan, np.inf, -np.inf, 1e308, -1e308, 0.0, -1.0, 1e-300, 5e-324, 2.0, 1e4]


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    """A particles.h5 of 4 spheres and 5 rows, written by entrain (killed: rows past `rows` allocated)."""
    path = tmp_path_factory.mktemp("fuzz-template") / "particles.h5"
    write_history(path, rows=5, spheres=4, killed=True)
    return path


def _edit(f: h5py.File, draw) -> None:
    name = draw(st.sampled_from(DATASETS))
    how = draw(st.sampled_from(["remove", "reshape", "retype", "value", "rows", "link", "bomb", "group", "huge"]))
    found = f.get(name)
    if how == "rows":
        f.attrs["rows"] = draw(st.sampled_from([-1, 0, 1, 5, 6, 8, 2**40, 2.5, b"no", "5", np.array([1, 2]), True]))
        return
    if found is None:
        return
    if how == "remove":
        del f[name]
    elif how == "link":
        del f[name]
        f[name] = h5py.SoftLink(draw(st.sampled_from(["/" + name, "/time", "/nowhere"])))
    elif how == "group":
        del f[name]
        f.create_group(name)
    elif not isinstance(found, h5py.Dataset):
        return
    elif how == "bomb" and found.chunks is not None:
        found.id.write_direct_chunk((0,) * found.ndim, zlib.compress(b"\x7f" * (64 << 20), 9), 0)
    elif how == "huge":
        axis = draw(st.integers(0, max(found.ndim - 1, 0)))
        shape = tuple(10**11 if i == axis else n for i, n in enumerate(found.shape)) or (10**11,)
        del f[name]
        f.create_dataset(name, shape=shape, dtype="f8", chunks=tuple(min(n, 64) for n in shape))
    elif found.size <= 10**6:  # not a dataset made huge by an earlier edit: the generator reads it
        data = found[()]
        if how == "reshape":
            data = np.resize(data, draw(st.sampled_from([(0,), (2,), (7,), (5, 4), (5, 4, 2), (8, 4, 3), (5, 5, 3), ()])))
        elif how == "retype":
            kind = draw(st.sampled_from(["S8", "i8", "u1", "f4", "f2", "bool", "c16", "O"]))
            with np.errstate(invalid="ignore", over="ignore"):  # NaN rows of a killed run cast to integers
                data = np.asarray(data).astype(h5py.string_dtype() if kind == "O" else kind)
        elif how == "value" and np.asarray(data).size:
            data = np.array(data, dtype=float if np.asarray(data).dtype.kind == "f" else np.asarray(data).dtype)
            flat = data.reshape(-1)
            value = draw(st.sampled_from(ODD_VALUES))
            with np.errstate(invalid="ignore"):
                flat[draw(st.integers(0, flat.size - 1))] = value if data.dtype.kind == "f" else 7
        del f[name]
        f.create_dataset(name, data=data)


@st.composite
def damaged_histories(draw, template: Path, path: Path) -> bytes:
    path.write_bytes(template.read_bytes())
    try:
        with h5py.File(path, "r+") as f:
            for _ in range(draw(st.integers(min_value=0, max_value=3))):
                _edit(f, draw)
    except (OSError, ValueError, TypeError, KeyError, RuntimeError):  # an edit h5py refuses: keep what was done
        pass
    data = path.read_bytes()
    damage = draw(st.sampled_from(["none", "none", "none", "truncate", "flip"]))
    if damage == "truncate":
        data = data[: draw(st.integers(min_value=0, max_value=len(data)))]
    elif damage == "flip":
        data = bytearray(data)
        for _ in range(draw(st.integers(min_value=1, max_value=8))):
            data[draw(st.integers(0, len(data) - 1))] ^= 1 << draw(st.integers(0, 7))
        data = bytes(data)
    return data


@given(data=st.data(), backend=st.sampled_from(["prescribed", "yade"]), at=st.sampled_from([None, 0.0, 0.25, 9.0]))
def test_any_damaged_particles_h5_gives_spheres_or_one_line(folder, template, data, backend, at):
    (folder / "particles.h5").write_bytes(data.draw(damaged_histories(template, folder / "edit.h5")))
    spheres_or_one_line(folder, "particles.h5", backend, at)


@given(data=st.binary(max_size=4000), signature=st.booleans())
def test_any_bytes_as_a_particles_h5_give_spheres_or_one_line(folder, data, signature):
    head = b"\x89HDF\r\n\x1a\n" if signature else b""
    (folder / "bytes.h5").write_bytes(head + data)
    spheres_or_one_line(folder, "bytes.h5", "prescribed")
