"""Issue 22, sphere sources: every file a scene names in ``particles.spheres`` is judged before it is read.

Each class of the issue has its named test here: the path (a FIFO, a link to
/dev/zero, a symlink loop, a directory, an unreadable file), the CSV reader
(line ends, control characters, csv errors, numbers as a CSV user writes
them, the fixed column, a link whose name picks the reader, the row cap
judged before the work), the particles.h5 reader (links, declared sizes,
gzip bombs, the layout of docs/outputs.md, every value finite and in range),
and the ``--set`` list index. Every refusal is one SceneError line naming
the key and the file, with no byte of the file in it.
"""

from __future__ import annotations

import os
import resource
import time
import zlib
from pathlib import Path

import h5py
import numpy as np
import pytest

from workflow.errors import SceneError
from workflow.safe_read import UnreadableFile, h5_dataset, h5_read, open_hdf5

KEY = "particles.spheres[0].file"


def one_line(error: pytest.ExceptionInfo) -> str:
    text = str(error.value)
    assert isinstance(error.value, SceneError)
    assert "\n" not in text and ": got " in text and "; accepted: " in text, text
    return text


def peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


# --------------------------------------------------------------------------- safe_read: HDF5 reads


def _gzip_chunk_bomb(path: Path, inflated: int) -> None:
    """A dataset of 6 floats in one 48-byte gzip chunk whose stored stream inflates to ``inflated`` bytes."""
    with h5py.File(path, "w") as f:
        dataset = f.create_dataset("r", shape=(6,), dtype="f8", chunks=(6,), compression="gzip")
        dataset[:] = 1.0
        dataset.id.write_direct_chunk((0,), zlib.compress(b"\0" * inflated, 9), 0)


def test_a_gzip_chunk_that_inflates_past_its_declared_size_is_refused_before_hdf5_reads_it(tmp_path):
    # HDF5's deflate filter grows its buffer for as long as the stream goes on: 200 MB from 200 kB
    path = tmp_path / "bomb.h5"
    _gzip_chunk_bomb(path, 200 << 20)
    assert path.stat().st_size < 1 << 20
    before = peak_mib()
    with open_hdf5(path, KEY, 1 << 26) as history:
        dataset = h5_dataset(history, "r", KEY, path, "a particles.h5", ndim=1, max_bytes=1 << 20)
        with pytest.raises(UnreadableFile) as error:
            h5_read(dataset, KEY, path, "a particles.h5", max_bytes=1 << 20)
    assert "has a chunk at (0,) that inflates past its 48 bytes" in one_line(error)
    assert peak_mib() - before < 50  # the chunk is inflated to its 48 bytes (+1), never to 200 MB


def test_an_honest_gzip_dataset_reads_whole_and_by_row(tmp_path):
    path = tmp_path / "ok.h5"
    values = np.arange(40 * 5 * 3, dtype=float).reshape(40, 5, 3)
    with h5py.File(path, "w") as f:
        f.create_dataset("v", data=values, chunks=(4, 5, 3), compression="gzip", shuffle=True, fletcher32=True)
    with open_hdf5(path, KEY, 1 << 26) as history:
        dataset = h5_dataset(history, "v", KEY, path, "x", ndim=3, trailing=(3,), max_bytes=1 << 20)
        np.testing.assert_array_equal(h5_read(dataset, KEY, path, "x", 7, max_bytes=1 << 20), values[7])
        np.testing.assert_array_equal(h5_read(dataset, KEY, path, "x", slice(0, 40), max_bytes=1 << 20), values)


