"""The report of a bed: the numbers ``entrain bed`` prints and writes into the bed file, and its figure.

- solid fraction against height in slices of 0.25 D; the bulk fraction, the mean
  of the slices from 1.5 D above the wall to 1.5 D below the crest (none in a bed
  thinner than 3 D: its packing is then that of a thick bed made at the same
  friction, docs/beds.md), flagged outside ``BULK_RANGE``;
- the mean surface elevation (the mean over the surface columns of the highest
  sphere point above each) and the roughness, the standard deviation of the crest
  heights (the tops of the surface spheres, each weighted by the columns it is
  highest above); the crest k, the highest top;
- the protrusion of the surface spheres before and after water-working (in D:
  each sphere's top above the local mean crest around it, workflow/bed/structure.py);
- the counts of fixed and free spheres.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from .structure import BedFrame, bulk_fraction, solid_fraction_profile, surface_heights

__all__ = ["bed_report", "report_lines", "plot_bed", "BULK_RANGE"]

BULK_RANGE = (0.55, 0.64)
"""The bulk fractions of random dense packings of spheres (frictional to frictionless); outside: flagged."""


def _quantiles(values: np.ndarray) -> dict[str, float | None]:
    if not len(values):
        return {"count": 0, "mean": None, "p05": None, "p50": None, "p95": None, "max": None}
    q = np.percentile(values, [5, 50, 95])
    return {"count": int(len(values)), "mean": float(values.mean()), "p05": float(q[0]), "p50": float(q[1]),
            "p95": float(q[2]), "max": float(values.max())}


def bed_report(frame: BedFrame, position: np.ndarray, diameter: np.ndarray, fixed: np.ndarray,
               before: np.ndarray, after: np.ndarray) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """``(numbers, arrays)``: the report's numbers (JSON-plain; lengths in D) and its profile arrays (m)."""
    D = frame.diameter
    edges, fraction = solid_fraction_profile(frame, position, diameter)
    tops = frame.heights(position) + 0.5 * diameter
    crest = float(tops.max())
    bulk = bulk_fraction(edges, fraction, crest, D)
    heights, owner = surface_heights(frame, position, diameter)
    owned = owner[owner >= 0]
    crest_tops = tops[owned]  # one entry per column: each surface sphere weighted by its exposed area
    flagged = None
    if math.isnan(bulk):
        flagged = f"no bulk: the bed is thinner than {2 * 1.5:g} D below its crest"
    elif not BULK_RANGE[0] <= bulk <= BULK_RANGE[1]:
        flagged = f"bulk fraction {bulk:.3f} outside {BULK_RANGE[0]}-{BULK_RANGE[1]} (random dense packings)"
    numbers = {
        "spheres": int(len(diameter)),
        "fixed": int(fixed.sum()),
        "free": int((~fixed).sum()),
        "bulk_fraction": None if math.isnan(bulk) else bulk,
        "flag": flagged,
        "mean_surface_over_d": float(heights.mean() / D),
        "crest_over_d": crest / D,
        "roughness_over_d": float(crest_tops.std() / D) if len(crest_tops) else None,
        "mean_crest_over_d": float(crest_tops.mean() / D) if len(crest_tops) else None,
        "protrusion_before": _quantiles(before),
        "protrusion_after": _quantiles(after),
        "slice_over_d": 0.25,
    }
    return numbers, {"slice_edges": edges, "solid_fraction": fraction}


def _fmt(value: float | None, digits: int = 3) -> str:
    return "none" if value is None else f"{value:.{digits}f}"


