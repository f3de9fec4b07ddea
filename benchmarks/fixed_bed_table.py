"""The fixed-bed channel beside the study's Table I, from a run's `entrain stats` output (docs/bedload.md).

    .venv/bin/python benchmarks/fixed_bed_table.py RUN [--json OUT]

Reads RUN/stats/stats.json and stats.h5 (run `entrain stats RUN --means running` first, or
with snapshots) and prints, with the study's value beside each (Ji et al. 2013, Table I and
its text, REFERENCE.md section 1): y_b / k and k_s / k with their standard uncertainties
(k the bed's crest as made), k_s+, h / k, U_b / u_tau, U_c / u_tau (the surface speed),
Re_h+, the peak rms streamwise velocity over u_tau, the heights (y / d) of the Reynolds-stress
and total-stress peaks above the crest, and the dispersive stress's share of the Reynolds stress
just above the crest (elsewhere a ratio of small numbers near the lid). u_tau is the fit's (the total stress at y_b), as the
study's.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import h5py
import numpy as np

STUDY = {  # REFERENCE.md section 1, Table I (fixed bed)
    "y_b_over_k": 0.84, "k_s_over_k": 0.807, "k_s_plus": 242.0, "h_over_k": 2.493, "bulk_velocity_plus": 8.578,
    "surface_velocity_plus": 10.80, "re_h_plus": 748.0, "peak_rms_streamwise_plus": 1.84,
    "reynolds_stress_peak_over_d": 0.322, "total_stress_peak_over_d": 0.303,
}


def table(run: Path) -> dict:
    body = json.loads((run / "stats" / "stats.json").read_text())
    bed = body.get("bed")
    if not bed:
        raise SystemExit(f"{run}: stats.json has no bed ({body.get('why', {}).get('bed')})")
    k, u_tau, depth = bed["k"], bed["u_tau"], body["scales"]["depth"]
    with h5py.File(run / "stats" / "stats.h5", "r") as stats:
        fluid = stats["fluid"]
        y = fluid["wall_distance"][:]
        reynolds = -fluid["reynolds_shear_stress"][:]  # -<u'w'>, positive over the bed
        total = fluid["total_shear_stress"][:]
        dispersive = -fluid["dispersive_shear_stress"][:]
        rms_x = fluid["rms_velocity"][:, 0]
        u = fluid["mean_velocity"][:, 0]
    above = y > k
    peak_reynolds = float(y[np.nanargmax(np.where(above, reynolds, -np.inf))])
    peak_total = float(y[np.nanargmax(np.where(above, total, -np.inf))])
    share = np.where(np.abs(reynolds) > 0, dispersive / reynolds, np.nan)
    crest_layer = int(np.flatnonzero(above)[0])
    found = {
        "y_b_over_k": bed["y_b"] / k, "y_b_over_k_error": bed["y_b_error"] / k,
        "k_s_over_k": bed["k_s"] / k, "k_s_over_k_error": bed["k_s_error"] / k,
        "k_s_plus": bed["k_s_plus"], "h_over_k": bed["h"] / k,
        "bulk_velocity_plus": bed["bulk_velocity_plus"],
        "surface_velocity_plus": float(np.nanmax(u)) / u_tau,
        "re_h_plus": bed["re_h_plus"],
        "peak_rms_streamwise_plus": float(np.nanmax(np.where(above, rms_x, np.nan))) / u_tau,
        "reynolds_stress_peak_over_d": peak_reynolds / depth, "total_stress_peak_over_d": peak_total / depth,
        "dispersive_share_at_crest": float(share[crest_layer]),
        "u_tau": u_tau, "u_tau_drive": bed["u_tau_drive"], "k": k, "fit_range": bed["fit_range"],
        "window": body["window"],
    }
    return found


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    found = table(args.run)
    window = found["window"]
    print(f"{args.run}: window {window.get('means')} {window['start_time']:.4g} to {window['end_time']:.4g} s; "
          f"k {found['k'] * 1e3:.4g} mm, u_tau {found['u_tau']:.4g} m/s (total stress at y_b; drive's "
          f"{found['u_tau_drive'] if found['u_tau_drive'] is None else round(found['u_tau_drive'], 5)}), fit over {found['fit_range'][0] * 1e3:.4g} to "
          f"{found['fit_range'][1] * 1e3:.4g} mm")
    print("| quantity | this run | Ji et al. (2013) |\n|---|---|---|")
    for key, study in STUDY.items():
        error = found.get(f"{key}_error")
        shown = f"{found[key]:.3g}" + (f" ± {error:.2g}" if error is not None else "")
        print(f"| {key} | {shown} | {study:g} |")
    print(f"| dispersive_share_at_crest | {found['dispersive_share_at_crest']:.3g} | |")
    if args.json:
        args.json.write_text(json.dumps(found, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
