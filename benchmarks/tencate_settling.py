"""ten Cate et al. (2002) settling sphere, E1 and E4, coupled pimpleFoam + YADE.

    .venv/bin/python benchmarks/tencate_settling.py [--cases e1 e4] [--cpd 6 8 12] [--jobs 2]

Runs ``tencate-e1`` / ``tencate-e4`` through ``entrain run`` at each cells per
diameter (serial pimpleFoam, ``--jobs`` runs at a time), then writes

    benchmarks/results/tencate_settling.csv   peak speed, its error, u(t) L2 error, wall and CPU s
    docs/figures/tencate_velocity.png         u_z(t) of every run beside the measured curves

Completed runs with the same settings are not repeated (an interrupted
benchmark resumes).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from concurrent.futures import ThreadPoolExecutor

import h5py

from _runs import ROOT, RUNS, run_cli

RESULTS = ROOT / "benchmarks" / "results"
FIGURES = ROOT / "docs" / "figures"
sys.path.insert(0, str(ROOT))


def run_one(case: str, cpd: int) -> dict:
    scene = f"tencate-{case}"
    out = RUNS / f"{scene}-cpd{cpd}"
    summary, usage = run_cli(scene, out.name, [f"mesh.cells_per_diameter={cpd}"])
    results = summary.get("results", {})
    return {
        "scene": scene,
        "cells_per_diameter": cpd,
        "cells": summary.get("cells"),
        "steps": summary.get("steps"),
        "status": summary.get("status"),
        "peak_speed": results.get("value"),
        "peak_speed_reference": results.get("reference"),
        "peak_relative_error": results.get("relative_error"),
        "curve_l2_error": (results.get("curve") or {}).get("l2_relative_error"),
        "wall_s": round(usage["wall_s"], 1),
        "cpu_s": round(usage["cpu_s"], 1),
        "run_dir": str(out.relative_to(ROOT)),
    }


def _plot(rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from workflow.reference_data import load_curve

    curves = {
        "tencate-e1": "tenCate2002_velocity_Re1.5_digitized.csv",
        "tencate-e4": "tenCate2002_velocity_Re32.2_digitized.csv",
    }
    scenes = sorted({r["scene"] for r in rows})
    fig, axes = plt.subplots(1, len(scenes), figsize=(5.5 * len(scenes), 4), squeeze=False)
    for ax, scene in zip(axes[0], scenes):
        t, u = load_curve(curves[scene])
        ax.plot(t, -u, "ko", ms=3, label="ten Cate et al. (2002)")
        for r in rows:
            if r["scene"] != scene or r["status"] != "completed":
                continue
            with h5py.File(ROOT / r["run_dir"] / "particles.h5", "r") as f:
                ax.plot(f["time"][:], -f["particles/velocity"][:, 0, 2], label=f"{r['cells_per_diameter']} cells/D")
        ax.set_title(scene)
        ax.set_xlabel("t, s")
        ax.set_ylabel("settling speed -u_z, m/s")
        ax.legend()
    fig.tight_layout()
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURES / "tencate_velocity.png", dpi=120)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=["e1", "e4"])
    parser.add_argument("--cpd", type=int, nargs="+", default=[6, 8, 12])
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    RUNS.mkdir(parents=True, exist_ok=True)
    jobs = [(case, cpd) for cpd in sorted(args.cpd, reverse=True) for case in args.cases]
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(lambda j: run_one(*j), jobs))
    rows.sort(key=lambda r: (r["scene"], r["cells_per_diameter"]))
    RESULTS.mkdir(parents=True, exist_ok=True)
    with (RESULTS / "tencate_settling.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    _plot(rows)
    print(json.dumps(rows, indent=1))
    return 0 if all(r["status"] == "completed" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
