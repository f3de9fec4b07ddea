"""particles.h5's filter: size and write speed of gzip (level 4, shuffle), lzf (shuffle) and none.

    .venv/bin/python benchmarks/particles_h5.py [--spheres 1000] [--rows 200]

At chunks of 1, 4 and 16 rows. Writes a history of ``--spheres`` spheres (half fixed, as in a bed: their
velocities zero, positions constant; the others drifting with noise in every
digit, as a simulation's floats have) through ``ParticleHistory`` itself,
flushed every row as in a run, and reads one sphere's history back. Numbers to
``benchmarks/results/particles_h5.csv`` (quoted in docs/outputs.md).
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np

from workflow.exchange import HydroForces, ParticleStates
from workflow.outputs import ParticleHistory
from workflow.scene import ParticleArrays

RESULTS = Path(__file__).parent / "results" / "particles_h5.csv"


def synthetic_rows(spheres: int, rows: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    fixed = np.arange(spheres) < spheres // 2
    position = rng.uniform(0.0, 0.1, (spheres, 3))
    velocity = np.where(fixed[:, None], 0.0, rng.normal(0.0, 0.01, (spheres, 3)))
    ids = np.arange(spheres)
    radius = np.full(spheres, 0.002)
    for row in range(rows):
        velocity = np.where(fixed[:, None], 0.0, velocity + rng.normal(0.0, 1e-4, (spheres, 3)))
        position = position + 1e-4 * velocity
        states = ParticleStates(
            id=ids, flags=fixed.astype(np.uint32), radius=radius, position=position, velocity=velocity,
            angular_velocity=np.where(fixed[:, None], 0.0, rng.normal(0.0, 1.0, (spheres, 3))),
        )
        forces = HydroForces(
            id=ids, force=rng.normal(0.0, 1e-4, (spheres, 3)), torque=rng.normal(0.0, 1e-8, (spheres, 3)),
            slip_rms=rng.uniform(0.0, 1e-4, spheres), probe_velocity=rng.normal(0.0, 0.1, (spheres, 3)),
        )
        yield row + 1, (row + 1) * 1e-4, states, forces


def measure(directory: Path, compression: str | None, spheres: int, rows: int, chunk_rows: int) -> dict:
    particles = ParticleArrays.of(np.zeros((spheres, 3)), np.full(spheres, 0.004), np.full(spheres, 2650.0))
    scene = SimpleNamespace(to_yaml=lambda: "name: benchmark\n")
    path = directory / f"particles-{compression}.h5"
    data = list(synthetic_rows(spheres, rows))
    started = time.perf_counter()
    with ParticleHistory(path, scene, particles, compression=compression, chunk_rows=chunk_rows) as history:
        for step, t, states, forces in data:
            history.append(step, t, states, forces)
    written = time.perf_counter() - started
    started = time.perf_counter()
    with h5py.File(path, "r") as h5:
        one = h5["particles/velocity"][:, spheres - 1, :]
    read_one = time.perf_counter() - started
    with h5py.File(path, "r") as h5:  # reads back identical
        assert np.array_equal(h5["particles/hydro_force"][:], np.stack([f.force for *_, f in data]))
        assert np.array_equal(one, np.stack([s.velocity[-1] for _, _, s, _ in data]))
    raw = rows * spheres * (6 * 3 + 1) * 8
    return {
        "compression": compression or "none", "chunk_rows": history.chunk_rows,
        "chunk_spheres": history.chunk_spheres, "spheres": spheres, "rows": rows,
        "file_bytes": path.stat().st_size, "raw_bytes": raw,
        "ratio": round(raw / path.stat().st_size, 3),
        "write_ms_per_row": round(1e3 * written / rows, 3),
        "read_one_sphere_ms": round(1e3 * read_one, 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spheres", type=int, default=1000)
    parser.add_argument("--rows", type=int, default=200)
    parser.add_argument("--dir", type=Path, default=Path("/tmp/entrain-particles-h5"))
    args = parser.parse_args()
    args.dir.mkdir(parents=True, exist_ok=True)
    results = [
        measure(args.dir, c, args.spheres, args.rows, chunk_rows)
        for chunk_rows in (1, 4, 16) for c in (None, "lzf", "gzip")
    ]
    RESULTS.parent.mkdir(exist_ok=True)
    with RESULTS.open("w", newline="") as out:
        writer = csv.DictWriter(out, fieldnames=list(results[0]))
        writer.writeheader()
        writer.writerows(results)
    for row in results:
        print(row)


if __name__ == "__main__":
    main()
