"""One benchmark run through the real CLI, resumable: shared by the benchmark scripts."""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "benchmarks" / "runs"
ENTRAIN = ROOT / ".venv" / "bin" / "entrain"


def run_cli(scene: str, label: str, settings: list[str]) -> tuple[dict, dict]:
    """``entrain run SCENE --out benchmarks/runs/LABEL --set ...``; (summary, usage).

    A run whose summary says completed with the same settings is not repeated.
    ``usage`` holds the wall and CPU seconds (the CPU of entrain and every
    program it waited for, pimpleFoam and YADE included). The CLI's own output
    goes to ``benchmarks/runs/LABEL.log``.
    """
    out = RUNS / label
    summary_path = out / "summary.json"
    stamp = out / "benchmark-settings.json"
    done = (
        summary_path.exists()
        and stamp.exists()
        and json.loads(stamp.read_text()) == settings
        and json.loads(summary_path.read_text()).get("status") == "completed"
    )
    if not done:
        argv = [str(ENTRAIN), "run", scene, "--out", str(out), "--overwrite"]
        for s in settings:
            argv += ["--set", s]
        print("running", label, flush=True)
        RUNS.mkdir(parents=True, exist_ok=True)
        started = time.perf_counter()
        with (RUNS / f"{label}.log").open("w") as log:
            proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT)
            _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - started
        stamp.write_text(json.dumps(settings))
        (out / "benchmark-usage.json").write_text(
            json.dumps({"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime})
        )
        print(f"done {label}: exit {os.waitstatus_to_exitcode(status)}, {wall:.0f} s", flush=True)
    summary = json.loads(summary_path.read_text())
    usage = json.loads((out / "benchmark-usage.json").read_text())
    return summary, usage
