"""Issue 22, checkpoints and ``entrain run --resume``: a checkpoint is verified whole before
anything is launched, and a refused resume leaves the run directory byte for byte as it was.

Each class of damage has its named test. The run directory is a real one made without
OpenFOAM (tests/fakes/checkpoint_runs.py ``made_run``: moving-sphere through the coupler with
the fake fluid, its checkpoints dressed as pimpleFoam's, the IBM library's state in its binary
layout), so that the refusals are judged in-process in milliseconds; a refused resume is judged
by hashing the whole tree before and after. tests/test_fuzz_checkpoints.py damages checkpoints
of real runs as well (``-m system``).
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import time

import h5py
import numpy as np
import pytest
from fakes.checkpoint_runs import copy_run, made_run, reseal, tree_hash
from fakes.cli import one_error_line

from workflow.checkpoint import resume as resuming
from workflow.checkpoint import runlock, store
from workflow.cli import cli
from workflow.safe_read import read_bytes


def test_read_bytes_with_a_large_limit_allocates_only_the_files_size(tmp_path):
    """safe_read.read_bytes asked ``read(limit + 1)``, which allocates the limit before reading:
    a limit of 1 TiB on a 3-byte file was a MemoryError."""
    small = tmp_path / "small"
    small.write_bytes(b"abc")
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert read_bytes(small, "KEY", 1 << 40) == b"abc"
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 64 << 10  # KiB: under 64 MiB more


# ------------------------------------------------------------------ a run with checkpoints, made by hand


NEWEST, OLDER = "step-00000006", "step-00000003"


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """moving-sphere through the coupler (fake fluid), checkpoints at steps 3 and 6 (pimpleFoam's layout)."""
    return made_run(tmp_path_factory.mktemp("made"))


@pytest.fixture
def run(made, tmp_path):
    return copy_run(made, tmp_path / "run")


def _skipped(run_dir):
    """The newest usable checkpoint's name and the reasons of the newer ones."""
    verified, skipped = resuming.usable(run_dir)
    return (verified.checkpoint.path.name if verified else None), skipped


def _write_json(path, value):
    path.write_text(json.dumps(value))


def _refused_resume(runner, run_dir, *options):
    """``entrain run --resume`` refused: one line, exit 2, the tree unchanged, nothing launched."""
    before = tree_hash(run_dir)
    started = time.monotonic()
    result = runner.invoke(cli, ["run", "--resume", str(run_dir), *options])
    message = one_error_line(result)
    assert time.monotonic() - started < 10.0  # at once (a FIFO would hang it)
    assert tree_hash(run_dir) == before
    return message


# ------------------------------------------------------------------ verified whole: the expected set of files


def test_a_manifest_that_lists_no_files_does_not_verify_and_the_previous_checkpoint_is_used(run):
    manifest = run / "checkpoints" / NEWEST / "manifest.json"
    _write_json(manifest, {**json.loads(manifest.read_text()), "files": []})
    found, skipped = _skipped(run)
    assert found == OLDER
    assert skipped == [f"{NEWEST}: manifest.json lists no coupler.json (every checkpoint has one)"]
    # and with its files gone too (a directory holding only the manifest): the same
    for path in sorted((run / "checkpoints" / NEWEST).iterdir()):
        if path.name != "manifest.json":
            shutil.rmtree(path) if path.is_dir() else path.unlink()
    assert _skipped(run) == (OLDER, skipped)


def test_a_file_the_manifest_does_not_list_and_an_entry_without_its_file_are_refused(run):
    newest = run / "checkpoints" / NEWEST
    manifest = json.loads((newest / "manifest.json").read_text())
    removed = dict(manifest, files=[e for e in manifest["files"] if not e["path"].endswith("/U")])
    _write_json(newest / "manifest.json", removed)
    found, skipped = _skipped(run)
    assert found == OLDER and skipped[0].startswith(f"{NEWEST}: fluid/") and skipped[0].endswith(
        "/U is not in the manifest")
    added = dict(manifest, files=[*manifest["files"], {"path": "fluid/extra", "bytes": 1, "sha256": "0" * 64}])
    _write_json(newest / "manifest.json", added)
    assert _skipped(run) == (OLDER, [f"{NEWEST}: fluid/extra is missing"])


@pytest.mark.parametrize("entry, reason", [
    ({"path": "../scene.yaml", "bytes": 1, "sha256": "0" * 64}, "files.0.path is not a plain relative path"),
    ({"path": "/etc/passwd", "bytes": 1, "sha256": "0" * 64}, "files.0.path is not a plain relative path"),
    ({"path": "coupler.json", "bytes": "469", "sha256": "0" * 64}, "files.0.bytes is not a size in bytes"),
    ({"path": "coupler.json", "bytes": -1, "sha256": "0" * 64}, "files.0.bytes is not a size in bytes"),
    ({"path": "coupler.json", "bytes": 1, "sha256": "xyz"}, "files.0.sha256 is not a SHA-256"),
    ({"path": "coupler.json", "bytes": 1}, "files.0 is not an object of path, bytes and sha256"),
])
def test_a_manifest_entry_of_the_wrong_kind_is_refused_in_one_line(run, entry, reason):
    newest = run / "checkpoints" / NEWEST
    manifest = json.loads((newest / "manifest.json").read_text())
    _write_json(newest / "manifest.json", dict(manifest, files=[entry, *manifest["files"]]))
    found, skipped = _skipped(run)
    assert found == OLDER and skipped[0].startswith(f"{NEWEST}: manifest.json {reason}")


@pytest.mark.parametrize("name", [
    "coupler.json", "states.npz", "scene.yaml", "particles-tail.npz", "uniform/entrainIBM.state", "U",
    "uniform/time",
])
def test_a_checkpoint_without_a_file_of_its_kind_is_refused_even_when_its_manifest_is_resealed(run, name):
    newest = run / "checkpoints" / NEWEST
    (time_dir,) = (newest / "fluid").iterdir()
    (newest / name if (newest / name).exists() else time_dir / name).unlink()
    reseal(newest)
    found, skipped = _skipped(run)
    assert found == OLDER and len(skipped) == 1
    assert ("lists no " + name in skipped[0]) or (f"{name} is missing" in skipped[0]), skipped


def test_a_stray_file_in_a_checkpoint_is_refused_even_when_resealed(run):
    newest = run / "checkpoints" / NEWEST
    (newest / "dem" / "stray").write_bytes(b"x")
    reseal(newest)
    assert _skipped(run) == (OLDER, [f"{NEWEST}: dem/stray is not a file of a prescribed checkpoint"])


# ------------------------------------------------------------------ verified whole: each file parsed and in range


@pytest.mark.parametrize("key, value, reason", [
    ("step", "6", "coupler.json step: got '6'; accepted: an integer of at least 1"),
    ("step", True, "coupler.json step: got True; accepted: an integer of at least 1"),
    ("rows", -1, "coupler.json rows: got -1; accepted: an integer of at least 0"),
    ("rows", 7, "coupler.json rows: got 7; accepted: at most the step, 6"),
    ("time", float("nan"), "coupler.json time: got nan; accepted: a finite number >= 0"),
    ("dt", 0, "coupler.json dt: got 0; accepted: a finite number > 0"),
    ("courant", [1], "coupler.json courant: got [1]; accepted: a finite number >= 0"),
    ("n_procs", 0, "coupler.json n_procs: got 0; accepted: an integer from 1 to 65536"),
    ("n_procs", 10**12, "coupler.json n_procs: got 1000000000000; accepted: an integer from 1 to 65536"),
    ("vtp", {"a": 1}, "coupler.json vtp: got a dict; accepted: a list of at most 6"),
    ("vtp", [[0.0, "../../summary.json"]], "coupler.json vtp.0: got [0.0, '../../summary.json']"),
    ("output_every", 0.5, "coupler.json output_every: got 0.5; accepted: an integer of at least 1"),
    ("fluid", "fake_fluid", "coupler.json fluid: got 'fake_fluid'; accepted: 'pimpleFoam'"),
    ("dt_min", 1e-3, "coupler.json dt_min: got 0.001; accepted: null with dt_max null"),
    ("extra", 1, "coupler.json extra: got an unknown key; accepted: the keys step, time"),
    ("step", None, "coupler.json step: got None"),
])
def test_wrong_types_or_ranges_in_coupler_json_are_refused_in_one_line_even_when_resealed(run, key, value, reason):
    newest = run / "checkpoints" / NEWEST
    coupler = json.loads((newest / "coupler.json").read_text())
    coupler[key] = value
    (newest / "coupler.json").write_text(json.dumps(coupler))
    reseal(newest)
    found, skipped = _skipped(run)
    assert found == OLDER and len(skipped) == 1 and "\n" not in skipped[0]
    assert skipped[0].startswith(f"{NEWEST}: {reason}"), skipped[0]
    del coupler["step"]
    (newest / "coupler.json").write_text(json.dumps(coupler))
    reseal(newest)
    assert "coupler.json step: got nothing (missing); accepted: the keys step, time, dt" in _skipped(run)[1][0]


def _states(path, **changes):
    with np.load(path) as saved:
        arrays = {name: saved[name] for name in saved.files}
    arrays.update(changes)
    with open(path, "wb") as f:
        np.savez(f, **arrays)


@pytest.mark.parametrize("damage, reason", [
    ("truncate", "states.npz: got "),
    ("position-nan", "states.npz position: got a value that is not finite; accepted: finite values"),
    ("position-shape", "states.npz position: got float64 (1, 2); accepted: floats of the shape (1, 3)"),
    ("ids", "states.npz id: got ids other than the scene's"),
    ("radius", "states.npz radius: got a radius <= 0; accepted: positive radii"),
    ("object", "states.npz: got "),
])
def test_a_truncated_or_malformed_states_npz_is_refused_in_one_line_even_when_resealed(run, damage, reason):
    path = run / "checkpoints" / NEWEST / "states.npz"
    if damage == "truncate":
        os.truncate(path, path.stat().st_size // 2)
    elif damage == "position-nan":
        _states(path, position=np.full((1, 3), np.nan))
    elif damage == "position-shape":
        _states(path, position=np.zeros((1, 2)))
    elif damage == "ids":
        _states(path, id=np.array([7]))
    elif damage == "radius":
        _states(path, radius=np.array([-1.0]))
    else:
        with open(path, "wb") as f:
            np.savez(f, **{n: np.array([{"a": 1}], dtype=object) for n in
                           ("id", "flags", "radius", "position", "velocity", "angular_velocity")})
    reseal(path.parent)
    found, skipped = _skipped(run)
    assert found == OLDER and "\n" not in skipped[0]
    assert skipped[0].startswith(f"{NEWEST}: {reason}"), skipped[0]


@pytest.mark.parametrize("damage, reason", [
    ("truncate", "particles-tail.npz: got "),
    ("rows", "particles-tail.npz rows: got 5; accepted: the integer 6"),
    ("shape", "particles-tail.npz particles.position: got float64 (2, 1, 2); accepted: at most 4 rows of floats of the shape (1, 3)"),
    ("too-many", "particles-tail.npz time: got float64 (300,)"),
    ("sphere-rows", "particles-tail.npz particles.velocity: got float64 (5, 1, 3); accepted: at most 4 rows"),
    ("missing", "particles-tail.npz: got "),
])
def test_a_truncated_or_malformed_history_tail_is_refused_even_when_resealed(run, damage, reason):
    path = run / "checkpoints" / NEWEST / "particles-tail.npz"
    if damage == "truncate":
        os.truncate(path, 100)
    elif damage == "rows":
        _states(path, rows=np.asarray(5))
    elif damage == "shape":
        _states(path, **{"particles.position": np.zeros((2, 1, 2))})
    elif damage == "too-many":
        _states(path, time=np.arange(300.0))
    elif damage == "sphere-rows":
        _states(path, **{"particles.velocity": np.zeros((5, 1, 3))})
    else:
        with np.load(path) as saved:
            arrays = {n: saved[n] for n in saved.files if n != "particles.velocity"}
        with open(path, "wb") as f:
            np.savez(f, **arrays)
    reseal(path.parent)
    found, skipped = _skipped(run)
    assert found == OLDER and "\n" not in skipped[0]
    assert skipped[0].startswith(f"{NEWEST}: {reason}"), skipped[0]


@pytest.mark.parametrize("damage, reason", [
    ("magic", "no ENTRIBM1 magic"),
    ("truncate", "truncated at byte"),
    ("step", "of step 5 (the checkpoint's is 6)"),
    ("trailing", "with 3 bytes after its end"),
    ("count", "with the count"),
])
def test_an_ibm_state_of_another_kind_step_or_length_is_refused_even_when_resealed(run, damage, reason):
    newest = run / "checkpoints" / NEWEST
    (path,) = newest.glob("fluid/*/uniform/entrainIBM.state")
    data = bytearray(path.read_bytes())
    if damage == "magic":
        data[:8] = b"NOTIBM01"
    elif damage == "truncate":
        del data[len(data) // 2:]
    elif damage == "step":
        data[8:16] = np.array([5], "<i8").tobytes()
    elif damage == "trailing":
        data += b"abc"
    else:
        data[32:40] = np.array([1 << 60], "<i8").tobytes()  # the sphere count
    path.write_bytes(bytes(data))
    reseal(newest)
    found, skipped = _skipped(run)
    assert found == OLDER and "entrainIBM.state: got a file " in skipped[0] and reason in skipped[0], skipped


def test_a_field_without_its_openfoam_header_or_a_time_directory_of_another_step_is_refused(run):
    newest = run / "checkpoints" / NEWEST
    (time_dir,) = (newest / "fluid").iterdir()
    (time_dir / "p").write_bytes(os.urandom(2000))
    reseal(newest)
    found, skipped = _skipped(run)
    assert found == OLDER and skipped[0].endswith("/p: got a file without the FoamFile header of p; "
                                                  "accepted: OpenFOAM's field p")
    (time_dir / "p").write_bytes(b"FoamFile\n{\n object p;\n}\n")
    text = (time_dir / "uniform" / "time").read_text()
    (time_dir / "uniform" / "time").write_text(text.replace("index 6;", "index 5;"))
    reseal(newest)
    assert _skipped(run)[1][0].endswith("/uniform/time index: got '5'; accepted: 6")


def test_a_scene_yaml_in_a_checkpoint_that_does_not_load_is_refused(run):
    newest = run / "checkpoints" / NEWEST
    (newest / "scene.yaml").write_text("fluid: [unclosed\n")
    reseal(newest)
    found, skipped = _skipped(run)
    assert found == OLDER and skipped[0].startswith(f"{NEWEST}: scene.yaml does not load (")


# ------------------------------------------------------------------ files that are not regular, at once


def _fifo(path):
    path.unlink() if path.exists() or path.is_symlink() else None
    os.mkfifo(path)


def _dev_zero(path):
    path.unlink() if path.exists() or path.is_symlink() else None
    path.symlink_to("/dev/zero")


@pytest.mark.parametrize("damage, reason", [
    ("fifo", "manifest.json unreadable (which is a FIFO; accepted: a checkpoint manifest, a regular file)"),
    ("dev-zero", "manifest.json unreadable (which is a character device"),
    ("nested", "manifest.json unreadable (JSON nested 200000 deep"),
    ("list", "manifest.json unreadable (JSON whose top level is list"),
    ("junk", "manifest.json unreadable (which is not JSON"),
    ("huge", "manifest.json unreadable (a file of 16777217 bytes"),
])
def test_a_manifest_that_is_a_fifo_a_link_to_dev_zero_nested_or_junk_is_skipped_at_once(run, damage, reason):
    manifest = run / "checkpoints" / NEWEST / "manifest.json"
    if damage == "fifo":
        _fifo(manifest)
    elif damage == "dev-zero":
        _dev_zero(manifest)
    elif damage == "nested":
        manifest.write_text("[" * 200_000 + "]" * 200_000)
    elif damage == "list":
        manifest.write_text("[]")
    elif damage == "junk":
        manifest.write_bytes(b"\x00\xff\x1b[31m junk")
    else:
        with open(manifest, "wb") as f:
            f.truncate(16 * 2**20 + 1)
    started = time.monotonic()
    found, skipped = _skipped(run)
    assert time.monotonic() - started < 2.0
    assert found == OLDER and len(skipped) == 1 and "\n" not in skipped[0] and "\x1b" not in skipped[0]
    assert skipped[0].startswith(f"{NEWEST}: {reason}"), skipped[0]


@pytest.mark.parametrize("name, damage", [("coupler.json", _fifo), ("states.npz", _dev_zero),
                                          ("scene.yaml", _dev_zero), ("particles-tail.npz", _fifo)])
def test_a_checkpoint_file_that_is_a_fifo_or_a_link_is_refused_at_once(run, name, damage):
    damage(run / "checkpoints" / NEWEST / name)
    started = time.monotonic()
    found, skipped = _skipped(run)
    assert time.monotonic() - started < 2.0
    kind = "is not a regular file" if damage is _fifo else "is a symbolic link"
    assert found == OLDER and skipped == [f"{NEWEST}: {name} {kind}"]


def test_a_lock_file_that_is_a_fifo_is_refused_in_one_line_at_once(runner, run, fake_coupler):
    _fifo(run / runlock.LOCK_NAME)
    message = _refused_resume(runner, run)
    assert message == (f"--resume: got '{run}', whose lock file .entrain-lock is a FIFO; accepted: a run "
                       f"directory whose .entrain-lock is a regular file (remove it)")
    result = runner.invoke(cli, ["run", "moving-sphere", "--out", str(run), "--overwrite"])
    assert one_error_line(result).startswith(f"--out: got '{run}', whose lock file .entrain-lock is a FIFO")
    assert fake_coupler.calls == []


# ------------------------------------------------------------------ no data loss: a refused resume changes nothing


def _both_damaged(run):
    for name in (NEWEST, OLDER):
        _write_json(run / "checkpoints" / name / "manifest.json",
                    {**json.loads((run / "checkpoints" / name / "manifest.json").read_text()), "files": []})


def _completed(run):
    summary = json.loads((run / "summary.json").read_text())
    _write_json(run / "summary.json", dict(summary, status="completed"))


def _h5_truncated(run):
    os.truncate(run / "particles.h5", 1000)


REFUSALS = {
    "no usable checkpoint": (_both_damaged, (), "which holds no complete checkpoint (step-00000006: manifest.json "
                                                "lists no coupler.json"),
    "completed, end time not extended": (_completed, (), "run.end_time: got 0.1, and the run completed at 0.1 s"),
    "summary.json junk": (lambda run: (run / "summary.json").write_bytes(b"\x00junk"), (),
                          "whose summary.json cannot be read (which is not JSON"),
    "summary.json a FIFO": (lambda run: _fifo(run / "summary.json"), (), "whose summary.json cannot be read (which is a FIFO"),
    "summary.json missing": (lambda run: (run / "summary.json").unlink(), (),
                             "whose summary.json cannot be read (which cannot be opened"),
    "summary.json nested": (lambda run: (run / "summary.json").write_text("[" * 100_000), (),
                            "whose summary.json cannot be read (JSON nested 100000 deep"),
    "another --np": (lambda run: None, ("--np", "2"), "--np: got 2; accepted: 1, the ranks of the checkpointed run"),
    "another scene": (lambda run: None, ("--set", "fluid.density=1001"), "fluid.density: got 1001.0; accepted: 1000.0"),
    "particles.h5 truncated": (_h5_truncated, (), "whose particles.h5: which HDF5 cannot open"),
    "particles.h5 a FIFO": (lambda run: _fifo(run / "particles.h5"), (), "whose particles.h5: which is a FIFO"),
    "particles.h5 a link to /dev/zero": (lambda run: _dev_zero(run / "particles.h5"), (),
                                         "whose particles.h5: which is a character device"),
    "particles.h5 missing": (lambda run: (run / "particles.h5").unlink(), (), "whose particles.h5: which cannot be opened"),
    "the case's mesh gone": (lambda run: (run / "case" / "constant" / "polyMesh").rmdir(), (),
                             "whose case/constant/polyMesh is missing"),
    "lock a FIFO": (lambda run: _fifo(run / runlock.LOCK_NAME), (), "whose lock file .entrain-lock is a FIFO"),
    "not a run directory": (lambda run: (run / ".entrain-run").unlink(), (), "accepted: a run directory entrain made"),
}


@pytest.mark.parametrize("name", list(REFUSALS))
def test_a_refused_resume_leaves_the_run_directory_byte_for_byte_as_it_was(runner, run, fake_coupler, name):
    damage, options, reason = REFUSALS[name]
    damage(run)
    message = _refused_resume(runner, run, *options)
    assert reason in message, message
    assert fake_coupler.calls == []  # nothing launched


def test_resuming_a_completed_run_is_refused_until_its_end_time_is_extended(runner, run, fake_coupler):
    """A completed run resumed as it was rewound to its last checkpoint: its summary.json said
    failed, its final time directory was deleted. Refused now, nothing touched."""
    _completed(run)
    (run / "case" / "0.1").mkdir()  # the final time a resume would have deleted
    message = _refused_resume(runner, run)
    assert message == ("run.end_time: got 0.1, and the run completed at 0.1 s; accepted: a later end time "
                       "(--set run.end_time=...) to continue it (nothing of it was changed)")
    assert (run / "case" / "0.1").is_dir()


def test_a_lock_file_a_refused_resume_had_to_create_is_removed_again(runner, run, fake_coupler):
    (run / runlock.LOCK_NAME).unlink()
    _both_damaged(run)
    _refused_resume(runner, run)
    assert not (run / runlock.LOCK_NAME).exists()
    foreign = run.parent / "foreign"
    foreign.mkdir()
    (foreign / "scene.yaml").write_text("name: x\n")
    _refused_resume(runner, foreign)
    assert sorted(p.name for p in foreign.iterdir()) == ["scene.yaml"]  # no lock file left in it


# ------------------------------------------------------------------ a resume that verifies


def test_a_resume_sets_aside_the_newer_checkpoints_that_did_not_verify_and_changes_nothing_before(
    runner, run, fake_coupler
):
    """The newest checkpoint damaged: the resume takes step 3, names step 6, and only once every
    check passed moves it to checkpoints/.skipped-step-00000006/ (not deleted: removed once the
    resumed run seals a checkpoint past it) and rebuilds particles.h5; then the coupler runs."""
    newest = run / "checkpoints" / NEWEST
    os.truncate(newest / "states.npz", 10)
    result = runner.invoke(cli, ["run", "--resume", str(run)])
    assert result.exit_code == 0, result.output
    assert f"entrain: skipped checkpoint {NEWEST}: states.npz has 10 bytes" in result.stderr
    assert "resuming moving-sphere from step-00000003" in result.stdout
    assert [call[1] for call in fake_coupler.calls] == [run]
    assert not newest.exists() and (run / "checkpoints" / f".skipped-{NEWEST}" / "states.npz").is_file()
    assert not (run / resuming.REBUILT).exists()
    with h5py.File(run / "particles.h5") as h5:
        assert h5.attrs["rows"] == 3 and list(h5["step"][:]) == [1, 2, 3]
    assert (run / runlock.LOCK_NAME).read_text().strip() == str(os.getpid())


def test_a_checkpoint_set_aside_by_a_resume_is_removed_only_once_the_resumed_run_seals_past_it(run):
    """Newer checkpoints that did not verify were deleted by the resume at once; now they are set
    aside (a user may want to look at them) and go only when a checkpoint of the resumed run at
    or past their step is sealed (store.rotate, after each seal)."""
    os.truncate(run / "checkpoints" / NEWEST / "states.npz", 10)
    _, _, resume = resuming.prepare(run, [], 1)
    resume.commit()
    aside = run / "checkpoints" / f".skipped-{NEWEST}"
    assert aside.is_dir() and [p.name for p in store.checkpoints(run)] == [OLDER]
    sealed = store.begin(run, 5)
    (sealed / "coupler.json").write_text("{}")
    store.seal(sealed, 5, 0.0625, 0.0125)
    store.rotate(run, keep=3)
    assert aside.is_dir()  # step 5 < 6: still kept
    sealed = store.begin(run, 6)
    (sealed / "coupler.json").write_text("{}")
    store.seal(sealed, 6, 0.075, 0.0125)
    store.rotate(run, keep=3)
    assert not aside.exists()


def test_a_yade_checkpoint_without_yades_saved_scene_or_with_another_file_there_is_refused(tmp_path):
    """The DEM's part of the expected set: YADE's scene (a boost archive) when the DEM is YADE,
    nothing in dem/ otherwise (the real YADE runs: tests/test_fuzz_checkpoints.py, -m system)."""
    from workflow.checkpoint import contents
    from workflow.checkpoint.state import CouplerState
    from workflow.errors import SceneError

    state = CouplerState(step=3, time=0.0015, dt=0.0005, courant=0.1, speed=0.0, rows=3)
    fluid = {"fluid/0.0015/uniform/time", "fluid/0.0015/uniform/entrainIBM.state", "fluid/0.0015/U",
             "fluid/0.0015/p", "fluid/0.0015/phi", *store.CORE_FILES}
    assert contents._layout({*fluid, contents.YADE_SCENE}, state, "yade", contents.OPENFOAM) == "0.0015"
    with pytest.raises(SceneError, match="dem/yade-scene.yade is missing"):
        contents._layout(fluid, state, "yade", contents.OPENFOAM)
    with pytest.raises(SceneError, match="dem/yade-scene.yade is not a file of a prescribed checkpoint"):
        contents._layout({*fluid, contents.YADE_SCENE}, state, "prescribed", contents.OPENFOAM)
    (tmp_path / "dem").mkdir()
    (tmp_path / contents.YADE_SCENE).write_bytes(b"\x16" + b"\0" * 7 + b"not an archive")
    with pytest.raises(SceneError, match="is not a boost archive"):
        contents._dem(tmp_path, "yade")
    (tmp_path / contents.YADE_SCENE).write_bytes(b"\x16" + b"\0" * 7 + b"serialization::archive\x12\0")
    contents._dem(tmp_path, "yade")
    decomposed = CouplerState(step=3, time=0.0015, dt=0.0005, courant=0.1, speed=0.0, rows=3, n_procs=2)
    one_rank = {f"fluid/processor0/{name[6:]}" for name in fluid if name.startswith("fluid/")}
    with pytest.raises(SceneError, match="fluid/processor1/ holds 0 time directories"):
        contents._layout({*one_rank, *store.CORE_FILES}, decomposed, "prescribed", contents.OPENFOAM)


def test_a_run_whose_many_checkpoints_all_fail_is_refused_in_one_line_naming_the_first_three(runner, run, fake_coupler):
    """keep = 100 damaged checkpoints would have put 100 reasons on the one line."""
    for step in range(10, 16):
        shutil.copytree(run / "checkpoints" / NEWEST, run / "checkpoints" / store.step_name(step))
    _both_damaged(run)
    message = _refused_resume(runner, run)
    assert message.count("step-000000") == 3 and "; and 5 more)" in message, message
