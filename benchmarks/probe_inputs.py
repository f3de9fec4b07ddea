"""Probe ``entrain check`` as a new user would: hundreds of bad or odd inputs, each in its own process.

    .venv/bin/python benchmarks/probe_inputs.py [--jobs 2] [--quick] [--time-limit 20]

Every case is one real ``entrain check`` process (``.venv/bin/entrain``) with a
2 GiB address-space limit and a wall-time limit, so a hang, a memory blow-up
or a traceback shows as what it is. The cases (built by :func:`cases`):

- every leaf key of the resolved built-in scenes ``fixed-sphere-re20`` and
  ``tencate-e4`` (the DEM's keys on the latter, the rest on the former) set by
  ``--set`` to each of ``VALUES`` (extremes, subnormals,
  NaN/inf, YAML 1.1 forms, tags, huge integers, wrong types);
- scene files of odd YAML shapes (``YAML_SHAPES``: aliases, alias bombs,
  deep nesting, duplicate keys, tags, sizes, encodings);
- odd ``--set`` strings and command lines (``ODD_ARGS``).

Each outcome is one of:

    refused     exit 2, one stderr line ``entrain: error: KEY: got ...; accepted: ...``
    accepted    exit 0 (a valid, if odd, scene)
    traceback   a Python traceback on stderr
    slow        took more than 2 CPU s (the issue-9 bound for ``entrain check``;
                the child's own CPU time from wait4, so another program
                loading the machine does not make a case slow)
    timeout     killed at --time-limit
    other       anything else (several lines, another exit code)

Writes ``benchmarks/results/input_probe.csv`` (one row per case) and
``benchmarks/results/input_probe.json`` (counts, and every case that is not
``refused`` or ``accepted``), quoted by docs/reliability.md.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
ENTRAIN = ROOT / ".venv" / "bin" / "entrain"
BASE_SCENES = ("fixed-sphere-re20", "tencate-e4")
_DEM_KEYS = ("dem.", "particles.materials.nylon.", "particles.defaults.initial_velocity")
CHECK_BOUND_S = 2.0
MEMORY_LIMIT_BYTES = 2 << 30

VALUES = [
    "0", "-1", "1", "1e308", "-1e308", "1.7976931348623157e308", "5e-324", "1e-308", "-5e-324",
    ".nan", ".inf", "-.inf", "true", "yes", "no", "on", "null", "~", "abc", "''",
    "1:30", "0x10", "0o17", "1_000", "+12", "010", "!!float abc", "!!int 1e3", "!!binary aGk=",
    "1" * 5000, "-" + "9" * 400, "[]", "[1, 2]", "[1e308, 1e308, 1e308]", "[.nan, 0, 0]",
    "{}", "{a: 1}", "'" + "x" * 300 + "'", "[[[[[[[[[[1]]]]]]]]]]", "1000000000",
]

_BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{n}: &{n} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n"
    for p, n in zip("abcdefgh", "bcdefghi")
)


def _scene_text(name: str) -> str:
    return (ROOT / "workflow" / "scenes" / f"{name}.yaml").read_text(encoding="utf-8")


def _yaml_shapes() -> dict[str, bytes]:
    base = _scene_text("fixed-sphere-re20")
    return {
        "recursive-alias": (base + "\nextra: &r [1, *r]\n").encode(),
        "alias-bomb": (_BOMB + base).encode(),
        "alias-bomb-in-key": (base.replace("description:", "description: *i\nx_:") + "\n" + _BOMB).encode(),
        "alias-reuse": (base + "\nfoo: &v 1\nbar: *v\n").encode(),
        "deep-nesting-5000": (base + "\ndeep: " + "[" * 5000 + "]" * 5000 + "\n").encode(),
        "deep-mapping-200": (base + "\ndeep:" + "".join(f"\n{' ' * (i + 1)}k{i}:" for i in range(200)) + " 1\n").encode(),
        "duplicate-top-key": (base + "\nname: another\n").encode(),
        "duplicate-nested-key": base.replace("density:", "density: 1\n  density:", 1).encode(),
        "python-tag": (base + "\nx: !!python/object/apply:os.system ['true']\n").encode(),
        "custom-tag": (base + "\nx: !custom 1\n").encode(),
        "set-tag": (base + "\nx: !!set {a, b}\n").encode(),
        "timestamp": (base + "\nx: 2001-12-14\n").encode(),
        "two-line-description": base.replace("description:", "description: |\n  line one\n  line two\nx_old:", 1).encode(),
        "huge-file-8MiB": (base + "\n# " + "x" * (8 << 20) + "\n").encode(),
        "latin-1": base.encode() + "\n# caf\xe9\n".encode("latin-1"),
        "utf-16": base.encode("utf-16"),
        "nul-bytes": base.encode() + b"\x00\x00",
        "empty": b"",
        "only-comment": b"# nothing\n",
        "a-list": b"- 1\n- 2\n",
        "a-scalar": b"42\n",
        "multi-document": (base + "\n---\n" + base).encode(),
        "tabs": base.replace("  ", "\t").encode(),
        "huge-int": (base.replace("cells_per_diameter: 12", "cells_per_diameter: " + "9" * 5000)).encode(),
        "huge-table": (base + "\n").encode(),  # replaced below with a 400-row motion table
    }


def _table_scene(rows: int) -> bytes:
    import yaml

    data = yaml.safe_load(_scene_text("moving-sphere"))
    data["particles"]["defaults"]["motion"] = {
        "kind": "table",
        "table": [[0.001 * k, 0.01 * (-1) ** k, 0.0, 0.0] for k in range(rows)],
    }
    return yaml.safe_dump(data).encode()


ODD_ARGS = [
    ["fixed-sphere-re20", "--set", "mesh.cells_per_diameter=1000000000"],
    ["fixed-sphere-re20", "--set", "domain.min=[-1000,-1000,-1000]", "--set", "domain.max=[1000,1000,1000]"],
    ["moving-sphere", "--set", "particles.defaults.motion={kind: sine, amplitude: [0.001, 0, 0], frequency: 1e12}"],
    ["fixed-sphere-re20", "--set", "particles.defaults.diameter=1e-308"],
    ["fixed-sphere-re20", "--set", "run.end_time=1e308"],
    ["fixed-sphere-re20", "--set", "flow.inflow_velocity=1e308"],
    ["fixed-sphere-re20", "--set", "run.cfl=5e-324"],
    ["tencate-e4", "--set", "fluid.kinematic_viscosity=1e308"],
    ["tencate-e4", "--set", "particles.materials.nylon={model: hertz, young_modulus: 1e300, poisson_ratio: 0.3}"],
    ["fixed-sphere-re20", "--set", "coupling.timeout=1e308"],
    ["fixed-sphere-re20", "--set", "="],
    ["fixed-sphere-re20", "--set", "nokey"],
    ["fixed-sphere-re20", "--set", "a..b=1"],
    ["fixed-sphere-re20", "--set", "mesh=1"],
    ["fixed-sphere-re20", "--set", "mesh.cells_per_diameter"],
    ["fixed-sphere-re20", "--set", "mesh.cells_per_diameter=&a 1"],
    ["fixed-sphere-re20", "--set", "mesh.cells_per_diameter=*a"],
    ["fixed-sphere-re20", "--set", "mesh.cells_per_diameter=[" * 3000],
    ["fixed-sphere-re20", "--set", "x" * 5000 + "=1"],
    ["fixed-sphere-re20", "--set", "name=" + "a" * 5000],
    ["fixed-sphere-re20", "--set", "name=../../etc"],
    ["fixed-sphere-re20", "--set", "name=a/b"],
    ["fixed-sphere-re20", "--set", "description=two\nlines"],
    ["no-such-scene"],
    ["x" * 5000 + ".yaml"],
    ["/" + "d" * 300 + "/scene.yaml"],
    ["/dev/zero"],
    ["/proc/self/mem"],
    ["/"],
    [""],
    ["fixed-sphere-re20", "--bogus"],
    [],
]


def cases(quick: bool = False) -> list[dict]:
    """Every probe case: a name, the ``entrain check`` arguments, and an optional scene file's bytes."""
    import yaml

    found: list[dict] = []
    values = VALUES[::4] if quick else VALUES
    keys: dict[str, str] = {}  # every leaf key, probed on the first base scene that has it
    for scene in BASE_SCENES:
        resolved = subprocess.run(
            [str(ROOT / ".venv" / "bin" / "python"), "-c",
             f"from workflow.scene import load_scene; print(load_scene({scene!r}).to_yaml())"],
            capture_output=True, text=True, check=True, cwd=ROOT,
        ).stdout
        for key in _leaf_keys(yaml.safe_load(resolved)):
            if key.startswith(_DEM_KEYS) and scene != "tencate-e4":
                continue  # the DEM's keys mean something only where YADE runs
            keys.setdefault(key, scene)
    for key, scene in keys.items():
        for value in values:
            found.append({"name": f"{scene}:{key}={value[:40]}", "args": [scene, "--set", f"{key}={value}"]})
    shapes = _yaml_shapes()
    shapes["huge-table"] = _table_scene(400)
    for name, data in shapes.items():
        found.append({"name": f"yaml:{name}", "args": ["{file}"], "file": data})
    for args in ODD_ARGS:
        found.append({"name": "args:" + " ".join(args)[:80], "args": args})
    return found


