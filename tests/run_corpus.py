"""Run directories to damage: a synthetic run (no OpenFOAM), real small runs, and the damage operations.

- :func:`synthetic_run` writes a run directory with the project's own writers
  where they exist (``scene.yaml``, ``particles.h5`` by ``ParticleHistory``) and
  ASCII OpenFOAM files by hand (a case of a few cells: ``U`` and ``alphaSolid``
  at three times, the mesh's ``points``, ``transportProperties``), with the cell
  centres and volumes already in ``stats/mesh/0`` so that ``entrain stats``
  reads it without running postProcess: the regression tests and the fuzz
  suite's CI budget use it.
- :func:`real_runs` makes two real runs of ``fixed-sphere-re20`` (6 and 7
  cells per diameter, 0.05 s, pimpleFoam and the IBM library; a few seconds
  each) and runs ``entrain stats`` on each once (postProcess's cell centres are
  then kept in ``stats/mesh``): the ``-m system`` corpus.
- :data:`DAMAGES`: each a function ``damage(run_dir, target, other_run)`` that
  spoils ``run_dir/target`` one way (truncate, a FIFO, a link to ``/dev/zero``,
  junk bytes, JSON nested 200 000 deep, a JSON list, wrong types, another
  run's file, removed, a directory, a link loop).

A damaged run must give ``entrain stats``/``report`` an exit 0 with the run's
statistics or an exit 2 with one line naming what is wrong: :func:`judged`.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

__all__ = ["synthetic_run", "real_runs", "damage", "DAMAGES", "HOW", "TARGETS", "JSON_TARGETS", "judged", "time_limit",
           "REAL_OVERRIDES", "JUNK"]

REAL_OVERRIDES = ["mesh.cells_per_diameter=6", "run.end_time=0.05", "run.write_interval=0.01"]
JUNK = b"JUNK-\x01\x02\xff\xfe RAW BYTES \x1b[31m"
"""Bytes that must never reach the terminal: a refusal naming a file shows none of them."""

_FIELD_CLASS = {3: "volVectorField", 1: "volScalarField"}


def write_field(path: Path, values: np.ndarray, name: str | None = None) -> Path:
    """An ASCII OpenFOAM field file of ``values`` ((n, 3) or (n,)), as pimpleFoam writes one."""
    values = np.asarray(values, dtype=float)
    components = 1 if values.ndim == 1 else values.shape[1]
    if components == 3:
        body = "\n".join(f"({a:.17g} {b:.17g} {c:.17g})" for a, b, c in values)
        kind = "List<vector>"
    else:
        body = "\n".join(f"{v:.17g}" for v in values)
        kind = "List<scalar>"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        f"FoamFile\n{{\n    version 2.0;\n    format ascii;\n    class {_FIELD_CLASS[components]};\n"
        f"    object {name or path.name};\n}}\ndimensions [0 1 -1 0 0 0 0];\n"
        f"internalField nonuniform {kind}\n{values.shape[0]}\n(\n{body}\n)\n;\nboundaryField\n{{\n}}\n")
    return path


def synthetic_run(run_dir: Path, layers: int = 4, per_layer: int = 4, times: tuple[float, ...] = (0.0, 0.01, 0.02),
                  rows: int = 3, scene_name: str = "fixed-sphere-re20") -> Path:
    """A complete small run directory (module doc): ``layers`` x ``per_layer`` cells in a channel-like
    stack, the scene's spheres in ``particles.h5`` for ``rows`` steps."""
    from workflow.exchange import HydroForces, ParticleStates
    from workflow.outputs import ParticleHistory
    from workflow.scene import load_scene

    scene = load_scene(scene_name)
    particles = scene.derived.particles
    run_dir = Path(run_dir)
    case = run_dir / "case"
    (case / "system").mkdir(parents=True)
    (case / "system" / "controlDict").write_text("FoamFile { version 2.0; format ascii; class dictionary; "
                                                "object controlDict; }\napplication pimpleFoam;\n")
    mesh = case / "constant" / "polyMesh"
    mesh.mkdir(parents=True)
    (case / "constant" / "transportProperties").write_text(
        "FoamFile { version 2.0; format ascii; class dictionary; object transportProperties; }\n"
        "transportModel Newtonian;\nnu [0 2 -1 0 0 0 0] 1e-06;\n")
    cells = layers * per_layer
    z = (np.arange(cells) // per_layer + 0.5) * 0.01
    x = (np.arange(cells) % per_layer + 0.5) * 0.01
    centres = np.column_stack([x, np.full(cells, 0.005), z])
    points = np.array([[0, 0, 0], [per_layer * 0.01, 0.01, layers * 0.01]], dtype=float)
    (mesh / "points").write_text("FoamFile { version 2.0; format ascii; class vectorField; object points; }\n"
                                 f"{len(points)}\n(\n" + "\n".join(f"({a} {b} {c})" for a, b, c in points) + "\n)\n")
    (mesh / "owner").write_text("FoamFile { version 2.0; format ascii; class labelList; object owner; }\n0\n()\n")
    past = 1_000_000_000
    for path in mesh.iterdir():
        os.utime(path, (past, past))  # older than the stored C and V: postProcess is not run
    write_field(run_dir / "stats" / "mesh" / "0" / "C", centres)
    write_field(run_dir / "stats" / "mesh" / "0" / "V", np.full(cells, 1e-6))
    for t in times:
        name = "0" if t == 0 else f"{t:g}"
        velocity = np.column_stack([0.1 * z / z.max() * (t > 0), np.zeros(cells), np.zeros(cells)])
        write_field(case / name / "U", velocity)
        write_field(case / name / "alphaSolid", np.where(z < 0.01, 0.2, 0.0))
    (run_dir / "scene.yaml").write_text(scene.to_yaml())
    dt = times[-1] / max(rows, 1)
    with ParticleHistory(run_dir / "particles.h5", scene, particles) as history:
        for step in range(1, rows + 1):
            n = particles.count
            states = ParticleStates(id=particles.id, flags=np.zeros(n, dtype=np.uint8), radius=particles.radius,
                                    position=particles.position, velocity=np.zeros((n, 3)),
                                    angular_velocity=np.zeros((n, 3)))
            forces = HydroForces(id=particles.id, force=np.tile([1e-6 * step, 0, 1e-7], (n, 1)),
                                 torque=np.zeros((n, 3)), slip_rms=np.zeros(n))
            history.append(step, dt * step, states, forces)
    phases = [{"name": "run", "start": 0.0, "end": times[-1], "first_step": 1, "last_step": rows}]
    (run_dir / "summary.json").write_text(json.dumps({
        "status": "completed", "reason": None, "scene": scene.name, "steps": rows, "sim_time": times[-1],
        "particles": particles.count, "phases": phases, "wall_s": {"total": 1.0}, "cpu_s": 1.0}, indent=2))
    (run_dir / "logs").mkdir()
    return run_dir


def real_runs(base: Path) -> dict[str, Path]:
    """Two real runs (module doc) under ``base``, each with ``stats/`` written once: ``fixed`` and ``other``."""
    entrain = str(Path(sys.executable).with_name("entrain"))
    runs = {"fixed": REAL_OVERRIDES, "other": ["mesh.cells_per_diameter=7", *REAL_OVERRIDES[1:]]}
    made = {}
    for name, overrides in runs.items():
        run_dir = Path(base) / name
        argv = [entrain, "run", "fixed-sphere-re20", "--out", str(run_dir), "--quiet"]
        for override in overrides:
            argv += ["--set", override]
        subprocess.run(argv, check=True, capture_output=True, timeout=240)
        subprocess.run([entrain, "stats", str(run_dir), "--quiet"], check=True, capture_output=True, timeout=120)
        made[name] = run_dir
    return made


# ---- damage -----------------------------------------------------------------------------------

def _replace(path: Path) -> None:
    """Whatever is at ``path`` removed (a FIFO, a link, a file, a directory): never opened."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif os.path.lexists(path):
        path.unlink()


def _truncate(path: Path, other: Path) -> None:
    if path.is_file() and not path.is_symlink():
        size = path.stat().st_size
        with open(path, "r+b") as handle:
            handle.truncate(size // 2)


def _empty(path: Path, other: Path) -> None:
    _replace(path)
    path.write_bytes(b"")


def _fifo(path: Path, other: Path) -> None:
    _replace(path)
    os.mkfifo(path)


def _dev_zero(path: Path, other: Path) -> None:
    _replace(path)
    path.symlink_to("/dev/zero")


def _junk(path: Path, other: Path) -> None:
    _replace(path)
    path.write_bytes(JUNK * 40)


def _nested(path: Path, other: Path) -> None:
    _replace(path)
    path.write_bytes(b"[" * 200_000 + b"]" * 200_000)


def _json_list(path: Path, other: Path) -> None:
    _replace(path)
    path.write_text("[1, 2, 3]")


def _wrong_types(path: Path, other: Path) -> None:
    """Every value of a JSON object's top level (and one level down) swapped for another type."""
    body = None
    if path.is_file() and not path.is_symlink():  # never read a FIFO an earlier damage left
        try:
            body = json.loads(path.read_text())
        except (OSError, ValueError, RecursionError):
            pass
    if not isinstance(body, dict):
        _json_list(path, other)
        return
    swap = {str: 7, int: "7", float: [1.5], bool: "yes", type(None): {"x": 1}, list: "list", dict: 3.5}

    def spoil(value):
        if isinstance(value, dict):
            return {k: swap.get(type(v), None) for k, v in value.items()}
        return swap.get(type(value), None)

    path.write_text(json.dumps({k: spoil(v) for k, v in body.items()}))


def _removed(path: Path, other: Path) -> None:
    _replace(path)


def _directory(path: Path, other: Path) -> None:
    _replace(path)
    path.mkdir()


def _link_loop(path: Path, other: Path) -> None:
    _replace(path)
    path.symlink_to(path.name)


def _nan(path: Path, other: Path) -> None:
    """A field's first value turned into nan (an OpenFOAM file stays parseable)."""
    if not path.is_file() or path.is_symlink():
        return
    text = path.read_bytes()
    at = text.find(b"(\n(")
    if at >= 0:
        path.write_bytes(text[:at + 3] + b"nan nan nan" + text[text.find(b")", at + 3):])


DAMAGES: dict[str, Callable[[Path, Path], None]] = {
    "truncate": _truncate, "empty": _empty, "fifo": _fifo, "dev_zero": _dev_zero, "junk": _junk,
    "nested_json": _nested, "json_list": _json_list, "wrong_types": _wrong_types, "removed": _removed,
    "directory": _directory, "link_loop": _link_loop, "nan": _nan,
}
HOW = (*DAMAGES, "another_runs")
"""Every damage: those of :data:`DAMAGES`, and ``another_runs`` (the other run's file in its place)."""

TARGETS = ("summary.json", "scene.yaml", "particles.h5", "stats", "stats/stats.json", "stats/mesh/0/C",
           "case/LAST/U", "case/LAST/alphaSolid", "case/LAST", "case/0/U", "case/constant/transportProperties",
           "case/constant/polyMesh/points", "case/constant/polyMesh/owner", "case/system/controlDict",
           "stats/profiles.csv", "stats/report.md")
"""What a damage is applied to (``LAST``: the last written time)."""

JSON_TARGETS = ("summary.json", "stats/stats.json")


def resolve(run_dir: Path, target: str) -> Path:
    """``target`` of :data:`TARGETS` inside ``run_dir`` (``LAST`` the last written time's name)."""
    if "LAST" in target:
        from workflow.case_fields import written_times

        times = list(written_times(run_dir / "case"))
        target = target.replace("LAST", times[-1] if times else "0")
    return run_dir / target


def damage(run_dir: Path, target: str, how: str, other: Path) -> Path:
    """Apply damage ``how`` to ``target`` of ``run_dir`` (``other``: another run, for ``another_runs``)."""
    path = resolve(run_dir, target)
    if how == "another_runs":
        source = resolve(other, target)
        _replace(path)
        if source.is_dir():
            shutil.copytree(source, path)
        elif source.exists():
            shutil.copy2(source, path)
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    DAMAGES[how](path, other)
    return path


class TimedOut(Exception):
    """The command ran past its time limit (a hang)."""


@contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """SIGALRM after ``seconds``: a command that hangs (a FIFO read) fails the test instead."""
    def expire(signum, frame):
        raise TimedOut(f"ran past {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def judged(result, run_dir: Path, command: str = "stats") -> str:
    """What ``entrain stats``/``report``'s click ``result`` was: ``"ok"`` (exit 0 and stats/stats.json
    of the run written, or for ``report`` report.md) or ``"refused"`` (exit 2, one stderr line, no
    raw byte of a file); AssertionError for anything else (a traceback, another exit, a message of
    several lines)."""
    from workflow.run_layout import read_stats

    assert not isinstance(result.exception, TimedOut), f"hang: {result.exception}"
    if result.exit_code == 0:
        if command == "report":
            assert (run_dir / "stats" / "report.md").is_file()
        else:
            body = read_stats(run_dir / "stats" / "stats.json")
            assert body["run"] == run_dir.name, body["run"]
        return "ok"
    assert result.exit_code == 2, (result.exit_code, result.output, repr(result.exception))
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("entrain: error: "), result.stderr
    assert "JUNK" not in lines[0] and "RAW BYTES" not in lines[0] and "\x1b" not in lines[0], lines[0]
    assert lines[0].isprintable(), lines[0]
    return "refused"


# ---- the probe: every damage on every target, both commands, in subprocesses ------------------

def probe(base: Path, real: bool, timeout_s: float = 20.0) -> dict[str, int]:
    """Every (target, damage, command) once on a fresh copy of each run; the outcome counts:
    ``ok`` (exit 0, stats.json of the run), ``refused`` (exit 2, one line), ``traceback``,
    ``hang`` (past ``timeout_s``), ``other`` (another exit, several lines, raw bytes shown)."""
    import itertools

    entrain = str(Path(sys.executable).with_name("entrain"))
    base = Path(base)
    if real:
        runs = real_runs(base / "corpus")
    else:
        runs = {"fixed": synthetic_run(base / "corpus" / "fixed"),
                "other": synthetic_run(base / "corpus" / "other", layers=5, rows=4)}
        subprocess.run([entrain, "stats", str(runs["fixed"]), "--quiet"], check=True, capture_output=True)
        subprocess.run([entrain, "stats", str(runs["other"]), "--quiet"], check=True, capture_output=True)
    counts: dict[str, int] = {}
    examples: dict[str, str] = {}
    for n, (target, how, command) in enumerate(itertools.product(TARGETS, HOW, ("stats", "report"))):
        run_dir = base / "work" / f"run{n}"
        shutil.copytree(runs["fixed"], run_dir, symlinks=True)
        damage(run_dir, target, how, runs["other"])
        argv = [entrain, command, str(run_dir), "--quiet", *(["--reference", "ji2013"] if command == "report" else [])]
        try:
            done = subprocess.run(argv, capture_output=True, timeout=timeout_s, stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired:
            outcome = "hang"
        else:
            err = done.stderr.decode("utf-8", "replace")
            lines = err.splitlines()
            if "Traceback" in err:
                outcome = "traceback"
            elif done.returncode == 0:
                outcome = "ok"
            elif done.returncode == 2 and len(lines) == 1 and "JUNK" not in err and lines[0].isprintable():
                outcome = "refused"
            else:
                outcome = "other"
        counts[outcome] = counts.get(outcome, 0) + 1
        if outcome not in ("ok", "refused"):
            examples.setdefault(f"{outcome}: {target} {how} {command}", "")
        shutil.rmtree(run_dir, ignore_errors=True)
    for line in examples:
        print(line)
    return counts


if __name__ == "__main__":  # python tests/run_corpus.py BASE [--real]
    import tempfile

    where = Path(sys.argv[1]) if len(sys.argv) > 1 and not sys.argv[1].startswith("-") else Path(tempfile.mkdtemp())
    print(probe(where, real="--real" in sys.argv))
