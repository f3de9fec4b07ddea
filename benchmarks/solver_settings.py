"""The fluid solver's settings charted as error against CPU: what the defaults rest on.

    .venv/bin/python benchmarks/solver_settings.py [--jobs 2] [--only NAME ...] [--from-tables]

Every family varies one setting (or one pair) of ``solver.*`` or the time
stepping from today's defaults, on the scenes issue 10 names: the fixed
sphere at Re 20 and Re 100 at 12 cells per diameter, ten Cate's E4 and E1 at
8, the rotating sphere at its default 8. Each family is an ``entrain sweep``
(benchmarks/_sweeps.py: resumable), its table
``benchmarks/results/sweeps/NAME.csv``; one chart per scene,
``docs/figures/solver_SCENE.png``, shows every family of that scene. The
default of each setting is one of the values, so each family's default point
is the same run setting for setting (it runs again in each family: the spread
of those points is the machine's noise). docs/accuracy.md ("Solver settings")
quotes the tables.
"""

from __future__ import annotations

import argparse
import sys

from _sweeps import FIGURES, RESULTS, read_rows, sweeps

SCENES = {
    # label: (scene, fixed settings, what the error is)
    "re20": ("fixed-sphere-re20", ["mesh.cells_per_diameter=12"], "|Cd - Cd_CGW| / Cd_CGW, %"),
    "re100": ("fixed-sphere-re100", ["mesh.cells_per_diameter=12"], "|Cd - Cd_CGW| / Cd_CGW, %"),
    "e4": ("tencate-e4", ["mesh.cells_per_diameter=8"], "u(t) L2 error, %"),
    "e1": ("tencate-e1", ["mesh.cells_per_diameter=8"], "u(t) L2 error, %"),
    "rotating": ("rotating-sphere", [], "|T - 8 pi mu R^3 omega| / (8 pi mu R^3 omega), %"),
}

# family: ({key: values}, scenes it runs on)
SETTINGS = {
    "pfinal": ({"solver.pressure.final_relative_tolerance": [0, 0.01, 0.05]}, SCENES),
    "pabs": ({"solver.pressure.tolerance": [1e-8, 1e-6]}, ("e4", "e1", "re100")),
    "urel": ({"solver.velocity.relative_tolerance": [0, 0.1], "solver.velocity.final_relative_tolerance": [0, 0.01]},
             ("e4",)),
    "usolver": ({"solver.velocity.solver": ["smoothSolver", "PBiCGStab"]}, ("e1", "rotating")),
    "ucap": ({"solver.velocity.max_iterations": [5, 50]}, ("e1", "rotating")),
    "gamg": ({"solver.pressure.smoother": ["GaussSeidel", "DICGaussSeidel"],
              "solver.pressure.n_cells_coarsest": [10, 200]}, ("e4",)),
    "pcg": ({"solver.pressure.solver": ["PCG"], "solver.pressure.preconditioner": ["DIC", "GAMG"]}, ("e4",)),
    "outer": ({"solver.n_outer_correctors": [1, 2]}, SCENES),
    "piso": ({"solver.n_correctors": [1, 2]}, ("e4",)),
    "adaptive": ({"run.adaptive_time_step": [False, True]}, ("e4", "e1")),
    # without the momentum predictor the PISO correctors start from the old velocity
    "predictor": ({"solver.momentum_predictor": [True, False]}, ("e4",)),
    # PIMPLE's consistent formulation (SIMPLEC's rAtU) against more PISO correctors
    "consistent": ({"solver.consistent": [False, True], "solver.n_correctors": ["auto", 1]}, ("e1", "rotating")),
    # the far field's growth ratio: fewer cells outside the uniform box
    "expansion": ({"mesh.max_expansion": [1.2, 1.3]}, ("e4", "re20")),
    # the far field from blockMesh cells of 2 h, the uniform box split by refineHexMesh
    "levels": ({"mesh.refinement_levels": [0, 1]}, ("e4", "e1", "re20", "re100")),
    # the fixed spheres step adaptively by default: the target Courant number
    "courant": ({"run.cfl": [0.5, 0.7, 0.9]}, ("re20",)),
    # the cheap settings of the families above together, with one and two PISO correctors
    "lean": ({"solver.pressure.final_relative_tolerance": [0.05], "solver.pressure.n_cells_coarsest": [200],
              "solver.n_correctors": [1, 2]}, ("e4", "e1", "re20", "re100")),
}

