"""Accuracy against cost for every numerical choice, and where the method fails.

    .venv/bin/python benchmarks/accuracy.py [--jobs 2] [--only NAME ...] [--from-tables]

Each family is one ``entrain sweep`` (benchmarks/_sweeps.py: resumable; its
table in benchmarks/results/sweeps/NAME.csv, its chart in
docs/figures/sweeps/NAME.png). Then it draws

    docs/figures/accuracy_re20.png      fixed sphere Re 20: error against CPU s, every family
    docs/figures/accuracy_e4.png        ten Cate E4: u(t) L2 error against CPU s, every family
    docs/figures/accuracy_e1.png, accuracy_re100.png   the same for E1 and the fixed sphere at Re 100
    docs/figures/stability_map.png      settling / rising sphere: status by density ratio and variant

and writes benchmarks/results/stability_map.csv (and added_mass.csv when
that family ran). The charts always show every family: those not run now
(``--only``, ``--from-tables``) come from their committed tables.
docs/accuracy.md quotes them.
"""

from __future__ import annotations

import argparse
import sys

import h5py

from _sweeps import FIGURES, RESULTS, read_rows, run_dir, sweeps, write_csv

RE20 = ["mesh.cells_per_diameter=8", "run.end_time=1.0"]
E4_6 = ["mesh.cells_per_diameter=6"]

# Density ratios of the stability map, in ten Cate's E4 fluid (960 kg/m3), the
# sphere released mid-column (rising ones have room to rise, settling ones to
# settle), at 6 cells per diameter, with two fluid steps: 5 ms (E4's own; 80
# steps, 0.4 s) and 2 ms (75 steps, 0.15 s: the Courant number stays below 0.5
# for the heaviest, which reaches about 0.6 m/s).
FLUID_DENSITY = 960.0
DENSITY_RATIOS = (2.65, 1.5, 1.16, 1.05, 0.5)
STABILITY = {
    "stability-dt5ms": ["mesh.cells_per_diameter=6", "run.end_time=0.4", "particles.spheres.0.position=[0,0,0.07]"],
    "stability-dt2ms": ["mesh.cells_per_diameter=6", "run.end_time=0.15", "run.time_step=0.002",
                        "particles.spheres.0.position=[0,0,0.08]"],
}
STABILITY_PARAMS = {
    "particles.defaults.density": [round(r * FLUID_DENSITY, 3) for r in DENSITY_RATIOS],
    "ibm.internal_fluid": ["eulerian", "rigid"],
    "ibm.forcing_iterations": [1, 3],
}

