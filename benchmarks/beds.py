"""Benchmark: `entrain bed` at the study's bed and at two smaller ones, and the packing against the friction.

Rows (docs/beds.md quotes them):
- cost: beds of 300, 1000 and 6355 spheres rained (``count``) in cells of the
  study's aspect (6 d x 4 d with D = 0.1 d: 60 D x 40 D for 6355, the area scaled
  with the count for the others), friction 0.4, water-working 0.6 D: wall time,
  DEM steps, the spheres kept, the mean surface, crest and roughness;
- packing: thick beds (10 D x 10 D, 8 D high) at deposition friction 0, 0.4 and 1:
  the bulk fraction beside the random dense packings the issue names (0.64 without
  friction, 0.58-0.61 at 0.4-0.5, 0.55 at >= 1; Silbert 2010).

    .venv/bin/python benchmarks/beds.py [--quick]     # --quick: 300 and 1000 only, one friction
    .venv/bin/python benchmarks/beds.py --choices     # the two constants' tables below, alone

- choices (``--choices``; benchmarks/results/beds_choices.md): the water-working
  fraction on the study's bed (6355 rained, 0.5 D and 0.6 D: the share removed,
  the crest and roughness), and the deposition's local damping on the thick
  bed at friction 0.4 (0.1, the default ``workflow.bed.deposit.DAMPING``, 0.2 and
  0.5: the bulk fraction it leaves).

Writes benchmarks/results/beds.json and beds.md. Each bed runs YADE on one core
(``OMP_NUM_THREADS=1``); the machine's other core is left alone.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from workflow.bed import deposit, make_bed  # noqa: E402
from workflow.scene import load_scene  # noqa: E402

D = 1e-3
STUDY_SPHERES = 6355
STUDY_CELL = (60.0, 40.0)  # in D: 6 d x 4 d, D = 0.1 d
EXPECTED = {0.0: "0.64", 0.4: "0.58-0.61", 1.0: "0.55"}


def _scene(folder: Path, cell: tuple[float, float], depth: float, **bed) -> Path:
    data = {
        "name": "bed-benchmark",
        "domain": {"min": [0, 0, 0], "max": [cell[0] * D, cell[1] * D, depth * D], "periodic": [True, True, False]},
        "gravity": [0, 0, -9.81],
        "fluid": {"density": 1000, "kinematic_viscosity": 1e-6},
        "boundaries": {"zmin": "wall", "zmax": "slip"},
        "particles": {"defaults": {"diameter": D, "density": 2650},
                      "spheres": [{"bed": {"file": str(folder / "bed.h5"), **bed}}]},
        "dem": {"backend": "yade"},
        "mesh": {"cells_per_diameter": 6},
        "run": {"end_time": 0.01, "time_step": 0.001},
    }
    path = folder / "scene.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _make(path: Path) -> dict:
    """The bed's report, or ``{"refused": the one-line reason}`` where entrain bed refuses it (kept in the table)."""
    scene = load_scene(path, derive_numbers=False)
    started, cpu = time.monotonic(), _cpu()
    try:
        contents, _ = make_bed(scene, 0)
    except ValueError as error:  # SceneError too: water-working that erodes, a settled overlap above tolerance
        return {"refused": str(error), "wall_s": time.monotonic() - started, "cpu_s": _cpu() - cpu}
    report = dict(contents.report)
    report.update({"wall_s": time.monotonic() - started, "cpu_s": _cpu() - cpu, "steps": contents.settle["steps"],
                   "settled": contents.settle["settled"]})
    return report