FAMILIES = {
    f"solver-{family}-{label}": (SCENES[label][0], params, SCENES[label][1])
    for family, (params, labels) in SETTINGS.items()
    for label in labels
}


def _plot(results: dict[str, list[dict]], label: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5))
    for name, rows in results.items():
        if not name.endswith(f"-{label}"):
            continue
        params = list(FAMILIES[name][1])
        done = [r for r in rows if r["status"] == "completed" and r.get("error") is not None]
        if not done:
            continue
        x, y = [r["cpu_s"] for r in done], [abs(r["error"]) * 100 for r in done]
        family = name.removeprefix("solver-").removesuffix(f"-{label}")
        line, = ax.loglog(x, y, "o", label=family)
        for r, xi, yi in zip(done, x, y):
            text = ",".join(f"{r[p]}" for p in params)
            ax.annotate(text, (xi, yi), textcoords="offset points", xytext=(4, 3), fontsize=6,
                        color=line.get_color())
        for r in rows:
            if r["status"] != "completed":
                ax.annotate(f"{family}: {r['status']}", (min(x), min(y)), fontsize=6, color="red")
    scene, fixed, ylabel = SCENES[label]
    ax.set_xlabel("CPU time of the run, s (serial pimpleFoam + DEM)")
    ax.set_ylabel(ylabel)
    ax.set_title(f"{scene} {' '.join(fixed)}: solver settings", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(FIGURES / f"solver_{label}.png", dpi=120)
    plt.close(fig)


def _markdown(results: dict[str, list[dict]]) -> str:
    """One table of every family that ran: setting, status, error, CPU s and its split."""
    lines = ["# Solver settings: error against CPU (`.venv/bin/python benchmarks/solver_settings.py`)", "",
             "Each row one run; defaults elsewhere. CPU s of the whole run; pressure / velocity: the",
             "linear solves (OpenFOAM's profiling, wall s), IBM: the library's own parts (wall s).", "",
             "| family | scene | setting | status | error | CPU s | pressure s | velocity s | IBM s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, rows in results.items():
        scene, params = FAMILIES[name][0], list(FAMILIES[name][1])
        family = name.removeprefix("solver-").rsplit("-", 1)[0]
        for r in rows:
            setting = ", ".join(f"{p.removeprefix('solver.')}={r[p]}" for p in params)
            error = "" if r.get("error") is None else f"{100 * abs(r['error']):.2f} %"
            lines.append(f"| {family} | {scene} | {setting} | {r['status']} | {error} | {r['cpu_s']} | "
                         f"{r.get('pressure_s', '')} | {r.get('velocity_s', '')} | {r.get('ibm_s', '')} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2, help="sweeps at once (one core each)")
    parser.add_argument("--only", nargs="+", choices=sorted(FAMILIES), help="run only these families")
    parser.add_argument("--from-tables", action="store_true", help="run nothing: redraw from the tables")
    args = parser.parse_args()
    ran = {} if args.from_tables else sweeps([(name, *FAMILIES[name]) for name in args.only or FAMILIES],
                                             args.jobs)
    tables = {name: RESULTS / "sweeps" / f"{name}.csv" for name in FAMILIES}
    results = {name: ran[name] if name in ran else read_rows(table)
               for name, table in tables.items() if name in ran or table.is_file()}
    for label in SCENES:
        _plot(results, label)
    (RESULTS / "solver_settings.md").write_text(_markdown(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