FAMILIES: dict[str, tuple[str, dict, list[str]]] = {
    # name: (scene, {key: values}, fixed settings)
    "resolution-re20": ("fixed-sphere-re20", {"mesh.cells_per_diameter": [6, 8, 12]}, ["run.end_time=1.0"]),
    "forcing-re20": ("fixed-sphere-re20", {"ibm.forcing_iterations": [1, 2, 3, 5]}, RE20),
    "cfl-re20": ("fixed-sphere-re20", {"run.cfl": [0.1, 0.2, 0.4, 0.8]}, RE20),
    "retraction-re20": ("fixed-sphere-re20", {"ibm.retraction": [0.3, 0.4, 0.5]}, RE20),
    "kernel-re20": ("fixed-sphere-re20", {"ibm.kernel": ["roma3", "peskin4"]}, RE20),
    "forcing-re100": ("fixed-sphere-re100", {"ibm.forcing_iterations": [1, 3]},
                      ["mesh.cells_per_diameter=8", "run.end_time=2.0"]),
    "forcing-e4": ("tencate-e4", {"ibm.forcing_iterations": [1, 2, 3, 5]}, E4_6),
    "forcing-e1": ("tencate-e1", {"ibm.forcing_iterations": [1, 3]}, ["mesh.cells_per_diameter=6"]),
    # E1 at 6 cells/D: Courant number 0.14 at the measured peak with its 0.01 s, 0.29 with 0.02
    "timestep-e1": ("tencate-e1", {"run.time_step": [0.005, 0.02]}, ["mesh.cells_per_diameter=6"]),
    # time steps 0.002-0.016 s: Courant numbers 0.1-0.8 at the measured peak speed
    "timestep-e4": ("tencate-e4", {"run.time_step": [0.002, 0.004, 0.008, 0.016]}, E4_6),
    # at least 5: the contact time 0.02 s over 20 DEM steps, in a 0.005 s fluid step
    "substeps-e4": ("tencate-e4", {"dem.substeps": [5, 10, 20]}, E4_6),
    "transport-e4": ("tencate-e4", {"coupling.transport": ["socket", "file"]}, E4_6),
    "retraction-e4": ("tencate-e4", {"ibm.retraction": [0.3, 0.4, 0.5]}, ["mesh.cells_per_diameter=8"]),
    "torque-rotating": ("rotating-sphere", {"mesh.cells_per_diameter": [8, 12, 16]}, []),
    # PISO correctors against the viscous number nu dt / h^2 (7.2 at 12, 12.8 at 16 cells/D;
    # 2.46 for E1 at 12): what solver.n_correctors: auto is based on
    "correctors-rotating": ("rotating-sphere", {"mesh.cells_per_diameter": [12, 16],
                                                "solver.n_correctors": [2, 3, 4]}, []),
    # the consistent formulation where two correctors diverge (7.2 at 12 cells/D)
    "consistent-rotating": ("rotating-sphere", {"solver.consistent": [True], "solver.n_correctors": [1, 2, 3]},
                            ["mesh.cells_per_diameter=12"]),
    "correctors-e1": ("tencate-e1", {"solver.n_correctors": [2, 3]},
                      ["mesh.cells_per_diameter=12", "run.end_time=0.5"]),
    # released from rest, rho_p / rho_f = 2, nu = 1e-6 (small history force), a 4 D box
    "added-mass": (
        "tests/data/scenes/settling-sphere.yaml",
        {"mesh.cells_per_diameter": [8, 12, 16], "ibm.internal_fluid": ["eulerian", "rigid"]},
        ["fluid.kinematic_viscosity=1e-6", "domain.min=[-0.02,-0.02,-0.02]", "domain.max=[0.02,0.02,0.02]"],
    ),
    **{name: ("tencate-e4", STABILITY_PARAMS, fixed) for name, fixed in STABILITY.items()},
}


# Resolution sweeps run by benchmarks/tencate_settling.py and drag_convergence.py
RESOLUTION_SWEEPS = {"-e4": "tencate-e4", "-e1": "tencate-e1", "-re100": "drag-re100"}


