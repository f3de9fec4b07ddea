"""Probe every file entrain reads back as a new user would: sphere sources, run directories, checkpoints.

    .venv/bin/python benchmarks/probe_files.py [--jobs 2] [--time-limit 20] [--quick] [--only KIND ...]

Issue 22's probe, the companion of ``benchmarks/probe_inputs.py`` (which probes
scene keys). Every case is one real ``entrain`` process (``.venv/bin/entrain``)
with a wall-time limit; its own peak resident memory and CPU come from
``wait4``. Three kinds of case (:func:`cases`):

- ``source``: ``entrain check`` of a scene whose ``particles.spheres`` names a
  file: CSV and HDF5 sphere files, well made and damaged (odd line ends,
  control characters, huge fields, Python-only numbers, NaN, soft-link loops,
  datasets declared huge, gzip bombs, foreign layouts, string flags), and
  paths that are not regular files (a FIFO, a link to /dev/zero, a link loop,
  a directory, a ``.csv`` link to an HDF5 file);
- ``record``: ``entrain stats RUN`` and ``entrain report RUN --reference
  ji2013`` of a copy of a real small run (``moving-sphere``, prescribed, 8
  steps) with one of its files damaged (``DAMAGES``: emptied, cut in half,
  junk appended, bytes flipped, random bytes, a FIFO, a link to /dev/zero, a
  link loop, a directory, removed; JSON nested 200 000 deep, a list, {}, a
  wrong type at each key);
- ``resume``: ``entrain run --resume RUN`` of a copy of a real small
  checkpointed run (the same scene, checkpoints at steps 3 and 6, the later one
  removed so that a resume has steps to run, its summary marked interrupted as
  a SIGTERM leaves it; and the YADE settling sphere, checkpoints at 4 and 8)
  with one file of its newest checkpoint, of the run, or its lock damaged. The whole tree is hashed before and after (names,
  kinds, sizes, SHA-256 of regular files, link targets; FIFOs never opened).

Each outcome is one of:

    refused      exit 2, one line ``entrain: error: ...``, and (resume) the tree as it was
    accepted     exit 0 (stats/report written, the check passed, or the run resumed and completed)
    changed      exit 2 with one line, but the run directory changed (data loss on a refusal)
    failed       exit 1: a program was launched and failed (a resume launched on junk)
    traceback    a Python traceback on stderr
    slow         more than --time-limit wall seconds (killed)
    large        more than 1 GiB peak resident memory
    other        anything else (several lines, another exit code)

Writes ``benchmarks/results/file_probe.csv`` (one row per case) and
``benchmarks/results/file_probe.json`` (counts per kind, and every case that is
not ``refused`` or ``accepted``), quoted by docs/reliability.md.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import os
import shutil
import stat
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
ENTRAIN = ROOT / ".venv" / "bin" / "entrain"
SETTLING = ROOT / "tests" / "data" / "scenes" / "settling-sphere.yaml"
SMALL = ["domain.min=[-0.02, -0.02, -0.02]", "domain.max=[0.02, 0.02, 0.02]", "mesh.cells_per_diameter=6"]
LARGE_BYTES = 1 << 30


# --------------------------------------------------------------------------- damage


def _replace(path: Path) -> None:
    """Whatever is at ``path`` removed (a link or a FIFO itself, never what it names)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif os.path.lexists(path):
        path.unlink()


def _deep_json(depth: int) -> bytes:
    return b"[" * depth + b"]" * depth


