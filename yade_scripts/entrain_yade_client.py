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
- contacts: ``ViscElMat`` linear spring–dashpot from the contact time, the
  restitution (normal and tangential alike) and the friction coefficient; or,
  with material model ``hertz``, ``FrictMat`` + ``MindlinPhys`` (Hertz–Mindlin)
  from the Young modulus and Poisson ratio, damped to the same restitution.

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
import math
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root: workflow.exchange
from workflow.exchange import (  # noqa: E402 - standard library and numpy only
    STATE_DTYPE,
    Kind,
    Link,
    encode_error,
    encode_hello,
    encode_state_records,
)
from workflow.exchange import CouplingError as ClientError  # noqa: E402

INPUT_FORMAT = "entrain-yade-input"
INPUT_VERSION = 1
DEFAULT_YADE_MODULES = "/usr/lib/x86_64-linux-gnu/yade-double/py"
WALL_MASS_FACTOR = 1e20
"""A wall weighs this many heaviest spheres: a contact's effective mass is m to round-off."""
CLOCK_TOLERANCE = 1e-2
"""|DEM time − t(n)| allowed after the substeps of a fluid step, in DEM steps (a missed step is 1)."""

BAD_INPUT, FAILED = 2, 1
PARENT_POLL_S = 0.5
"""How often the client checks that the coupler that started it still lives."""

# --------------------------------------------------------------------------- the DEM scene


def log(text: str) -> None:
    print(f"[entrain-yade] {text}", file=sys.stderr, flush=True)


def _import_yade(modules: str):
    """YADE as a module: no launcher, no servers."""
    sys.path.insert(0, modules)
    try:
        import yade  # noqa: F401 - registers the classes used below
        from yade import O, utils, wrapper
    except ImportError as error:
        raise ClientError(f"cannot import yade from {modules}: {error}") from None
    return O, utils, wrapper


class DemScene:
    """The spheres, walls and engines of one run, in YADE's frame.

    YADE's frame is the scene's shifted by ``frame_origin`` (non-zero only in a
    periodic cell, whose corner is YADE's origin); positions are converted on
    the way in and out.
    """

    def __init__(self, spec: dict, modules: str) -> None:
        O, utils, w = _import_yade(modules)
        self.O = O
        self.step = 0  # the last fluid step completed
        self.origin = np.array(spec["frame_origin"], dtype=float)
        self.dt = float(spec["dem_time_step"])
        self.substeps = int(spec["substeps"])
        # Adaptive fluid step: each advance takes (t(n) - t(n-1)) / substeps per DEM step,
        # at most max_dem_time_step (the coupler's largest fluid step / substeps, within
        # the contact law's limit: workflow/derived.py sized the substeps for it)
        self.adaptive = bool(spec.get("adaptive_time_step", False))
        self.max_dt = float(spec.get("max_dem_time_step") or self.dt)
        fluid_step = float(spec["fluid_time_step"])
        if abs(self.substeps * self.dt - fluid_step) > 1e-9 * fluid_step:
            raise ClientError(
                f"input: {self.substeps} substeps of {self.dt!r} s do not make the fluid step "
                f"{fluid_step!r} s"
            )
        gravity = np.array(spec["gravity"], dtype=float)
        fluid_density = float(spec["fluid_density"])
        material = spec["material"]

        O.reset()
        periodic = spec["periodic_cell"] is not None
        if periodic:
            O.periodic = True
            O.cell.setBox(*spec["periodic_cell"]["size"])

        hertz = material["model"] == "hertz"

        def contact_material(density: float):
            if hertz:  # Hertz-Mindlin: the grains' elastic moduli; damping from the restitution
                return w.FrictMat(
                    young=material["young_modulus"],
                    poisson=material["poisson_ratio"],
                    frictionAngle=math.atan(material["friction"]),
                    density=density,
                )
            return w.ViscElMat(
                tc=material["contact_time"],
                en=material["restitution"],
                et=material["restitution"],
                frictionAngle=math.atan(material["friction"]),
                density=density,
            )

        if hertz:
            restitution = w.MatchMaker(algo="val", val=material["restitution"])
            physics = [w.Ip2_FrictMat_FrictMat_MindlinPhys(en=restitution, es=restitution)]
            law = [w.Law2_ScGeom_MindlinPhys_Mindlin()]
            contact = (f"Hertz-Mindlin, E {material['young_modulus']:.6g} Pa, nu "
                       f"{material['poisson_ratio']:.6g}")
        else:
            physics = [w.Ip2_ViscElMat_ViscElMat_ViscElPhys()]
            law = [w.Law2_ScGeom_ViscElPhys_Basic()]
            contact = f"linear, contact time {material['contact_time']:.6g} s"

        self.ids = np.array([s["id"] for s in spec["spheres"]], dtype=np.int64)
        self.radius = np.array([s["radius"] for s in spec["spheres"]], dtype=float)
        self.bodies = []
        buoyancy = []
        for sphere in spec["spheres"]:
            body = utils.sphere(
                tuple(np.array(sphere["position"], dtype=float) - self.origin),
                sphere["radius"],
                material=contact_material(sphere["density"]),
            )
            body.state.vel = tuple(float(v) for v in sphere["velocity"])
            self.bodies.append(O.bodies.append(body))
            volume = 4.0 / 3.0 * math.pi * sphere["radius"] ** 3
            buoyancy.append(-fluid_density * volume * gravity)
        self.buoyancy = np.array(buoyancy).reshape(-1, 3)

        heaviest = max((O.bodies[b].state.mass for b in self.bodies), default=1.0)
        for wall in spec["walls"]:
            body = utils.wall(
                wall["position"] - self.origin[wall["axis"]],
                axis=wall["axis"],
                sense=wall["sense"],
                material=contact_material(1000.0),  # a fixed body: its density plays no part
            )
            body.state.mass = WALL_MASS_FACTOR * heaviest
            body.bound = w.Aabb(
                min=tuple(np.array(wall["bound_min"], dtype=float) - self.origin),
                max=tuple(np.array(wall["bound_max"], dtype=float) - self.origin),
            )
            O.bodies.append(body)

        O.engines = [
            w.ForceResetter(),
            # Only the spheres get their boxes from a functor; the walls' are set above.
            w.InsertionSortCollider([w.Bo1_Sphere_Aabb()], allowBiggerThanPeriod=periodic),
            w.InteractionLoop(
                [w.Ig2_Sphere_Sphere_ScGeom(), w.Ig2_Wall_Sphere_ScGeom()],
                physics,
                law,
            ),
            w.NewtonIntegrator(damping=0.0, gravity=tuple(gravity)),
        ]
        O.dt = self.dt
        log(
            f"{len(self.bodies)} spheres, {len(spec['walls'])} walls"
            f"{', periodic cell ' + str(spec['periodic_cell']['size']) if periodic else ''}; "
            f"DEM step {self.dt:.6g} s x {self.substeps} per fluid step; contact {contact}, "
            f"restitution {material['restitution']:.6g}, "
            f"friction {material['friction']:.6g}; gravity {gravity.tolist()}"
        )

    @property
    def time(self) -> float:
        return float(self.O.time)

    def hold(self, force: np.ndarray, torque: np.ndarray) -> None:
        """Hold the hydrodynamic ``force`` and ``torque`` (plus buoyancy) until the next call."""
        forces = self.O.forces
        for k, body in enumerate(self.bodies):
            forces.setPermF(body, tuple(float(v) for v in force[k] + self.buoyancy[k]))
            forces.setPermT(body, tuple(float(v) for v in torque[k]))

    def advance(self, step: int, target: float) -> None:
        """``substeps`` DEM steps; the DEM clock must land on ``target`` = t(step).

        At an adaptive fluid step the DEM step is (target − now) / substeps, so the
        DEM follows the fluid's step; at a fixed one it stays the input's.
        """
        start = self.time
        if self.adaptive:
            dt = (target - start) / self.substeps
            if not dt > 0 or not math.isfinite(dt):
                raise ClientError(
                    f"FORCES({step}) time {target!r} s does not follow the DEM time {start!r} s"
                )
            if dt > self.max_dt * (1 + 1e-9):
                raise ClientError(
                    f"FORCES({step}): a fluid step of {target - start!r} s makes a DEM step of "
                    f"{dt!r} s, above the largest allowed, {self.max_dt!r} s"
                )
            self.dt = self.O.dt = dt
        for _ in range(self.substeps):
            self.O.step()
        if abs(self.time - target) > CLOCK_TOLERANCE * self.dt:
            raise ClientError(
                f"after {self.substeps} DEM steps of {self.dt:.6g} s from t = {start!r} s the DEM "
                f"time is {self.time!r} s, not t({step}) = {target!r} s: the fluid time step is not "
                f"substeps x the DEM step"
            )

    def states(self) -> np.ndarray:
        records = np.zeros(len(self.bodies), STATE_DTYPE)
        records["id"] = self.ids
        records["radius"] = self.radius
        for k, body in enumerate(self.bodies):
            state = self.O.bodies[body].state
            records["position"][k] = np.array(state.pos) + self.origin
            records["velocity"][k] = state.vel
            records["angular_velocity"][k] = state.angVel
        finite = np.isfinite(records["position"]).all(axis=1) & np.isfinite(records["velocity"]).all(axis=1)
        if not finite.all():
            raise ClientError(
                f"sphere {int(self.ids[~finite][0])} has a non-finite position or velocity "
                f"at t = {self.time!r} s"
            )
        return records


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


