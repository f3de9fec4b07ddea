"""Drag in fixed random arrays of spheres against Tenneti, Garg & Subramaniam (2011).

    .venv/bin/python benchmarks/tenneti_arrays.py [--phi 0.1 0.2] [--cells-per-diameter 6 8]
                                                  [--seeds 1 2] [--stretch N] [--analyse-only]

Each case is a triply periodic cube holding 24 fixed spheres at random
(``particles.spheres: [{random: {box, solid_fraction, seed}}]``, spheres
straddling the faces), driven along +x by a constant body force G
(``flow.drive: {kind: pressure_gradient}``), laminar, prescribed backend,
every sphere fixed (REFERENCE.md section 10, issue 11). ``--stretch 2`` makes
the box twice as long along x (48 spheres).

Why 24 spheres: the box is 5 D on a side at phi 0.1 and 4 D at phi 0.2
(24 spheres each: phi 0.1005 and 0.1963), the smallest whole-diameter cubes
that hold about 25 spheres, so that both solid fractions, two seeds and two
resolutions fit in about half an hour of CPU on this 2-core machine; twice the
spheres would double the cells and the cost. The Brinkman screening length of
the array, sqrt(k) = D / sqrt(18 phi F) (k the permeability from the force
balance below), is 0.37 D at phi 0.1 and 0.19 D at phi 0.2, so the box is more
than ten screening lengths across; but at Re_m 20 the wakes reach further,
and a periodic box repeats every straight line along the drive after one box
length: ``open_fraction`` counts the lines that miss every sphere (43 % at
phi 0.1 in 5 D, about 20 % at phi 0.2 in 4 D), channels an unbounded array
does not have.

The drive G is chosen from the correlation at the target Re_m = 20. With N
spheres in the box V, at steady state the body force on all the fluid (inside
the spheres too: the immersed boundary holds it there) is what the spheres
carry, N F_d = rho G V, and F_d = 3 pi mu D (1 - phi) |W| F(Re_m, phi), so
G = N 3 pi nu D (1 - phi) W F / V with W = Re_m nu / ((1 - phi) D). The Re_m
reached is then the measure of F: a drag above the correlation's gives a
smaller W.

Measured: W, the fluid-phase mean velocity, the volume average over the cells
weighted by 1 - alphaSolid (the library's solid fraction), from the last
written U and alphaSolid (the spheres are at rest: W is the mean slip); a
small random array is not isotropic, so W leans off x by a few degrees (the
table gives the angle) and |W| is used; Re_m = (1 - phi) |W| D / nu; F_d the x
force per sphere, the mean over the spheres and over the last tenth of a
viscous time of ``particles.h5`` (weighted by the step); F = F_d / (3 pi mu D
(1 - phi) |W|) against the correlation at the measured Re_m and phi; and the
momentum balance N F_d / (rho G V) - 1 over the same window.

Steady state: the mean momentum obeys (1 - phi) dW/dt = G - N F_d / (rho V),
so W relaxes at about the rate 1/tau, tau = D^2 / (18 phi F nu) (0.13 D^2/nu
at phi 0.1, 0.04 at phi 0.2; slower where a wide open channel carries much of
the flow: 0.3 D^2/nu measured on phi 0.1, seed 2). The criterion: |W|, from
the fields written every tenth of a viscous time D^2/nu, changes by less than
0.1 % over the last one (a rate of 1 % per viscous time; with the exponential
approach at the measured rates W is then within 0.3 % of its limit, far below
the 10 % the comparison allows). A case runs in parts until it holds, at most
5: the first from rest (1.2 D^2/nu at phi 0.1, 0.5 at phi 0.2) or, at the
finer resolution, mapped (``flow.initial: map``) from the same spheres' steady
flow at the coarser one (0.8 and 0.3 D^2/nu), each further part (0.4 and 0.2)
mapped from the last part's fields. The table gives the parts and the total.

Writes benchmarks/results/tenneti_arrays.csv and .md (with --stretch N:
tenneti_arrays_longN.csv and .md). Runs are resumed: a part whose
summary.json says completed and whose scene is the one this file would write
is not run again (delete benchmarks/runs/tenneti/ to start over).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from workflow.statistics import CaseFields  # noqa: E402 - after the path

RUNS = ROOT / "benchmarks" / "runs" / "tenneti"
RESULTS = ROOT / "benchmarks" / "results"
ENTRAIN = str(ROOT / ".venv" / "bin" / "entrain")

DIAMETER = 0.002  # m
NU = 1.0e-6  # m2/s (water)
RHO = 1000.0  # kg/m3
RE_TARGET = 20.0
BOX_DIAMETERS = {0.1: 5, 0.2: 4}  # cube side in diameters: 24 spheres each
END_TIME_VISCOUS = {0.1: 1.2, 0.2: 0.5}  # run.end_time in D^2/nu from rest (see the docstring)
MAPPED_VISCOUS = {0.1: 0.8, 0.2: 0.3}  # the first part mapped from the coarser resolution
EXTEND_VISCOUS = {0.1: 0.4, 0.2: 0.2}  # each further part, until steady
MAX_PARTS = 5
NICENESS = "10"  # the runs yield to the machine's other work
WRITE_VISCOUS = 0.1  # fields every tenth of a viscous time: W's history
STEADY_CHANGE = 1e-3  # W's relative change over the last write interval, at most
AVERAGE_VISCOUS = 0.1  # the force averaged over the last tenth of a viscous time
COURANT = 0.7  # run.cfl with the adaptive step: the largest cell Courant number aimed at


def viscous_time() -> float:
    return DIAMETER**2 / NU


def tenneti_drag(re_m: float, phi: float) -> float:
    """F(Re_m, phi) of Tenneti, Garg & Subramaniam (2011), mean-pressure-gradient part included."""
    one = 1.0 - phi
    return ((1.0 + 0.15 * re_m**0.687) / one**3 + 5.81 * phi / one**3
            + 0.48 * phi ** (1.0 / 3.0) / one**4 + phi**3 * re_m * (0.95 + 0.61 * phi**3 / one**2))


def sphere_count(phi: float, box: float, diameter: float = DIAMETER, stretch: float = 1.0) -> int:
    """What the random generator places for a target phi: round(phi V / v); the box is
    ``box`` across y and z and ``stretch`` times that along x."""
    return round(phi * box**3 * stretch / (math.pi * diameter**3 / 6.0))


def solid_fraction(count: int, box: float, diameter: float = DIAMETER, stretch: float = 1.0) -> float:
    return count * math.pi * diameter**3 / 6.0 / (box**3 * stretch)


def drive_for(re_m: float, count: int, box: float, diameter: float = DIAMETER, nu: float = NU,
              stretch: float = 1.0) -> float:
    """G (m/s2) that carries ``count`` spheres at Re_m by the correlation: N F_d = rho G V."""
    phi = solid_fraction(count, box, diameter, stretch)
    slip = re_m * nu / ((1.0 - phi) * diameter)
    drag = 3.0 * math.pi * nu * diameter * (1.0 - phi) * slip * tenneti_drag(re_m, phi)  # F_d / rho
    return count * drag / (box**3 * stretch)


def array_scene(name: str, phi_target: float, cells_per_diameter: int, seed: int, *,
                box_diameters: float | None = None, end_time_viscous: float | None = None,
                diameter: float = DIAMETER, nu: float = NU, re_m: float = RE_TARGET,
                write_viscous: float = WRITE_VISCOUS, start_from: Path | None = None,
                stretch: int = 1) -> dict:
    """The raw scene of one case: a periodic cube of fixed random spheres under G along x (or a
    box ``stretch`` times as long along x), from rest, or ``start_from`` an earlier run's last
    fields (mapFieldsPar: the same spheres)."""
    side = (box_diameters or BOX_DIAMETERS[phi_target]) * diameter
    length = side * stretch
    count = sphere_count(phi_target, side, diameter, stretch)
    gradient = drive_for(re_m, count, side, diameter, nu, stretch)
    t_visc = diameter**2 / nu
    end_time = (end_time_viscous or END_TIME_VISCOUS[phi_target]) * t_visc
    cells = round(side / diameter * cells_per_diameter)
    slip = re_m * nu / ((1.0 - solid_fraction(count, side, diameter, stretch)) * diameter)
    first_step = 0.05 * (diameter / cells_per_diameter) / slip  # from rest: small, then adaptive
    return {
        "name": name,
        "description": f"{count} fixed random spheres, phi {phi_target}, periodic box, Re_m {re_m:g} by G",
        "domain": {"min": [0.0, 0.0, 0.0], "max": [length, side, side], "periodic": [True, True, True]},
        "gravity": [0.0, 0.0, 0.0],
        "fluid": {"density": RHO, "kinematic_viscosity": nu},
        "flow": {"drive": {"kind": "pressure_gradient", "gradient": gradient},
                 **({} if start_from is None else
                    {"initial": {"kind": "map", "run": str(start_from), "time": "latest"}})},
        "particles": {
            "defaults": {"diameter": diameter, "density": 2500.0, "fixed": True, "motion": {"kind": "fixed"}},
            "spheres": [{"random": {"box": {"min": [0.0, 0.0, 0.0], "max": [length, side, side]},
                                    "solid_fraction": phi_target, "seed": seed}}],
        },
        "mesh": {"cells": [cells * stretch, cells, cells]},
        "run": {"end_time": end_time, "time_step": first_step, "adaptive_time_step": True,
                "cfl": COURANT, "max_time_step": 40 * first_step,
                "write_interval": write_viscous * t_visc},
    }


# --------------------------------------------------------------------------- measuring a run


def fluid_mean_velocity(fields: CaseFields, time_name: str) -> tuple[np.ndarray, float]:
    """(the fluid-phase mean velocity, the fluid fraction) of one written time: the cells are
    equal cubes, so the volume average over the fluid is sum (1 - a) u / sum (1 - a)."""
    u = fields.read(time_name, "U", 3)
    alpha = fields.read(time_name, "alphaSolid", 1)
    fluid = 1.0 - alpha
    return (fluid[:, None] * u).sum(axis=0) / fluid.sum(), float(fluid.mean())


def open_fraction(positions: np.ndarray, radii: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  samples: int = 200) -> float:
    """The fraction of straight lines along x through the periodic box that miss every sphere.

    A periodic box repeats each line after one box length, so such a line is an unobstructed
    channel for ever; in an unbounded random array it would meet a sphere within a mean free
    path. With N spheres of projected area pi R^2 on the cross-section A, about exp(-N pi R^2/A)
    of the lines are open (0.47 for 24 spheres at phi 0.1 in 5 D, 0.31 at phi 0.2 in 4 D;
    measured 0.43 and 0.17-0.21: spheres that cannot overlap cover the section more evenly)."""
    span = hi - lo
    y = lo[1] + (np.arange(samples) + 0.5) * span[1] / samples
    z = lo[2] + (np.arange(samples) + 0.5) * span[2] / samples
    dy = (y[None, :] - positions[:, 1:2] + span[1] / 2) % span[1] - span[1] / 2  # sphere x sample
    dz = (z[None, :] - positions[:, 2:3] + span[2] / 2) % span[2] - span[2] / 2
    hit = (dy[:, :, None] ** 2 + dz[:, None, :] ** 2) < radii[:, None, None] ** 2
    return float(1.0 - hit.any(axis=0).mean())


@dataclass(frozen=True)
class ArrayResult:
    case: str
    phi_target: float
    cells_per_diameter: int
    seed: int
    spheres: int
    phi: float
    box_diameters: float  # across y and z
    box_length_diameters: float  # along x, the drive
    cells: int
    gradient: float
    steps: int
    sim_time_viscous: float
    fluid_fraction_cells: float  # mean of 1 - alphaSolid: against 1 - phi
    slip_velocity: float  # |W|, m/s
    slip_angle_deg: float  # between W and the drive (x): a small array is not isotropic
    open_fraction: float  # of the straight lines along x that miss every sphere (periodic channels)
    slip_change_last: float  # W's relative change over the last write interval
    steady: bool
    re_m: float
    drag_per_sphere: float  # N
    drag_spread: float  # std over the spheres / mean
    f_measured: float
    f_correlation: float
    f_error: float  # (measured - correlation) / correlation
    momentum_balance: float  # sum F_x / (rho G V) - 1
    cpu_s: float
    wall_s: float
    parts: int = 1  # runs, each mapped from the last, until steady
    start: str = "rest"  # the first part's start: rest, or mapped from a coarser resolution


def measure(run: Path, case: str = "", seed: int = 0, phi_target: float = float("nan"),
            cells_per_diameter: int = 0) -> ArrayResult:
    """The measurements of one completed run directory (see the module docstring)."""
    import h5py
    import yaml

    summary = json.loads((run / "summary.json").read_text())
    scene = yaml.safe_load((run / "scene.yaml").read_text())
    length, side = (scene["domain"]["max"][i] - scene["domain"]["min"][i] for i in (0, 1))
    volume = float(np.prod(np.subtract(scene["domain"]["max"], scene["domain"]["min"])))
    nu, rho = scene["fluid"]["kinematic_viscosity"], scene["fluid"]["density"]
    gradient = scene["flow"]["drive"]["gradient"]
    cells = int(summary["cells"])
    with h5py.File(run / "particles.h5") as h5:
        rows = int(h5.attrs["rows"])
        time = h5["time"][:rows]
        time_step = h5["time_step"][:rows]
        force = h5["particles/hydro_force"][:rows, :, 0]
        radius = h5["particles/radius"][:]
        positions = h5["particles/position"][0]
    diameter = float(2 * radius.min())
    count = force.shape[1]
    t_visc = diameter**2 / nu
    # the mean over the last tenth of a viscous time, weighted by the step (the adaptive run's
    # last step is shortened to land on end_time, and the force answers a change of step)
    window = time >= time[-1] - AVERAGE_VISCOUS * t_visc
    weights = time_step[window] / time_step[window].sum()
    per_sphere = weights @ force[window]
    drag = float(per_sphere.mean())
    phi = float((np.pi * (2 * radius) ** 3 / 6).sum() / volume)
    fields = CaseFields(run / "case", cells)
    times = [name for name, value in fields.times.items() if value > 0]
    slips = [fluid_mean_velocity(fields, name)[0] for name in times[-2:]]
    slip, fluid_fraction = fluid_mean_velocity(fields, times[-1])
    w = float(np.linalg.norm(slip))
    change = (float(np.linalg.norm(slips[-1] - slips[0]) / w) if len(slips) == 2 else float("nan"))
    re_m = (1.0 - phi) * w * diameter / nu
    f_measured = drag / (3.0 * math.pi * rho * nu * diameter * (1.0 - phi) * w)
    f_corr = tenneti_drag(re_m, phi)
    return ArrayResult(
        case=case or run.name, phi_target=phi_target, cells_per_diameter=cells_per_diameter, seed=seed,
        spheres=count, phi=phi, box_diameters=side / diameter,
        box_length_diameters=length / diameter, cells=cells, gradient=gradient,
        steps=int(summary["steps"]), sim_time_viscous=float(summary["sim_time"]) / t_visc,
        fluid_fraction_cells=fluid_fraction, slip_velocity=w,
        slip_angle_deg=float(np.degrees(np.arccos(min(1.0, slip[0] / w)))),
        open_fraction=open_fraction(positions, radius, np.asarray(scene["domain"]["min"], float),
                                    np.asarray(scene["domain"]["max"], float)),
        slip_change_last=change,
        steady=bool(change < STEADY_CHANGE), re_m=re_m, drag_per_sphere=drag,
        drag_spread=float(per_sphere.std() / abs(drag)), f_measured=f_measured, f_correlation=f_corr,
        f_error=(f_measured - f_corr) / f_corr,
        momentum_balance=float(count * drag / (rho * gradient * volume) - 1.0),
        cpu_s=float(summary.get("cpu_s") or float("nan")),
        wall_s=float(summary["wall_s"]["total"]),
    )


# --------------------------------------------------------------------------- the benchmark


def _completed(run: Path) -> bool:
    try:
        return json.loads((run / "summary.json").read_text())["status"] == "completed"
    except (OSError, ValueError, KeyError):
        return False


def _label(phi: float, cpd: int, seed: int, stretch: int = 1) -> str:
    return f"phi{phi:g}-cpd{cpd}-seed{seed}" + (f"-long{stretch}" if stretch > 1 else "")


def _run_part(label: str, raw: dict) -> Path:
    """One ``entrain run`` of ``raw`` in RUNS/label, kept when it completed with the same scene."""
    import yaml

    run, scene_file = RUNS / label, RUNS / f"{label}.yaml"
    text = yaml.safe_dump(raw, sort_keys=False)
    if _completed(run) and scene_file.is_file() and scene_file.read_text() == text:
        print(f"{label}: completed before, kept", flush=True)
        return run
    scene_file.write_text(text)
    command = ["nice", "-n", NICENESS, ENTRAIN, "run", str(scene_file), "--out", str(run), "--overwrite"]
    print(" ".join(command), flush=True)
    subprocess.run(command, check=False, stdout=subprocess.DEVNULL)
    if not _completed(run):
        raise SystemExit(f"{label}: did not complete (see {run}/summary.json)")
    return run


def run_case(phi: float, cpd: int, seed: int, coarser: Path | None = None, stretch: int = 1) -> list[Path]:
    """The parts of one case, run until steady (at most MAX_PARTS): the first from rest, or
    mapped from ``coarser`` (the same spheres' steady flow at a coarser resolution), each
    further one mapped from the last."""
    label = _label(phi, cpd, seed, stretch)
    parts: list[Path] = []
    while len(parts) < MAX_PARTS:
        previous = parts[-1] if parts else coarser
        length = (EXTEND_VISCOUS if parts else MAPPED_VISCOUS if coarser else END_TIME_VISCOUS)[phi]
        raw = array_scene(f"tenneti-{label}", phi, cpd, seed, end_time_viscous=length,
                          start_from=previous, stretch=stretch)
        parts.append(_run_part(f"{label}-part{len(parts) + 1}", raw))
        if measure(parts[-1]).steady:
            break
    return parts


def _parts_on_disk(phi: float, cpd: int, seed: int, stretch: int = 1) -> list[Path]:
    """The completed parts of a case already run, up to the first steady one."""
    parts = []
    for k in range(1, MAX_PARTS + 1):
        run = RUNS / f"{_label(phi, cpd, seed, stretch)}-part{k}"
        if not _completed(run):
            break
        parts.append(run)
        if measure(run).steady:
            break
    return parts


def measure_case(parts: list[Path], phi: float, cpd: int, seed: int, stretch: int = 1) -> ArrayResult:
    """The last part's measurements, with the steps, time and cost of all the parts."""
    import yaml

    last = measure(parts[-1], _label(phi, cpd, seed, stretch), seed, phi, cpd)
    summaries = [json.loads((p / "summary.json").read_text()) for p in parts]
    first = yaml.safe_load((parts[0] / "scene.yaml").read_text())["flow"]["initial"]
    start = "rest" if first["kind"] == "rest" else "mapped from " + Path(first["run"]).name.split("-")[1]
    t_visc = float(summaries[-1]["sim_time"]) / last.sim_time_viscous  # D^2/nu of the run
    return replace(last, steps=sum(int(s["steps"]) for s in summaries),
                   sim_time_viscous=sum(float(s["sim_time"]) for s in summaries) / t_visc,
                   cpu_s=sum(float(s["cpu_s"]) for s in summaries),
                   wall_s=sum(float(s["wall_s"]["total"]) for s in summaries), parts=len(parts), start=start)


def write_results(results: list[ArrayResult], stem: str = "tenneti_arrays") -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    rows = [asdict(r) for r in results]
    with open(RESULTS / f"{stem}.csv", "w", newline="") as out:
        writer = csv.DictWriter(out, fieldnames=list(rows[0]))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    lines = [
        "# Drag in fixed random arrays of spheres (Tenneti et al. 2011)",
        "",
        "`.venv/bin/python benchmarks/tenneti_arrays.py` (module docstring: scenes, criteria).",
        "",
        "| case | spheres | phi | cells/D | cells | steps | t / (D^2/nu) | W change, last 0.1 | Re_m "
        "| F measured | F correlation | error | sum F / (rho G V) - 1 | spread over spheres | W off x "
        "| open lines | parts (start) | CPU s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r.case} | {r.spheres} | {r.phi:.4f} | {r.cells_per_diameter} | {r.cells} | {r.steps} "
            f"| {r.sim_time_viscous:.2f} | {100 * r.slip_change_last:.3f} %{'' if r.steady else ' (not steady)'} "
            f"| {r.re_m:.2f} | {r.f_measured:.3f} | {r.f_correlation:.3f} | {100 * r.f_error:+.1f} % "
            f"| {100 * r.momentum_balance:+.2f} % | {100 * r.drag_spread:.0f} % | {r.slip_angle_deg:.1f} deg "
            f"| {100 * r.open_fraction:.0f} % | {r.parts} ({r.start}) | {r.cpu_s:.0f} |")
    groups: dict[tuple[float, int], list[ArrayResult]] = {}
    for r in results:
        groups.setdefault((r.phi_target, r.cells_per_diameter), []).append(r)
    lines += ["", "Mean over the seeds:", "",
              "| phi | cells/D | seeds | Re_m | F measured | F correlation | error | seed scatter of F |",
              "|---|---|---|---|---|---|---|---|"]
    for (phi, cpd), group in sorted(groups.items()):
        f = np.array([r.f_measured for r in group])
        corr = np.array([r.f_correlation for r in group])
        scatter = f"{100 * (f.max() - f.min()) / f.mean():.1f} %" if len(group) > 1 else "-"
        lines.append(f"| {phi:g} | {cpd} | {len(group)} | {np.mean([r.re_m for r in group]):.2f} "
                     f"| {f.mean():.3f} | {corr.mean():.3f} | {100 * (f.mean() / corr.mean() - 1):+.1f} % "
                     f"| {scatter} |")
    (RESULTS / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--phi", nargs="+", type=float, choices=sorted(BOX_DIAMETERS), default=[0.1, 0.2])
    parser.add_argument("--cells-per-diameter", nargs="+", type=int, default=[6, 8])
    parser.add_argument("--seeds", nargs="+", type=int, default=[1, 2])
    parser.add_argument("--stretch", type=int, default=1,
                        help="the box this many times as long along x (the drive): fewer open lines")
    parser.add_argument("--analyse-only", action="store_true")
    args = parser.parse_args()
    for key, values, low in (("--cells-per-diameter", args.cells_per_diameter, 6), ("--stretch", [args.stretch], 1),
                             ("--seeds", args.seeds, 0)):
        bad = [v for v in values if v < low]
        if bad:
            sys.exit(print(f"{key}: got {bad[0]}; accepted: integers from {low}", file=sys.stderr) or 2)
    RUNS.mkdir(parents=True, exist_ok=True)
    results = []
    for phi in args.phi:
        for seed in args.seeds:
            coarser = None
            for cpd in sorted(args.cells_per_diameter):
                parts = (_parts_on_disk(phi, cpd, seed, args.stretch) if args.analyse_only
                         else run_case(phi, cpd, seed, coarser, args.stretch))
                if parts:
                    results.append(measure_case(parts, phi, cpd, seed, args.stretch))
                    coarser = parts[-1] if results[-1].steady else None
    if results:
        write_results(results, "tenneti_arrays" + (f"_long{args.stretch}" if args.stretch > 1 else ""))


if __name__ == "__main__":
    main()
