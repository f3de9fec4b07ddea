"""Turbulent channel at Re_tau 180: closed (two walls) and open (free-slip lid), LES against MKM 1999.

    .venv/bin/python benchmarks/channel_les.py [--cases closed open] [--analyse-only]

Each case is one ``entrain run`` of the built-in scene (``channel-les``,
``open-channel-les``): LES (WALE, van Driest filter) from the scene's
turbulent start, 16 delta/u_tau, ``fieldAverage`` from 8 delta/u_tau (8 of
running means; sized so that both fit one session on two shared cores).
On the way (open channel, 32 x 32 x 20): with ``ddt Euler`` and
``linearUpwind`` convection the flow relaminarised (wall-normal rms 0.2 u_tau,
wall shear 0.77 of the drive's after 10 delta/u_tau, with or without the
model); with ``backward`` and central ``linear`` (channel395's schemes, now the
defaults without spheres) WALE keeps the wall-normal and spanwise rms at 0.7
and 0.9 u_tau after 3 delta/u_tau.

The profiles (workflow/statistics) are compared with Moser, Kim & Mansour (1999)
at Re_tau 178 and U_b+ with 15.69 (Lee & Moser 2015); the issue expects U_b+
within 3 % and U+ within 5 % for y+ > 5 (closed), the open channel against
the same profile for y/d < 0.3 and its outer region against the closed one.
Writes benchmarks/results/channel_les.json and .md and
docs/figures/channel_les_profiles.png. Stages whose summary says completed are
not run again (delete benchmarks/runs/channel_les/ to start over).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

RUNS = ROOT / "benchmarks" / "runs" / "channel_les"
RESULTS = ROOT / "benchmarks" / "results"
FIGURES = ROOT / "docs" / "figures"
ENTRAIN = str(ROOT / ".venv" / "bin" / "entrain")

T = 0.02 / 0.009  # delta / u_tau, s (both scenes: delta = 20 mm, u_tau = 9 mm/s)
CASES = {"closed": "channel-les", "open": "open-channel-les"}
LES_TIME, AVERAGE_FROM = 16 * T, 8 * T


def _completed(run: Path) -> bool:
    try:
        return json.loads((run / "summary.json").read_text())["status"] == "completed"
    except (OSError, ValueError, KeyError):
        return False


def _run(scene: str, run: Path, *overrides: str) -> None:
    if _completed(run):
        print(f"{run.name}: completed before, kept")
        return
    command = [ENTRAIN, "run", scene, "--out", str(run), "--overwrite"]
    for item in overrides:
        command += ["--set", item]
    print(" ".join(command), flush=True)
    subprocess.run(command, check=False)
    if not _completed(run):
        raise SystemExit(f"{run.name}: did not complete (see {run}/summary.json)")


def run_case(case: str) -> Path:
    les = RUNS / f"{case}-les"
    _run(CASES[case], les, f"run.end_time={LES_TIME:.6g}", f"run.average_from={AVERAGE_FROM:.6g}",
         f"run.write_interval={LES_TIME / 8:.6g}")
    return les


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", nargs="+", choices=sorted(CASES), default=sorted(CASES))
    parser.add_argument("--analyse-only", action="store_true")
    args = parser.parse_args()
    RUNS.mkdir(parents=True, exist_ok=True)
    for case in args.cases:
        if not args.analyse_only:
            run_case(case)
    from channel_les_analysis import analyse  # noqa: E402 (needs the statistics package)

    analyse(RUNS, args.cases, RESULTS, FIGURES)


if __name__ == "__main__":
    main()
