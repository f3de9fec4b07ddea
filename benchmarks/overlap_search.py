"""The overlap search and the random source at scale: CPU time and peak memory (issue 22).

    .venv/bin/python benchmarks/overlap_search.py [--sizes 1000 10000 100000 200000] [--no-reach] [--no-cost]
        [--random-sizes 2000 20000 200000] [--against REV]

1. ``check_overlap`` (workflow/scene/checks.py, the search of
   workflow/scene/neighbours.py) on N spheres at spreads d_max / d_min of 1,
   10 and 40 (a cubic lattice of pitch d_max, diameters log-uniform in the
   range: no two overlap, every size class populated), on one 20 mm sphere
   among N - 1 of 0.5 mm (a lattice of pitch 0.6 mm), and on N identical
   spheres (every pair overlapping: refused at the first chunk);
2. the random source (``random_spheres``): the largest solid fraction it
   reaches, on a grid of 0.01, for three seeds, monodisperse and with a decade
   of diameters, in a closed and a periodic box 15 (largest) diameters wide;
3. the random source's cost at φ 0.3 (``--random-sizes``, default 2 000,
   20 000 and 200 000 spheres of 1 mm in a periodic cube): what `entrain
   check` spends placing them (the class being placed in a dense occupancy
   grid, workflow/scene/occupancy.py; candidates drawn in its live cells,
   workflow/scene/live_cells.py), and its peak memory; beside it, in the same
   run, the same code with the live cells off (uniform draws) and the code of
   git revision ``--against`` (default: none; its generators, occupancy,
   neighbours and live-cells modules loaded from ``git show``: a revision
   before the compiled loops of workflow/_placing.c), each the fastest of
   two runs (the machine is shared: compare within a row); and a decade of
   diameters (1 to 10 mm) at φ 0.3 in a periodic 0.15 m cube, and at 0.29
   in a 0.4587 m one (about 193 000 spheres), beside ``--against``'s.

CPU s of this process (``time.process_time``), the peak by ``tracemalloc`` in a
second run (it slows Python). Writes ``benchmarks/results/overlap_search.md``
(quoted in docs/reliability.md).
"""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from workflow.errors import SceneError
from workflow.scene.checks import check_overlap
from workflow.scene import live_cells
from workflow.scene.generators import random_spheres

RESULTS = Path(__file__).parent / "results" / "overlap_search.md"


def stand_in(position: np.ndarray, diameter: np.ndarray):
    """The scene and spheres check_overlap reads."""
    particles = SimpleNamespace(count=len(position), position=position, radius=0.5 * diameter, name=str,
                                source=np.zeros(len(position), dtype=np.int64))  # one inline source
    high = float(position.max()) + float(diameter.max())
    domain = SimpleNamespace(min=(-1.0,) * 3, max=(high,) * 3, periodic=(False,) * 3)
    return SimpleNamespace(domain=domain, particles=SimpleNamespace(spheres=[SimpleNamespace()])), particles


def lattice(count: int, pitch: float) -> np.ndarray:
    side = int(np.ceil(count ** (1 / 3)))
    return np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)[:count] * pitch