def _plot_families(results: dict[str, list[dict]], prefix: str, path_name: str, title: str, ylabel: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5))
    families = {name: (rows, next(iter(FAMILIES[name][1]))) for name, rows in results.items()}
    # the resolution sweeps of the other benchmarks, from their tables
    resolution = RESOLUTION_SWEEPS.get(prefix)
    if resolution and (RESULTS / "sweeps" / f"{resolution}.csv").is_file():
        families[f"resolution{prefix}"] = (read_rows(RESULTS / "sweeps" / f"{resolution}.csv"),
                                          "mesh.cells_per_diameter")
    for name, (rows, param) in families.items():
        if not name.endswith(prefix) or name.startswith(("stability", "correctors", "consistent")):
            continue
        done = [r for r in rows if r["status"] == "completed" and r.get("error")]
        if not done:
            continue
        x, y = [r["cpu_s"] for r in done], [r["error"] * 100 for r in done]
        line, = ax.loglog(x, y, "o-", label=name.removesuffix(prefix).rstrip("-"))
        for r, xi, yi in zip(done, x, y):
            ax.annotate(f"{param.rsplit('.', 1)[-1]}={r[param]}", (xi, yi), textcoords="offset points",
                        xytext=(4, 3), fontsize=6, color=line.get_color())
    ax.set_xlabel("CPU time of the run, s (serial pimpleFoam + DEM)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(FIGURES / path_name, dpi=120)
    plt.close(fig)


def _stability_map(results: dict[str, list[dict]]) -> None:
    """stability_map.csv and .png: status by density ratio and variant, one panel per fluid step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = []
    for name in STABILITY:
        for r in results.get(name, []):
            table.append({
                "sweep": name,
                "density_ratio": round(r["particles.defaults.density"] / FLUID_DENSITY, 3),
                "internal_fluid": r["ibm.internal_fluid"],
                "forcing_iterations": r["ibm.forcing_iterations"],
                "status": r["status"],
                "steps": r["steps"],
                "peak_speed": r["value"],
                "reason": r["reason"],
            })
    if not table:
        return
    write_csv(RESULTS / "stability_map.csv", table)
    variants = sorted({(t["internal_fluid"], t["forcing_iterations"]) for t in table})
    colour = {"completed": "tab:green", "unstable": "tab:red", "failed": "tab:grey"}
    panels = [name for name in STABILITY if any(t["sweep"] == name for t in table)]
    fig, axes = plt.subplots(1, len(panels), figsize=(6.2 * len(panels), 3.6), squeeze=False)
    for ax, name in zip(axes[0], panels):
        for j, variant in enumerate(variants):
            for i, ratio in enumerate(DENSITY_RATIOS):
                cell = next((t for t in table if t["sweep"] == name and t["density_ratio"] == round(ratio, 3)
                             and (t["internal_fluid"], t["forcing_iterations"]) == variant), None)
                if cell is None:
                    continue
                ax.scatter(i, j, s=500, color=colour.get(cell["status"], "k"), marker="s")
                ax.annotate(cell["status"][0].upper(), (i, j), ha="center", va="center", color="white")
        ax.set_xticks(range(len(DENSITY_RATIOS)), [str(r) for r in DENSITY_RATIOS])
        ax.set_yticks(range(len(variants)),
                      [f"{k} interior, {n} iteration{'s' if n > 1 else ''}" for k, n in variants])
        ax.set_xlabel("density ratio rho_p / rho_f")
        ax.set_title(f"{name}: C completed, U unstable, F failed", fontsize=9)
        ax.set_xlim(-0.6, len(DENSITY_RATIOS) - 0.4)
        ax.set_ylim(-0.6, len(variants) - 0.4)
    fig.tight_layout()
    fig.savefig(FIGURES / "stability_map.png", dpi=120)
    plt.close(fig)


def _added_mass(rows: list[dict]) -> None:
    """Effective added-mass coefficient C.

    From the acceleration between row 3 (t(4)) and the last row (t(10)),
    against (rho_p - rho_f) g / (rho_p + C rho_f).
    """
    table = []
    for r in rows:
        if r["status"] != "completed":
            continue
        with h5py.File(run_dir("added-mass", r) / "particles.h5") as f:
            t, uz = f["time"][:], f["particles/velocity"][:, 0, 2]
        acceleration = -(uz[-1] - uz[3]) / (t[-1] - t[3])
        # rho_p = 2000, rho_f = 1000: a = 1000 g / (2000 + 1000 C)
        coefficient = (1000.0 * 9.81 / acceleration - 2000.0) / 1000.0
        table.append({
            "cells_per_diameter": r["mesh.cells_per_diameter"],
            "internal_fluid": r["ibm.internal_fluid"],
            "acceleration": round(acceleration, 4),
            "reference_acceleration": round(1000.0 * 9.81 / 2500.0, 4),
            "effective_added_mass": round(coefficient, 3),
        })
    write_csv(RESULTS / "added_mass.csv", table)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2, help="sweeps at once (one core each)")
    parser.add_argument("--only", nargs="+", choices=sorted(FAMILIES), help="run only these families")
    parser.add_argument("--from-tables", action="store_true",
                        help="run nothing: redraw the charts from benchmarks/results/sweeps/*.csv")
    args = parser.parse_args()
    ran = {} if args.from_tables else sweeps(
        [(name, *FAMILIES[name]) for name in args.only or FAMILIES], args.jobs)
    # the charts show every family: those not run now from their committed tables
    tables = {name: RESULTS / "sweeps" / f"{name}.csv" for name in FAMILIES}
    results = {name: ran[name] if name in ran else read_rows(table)
               for name, table in tables.items() if name in ran or table.is_file()}
    _plot_families(results, "-re20", "accuracy_re20.png", "Fixed sphere, Re 20: every choice",
                   "|Cd - Cd_CGW| / Cd_CGW, %")
    _plot_families(results, "-e4", "accuracy_e4.png", "ten Cate E4: every choice", "u(t) L2 error, %")
    _plot_families(results, "-e1", "accuracy_e1.png", "ten Cate E1: every choice", "u(t) L2 error, %")
    _plot_families(results, "-re100", "accuracy_re100.png", "Fixed sphere, Re 100: every choice",
                   "|Cd - Cd_CGW| / Cd_CGW, %")
    _stability_map(results)
    if "added-mass" in ran:  # it reads the runs' particles.h5
        _added_mass(ran["added-mass"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
