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


def test_judging_the_chunks_of_a_long_time_column_costs_in_proportion_to_them(tmp_path):
    # get_chunk_info_by_coord walks every chunk per call: 15 625 chunks took 10 s, 39 062 took 40 s
    path = tmp_path / "long.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("time", data=np.arange(1.0, 4_000_001.0), chunks=(256,), maxshape=(None,),
                         compression="gzip", shuffle=True)
    with open_hdf5(path, KEY, 1 << 30) as history:
        dataset = h5_dataset(history, "time", KEY, path, "x", ndim=1, max_bytes=1 << 26)
        started = time.process_time()
        values = h5_read(dataset, KEY, path, "x", slice(0, 4_000_000), max_bytes=1 << 26)
        assert time.process_time() - started < 2.0  # measured 0.5 s; a bound on runaway work
    assert values[-1] == 4_000_000.0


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


# --------------------------------------------------------------------------- shared: scenes and a real particles.h5


def scene_data(spheres, backend="prescribed") -> dict:
    """A closed 60 mm box of water with ``spheres`` (diameter 6 mm, density 2500 unless a column says)."""
    return {
        "name": "sources",
        "domain": {"min": [0.0, 0.0, 0.0], "max": [0.06, 0.06, 0.06]},
        "gravity": [0.0, 0.0, -9.81],
        "fluid": {"density": 1000.0, "kinematic_viscosity": 1e-6},
        "particles": {"defaults": {"diameter": 0.006, "density": 2500.0}, "spheres": spheres},
        "mesh": {"cells_per_diameter": 6},
        "dem": {"backend": backend},
        "run": {"end_time": 0.01, "time_step": 0.001},
    }


def load(base: Path, name: str, backend: str = "prescribed"):
    from workflow.scene import validate_scene

    return validate_scene(scene_data([{"file": name}], backend), base).derived.particles


def refused(base: Path, name: str, backend: str = "prescribed") -> str:
    with pytest.raises(SceneError) as error:
        load(base, name, backend)
    text = one_line(error)
    assert text.startswith(f"{KEY}: got "), text
    return text