def sphere_set(kind: str, count: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    if kind == "identical":
        return np.full((count, 3), 0.5), np.full(count, 0.01)
    if kind == "one big":
        small = lattice(count - 1, 0.0006) + 0.011
        return np.vstack([small, [[0.0, 0.0, 0.0]]]), np.append(np.full(count - 1, 0.0005), 0.02)
    spread = float(kind.split()[1])
    return lattice(count, 1.0), 10.0 ** rng.uniform(-np.log10(spread), 0.0, count)


def measure(position: np.ndarray, diameter: np.ndarray) -> tuple[float, float, str]:
    def run() -> str:
        try:
            check_overlap(*stand_in(position, diameter))
        except SceneError:
            return "refused"
        return "accepted"

    started = time.process_time()
    verdict = run()
    elapsed = time.process_time() - started
    tracemalloc.start()
    try:
        run()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return elapsed, peak / 2**20, verdict


def reach(periodic: bool, spread: bool, seed: int) -> float:
    """The largest solid fraction on a grid of 0.01 the random source places (monotone in practice)."""
    box = np.full(3, 0.15 if spread else 0.09)
    reached = 0.0
    for fraction in np.arange(0.25, 0.385, 0.01):
        try:
            random_spheres(np.zeros(3), box, np.full(3, periodic), float(fraction), None,
                           None if spread else 0.006, (0.001, 0.01) if spread else None, seed, 200_000)
        except ValueError:
            break
        reached = float(fraction)
    return reached


def generator_at(revision: str, into: Path):
    """``random_spheres`` as of git ``revision`` (its scene modules copied into a package of their own)."""
    package = into / "scene_at_revision"
    package.mkdir()
    (package / "__init__.py").write_text("", encoding="utf-8")
    for module in ("generators", "occupancy", "neighbours", "live_cells"):
        shown = subprocess.run(["git", "show", f"{revision}:workflow/scene/{module}.py"], capture_output=True,
                               text=True, cwd=Path(__file__).parent)
        if shown.returncode == 0:
            (package / f"{module}.py").write_text(shown.stdout, encoding="utf-8")
    sys.path.insert(0, str(into))
    return importlib.import_module("scene_at_revision.generators").random_spheres


def fastest(place, runs: int = 2) -> float:
    best = float("inf")
    for _ in range(runs):
        started = time.process_time()
        place()
        best = min(best, time.process_time() - started)
    return best


def random_cost(sizes: list[int], against: str | None) -> list[str]:
    """The cost rows: what entrain check spends on a dense random source, against the live cells off and
    against ``against``'s code, in the same run."""
    with tempfile.TemporaryDirectory() as scratch:
        before = generator_at(against, Path(scratch)) if against else None
        lines = ["", "random source cost: 1 mm spheres at solid fraction 0.3 in a periodic cube (seed 0); CPU s the "
                 "fastest of two runs, beside the same code with the live cells off"
                 + (f" and the code of {against}" if against else "") + ", in the same run.", "",
                 "| spheres | CPU s | CPU us per sphere | peak MiB | bytes per sphere | live cells off, CPU s | "
                 + (f"{against}, CPU s | ratio to {against} |" if against else ""),
                 "|---:|---:|---:|---:|---:|---:|" + ("---:|---:|" if against else "")]
        for count in sizes:
            side = (count * np.pi / 6 * 1e-9 / 0.3) ** (1 / 3)
            arguments = (np.zeros(3), np.full(3, side), np.ones(3, bool), 0.3, None, 0.001, None, 0, 10**6)
            placed = len(random_spheres(*arguments)[1])
            elapsed = fastest(lambda: random_spheres(*arguments))
            affordable = live_cells.LiveCells.affordable
            live_cells.LiveCells.affordable = staticmethod(lambda *_: False)
            try:
                off = fastest(lambda: random_spheres(*arguments))
            finally:
                live_cells.LiveCells.affordable = affordable
            tracemalloc.start()
            try:
                random_spheres(*arguments)
                peak = tracemalloc.get_traced_memory()[1]
            finally:
                tracemalloc.stop()
            row = (f"| {placed} | {elapsed:.2f} | {elapsed / placed * 1e6:.0f} | {peak / 2**20:.1f} | "
                   f"{peak / placed:.0f} | {off:.2f} |")
            if before is not None:
                old = fastest(lambda: before(*arguments))
                row += f" {old:.2f} | {elapsed / old:.2f} |"
            print(row, flush=True)
            lines.append(row)
        lines += ["", "a decade of diameters (1 to 10 mm) in a periodic cube (seed 0): 0.15 m at solid fraction 0.3, "
                  "0.4587 m at 0.29 (about 193 000 spheres); CPU s the fastest of two runs"
                  + (f", beside the code of {against}" if against else "") + ".", "",
                  "| cube, m | solid fraction | verdict | spheres | CPU s | peak MiB |"
                  + (f" {against}, CPU s | ratio to {against} |" if against else ""),
                  "|---:|---:|---|---:|---:|---:|" + ("---:|---:|" if against else "")]
        for side, fraction in ((0.15, 0.3), (0.4587, 0.29)):
            arguments = (np.zeros(3), np.full(3, side), np.ones(3, bool), fraction, None, None, (0.001, 0.01), 0,
                         200_000)

            def decade(place=random_spheres) -> str:
                try:
                    return f"placed | {len(place(*arguments)[1])}"
                except ValueError as refusal:
                    return f"refused ({str(refusal).split(':')[1].split('(')[0].strip()}) |"

            verdict = decade()
            elapsed = fastest(decade)
            tracemalloc.start()
            try:
                decade()
                peak = tracemalloc.get_traced_memory()[1]
            finally:
                tracemalloc.stop()
            row = f"| {side} | {fraction} | {verdict} | {elapsed:.2f} | {peak / 2**20:.1f} |"
            if before is not None:
                old = fastest(lambda: decade(before))
                row += f" {old:.2f} | {elapsed / old:.2f} |"
            lines.append(row)
            print(row, flush=True)
        return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10_000, 100_000, 200_000])
    parser.add_argument("--no-reach", action="store_true", help="skip the random source's sweep")
    parser.add_argument("--no-cost", action="store_true", help="skip the random source's cost rows")
    parser.add_argument("--random-sizes", type=int, nargs="+", default=[2000, 20_000, 200_000])
    parser.add_argument("--against", help="a git revision whose random source is timed beside today's")
    options = parser.parse_args(argv)
    rng = np.random.default_rng(1)
    lines = [
        "# Overlap search and random source (benchmarks/overlap_search.py)", "",
        "check_overlap: CPU s (time.process_time) and peak MiB (tracemalloc, a second run).", "",
        "| spheres | set | verdict | CPU s | peak MiB | bytes per sphere |", "|---:|---|---|---:|---:|---:|",
    ]
    for count in options.sizes:
        for kind in ("spread 1", "spread 10", "spread 40", "one big", "identical"):
            position, diameter = sphere_set(kind, count, rng)
            elapsed, peak, verdict = measure(position, diameter)
            row = f"| {count} | {kind} | {verdict} | {elapsed:.3f} | {peak:.1f} | {peak * 2**20 / count:.0f} |"
            print(row, flush=True)
            lines.append(row)
    if not options.no_reach:
        lines += ["", "random source: the largest solid fraction placed (grid 0.01, from 0.25), box 15 largest "
                  "diameters wide (6 mm in 0.09 m; 1 to 10 mm in 0.15 m).", "",
                  "| diameters | box | seed 0 | seed 1 | seed 2 | CPU s (sweep) |", "|---|---|---:|---:|---:|---:|"]
        for spread in (False, True):
            for periodic in (False, True):
                started = time.process_time()
                reached = [reach(periodic, spread, seed) for seed in range(3)]
                row = (f"| {'1 to 10 mm' if spread else '6 mm'} | {'periodic' if periodic else 'closed'} | "
                       + " | ".join(f"{r:.2f}" for r in reached) + f" | {time.process_time() - started:.1f} |")
                print(row, flush=True)
                lines.append(row)
    if not options.no_cost:
        lines += random_cost(options.random_sizes, options.against)
    RESULTS.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
