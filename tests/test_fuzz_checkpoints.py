"""Property-based fuzzing of ``entrain run --resume`` (issue 22): damaged checkpoints and run directories.

The corpus is made by damaging real runs with checkpoints at steps 3 and 6:

(a) ``moving-sphere`` through the coupler with the fake fluid, dressed as pimpleFoam's
    (tests/fakes/checkpoint_runs.py; no OpenFOAM: fuzz only);
(b) the same scene with pimpleFoam and the IBM library, and the small settling sphere with YADE
    (``-m system`` as well; built once per module).

Hypothesis chooses one to three damages: to a checkpoint's file (truncate, flip bytes, a FIFO, a
link to /dev/zero, delete, empty it) with or without its manifest sealed again over it, to a
manifest (no files listed, an entry removed or added, nested JSON, a list, junk, a FIFO, a link
to /dev/zero, another step), wrong types in coupler.json (sealed again), and to the run itself
(summary.json, particles.h5).

The property of ``resume.prepare`` (what ``entrain run --resume`` runs before anything is written
or launched): it returns a resume, or raises ``SceneError`` whose message is one line without
control characters; never another exception; each example within ``EXAMPLE_BOUND_S``; the tree
(names, kinds, bytes) unchanged either way (a resume's rebuilt particles.h5 is abandoned); it never
resumes from a checkpoint damaged without its manifest sealed again; and with an undamaged
checkpoint left, no damage sealed over and the run itself unharmed, it resumes. A few examples
run the real ``entrain run --resume``: exit 2 with one line and the tree unchanged, or exit 0 from
a checkpoint that was not damaged. Budget: the hypothesis profile (tests/conftest.py).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from fakes.checkpoint_runs import copy_run, made_run, reseal, tree_hash
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from workflow.checkpoint import resume as resuming
from workflow.checkpoint import store
from workflow.errors import SceneError

pytestmark = pytest.mark.fuzz

EXAMPLE_BOUND_S = 10.0  # wall seconds per example (a FIFO read would hang it): a bound on hangs, not a benchmark
ENTRAIN = str(Path(sys.executable).with_name("entrain"))
MANIFEST_DAMAGE = ("no-files", "drop-entry", "add-entry", "nested", "list", "junk", "fifo", "dev-zero", "step")
FILE_DAMAGE = ("truncate", "flip", "fifo", "dev-zero", "delete", "empty")
RUN_DAMAGE = ("summary-junk", "summary-fifo", "summary-missing", "h5-truncate", "h5-fifo", "h5-dev-zero")
COUPLER_KEYS = ("step", "time", "dt", "courant", "speed", "rows", "vtp", "output_every", "vtp_every", "dt_min",
                "dt_max", "n_procs", "fluid", "particle_participant")
json_values = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(), st.text(max_size=6),
    st.lists(st.integers(-3, 3), max_size=3), st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def _replace(path: Path, make) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()
    make(path)


def damage_file(path: Path, how: str, data) -> None:
    if how == "truncate" and path.stat().st_size:
        os.truncate(path, data.draw(st.integers(0, path.stat().st_size - 1), label="truncate to"))
    elif how == "flip" and path.stat().st_size:
        content = bytearray(path.read_bytes())
        for _ in range(data.draw(st.integers(1, 4), label="flips")):
            at = data.draw(st.integers(0, len(content) - 1), label="at")
            content[at] ^= data.draw(st.integers(1, 255), label="mask")
        path.write_bytes(bytes(content))
    elif how == "fifo":
        _replace(path, os.mkfifo)
    elif how == "dev-zero":
        _replace(path, lambda p: p.symlink_to("/dev/zero"))
    elif how == "delete":
        path.unlink()
    elif how == "empty":
        path.write_bytes(b"")


def damage_manifest(path: Path, how: str, data) -> None:
    manifest = json.loads(path.read_text())
    if how == "no-files" or (how == "drop-entry" and not manifest["files"]):
        manifest["files"] = []
    elif how == "drop-entry":
        manifest["files"].pop(data.draw(st.integers(0, len(manifest["files"]) - 1), label="entry"))
    elif how == "add-entry":
        manifest["files"].append({"path": data.draw(st.sampled_from(["extra", "fluid/x", "../summary.json", ""]),
                                                    label="added"), "bytes": 0, "sha256": "e3b0" + "0" * 60})
    elif how == "step":
        manifest["step"] = data.draw(json_values.filter(lambda v: v != manifest["step"]), label="step")
    if how in ("no-files", "drop-entry", "add-entry", "step"):
        path.write_text(json.dumps(manifest))
    elif how == "nested":
        path.write_text("[" * 100_000 + "]" * 100_000)
    elif how == "list":
        path.write_text(json.dumps(manifest["files"]))
    elif how == "junk":
        path.write_bytes(bytes(data.draw(st.lists(st.integers(0, 255), min_size=1, max_size=64), label="junk")))
    else:
        damage_file(path, how, data)


def damage_run(run: Path, how: str) -> None:
    """summary.json or particles.h5 replaced (never written through: it may be a FIFO by now)."""
    summary, history = run / "summary.json", run / "particles.h5"
    if how == "summary-junk":
        _replace(summary, lambda p: p.write_bytes(b"\x00\x1b[2J not json"))
    elif how == "summary-fifo":
        _replace(summary, os.mkfifo)
    elif how == "summary-missing":
        _replace(summary, lambda p: None)
    elif how == "h5-truncate":
        if history.is_file() and not history.is_symlink():
            os.truncate(history, history.stat().st_size // 3)
    elif how == "h5-fifo":
        _replace(history, os.mkfifo)
    else:
        _replace(history, lambda p: p.symlink_to("/dev/zero"))


def _sound_manifest(path: Path) -> bool:
    """A regular file of a JSON object with a list of files (what damage_manifest and reseal take)."""
    if path.is_symlink() or not path.is_file():
        return False
    try:
        manifest = json.loads(path.read_text())
    except (ValueError, RecursionError):
        return False
    return isinstance(manifest, dict) and isinstance(manifest.get("files"), list)


def damage(run: Path, data) -> tuple[set[str], set[str], bool]:
    """One to three damages; the checkpoints damaged unsealed, those damaged at all, and whether
    the run itself (or a seal over damage) was hit."""
    originals = {p.name: tree_hash(p) for p in store.checkpoints(run)}
    unsealed: set[str] = set()
    sealed_over = run_hit = False
    for _ in range(data.draw(st.integers(1, 3), label="damages")):
        kind = data.draw(st.sampled_from(["file", "manifest", "coupler", "run"]), label="kind")
        if kind == "run":
            damage_run(run, data.draw(st.sampled_from(RUN_DAMAGE), label="run damage"))
            run_hit = True
            continue
        name = data.draw(st.sampled_from(sorted(originals)), label="checkpoint")
        checkpoint = run / "checkpoints" / name
        if not _sound_manifest(checkpoint / "manifest.json"):
            continue  # already damaged past resealing
        if kind == "manifest":
            damage_manifest(checkpoint / "manifest.json", data.draw(st.sampled_from(MANIFEST_DAMAGE), label="how"), data)
            unsealed.add(name)
            continue
        if kind == "coupler":
            path = checkpoint / "coupler.json"
            if path.is_symlink() or not path.is_file():
                continue  # a FIFO or a link there already (writing it would block)
            try:
                coupler = json.loads(path.read_text())
            except ValueError:
                coupler = {}
            coupler = coupler if isinstance(coupler, dict) else {}
            coupler[data.draw(st.sampled_from(COUPLER_KEYS), label="key")] = data.draw(json_values, label="value")
            (checkpoint / "coupler.json").write_text(json.dumps(coupler))
            seal = True
        else:
            files = sorted(p for p in checkpoint.rglob("*") if p.is_file() and not p.is_symlink()
                           and p.name != "manifest.json")  # the manifest: kind "manifest"
            if not files:
                continue
            target = data.draw(st.sampled_from(files), label="file")
            damage_file(target, data.draw(st.sampled_from(FILE_DAMAGE), label="how"), data)
            seal = data.draw(st.booleans(), label="seal again")
        if seal:
            reseal(checkpoint)  # over every damage so far, this one's too
            unsealed.discard(name)
            sealed_over = True
        else:
            unsealed.add(name)
    touched = {name for name, digest in originals.items() if tree_hash(run / "checkpoints" / name) != digest}
    return unsealed & touched, touched, run_hit or sealed_over


def check_prepare(run: Path, overrides: list[str], data) -> None:
    unsealed, touched, hit = damage(run, data)
    before = tree_hash(run)
    started = time.monotonic()
    try:
        _, _, resume = resuming.prepare(run, overrides, 1)
    except SceneError as error:
        message = str(error)
        assert "\n" not in message and not any(ord(c) < 32 for c in message), message
        resume = None
        event("refused")
    else:
        event(f"resumed from {resume.checkpoint.path.name}")
        assert resume.checkpoint.path.name not in unsealed, (resume.checkpoint.path.name, unsealed)
        resume.abandon()
    assert time.monotonic() - started < EXAMPLE_BOUND_S
    assert tree_hash(run) == before
    if resume is None:
        untouched = {p.name for p in store.checkpoints(run)} - touched
        assert hit or not untouched, f"refused with {sorted(untouched)} undamaged: {message}"


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    return made_run(tmp_path_factory.mktemp("made"))


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("examples")


def _copy(base: Path, scratch: Path) -> Path:
    return copy_run(base, Path(tempfile.mkdtemp(dir=scratch)) / "run")


@settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_a_damaged_checkpoint_is_refused_in_one_line_or_resumed_from_one_that_verifies(made, scratch, data):
    run = _copy(made, scratch)
    try:
        check_prepare(run, [], data)
    finally:
        shutil.rmtree(run.parent)


# ------------------------------------------------------------------ real runs (pimpleFoam, YADE)


def _entrain(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    return subprocess.run([ENTRAIN, *args], capture_output=True, text=True, timeout=timeout)


def _as_killed(run: Path) -> None:
    summary = json.loads((run / "summary.json").read_text())
    (run / "summary.json").write_text(json.dumps(dict(summary, status="running")))


@pytest.fixture(scope="module")
def real_runs(tmp_path_factory):
    """moving-sphere (pimpleFoam, prescribed motion) and the small settling sphere (YADE), each
    with checkpoints at steps 3 and 6; the first made to look killed, the second completed at
    4 ms (resumed with a later end time)."""
    from test_failures import SETTLING, SMALL

    root = tmp_path_factory.mktemp("real")
    moving = root / "moving"
    done = _entrain("run", "moving-sphere", "--out", str(moving), "--quiet", "--set", "run.checkpoint.every=3")
    assert done.returncode == 0, done.stderr
    _as_killed(moving)
    settling = root / "settling"
    argv = ["run", SETTLING, "--out", str(settling), "--quiet", "--set", "run.end_time=0.004",
            "--set", "run.checkpoint.every=3"]
    for override in SMALL:
        argv += ["--set", override]
    done = _entrain(*argv)
    assert done.returncode == 0, done.stderr
    return {"moving": (moving, []), "settling": (settling, ["run.end_time=0.005"])}


@pytest.mark.system
@settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_a_damaged_real_checkpoint_is_refused_in_one_line_or_resumed_from_one_that_verifies(real_runs, scratch, data):
    base, overrides = real_runs[data.draw(st.sampled_from(sorted(real_runs)), label="run")]
    run = _copy(base, scratch)
    try:
        check_prepare(run, overrides, data)
    finally:
        shutil.rmtree(run.parent)


@pytest.mark.system
@settings(max_examples=max(4, settings.default.max_examples // 20), suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_entrain_run_resume_on_a_damaged_real_run_exits_2_untouched_or_resumes_from_a_sound_checkpoint(
    real_runs, scratch, data
):
    """The real command: refused (exit 2, one line, the tree unchanged, no program started), or
    run to completion from a checkpoint that was not damaged unsealed. A twentieth of the
    profile's examples (at least 4): each is a real run of up to 3 s."""
    base, overrides = real_runs["moving"]
    run = _copy(base, scratch)
    try:
        unsealed, _, _ = damage(run, data)
        before = tree_hash(run)
        argv = ["run", "--resume", str(run), "--quiet"]
        for override in overrides:
            argv += ["--set", override]
        done = _entrain(*argv, timeout=120.0)
        assert "Traceback" not in done.stdout + done.stderr
        if done.returncode == 2:
            event("refused")
            lines = done.stderr.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("entrain: error: "), done.stderr
            assert tree_hash(run) == before
        else:
            event("resumed")
            assert done.returncode == 0, done.stderr
            summary = json.loads((run / "summary.json").read_text())
            assert summary["status"] == "completed"
            assert Path(summary["resumed_from"]["checkpoint"]).name not in unsealed
    finally:
        shutil.rmtree(run.parent)