def report_lines(numbers: dict[str, Any], settle: dict[str, Any], edges: np.ndarray, fraction: np.ndarray,
                 diameter: float) -> list[str]:
    """The report as ``entrain bed`` prints it."""
    before, after = numbers["protrusion_before"], numbers["protrusion_after"]
    lines = [
        f"spheres: {numbers['spheres']} ({numbers['fixed']} fixed, {numbers['free']} free; "
        + (f"{numbers['base']} in the fixed base, " if numbers.get("base") else "")
        + f"{numbers.get('rained', numbers['spheres'])} rained, {numbers.get('removed', 0)} removed by water-working "
        f"in {numbers.get('water_working_rounds', 0)} rounds)",
        f"settled: {'yes' if settle['settled'] else 'NO'} after {settle['steps']} DEM steps ({settle['time_s']:.4g} s): "
        f"unbalanced force {settle['unbalanced_force']:.3g}, largest speed {settle['max_speed']:.3g} m/s",
        f"bulk solid fraction: {_fmt(numbers['bulk_fraction'])}" + (f"  [flag: {numbers['flag']}]" if numbers['flag']
                                                                     else ""),
        f"mean surface elevation {_fmt(numbers['mean_surface_over_d'])} D, crest {_fmt(numbers['crest_over_d'])} D, "
        f"roughness (sd of the crest heights) {_fmt(numbers['roughness_over_d'])} D",
        f"protrusion of the surface spheres, D (5 %, median, 95 %, max): before water-working "
        f"{_fmt(before['p05'], 2)}, {_fmt(before['p50'], 2)}, {_fmt(before['p95'], 2)}, {_fmt(before['max'], 2)}; "
        f"after {_fmt(after['p05'], 2)}, {_fmt(after['p50'], 2)}, {_fmt(after['p95'], 2)}, {_fmt(after['max'], 2)}",
        "solid fraction against height (slices of 0.25 D): "
        + " ".join(f"{edge / diameter:.2f}:{value:.2f}" for edge, value in zip(edges[:-1], fraction)),
    ]
    if "wall_time_s" in numbers:
        lines.append(f"made in {numbers['wall_time_s']:.1f} s")
    return lines


def plot_bed(path: Path, frame: BedFrame, position: np.ndarray, diameter: np.ndarray, fixed: np.ndarray,
             edges: np.ndarray, fraction: np.ndarray, before: np.ndarray, after: np.ndarray, title: str) -> None:
    """A figure: the solid fraction against height, the protrusions before and after water-working, and the
    bed seen from above (centres coloured by height, fixed ones marked)."""
    import matplotlib  # deferred: matplotlib (a third of a second), only where a figure is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred: matplotlib (a third of a second), only where a figure is drawn

    D = frame.diameter
    a, b = frame.plane_axes
    fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(14, 4.2), gridspec_kw={"width_ratios": [1, 1, 1.6]})
    centres = 0.5 * (edges[:-1] + edges[1:]) / D
    ax1.plot(fraction, centres, drawstyle="steps-mid")
    ax1.axvspan(*BULK_RANGE, color="0.9", label="random dense packings")
    ax1.set_xlabel("solid fraction")
    ax1.set_ylabel("height above the wall / D")
    ax1.legend(loc="upper right", fontsize=8)
    bins = np.linspace(min(before.min(initial=0), after.min(initial=0)), max(before.max(initial=1), 1.0), 40)
    ax2.hist(before, bins=bins, alpha=0.6, label="before water-working")
    ax2.hist(after, bins=bins, alpha=0.6, label="after")
    ax2.set_xlabel("protrusion above the local mean crest / D")
    ax2.set_ylabel("surface spheres")
    ax2.legend(fontsize=8)
    height = frame.heights(position) / D
    shown = ax3.scatter((position[:, a] - frame.low[a]) / D, (position[:, b] - frame.low[b]) / D, c=height,
                        s=4, cmap="viridis")
    ax3.scatter((position[fixed, a] - frame.low[a]) / D, (position[fixed, b] - frame.low[b]) / D, s=1, c="k",
                marker=".")
    ax3.set_aspect("equal")
    ax3.set_xlabel(f"{'xyz'[a]} / D")
    ax3.set_ylabel(f"{'xyz'[b]} / D")
    fig.colorbar(shown, ax=ax3, label="centre height / D (black dots: fixed)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