def _leaf_keys(data: object, prefix: str = "") -> list[str]:
    if isinstance(data, dict):
        keys = []
        for key, value in data.items():
            keys += _leaf_keys(value, f"{prefix}{key}.")
        return keys or [prefix.rstrip(".")]
    return [prefix.rstrip(".")]


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT_BYTES, MEMORY_LIMIT_BYTES))


def probe(case: dict, time_limit: float, workdir: Path) -> dict:
    """Run one case; its outcome and measurements."""
    args = list(case["args"])
    if "file" in case:
        path = workdir / f"{abs(hash(case['name']))}.yaml"
        path.write_bytes(case["file"])
        args = [str(path) if a == "{file}" else a for a in args]
    started = time.perf_counter()
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        child = subprocess.Popen(
            [str(ENTRAIN), "check", *args], stdout=out, stderr=err, preexec_fn=_limit_memory, cwd=workdir,
        )
        killer = threading.Timer(time_limit, child.kill)
        killer.start()
        try:
            _, status, usage = os.wait4(child.pid, 0)  # this child's own CPU time, whatever else runs
        finally:
            killer.cancel()
        child.returncode = os.waitstatus_to_exitcode(status)
        seconds = time.perf_counter() - started
        cpu = usage.ru_utime + usage.ru_stime
        err.seek(0)
        code, stderr = child.returncode, err.read().decode("utf-8", "replace")
    if code == -9 and seconds >= time_limit:
        return {"name": case["name"], "outcome": "timeout", "exit": None, "seconds": time_limit,
                "cpu_s": round(cpu, 3), "peak_mib": round(usage.ru_maxrss / 1024, 1), "stderr": ""}
    lines = [line for line in stderr.splitlines() if line.strip()]
    if "Traceback" in stderr:
        outcome = "traceback"
    elif cpu > CHECK_BOUND_S:
        outcome = "slow"
    elif code == 0:
        outcome = "accepted"
    elif code == 2 and len(lines) == 1 and lines[0].startswith("entrain: error: ") and "accepted" in lines[0]:
        outcome = "refused"
    elif code == 2 and len(lines) == 1 and lines[0].startswith("entrain: error: "):
        outcome = "refused"  # click's own usage errors say what is wrong without "accepted"
    else:
        outcome = "other"
    return {
        "name": case["name"], "outcome": outcome, "exit": code, "seconds": round(seconds, 3),
        "cpu_s": round(cpu, 3), "peak_mib": round(usage.ru_maxrss / 1024, 1),
        "stderr": (lines[-1] if lines else "")[:300],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--quick", action="store_true", help="every 4th value only")
    parser.add_argument("--time-limit", type=float, default=20.0)
    parser.add_argument("--recheck", action="store_true",
                        help="run again, one at a time, only the cases input_probe.json lists as problems")
    options = parser.parse_args(argv)
    todo = cases(options.quick)
    if options.recheck:
        return _recheck(todo, options.time_limit)
    print(f"{len(todo)} cases, {options.jobs} at a time", flush=True)
    with tempfile.TemporaryDirectory() as scratch, ThreadPoolExecutor(options.jobs) as pool:
        rows = list(pool.map(lambda c: probe(c, options.time_limit, Path(scratch)), todo))
    counts: dict[str, int] = {}
    for row in rows:
        counts[row["outcome"]] = counts.get(row["outcome"], 0) + 1
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / "input_probe.csv", "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=["name", "outcome", "exit", "seconds", "cpu_s", "peak_mib", "stderr"])
        writer.writeheader()
        writer.writerows(rows)
    slowest = max(rows, key=lambda r: r["cpu_s"])
    largest = max(rows, key=lambda r: r["peak_mib"])
    report = {
        "command": "python benchmarks/probe_inputs.py" + (" --quick" if options.quick else ""),
        "cases": len(rows),
        "counts": counts,
        "slowest": {"name": slowest["name"], "cpu_s": slowest["cpu_s"], "wall_s": slowest["seconds"]},
        "largest": {"name": largest["name"], "peak_mib": largest["peak_mib"]},
        "median_cpu_s": sorted(r["cpu_s"] for r in rows)[len(rows) // 2],
        "problems": [r for r in rows if r["outcome"] not in ("refused", "accepted")],
    }
    (RESULTS / "input_probe.json").write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    print(json.dumps({k: report[k] for k in ("cases", "counts", "slowest", "largest", "median_cpu_s")}))
    for row in report["problems"][:40]:
        print(f"  {row['outcome']:9s} {row['seconds']:7.2f} s  {row['name']}: {row['stderr'][:120]}")
    return 0 if not report["problems"] else 1


def _recheck(todo: list[dict], time_limit: float) -> int:
    """Re-run the recorded problems alone; update their rows, the counts and the problems."""
    report = json.loads((RESULTS / "input_probe.json").read_text(encoding="utf-8"))
    again = {row["name"] for row in report["problems"]}
    by_name = {case["name"]: case for case in todo}
    with open(RESULTS / "input_probe.csv", newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    with tempfile.TemporaryDirectory() as scratch:
        fresh = {name: probe(by_name[name], time_limit, Path(scratch)) for name in sorted(again) if name in by_name}
    rows = [fresh.get(row["name"], row) for row in rows]
    counts: dict[str, int] = {}
    for row in rows:
        counts[row["outcome"]] = counts.get(row["outcome"], 0) + 1
    with open(RESULTS / "input_probe.csv", "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=["name", "outcome", "exit", "seconds", "cpu_s", "peak_mib", "stderr"])
        writer.writeheader()
        writer.writerows(rows)
    report["counts"] = counts
    report["rechecked"] = {name: row["outcome"] for name, row in fresh.items()}
    report["problems"] = [row for row in fresh.values() if row["outcome"] not in ("refused", "accepted")]
    (RESULTS / "input_probe.json").write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    print(json.dumps({"rechecked": report["rechecked"], "counts": counts}, indent=1))
    return 0 if not report["problems"] else 1


if __name__ == "__main__":
    sys.exit(main())
