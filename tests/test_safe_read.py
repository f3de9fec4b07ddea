"""workflow/safe_read.py: every file is judged on its open descriptor, bounded, then parsed.

Each refusal is one line naming the key and the file, never the file's bytes,
and comes without blocking (a FIFO), without reading past the limit (a link to
/dev/zero) and without allocating from a declared size (HDF5, .npz).
"""

from __future__ import annotations

import io
import json
import os
import time
import zipfile

import h5py
import numpy as np
import pytest

from workflow.errors import SceneError
from workflow.safe_read import (
    UnreadableFile,
    h5_dataset,
    json_depth,
    load_npz,
    open_hdf5,
    read_bytes,
    read_json,
    read_text,
)


def _one_line(error: pytest.ExceptionInfo) -> str:
    text = str(error.value)
    assert "\n" not in text and text.startswith("KEY: got ")
    assert isinstance(error.value, SceneError)
    return text


def test_a_regular_file_is_read(tmp_path):
    path = tmp_path / "a.txt"
    path.write_bytes(b"x,y\n1,2\n")
    assert read_bytes(path, "KEY", 100) == b"x,y\n1,2\n"


def test_a_fifo_is_refused_at_once(tmp_path):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    started = time.monotonic()
    with pytest.raises(UnreadableFile) as error:
        read_bytes(fifo, "KEY", 100, "a sphere CSV file")
    assert time.monotonic() - started < 1.0  # O_NONBLOCK: no writer needed to refuse
    assert "which is a FIFO" in _one_line(error)


def test_a_link_to_dev_zero_is_refused_without_reading(tmp_path):
    link = tmp_path / "zero.h5"
    link.symlink_to("/dev/zero")
    with pytest.raises(UnreadableFile) as error:
        read_bytes(link, "KEY", 100)
    assert "character device" in _one_line(error)


def test_a_symlink_loop_and_a_directory_are_refused(tmp_path):
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    with pytest.raises(UnreadableFile) as error:
        read_bytes(tmp_path / "a", "KEY", 100)
    assert "cannot be opened" in _one_line(error)
    with pytest.raises(UnreadableFile) as error:
        read_bytes(tmp_path, "KEY", 100)
    assert "a directory" in _one_line(error)


def test_a_file_past_its_limit_is_refused_before_reading(tmp_path):
    path = tmp_path / "big"
    with open(path, "wb") as f:
        f.truncate(1 << 30)  # sparse: 1 GiB declared, nothing to read
    with pytest.raises(UnreadableFile) as error:
        read_bytes(path, "KEY", 1 << 20)
    assert "1073741824 bytes" in _one_line(error) and "at most 1 MiB" in str(error.value)


def test_control_characters_are_refused_by_line_and_never_printed(tmp_path):
    path = tmp_path / "s.csv"
    path.write_bytes(b"x,y,z\n0,0,0\n1,\x1b[2J1,1\n")
    with pytest.raises(UnreadableFile) as error:
        read_text(path, "KEY", 100)
    text = _one_line(error)
    assert "0x1b on line 3" in text and "\x1b" not in text


def test_carriage_returns_are_text(tmp_path):
    path = tmp_path / "s.csv"
    path.write_bytes(b"x,y\r1,2\r")
    assert read_text(path, "KEY", 100).splitlines() == ["x,y", "1,2"]


def test_json_depth_skips_strings_and_escapes():
    assert json_depth(b'{"a": [1, {"b": "[[[{"}]}') == 3
    assert json_depth(rb'{"a": "\"[[[", "b": [[1]]}') == 3
    assert json_depth(rb'{"a": "\\", "b": [[1]]}') == 3  # an escaped backslash ends the string
    assert json_depth(b"[]") == 1 and json_depth(b"") == 0


def test_deep_json_is_refused_before_parsing(tmp_path):
    path = tmp_path / "summary.json"
    path.write_bytes(b"[" * 200_000 + b"]" * 200_000)
    with pytest.raises(UnreadableFile) as error:
        read_json(path, "KEY", 1 << 20, "summary.json")
    assert "nested 200000 deep" in _one_line(error)