def write_history(path: Path, rows: int = 3, spheres: int = 2, killed: bool = False) -> None:
    """A particles.h5 by entrain's own writer: ``spheres`` moving up 1 mm a row, velocity 0.01 * step."""
    from workflow.exchange import HydroForces, ParticleStates
    from workflow.outputs import ParticleHistory
    from workflow.scene import validate_scene

    centres = [[0.01 + 0.012 * (i % 4), 0.01 + 0.012 * (i // 4 % 4), 0.01 + 0.012 * (i // 16)] for i in range(spheres)]
    motion = {"kind": "constant", "velocity": [0.0, 0.0, 0.01]}
    data = scene_data([{"position": c, "motion": motion} for c in centres])
    scene = validate_scene(data)
    p = scene.derived.particles
    history = ParticleHistory(path, scene, p)
    for step in range(1, rows + 1):
        states = ParticleStates(id=p.id, flags=np.zeros(spheres, int), radius=p.radius,
                                position=p.position + [0.0, 0.0, 0.001 * step],
                                velocity=np.full((spheres, 3), 0.01 * step), angular_velocity=np.zeros((spheres, 3)))
        history.append(step, 0.1 * step, states, HydroForces.zeros(p.id))
    if killed:  # a coupler killed with SIGKILL: the allocated rows past `rows` stay (time NaN)
        history._file.flush()
        history._file.close()
    else:
        history.close()


@pytest.fixture
def history(tmp_path) -> Path:
    path = tmp_path / "particles.h5"
    write_history(path)
    return path


# --------------------------------------------------------------------------- any source path


@pytest.mark.parametrize("suffix", [".csv", ".h5"])
def test_a_sphere_source_that_is_a_fifo_is_refused_at_once(tmp_path, suffix):
    # the check waited forever on the first read (or on HDF5's open)
    os.mkfifo(tmp_path / f"bed{suffix}")
    started = time.monotonic()
    assert "which is a FIFO; accepted:" in refused(tmp_path, f"bed{suffix}")
    assert time.monotonic() - started < 2.0


@pytest.mark.parametrize("suffix", [".csv", ".h5"])
def test_a_sphere_source_linked_to_dev_zero_is_refused_without_reading(tmp_path, suffix):
    (tmp_path / f"bed{suffix}").symlink_to("/dev/zero")
    before = peak_mib()
    assert "which is a character device; accepted:" in refused(tmp_path, f"bed{suffix}")
    assert peak_mib() - before < 16


def test_a_sphere_source_in_a_symlink_loop_is_refused(tmp_path):
    (tmp_path / "bed.csv").symlink_to(tmp_path / "bed.csv")
    assert "which cannot be opened (Too many levels of symbolic links)" in refused(tmp_path, "bed.csv")
    (tmp_path / "folder").symlink_to(tmp_path / "folder")  # a loop in the folder: Path.resolve raised RuntimeError
    text = refused(tmp_path, "folder/bed.csv")
    assert "whose folder can be resolved (no symlink loop)" in text


def test_a_sphere_source_that_is_a_directory_is_refused(tmp_path):
    (tmp_path / "bed.csv").mkdir()
    assert "which is a directory; accepted: a sphere CSV file, a regular file" in refused(tmp_path, "bed.csv")


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads a file of mode 000")
def test_an_unreadable_sphere_source_is_refused(tmp_path):
    path = tmp_path / "bed.csv"
    path.write_text("x,y,z\n0.03,0.03,0.03\n")
    path.chmod(0)
    assert "which cannot be opened (Permission denied)" in refused(tmp_path, "bed.csv")


def test_a_csv_link_is_read_by_the_suffix_of_its_own_name(tmp_path, history):
    # the link was resolved first, so bed.csv -> particles.h5 was read as HDF5 (and scene.yaml named the target)
    (tmp_path / "bed.csv").symlink_to(history)
    assert "which holds the control character 0x00 on line 3; accepted: a sphere CSV file" in refused(tmp_path, "bed.csv")
    (tmp_path / "rows.csv").write_text("x,y,z\n0.03,0.03,0.03\n")
    (tmp_path / "bed.h5").symlink_to(tmp_path / "rows.csv")
    assert "which HDF5 cannot open" in refused(tmp_path, "bed.h5")
    from workflow.scene import validate_scene

    (tmp_path / "good.csv").symlink_to(tmp_path / "rows.csv")
    scene = validate_scene(scene_data([{"file": "good.csv"}]), tmp_path)
    assert scene.particles.spheres[0].file == str(tmp_path.resolve() / "good.csv")  # the name as given
    assert scene.derived.particles.count == 1


# --------------------------------------------------------------------------- CSV


@pytest.mark.parametrize("end", ["\r", "\r\n", "\n"], ids=["CR", "CRLF", "LF"])
def test_a_csv_with_cr_or_crlf_line_ends_is_read_as_with_lf(tmp_path, end):
    # CR-only ends raised csv.Error ("new-line character seen in unquoted field"): a traceback
    text = end.join(["x,y,z,fixed", "0.01,0.01,0.01,true", "", "0.03,0.03,0.03,false", ""])
    (tmp_path / "bed.csv").write_bytes(text.encode())
    p = load(tmp_path, "bed.csv")
    np.testing.assert_array_equal(p.position, [[0.01, 0.01, 0.01], [0.03, 0.03, 0.03]])
    (tmp_path / "bad.csv").write_bytes(end.join(["x,y,z", "0.01,0.01,0.01", "0.03,abc,0.03"]).encode())
    assert "got y 'abc' on line 3 of bad.csv" in refused(tmp_path, "bad.csv")  # lines counted by any end


@pytest.mark.parametrize("character", ["\x00", "\x1b", "\x0b", "\x0c", "\x7f"])
def test_csv_control_characters_are_refused_naming_the_line_never_printing_them(tmp_path, character):
    (tmp_path / "bed.csv").write_bytes(f"x,y,z\n0.01,0.01,0.01\n0.03,0.03,0.03{character}[2J\n".encode())
    text = refused(tmp_path, "bed.csv")
    assert f"which holds the control character 0x{ord(character):02x} on line 3" in text
    assert character not in text


@pytest.mark.parametrize("separator", ["\x85", "\u2028", "\u2029"])
def test_a_csv_with_a_unicode_line_separator_is_refused_naming_the_line(tmp_path, separator):
    # str.splitlines breaks there and the csv module does not: the line numbers would disagree
    (tmp_path / "bed.csv").write_text(f"x,y,z\n0.01,0.01,0.01{separator}0.03,0.03,0.03\n", encoding="utf-8")
    assert f"which holds the character U+{ord(separator):04X} on line 2" in refused(tmp_path, "bed.csv")


def test_a_csv_field_past_the_csv_field_limit_is_refused_in_one_line_naming_the_line(tmp_path):
    import csv

    long = "1" * (csv.field_size_limit() + 10)  # raised csv.Error: field larger than field limit
    (tmp_path / "bed.csv").write_text(f"x,y,z\n0.01,0.01,0.01\n0.01,{long},0.03\n")
    text = refused(tmp_path, "bed.csv")
    assert f"a line of {len(long) + 10} characters (line 3); accepted: a sphere CSV, lines of at most 4096" in text
    assert long not in text
    (tmp_path / "quoted.csv").write_text(f'x,y,z\n0.01,"{long[:4000]}\n{long[:4000]}",0.03\n')  # a field across lines
    assert "got y '1111" in refused(tmp_path, "quoted.csv")


@pytest.mark.parametrize("text, problem", [
    ('x,y,z\n0.01,0.01,"0.03\n', "csv module cannot split (line 2 of bed.csv: unexpected end of data)"),
    ('x,y,z\n0.01,0.01,"0.03"x\n', "csv module cannot split (line 2 of bed.csv: ',' expected after '\"')"),
    ('"x,y,z\n', "csv module cannot split (unexpected end of data) in bed.csv"),
], ids=["open-quote", "text-after-quote", "header-open-quote"])
def test_any_other_csv_error_is_one_line_naming_file_and_line(tmp_path, text, problem):
    (tmp_path / "bed.csv").write_text(text)
    assert problem in refused(tmp_path, "bed.csv")


@pytest.mark.parametrize("cell", ["1_0", "inf", "-inf", "nan", "NaN", "infinity", "0x10", "١", "٠٫٥", "1e", "--1", ".",
                                  "1,5", "\u00a00.01", "0.01\u2003", "１", "0b1", "1j", ""])
def test_csv_numbers_python_reads_but_a_csv_user_does_not_mean_are_refused(tmp_path, cell):
    # float() read 1_0 as 10, ١ as 1, and passed inf and nan on to the range check
    (tmp_path / "bed.csv").write_text(f'x,y,z\n0.03,0.03,0.03\n0.03,"{cell}",0.01\n', encoding="utf-8")
    assert "got y " in (text := refused(tmp_path, "bed.csv"))
    assert "on line 3 of bed.csv; accepted: a number, plain decimal or scientific" in text


@pytest.mark.parametrize("cell, value", [(" 1e-2 ", 0.01), ("\t+.03", 0.03), ("3.E-2", 0.03), ("0030e-3", 0.03),
                                         ("2.5e-2", 0.025)])
def test_csv_plain_numbers_with_spaces_or_tabs_around_are_read(tmp_path, cell, value):
    (tmp_path / "bed.csv").write_text(f"x,y,z\n0.03,{cell},0.03\n")
    assert load(tmp_path, "bed.csv").position[0, 1] == pytest.approx(value, rel=1e-15)


def test_csv_numbers_past_the_range_or_overflowing_are_refused_by_range(tmp_path):
    (tmp_path / "bed.csv").write_text("x,y,z\n0.03,1e999,0.03\n")
    assert "got y inf on line 2 of bed.csv; accepted: m, from -1000 to 1000" in refused(tmp_path, "bed.csv")


@pytest.mark.parametrize("flag, fixed", [("true", True), ("FALSE", False), (" Yes ", True), ("no", False),
                                         ("1", True), ("0", False), ("TrUe", True)])
def test_csv_fixed_values_in_any_ascii_case_are_read(tmp_path, flag, fixed):
    (tmp_path / "bed.csv").write_text(f"x,y,z,vx,vy,vz,fixed\n0.03,0.03,0.03,0,0,0,{flag}\n")
    assert load(tmp_path, "bed.csv", "yade").fixed.tolist() == [fixed]


@pytest.mark.parametrize("flag", ["2", "t", "y", "1.0", "on", "", "İ", "ｔｒｕｅ", "falſe", "nope", "true true"])
def test_csv_fixed_values_other_than_true_false_yes_no_1_0_are_refused(tmp_path, flag):
    (tmp_path / "bed.csv").write_text(f"x,y,z,fixed\n0.03,0.03,0.03,{flag}\n", encoding="utf-8")
    text = refused(tmp_path, "bed.csv")
    assert "got fixed " in text and "on line 2 of bed.csv; accepted: true or false (1 or 0, yes or no, any case)" in text


def test_a_csv_of_more_rows_than_the_cap_is_refused_before_the_csv_module_splits_a_line(tmp_path, monkeypatch):
    # 10 M rows of "0,0,0" (60 MiB): the rows were split and listed before the cap was met
    from workflow.scene import sphere_files

    (tmp_path / "bed.csv").write_bytes(b"x,y,z\n" + b"0,0,0\n" * (10 << 20))
    (tmp_path / "blank.csv").write_bytes(b"x,y,z\n" + b"\n" * (60 << 20))
    monkeypatch.setattr(sphere_files.csv, "reader", lambda *a, **k: pytest.fail("the csv module was reached"))
    for name in ("bed.csv", "blank.csv"):
        started = time.process_time()
        text = refused(tmp_path, name)
        assert "a CSV of " in text and "lines; accepted: at most 200000 rows (at most 400001 lines" in text
        assert time.process_time() - started < 2.0


def test_a_csv_line_of_millions_of_fields_is_refused_before_it_is_split(tmp_path, monkeypatch):
    from workflow.scene import sphere_files

    (tmp_path / "bed.csv").write_bytes(b"x,y,z\n" + b"," * (60 << 20))
    monkeypatch.setattr(sphere_files.csv, "reader", lambda *a, **k: pytest.fail("the csv module was reached"))
    assert "a line of 62914560 characters (line 2)" in refused(tmp_path, "bed.csv")


def test_a_csv_of_200001_rows_is_refused_and_one_of_200000_is_read(tmp_path):
    body = b"".join(b"%d.5e-3,%d.5e-3,0.03\n" % (i % 400, i // 400) for i in range(200_000))
    (tmp_path / "bed.csv").write_bytes(b"x,y,z\n" + body + b"0.03,0.03,0.03\n")
    assert "got more than 200000 rows in bed.csv; accepted: at most 200000" in refused(tmp_path, "bed.csv")
    from workflow.scene.sphere_files import read_csv_spheres

    (tmp_path / "ok.csv").write_bytes(b"x,y,z\n" + body)
    batch = read_csv_spheres(KEY, tmp_path / "ok.csv")
    assert len(batch.position) == 200_000 and batch.lines[-1] == 200_001
    assert batch.position[-1].tolist() == [399.5e-3, 499.5e-3, 0.03]


def test_blank_lines_and_rows_of_empty_cells_are_skipped_and_line_numbers_kept(tmp_path):
    (tmp_path / "bed.csv").write_text("x,y,z\n\n  \n,,\n0.03,0.03,0.03\n , ,\n0.03,zz,0.03\n")
    assert "got y 'zz' on line 7 of bed.csv" in refused(tmp_path, "bed.csv")


# --------------------------------------------------------------------------- particles.h5


def damage(path: Path, change) -> Path:
    with h5py.File(path, "r+") as f:
        change(f)
    return path


def replace(f: h5py.File, name: str, data, **options) -> None:
    del f[name]
    f.create_dataset(name, data=data, **options)


def test_a_particles_h5_is_read_at_the_row_nearest_time_and_a_killed_runs_rows_past_rows_ignored(tmp_path):
    from workflow.scene import validate_scene

    write_history(tmp_path / "particles.h5", rows=5, spheres=3, killed=True)
    with h5py.File(tmp_path / "particles.h5") as f:
        assert f.attrs["rows"] == 5 and f["time"].shape[0] > 5 and np.isnan(f["time"][5])
    data = scene_data([{"file": "particles.h5", "time": 0.21}], "yade")
    p = validate_scene(data, tmp_path).derived.particles
    assert p.position[:, 2].tolist() == pytest.approx([0.012, 0.012, 0.012])  # row of t = 0.2: 2 mm up
    np.testing.assert_allclose(p.initial_velocity, np.full((3, 3), 0.02))
    assert load(tmp_path, "particles.h5").position[:, 2] == pytest.approx([0.015] * 3)  # the last written row


@pytest.mark.parametrize("rows", [-1, 0, 4, 10**12, 2.0, b"no", "3", [1, 2], True])
def test_a_rows_attribute_not_an_integer_from_1_to_the_rows_of_time_is_refused(history, rows):
    # rows = -1 read the second-to-last row
    damage(history, lambda f: f.attrs.__setitem__("rows", rows))
    text = refused(history.parent, history.name)
    assert "whose rows attribute is" in text and "rows from 1 to 3 (the length of time)" in text or (
        "whose rows attribute is not one integer" in text)


@pytest.mark.parametrize("fixed, problem", [
    (np.array([b"no", b"no"]), "whose particles/fixed is of type |S2"),
    (np.array([0, 2], dtype=np.int8), "whose particles/fixed holds values other than 0 and 1"),
    (np.array([0.0, 1.0]), "whose particles/fixed is of type float64"),
    (np.array([-1, 0]), "whose particles/fixed holds values other than 0 and 1"),
])
def test_a_fixed_dataset_that_is_not_bool_or_0_1_is_refused(history, fixed, problem):
    # the bytes b"no" were read as true
    damage(history, lambda f: replace(f, "particles/fixed", fixed))
    assert problem in refused(history.parent, history.name)


def test_a_fixed_dataset_of_0_1_integers_is_read(history):
    from workflow.scene.sphere_files import read_h5_spheres

    damage(history, lambda f: replace(f, "particles/fixed", np.array([1, 0], dtype=np.uint8)))
    assert read_h5_spheres(KEY, history, None, True).fixed.tolist() == [True, False]


@pytest.mark.parametrize("name, row, value, problem", [
    ("particles/velocity", 2, np.nan, "got vx nan for sphere index 0 of particles.h5 (row 2); accepted: m/s"),
    ("particles/velocity", 2, 1e4, "got vx 10000 for sphere index 0 of particles.h5 (row 2)"),
    ("particles/position", 2, np.inf, "got x inf for sphere index 0 of particles.h5 (row 2)"),
    ("particles/radius", None, 0.0, "got diameter 0 for sphere index 0 of particles.h5 (row 2)"),
    ("particles/radius", None, 1e308, "got diameter inf for sphere index 0"),
    ("particles/density", None, np.nan, "got density nan for sphere index 0"),
    ("time", 1, np.nan, "whose time is not finite and increasing over its 3 written rows"),
    ("time", 1, 5.0, "whose time is not finite and increasing over its 3 written rows"),
])
def test_non_finite_or_out_of_range_values_of_a_particles_h5_are_refused(history, name, row, value, problem):
    # a NaN initial velocity passed into the scene
    def change(f):
        data = f[name][()]
        if row is None:
            data[0] = value
        else:
            data[row] = value
        replace(f, name, data)

    damage(history, change)
    assert problem in refused(history.parent, history.name, "yade")


@pytest.mark.parametrize("change, problem", [
    (lambda f: f.__delitem__("particles/radius"), "has no dataset particles/radius"),
    (lambda f: f.__delitem__("time"), "has no dataset time"),
    (lambda f: f.__delitem__("particles/id"), "has no dataset particles/id"),
    (lambda f: replace(f, "particles/position", np.zeros((3, 2, 2))), "whose particles/position has the shape (3, 2, 2)"),
    (lambda f: replace(f, "particles/position", np.zeros((4, 2, 3))), "particles/position of shape (3, 2, 3)"),
    (lambda f: replace(f, "particles/velocity", np.zeros((3, 3, 3))), "particles/velocity of shape (3, 2, 3)"),
    (lambda f: replace(f, "particles/radius", np.full(3, 0.003)), "particles/radius of shape (2,)"),
    (lambda f: replace(f, "particles/density", np.full((2, 1), 2500.0)), "whose particles/density has the shape (2, 1)"),
    (lambda f: replace(f, "particles/radius", np.array([b"0.003", b"0.003"])), "whose particles/radius is of type"),
    (lambda f: replace(f, "time", np.array([1, 2, 3])), "whose time is of type int64"),
    (lambda f: replace(f, "particles/id", np.zeros(0, dtype=np.int64)), "got 0 spheres in"),
    (lambda f: (f.__delitem__("particles/radius"), f.create_group("particles/radius")),
     "whose particles/radius is not a dataset"),
    (lambda f: replace(f, "time", np.float64(0.1)), "whose time has the shape ()"),
    (lambda f: (f.attrs.__delitem__("rows"), replace(f, "time", np.zeros(0)),
                replace(f, "particles/position", np.zeros((0, 2, 3))), replace(f, "particles/velocity", np.zeros((0, 2, 3)))),
     "whose time has no rows; accepted: a particles.h5 written by entrain (docs/outputs.md), at least one row"),
], ids=["no-radius", "no-time", "no-id", "position-2d", "position-rows", "velocity-count", "radius-count",
        "density-2d", "radius-bytes", "time-int", "no-spheres", "radius-group", "time-scalar", "no-rows"])
def test_a_particles_h5_of_another_layout_is_refused_before_it_is_read(history, change, problem):
    damage(history, change)
    text = refused(history.parent, history.name, "yade")
    assert problem in text and "a particles.h5 written by entrain (docs/outputs.md)" in text


@pytest.mark.parametrize("name, shape, chunks, problem", [
    ("time", (10**11,), (1024,), "whose time declares 800000000000 bytes"),
    ("particles/position", (3, 10**11 // 3, 3), (1, 1024, 3), "whose particles/position declares"),
    ("particles/position", (3, 10**6, 3), (1, 1024, 3), "whose particles/position declares 72000000 bytes"),
    ("particles/radius", (10**11,), (1024,), "whose particles/radius declares 800000000000 bytes"),
    ("time", (4_000_001,), (1024,), "whose time has 4000001 rows; accepted: a particles.h5 written by entrain"),
])
def test_a_particles_h5_declaring_10_11_rows_without_data_is_refused_before_allocation(history, name, shape, chunks,
                                                                                       problem):
    # h5py allocated the declared rows before their size was judged
    def change(f):
        del f[name]
        f.create_dataset(name, shape=shape, dtype="f8", chunks=chunks)

    damage(history, change)
    before = peak_mib()
    assert problem in refused(history.parent, history.name)
    assert peak_mib() - before < 50


def test_a_particles_h5_whose_position_chunk_is_a_gzip_bomb_is_refused_reading_only_the_row(history):
    # a file of kilobytes whose row inflates to 300 MB
    def change(f):
        position = f["particles/position"]
        chunk = position.chunks
        position.id.write_direct_chunk((0, 0, 0), zlib.compress(b"\0" * (300 << 20), 9), 0)
        assert chunk[0] >= 3

    damage(history, change)
    assert history.stat().st_size < 2 << 20
    before = peak_mib()
    assert "whose /particles/position has a chunk at (0, 0, 0) that inflates past its" in refused(
        history.parent, history.name)
    assert peak_mib() - before < 100


def test_a_particles_h5_with_a_soft_link_loop_is_refused(history):
    damage(history, lambda f: (f.__delitem__("particles/radius"),
                               f.__setitem__("particles/radius", h5py.SoftLink("/particles/radius"))))
    assert "whose particles/radius cannot be opened (a soft link)" in refused(history.parent, history.name)


@pytest.mark.parametrize("cut", [0, 8, 512, 2048, -100])
def test_a_truncated_or_foreign_particles_h5_is_refused(history, cut):
    data = history.read_bytes()
    history.write_bytes(data[:cut] if cut >= 0 else data[:cut])
    text = refused(history.parent, history.name)
    assert "which HDF5 cannot open" in text or "cannot be read" in text or "cannot be opened" in text
    (history.parent / "text.h5").write_text("x,y,z\n0.01,0.01,0.01\n")
    assert "which HDF5 cannot open" in refused(history.parent, "text.h5")


# --------------------------------------------------------------------------- entrain check, end to end

_CHECK = """
import json, sys, time
from workflow.cli import cli
import h5py, workflow.scene.sphere_files  # imported before the clock starts, as the CLI's first scene does
open("/proc/self/clear_refs", "w").write("5")  # the peak resident size counted from here (VmHWM)
started = time.process_time()
try:
    cli(["check", sys.argv[1]])
except SystemExit as exit:
    code = exit.code
peak = next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM:"))
json.dump({"code": code, "cpu_s": time.process_time() - started, "peak_mib": peak / 1024}, open(sys.argv[2], "w"))
"""


def _hostile(tmp_path: Path, kind: str) -> str:
    if kind == "fifo.csv":
        os.mkfifo(tmp_path / kind)
    elif kind == "zero.h5":
        (tmp_path / kind).symlink_to("/dev/zero")
    elif kind == "rows.csv":
        (tmp_path / kind).write_bytes(b"x,y,z\n" + b"0,0,0\n" * (10 << 20))
    elif kind == "line.csv":
        (tmp_path / kind).write_bytes(b"x,y,z\n" + b"," * (60 << 20))
    elif kind == "bomb.h5":
        write_history(tmp_path / kind)
        damage(tmp_path / kind, lambda f: f["particles/position"].id.write_direct_chunk(
            (0, 0, 0), zlib.compress(b"\0" * (400 << 20), 9), 0))
    elif kind == "huge.h5":
        write_history(tmp_path / kind)
        damage(tmp_path / kind, lambda f: (f.__delitem__("time"), f.create_dataset("time", shape=(10**11,), dtype="f8",
                                                                                   chunks=(1024,))))
    elif kind == "fifo.h5":
        os.mkfifo(tmp_path / kind)
    return kind


@pytest.mark.parametrize("kind", ["fifo.csv", "fifo.h5", "zero.h5", "rows.csv", "line.csv", "bomb.h5", "huge.h5"])
def test_entrain_check_on_a_hostile_sphere_file_answers_in_one_line_within_2_s_and_bounded_memory(tmp_path, kind):
    import json
    import subprocess
    import sys

    import yaml

    from workflow.scene import load_scene

    name = _hostile(tmp_path, kind)
    data = yaml.safe_load(load_scene("fixed-sphere-re20").to_yaml())
    data["particles"]["spheres"] = [{"file": name, "diameter": 0.01, "density": 2000.0}]
    (tmp_path / "scene.yaml").write_text(yaml.safe_dump(data))
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    done = subprocess.run([sys.executable, "-c", _CHECK, str(tmp_path / "scene.yaml"), str(tmp_path / "m.json")],
                          capture_output=True, text=True, timeout=60, env=env)
    measured = json.loads((tmp_path / "m.json").read_text())
    lines = done.stderr.strip().splitlines()
    assert measured["code"] == 2 and len(lines) == 1, done.stderr
    assert lines[0].startswith("entrain: error: particles.spheres[0].file: got "), lines[0]
    assert measured["cpu_s"] < 2.0, measured  # a bound on runaway work, not a benchmark
    assert measured["peak_mib"] < 400, measured  # 3 times a 60 MiB CSV's text at most


def test_a_particles_h5_past_the_csv_cap_is_read_since_only_its_row_is(tmp_path):
    # the 64 MiB cap of a CSV (read whole) refused a long run's history, of which one row is read
    write_history(tmp_path / "particles.h5")
    damage(tmp_path / "particles.h5", lambda f: f.create_dataset("padding", data=np.ones(70 << 17)))  # 70 MiB
    assert (tmp_path / "particles.h5").stat().st_size > 70 << 20
    assert load(tmp_path, "particles.h5").position[:, 2] == pytest.approx([0.013, 0.013])


@pytest.mark.parametrize("end", ["\r", "\r\n", "\n"], ids=["CR", "CRLF", "LF"])
def test_the_line_of_a_control_character_or_bad_utf8_counts_cr_line_ends_too(tmp_path, end):
    # safe_read.read_text counted LF only: a CR-only file's every refusal said line 1
    (tmp_path / "bed.csv").write_bytes(end.join(["x,y,z", "0.01,0.01,0.01", "0.03,0.03,0.03\x1b"]).encode())
    assert "which holds the control character 0x1b on line 3" in refused(tmp_path, "bed.csv")
    (tmp_path / "bad.csv").write_bytes(end.join(["x,y,z", "0.01,0.01,0.01", "0.03,\xff,0.03"]).encode("latin-1"))
    assert "which is not UTF-8 text (line 3)" in refused(tmp_path, "bad.csv")
    (tmp_path / "sep.csv").write_bytes(end.join(["x,y,z", "0.01,0.01,0.01", "0.03,0.03,0.03\u2028"]).encode())
    assert "which holds the character U+2028 on line 3" in refused(tmp_path, "sep.csv")


@pytest.mark.parametrize("name", ["\x1b[2J.csv", "a\nb.csv", "bed\x85.csv", "bed\u2028.h5", "\x7f.csv"])
def test_a_sphere_file_name_with_control_characters_is_refused_before_it_reaches_a_message(tmp_path, name):
    # a YAML "\e[2J.csv" reached the terminal raw in "... on line 3 of <name>"
    from workflow.scene import validate_scene

    with pytest.raises(SceneError) as error:
        validate_scene(scene_data([{"file": name}]), tmp_path)
    text = one_line(error)
    assert text.startswith("particles.spheres[0].file: got ") and "no control characters" in text
    assert not any(c in text for c in "\x1b\n\x85\u2028\x7f")
