"""The quadrant split of -<u'w'> in the Re_tau 180 closed-channel LES, beside Moser, Kim & Mansour.

    .venv/bin/python benchmarks/channel_quadrants.py [--run RUN_DIR]

Reads the written snapshots of benchmarks/channel_les.py's closed-channel run
(default ``benchmarks/runs/channel_les/closed-les``; that script makes it, 31
min, when it is absent) inside its statistics window (from the scene's
``run.average_from``, 17.8 s: the written time at 17.776 s, the adaptive
step's write for it, included), folds the upper half onto the lower (height
from the nearer wall, the wall-normal velocity mirrored in sign, so that
w' > 0 points away from either wall), and splits -<u'w'> by quadrant
(``workflow.statistics.quadrant_profiles``, H = 0, also H = 1 and 2 in the
CSV) about each layer's plane-and-time mean. Wall units at u_tau = sqrt(G
delta) = 9 mm/s, the drive's (the realised wall shear is 0.972 of it:
benchmarks/results/channel_les.md). The reference is Moser, Kim & Mansour's
DNS at Re_tau 587 (no hole; near the wall the fractions change little with
Re_tau), interpolated linearly in y+ at our layers.

Writes benchmarks/results/channel_quadrants.csv (per layer) and .md (the
table, the differences over 5 < y+ < 50 and the y+ where ejections overtake
sweeps) and docs/figures/channel_quadrants.png. The cell centres are computed
once in benchmarks/runs/channel_quadrants/mesh (the run directory is only read).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from workflow.statistics import (  # noqa: E402
    QUADRANTS,
    CaseFields,
    CellGeometry,
    TimeWindow,
    cell_geometry,
    channel_quadrant_reference,
    plane_time_average,
    quadrant_profiles,
)

RUN = ROOT / "benchmarks" / "runs" / "channel_les" / "closed-les"
WORK = ROOT / "benchmarks" / "runs" / "channel_quadrants"
RESULTS = ROOT / "benchmarks" / "results"
FIGURE = ROOT / "docs" / "figures" / "channel_quadrants.png"
U_TAU = 0.009  # m/s, sqrt(G delta) of the channel-les scene
HOLES = (0.0, 1.0, 2.0)
JUDGED = (5.0, 50.0)  # y+ range of the summary differences
TABLE_Y_PLUS = (1, 3, 5, 10, 15, 20, 30, 50, 100, 150)


def fold(geometry: CellGeometry, low: float, high: float) -> tuple[CellGeometry, np.ndarray]:
    """The upper half's cells mirrored onto the lower half: (geometry, the wall-normal sign per cell)."""
    z = geometry.centres[:, 2]
    upper = z > 0.5 * (low + high)
    centres = geometry.centres.copy()
    centres[upper, 2] = low + high - z[upper]
    return CellGeometry(centres=centres, volumes=geometry.volumes), np.where(upper, -1.0, 1.0)