@pytest.mark.parametrize("content, problem", [(b"[1, 2]", "top level is list"), (b"{junk", "not JSON"),
                                              (b"\xff\xfe", "not JSON")])
def test_json_of_another_shape_is_refused(tmp_path, content, problem):
    path = tmp_path / "summary.json"
    path.write_bytes(content)
    with pytest.raises(UnreadableFile) as error:
        read_json(path, "KEY", 1 << 20, "summary.json")
    assert problem in _one_line(error)


def test_json_is_read(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"status": "completed", "x": [1, {"y": 2}]}))
    assert read_json(path, "KEY", 1000)["x"][1]["y"] == 2


def test_hdf5_layout_is_judged_before_allocation(tmp_path):
    path = tmp_path / "p.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("huge", shape=(10**11, 3), dtype="f8", chunks=(1024, 3))  # no data written
        f.create_dataset("ok", data=np.arange(6.0).reshape(2, 3))
        f["loop"] = h5py.SoftLink("/loop")
        f.create_group("group")
        f.create_dataset("text", data=np.array([b"a", b"b"]))
    with open_hdf5(path, "KEY", 1 << 20) as history:
        assert h5_dataset(history, "ok", "KEY", path, "a file", ndim=2, trailing=(3,), max_bytes=100)[:].sum() == 15
        for name, problem in (("huge", "declares 2400000000000 bytes"), ("loop", "cannot be opened"),
                              ("group", "is not a dataset"), ("missing", "has no dataset missing"),
                              ("text", "of type")):
            with pytest.raises(UnreadableFile) as error:
                h5_dataset(history, name, "KEY", path, "a file", ndim=(1, 2), max_bytes=1 << 20)
            assert problem in _one_line(error), name
        with pytest.raises(UnreadableFile) as error:
            h5_dataset(history, "ok", "KEY", path, "a file", ndim=2, trailing=(4,), max_bytes=100)
        assert "shape (2, 3)" in _one_line(error)


@pytest.mark.parametrize("content", [b"", b"not hdf5 at all", None])
def test_a_truncated_or_foreign_hdf5_file_is_refused(tmp_path, content):
    path = tmp_path / "p.h5"
    if content is None:  # a real file cut in half
        with h5py.File(path, "w") as f:
            f.create_dataset("x", data=np.arange(1000.0))
        content = path.read_bytes()[: path.stat().st_size // 2]
    path.write_bytes(content)
    with pytest.raises(UnreadableFile) as error:
        with open_hdf5(path, "KEY", 1 << 20):
            pass
    assert "HDF5 cannot open" in _one_line(error)


def test_npz_members_are_judged_before_inflating(tmp_path):
    path = tmp_path / "states.npz"
    np.savez(path, a=np.arange(3), b=np.ones((2, 2)))
    arrays = load_npz(path, "KEY", 1 << 20, ["a", "b"])
    assert arrays["a"].tolist() == [0, 1, 2]
    with pytest.raises(UnreadableFile) as error:
        load_npz(path, "KEY", 1 << 20, ["a", "c"])
    assert "no array c" in _one_line(error)
    bomb = tmp_path / "bomb.npz"
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        buffer = io.BytesIO()
        np.lib.format.write_array(buffer, np.zeros(1 << 26, dtype=np.uint8))  # 64 MiB of zeros: ~65 KB stored
        archive.writestr("a.npy", buffer.getvalue())
    assert bomb.stat().st_size < 1 << 20
    with pytest.raises(UnreadableFile) as error:
        load_npz(bomb, "KEY", 1 << 20, ["a"])
    assert "inflate to" in _one_line(error)
    truncated = tmp_path / "cut.npz"
    truncated.write_bytes(path.read_bytes()[:50])
    with pytest.raises(UnreadableFile) as error:
        load_npz(truncated, "KEY", 1 << 20, ["a"])
    assert "cannot be read as .npz" in _one_line(error)


def test_an_object_array_is_never_unpickled(tmp_path):
    path = tmp_path / "states.npz"
    np.savez(path, a=np.array([{"x": 1}], dtype=object))
    with pytest.raises(UnreadableFile):
        load_npz(path, "KEY", 1 << 20, ["a"])
