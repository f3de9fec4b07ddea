"""Turbulent channel at Re_tau 180: closed (two walls) and open (free-slip lid), LES against MKM 1999.

    .venv/bin/python benchmarks/channel_les.py [--cases closed open] [--analyse-only]

Each case runs in two stages, both with ``entrain run`` on the built-in scene
(``channel-les``, ``open-channel-les``):

1. spin-up, 10 delta/u_tau, without a subgrid model (``solver.turbulence:
   laminar`` on the LES grid: an under-resolved DNS) from the scene's
   turbulent start. On this grid WALE damps the synthetic start before it
   breaks down (measured on the open channel: the wall-normal rms fell from
   2.6 to 0.2 u_tau in 9 s and the flow relaminarised; without the model it
   stayed at 0.6 and tau_w rose to 0.94 of the drive's), so the model is
   switched on only once the flow is turbulent, as the target study ran LES
   before its DNS;
2. LES (WALE, van Driest filter), its start mapped from stage 1
   (``flow.initial: map``), 12 delta/u_tau, fieldAverage from 4 delta/u_tau:
   8 delta/u_tau of running means (sized so that both cases fit one session
   on two shared cores; the statistics' own convergence is judged in the
   report by the closed channel's two halves and by the realised wall shear).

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
SPIN_UP = 10 * T
LES_TIME, AVERAGE_FROM = 12 * T, 4 * T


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


def run_case(case: str) -> tuple[Path, Path]:
    scene = CASES[case]
    spin_up, les = RUNS / f"{case}-spinup", RUNS / f"{case}-les"
    _run(scene, spin_up, "solver.turbulence=laminar", f"run.end_time={SPIN_UP:.6g}",
         "run.average_from=null", f"run.write_interval={SPIN_UP:.6g}")
    _run(scene, les, f"flow.initial={{kind: map, run: {spin_up}}}", f"run.end_time={LES_TIME:.6g}",
         f"run.average_from={AVERAGE_FROM:.6g}", f"run.write_interval={LES_TIME / 8:.6g}")
    return spin_up, les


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