def _cpu() -> float:
    """CPU seconds of this process and its finished children (YADE): the cost whatever shares the machine."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _choices() -> int:
    """The water-working and damping tables (module doc)."""
    rows = {"water_working": [], "damping": []}
    default = deposit.DAMPING
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        for fraction in (0.5,):  # 0.6 D: the cost table's 6355 row
            report = _make(_scene(folder, STUDY_CELL, 10.0, count=STUDY_SPHERES, seed=1, water_working=fraction))
            rows["water_working"].append({"water_working": fraction, **report})
            print(f"water-working {fraction} D: {report.get('refused') or report['removed']}", flush=True)
        try:
            for damping in (0.1, 0.2, 0.5):
                deposit.DAMPING = damping  # the module constant deposition_input reads
                report = _make(_scene(folder, (10.0, 10.0), 20.0, height=8.0, friction=0.4, seed=1))
                rows["damping"].append({"damping": damping, **report})
                print(f"damping {damping}: {report.get('refused') or report['bulk_fraction']}", flush=True)
        finally:
            deposit.DAMPING = default
    out = ROOT / "benchmarks" / "results"
    (out / "beds_choices.json").write_text(json.dumps(rows, indent=1, sort_keys=True))
    lines = [
        "# Beds: the water-working fraction and the deposition damping (benchmarks/beds.py --choices)", "",
        "`.venv/bin/python benchmarks/beds.py --choices`; YADE on one core.", "",
        f"The study's bed ({STUDY_SPHERES} rained in 60 D x 40 D, friction 0.4, seed 1):", "",
        "| water-working (D) | removed | share removed | kept | crest (D) | roughness (D) | mean surface (D) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows["water_working"]:
        if "refused" in r:
            lines.append(f"| {r['water_working']} | refused: {r['refused']} | | | | | |")
            continue
        lines.append(f"| {r['water_working']} | {r['removed']} | {r['removed'] / STUDY_SPHERES:.1%} | "
                     f"{r['spheres']} | {r['crest_over_d']:.2f} | {r['roughness_over_d']:.3f} | "
                     f"{r['mean_surface_over_d']:.2f} |")
    lines += ["", "Thick beds (10 D x 10 D, 8 D high, friction 0.4, seed 1):", "",
              "| local damping | bulk fraction | spheres | DEM steps | wall time (s) |", "|---|---|---|---|---|"]
    for r in rows["damping"]:
        if "refused" in r:
            lines.append(f"| {r['damping']} | refused: {r['refused']} | | | |")
            continue
        bulk = "none" if r["bulk_fraction"] is None else f"{r['bulk_fraction']:.3f}"
        lines.append(f"| {r['damping']} | {bulk} | {r['spheres']} | {r['steps']} | {r['wall_s']:.1f} |")
    (out / "beds_choices.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--choices", action="store_true")
    args = parser.parse_args()
    if args.choices:
        return _choices()
    sizes = (300, 1000) if args.quick else (300, 1000, STUDY_SPHERES)
    frictions = (0.4,) if args.quick else (0.0, 0.4, 1.0)
    rows = {"cost": [], "packing": []}
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        for count in sizes:
            scale = math.sqrt(count / STUDY_SPHERES)
            cell = (STUDY_CELL[0] * scale, STUDY_CELL[1] * scale)
            report = _make(_scene(folder, cell, 10.0, count=count, seed=1))
            rows["cost"].append({"rained": count, "cell_d": [round(c, 2) for c in cell], **report})
            print(f"{count} spheres: {report['wall_s']:.1f} s, {report.get('refused') or report['spheres']}",
                  flush=True)
        for friction in frictions:
            report = _make(_scene(folder, (10.0, 10.0), 20.0, height=8.0, friction=friction, seed=1))
            rows["packing"].append({"friction": friction, "expected": EXPECTED[friction], **report})
            print(f"friction {friction}: {report.get('refused') or report['bulk_fraction']}", flush=True)
    out = ROOT / "benchmarks" / "results"
    suffix = "_quick" if args.quick else ""
    (out / f"beds{suffix}.json").write_text(json.dumps(rows, indent=1, sort_keys=True))
    lines = [
        "# Beds: cost and packing (benchmarks/beds.py)", "",
        f"`.venv/bin/python benchmarks/beds.py{' --quick' if args.quick else ''}`; YADE on one core.", "",
        "| rained | cell (D) | kept | fixed | CPU time (s) | wall time (s) | DEM steps | settled | mean surface (D) "
        "| crest (D) | roughness (D) | removed |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows["cost"]:
        if "refused" in r:
            lines.append(f"| {r['rained']} | {r['cell_d'][0]} x {r['cell_d'][1]} | refused: {r['refused']} "
                         f"| | | | | | | | | |")
            continue
        lines.append(f"| {r['rained']} | {r['cell_d'][0]} x {r['cell_d'][1]} | {r['spheres']} | {r['fixed']} | "
                     f"{r['cpu_s']:.1f} | {r['wall_s']:.1f} | {r['steps']} | {r['settled']} | {r['mean_surface_over_d']:.2f} | "
                     f"{r['crest_over_d']:.2f} | {r['roughness_over_d']:.3f} | {r['removed']} |")
    lines += ["", "| deposition friction | bulk fraction | expected (random dense packing) | spheres | wall time (s) |",
              "|---|---|---|---|---|"]
    for r in rows["packing"]:
        if "refused" in r:
            lines.append(f"| {r['friction']} | refused: {r['refused']} | {r['expected']} | | |")
            continue
        bulk = "none" if r["bulk_fraction"] is None else f"{r['bulk_fraction']:.3f}"
        lines.append(f"| {r['friction']} | {bulk} | {r['expected']} | {r['spheres']} | {r['wall_s']:.1f} |")
    (out / f"beds{suffix}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
