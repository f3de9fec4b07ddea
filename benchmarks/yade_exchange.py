"""The YADE side of one exchange (states out, forces in) against the number of spheres.

    .venv/bin/python benchmarks/yade_exchange.py [--sizes 1 100 1000 6355 20000] [--repeat 30]

For each N a fresh ``/usr/bin/python3`` with YADE (this file, ``--inner N``)
builds N free spheres on a lattice in a closed box with the client's own
``entrain_dem.DemScene`` and times, ``repeat`` times each (median and best):

- ``states``: ``DemScene.states()`` and ``encode_states`` (the STATES payload);
- ``forces``: ``decode`` of a FORCES message into ``HydroForces`` (as the client does), the id check, ``DemScene.hold``;
- the options measured against them: the per-body Python loop reading
  ``O.bodies[i].state`` (pos, vel, angVel), the per-body ``for`` loop of
  ``setPermF``/``setPermT``, and one DEM step (``O.step()``, no contacts) for scale.

Rows at N = 6355 with 1/3 (the study's fixed bottom layer) and 5/6 of the spheres fixed show the cost following the
free spheres. The budget (issue 11): at most 5 ms for states + forces at 6355.
The socket transfer and the DEM steps are not part of it.

    benchmarks/results/yade_exchange.csv   one row per N: milliseconds
    benchmarks/results/yade_exchange.md    the table, and the budget's verdict
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TABLE = ROOT / "benchmarks" / "results" / "yade_exchange.csv"
REPORT = ROOT / "benchmarks" / "results" / "yade_exchange.md"
YADE_PYTHON = "/usr/bin/python3"
YADE_MODULES = "/usr/lib/x86_64-linux-gnu/yade-double/py"
SIZES = (1, 100, 1000, 6355, 20000)
BUDGET_MS, BUDGET_N = 5.0, 6355
FIELDS = ["n", "fixed", "states_ms", "forces_ms", "exchange_ms", "exchange_best_ms", "exchange_wall_ms",
          "loop_states_ms", "loop_forces_ms", "dem_step_ms"]


def _spec(n: int, fixed_fraction: float) -> dict:
    """A closed box holding n spheres of 10 mm on a lattice 11 mm apart (no contacts)."""
    import numpy as np

    side = math.ceil(n ** (1 / 3))
    grid = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)[:n]
    position = (grid + 0.5) * 0.011
    length = side * 0.011
    walls = [{"face": f"{'xyz'[a]}-{f}", "axis": a, "sense": s, "position": p,
              "bound_min": [0.0 if b != a else p for b in range(3)],
              "bound_max": [length if b != a else p for b in range(3)]}
             for a in range(3) for f, p, s in (("min", 0.0, 1), ("max", length, -1))]
    fixed = np.arange(n) < round(fixed_fraction * n)
    return {
        "gravity": [0.0, 0.0, -9.81], "fluid_density": 1000.0, "fluid_time_step": 5e-4,
        "dem_time_step": 5e-5, "substeps": 10, "frame_origin": [0.0, 0.0, 0.0], "periodic_cell": None,
        "materials": [{"model": "linear", "contact_time": 1e-3, "restitution": 0.9, "friction": 0.4,
                       "young_modulus": None, "poisson_ratio": None}],
        "wall_material": 0, "walls": walls,
        "spheres": {"count": n, "id": (np.arange(n) * 3 + 5).tolist(), "position": position.tolist(),
                    "radius": [0.005] * n, "density": [2500.0] * n, "fixed": fixed.tolist(),
                    "material": [0] * n, "velocity": np.zeros((n, 3)).tolist(),
                    "angular_velocity": np.zeros((n, 3)).tolist()},
    }


def _timed(action, repeat: int, wall: list | None = None) -> list[float]:
    """CPU milliseconds of this thread per call (the machine is shared: wall time counts the
    other jobs' turns too); the wall milliseconds go to ``wall`` when given."""
    times = []
    for _ in range(repeat):
        started, started_wall = time.thread_time(), time.perf_counter()
        action()
        times.append(1e3 * (time.thread_time() - started))
        if wall is not None:
            wall.append(1e3 * (time.perf_counter() - started_wall))
    return times


def inner(n: int, fixed_fraction: float, repeat: int) -> dict:
    """Runs under /usr/bin/python3 with YADE: the timings of one N, as a dict."""
    sys.path[:0] = [str(ROOT), str(ROOT / "yade_scripts")]
    import numpy as np
    from entrain_dem import DemScene

    from workflow.exchange import FORCE_DTYPE as FORCE_RECORD
    from workflow.exchange import HydroForces, decode, encode_forces, encode_state_records

    dem = DemScene(_spec(n, fixed_fraction), YADE_MODULES)
    O = dem.O
    rng = np.random.default_rng(1)
    forces = np.zeros(n, FORCE_RECORD)
    forces["id"] = dem.ids
    forces["hydro_force"] = 1e-6 * rng.standard_normal((n, 3))
    forces["hydro_torque"] = 1e-9 * rng.standard_normal((n, 3))
    message = encode_forces(1, 5e-4, HydroForces(forces["id"], forces["hydro_force"], forces["hydro_torque"],
                                                 forces["slip_rms"], forces["probe_velocity"]))

    def states_out():
        encode_state_records(1, 5e-4, dem.states())

    def forces_in():  # what the client does with a FORCES message (entrain_yade_client.exchange)
        received = decode(message).forces
        if not np.array_equal(received.id, dem.ids):
            raise RuntimeError("ids")
        dem.hold(received.force, received.torque)

    states_out(), forces_in(), O.step()  # warm
    wall_states, wall_forces = [], []
    states, held = _timed(states_out, repeat, wall_states), _timed(forces_in, repeat, wall_forces)
    exchange = [a + b for a, b in zip(states, held)]
    exchange_wall = [a + b for a, b in zip(wall_states, wall_forces)]

    bodies = [O.bodies[k] for k in range(n)]

    def loop_states():
        values = np.empty((n, 9))
        for k, body in enumerate(bodies):
            state = body.state
            values[k, 0:3], values[k, 3:6], values[k, 6:9] = state.pos, state.vel, state.angVel

    def loop_forces():
        set_force, set_torque = O.forces.setPermF, O.forces.setPermT
        for k, f, t in zip(range(n), forces["hydro_force"].tolist(), forces["hydro_torque"].tolist()):
            set_force(k, f)
            set_torque(k, t)

    few = max(3, repeat // 10)
    return {
        "n": n, "fixed": int(round(fixed_fraction * n)),
        "states_ms": statistics.median(states), "forces_ms": statistics.median(held),
        "exchange_ms": statistics.median(exchange), "exchange_best_ms": min(exchange),
        "exchange_wall_ms": statistics.median(exchange_wall),
        "loop_states_ms": statistics.median(_timed(loop_states, few)),
        "loop_forces_ms": statistics.median(_timed(loop_forces, few)),
        "dem_step_ms": statistics.median(_timed(O.step, few)),
    }


def write_report(rows: list[dict]) -> None:
    TABLE.parent.mkdir(parents=True, exist_ok=True)
    with TABLE.open("w", newline="") as out:
        writer = csv.DictWriter(out, FIELDS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in row.items()})
    at = [r for r in rows if r["n"] == BUDGET_N and r["fixed"] == 0]
    verdict = (f"**{'within' if at[0]['exchange_ms'] <= BUDGET_MS else 'over'} the budget**: "
               f"{at[0]['exchange_ms']:.2f} ms CPU (median; best {at[0]['exchange_best_ms']:.2f} ms) at "
               f"N = {BUDGET_N}, all free, against {BUDGET_MS:g} ms") if at else "N = 6355 not measured"
    third = [r for r in rows if r["n"] == BUDGET_N and r["fixed"] == round(BUDGET_N / 3)]
    if third:
        verdict += (f"; with the study's fixed third {'within' if third[0]['exchange_ms'] <= BUDGET_MS else 'over'}"
                    f" ({third[0]['exchange_ms']:.2f} ms)")
    lines = [
        "# YADE side of one exchange (states out, forces in)",
        "",
        "`benchmarks/yade_exchange.py` (Debian's YADE 2023.02a under /usr/bin/python3, one thread; the",
        "machine shared with other jobs). CPU milliseconds of the thread, median of the repeats (`best`:",
        "the least; `wall`: the wall-clock median, which counts the other jobs' turns). `states`: `DemScene.states()`",
        "(`Subdomain.getStateValuesFromIds` of the free spheres into numpy) + `encode_states`; `forces`:",
        "`decode` of the FORCES message into `HydroForces` + id check + `DemScene.hold` (`setPermF`/`setPermT`",
        "mapped over the free spheres). Rows with fixed spheres: 1/3 fixed is the study's bed (Ji et al. 2013",
        "fix the spheres with centres below 0.1 d: the lowest of a bed's three layers), 5/6 a deeper fixed bed.",
        "`loop …`: the per-body Python loops they replace; `DEM step`: one `O.step()`, no contacts.",
        "",
        verdict + ".",
        "",
        "| N | fixed | states | forces | exchange | best | wall | loop states | loop forces | DEM step |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(f"| {r['n']} | {r['fixed']} | {r['states_ms']:.3f} | {r['forces_ms']:.3f} | "
                     f"{r['exchange_ms']:.3f} | {r['exchange_best_ms']:.3f} | {r['exchange_wall_ms']:.3f} | "
                     f"{r['loop_states_ms']:.2f} | "
                     f"{r['loop_forces_ms']:.2f} | {r['dem_step_ms']:.2f} |")
    REPORT.write_text("\n".join(lines) + "\n", encoding="utf-8")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    parser.add_argument("--repeat", type=int, default=30)
    parser.add_argument("--inner", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--fixed-fraction", type=float, default=0.0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.inner is not None:
        print(json.dumps(inner(args.inner, args.fixed_fraction, args.repeat)))
        return 0
    runs = [(n, 0.0) for n in args.sizes] + ([(BUDGET_N, 1 / 3), (BUDGET_N, 5 / 6)] if BUDGET_N in args.sizes else [])
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["OMP_NUM_THREADS"] = "1"  # as the adapter starts the client
    rows = []
    for n, fraction in runs:
        result = subprocess.run(
            [YADE_PYTHON, __file__, "--inner", str(n), "--fixed-fraction", str(fraction),
             "--repeat", str(args.repeat)],
            capture_output=True, text=True, env=env,
        )
        if result.returncode != 0:
            print(result.stderr, file=sys.stderr)
            return 1
        rows.append(json.loads(result.stdout.strip().splitlines()[-1]))
        print(f"N = {n} ({rows[-1]['fixed']} fixed): exchange {rows[-1]['exchange_ms']:.3f} ms", flush=True)
    write_report(rows)
    print(f"wrote {TABLE} and {REPORT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
