"""The DEM scene of the YADE client: N spheres, walls, a periodic cell; states out, forces in.

Runs under Debian's ``/usr/bin/python3`` with YADE imported as a module (see
``entrain_yade_client.py``). ``spheres_from_input`` checks the sphere arrays of
``yade_input.json`` (``adapters/yade.py`` renders them); ``DemScene`` builds
them in YADE and, per fluid step, gathers the states of every sphere and holds
the hydrodynamic load on them, with no Python loop over the bodies:

- states: ``Subdomain.getStateValuesFromIds`` (YADE's MPI helper, usable
  without MPI) returns position, velocity, angular velocity and orientation of
  the listed bodies as one flat list, read into numpy through ``array('d')``;
  only the free spheres are read (a fixed one never moves);
- forces: ``ForceContainer.setPermF``/``setPermT`` (permanent: set once per
  fluid step, applied at every DEM substep) mapped over the free spheres'
  ids by ``map`` in C; YADE has no call that takes many bodies' forces.
  ``benchmarks/yade_exchange.py`` measures both against the per-body loops.

Fixed spheres are held by YADE (``blockedDOFs`` "xyzXYZ", zero velocity) and
flagged ``FIXED`` in the states. Like the walls they weigh 1e20 heaviest
spheres: the linear contact law takes its stiffness from the pair's effective
mass m1 m2 / (m1 + m2), so against a fixed sphere that is the free sphere's
own mass and the restitution is the material's.

With ``release_time`` every free sphere is held the same way over the fluid
steps that start before it (``workflow.exchange.held_over``), at rest and with
its own mass, its states those of the input (not read back: bitwise in
place), and released once, before the first DEM step of the first free fluid
step: degrees of freedom unblocked, velocities zero.

In a periodic cell YADE keeps positions unwrapped; the states report them
wrapped into the cell [domain.min, domain.max) along the periodic axes, where
the IBM library builds the stencils (it wraps its cell indices itself).
"""

from __future__ import annotations

import math
import os
import sys
from array import array
from collections import deque
from pathlib import Path

import numpy as np

from workflow.exchange import STATE_DTYPE as STATE_RECORD  # the repository root is on sys.path (the client puts it there)
from workflow.exchange import FLAG_FIXED, held_over
from workflow.exchange import CouplingError as ClientError

__all__ = ["DemScene", "spheres_from_input", "log", "FLAG_FIXED"]

WALL_MASS_FACTOR = 1e20
"""A wall or a fixed sphere weighs this many heaviest spheres: a contact's effective mass is m to round-off."""
CLOCK_TOLERANCE = 1e-2
"""|DEM time − t(n)| allowed after the substeps of a fluid step, in DEM steps (a missed step is 1)."""
STATE_VALUES = 13
"""Numbers per body from ``getStateValuesFromIds``: position 3, velocity 3, angular velocity 3, orientation 4."""

_SPHERE_ARRAYS = {  # key: (dtype, components)
    "id": (np.int64, None),
    "position": (float, 3),
    "radius": (float, None),
    "density": (float, None),
    "fixed": (bool, None),
    "material": (np.int64, None),
    "velocity": (float, 3),
    "angular_velocity": (float, 3),
}


def log(text: str) -> None:
    print(f"[entrain-yade] {text}", file=sys.stderr, flush=True)


def spheres_from_input(spec: dict) -> dict[str, np.ndarray]:
    """The checked sphere arrays of the input; ``ClientError`` naming the first bad key."""
    spheres = spec.get("spheres")
    if not isinstance(spheres, dict) or not isinstance(spheres.get("count"), int) or spheres["count"] < 1:
        raise ClientError("input spheres: got no {count, id, position, ...} arrays; accepted: count >= 1")
    count, materials = spheres["count"], len(spec.get("materials") or ())
    arrays = {}
    for key, (dtype, components) in _SPHERE_ARRAYS.items():
        shape = (count,) if components is None else (count, components)
        try:
            values = np.array(spheres.get(key), dtype=dtype)
        except (TypeError, ValueError):
            values = np.empty(0)
        if values.shape != shape:
            raise ClientError(f"input spheres.{key}: got shape {values.shape}; accepted: {shape} (count {count})")
        if values.dtype == float and not np.isfinite(values).all():
            raise ClientError(f"input spheres.{key}: got a non-finite value; accepted: finite numbers")
        arrays[key] = values
    for key in ("radius", "density"):
        if not (arrays[key] > 0).all():
            raise ClientError(f"input spheres.{key}: got {float(arrays[key].min())!r}; accepted: > 0")
    if not ((arrays["material"] >= 0) & (arrays["material"] < materials)).all():
        raise ClientError(f"input spheres.material: got an index outside 0 to {materials - 1} (the materials table)")
    if len(np.unique(arrays["id"])) != count:
        raise ClientError("input spheres.id: got repeated ids; accepted: one id per sphere")
    return arrays


