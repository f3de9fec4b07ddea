"""How long `entrain check` takes on the largest sphere sources (issue 22: within 2 s whatever the source).

    .venv/bin/python benchmarks/check_time.py [--runs 5] [--against REV]

Three scenes of about 200 000 spheres (the most a scene holds), written to a scratch directory:
a `random` source of 1 mm spheres at φ 0.3 in a periodic cube; a `random` source of 1 to 10 mm at
φ 0.29 in a periodic 0.4587 m cube (about 193 000 spheres); a CSV of 200 000 spheres on a lattice
of 2 mm pitch, diameters log-uniform over a spread of 40. Their mesh is refused after the spheres
are built and checked (20 cells a side: too coarse for the IBM), so each run does all of a check's
sphere work and exits 2. Each scene is checked ``--runs`` times as a whole process (after one run
not counted); the table gives the median user + system CPU seconds and wall seconds
(``resource.getrusage`` of the children) and the peak resident memory. The project's modules are
byte-compiled first (``compileall``: a user's second run; with PYTHONDONTWRITEBYTECODE set, as on
the development machines, every run would compile the modules changed since).

``--against REV``: the same checks by the code of git revision REV (checked out into a scratch
worktree, its compiled module built there), run in turn with today's (A B A B ...), and the
ratio of the medians: on a shared machine whose speed drifts the ratio holds where the seconds
do not. Writes ``benchmarks/results/check_time.md`` (quoted in docs/reliability.md).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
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


def timed(command: list[str], scene: Path) -> tuple[float, float, float, int]:
    """(user + system CPU s, wall s, peak RSS MiB, exit code) of one `entrain check` by ``command``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    done = subprocess.run([*command, "check", str(scene)], capture_output=True, text=True, check=False)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall, after.ru_maxrss / 1024, done.returncode


def compiled(tree: Path) -> None:
    """Byte-compile the project's modules of ``tree`` (whatever PYTHONDONTWRITEBYTECODE says)."""
    environment = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    subprocess.run([sys.executable, "-m", "compileall", "-q", "workflow", "adapters"], cwd=tree, env=environment,
                   check=True, stdout=subprocess.DEVNULL)


def tree_at(revision: str, into: Path) -> list[str]:
    """The command that runs the CLI of git ``revision``: a worktree of it in ``into``, its extension built."""
    subprocess.run(["git", "worktree", "add", "--detach", "-q", str(into), revision], cwd=ROOT, check=True)
    subprocess.run([sys.executable, "setup.py", "-q", "build_ext", "--inplace"], cwd=into, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    compiled(into)
    return [sys.executable, "-c", f"import sys; sys.path.insert(0, {str(into)!r}); sys.argv[0] = 'entrain'; "
            "from workflow.cli import main; sys.exit(main())"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--against", help="a git revision whose `entrain check` is timed in turn with today's")
    parser.add_argument("--note", default="", help="a line written under the table (how the machine was)")
    options = parser.parse_args(argv)
    compiled(ROOT)
    against = f" | {options.against} CPU s | ratio" if options.against else ""
    lines = ["# `entrain check` on the largest sphere sources (benchmarks/check_time.py)", "",
             f"Median of {options.runs} whole-process runs (after one not counted); each exits 2 at the mesh "
             "check, after the spheres are built and checked. Peak RSS: the largest child so far."
             + (f" Beside the code of {options.against}, run in turn; ratio: today's median CPU s over "
                f"{options.against}'s." if options.against else ""), "",
             f"| source | CPU s | wall s | peak MiB | exit{against} |",
             "|---|---:|---:|---:|---:|" + ("---:|---:|" if options.against else "")]
    with tempfile.TemporaryDirectory() as scratch:
        before = tree_at(options.against, Path(scratch) / "tree") if options.against else None
        try:
            for label, scene in scenes(Path(scratch)).items():
                commands = [[ENTRAIN]] + ([before] if before else [])
                for command in commands:
                    timed(command, scene)  # not counted: the page cache and the first compile
                runs: list[list[tuple]] = [[] for _ in commands]
                for _ in range(options.runs):
                    for which, command in enumerate(commands):
                        runs[which].append(timed(command, scene))
                cpu, wall = (statistics.median(r[k] for r in runs[0]) for k in (0, 1))
                row = f"| {label} | {cpu:.2f} | {wall:.2f} | {max(r[2] for r in runs[0]):.0f} | {runs[0][-1][3]}"
                if before:
                    old = statistics.median(r[0] for r in runs[1])
                    row += f" | {old:.2f} | {cpu / old:.2f}"
                lines.append(row + " |")
                print(lines[-1], flush=True)
        finally:
            if before:
                subprocess.run(["git", "worktree", "remove", "--force", str(Path(scratch) / "tree")], cwd=ROOT,
                               check=False)
    if options.note:
        lines += ["", options.note]
    RESULTS.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
