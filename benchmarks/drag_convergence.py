"""Drag of a fixed sphere against Clift-Grace-Weber, at several resolutions.

    .venv/bin/python benchmarks/drag_convergence.py [--jobs 2] [--cpd 8 12 16]

Runs ``fixed-sphere-re20`` and ``fixed-sphere-re100`` at each cells-per-diameter
through the real CLI (``entrain run``), then the confinement check (the same
scenes at 8 cells per diameter in a domain twice as wide and 1.5 times as
long). Writes

    benchmarks/results/drag_convergence.csv   one row per run
    benchmarks/results/confinement.csv        drag in the scene's domain vs a larger one
    docs/figures/drag_error_vs_cost.png       |Cd error| against CPU time, log-log
    docs/figures/drag_convergence.png         Cd against cells per diameter

Runs already completed (summary.json with status completed and the same
settings) are not repeated, so an interrupted benchmark resumes.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import yaml

from _runs import ROOT, RUNS, run_cli

RESULTS = ROOT / "benchmarks" / "results"
FIGURES = ROOT / "docs" / "figures"

# Simulated time per scene: 10 D/U at Re 20, 20 D/U at Re 100 (the drag is
# steady to well under 1 % by then; the metric averages the last 10 %).
END_TIME = {"fixed-sphere-re20": 1.0, "fixed-sphere-re100": 2.0}


def _scene_domain(scene: str) -> tuple[list[float], list[float]]:
    text = (ROOT / "workflow" / "scenes" / f"{scene}.yaml").read_text()
    domain = yaml.safe_load(text)["domain"]
    return domain["min"], domain["max"]


def run_one(scene: str, cpd: int, label: str, extra: list[str]) -> dict:
    """Run one case through the CLI; return its row (resumes completed runs)."""
    settings = [f"mesh.cells_per_diameter={cpd}", f"run.end_time={END_TIME[scene]}", *extra]
    summary, usage = run_cli(scene, label, settings)
    results = summary.get("results", {})
    return {
        "scene": scene,
        "label": label,
        "cells_per_diameter": cpd,
        "cells": summary.get("cells"),
        "steps": summary.get("steps"),
        "status": summary.get("status"),
        "cd": results.get("value"),
        "cd_reference": results.get("reference"),
        "relative_error": results.get("relative_error"),
        "wall_s": round(usage["wall_s"], 1),
        "cpu_s": round(usage["cpu_s"], 1),
    }


def _write_csv(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _plots(rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    FIGURES.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for scene, marker in (("fixed-sphere-re20", "o"), ("fixed-sphere-re100", "s")):
        pts = [r for r in rows if r["scene"] == scene and r["status"] == "completed"]
        if not pts:
            continue
        x = [r["cpu_s"] for r in pts]
        y = [abs(r["relative_error"]) * 100 for r in pts]
        ax.loglog(x, y, marker=marker, label=scene)
        for r, xi, yi in zip(pts, x, y):
            ax.annotate(f"{r['cells_per_diameter']} c/D", (xi, yi), textcoords="offset points", xytext=(5, 4))
    ax.axhline(5, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("CPU time of the run, s (serial pimpleFoam)")
    ax.set_ylabel("|Cd - Cd_CGW| / Cd_CGW, %")
    ax.set_title("Fixed sphere: drag error against cost")
    ax.legend()
    fig.tight_layout()
    fig.savefig(FIGURES / "drag_error_vs_cost.png", dpi=120)

    fig, ax = plt.subplots(figsize=(6, 4.2))
    for scene, marker in (("fixed-sphere-re20", "o"), ("fixed-sphere-re100", "s")):
        pts = [r for r in rows if r["scene"] == scene and r["status"] == "completed"]
        if not pts:
            continue
        ax.plot([r["cells_per_diameter"] for r in pts], [r["cd"] / r["cd_reference"] for r in pts],
                marker=marker, label=scene)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.axhspan(0.95, 1.05, color="grey", alpha=0.15, label="±5 %")
    ax.set_xlabel("cells per diameter")
    ax.set_ylabel("Cd / Cd_CGW")
    ax.legend()
    fig.tight_layout()
    fig.savefig(FIGURES / "drag_convergence.png", dpi=120)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cpd", type=int, nargs="+", default=[8, 12, 16])
    parser.add_argument("--jobs", type=int, default=2, help="runs at once (one core each)")
    parser.add_argument("--no-confinement", action="store_true")
    args = parser.parse_args()
    RUNS.mkdir(parents=True, exist_ok=True)

    jobs = [
        (scene, cpd, f"{scene}-cpd{cpd}", [])
        for cpd in sorted(args.cpd, reverse=True)
        for scene in END_TIME
    ]
    if not args.no_confinement:
        for scene in END_TIME:
            lo, hi = _scene_domain(scene)
            wide_lo = [1.5 * lo[0], 2 * lo[1], 2 * lo[2]]
            wide_hi = [1.5 * hi[0], 2 * hi[1], 2 * hi[2]]
            jobs.append((scene, 8, f"{scene}-cpd8-wide", [
                f"domain.min={wide_lo}", f"domain.max={wide_hi}",
            ]))
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(lambda j: run_one(*j), jobs))

    drag = sorted((r for r in rows if not r["label"].endswith("-wide")),
                  key=lambda r: (r["scene"], r["cells_per_diameter"]))
    _write_csv(RESULTS / "drag_convergence.csv", drag)
    wide = [r for r in rows if r["label"].endswith("-wide")]
    if wide:
        conf = []
        for w in wide:
            base = next(r for r in drag if r["scene"] == w["scene"] and r["cells_per_diameter"] == 8)
            conf.append({
                "scene": w["scene"],
                "cells_per_diameter": 8,
                "cd_scene_domain": base["cd"],
                "cd_larger_domain": w["cd"],
                "confinement_effect": (base["cd"] - w["cd"]) / w["cd"] if base["cd"] and w["cd"] else None,
            })
        _write_csv(RESULTS / "confinement.csv", conf)
    _plots(drag)
    print(json.dumps(drag, indent=1))
    return 0 if all(r["status"] == "completed" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