def read_input(path: Path) -> dict:
    try:
        spec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise ClientError(f"cannot read the input {path}: {error}") from None
    if spec.get("format") != INPUT_FORMAT or spec.get("version") != INPUT_VERSION:
        raise ClientError(
            f"input {path}: format {spec.get('format')!r} version {spec.get('version')!r}; "
            f"this client reads {INPUT_FORMAT!r} version {INPUT_VERSION}"
        )
    return spec


def handshake(link: Link, token: str) -> None:
    link.send(encode_hello(token))
    reply = link.receive("HELLO")
    if reply.kind is not Kind.HELLO or reply.text != token:
        raise ClientError("the coupler did not answer HELLO with this run's token")


def exchange(link: Link, dem: DemScene, progress_every: int) -> int:
    """``STATES(0)``, then FORCES → advance → STATES until ``STOP``; the steps taken."""
    link.send(encode_state_records(0, 0.0, dem.states()))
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
        link.send(encode_state_records(step, message.time, dem.states()))
        if step == 1 or step % progress_every == 0:
            log(f"step {step}: t = {message.time:.6g} s")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="YADE participant of an entrain run")
    parser.add_argument("--input", required=True, type=Path, help="yade_input.json from the adapter")
    parser.add_argument("--socket", required=True, help="the coupler's Unix socket")
    parser.add_argument("--yade-modules", default=DEFAULT_YADE_MODULES, help="directory holding yade/")
    parser.add_argument("--progress-every", type=int, default=100, help="log every N fluid steps")
    args = parser.parse_args(argv)

    token = os.environ.get("ENTRAIN_TOKEN", "")
    if not token:
        print("Error: ENTRAIN_TOKEN is not set (the coupler passes the run's token there)",
              file=sys.stderr, flush=True)
        return BAD_INPUT
    try:
        spec = read_input(args.input)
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
        dem = DemScene(spec, args.yade_modules)
        exchange(link, dem, max(1, args.progress_every))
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
