"""Speed: the solver settings of before issue 10 (pinned here) against today's defaults.

    .venv/bin/python benchmarks/speed.py [--only NAME ...] [--fresh] [--table]

Each case runs twice through ``entrain run``: once with ``OLD`` (every
setting whose default issue 10 changed, set back to its value at commit
f141cf2) and once with the defaults. The two runs of a case run side by side,
one core each, so that they share the machine's state and their CPU ratio
holds when its speed drifts. Then the stock ``channel395`` LES tutorial runs
alone for as many steps as the default ``entrain run`` takes (the yardstick
of µs per cell and step), and the MPI cases run alone (2 ranks need both
cores). Resumable: a case whose rows are in the table is not run again
(``--fresh`` runs everything). ``--table`` only rewrites the Markdown.

    benchmarks/results/speed.csv   one row per run: CPU s, wall s, µs per cell and step, errors
    benchmarks/results/speed.md    the ratios against the issue's targets (docs/accuracy.md quotes it)

Runs go to benchmarks/runs/speed/ (not committed).
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "benchmarks" / "runs" / "speed"
TABLE = ROOT / "benchmarks" / "results" / "speed.csv"
REPORT = ROOT / "benchmarks" / "results" / "speed.md"
ENTRAIN = ROOT / ".venv" / "bin" / "entrain"
CHANNEL395 = Path("/usr/share/doc/openfoam-examples/examples/incompressible/pimpleFoam/LES/channel395")

# The defaults before issue 10 (f141cf2), every key that changed since.
# (solver.n_outer_correctors is now auto; it gives what each of these scenes
# had: 1 for the fixed spheres, which set it, 2 for ten Cate's, which did not.)
OLD = [
    "run.adaptive_time_step=false",  # the fixed spheres now step at a largest cell Courant number 0.9
    "run.cfl=0.5",
    "solver.pressure.tolerance=1e-8",
    "solver.pressure.relative_tolerance=0.01",
    "solver.pressure.final_relative_tolerance=0",
    "solver.velocity.solver=smoothSolver",
    "solver.velocity.smoother=symGaussSeidel",
    "solver.velocity.tolerance=1e-8",
    "solver.velocity.relative_tolerance=0",
    "solver.velocity.final_relative_tolerance=0",
    "solver.velocity.max_iterations=50",
    # the mesh: no key then, one level of refineHexMesh now where every sphere translates (auto)
    "mesh.refinement_levels=0",
]
# solver.n_correctors is still auto, but since issue 10 auto gives 1 where two
# outer correctors meet a viscous number of at most 0.15 (ten Cate's E4 at 8
# cells per diameter); before, 2 there. The other cases' auto is unchanged.
OLD_CORRECTORS = {"tencate-e4-8": ["solver.n_correctors=2"]}

# name: (scene, settings, target CPU ratio new/old, what is compared)
CASES = {
    "tencate-e4-8": ("tencate-e4", [], 1 / 3),
    "fixed-sphere-re20-12": ("fixed-sphere-re20", ["mesh.cells_per_diameter=12"], 1 / 2),
    "fixed-sphere-re100-12": ("fixed-sphere-re100", ["mesh.cells_per_diameter=12"], 1 / 2),
    # The first 0.5 s of 1.3 (100 of 260 steps): the old run alone takes about
    # 2000 CPU s over the whole curve, more than a session can pair with the rest;
    # the cost per step is set by the viscous number (2.46: 3 correctors, the
    # velocity solve at its cap), the same over the whole run.
    "tencate-e1-12": ("tencate-e1", ["mesh.cells_per_diameter=12", "run.end_time=0.5"], 1 / 3),
}

# 1 against 2 ranks, today's defaults, sized down (the speed-up of a step does
# not need the whole run): E4 to 0.25 s (50 steps), Re 100 to 0.5 s.
MPI = {
    "mpi-tencate-e4-12": ("tencate-e4", ["mesh.cells_per_diameter=12", "run.end_time=0.25"]),
    "mpi-fixed-sphere-re100-12": ("fixed-sphere-re100", ["mesh.cells_per_diameter=12", "run.end_time=0.5"]),
}

COLUMNS = ["case", "settings", "n_procs", "status", "cells", "steps", "cpu_s", "wall_s",
           "us_per_cell_step", "quantity", "value", "relative_error", "curve_l2_error", "reason"]


def _entrain_run(label: str, scene: str, settings: list[str], n_procs: int = 1) -> dict:
    out = RUNS / label
    argv = [str(ENTRAIN), "run", scene, "--out", str(out), "--np", str(n_procs)]
    if out.exists():
        argv.append("--overwrite")
    for setting in settings:
        argv += ["--set", setting]
    out.parent.mkdir(parents=True, exist_ok=True)
    print("run", label, flush=True)
    with (RUNS / f"{label}.log").open("w") as log:
        subprocess.call(argv, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
    summary = json.loads((out / "summary.json").read_text())
    results = summary.get("results") or {}
    curve = results.get("curve") or {}
    steps, cells, cpu = summary["steps"], summary["cells"], summary.get("cpu_s") or 0.0
    return {
        "case": label.rsplit("/", 1)[0], "settings": label.rsplit("/", 1)[1], "n_procs": n_procs,
        "status": summary["status"], "cells": cells, "steps": steps,
        "cpu_s": round(cpu, 1), "wall_s": round(summary["wall_s"]["total"], 1),
        "us_per_cell_step": round(1e6 * cpu / (cells * steps), 2) if steps else None,
        "quantity": results.get("quantity"), "value": results.get("value"),
        "relative_error": results.get("relative_error"),
        "curve_l2_error": curve.get("l2_relative_error"), "reason": summary.get("reason"),
    }


def _pair(name: str) -> list[dict]:
    scene, settings, _ = CASES[name]
    old = settings + OLD + OLD_CORRECTORS.get(name, [])
    jobs = [(f"{name}/old", scene, old), (f"{name}/new", scene, settings)]
    with ThreadPoolExecutor(max_workers=2) as pool:
        return list(pool.map(lambda job: _entrain_run(*job), jobs))


def _forces(label: str) -> np.ndarray:
    with h5py.File(RUNS / label / "particles.h5") as f:
        return f["particles/hydro_force"][:]


# Every solve to round-off: then only the order of the parallel sums differs
# between 1 and 2 ranks (GAMG agglomerates each rank's cells apart, so with
# relative tolerances the two stop at different iterates).
TIGHT = ["solver.pressure.tolerance=1e-13", "solver.pressure.relative_tolerance=0",
         "solver.pressure.final_relative_tolerance=0", "solver.velocity.tolerance=1e-13",
         "solver.velocity.relative_tolerance=0", "solver.velocity.final_relative_tolerance=0",
         "solver.velocity.max_iterations=1000"]


def _mpi(name: str) -> list[dict]:
    scene, settings = MPI[name]
    rows = []
    for variant, extra in (("", []), ("-tight", TIGHT)):
        pair = [_entrain_run(f"{name}/np{n}{variant}", scene, settings + extra, n_procs=n) for n in (1, 2)]
        a, b = _forces(f"{name}/np1{variant}"), _forces(f"{name}/np2{variant}")
        difference = float(np.abs(a - b).max() / np.abs(a).max())
        for row in pair:
            row["reason"] = row["reason"] or f"max |F(np1) - F(np2)| / max |F| = {difference:.2e}"
        rows += pair
    return rows


def _channel395(steps: int) -> dict:
    """The stock tutorial, serial, for ``steps`` steps of its 0.2 s (OpenFOAM's CPU clock)."""
    case = RUNS / "channel395" / "case"
    shutil.rmtree(case, ignore_errors=True)
    shutil.copytree(CHANNEL395, case)
    for packed in case.rglob("*.gz"):  # Debian ships the initial fields compressed
        packed.with_suffix("").write_bytes(gzip.decompress(packed.read_bytes()))
        packed.unlink()
    control = case / "system" / "controlDict"
    text = control.read_text()
    text = re.sub(r"^endTime\s+\S+;", f"endTime {steps * 0.2:g};", text, flags=re.M)
    text = re.sub(r"^writeInterval\s+\S+;", f"writeInterval {steps * 10};", text, flags=re.M)
    control.write_text(text)
    env = dict(os.environ, WM_PROJECT_DIR="/usr/share/openfoam")
    for program in ("blockMesh", "pimpleFoam"):
        with (case.parent / f"{program}.log").open("w") as log:
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            started = time.perf_counter()
            code = subprocess.call([program], cwd=case, env=env, stdout=log, stderr=subprocess.STDOUT)
            wall = time.perf_counter() - started
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if code != 0:
            raise RuntimeError(f"channel395: {program} exited {code}; see {case.parent / program}.log")
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    log = (case.parent / "pimpleFoam.log").read_text()
    cells = int(re.search(r"nCells:\s*(\d+)", (case.parent / "blockMesh.log").read_text()).group(1))
    done = len(re.findall(r"^Time = ", log, flags=re.M))
    return {"case": "channel395", "settings": "stock", "n_procs": 1, "status": "completed",
            "cells": cells, "steps": done, "cpu_s": round(cpu, 1), "wall_s": round(wall, 1),
            "us_per_cell_step": round(1e6 * cpu / (cells * done), 2)}


def _read() -> list[dict]:
    if not TABLE.is_file():
        return []
    with TABLE.open() as f:
        return list(csv.DictReader(f))


def _write(rows: list[dict]) -> None:
    TABLE.parent.mkdir(parents=True, exist_ok=True)
    with TABLE.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows({k: row.get(k) for k in COLUMNS} for row in rows)


def _float(value: object) -> float | None:
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def _report(rows: list[dict]) -> str:
    by = {(r["case"], r["settings"]): r for r in rows}
    lines = [
        "# Speed: before issue 10 (old) against today's defaults (new)",
        "",
        "`.venv/bin/python benchmarks/speed.py` (table: `benchmarks/results/speed.csv`). CPU is that of",
        "the whole run (coupler, pimpleFoam, YADE); the old and new runs of a case ran side by side.",
        "",
        "| case | old CPU s | new CPU s | ratio | target | old µs/cell/step | new | error old → new |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, (_, _, target) in CASES.items():
        old, new = by.get((name, "old")), by.get((name, "new"))
        if not (old and new):
            continue
        ratio = _float(new["cpu_s"]) / _float(old["cpu_s"])
        errors = []
        for key, label in (("relative_error", "value"), ("curve_l2_error", "u(t) L2")):
            a, b = _float(old.get(key)), _float(new.get(key))
            if a is not None and b is not None:
                errors.append(f"{label} {100 * a:+.2f} → {100 * b:+.2f} % ({100 * (b - a):+.2f} pts)")
        status = "" if old["status"] == new["status"] == "completed" else f" ({old['status']} / {new['status']})"
        lines.append(
            f"| {name} | {old['cpu_s']} | {new['cpu_s']} | {ratio:.2f} | ≤ {target:.2f} "
            f"{'met' if ratio <= target else 'NOT met'} | {old['us_per_cell_step']} | "
            f"{new['us_per_cell_step']} | {'; '.join(errors)}{status} |"
        )
    if ("tencate-e1-12", "new") in by:
        lines += ["", "tencate-e1-12 runs the first 0.5 s of 1.3 (see CASES): its errors are those of a sphere "
                      "still accelerating, comparable only between old and new."]
    yardstick = by.get(("channel395", "stock"))
    if yardstick:
        lines += ["", f"Yardstick: the stock `channel395` LES tutorial, {yardstick['cells']} cells, "
                      f"{yardstick['steps']} steps: {yardstick['cpu_s']} CPU s, "
                      f"{yardstick['us_per_cell_step']} µs per cell and step."]
    mpi = [(name, variant) for name in MPI for variant in ("", "-tight")
           if (name, f"np1{variant}") in by and (name, f"np2{variant}") in by]
    if mpi:
        lines += ["", "| MPI case | solves | wall s, 1 rank | wall s, 2 ranks | speed-up | forces, 1 against 2 ranks |",
                  "|---|---|---|---|---|---|"]
        for name, variant in mpi:
            one, two = by[(name, f"np1{variant}")], by[(name, f"np2{variant}")]
            solves = "to round-off (1e-13, relTol 0)" if variant else "today's defaults"
            lines.append(f"| {name} | {solves} | {one['wall_s']} | {two['wall_s']} | "
                         f"{_float(one['wall_s']) / _float(two['wall_s']):.2f} | {two['reason']} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    names = [*CASES, "channel395", *MPI]
    parser.add_argument("--only", nargs="+", choices=names, help="run only these cases")
    parser.add_argument("--fresh", action="store_true", help="run cases already in the table again")
    parser.add_argument("--table", action="store_true", help="run nothing; rewrite speed.md")
    args = parser.parse_args()
    rows = _read()
    if not args.table:
        for name in args.only or names:
            if not args.fresh and any(r["case"] == name for r in rows):
                print("done already:", name, flush=True)
                continue
            if name in CASES:
                new_rows = _pair(name)
            elif name in MPI:
                new_rows = _mpi(name)
            else:
                default = next((r for r in rows if r["case"] == "tencate-e4-8" and r["settings"] == "new"), None)
                new_rows = [_channel395(int(default["steps"]) if default else 260)]
            rows = [r for r in rows if r["case"] != name] + new_rows
            _write(rows)
    REPORT.write_text(_report(rows))
    print(REPORT.read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
