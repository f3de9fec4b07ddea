"""The profiles of benchmarks/channel_les.py's runs against Moser, Kim & Mansour (1999).

From the LES stage's last written time: OpenFOAM's running means over the
averaging window (``UMean``, ``UPrime2Mean`` from ``run.average_from``), averaged
over the periodic x-y plane per layer of cells (volume-weighted, the package's
``height_layers``); the Reynolds stresses are the plane mean of
``UPrime2Mean`` plus the plane variance of ``UMean`` (the part of the
fluctuation that a finite window leaves in the mean field). The closed channel
is folded about its centre plane (its wall-normal mean, and the sign of uw,
mirrored). Wall units use u_tau = sqrt(G delta), which the force balance of a
statistically steady channel imposes; the realised wall shear (summary.json
``drive``) says how steady it was.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import yaml

DELTA, U_TAU, NU = 0.02, 0.009, 1.0e-6  # both scenes
# symmTensor components of UPrime2Mean: xx, xy, xz, yy, yz, zz
_XX, _XY, _XZ, _YY, _YZ, _ZZ = range(6)


def mean_field_profiles(case: Path, work: Path, closed: bool):
    from workflow.statistics import CaseFields, WallProfiles, cell_geometry, height_layers

    geometry = cell_geometry(case, work, work)
    fields = CaseFields(case, geometry.cells)
    last = next(name for name in reversed(list(fields.times)) if fields.read(name, "UMean", 3) is not None)
    mean = fields.read(last, "UMean", 3)
    stress = fields.read(last, "UPrime2Mean", 6)
    z = geometry.centres[:, 2]
    layer, heights = height_layers(z)
    weight = np.bincount(layer, weights=geometry.volumes)

    def plane(values: np.ndarray) -> np.ndarray:
        return np.bincount(layer, weights=values * geometry.volumes) / weight

    u = [plane(mean[:, c]) for c in range(3)]
    variance = {
        "uu": plane(stress[:, _XX]) + plane(mean[:, 0] ** 2) - u[0] ** 2,
        "vv": plane(stress[:, _YY]) + plane(mean[:, 1] ** 2) - u[1] ** 2,
        "ww": plane(stress[:, _ZZ]) + plane(mean[:, 2] ** 2) - u[2] ** 2,
        "uw": plane(stress[:, _XZ]) + plane(mean[:, 0] * mean[:, 2]) - u[0] * u[2],
    }
    y = heights.copy()
    layer_volume = weight
    halves = None
    if closed:  # fold the upper half onto the lower
        n = len(heights)
        half = n // 2
        lower, upper = slice(0, half), slice(n - 1, n - 1 - half, -1)
        # how far the window's statistics are converged: the two halves' U+ apart (y+ > 5)
        judged = heights[lower] * U_TAU / NU > 5
        halves = float(np.max(np.abs(u[0][lower] - u[0][upper])[judged] / (0.5 * (u[0][lower] + u[0][upper]))[judged]))
        y = heights[lower]
        u = [0.5 * (c[lower] + c[upper]) for c in u]
        variance = {k: 0.5 * (v[lower] + (-1 if k == "uw" else 1) * v[upper]) for k, v in variance.items()}
    bulk = float(np.sum(plane(mean[:, 0]) * layer_volume) / layer_volume.sum())
    y_plus = y * U_TAU / NU
    rms = np.sqrt(np.clip(np.stack([variance["uu"], variance["ww"], variance["vv"]], axis=1), 0, None)) / U_TAU
    profiles = WallProfiles(
        u_tau=U_TAU, y_plus=y_plus, u_plus=u[0] / U_TAU, rms_plus=rms, uv_plus=variance["uw"] / U_TAU**2,
        total_stress_plus=np.gradient(u[0], y) * NU / U_TAU**2 - variance["uw"] / U_TAU**2,
        bulk_plus=bulk / U_TAU,
    )
    return profiles, fields.times[last], halves


def analyse(runs: Path, cases: list[str], results: Path, figures: Path) -> dict:
    from workflow.statistics import compare_with_reference, plot_profiles

    results.mkdir(parents=True, exist_ok=True)
    figures.mkdir(parents=True, exist_ok=True)
    table: dict = {}
    for case in cases:
        run = runs / f"{case}-les"
        if not (run / "summary.json").is_file():
            continue
        summary = json.loads((run / "summary.json").read_text())
        closed = case == "closed"
        wall, at, halves = mean_field_profiles(run / "case", run / "stats-work", closed)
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
    (results / "channel_les.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return table
