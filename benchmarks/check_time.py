"""How long `entrain check` takes on the largest sphere sources (issue 22: within 2 s whatever the source).

    .venv/bin/python benchmarks/check_time.py [--runs 3]

Three scenes of about 200 000 spheres (the most a scene holds), written to a scratch directory:
a `random` source of 1 mm spheres at φ 0.3 in a periodic cube; a `random` source of 1 to 10 mm at
φ 0.29 in a periodic 0.4587 m cube (about 193 000 spheres); a CSV of 200 000 spheres on a lattice
of 2 mm pitch, diameters log-uniform over a spread of 40. Their mesh is refused after the spheres
are built and checked (20 cells a side: too coarse for the IBM), so each run does all of a check's
sphere work and exits 2. Each scene is checked ``--runs`` times as a whole process; the table gives
the fastest user + system CPU seconds and wall seconds (``resource.getrusage`` of the children),
and the peak resident memory. Writes ``benchmarks/results/check_time.md`` (quoted in
docs/reliability.md).
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
ENTRAIN = str(ROOT / ".venv" / "bin" / "entrain")
RESULTS = ROOT / "benchmarks" / "results" / "check_time.md"

HEAD = """name: {name}
domain: {{min: [0, 0, 0], max: [{side}, {side}, {side}], periodic: [true, true, true]}}
gravity: [0, 0, 0]
fluid: {{density: 1000, kinematic_viscosity: 1e-6}}
particles:
  defaults: {{diameter: 0.001, density: 2650, fixed: true}}
  spheres:
    - {source}
mesh: {{cells: [20, 20, 20]}}
run: {{end_time: 1e-3, time_step: 1e-4}}
"""


def scenes(into: Path) -> dict[str, Path]:
    """The three scene files (and the CSV), by label."""
    mono = (200_000 * np.pi / 6 * 1e-9 / 0.3) ** (1 / 3)
    written = {
        "random, 1 mm, φ 0.3, 200 000": ("mono", mono, f"random: {{box: {{min: [0, 0, 0], max: [{mono}, {mono}, "
                                                       f"{mono}]}}, solid_fraction: 0.3, seed: 0}}"),
        "random, 1 to 10 mm, φ 0.29, ~193 000": ("decade", 0.4587, "random: {box: {min: [0, 0, 0], max: [0.4587, "
                                                 "0.4587, 0.4587]}, solid_fraction: 0.29, diameter_range: "
                                                 "[0.001, 0.01], seed: 0}"),
    }
    rng = np.random.default_rng(1)
    side = int(np.ceil(200_000 ** (1 / 3)))
    centres = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)[:200_000] * 0.002 + 0.001
    diameters = 0.002 * 10 ** rng.uniform(-np.log10(40), 0, 200_000)
    rows = np.column_stack([centres, diameters])
    np.savetxt(into / "spread40.csv", rows, fmt="%.6g", delimiter=",", header="x,y,z,diameter", comments="")
    written["CSV, lattice, spread 40, 200 000"] = ("csv", side * 0.002, "file: spread40.csv")
    found = {}
    for label, (name, length, source) in written.items():
        path = into / f"{name}.yaml"
        path.write_text(HEAD.format(name=name, side=length, source=source), encoding="utf-8")
        found[label] = path
    return found


def timed(scene: Path) -> tuple[float, float, float, int]:
    """(user + system CPU s, wall s, peak RSS MiB, exit code) of one `entrain check`."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    done = subprocess.run([ENTRAIN, "check", str(scene)], capture_output=True, text=True, check=False)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall, after.ru_maxrss / 1024, done.returncode


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    options = parser.parse_args(argv)
    lines = ["# `entrain check` on the largest sphere sources (benchmarks/check_time.py)", "",
             f"Fastest of {options.runs} whole-process runs; each exits 2 at the mesh check, after the spheres "
             "are built and checked. Peak RSS: the largest child so far.", "",
             "| source | CPU s | wall s | peak MiB | exit |", "|---|---:|---:|---:|---:|"]
    with tempfile.TemporaryDirectory() as scratch:
        for label, scene in scenes(Path(scratch)).items():
            runs = [timed(scene) for _ in range(options.runs)]
            cpu, wall = min(r[0] for r in runs), min(r[1] for r in runs)
            lines.append(f"| {label} | {cpu:.2f} | {wall:.2f} | {max(r[2] for r in runs):.0f} | {runs[-1][3]} |")
            print(lines[-1], flush=True)
    RESULTS.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
