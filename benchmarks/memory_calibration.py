"""pimpleFoam's peak memory against the cost guard's estimate (workflow/scene/derived.py).

    .venv/bin/python benchmarks/memory_calibration.py [--cpd 6 8 12 16 24 32] [--steps 3]

For each cells-per-diameter, runs ``entrain run fixed-sphere-re20`` for a
few fluid steps (serial, prescribed motion) and polls pimpleFoam's VmHWM
(``/proc/PID/status``, its peak resident memory) every 0.1 s while it runs.
Writes ``benchmarks/results/memory_calibration.csv``: cells, the measured
peak, the estimate ``MEMORY_OVERHEAD_BYTES + MEMORY_PER_CELL_BYTES x cells``
and their ratio, and prints the least-squares line through the points; the
constants in workflow/scene/derived.py and docs/scene-schema.md quote this table.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from workflow.scene.derived import MEMORY_OVERHEAD_BYTES, MEMORY_PER_CELL_BYTES, derive  # noqa: E402
from workflow.scene import load_scene  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
SCENE = "fixed-sphere-re20"


def _pimplefoam_pids() -> list[int]:
    found = []
    for status in Path("/proc").glob("[0-9]*/status"):
        try:
            text = status.read_text()
        except OSError:
            continue
        if text.startswith("Name:\tpimpleFoam"):
            found.append(int(status.parent.name))
    return found


def _vmhwm_kib(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def measure(cpd: int, steps: int) -> dict:
    overrides = [f"mesh.cells_per_diameter={cpd}"]
    derived = derive(load_scene(SCENE, overrides))
    overrides.append(f"run.end_time={steps * derived.time_step!r}")
    cells = derive(load_scene(SCENE, overrides)).cells
    with tempfile.TemporaryDirectory() as scratch:
        run = subprocess.Popen(
            [str(ROOT / ".venv" / "bin" / "entrain"), "run", SCENE, "--out", f"{scratch}/run",
             *[arg for o in overrides for arg in ("--set", o)]],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        peak = 0
        while run.poll() is None:
            for pid in _pimplefoam_pids():
                peak = max(peak, _vmhwm_kib(pid) or 0)
            time.sleep(0.1)
    if run.returncode != 0 or peak == 0:
        raise RuntimeError(f"cpd {cpd}: entrain run exited {run.returncode}, peak {peak} kB")
    estimate = MEMORY_OVERHEAD_BYTES + MEMORY_PER_CELL_BYTES * cells
    return {"cells_per_diameter": cpd, "cells": cells, "vmhwm_kib": peak,
            "estimate_kib": round(estimate / 1024), "estimate_over_measured": round(estimate / (peak * 1024), 4)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cpd", type=int, nargs="+", default=[6, 8, 12, 16, 24, 32])
    parser.add_argument("--steps", type=int, default=3)
    options = parser.parse_args(argv)
    rows = []
    for cpd in options.cpd:
        rows.append(measure(cpd, options.steps))
        print(rows[-1], flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / "memory_calibration.csv", "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    cells = np.array([r["cells"] for r in rows], dtype=float)
    measured = np.array([r["vmhwm_kib"] for r in rows], dtype=float) * 1024
    slope, intercept = np.polyfit(cells, measured, 1)
    print(f"least squares: {intercept / 1e6:.1f} MB + {slope:.0f} B per cell; estimate/measured "
          f"{min(r['estimate_over_measured'] for r in rows):.3f} to {max(r['estimate_over_measured'] for r in rows):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