def _import_yade(modules: str):
    """YADE as a module: no launcher, no servers."""
    sys.path.insert(0, modules)
    try:
        # deferred: importable only inside YADE, once DemScene has put its modules on sys.path
        import yade  # noqa: F401 - registers the classes used below (deferred: above)
        from yade import O, utils, wrapper  # deferred: importable only inside YADE
    except ImportError as error:
        raise ClientError(f"cannot import yade from {modules}: {error}") from None
    if not hasattr(wrapper, "Subdomain") or not hasattr(wrapper.Subdomain, "getStateValuesFromIds"):
        raise ClientError(f"yade from {modules} has no Subdomain.getStateValuesFromIds (built without MPI?)")
    return O, utils, wrapper


def _materials(O, w, table: list[dict]) -> tuple[list[int], list, list, str]:
    """YADE's materials (their ids in O.materials), the Ip2 and Law2 functors, and a description."""
    models = {m["model"] for m in table}
    if len(models) != 1:
        raise ClientError(f"input materials: got models {sorted(models)}; accepted: one model per run")
    hertz = models == {"hertz"}
    ids = []
    for m in table:
        friction = math.atan(m["friction"])
        if hertz:  # Hertz-Mindlin: the grains' elastic moduli; damping from the restitution
            material = w.FrictMat(young=m["young_modulus"], poisson=m["poisson_ratio"],
                                  frictionAngle=friction, density=1000.0)
        else:
            material = w.ViscElMat(tc=m["contact_time"], en=m["restitution"], et=m["restitution"],
                                   frictionAngle=friction, density=1000.0)
        ids.append(O.materials.append(material))  # the density plays no part: masses are set per sphere
    if hertz:
        # One restitution per pair of materials (their mean), by YADE material id.
        pairs = [(ids[i], ids[j], 0.5 * (table[i]["restitution"] + table[j]["restitution"]))
                 for i in range(len(ids)) for j in range(i, len(ids))]
        restitution = w.MatchMaker(matches=pairs, algo="val", val=table[0]["restitution"])
        physics = [w.Ip2_FrictMat_FrictMat_MindlinPhys(en=restitution, es=restitution)]
        law = [w.Law2_ScGeom_MindlinPhys_Mindlin()]
        contact = "Hertz-Mindlin, " + "; ".join(
            f"E {m['young_modulus']:.6g} Pa, nu {m['poisson_ratio']:.6g}" for m in table)
    else:
        physics = [w.Ip2_ViscElMat_ViscElMat_ViscElPhys()]
        law = [w.Law2_ScGeom_ViscElPhys_Basic()]
        contact = "linear, contact time " + "; ".join(f"{m['contact_time']:.6g} s" for m in table)
    contact += ", restitution " + "; ".join(f"{m['restitution']:.6g}" for m in table)
    contact += ", friction " + "; ".join(f"{m['friction']:.6g}" for m in table)
    return ids, physics, law, contact


