"""Drag of a fixed sphere against Clift-Grace-Weber, at several resolutions.

    .venv/bin/python benchmarks/drag_convergence.py [--jobs 2] [--cpd 8 12 16]

Sweeps ``fixed-sphere-re20`` and ``fixed-sphere-re100`` over cells per
diameter through the real CLI (``entrain sweep``, see benchmarks/_sweeps.py),
then the confinement check (the same scenes at 8 cells per diameter in a
domain twice as wide and 1.5 times as long). Writes

    benchmarks/results/drag_convergence.csv   one row per run
    benchmarks/results/confinement.csv        drag in the scene's domain vs a larger one
    benchmarks/results/sweeps/*.csv           the sweeps' own tables
    docs/figures/drag_error_vs_cost.png       |Cd error| against CPU time, log-log
    docs/figures/drag_convergence.png         Cd against cells per diameter

The sweeps resume: completed runs are not repeated.
"""

from __future__ import annotations

import argparse
import json
import sys

import yaml

from _sweeps import FIGURES, RESULTS, ROOT, base_columns, sweeps, write_csv

# Simulated time per scene: 10 D/U at Re 20, 20 D/U at Re 100 (the drag is
# steady to well under 1 % by then; the metric averages the last 10 %).
END_TIME = {"fixed-sphere-re20": 1.0, "fixed-sphere-re100": 2.0}


def _scene_domain(scene: str) -> tuple[list[float], list[float]]:
    text = (ROOT / "workflow" / "scenes" / f"{scene}.yaml").read_text()
    domain = yaml.safe_load(text)["domain"]
    return domain["min"], domain["max"]


def _row(scene: str, row: dict) -> dict:
    return {
        "scene": scene,
        **base_columns(row),
        "cd": row["value"],
        "cd_reference": row["reference"],
        "relative_error": row["relative_error"],
    }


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
    parser.add_argument("--jobs", type=int, default=2, help="sweeps at once (one core each)")
    parser.add_argument("--no-confinement", action="store_true")
    args = parser.parse_args()

    short = {"fixed-sphere-re20": "re20", "fixed-sphere-re100": "re100"}
    jobs = [
        (f"drag-{short[scene]}", scene, {"mesh.cells_per_diameter": sorted(args.cpd)}, [f"run.end_time={end}"])
        for scene, end in END_TIME.items()
    ]
    if not args.no_confinement:
        for scene, end in END_TIME.items():
            lo, hi = _scene_domain(scene)
            wide_lo = [1.5 * lo[0], 2 * lo[1], 2 * lo[2]]
            wide_hi = [1.5 * hi[0], 2 * hi[1], 2 * hi[2]]
            jobs.append((f"confinement-{short[scene]}", scene, {"mesh.cells_per_diameter": [8]},
                         [f"run.end_time={end}", f"domain.min={wide_lo}", f"domain.max={wide_hi}"]))
    results = sweeps(jobs, args.jobs)

    drag = [_row(scene, r) for scene in END_TIME for r in results[f"drag-{short[scene]}"]]
    write_csv(RESULTS / "drag_convergence.csv", drag)
    if not args.no_confinement:
        conf = []
        for scene in END_TIME:
            wide = _row(scene, results[f"confinement-{short[scene]}"][0])
            base = next((r for r in drag if r["scene"] == scene and r["cells_per_diameter"] == 8), None)
            if base is None:
                continue
            conf.append({
                "scene": scene,
                "cells_per_diameter": 8,
                "cd_scene_domain": base["cd"],
                "cd_larger_domain": wide["cd"],
                "confinement_effect": (base["cd"] - wide["cd"]) / wide["cd"] if base["cd"] and wide["cd"] else None,
            })
        write_csv(RESULTS / "confinement.csv", conf)
    _plots(drag)
    print(json.dumps(drag, indent=1))
    rows = [r for rs in results.values() for r in rs]
    return 0 if all(r["status"] == "completed" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