def _bytes_damage(name: str):
    def damage(path: Path) -> None:
        data = path.read_bytes() if path.is_file() else b""
        rng = np.random.default_rng(len(data) + len(name))
        if name == "empty":
            path.write_bytes(b"")
        elif name == "half":
            path.write_bytes(data[: len(data) // 2])
        elif name == "junk-appended":
            path.write_bytes(data + b"\x00\xffjunk" * 100)
        elif name == "flipped":
            raw = bytearray(data or b"x")
            for at in rng.integers(0, len(raw), 8):
                raw[at] ^= 0xFF
            path.write_bytes(bytes(raw))
        elif name == "random":
            path.write_bytes(rng.integers(0, 256, max(len(data), 64), dtype=np.uint8).tobytes())
        elif name == "control-chars":
            path.write_bytes(b"\x1b[2J\x1b[31m\x07" + data)
        elif name == "fifo":
            _replace(path)
            os.mkfifo(path)
        elif name == "dev-zero":
            _replace(path)
            path.symlink_to("/dev/zero")
        elif name == "link-loop":
            _replace(path)
            path.symlink_to(path.name)
        elif name == "directory":
            _replace(path)
            path.mkdir()
        elif name == "removed":
            _replace(path)
        elif name == "sparse-huge":
            with open(path, "ab") as f:
                f.truncate(64 << 30)
        else:
            raise ValueError(name)
    return damage


BYTE_DAMAGES = ("empty", "half", "junk-appended", "flipped", "random", "control-chars", "fifo", "dev-zero",
                "link-loop", "directory", "removed", "sparse-huge")


def _json_damages(path_keys: list[str]) -> dict:
    """JSON damages: nesting, the wrong top level, and each key of the file given the wrong type."""
    def write(value_or_bytes):
        def damage(path: Path) -> None:
            _replace(path)
            path.write_bytes(value_or_bytes if isinstance(value_or_bytes, bytes) else
                             json.dumps(value_or_bytes).encode())
        return damage

    def retyped(key: str, value):
        def damage(path: Path) -> None:
            data = json.loads(path.read_text())
            data[key] = value
            path.write_text(json.dumps(data))
        return damage

    found = {"deep": write(_deep_json(200_000)), "list": write([1, 2]), "object-empty": write({}),
             "string": write("completed"), "nan": write(b'{"status": NaN}')}
    for key in path_keys:
        for label, value in (("null", None), ("string", "x"), ("list", [1]), ("negative", -1), ("huge", 10**30)):
            found[f"{key}={label}"] = retyped(key, value)
    return found


# --------------------------------------------------------------------------- the tree


_WHOLE_HASH_BYTES = 1 << 30  # larger files (only the probe's own sparse damage) are hashed by their ends


def tree_digest(root: Path) -> str:
    """Names, kinds, sizes, SHA-256 of regular files and link targets under ``root``; FIFOs never opened."""
    digest = hashlib.sha256()
    for directory, names, files in os.walk(root, followlinks=False):
        names.sort()
        for name in sorted(files) + [n for n in names if os.path.islink(os.path.join(directory, n))]:
            path = os.path.join(directory, name)
            info = os.lstat(path)
            digest.update(os.path.relpath(path, root).encode() + b"\0")
            if stat.S_ISLNK(info.st_mode):
                digest.update(b"L" + os.readlink(path).encode())
            elif stat.S_ISREG(info.st_mode):
                digest.update(b"F%d" % info.st_size)
                with open(path, "rb") as f:
                    if info.st_size > _WHOLE_HASH_BYTES:  # the sparse 64 GiB damage: its ends and its size
                        digest.update(f.read(1 << 20))
                        f.seek(info.st_size - (1 << 20))
                        digest.update(f.read(1 << 20))
                        continue
                    while chunk := f.read(1 << 20):
                        digest.update(chunk)
            else:
                digest.update(b"S%o" % stat.S_IFMT(info.st_mode))
    return digest.hexdigest()


# --------------------------------------------------------------------------- base runs


def _entrain(*args: str, cwd: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([str(ENTRAIN), *args], capture_output=True, text=True, cwd=cwd, timeout=timeout)


def build_bases(scratch: Path) -> dict[str, Path]:
    """The real runs every record and resume case copies (about a minute)."""
    bases = {}
    moving = scratch / "base-moving"
    done = _entrain("run", "moving-sphere", "--out", str(moving), "--quiet", "--set", "run.checkpoint.every=3")
    if done.returncode != 0:
        raise SystemExit(f"base run moving-sphere failed: {done.stderr[-500:]}")
    stats = _entrain("stats", str(moving), "--quiet")
    if stats.returncode != 0:
        raise SystemExit(f"entrain stats of the base run failed: {stats.stderr[-500:]}")
    bases["record"] = moving
    resumable = scratch / "base-moving-resumable"
    shutil.copytree(moving, resumable, symlinks=True)
    checkpoints = sorted((resumable / "checkpoints").glob("step-*"))
    for later in checkpoints[1:]:
        shutil.rmtree(later)  # the resume runs steps 4 to 8
    _mark(resumable, "interrupted")  # as a SIGTERM leaves it: a completed run is not resumed
    bases["resume"] = resumable
    settling = scratch / "base-settling"
    argv = ["run", str(SETTLING), "--out", str(settling), "--quiet", "--set", "run.end_time=0.006",
            "--set", "run.checkpoint.every=4"]
    for override in SMALL:
        argv += ["--set", override]
    done = _entrain(*argv)
    if done.returncode != 0:
        raise SystemExit(f"base run settling-sphere failed: {done.stderr[-500:]}")
    for later in sorted((settling / "checkpoints").glob("step-*"))[1:]:
        shutil.rmtree(later)
    _mark(settling, "interrupted")
    bases["resume-yade"] = settling
    return bases


def _mark(run: Path, status: str) -> None:
    summary = json.loads((run / "summary.json").read_text())
    summary["status"] = status
    (run / "summary.json").write_text(json.dumps(summary))


# --------------------------------------------------------------------------- sphere sources


def _scene_with_file(name: str) -> str:
    return (
        "name: probe-source\n"
        "domain: {min: [-0.05, -0.05, -0.05], max: [0.05, 0.05, 0.05]}\n"
        "gravity: [0.0, 0.0, -9.81]\n"
        "fluid: {density: 1000.0, kinematic_viscosity: 1.0e-5}\n"
        "particles:\n  defaults: {diameter: 0.002, density: 2650.0, fixed: true}\n"
        f"  spheres:\n    - file: {name}\n"
        "mesh: {cells_per_diameter: 6}\n"
        "dem: {backend: prescribed}\n"
        "flow: {inflow_velocity: 0.01}\n"
        "boundaries: {xmin: inlet, xmax: outlet}\n"
        "run: {end_time: 0.01}\n"
    )


def _csv_files() -> dict[str, bytes]:
    grid = np.stack(np.meshgrid(*(np.linspace(-0.04, 0.04, 6),) * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    good = "x,y,z\n" + "".join(f"{a!r},{b!r},{c!r}\n" for a, b, c in grid)
    found = {
        "good": good, "crlf": good.replace("\n", "\r\n"), "cr": good.replace("\n", "\r"),
        "bom": "\ufeff" + good, "header-only": "x,y,z\n", "empty": "", "no-header": good.split("\n", 1)[1],
        "unknown-column": good.replace("x,y,z", "x,y,z,colour", 1).replace("\n", ",red\n")[len("x,y,z,colour,red"):],
        "duplicate-column": good.replace("x,y,z", "x,x,z", 1), "short-row": good + "0.01,0.01\n",
        "long-row": good + "0.01,0.01,0.01,0.5\n", "huge-field": "x,y,z\n" + "1" * 200_000 + ",0,0\n",
        "quoted-newline": 'x,y,z\n"0.0\n1",0,0\n', "nul": good.replace("\n", "\x00\n", 3),
        "escape-codes": "x,y,z\n\x1b[2J0,0,0\n", "underscore": "x,y,z\n1_0e-3,0,0\n", "inf": "x,y,z\ninf,0,0\n",
        "nan": "x,y,z\nnan,0,0\n", "hex": "x,y,z\n0x1p-8,0,0\n", "arabic-digit": "x,y,z\n\u0661e-3,0,0\n",
        "fullwidth-digit": "x,y,z\n\uff11e-3,0,0\n", "spaces": "x , y , z\n 0.01 , 0 , 0 \n",
        "identical-20000": "x,y,z\n" + "0.0,0.0,0.0\n" * 20_000,
        "one-big-among-5000": "x,y,z,diameter\n0,0,0,0.02\n" + "".join(
            f"{a!r},{b!r},{c!r},0.0005\n" for a, b, c in np.random.default_rng(1).uniform(-0.045, 0.045, (5000, 3))),
        "fixed-words": "x,y,z,fixed\n0,0,0,maybe\n", "fixed-yes": "x,y,z,fixed\n0,0,0,yes\n",
        "velocity-partial": "x,y,z,vx\n0,0,0,1\n", "latin1": "x,y,z\n0,0,0\n# caf\xe9\n",
        "diameter-negative": "x,y,z,diameter\n0,0,0,-0.001\n", "density-zero": "x,y,z,density\n0,0,0,0\n",
        "outside": "x,y,z\n1,0,0\n", "overlap-pair": "x,y,z\n0,0,0\n0.0001,0,0\n",
    }
    out = {name: text.encode("utf-8", "surrogateescape") if isinstance(text, str) else text for name, text in found.items()}
    out["latin1"] = b"x,y,z\n0,0,0\n0.01,0,0 caf\xe9\n"
    out["binary"] = bytes(range(256)) * 64
    return out


def _h5(path: Path, *, n: int = 8, drop: str | None = None, rows_attr=None, fixed_dtype=bool, nan_velocity=False,
        huge: str | None = None, loop: str | None = None, bomb: bool = False, shape_of: str | None = None) -> None:
    centres = np.stack(np.meshgrid(*(np.linspace(-0.03, 0.03, 2),) * 3, indexing="ij"), axis=-1).reshape(-1, 3)[:n]
    with h5py.File(path, "w") as f:
        datasets = {
            "time": np.array([0.0, 0.01]), "step": np.array([0, 1]),
            "particles/position": np.stack([centres, centres]), "particles/velocity": np.zeros((2, n, 3)),
            "particles/radius": np.full(n, 0.001), "particles/density": np.full(n, 2650.0),
            "particles/fixed": np.zeros(n, dtype=fixed_dtype) if fixed_dtype is not str else np.array([b"no"] * n),
            "particles/id": np.arange(n),
        }
        if nan_velocity:
            datasets["particles/velocity"][1, 0, 0] = np.nan
        if shape_of:
            datasets[shape_of] = np.zeros((3, 2))
        for name, data in datasets.items():
            if name == drop or name == huge or name == loop:
                continue
            f.create_dataset(name, data=data)
        if huge:
            f.create_dataset(huge, shape=(10**11, n, 3) if "position" in huge else (10**11,), dtype="f8",
                             chunks=True)
        if loop:
            f[loop] = h5py.SoftLink("/" + loop)
        if bomb:
            del f["particles/position"]
            f.create_dataset("particles/position", shape=(20000, n, 3), dtype="f8", compression="gzip",
                             chunks=(20000, n, 3), fillvalue=0.0)
            f["particles/position"][...] = 0.0
        f.attrs["rows"] = 2 if rows_attr is None else rows_attr


def _h5_files(workdir: Path) -> dict[str, Path]:
    found = {}
    variants = {
        "good": {}, "rows-minus-one": {"rows_attr": -1}, "rows-zero": {"rows_attr": 0},
        "rows-huge": {"rows_attr": 10**12}, "rows-float": {"rows_attr": 1.5}, "rows-string": {"rows_attr": "2"},
        "fixed-bytes-no": {"fixed_dtype": str}, "fixed-float": {"fixed_dtype": float},
        "nan-velocity": {"nan_velocity": True}, "no-position": {"drop": "particles/position"},
        "no-time": {"drop": "time"}, "no-radius": {"drop": "particles/radius"},
        "huge-position": {"huge": "particles/position"}, "huge-time": {"huge": "time"},
        "loop-position": {"loop": "particles/position"}, "loop-radius": {"loop": "particles/radius"},
        "gzip-bomb": {"bomb": True}, "radius-wrong-shape": {"shape_of": "particles/radius"},
        "position-wrong-shape": {"shape_of": "particles/position"},
    }
    for name, options in variants.items():
        path = workdir / f"h5-{name}.h5"
        _h5(path, **options)
        found[name] = path
    good = found["good"].read_bytes()
    for name, data in (("truncated", good[: len(good) // 2]), ("random", bytes(range(256)) * 32), ("empty", b"")):
        path = workdir / f"h5-{name}.h5"
        path.write_bytes(data)
        found[name] = path
    foreign = workdir / "h5-foreign.h5"
    with h5py.File(foreign, "w") as f:
        f.create_dataset("data", data=np.zeros((10, 3)))
    found["foreign"] = foreign
    return found


def _source_cases(workdir: Path) -> list[dict]:
    found = []
    for name, data in _csv_files().items():
        path = workdir / f"csv-{name}.csv"
        path.write_bytes(data)
        found.append({"kind": "source", "name": f"csv:{name}", "file": path})
    for name, path in _h5_files(workdir).items():
        found.append({"kind": "source", "name": f"h5:{name}", "file": path})
    special = workdir / "special"
    special.mkdir()
    os.mkfifo(special / "fifo.csv")
    (special / "zero.csv").symlink_to("/dev/zero")
    (special / "zero.h5").symlink_to("/dev/zero")
    (special / "loop.csv").symlink_to("loop.csv")
    (special / "dir.csv").mkdir()
    (special / "dangling.csv").symlink_to("nowhere.csv")
    (special / "csv-named-h5.csv").symlink_to(workdir / "h5-good.h5")
    (special / "h5-named-csv.h5").symlink_to(workdir / "csv-good.csv")
    with open(special / "sparse.csv", "wb") as f:
        f.truncate(65 << 20)
    (special / "control-\x1b[31m-name.csv").write_bytes(_csv_files()["good"])
    for entry in sorted(special.iterdir()):
        found.append({"kind": "source", "name": f"path:{entry.name!r}", "file": entry})
    return found


# --------------------------------------------------------------------------- records and checkpoints


def _record_targets(base: Path) -> dict[str, list[str]]:
    """Files of the record base, each with its JSON keys (empty: not JSON)."""
    times = sorted((p for p in (base / "case").iterdir() if _is_time(p.name) and float(p.name) > 0),
                   key=lambda p: float(p.name))
    last = times[-1].relative_to(base).as_posix()
    return {
        "summary.json": ["status", "steps", "cells", "phases", "time_split", "results"],
        "scene.yaml": [], "particles.h5": [], "case/system/controlDict": [], f"{last}/U": [], f"{last}/p": [],
        "case/constant/polyMesh/points": [], "case/constant/transportProperties": [],
        "stats/stats.json": ["run", "window", "profiles", "u_tau"], "stats": [],
    }


def _is_time(name: str) -> bool:
    try:
        float(name)
        return True
    except ValueError:
        return False


def _resume_targets(base: Path) -> dict[str, list[str]]:
    (newest,) = sorted((base / "checkpoints").glob("step-*"))[-1:]
    step = newest.relative_to(base).as_posix()
    found = {
        f"{step}/manifest.json": ["files", "step", "time", "dt", "format", "version"],
        f"{step}/coupler.json": ["step", "time", "dt", "rows", "n_procs", "vtp", "output_every"],
        f"{step}/states.npz": [], f"{step}/particles-tail.npz": [], f"{step}/scene.yaml": [],
        "scene.yaml": [], "summary.json": ["status"], "particles.h5": [], ".entrain-lock": [],
    }
    for path in sorted(newest.rglob("*")):
        relative = path.relative_to(base).as_posix()
        if path.is_file() and relative not in found and path.name in ("U", "p", "entrainIBM.state", "phi") \
                or path.suffix in (".bin", ".xml", ".gz", ".yade"):
            found.setdefault(relative, [])
    return found


def _damage_cases(kind: str, base_name: str, targets: dict[str, list[str]], quick: bool) -> list[dict]:
    found = []
    for target, keys in targets.items():
        damages = {name: _bytes_damage(name) for name in BYTE_DAMAGES}
        if keys:
            damages |= _json_damages(keys)
        if target == "stats":
            damages = {"a-file": lambda p: (shutil.rmtree(p), p.write_text("{}")),
                       "fifo": _bytes_damage("fifo"), "dev-zero": _bytes_damage("dev-zero")}
        for index, (name, damage) in enumerate(damages.items()):
            if quick and index % 3:
                continue
            found.append({"kind": kind, "base": base_name, "name": f"{base_name}:{target}:{name}",
                          "target": target, "damage": damage})
    if kind == "record":
        found.append({"kind": kind, "base": base_name, "name": f"{base_name}:only-scene-junk-summary",
                      "target": None, "damage": _skeleton})
        found.append({"kind": kind, "base": base_name, "name": f"{base_name}:scene-of-another-run",
                      "target": None, "damage": _other_scene})
    else:
        found.append({"kind": kind, "base": base_name, "name": f"{base_name}:manifest-lists-no-files",
                      "target": None, "damage": _empty_manifest})
        found.append({"kind": kind, "base": base_name, "name": f"{base_name}:completed-not-extended",
                      "target": None, "damage": lambda root: _mark(root, "completed")})
    return found


def _skeleton(root: Path) -> None:
    for entry in list(root.iterdir()):
        if entry.name not in ("scene.yaml",):
            shutil.rmtree(entry) if entry.is_dir() and not entry.is_symlink() else entry.unlink()
    (root / "summary.json").write_text("junk")
    (root / "case" / "system").mkdir(parents=True)
    (root / "case" / "system" / "controlDict").write_text("application pimpleFoam;\n")


def _other_scene(root: Path) -> None:
    text = (root / "scene.yaml").read_text()
    (root / "scene.yaml").write_text(text.replace("cells_per_diameter: 8", "cells_per_diameter: 12"))


def _empty_manifest(root: Path) -> None:
    (newest,) = sorted((root / "checkpoints").glob("step-*"))[-1:]
    manifest = json.loads((newest / "manifest.json").read_text())
    manifest["files"] = []
    (newest / "manifest.json").write_text(json.dumps(manifest))
    for entry in list(newest.iterdir()):
        if entry.name != "manifest.json":
            shutil.rmtree(entry) if entry.is_dir() else entry.unlink()


def cases(workdir: Path, bases: dict[str, Path], quick: bool, only: set[str]) -> list[dict]:
    found = []
    if "source" in only:
        found += _source_cases(workdir)
    if "record" in only:
        found += _damage_cases("record", "record", _record_targets(bases["record"]), quick)
    if "resume" in only:
        found += _damage_cases("resume", "resume", _resume_targets(bases["resume"]), quick)
        found += _damage_cases("resume", "resume-yade", _resume_targets(bases["resume-yade"]), quick)
    return found


# --------------------------------------------------------------------------- one case


def _run(argv: list[str], cwd: Path, time_limit: float) -> tuple[int | None, str, float, float, float]:
    started = time.perf_counter()
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        child = subprocess.Popen([str(ENTRAIN), *argv], stdout=out, stderr=err, cwd=cwd, start_new_session=True)
        killer = threading.Timer(time_limit, lambda: os.killpg(child.pid, 9))
        killer.start()
        try:
            _, status, usage = os.wait4(child.pid, 0)
        finally:
            killer.cancel()
        seconds = time.perf_counter() - started
        err.seek(0)
        code = os.waitstatus_to_exitcode(status)
        return (None if code == -9 and seconds >= time_limit else code, err.read().decode("utf-8", "replace"),
                seconds, usage.ru_utime + usage.ru_stime, usage.ru_maxrss * 1024.0)


def probe(case: dict, bases: dict[str, Path], workdir: Path, time_limit: float) -> dict:
    kind = case["kind"]
    changed = False
    if kind == "source":
        scene = workdir / f"scene-{abs(hash(case['name']))}.yaml"
        scene.write_text(_scene_with_file(json.dumps(str(case["file"]))))
        runs = [["check", str(scene)]]
        root = None
    else:
        root = workdir / f"case-{abs(hash(case['name']))}"
        shutil.copytree(bases[case["base"]], root, symlinks=True)
        target = root / case["target"] if case["target"] else root
        case["damage"](target)
        if kind == "record":
            runs = [["stats", str(root), "--quiet"], ["report", str(root), "--reference", "ji2013", "--quiet"]]
        else:
            runs = [["run", "--resume", str(root), "--quiet"]]
    rows = []
    for argv in runs:
        before = tree_digest(root) if kind == "resume" else None
        code, stderr, seconds, cpu, peak = _run(argv, workdir, time_limit)
        if kind == "resume":
            changed = tree_digest(root) != before
        lines = [line for line in stderr.splitlines() if line.strip() and not line.startswith("entrain: skipped")
                 and not line.startswith("entrain: warning")]
        if code is None:
            outcome = "slow"
        elif "Traceback" in stderr:
            outcome = "traceback"
        elif peak > LARGE_BYTES:
            outcome = "large"
        elif code == 0:
            outcome = "accepted"
        elif code == 2 and len(lines) == 1 and lines[0].startswith("entrain: error: "):
            outcome = "changed" if changed else "refused"
        elif code == 1:
            outcome = "failed"
        else:
            outcome = "other"
        rows.append({"kind": kind, "command": argv[0], "name": case["name"], "outcome": outcome, "exit": code,
                     "seconds": round(seconds, 2), "cpu_s": round(cpu, 2), "peak_mib": round(peak / 2**20, 1),
                     "stderr": (lines[-1] if lines else "")[:300]})
    if root is not None:
        shutil.rmtree(root, ignore_errors=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--quick", action="store_true", help="every third damage only")
    parser.add_argument("--time-limit", type=float, default=20.0)
    parser.add_argument("--only", nargs="*", default=["source", "record", "resume"])
    options = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="entrain-probe-") as scratch:
        scratch_path = Path(scratch)
        bases = build_bases(scratch_path) if {"record", "resume"} & set(options.only) else {}
        todo = cases(scratch_path, bases, options.quick, set(options.only))
        print(f"{len(todo)} cases, {options.jobs} at a time", flush=True)
        with ThreadPoolExecutor(options.jobs) as pool:
            rows = [row for found in pool.map(lambda c: probe(c, bases, scratch_path, options.time_limit), todo)
                    for row in found]
    counts: dict[str, dict[str, int]] = {}
    for row in rows:
        per = counts.setdefault(f"{row['kind']}:{row['command']}", {})
        per[row["outcome"]] = per.get(row["outcome"], 0) + 1
    RESULTS.mkdir(parents=True, exist_ok=True)
    fields = ["kind", "command", "name", "outcome", "exit", "seconds", "cpu_s", "peak_mib", "stderr"]
    with open(RESULTS / "file_probe.csv", "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    report = {
        "command": "python benchmarks/probe_files.py" + (" --quick" if options.quick else ""),
        "cases": len(todo), "runs": len(rows), "counts": counts,
        "slowest": max(rows, key=lambda r: r["seconds"])["name"] if rows else None,
        "largest_mib": max((r["peak_mib"] for r in rows), default=0.0),
        "problems": [r for r in rows if r["outcome"] not in ("refused", "accepted")],
    }
    (RESULTS / "file_probe.json").write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    print(json.dumps({k: report[k] for k in ("cases", "runs", "counts", "largest_mib")}, indent=1))
    for row in report["problems"][:60]:
        print(f"  {row['outcome']:9s} {row['seconds']:7.2f} s  {row['command']} {row['name']}: {row['stderr'][:120]}")
    return 0 if not report["problems"] else 1


if __name__ == "__main__":
    sys.exit(main())