class DemScene:
    """The spheres, walls and engines of one run, in YADE's frame.

    YADE's frame is the scene's shifted by ``frame_origin`` (non-zero only in a
    periodic cell, whose corner is YADE's origin); positions are converted on
    the way in and out. The spheres are YADE's bodies 0 to n − 1, in the
    input's order; the walls follow.
    """

    def __init__(self, spec: dict, modules: str, spheres: dict[str, np.ndarray] | None = None) -> None:
        """``spheres``: the input's arrays as ``spheres_from_input`` checked them (checked here when None)."""
        O, utils, w = _import_yade(modules)
        self.O, self._w = O, w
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
        spheres = spheres_from_input(spec) if spheres is None else spheres

        O.reset()
        cell = spec["periodic_cell"]
        periodic = cell is not None
        self.cell_size = np.array(cell["size"], dtype=float) if periodic else np.zeros(3)
        self.wrapped = np.array(cell.get("periodic", [True] * 3) if periodic else [False] * 3, dtype=bool)
        if periodic:
            O.periodic = True
            O.cell.setBox(*self.cell_size)
        materials, physics, law, contact = _materials(O, w, spec["materials"])

        count = len(spheres["id"])
        radius, density, fixed = spheres["radius"], spheres["density"], spheres["fixed"]
        volume = 4.0 / 3.0 * math.pi * radius**3
        mass = density * volume
        heaviest = float(mass.max())
        mass = np.where(fixed, WALL_MASS_FACTOR * heaviest, mass)
        inertia = 0.4 * mass * radius**2
        # run.release_time: the free spheres are held (blocked, at rest) until then
        self.release_time = spec.get("release_time")
        held = ~fixed if self.release_time is not None else np.zeros(count, dtype=bool)
        self._held_bodies = np.flatnonzero(held).tolist()
        self.holding = bool(held.any())
        self.fluid_time = 0.0  # t(n - 1) of the next advance, the coupler's (FORCES(n - 1)'s time)
        velocity = np.where((fixed | held)[:, None], 0.0, spheres["velocity"])
        angular_velocity = np.where((fixed | held)[:, None], 0.0, spheres["angular_velocity"])
        rows = zip((spheres["position"] - self.origin).tolist(), radius.tolist(), spheres["material"].tolist(),
                   mass.tolist(), inertia.tolist(), velocity.tolist(), angular_velocity.tolist())
        for k, (centre, r, index, m, i, v, omega) in enumerate(rows):  # once, at start-up
            body = utils.sphere(centre, r, material=materials[index])
            body.state.mass = m
            body.state.inertia = (i, i, i)
            body.state.vel = v
            body.state.angVel = omega
            if fixed[k] or held[k]:
                body.state.blockedDOFs = "xyzXYZ"
            if O.bodies.append(body) != k:
                raise ClientError(f"YADE gave sphere {k} another body id")

        wall_material = materials[int(spec.get("wall_material", 0))]
        for wall in spec["walls"]:
            body = utils.wall(
                wall["position"] - self.origin[wall["axis"]],
                axis=wall["axis"],
                sense=wall["sense"],
                material=wall_material,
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

        # The per-step path: index arrays and bound methods, built once.
        self.ids = spheres["id"]
        self.free = np.flatnonzero(~fixed)
        self._free_bodies = self.free.tolist()  # YADE body ids (= rows) of the free spheres
        self._rows = slice(None) if len(self.free) == count else self.free  # a slice copies less
        self._read_states = w.Subdomain().getStateValuesFromIds
        self._set_force, self._set_torque = O.forces.setPermF, O.forces.setPermT
        self.buoyancy = (-fluid_density * volume[:, None] * gravity)[self.free]
        self.records = np.zeros(count, STATE_RECORD)
        self.records["id"] = self.ids
        self.records["flags"] = np.where(fixed, FLAG_FIXED, 0)
        self.records["radius"] = radius
        self.records["position"] = spheres["position"]
        self.records["velocity"] = velocity
        self.records["angular_velocity"] = angular_velocity
        self.hold(np.zeros((count, 3)), np.zeros((count, 3)))  # buoyancy from the first step
        log(
            f"{count} spheres ({int(fixed.sum())} fixed"
            f"{f', {len(self._held_bodies)} held until {self.release_time:.6g} s' if self.holding else ''}), "
            f"{len(spec['walls'])} walls"
            f"{', periodic cell ' + str(cell['size']) if periodic else ''}; "
            f"DEM step {self.dt:.6g} s x {self.substeps} per fluid step; contact {contact}; "
            f"gravity {gravity.tolist()}"
        )

    @property
    def time(self) -> float:
        return float(self.O.time)

    def save(self, path: Path) -> None:
        """YADE's whole scene (bodies, interactions with their contact history, engines, clock)
        to ``path`` (``O.save``; a ``.yade`` file is a boost binary archive: every double exact),
        written beside it and renamed."""
        partial = path.with_name(path.name + ".partial")
        self.O.save(str(partial))
        os.replace(partial, path)

    def restore(self, path: Path, step: int, time: float | None = None) -> None:
        """Continue from a scene ``save`` wrote after fluid step ``step`` at the coupler's ``time``: ``O.load``,
        the coupler's clock (YADE's, summed over the substeps, may differ by round-off: checked to
        ``CLOCK_TOLERANCE`` DEM steps), whether the held spheres were released before (from the loaded
        bodies, not the input), then the per-step path's bound methods again (they belong to the scene
        loaded over)."""
        O, w = self.O, self._w
        O.load(str(path))
        self.dt = float(O.dt)
        self.step = int(step)
        self.fluid_time = float(O.time) if time is None else float(time)
        if abs(float(O.time) - self.fluid_time) > CLOCK_TOLERANCE * self.dt:
            raise ClientError(f"the scene saved after step {step} is at t = {float(O.time)!r} s, not the coupler's "
                              f"t({step}) = {self.fluid_time!r} s")
        # held until run.release_time: still held only if the loaded bodies are still blocked (a loop over
        # the held spheres, once)
        self.holding = self.holding and any(O.bodies[k].state.blockedDOFs for k in self._held_bodies)
        self._read_states = w.Subdomain().getStateValuesFromIds
        self._set_force, self._set_torque = O.forces.setPermF, O.forces.setPermT

    def hold(self, force: np.ndarray, torque: np.ndarray) -> None:
        """Hold the hydrodynamic ``force`` and ``torque`` (plus buoyancy) on the free spheres until the next call.

        Rows in the spheres' order; the fixed spheres' rows are ignored.
        """
        bodies, rows = self._free_bodies, self._rows
        # zip over three flat lists makes each (x, y, z) as the call takes it (and reuses the tuple)
        deque(map(self._set_force, bodies, zip(*(force[rows] + self.buoyancy).T.tolist())), maxlen=0)
        deque(map(self._set_torque, bodies, zip(*torque[rows].T.tolist())), maxlen=0)

    def advance(self, step: int, target: float) -> None:
        """``substeps`` DEM steps; the DEM clock must land on ``target`` = t(step).

        At an adaptive fluid step the DEM step is (target − now) / substeps, so the
        DEM follows the fluid's step; at a fixed one it stays the input's.
        """
        if self.holding and not held_over(self.fluid_time, self.release_time):
            self.release()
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
        self.fluid_time = target

    def release(self) -> None:
        """Unblock the held spheres, from rest (once: a loop over them, not in the per-step path)."""
        for k in self._held_bodies:
            state = self.O.bodies[k].state
            state.blockedDOFs = ""
            state.vel = (0.0, 0.0, 0.0)
            state.angVel = (0.0, 0.0, 0.0)
        self.holding = False
        log(f"released {len(self._held_bodies)} spheres at t = {self.fluid_time:.6g} s (run.release_time "
            f"{self.release_time:.6g} s)")

    def states(self) -> np.ndarray:
        """The state records of every sphere, in the input's order (a view reused by the next call)."""
        records = self.records
        if len(self.free) and not self.holding:  # held: the input's states, at rest
            values = np.frombuffer(array("d", self._read_states(self._free_bodies)), dtype=float)
            values = values.reshape(-1, STATE_VALUES)
            position = values[:, 0:3]
            if self.wrapped.any():  # into the cell, [0, size) in YADE's frame
                position = np.where(self.wrapped, np.mod(position, self.cell_size), position)
            rows = self._rows
            records["position"][rows] = position + self.origin
            records["velocity"][rows] = values[:, 3:6]
            records["angular_velocity"][rows] = values[:, 6:9]
            finite = np.isfinite(values[:, 0:6]).all(axis=1)
            if not finite.all():
                raise ClientError(
                    f"sphere {int(self.ids[self.free[~finite][0]])} has a non-finite position or "
                    f"velocity at t = {self.time!r} s"
                )
        return records
