"""Entrainment events of a released run against the moving threshold, a minimum rest and a minimum reach (docs/statistics-particles.md).

    .venv/bin/python benchmarks/entrainment_rest.py RUN [--u-tau 0.03232] [--from T_RELEASE]

Reads RUN/particles.h5 (the free spheres' velocities and positions at the rows from T_RELEASE,
default the scene's run.release_time) and counts `workflow.statistics.entrainment.entrainment_events`
at thresholds 0.1, 0.2, 0.5 and 1 u_tau and minimum rests 0, 0.01 and 0.031 s; then, at a
minimum rest of 0, the events whose motion reaches 0.1, 0.25, 0.5 and 1 D from the rest
(`episode_reach`, minimum image along the periodic axes); prints two tables.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from workflow.scene import load_scene  # noqa: E402
from workflow.statistics.entrainment import entrainment_events, episode_reach  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--u-tau", type=float, default=None)
    parser.add_argument("--from", dest="start", type=float, default=None)
    args = parser.parse_args()
    scene = load_scene(args.run / "scene.yaml")
    u_tau = args.u_tau or scene.flow.drive.friction_velocity
    start = scene.run.release_time if args.start is None else args.start
    with h5py.File(args.run / "particles.h5", "r") as history:
        rows = int(history.attrs.get("rows", len(history["time"])))
        time = history["time"][:rows]
        free = ~history["particles/fixed"][:].astype(bool)
        after = time >= start
        speed = np.linalg.norm(history["particles/velocity"][:rows][after][:, free, :], axis=2)
        position = history["particles/position"][:rows][after][:, free, :]
        diameter = float(np.mean(2 * history["particles/radius"][:][free])) if "particles/radius" in history \
            else float(np.mean(history["particles/diameter"][:][free]))
    time = time[after]
    weight = np.r_[np.diff(time), np.diff(time)[-1]]
    print(f"{len(time)} rows from t = {time[0]:.4g} s, {speed.shape[1]} free spheres, u_tau {u_tau:g} m/s")
    print("| threshold | min_rest 0 | 0.01 s | 0.031 s | spheres ever moving |\n|---|---|---|---|---|")
    for threshold in (0.1, 0.2, 0.5, 1.0):
        moving = speed > threshold * u_tau
        counts = [int(entrainment_events(moving, weight, rest)[1].sum()) for rest in (0.0, 0.01, 0.031)]
        print(f"| {threshold} u_tau | " + " | ".join(map(str, counts)) + f" | {int(moving.any(axis=0).sum())} |")
    period = np.where(scene.domain.periodic, np.subtract(scene.domain.max, scene.domain.min), 0.0)
    reaches = (0.0, 0.1, 0.25, 0.5, 1.0)
    print(f"\nmin_rest 0, events whose motion reaches at least (D = {diameter:g} m):")
    print("| threshold | " + " | ".join(f"{r:g} D" for r in reaches) + " | spheres with an event at 0.5 D |")
    print("|---|" + "---|" * (len(reaches) + 1))
    for threshold in (0.1, 0.2, 0.5, 1.0):
        moving = speed > threshold * u_tau
        event = entrainment_events(moving, weight, 0.0)[1]
        reach = episode_reach(moving, position, period)
        counts = [int((event & (reach >= r * diameter)).sum()) for r in reaches]
        spheres = int((event & (reach >= 0.5 * diameter)).any(axis=0).sum())
        print(f"| {threshold} u_tau | " + " | ".join(map(str, counts)) + f" | {spheres} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
