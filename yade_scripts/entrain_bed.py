#!/usr/bin/python3
"""Settle rained spheres under gravity in YADE: the deposition of ``entrain bed``.

Runs under Debian's ``/usr/bin/python3`` with YADE imported as a module (never the
``yade`` launcher, which opens network servers) and needs only the standard
library, numpy and yade::

    /usr/bin/python3 entrain_bed.py --input DIR/bed_input.json --output DIR/settled.npz \\
        [--yade-modules /usr/lib/x86_64-linux-gnu/yade-double/py]

``workflow/bed/deposit.py`` renders the input (format ``entrain-bed-input``): the
rained spheres, the periodic cell, the bottom wall and the deposition's contact
law, in the layout of the coupled client's ``yade_input.json``, so the scene is
built by the same ``entrain_dem.DemScene``; plus ``settle``: the DEM steps per
check, the criterion and the most steps allowed. Every ``check_every`` steps the
script reads YADE's unbalanced force (``utils.unbalancedForce``: the mean
resultant force on a body over the mean contact force) and the largest sphere
speed; the deposition ends when both are below their bounds, or at
``max_steps`` (the output says which). ``NewtonIntegrator.damping`` is the
input's ``damping`` (YADE's non-viscous local damping, which speeds the settling
and plays no part in the packing once at rest).

One OpenMP thread (``OMP_NUM_THREADS=1``, set by the caller): the sums of the
contact forces then come in one order, so the same input gives the same bed,
bit for bit.

The output (``numpy.savez``, no pickles) holds ``position`` (N x 3, scene
coordinates, wrapped into the cell along the periodic axes), ``velocity``,
``steps``, ``time``, ``unbalanced_force``, ``max_speed``, ``settled`` (1 or 0)
``quenches`` (how many times every velocity was zeroed: once the unbalanced force is below its
bound while a rattler or a sphere rolling on the surface keeps the largest speed above its bound,
which local damping, acting on accelerations only, never stops) and ``yade_version`` (bytes). Exit 2 for a bad input, 1 for a failure, with one
``Error:`` line on stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root: workflow.exchange
from workflow.exchange import CouplingError as ClientError  # noqa: E402 - standard library and numpy only

from entrain_dem import DemScene, log  # noqa: E402 - next to this script

INPUT_FORMAT = "entrain-bed-input"
INPUT_VERSION = 1
DEFAULT_YADE_MODULES = "/usr/lib/x86_64-linux-gnu/yade-double/py"
BAD_INPUT, FAILED = 2, 1


def _settle_spec(spec: dict) -> dict:
    settle = spec.get("settle")
    if not isinstance(settle, dict):
        raise ClientError("input settle: got no mapping; accepted: {check_every, max_steps, unbalanced_force, "
                          "max_speed, damping}")
    checked = {}
    for key, kind, low in (("check_every", int, 1), ("max_steps", int, 1), ("unbalanced_force", float, 0.0),
                           ("max_speed", float, 0.0), ("damping", float, 0.0)):
        value = settle.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < low:
            raise ClientError(f"input settle.{key}: got {value!r}; accepted: a number >= {low}")
        checked[key] = kind(value)
    if checked["damping"] >= 1:
        raise ClientError(f"input settle.damping: got {checked['damping']!r}; accepted: 0 <= damping < 1")
    return checked


def deposit(spec: dict, modules: str) -> dict:
    """Build the scene, step until settled (or ``max_steps``); the output arrays."""
    if spec.get("format") != INPUT_FORMAT or spec.get("version") != INPUT_VERSION:
        raise ClientError(f"input: got format {spec.get('format')!r} version {spec.get('version')!r}; "
                          f"accepted: {INPUT_FORMAT} version {INPUT_VERSION}")
    settle = _settle_spec(spec)
    scene = DemScene(spec, modules)
    O = scene.O
    from yade import config  # deferred: importable only inside YADE, once DemScene has put its modules on sys.path
    from yade import utils  # deferred: importable only inside YADE, once DemScene has put its modules on sys.path

    O.engines[-1].damping = settle["damping"]
    steps, unbalanced, speed, settled, quenches = 0, math.inf, math.inf, False, 0
    while steps < settle["max_steps"]:
        chunk = min(settle["check_every"], settle["max_steps"] - steps)
        O.run(chunk, True)
        steps += chunk
        states = scene.states()
        speeds = np.sqrt((states["velocity"] ** 2).sum(axis=1))
        fastest = int(np.argmax(speeds))
        speed = float(speeds[fastest])
        unbalanced = float(utils.unbalancedForce())
        if steps % (10 * settle["check_every"]) == 0:
            log(f"{steps} DEM steps ({scene.time:.6g} s): unbalanced force {unbalanced:.3g}, largest speed "
                f"{speed:.3g} m/s (sphere {fastest} at {states['position'][fastest].round(6).tolist()})")
        if not math.isfinite(speed):
            raise ClientError(f"a sphere's speed is not finite after {steps} DEM steps")
        if unbalanced < settle["unbalanced_force"]:
            if speed < settle["max_speed"]:
                settled = True
                break
            # At rest in the mean, yet a rattler or a sphere rolling on the surface keeps its speed
            # (local damping acts on accelerations only): quench every velocity and look again.
            for body in O.bodies:
                body.state.vel = (0.0, 0.0, 0.0)
                body.state.angVel = (0.0, 0.0, 0.0)
            quenches += 1
    log(f"{'settled' if settled else 'not settled'} after {steps} DEM steps ({scene.time:.6g} s): "
        f"unbalanced force {unbalanced:.3g}, largest speed {speed:.3g} m/s, {quenches} quenches")
    states = scene.states()
    return {
        "position": np.array(states["position"], dtype=float),
        "velocity": np.array(states["velocity"], dtype=float),
        "steps": np.int64(steps),
        "time": np.float64(scene.time),
        "unbalanced_force": np.float64(unbalanced),
        "max_speed": np.float64(speed),
        "settled": np.int64(settled),
        "quenches": np.int64(quenches),
        "yade_version": np.bytes_(str(getattr(config, "version", "unknown"))),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--input", required=True, type=Path)
    parser.add_argument("--output", required=True, type=Path)
    parser.add_argument("--yade-modules", default=DEFAULT_YADE_MODULES)
    args = parser.parse_args(argv)
    try:
        spec = json.loads(args.input.read_text(encoding="utf-8"))
        if not isinstance(spec, dict):
            raise ClientError("input: got no JSON object")
    except (OSError, ValueError, ClientError) as error:
        log(f"Error: cannot read the input {args.input}: {error}")
        return BAD_INPUT
    try:
        result = deposit(spec, args.yade_modules)
    except ClientError as error:
        log(f"Error: {error}")
        return FAILED
    partial = args.output.with_name(args.output.name + ".partial.npz")
    np.savez(partial, **result)
    partial.replace(args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
