"""IBM time per step against the number of markers, on 1 and 2 ranks (issue 11, the library).

    .venv/bin/python benchmarks/ibm_markers.py [--steps N]

Fixed spheres (D = 10 mm, 6 cells per diameter, 85 markers each) on one small
mesh, the same for every count: N = 1, 8 and 64 spheres of a 4 x 4 x 4 array
1.4 D apart, in a stream at Re 100; each count on 1 rank and on 2 (split
along x). The library's own timers (core/PhaseTimes.H, ``entrainIBM-times.json``:
markers, forcing, forces; the exchange with the coupler apart) give the IBM
time per step, the max over ranks. Short: a few minutes in all.

    benchmarks/results/ibm_markers.csv   one row per run
    benchmarks/results/ibm_markers.md    the table the report quotes

Runs go to benchmarks/runs/ibm_markers/ (not committed). The full benchmark,
N up to 4096 at 8 cells per diameter with the whole step's split, is
benchmarks/many_particles.py.
"""

from __future__ import annotations

import argparse
import csv
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from adapters.openfoam import OpenFOAMFluid  # noqa: E402
from workflow.coupler import run_scene  # noqa: E402
from workflow.scene import load_scene  # noqa: E402
from workflow.timesplit import library_times  # noqa: E402

RUNS = ROOT / "benchmarks" / "runs" / "ibm_markers"
TABLE = ROOT / "benchmarks" / "results" / "ibm_markers.csv"
REPORT = ROOT / "benchmarks" / "results" / "ibm_markers.md"
SCENE = ROOT / "tests" / "data" / "scenes" / "fixed-spheres.yaml"
SPACING = 0.014

MESH = [
    "domain.min=[-0.03, -0.03, -0.03]", "domain.max=[0.09, 0.072, 0.072]",
    "mesh.refined_box.min=[-0.012, -0.012, -0.012]", "mesh.refined_box.max=[0.054, 0.054, 0.054]",
]


def spheres(count: int) -> str:
    """The override of a side^3 lattice of spheres SPACING apart from the origin."""
    side = round(count ** (1 / 3))
    assert side**3 == count
    low, high = -SPACING / 2, -SPACING / 2 + SPACING * side
    box = f"{{min: [{low}, {low}, {low}], max: [{high}, {high}, {high}]}}"
    return f"particles.spheres=[{{lattice: {{box: {box}, spacing: {SPACING}}}}}]"


def one_run(count: int, n_procs: int, steps: int) -> dict:
    scene = load_scene(str(SCENE), overrides=[*MESH, spheres(count), f"run.end_time={0.005 * steps}"])
    derived = scene.derived
    assert len(derived.particles.radius) == count
    run_dir = RUNS / f"n{count}-np{n_procs}"
    shutil.rmtree(run_dir, ignore_errors=True)
    summary = run_scene(
        scene, run_dir, n_procs=n_procs, fluid=OpenFOAMFluid(scene, derived, n_procs), progress=False,
        derived=derived,
    )
    if summary["status"] != "completed":
        raise SystemExit(f"n{count}-np{n_procs}: {summary['status']}: {summary.get('reason')}")
    times = library_times(run_dir / "case")  # the one reader of entrainIBM-times.json
    if times is None:
        raise SystemExit(f"n{count}-np{n_procs}: {run_dir}/case/entrainIBM-times.json is missing or not the library's")
    log = (run_dir / "logs" / "pimpleFoam.log").read_text()
    line = next(l for l in log.splitlines() if "markers, at most" in l)
    markers = int(line.split(" particles, ")[1].split(" markers")[0])
    local = int(line.split("at most ")[1].split(" on one rank")[0])
    ibm = times["markers_s"] + times["forcing_s"] + times["forces_s"]
    return {
        "spheres": count, "ranks": n_procs, "markers": markers, "markers_per_rank_max": local,
        "cells": int(derived.cells), "steps": times["steps"],
        "ibm_ms_per_step": 1e3 * ibm / times["steps"],
        "markers_ms": 1e3 * times["markers_s"], "forcing_ms_per_step": 1e3 * times["forcing_s"] / times["steps"],
        "forces_ms_per_step": 1e3 * times["forces_s"] / times["steps"],
        # null from a library that did not time its reductions (not 0: unknown is not none)
        "reduce_ms_per_step": None if times["reduce_s"] is None else 1e3 * times["reduce_s"] / times["steps"],
        "fluid_ms_per_step": 1e3 * summary["time_split"]["fluid_s"] / times["steps"],
    }


def write(rows: list[dict]) -> None:
    TABLE.parent.mkdir(parents=True, exist_ok=True)
    with TABLE.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    lines = [
        "# IBM time per step against markers (benchmarks/ibm_markers.py)",
        "",
        f"Fixed spheres of 85 markers on one mesh of {rows[0]['cells']} cells (6 cells per diameter), "
        f"{rows[0]['steps']} steps each; the library's timers (max over ranks), the exchange with the "
        "coupler apart. `markers` is the one-off build of markers and stencils (fixed spheres: once). "
        "`reduce` is the part of the IBM time spent in the sums with the other rank, the wait for it "
        "(the fluid's load imbalance) included; `fluid` the coupler's fluid time per step (pimpleFoam "
        "and the library). Two cores, shared with other work: the 2-rank rows are noisy.",
        "",
        "| spheres | ranks | markers | most markers on a rank | IBM ms/step | forcing ms/step | forces ms/step "
        "| reduce ms/step | markers build ms | fluid ms/step |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['spheres']} | {r['ranks']} | {r['markers']} | {r['markers_per_rank_max']} | "
            f"{r['ibm_ms_per_step']:.3f} | {r['forcing_ms_per_step']:.3f} | {r['forces_ms_per_step']:.3f} | "
            f"{r['reduce_ms_per_step']:.3f} | {r['markers_ms']:.2f} | {r['fluid_ms_per_step']:.0f} |"
        )
    REPORT.write_text("\n".join(lines) + "\n", encoding="utf-8")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5)
    args = parser.parse_args()
    rows = []
    for count in (1, 8, 64):
        for n_procs in (1, 2):
            rows.append(one_run(count, n_procs, args.steps))
            print(rows[-1], flush=True)
    write(rows)
    print(REPORT.read_text())


if __name__ == "__main__":
    main()
