"""The CPU estimate of ``entrain check`` / ``entrain run`` against the runs on disk.

    .venv/bin/python benchmarks/cost_model.py [RUNS_DIR ...]

``workflow.scene.derived`` estimates pimpleFoam's CPU time as

    steps x outer correctors x (cells x (PISO correctors + 1) x COST_PER_CELL_STEP_S
                                + markers x COST_PER_MARKER_STEP_S)

(one unit of cell work for the momentum equation of an outer corrector and one
for each of its pressure correctors). This script reads every completed serial
run under the given directories (default: ``benchmarks/runs/sweeps``, where the
accuracy, solver-settings and resolution benchmarks leave theirs), takes the
correctors each run really had from its ``case/system/fvSolution`` and its
measured CPU seconds from ``summary.json``, and writes

    benchmarks/results/cost_model.csv   one row per run: the cell unit it implies, estimate / measured
    benchmarks/results/cost_model.md    the percentiles, and the constant that errs high for 90 % of them

The runs themselves are not committed; the table is. The constant in
``derived.py`` is the 90th percentile of the per-run cell unit, rounded up.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np
from foamlib import FoamFile

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from workflow.run_record import RunRecord  # noqa: E402
from workflow.scene.derived import COST_PER_CELL_STEP_S, COST_PER_MARKER_STEP_S, derive  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"


def _rows(roots: list[Path]) -> list[dict]:
    rows = []
    for summary in sorted(p for root in roots for p in root.glob("*/runs/*/summary.json")):
        run_dir = summary.parent
        try:
            run = RunRecord(run_dir)
            s = run.summary
            if s.get("status") != "completed" or not s.get("cpu_s") or s.get("n_procs", 1) != 1 or not s.get("steps"):
                continue
            pimple = FoamFile(run_dir / "case" / "system" / "fvSolution")["PIMPLE"]
            outer, piso = int(pimple["nOuterCorrectors"]), int(pimple["nCorrectors"])
            markers = derive(run.scene).markers
        except Exception as error:  # a run of an older layout: left out, said
            print(f"left out {run_dir}: {error}", file=sys.stderr)
            continue
        steps, cells, cpu = int(s["steps"]), int(s["cells"]), float(s["cpu_s"])
        marker_s = steps * outer * markers * COST_PER_MARKER_STEP_S
        unit = max(cpu - marker_s, 0.0) / (steps * outer * cells * (piso + 1))
        estimate = steps * outer * (cells * (piso + 1) * COST_PER_CELL_STEP_S + markers * COST_PER_MARKER_STEP_S)
        rows.append({
            "sweep": run_dir.parent.parent.name, "run": run_dir.name, "cells": cells, "steps": steps,
            "outer": outer, "piso": piso, "markers": markers, "cpu_s": round(cpu, 2),
            "cell_unit_us": round(1e6 * unit, 3), "estimate_over_measured": round(estimate / cpu, 3),
        })
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("roots", nargs="*", type=Path, default=[ROOT / "benchmarks" / "runs" / "sweeps"])
    args = parser.parse_args()
    rows = _rows(args.roots)
    if not rows:
        print("no completed serial runs under " + ", ".join(map(str, args.roots)), file=sys.stderr)
        return 1
    with (RESULTS / "cost_model.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    unit = np.array([r["cell_unit_us"] for r in rows])
    ratio = np.array([r["estimate_over_measured"] for r in rows])
    p = {q: float(np.percentile(unit, q)) for q in (10, 50, 90, 100)}
    r = {q: float(np.percentile(ratio, q)) for q in (0, 10, 50, 90)}
    text = (
        "# The CPU estimate against the runs on disk (benchmarks/cost_model.py)\n\n"
        f"{len(rows)} completed serial runs (`benchmarks/results/cost_model.csv`). The cell unit each implies, "
        "CPU s / (steps x outer correctors x cells x (PISO correctors + 1)), after the markers' share: "
        f"10th percentile {p[10]:.2f} µs, median {p[50]:.2f}, 90th {p[90]:.2f}, largest {p[100]:.2f}.\n\n"
        f"With `COST_PER_CELL_STEP_S` = {COST_PER_CELL_STEP_S:.3g} s the estimate over the measured CPU is "
        f"{r[0]:.2f} at the least, {r[10]:.2f} at the 10th percentile, {r[50]:.2f} at the median and "
        f"{r[90]:.2f} at the 90th.\n"
    )
    (RESULTS / "cost_model.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
