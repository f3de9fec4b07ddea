"""The profiles of benchmarks/channel_les.py's runs against Moser, Kim & Mansour (1999).

The profiles of the running means at the last written time
(``workflow.statistics.running_mean_profiles``: UMean and UPrime2Mean averaged
over the plane; the closed channel folded about its centre plane), in wall
units at u_tau = sqrt(G delta), which the force balance of a statistically
steady channel imposes; the realised wall shear (summary.json ``drive``) says
how steady it was.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import yaml

U_TAU, NU = 0.009, 1.0e-6  # both scenes (delta = 20 mm)


def analyse(runs: Path, cases: list[str], results: Path, figures: Path) -> dict:
    from workflow.statistics import compare_with_reference, plot_profiles, running_mean_profiles

    results.mkdir(parents=True, exist_ok=True)
    figures.mkdir(parents=True, exist_ok=True)
    table: dict = {}
    walls: dict = {}
    for case in cases:
        run = runs / f"{case}-les"
        if not (run / "summary.json").is_file():
            continue
        summary = json.loads((run / "summary.json").read_text())
        closed = case == "closed"
        means = running_mean_profiles(run / "case", run / "stats-work", U_TAU, NU, fold=closed)
        wall, at, halves = means.wall, means.time, means.halves_difference
        walls[case] = wall
        compared = compare_with_reference(wall, y_plus_max=None if closed else 0.3 * 180)
        realised = (summary.get("drive") or {}).get("friction_velocity_realised")
        table[case] = {
            "status": summary["status"],
            "time": at,
            "averaged_from": yaml.safe_load((run / "scene.yaml").read_text())["run"]["average_from"],
            "bulk_plus": wall.bulk_plus,
            "u_tau_realised_over_nominal": realised / U_TAU if realised else None,
            "halves_u_plus_max_relative_difference": halves,
            "comparison": compared,
            "u_rms_plus_peak": float(wall.rms_plus[:, 0].max()),
            "u_rms_plus_peak_y_plus": float(wall.y_plus[np.argmax(wall.rms_plus[:, 0])]),
            "cpu_s": summary.get("cpu_s"),
            "wall_s": summary.get("wall_s", {}).get("total"),
            "steps": summary.get("steps"),
        }
        plot_profiles(wall, figures / f"channel_les_{case}.png",
                      title=f"{'closed' if closed else 'open'} channel, Re_tau 180, LES (WALE)")
    if {"open", "closed"} <= set(walls):  # the lid's effect on the outer region, y/d > 0.3
        opened, closed_wall = walls["open"], walls["closed"]
        outer = opened.y_plus > 0.3 * 180
        gap = opened.u_plus[outer] - np.interp(opened.y_plus[outer], closed_wall.y_plus, closed_wall.u_plus)
        table["open"]["outer_u_plus_minus_closed"] = {"max": float(gap.max()), "mean": float(gap.mean()),
                                                      "at_lid": float(gap[-1])}
    (results / "channel_les.json").write_text(json.dumps(table, indent=2, default=float) + "\n")
    lines = ["# Turbulent channel at Re_tau 180 (benchmarks/channel_les.py)", "",
             "| case | U_b+ (ref 15.69) | U+ max / mean rel. error, y+ > 5 | u_rms+ peak (ref 2.66 at y+ 15) "
             "| realised u_tau / nominal | CPU s |", "|---|---|---|---|---|---|"]
    for case, row in table.items():
        u = row["comparison"]["u_plus"]
        u = {"max": u["max_relative_error"], "mean": u["mean_relative_error"]}
        lines.append(
            f"| {case} | {row['bulk_plus']:.3f} ({100 * (row['bulk_plus'] / 15.69 - 1):+.1f} %) | "
            f"{100 * u['max']:.1f} % / {100 * u['mean']:.1f} % | {row['u_rms_plus_peak']:.2f} at y+ "
            f"{row['u_rms_plus_peak_y_plus']:.0f} | {row['u_tau_realised_over_nominal'] or math.nan:.3f} | "
            f"{row['cpu_s'] or math.nan:.0f} |"
        )
    if "outer_u_plus_minus_closed" in table.get("open", {}):
        outer = table["open"]["outer_u_plus_minus_closed"]
        lines += ["", f"Open minus closed U+ for y/d > 0.3: mean {outer['mean']:+.2f}, largest "
                      f"{outer['max']:+.2f}, at the lid {outer['at_lid']:+.2f} (the free-slip lid lets the "
                      "outer flow run faster than the closed channel's centre region)."]
    (results / "channel_les.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return table
