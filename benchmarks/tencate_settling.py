"""ten Cate et al. (2002) settling sphere, E1 and E4, coupled pimpleFoam + YADE.

    .venv/bin/python benchmarks/tencate_settling.py [--cases e1 e4] [--cpd 6 8 12 16] [--jobs 2]

Sweeps ``tencate-e1`` / ``tencate-e4`` over cells per diameter through
``entrain sweep`` (serial pimpleFoam, ``--jobs`` sweeps at a time; see
benchmarks/_sweeps.py), then writes

    benchmarks/results/tencate_settling.csv   peak speed, its error, u(t) L2 error, wall and CPU s
    docs/figures/tencate_velocity.png         u_z(t) of every run beside the measured curves

The sweeps resume: completed runs are not repeated.
"""

from __future__ import annotations

import argparse
import json
import sys

import h5py

from _sweeps import FIGURES, RESULTS, ROOT, base_columns, read_rows, run_dir, sweeps, write_csv

sys.path.insert(0, str(ROOT))


def _row(case: str, row: dict) -> dict:
    scene = f"tencate-{case}"
    return {
        "scene": scene,
        **base_columns(row),
        "peak_speed": row["value"],
        "peak_speed_reference": row["reference"],
        "peak_relative_error": row["relative_error"],
        "curve_l2_error": row["curve_l2_error"],
        "run_dir": str(run_dir(scene, row).relative_to(ROOT)),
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
    parser.add_argument("--cpd", type=int, nargs="+", default=[6, 8, 12, 16])
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    jobs = [
        (f"tencate-{case}", f"tencate-{case}", {"mesh.cells_per_diameter": sorted(args.cpd, reverse=True)})
        for case in args.cases
    ]
    results = sweeps(jobs, args.jobs)
    rows = [_row(case, r) for case in args.cases for r in results[f"tencate-{case}"]]
    # the cases not run this time keep their rows (and their curves in the figure)
    table = RESULTS / "tencate_settling.csv"
    ran = {f"tencate-{case}" for case in args.cases}
    rows += [r for r in (read_rows(table) if table.exists() else []) if r["scene"] not in ran]
    rows.sort(key=lambda r: (r["scene"], r["cells_per_diameter"]))
    write_csv(table, rows)
    _plot(rows)
    print(json.dumps(rows, indent=1))
    return 0 if all(r["status"] == "completed" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
