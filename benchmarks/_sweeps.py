"""Benchmarks are sweeps: each runs ``entrain sweep`` (resumable) and reads its sweep.csv.

    rows = sweep("drag-re20", "fixed-sphere-re20", {"mesh.cells_per_diameter": [8, 12, 16]},
                 ["run.end_time=1.0"])

Scene paths are relative to the repository root. The sweep directory is ``benchmarks/runs/sweeps/NAME`` (not committed); its
``sweep.csv`` is copied to ``benchmarks/results/sweeps/NAME.csv`` (committed)
and its chart to ``docs/figures/sweeps/NAME.png``. The CLI's output goes to
``benchmarks/runs/sweeps/NAME.log``.
"""

from __future__ import annotations

import csv
import shutil
import subprocess
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = ROOT / "benchmarks" / "runs" / "sweeps"
RESULTS = ROOT / "benchmarks" / "results"
FIGURES = ROOT / "docs" / "figures"
ENTRAIN = ROOT / ".venv" / "bin" / "entrain"


def _number(text: str) -> object:
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text or None


def sweep(name: str, scene: str, params: Mapping[str, Iterable[object]], fixed: Sequence[str] = ()) -> list[dict]:
    """Run (or resume) one sweep through the CLI; its rows, numbers parsed."""
    out = SWEEPS / name
    argv = [str(ENTRAIN), "sweep", scene, "--out", str(out)]
    for key, values in params.items():
        argv += ["--param", f"{key}=" + ",".join(str(v) for v in values)]
    for setting in fixed:
        argv += ["--set", setting]
    SWEEPS.mkdir(parents=True, exist_ok=True)
    print("sweep", name, flush=True)
    with (SWEEPS / f"{name}.log").open("a") as log:
        code = subprocess.call(argv, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
    if not (out / "sweep.csv").is_file():
        raise RuntimeError(f"sweep {name} wrote no sweep.csv (exit {code}); see {SWEEPS / name}.log")
    (RESULTS / "sweeps").mkdir(parents=True, exist_ok=True)
    shutil.copy(out / "sweep.csv", RESULTS / "sweeps" / f"{name}.csv")
    if (out / "error_vs_cost.png").is_file():
        (FIGURES / "sweeps").mkdir(parents=True, exist_ok=True)
        shutil.copy(out / "error_vs_cost.png", FIGURES / "sweeps" / f"{name}.png")
    rows = read_rows(out / "sweep.csv")
    print(f"sweep {name}: exit {code}, {len(rows)} rows", flush=True)
    return rows


def read_rows(path: Path) -> list[dict]:
    """The rows of a sweep.csv, numbers parsed."""
    with Path(path).open() as f:
        return [{k: _number(v) for k, v in row.items()} for row in csv.DictReader(f)]


def base_columns(row: Mapping[str, object]) -> dict:
    """The columns every benchmark table keeps from a sweep row: resolution, size, status, cost."""
    return {
        "cells_per_diameter": row["mesh.cells_per_diameter"],
        "cells": row["cells"],
        "steps": row["steps"],
        "status": row["status"],
        "wall_s": row["wall_s"],
        "cpu_s": row["cpu_s"],
    }


def sweeps(jobs: Sequence[tuple], workers: int = 2) -> dict[str, list[dict]]:
    """Several ``sweep(*job)`` at once (one core each); {name: rows}."""
    with ThreadPoolExecutor(max_workers=workers) as pool:
        results = list(pool.map(lambda job: sweep(*job), jobs))
    return {job[0]: rows for job, rows in zip(jobs, results)}


def run_dir(name: str, row: Mapping[str, object]) -> Path:
    """The run directory of one row of sweep NAME."""
    return SWEEPS / name / "runs" / str(row["run"])


def write_csv(path: Path, rows: Sequence[Mapping[str, object]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
