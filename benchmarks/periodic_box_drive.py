"""A fixed sphere in a triply periodic box under a constant body force: does the drive reach it once?

Issue 12's validation item. At steady state the fluid's momentum balance over
the box says: the body force on every cell, rho g V_box (the fluid's and the
part inside the sphere, which the forcing holds at rest), is carried by the
sphere alone (no walls), so the IBM force on the sphere must equal
rho g V_box. If the IBM force missed the fluid inside the sphere it would be
rho g (V_box - V_s), 1.94 % less in this box; counted twice, 1.94 % more.

The drive is ``flow.drive: {kind: pressure_gradient, gradient: g}`` (OpenFOAM's
vectorSemiImplicitSource on every cell, beside entrainIBM). The rows of
``benchmarks/results/periodic_box_drive.csv`` before the key was on main were
run with the same dictionary appended to ``constant/fvOptions`` by hand.

    .venv/bin/python benchmarks/periodic_box_drive.py [--np 2]     # ~15 s a run
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

import h5py
import numpy as np

from workflow.coupler import run_scene
from workflow.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "periodic_box_drive.csv"

SCENE = Path(__file__).resolve().parents[1] / "tests" / "data" / "scenes" / "periodic-box-drive.yaml"


def run(drive: float, n_procs: int, run_dir: Path, overrides: list[str]) -> dict:
    scene = load_scene(str(SCENE), [f"flow.drive.gradient={drive!r}", *overrides])
    derived = scene.derived
    summary = run_scene(scene, run_dir, n_procs=n_procs, progress=False, derived=derived)
    if summary["status"] != "completed":
        raise SystemExit(f"{summary['status']}: {summary['reason']}")
    with h5py.File(run_dir / "particles.h5") as h5:
        time, force = h5["time"][:], h5["particles/hydro_force"][:, 0, :]
    rho = scene.fluid.density
    box = float(np.prod(np.subtract(scene.domain.max, scene.domain.min)))
    radius = float(derived.particles.radius[0])
    sphere = 4.0 / 3.0 * np.pi * radius**3
    expected = rho * drive * box
    tail = force[int(0.9 * len(force)):, 0]
    return {
        "n_procs": n_procs, "cells": summary["cells"], "steps": summary["steps"],
        "nu_m2_s": scene.fluid.kinematic_viscosity, "drive_m_s2": drive,
        "rho_g_V_box_N": expected, "rho_g_V_sphere_over_box": sphere / box,
        "force_first_step_N": force[0, 0], "force_last_N": force[-1, 0],
        "ratio_last": force[-1, 0] / expected,
        "ratio_peak": force[:, 0].max() / expected,
        "drift_last_10pc": (tail.max() - tail.min()) / expected,
        "lateral_over_x": float(np.abs(force[-1, 1:]).max() / force[-1, 0]),
        "end_time_s": float(time[-1]), "cpu_s": summary["cpu_s"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--np", type=int, default=1)
    parser.add_argument("--drive", type=float, default=1.0, help="g along x, m/s2")
    parser.add_argument("--set", action="append", default=[], help="scene overrides K=V")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as work:
        row = run(args.drive, args.np, Path(work) / "run", args.set)
    row["overrides"] = " ".join(args.set)
    for key, value in row.items():
        print(f"{key:26} {value}")
    new = not RESULTS.exists()
    with RESULTS.open("a", newline="") as out:
        writer = csv.DictWriter(out, fieldnames=list(row))
        if new:
            writer.writeheader()
        writer.writerow(row)


if __name__ == "__main__":
    main()