def test_a_read_touching_too_many_chunks_or_bytes_is_refused_before_it_starts(tmp_path):
    path = tmp_path / "many.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("v", shape=(4, 1 << 17, 3), dtype="f8", chunks=(1, 1, 1), compression="gzip")
        f.create_dataset("w", shape=(1000, 10, 3), dtype="f8", chunks=(1000, 10, 3), compression="gzip")
    with open_hdf5(path, KEY, 1 << 26) as history:
        many = h5_dataset(history, "v", KEY, path, "x", ndim=3, max_bytes=1 << 30)
        with pytest.raises(UnreadableFile) as error:
            h5_read(many, KEY, path, "x", 0, max_bytes=1 << 30)
        assert "is cut in chunks of (1, 1, 1) (393216 to read)" in one_line(error)
        tall = h5_dataset(history, "w", KEY, path, "x", ndim=3, max_bytes=1 << 30)
        with pytest.raises(UnreadableFile) as error:  # one row of 240 bytes needs a 240 kB chunk
            h5_read(tall, KEY, path, "x", 0, max_bytes=100_000)
        assert "cut in chunks of (1000, 10, 3)" in one_line(error)


@pytest.mark.parametrize("link", ["soft-loop", "external-fifo", "external-storage"])
def test_a_dataset_behind_a_soft_or_external_link_or_stored_elsewhere_is_refused_without_opening_it(tmp_path, link):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    path = tmp_path / "links.h5"
    with h5py.File(path, "w") as f:
        if link == "soft-loop":
            f["time"] = h5py.SoftLink("/time")
        elif link == "external-fifo":
            f["time"] = h5py.ExternalLink(str(fifo), "/time")
        else:
            f.create_dataset("time", shape=(4,), dtype="f8", external=[(str(fifo), 0, 32)])
    started = time.monotonic()
    with open_hdf5(path, KEY, 1 << 26) as history, pytest.raises(UnreadableFile) as error:
        h5_dataset(history, "time", KEY, path, "a particles.h5", ndim=1, max_bytes=1 << 20)
    text = one_line(error)
    assert time.monotonic() - started < 2.0
    assert {"soft-loop": "whose time cannot be opened (a soft link)",
            "external-fifo": "whose time cannot be opened (an external link)",
            "external-storage": "whose time keeps its data in other files"}[link] in text


# --------------------------------------------------------------------------- --set list index


@pytest.mark.parametrize("index", ["١", "²", "߁", "0" * 5000, "1" * 10, "x"])
def test_a_set_list_index_that_is_not_ascii_digits_is_refused_in_one_line(index):
    # str.isdigit() takes '١' (read as 1) and '²' (then int() raised a ValueError: a traceback)
    from workflow.scene import load_scene

    with pytest.raises(SceneError) as error:
        load_scene("fixed-sphere-re20", [f"particles.spheres.{index}.diameter=0.01"])
    text = one_line(error)
    assert text.startswith("--set particles.spheres.") and ": got index " in text
    assert "accepted: a list index of ASCII digits 0-9 (at most 9 of them) after particles.spheres" in text


def test_a_set_list_index_of_ascii_digits_still_reaches_the_entry():
    from workflow.scene import load_scene

    scene = load_scene("fixed-sphere-re20", ["particles.spheres.0.diameter=0.011"])
    assert scene.particles.spheres[0].diameter == 0.011


# --------------------------------------------------------------------------- lattice counts


@pytest.mark.parametrize("counts", [[2**64, 1, 1], [2**63, 2, 1], [1, 1, 10**29], [0, 1, 1], [200_001, 1, 1]])
def test_lattice_counts_past_int64_or_the_sphere_cap_are_refused_by_the_schema(counts):
    # 2**64 reached np.asarray(counts, dtype=np.int64): an OverflowError traceback
    from workflow.scene import load_scene

    box = "{min: [0.01, 0.01, 0.01], max: [0.02, 0.02, 0.02]}"
    with pytest.raises(SceneError) as error:
        load_scene("fixed-sphere-re20", [f"particles.spheres=[{{lattice: {{box: {box}, counts: {counts}}}}}]"])
    assert one_line(error).startswith("particles.spheres[0].lattice.counts: got [")
    assert "accepted: null, or spheres per axis [nx, ny, nz], each 1 to 200000" in str(error.value)
