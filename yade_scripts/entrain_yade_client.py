#!/usr/bin/python3
"""The YADE participant of an entrain run: it moves the spheres, one fluid step at a time.

It runs under Debian's ``/usr/bin/python3`` with YADE imported as a module
(never the ``yade`` launcher, which opens network servers; docs/TOOLCHAIN.md)
and needs only the standard library, numpy and yade::

    /usr/bin/python3 entrain_yade_client.py --input RUN/yade_input.json \\
        --socket RUN/yade.sock [--yade-modules /usr/lib/x86_64-linux-gnu/yade-double/py]

``adapters/yade.py`` renders the input from the scene, listens on the Unix
socket and starts this script; the per-run token comes in the environment
(``ENTRAIN_TOKEN``), never in a file. The messages are those of
docs/wire-format.md (the package ``workflow.exchange``, the coupler's own
codec, found through the repository root this script puts on ``sys.path``)
with the roles of the fluid reversed::

    this client                              the coupler
      connect RUN/yade.sock  ── HELLO(token) ──▶
                             ◀── HELLO(token) ──
      build the DEM scene    ── STATES(0, 0) ──▶   the states at t = 0
                             ◀── FORCES(1, t1) ──  the hydrodynamic load of fluid step 1
      substeps DEM steps     ── STATES(1, t1) ──▶  the states at t1
      …
                             ◀── STOP ──           exit 0

Every force on a sphere is applied exactly once per DEM step:

- gravity m g: ``NewtonIntegrator.gravity``;
- buoyancy −ρ_f V g: here, as part of a permanent force (pimpleFoam's
  kinematic pressure has no hydrostatic part, so the fluid's force has none);
- the hydrodynamic force and torque of ``FORCES(n)``: permanent force and
  torque, held constant from t(n−1) to t(n);
- contacts, sphere–sphere and sphere–wall, per material of the input's table:
  ``ViscElMat`` linear spring–dashpot from the contact time, the restitution
  (normal and tangential alike) and the friction coefficient; or, with
  material model ``hertz``, ``FrictMat`` + ``MindlinPhys`` (Hertz–Mindlin)
  from the Young modulus and Poisson ratio, damped to the same restitution.

Fixed spheres are held by YADE (blocked degrees of freedom) and flagged
``FIXED`` in the states; in a periodic cell the positions sent are wrapped
into the cell. With ``release_time`` (``run.release_time``) every free sphere
is held too, at rest, over each fluid step that starts before it
(``workflow.exchange.held_over`` on the time of the previous ``FORCES``, the
coupler's own t(n − 1)), and then released: its blocked degrees of freedom
cleared, its velocities zero; the coupler flags it ``FIXED`` while held. The scene and its per-step path (states gathered and forces
held without a Python loop over the bodies) are in ``entrain_dem.py``.

``NewtonIntegrator.damping`` is 0: no numerical damping. The integrator is
YADE's leapfrog, so the velocity sent at t(n) is the one of the half step
before it (dt_DEM / 2 earlier); positions are those at t(n).

Walls are ``Wall`` bodies (infinite planes) with the mass of 1e20 heaviest
spheres: YADE takes a wall of zero mass as one of the sphere's own mass, which
would make the effective mass of a sphere–wall contact m/2 instead of m (its
contact time √2 t_c). Their bounding boxes are set here, not by
``Bo1_Wall_Aabb``: an infinite box hangs YADE 2023.02a's collider in a
periodic cell, and a box reaching the cell's faces finds no contact (both
measured). In a periodic cell a wall's box therefore stops short of the cell
faces along the periodic axes by less than a sphere radius (rendered by the
adapter); the wall plane itself stays infinite, so contacts have no seams.

A failure sends an ``ERROR`` message to the coupler when the connection is up,
writes one ``Error: ...`` line on stderr and exits with status 1 (2 for a bad
command line or input). Every receive has a timeout (``receive_timeout`` in
the input). Progress goes to stderr, which the adapter keeps in logs/yade.log.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root: workflow.exchange
from workflow.exchange import (  # noqa: E402 - standard library and numpy only
    FLAG_WRITE,
    Kind,
    Link,
    encode_error,
    encode_hello,
    encode_state_records,
)
from workflow.exchange import CouplingError as ClientError  # noqa: E402

from entrain_dem import DemScene, log, spheres_from_input  # noqa: E402 - next to this script

INPUT_FORMAT = "entrain-yade-input"
INPUT_VERSION = 3
DEFAULT_YADE_MODULES = "/usr/lib/x86_64-linux-gnu/yade-double/py"

BAD_INPUT, FAILED = 2, 1
PARENT_POLL_S = 0.5
"""How often the client checks that the coupler that started it still lives."""

# --------------------------------------------------------------------------- liveness


def watch_parent(coupler_pid: int, poll_s: float = PARENT_POLL_S) -> threading.Thread:
    """Exit (status 1) within ``poll_s`` s of the coupler's death, whatever the main thread does.

    The first line is the parent-death signal the coupler arms before exec
    (``workflow/processes.py``); this is the second, for a DEM step or a
    receive that would otherwise run on: a dead parent makes this process
    an orphan, whose parent pid is no longer the coupler's. A daemon thread,
    so the exchange itself is untouched; ``os._exit`` since the main thread
    may be inside YADE.
    """

    def watch() -> None:
        while os.getppid() == coupler_pid:
            time.sleep(poll_s)
        log(f"Error: the coupler (pid {coupler_pid}) is gone; exiting")
        os._exit(FAILED)

    watcher = threading.Thread(target=watch, name="entrain-parent-watch", daemon=True)
    watcher.start()
    return watcher


def coupler_pid() -> int | None:
    """``ENTRAIN_COUPLER_PID``, which the coupler sets, as a pid; None if unset or not one."""
    text = os.environ.get("ENTRAIN_COUPLER_PID", "")
    return int(text) if text.isdigit() and int(text) > 1 else None


# --------------------------------------------------------------------------- the exchange


def read_input(path: Path) -> tuple[dict, dict]:
    """The input and its checked sphere arrays (refused here, before the connection, with exit status 2)."""
    try:
        spec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise ClientError(f"cannot read the input {path}: {error}") from None
    if spec.get("format") != INPUT_FORMAT or spec.get("version") != INPUT_VERSION:
        raise ClientError(
            f"input {path}: format {spec.get('format')!r} version {spec.get('version')!r}; "
            f"this client reads {INPUT_FORMAT!r} version {INPUT_VERSION}"
        )
    return spec, spheres_from_input(spec)


def handshake(link: Link, token: str) -> None:
    link.send(encode_hello(token))
    reply = link.receive("HELLO")
    if reply.kind is not Kind.HELLO or reply.text != token:
        raise ClientError("the coupler did not answer HELLO with this run's token")


def exchange(link: Link, dem: DemScene, progress_every: int, checkpoints: Path | None = None) -> int:
    """``STATES(0)`` (resumed: ``STATES(n)`` of the loaded scene), then FORCES → advance → STATES
    until ``STOP``; the steps taken. A ``FORCES(n)`` with ``WRITE`` makes it save the scene at
    t(n) as ``checkpoints/.dem-<n>.yade`` before ``STATES(n)`` goes out."""
    # the coupler's clock: t(n) of the step resumed from (YADE's own sums its substeps, drifting by round-off)
    link.send(encode_state_records(dem.step, dem.fluid_time if dem.step else 0.0, dem.states()))
    started = time.monotonic()
    while True:
        step = dem.step
        what = f"FORCES({step + 1})"
        message = link.receive(what)
        kind = message.kind
        if kind is Kind.STOP:
            log(f"STOP after step {step} (t = {dem.time:.6g} s, {time.monotonic() - started:.1f} s)")
            return step
        if kind is Kind.ERROR:
            raise ClientError(f"the coupler reported: {message.text}")
        if kind is not Kind.FORCES:
            raise ClientError(f"wire format: kind: got {kind.name} while waiting for {what}")
        if message.step != step + 1:
            raise ClientError(f"wire format: step: got {message.step} while waiting for {what}")
        forces = message.forces
        if not np.array_equal(forces.id, dem.ids):
            raise ClientError(f"{what} id: got {forces.id[:5].tolist()}; expected {dem.ids[:5].tolist()}")
        step += 1
        dem.hold(forces.force, forces.torque)
        dem.advance(step, message.time)
        dem.step = step
        if message.header.flags & FLAG_WRITE:
            if checkpoints is None:
                raise ClientError(f"{what} asks for a checkpoint; accepted: a client given --checkpoint-dir")
            checkpoints.mkdir(parents=True, exist_ok=True)
            dem.save(checkpoints / f".dem-{step}.yade")
        link.send(encode_state_records(step, message.time, dem.states()))
        if step == 1 or step % progress_every == 0:
            log(f"step {step}: t = {message.time:.6g} s")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="YADE participant of an entrain run")
    parser.add_argument("--input", required=True, type=Path, help="yade_input.json from the adapter")
    parser.add_argument("--socket", required=True, help="the coupler's Unix socket")
    parser.add_argument("--yade-modules", default=DEFAULT_YADE_MODULES, help="directory holding yade/")
    parser.add_argument("--progress-every", type=int, default=100, help="log every N fluid steps")
    parser.add_argument("--checkpoint-dir", type=Path, default=None,
                        help="where a FORCES with WRITE makes it save YADE's scene (.dem-<n>.yade)")
    parser.add_argument("--resume", type=Path, default=None, help="a scene saved at a checkpoint (O.load)")
    parser.add_argument("--resume-step", type=int, default=0, help="the fluid step that scene was saved at")
    parser.add_argument("--resume-time", type=float, default=None,
                        help="the coupler's time of that step (the DEM's own clock drifts from it by round-off)")
    args = parser.parse_args(argv)

    token = os.environ.get("ENTRAIN_TOKEN", "")
    if not token:
        print("Error: ENTRAIN_TOKEN is not set (the coupler passes the run's token there)",
              file=sys.stderr, flush=True)
        return BAD_INPUT
    try:
        spec, spheres = read_input(args.input)
    except ClientError as error:
        print(f"Error: {error}", file=sys.stderr, flush=True)
        return BAD_INPUT

    parent = coupler_pid()
    if parent is not None and parent == os.getppid():  # started by the coupler itself, not via a wrapper
        watch_parent(parent)
    link = dem = None
    try:
        link = Link(args.socket, float(spec["receive_timeout"]))
        handshake(link, token)
        log(f"connected to {args.socket}")
        dem = DemScene(spec, args.yade_modules, spheres)
        if args.resume is not None:
            dem.restore(args.resume, args.resume_step, args.resume_time)
            log(f"resumed after step {dem.step} (t = {dem.time!r} s) from {args.resume}")
        exchange(link, dem, max(1, args.progress_every), args.checkpoint_dir)
        return 0
    except Exception as error:  # noqa: BLE001 - every failure becomes one line and ERROR
        reason = " ".join(str(error).split()) or type(error).__name__
        if not isinstance(error, ClientError):
            reason = f"{type(error).__name__}: {reason}"
        if link is not None:
            step, now = (dem.step, dem.time) if dem is not None else (0, 0.0)
            try:
                link.send(encode_error(step, now, reason))
            except ClientError:
                pass
        print(f"Error: {reason}", file=sys.stderr, flush=True)
        return FAILED
    finally:
        if link is not None:
            link.close()


if __name__ == "__main__":
    sys.exit(main())
