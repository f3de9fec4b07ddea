"""Drafting, kissing and tumbling of two spheres against Glowinski et al. (2001) (issue 11).

    .venv/bin/python benchmarks/glowinski_dkt.py [--only 6,8] [--fresh] [--analyse-only]

The scene is ``benchmarks/scenes/glowinski-dkt.yaml`` (REFERENCE.md section 5 in SI:
a closed 1 x 1 x 4 cm box, D = 1.667 mm, rho_p / rho_f = 1.5, nu = 1e-6 m2/s, both
spheres released from rest on the axis and moved by YADE, sphere-sphere contact
on), run at each resolution in ``--only`` (cells per diameter, default 6 and 8) to
t = 0.25 s: past the kissing (0.155 s; 0.18 s at 6 and 8 cells per diameter) and into
the tumbling, to the end of the digitised curves, before the spheres reach the
floor (not to 0.3 s: nothing to compare with there). The uniform cells fill a
6 mm column down the axis from the floor (3.6 D; graded towards the side walls):
`entrain check` gives 144 384 cells and 1450 CPU s estimated at 6 cells per
diameter, 314 347 and 3150 s at 8 (measured: the table's CPU s). The step keeps
the Courant number at the trailing sphere's peak speed at 0.43 at every
resolution (``time_step``).

A run is checkpointed every 10 minutes of wall time and, when it stopped before
its end (interrupted, or a machine shared with other work), resumed from its last
checkpoint by ``entrain run --resume``; a completed run is kept (``--fresh``
starts over). A resumed run's CPU and wall seconds in the table are its last
launch's (``summary.json`` counts those per launch).

Measured from ``particles.h5`` (sphere 0 trails, sphere 1 leads):

- the trailing sphere's peak settling speed max(-w_0) and its time, against the
  digitised 18.15 cm/s at 0.1523-0.1558 s;
- the kissing time: the first instant the surface gap |x_0 - x_1| - D falls
  below one cell h of that run (a contact resolved by the mesh), and the
  instant of the smallest gap, against 0.155 s (Glowinski et al. give the
  kissing at the trailing sphere's peak; the digitised curves cross the
  leading sphere's sudden speed-up at 0.158-0.160 s);
- the RMS differences of w_0(t) and w_1(t) from the digitised curves up to the
  kissing (0.15 s): after it the tumbling is chaotic and only compared by eye.

The digitised positions (``workflow/reference_data/glowinski2001_DKT_position_
digitized.csv``) start 0.49 cm apart, not the paper's 0.34 cm (the file's header
says only that the trailing curve was shifted to start at 5 cm), so the figure
shows each sphere's fall z(t) - z(0) against the curve's own drop from its first
point.

Measured (benchmarks/results/glowinski_dkt.md): the peak 17.5 % low and the
kissing 15.5 % late at 8 cells per diameter (22.4 % and 17.4 % at 6); the pair
falls on as a doublet on the axis (no tumbling in 0.25 s: the release and the
mesh are nearly symmetric about it). docs/validation.md says why.

Writes benchmarks/results/glowinski_dkt.{csv,md} and docs/figures/glowinski_dkt.png;
runs go to benchmarks/runs/glowinski_dkt/ (not committed).
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SCENE = ROOT / "benchmarks" / "scenes" / "glowinski-dkt.yaml"
RUNS = ROOT / "benchmarks" / "runs" / "glowinski_dkt"
RESULTS = ROOT / "benchmarks" / "results"
FIGURE = ROOT / "docs" / "figures" / "glowinski_dkt.png"
REFERENCE = ROOT / "workflow" / "reference_data"
ENTRAIN = str(ROOT / ".venv" / "bin" / "entrain")
NICENESS = "10"
DIAMETER = 1.667e-3
PEAK_SPEED = 0.18146   # m/s, the digitised curve's largest |w| of the trailing sphere (0.1523-0.1558 s)
PEAK_TIME = 0.155      # s, Glowinski et al.'s kissing, at that peak (REFERENCE.md section 5)
COMPARE_UNTIL = 0.15   # s, the curves are compared before the kissing
CHECKPOINT_WALL = 600  # s of wall time between checkpoints


def time_step(cpd: int) -> float:
    """The fluid step at ``cpd`` cells per diameter, 0.004 s / cpd: a Courant number of 0.43 at the
    trailing sphere's peak 0.18 m/s (5e-4 s at 8 cells per diameter, the scene's), and 0.25 s a whole
    number of steps (375, 500, 625, 750 at 6, 8, 10, 12)."""
    return 0.004 / cpd


def _summary(run: Path) -> dict:
    try:
        return json.loads((run / "summary.json").read_text())
    except (OSError, ValueError):
        return {}


def run_resolution(cpd: int, fresh: bool) -> Path:
    """The run at ``cpd`` cells per diameter: kept when completed, resumed when it stopped with a
    checkpoint, else started."""
    run = RUNS / f"cpd{cpd}"
    status = _summary(run).get("status")
    if status == "completed" and not fresh:
        print(f"cpd{cpd}: completed before, kept", flush=True)
        return run
    checkpoints = sorted((run / "checkpoints").glob("step-*")) if run.is_dir() else []
    if checkpoints and not fresh:
        command = [ENTRAIN, "run", "--resume", str(run), "--quiet"]
    else:
        command = [ENTRAIN, "run", str(SCENE), "--out", str(run), "--overwrite",
                   "--set", f"mesh.cells_per_diameter={cpd}", "--set", f"run.time_step={time_step(cpd):.6g}",
                   "--set", f"run.checkpoint.every_wall={CHECKPOINT_WALL}"]
    command = ["nice", "-n", NICENESS, *command]
    print(" ".join(command), flush=True)
    RUNS.mkdir(parents=True, exist_ok=True)
    subprocess.run(command, check=False, stdout=subprocess.DEVNULL)
    summary = _summary(run)
    if summary.get("status") != "completed":
        raise SystemExit(f"cpd{cpd}: {summary.get('status')}: {summary.get('reason')} (see {run}/summary.json; "
                         "run again to resume)")
    return run


def _table(name: str) -> dict[str, np.ndarray]:
    """The columns of a digitised CSV by name ('#' lines skipped, a blank field NaN)."""
    lines = [l for l in (REFERENCE / name).read_text().splitlines() if l.strip() and not l.startswith("#")]
    names = lines[0].split(",")
    values = np.array([[float(f) if f.strip() else np.nan for f in l.split(",")] for l in lines[1:]])
    return {n: values[:, i] for i, n in enumerate(names)}


def reference_curves() -> dict[str, np.ndarray]:
    """The digitised curves (t, value) in SI: w of each sphere, and its fall from the first point."""
    vel = _table("glowinski2001_DKT_velocity_digitized.csv")
    pos = _table("glowinski2001_DKT_position_digitized.csv")
    curves = {}
    for key, col in (("trailing", "following"), ("leading", "leading")):
        t, w = vel[f"t_{col}_s"], vel[f"w_{col}_cm_per_s"]
        keep = np.isfinite(t) & np.isfinite(w)
        curves[f"w_{key}"] = np.column_stack([t[keep], 1e-2 * w[keep]])
        t, z = pos[f"t_{col}_s"], pos[f"z_{col}_cm"]
        keep = np.isfinite(t) & np.isfinite(z)
        curves[f"fall_{key}"] = np.column_stack([t[keep], 1e-2 * (z[keep] - z[keep][0])])
    return curves


def _rms_against(t: np.ndarray, w: np.ndarray, curve: np.ndarray, until: float) -> float:
    """RMS of the run's w(t), interpolated to the curve's times before ``until``, less the curve."""
    keep = (curve[:, 0] <= until) & (curve[:, 0] >= t[0])
    return float(np.sqrt(np.mean((np.interp(curve[keep, 0], t, w) - curve[keep, 1]) ** 2)))


def measure(run: Path, cpd: int, curves: dict[str, np.ndarray]) -> dict:
    import h5py
    from workflow.outputs import written_rows

    with h5py.File(run / "particles.h5", "r") as h5:
        rows = written_rows(h5)
        t = h5["time"][:rows]
        x = h5["particles/position"][:rows]
        v = h5["particles/velocity"][:rows]
    h = DIAMETER / cpd
    gap = np.linalg.norm(x[:, 0] - x[:, 1], axis=1) - DIAMETER
    w0, w1 = v[:, 0, 2], v[:, 1, 2]
    peak = int(np.argmax(-w0))
    below = np.flatnonzero(gap < h)
    closest = int(np.argmin(gap))
    summary = _summary(run)
    return {
        "cells_per_diameter": cpd,
        "cells": summary.get("cells"),
        "steps": summary.get("steps"),
        "peak_speed_m_s": float(-w0[peak]),
        "peak_speed_error": float(-w0[peak] / PEAK_SPEED - 1),
        "peak_time_s": float(t[peak]),
        "kiss_time_s": float(t[below[0]]) if below.size else float("nan"),
        "kiss_time_error": float(t[below[0]] / PEAK_TIME - 1) if below.size else float("nan"),
        "min_gap_D": float(gap[closest] / DIAMETER),
        "min_gap_time_s": float(t[closest]),
        "w_trailing_rms_m_s": _rms_against(t, w0, curves["w_trailing"], COMPARE_UNTIL),
        "w_leading_rms_m_s": _rms_against(t, w1, curves["w_leading"], COMPARE_UNTIL),
        "lateral_max_D": float(np.max(np.hypot(x[:, :, 0] - 0.005, x[:, :, 1] - 0.005)) / DIAMETER),
        "cpu_s": summary.get("cpu_s"),
        "wall_s": (summary.get("wall_s") or {}).get("total"),
    }


def figure(runs: dict[int, Path], curves: dict[str, np.ndarray]) -> None:
    import h5py
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from workflow.outputs import written_rows

    fig, (ax_z, ax_w) = plt.subplots(1, 2, figsize=(11, 4.2))
    for key, colour in (("trailing", "C0"), ("leading", "C3")):
        ax_z.plot(curves[f"fall_{key}"][:, 0], 1e2 * curves[f"fall_{key}"][:, 1], "o", ms=3, color=colour,
                  mfc="none", label=f"{key}, Glowinski et al. (digitised)")
        ax_w.plot(curves[f"w_{key}"][:, 0], 1e2 * curves[f"w_{key}"][:, 1], "o", ms=3, color=colour, mfc="none",
                  label=f"{key}, Glowinski et al. (digitised)")
    styles = ["--", "-", ":"]
    for (cpd, run), style in zip(sorted(runs.items()), styles):
        with h5py.File(run / "particles.h5", "r") as h5:
            rows = written_rows(h5)
            t = h5["time"][:rows]
            x = h5["particles/position"][:rows]
            v = h5["particles/velocity"][:rows]
        for i, (key, colour) in enumerate((("trailing", "C0"), ("leading", "C3"))):
            ax_z.plot(t, 1e2 * (x[:, i, 2] - x[0, i, 2]), style, color=colour, lw=1.2, label=f"{key}, {cpd} cells/D")
            ax_w.plot(t, 1e2 * v[:, i, 2], style, color=colour, lw=1.2, label=f"{key}, {cpd} cells/D")
    for ax in (ax_z, ax_w):
        ax.axvline(PEAK_TIME, color="0.6", lw=0.8)
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
    ax_z.set_ylabel("z(t) − z(0) (cm)")
    ax_w.set_ylabel("w (cm/s)")
    ax_w.legend(fontsize=7, loc="lower left")
    fig.suptitle("Drafting, kissing, tumbling: two spheres, Glowinski et al. (2001); kissing at 0.155 s (grey)")
    fig.tight_layout()
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE, dpi=130)


def write(rows: list[dict]) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    with (RESULTS / "glowinski_dkt.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    lines = [
        "# Drafting, kissing, tumbling against Glowinski et al. (2001) (benchmarks/glowinski_dkt.py)",
        "",
        f"Two spheres D = 1.667 mm in a closed 1 x 1 x 4 cm box, released from rest (`{SCENE.relative_to(ROOT)}`), "
        "moved by YADE. Reference: the trailing sphere's peak speed 18.15 cm/s and the kissing at 0.155 s "
        "(REFERENCE.md section 5; digitised curves in `workflow/reference_data/`). Kissing: the first time the "
        "surface gap falls below one cell h; also the time of the smallest gap. RMS of w(t) against the digitised "
        f"curves up to t = {COMPARE_UNTIL} s (before the kissing). `lateral max` is the largest distance of a "
        "centre from the axis over the run, in D.",
        "",
        "| cells/D | cells | steps | peak speed (m/s) | error | at t (s) | kissing t (s) | error | min gap (D) "
        "| at t (s) | w RMS trailing (m/s) | w RMS leading (m/s) | lateral max (D) | CPU s | wall s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['cells_per_diameter']} | {r['cells']} | {r['steps']} | {r['peak_speed_m_s']:.4f} | "
            f"{100 * r['peak_speed_error']:+.1f} % | {r['peak_time_s']:.4f} | {r['kiss_time_s']:.4f} | "
            f"{100 * r['kiss_time_error']:+.1f} % | {r['min_gap_D']:.3f} | {r['min_gap_time_s']:.4f} | "
            f"{r['w_trailing_rms_m_s']:.4f} | {r['w_leading_rms_m_s']:.4f} | {r['lateral_max_D']:.2f} | "
            f"{r['cpu_s']:.0f} | {r['wall_s']:.0f} |"
        )
    (RESULTS / "glowinski_dkt.md").write_text("\n".join(lines) + "\n", encoding="utf-8")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="6,8", help="cells per diameter, comma-separated (default 6,8)")
    parser.add_argument("--fresh", action="store_true", help="start every run over (else completed runs are kept)")
    parser.add_argument("--analyse-only", action="store_true", help="measure the runs on disk, run nothing")
    args = parser.parse_args()
    try:
        resolutions = sorted({int(v) for v in args.only.split(",")})
    except ValueError:
        resolutions = []
    if not resolutions or min(resolutions) < 6:
        sys.exit(print(f"--only: got {args.only}; accepted: integers of at least 6, comma-separated",
                       file=sys.stderr) or 2)
    curves = reference_curves()
    runs = {}
    for cpd in resolutions:
        run = RUNS / f"cpd{cpd}"
        if args.analyse_only:
            if (run / "particles.h5").is_file():
                runs[cpd] = run
        else:
            runs[cpd] = run_resolution(cpd, args.fresh)
    if not runs:
        raise SystemExit(f"no runs in {RUNS}")
    rows = [measure(run, cpd, curves) for cpd, run in sorted(runs.items())]
    write(rows)
    figure(runs, curves)
    print((RESULTS / "glowinski_dkt.md").read_text())


if __name__ == "__main__":
    main()