def _crossing(y_plus: np.ndarray, q2: np.ndarray, q4: np.ndarray) -> float | None:
    """The first y+ where Q2's fraction rises above Q4's (linear between layers)."""
    gap = q2 - q4
    for k in range(len(gap) - 1):
        if gap[k] < 0 <= gap[k + 1]:
            return float(y_plus[k] - gap[k] * (y_plus[k + 1] - y_plus[k]) / (gap[k + 1] - gap[k]))
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", type=Path, default=RUN, help="the closed-channel LES run directory")
    args = parser.parse_args()
    run: Path = args.run
    if not (run / "summary.json").is_file():
        print(f"--run: got {str(run)!r}; accepted: a finished run of benchmarks/channel_les.py "
              f"(.venv/bin/python benchmarks/channel_les.py --cases closed makes it)", file=sys.stderr)
        raise SystemExit(2)
    scene = yaml.safe_load((run / "scene.yaml").read_text())
    nu = float(scene["fluid"]["kinematic_viscosity"])
    low, high = float(scene["domain"]["min"][2]), float(scene["domain"]["max"][2])
    case = run / "case"
    geometry = cell_geometry(case, WORK / "mesh", WORK / "logs")
    fields = CaseFields(case, geometry.cells)
    # the window starts at run.average_from; the adaptive step puts the write meant for it a step
    # early (17.7757 s for 17.7778 s), so a written time within 1 % of the write interval counts
    start = float(scene["run"]["average_from"]) - 0.01 * float(scene["run"]["write_interval"])
    chosen = TimeWindow(start=start).select(fields.times)
    folded, sign = fold(geometry, low, high)
    snapshots = []
    for name in chosen:
        velocity = fields.read(name, "U", 3).copy()
        velocity[:, 2] *= sign
        snapshots.append((velocity, None))
    profiles = plane_time_average(snapshots, folded, nu=nu, wall=low, times=chosen.values())
    layers = profiles.height.size
    if layers * 2 != len(np.unique(np.round(geometry.centres[:, 2] / (high - low), 9))):
        raise SystemExit("the mesh's layers are not mirror images about the centre plane")
    split = quadrant_profiles(snapshots, folded, profiles, holes=HOLES)
    y_plus = profiles.wall_distance * U_TAU / nu
    ours = split.fraction[0]
    reference = channel_quadrant_reference()
    off_wall = reference.y_plus > 0  # at the wall itself every contribution is 0 and the fraction undefined
    ref_y, ref_fraction = reference.y_plus[off_wall], reference.fraction[off_wall]
    theirs = np.stack([np.interp(y_plus, ref_y, ref_fraction[:, q]) for q in range(4)], axis=1)

    RESULTS.mkdir(parents=True, exist_ok=True)
    header = (["y_plus", "uv_plus"] + [f"fraction_{q}_H{h:g}" for h in HOLES for q in QUADRANTS]
              + [f"mkm590_fraction_{q}" for q in QUADRANTS])
    rows = np.column_stack([y_plus, profiles.reynolds_shear_stress / U_TAU**2,
                            *[split.fraction[k][:, q] for k in range(len(HOLES)) for q in range(4)],
                            *theirs.T])
    with (RESULTS / "channel_quadrants.csv").open("w", encoding="utf-8") as handle:
        handle.write("# benchmarks/channel_quadrants.py: quadrant fractions <u'w'>_q,H / <u'w'> of the Re_tau 180 "
                     f"closed-channel LES ({len(chosen)} snapshots, t = {min(chosen.values()):.4g} to "
                     f"{max(chosen.values()):.4g} s, folded), u_tau {U_TAU} m/s; MKM 1999 Re_tau 587 (H = 0) "
                     "interpolated at our y+\n")
        handle.write(",".join(header) + "\n")
        for row in rows:
            handle.write(",".join(f"{v:.6g}" for v in row) + "\n")

    judged = (y_plus > JUDGED[0]) & (y_plus < JUDGED[1])
    gap = np.abs(ours - theirs)[judged]
    crossing_ours = _crossing(y_plus, ours[:, 1], ours[:, 3])
    crossing_ref = _crossing(ref_y, ref_fraction[:, 1], ref_fraction[:, 3])
    lines = [
        "# Quadrant split of -<u'w'>: Re_tau 180 channel LES against Moser, Kim & Mansour (benchmarks/channel_quadrants.py)",
        "",
        f"`.venv/bin/python benchmarks/channel_quadrants.py`: {len(chosen)} written snapshots of "
        f"`benchmarks/runs/channel_les/closed-les` (t = {min(chosen.values()):.4g} to {max(chosen.values()):.4g} s, "
        f"{geometry.cells} cells, both halves folded: {2 * int(profiles.cells_per_layer[0])} samples per layer "
        f"and snapshot), H = 0, wall units at u_tau = {U_TAU} m/s. Reference: MKM 1999 at Re_tau 587, H = 0, "
        "interpolated in y+. Fraction = <u'w'>_q / <u'w'> (Q2 ejections, Q4 sweeps; Q1 and Q3 negative).",
        "",
        "| y+ | Q1 | Q2 | Q3 | Q4 | MKM Q1 | MKM Q2 | MKM Q3 | MKM Q4 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for target in TABLE_Y_PLUS:
        k = int(np.argmin(np.abs(y_plus - target)))
        lines.append(f"| {y_plus[k]:.1f} | " + " | ".join(f"{v:.3f}" for v in ours[k]) + " | "
                     + " | ".join(f"{v:.3f}" for v in theirs[k]) + " |")
    lines += [
        "",
        f"Over {JUDGED[0]:g} < y+ < {JUDGED[1]:g} ({int(judged.sum())} layers): largest |ours - MKM| "
        + ", ".join(f"{q} {gap[:, i].max():.3f}" for i, q in enumerate(QUADRANTS)) + "; mean "
        + ", ".join(f"{q} {gap[:, i].mean():.3f}" for i, q in enumerate(QUADRANTS)) + ".",
        f"Ejections (Q2) overtake sweeps (Q4) at y+ = {crossing_ours:.1f} here, "
        f"{crossing_ref:.1f} in MKM 590." if crossing_ours and crossing_ref else
        "Ejections (Q2) do not overtake sweeps (Q4) in one of the two.",
        f"Holes (CSV): at y+ ≈ 30, H = 1 keeps Q2 {split.fraction[1][np.argmin(np.abs(y_plus - 30)), 1]:.3f} and "
        f"Q4 {split.fraction[1][np.argmin(np.abs(y_plus - 30)), 3]:.3f}; H = 2 keeps Q2 "
        f"{split.fraction[2][np.argmin(np.abs(y_plus - 30)), 1]:.3f} and Q4 "
        f"{split.fraction[2][np.argmin(np.abs(y_plus - 30)), 3]:.3f}.",
    ]
    (RESULTS / "channel_quadrants.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    _plot(y_plus, ours, reference)


def _plot(y_plus: np.ndarray, ours: np.ndarray, reference) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    colours = ("tab:gray", "tab:blue", "tab:olive", "tab:red")
    names = ("Q1", "Q2 ejection", "Q3", "Q4 sweep")
    inside = (reference.y_plus > 0) & (reference.y_plus < 200)  # beyond, <u'v'> -> 0 at the centre
    for q in range(4):
        ax.plot(reference.y_plus[inside], reference.fraction[inside, q], "-", color=colours[q], lw=1.2,
                label=f"{names[q]}, MKM Re_tau 587")
        ax.plot(y_plus, ours[:, q], "o", color=colours[q], ms=4, mfc="none", label=f"{names[q]}, LES Re_tau 180")
    ax.set_xscale("log")
    ax.set_xlim(0.5, 200)
    ax.set_ylim(-0.8, 1.5)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("y+")
    ax.set_ylabel("<u'v'>_q / <u'v'>")
    ax.set_title("Quadrant split of -<u'v'> (H = 0), closed channel")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(FIGURE, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
