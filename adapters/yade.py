"""The YADE participant: spheres moved by Debian's YADE under gravity, buoyancy, contact and the fluid.

``prepare(run_dir)`` writes ``run_dir/yade_input.json``, rendered from the
scene by :func:`render_input`. ``start()`` listens on the Unix socket
``run_dir/yade.sock`` (``workflow.transport.SocketTransport``, never TCP),
launches ``yade_scripts/entrain_yade_client.py`` under Debian's Python with
the per-run token in its environment (``workflow.processes.Program``, log
``logs/yade.log``), accepts its ``HELLO`` and receives ``STATES(0)``, the
states at t = 0. ``advance(n, t(n), dt, forces(n))`` sends ``FORCES(n)`` and
returns ``STATES(n)``, the states at t(n). ``stop()`` sends ``STOP`` and ends
the client's process group.

Coupling in time is explicit and staggered: the fluid advances from t(n−1) to
t(n) around the particle states at t(n−1); YADE then advances the spheres over
the same interval under the hydrodynamic force of that step, held constant,
in ``substeps`` DEM steps (``workflow.derived``).

Where each force comes from (docs/architecture.md): gravity from YADE's
``NewtonIntegrator``; buoyancy −ρ_f V g from the client; the hydrodynamic force
and torque from ``FORCES`` (the IBM library's sums hold no hydrostatic part).

A client that exits surfaces as ``ProgramFailed`` naming ``yade`` with the
tail of ``logs/yade.log``; one that stops answering as ``PeerTimeout`` after
``coupling.timeout``, carrying the same tail in ``log_tail``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from adapters.base import ParticleParticipant, raise_if_exited
from workflow import processes
from workflow.errors import CouplingError
from workflow.exchange import HydroForces, ParticleStates
from workflow.paths import YADE_MODULE_DIR, YADE_PYTHON, yade_client
from workflow.scene.arrays import ParticleArrays
from workflow.scene.backends import BACKENDS
from workflow.scene.motions import MaterialSpec
from workflow.transport import SocketTransport

if TYPE_CHECKING:
    from workflow.scene import Derived, Scene

__all__ = [
    "YadeParticipant", "render_input",
    "INPUT_NAME", "SOCKET_NAME", "INPUT_FORMAT",
]

INPUT_NAME = "yade_input.json"
SAVED_NAME = "yade-scene.yade"
"""YADE's saved scene in a checkpoint's dem/ (``O.save``, boost binary: exact)."""
SOCKET_NAME = BACKENDS["yade"].socket
INPUT_FORMAT = ("entrain-yade-input", 3)
"""``format`` and ``version`` of the input; the client refuses any other."""

_CELL_PAD_DIAMETERS = 2.0
"""In a periodic cell, room beyond each wall of a non-periodic axis, in largest diameters."""
_WALL_BOX_INSET_RADII = 0.25
"""In a periodic cell, how far a wall's box stops short of the cell faces, in smallest radii."""
_STOP_GRACE_S = 2.0
"""How long a client that was sent STOP is given to exit by itself before SIGTERM."""
_CLIENT_TIMEOUT_FACTOR = 2.0
"""The client waits this many ``coupling.timeout`` for FORCES: the coupler's own wait comes first."""
_PYTHON_VARIABLES = ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "VIRTUAL_ENV")
"""Left out of the client's environment: it runs Debian's Python, not the project's venv."""


def _material_entry(material: MaterialSpec) -> dict:
    return {
        "model": material.model,
        "contact_time": float(material.contact_time),
        "restitution": float(material.restitution),
        "friction": float(material.friction),
        "young_modulus": None if material.young_modulus is None else float(material.young_modulus),
        "poisson_ratio": None if material.poisson_ratio is None else float(material.poisson_ratio),
    }


def render_input(scene: Scene, derived: Derived, spheres: ParticleArrays | None = None) -> dict:
    """The client's input (``yade_input.json``) for ``scene``; SI units, scene coordinates.

    ``spheres`` defaults to the scene's spheres (``derived.particles``), at rest
    in rotation and at their ``initial_velocity``; the input
    carries them as arrays (``spheres.id``, ``spheres.position``, ...) and the
    materials as a table that ``spheres.material`` indexes; the walls are of
    the first material.

    Walls stand on every non-periodic face of the domain. With a periodic axis
    the spheres live in a YADE periodic cell whose corner ``frame_origin`` is
    at ``domain.min`` along the periodic axes and two largest diameters below
    it along the others (the walls sit inside the cell); without one the
    frame is the scene's. ``bound_min``/``bound_max`` are each wall's
    bounding box, which along a periodic axis stops a quarter of the smallest
    radius (at most 1 % of the length) short of the cell faces.
    """
    if spheres is None:
        spheres = derived.particles
    if not spheres.count:
        raise ValueError("scene: got no particles; accepted: at least one for YADE to move")
    # Only the materials some sphere has go to the client, re-indexed; the walls are the
    # first of them (the client holds one contact model, and the DEM step is sized from
    # the materials in use: workflow/scene/dem_step.py)
    used, material = np.unique(spheres.material, return_inverse=True)
    materials = [spheres.materials[m] for m in used]
    models = sorted({m.model for m in materials})
    if len(models) > 1:
        raise ValueError(f"particles.materials: got models {', '.join(models)}; accepted: one model per scene")
    domain = scene.domain
    lo, hi = np.array(domain.min, dtype=float), np.array(domain.max, dtype=float)
    periodic = np.array(domain.periodic, dtype=bool)
    radii = spheres.radius

    if periodic.any():
        pad = np.where(periodic, 0.0, _CELL_PAD_DIAMETERS * 2.0 * radii.max())
        origin = lo - pad
        cell = {"size": (hi - lo + 2.0 * pad).tolist(), "periodic": periodic.tolist()}
        inset = np.where(periodic, np.minimum(_WALL_BOX_INSET_RADII * radii.min(), 0.01 * (hi - lo)), 0.0)
    else:
        origin, cell, inset = np.zeros(3), None, np.zeros(3)

    walls = []
    for axis in range(3):
        if periodic[axis]:
            continue
        for face, position, sense in (("min", lo[axis], 1), ("max", hi[axis], -1)):
            bound_min, bound_max = lo + inset, hi - inset
            bound_min[axis] = bound_max[axis] = position
            walls.append(
                {
                    "face": f"{'xyz'[axis]}-{face}",
                    "axis": axis,
                    "sense": sense,  # the side of the plane the spheres are on
                    "position": float(position),
                    "bound_min": bound_min.tolist(),
                    "bound_max": bound_max.tolist(),
                }
            )

    return {
        "format": INPUT_FORMAT[0],
        "version": INPUT_FORMAT[1],
        "scene": scene.name,
        "units": "SI",
        "gravity": [float(g) for g in scene.gravity],
        "fluid_density": float(scene.fluid.density),
        "fluid_time_step": float(derived.time_step),
        "dem_time_step": float(derived.dem_time_step),
        "substeps": int(derived.dem_substeps),
        # run.adaptive_time_step: each fluid step is t(n) - t(n-1), in substeps equal DEM steps
        "adaptive_time_step": bool(derived.adaptive),
        "max_dem_time_step": (
            float(derived.max_time_step) / int(derived.dem_substeps)
            if derived.max_time_step else None
        ),
        "receive_timeout": _CLIENT_TIMEOUT_FACTOR * float(scene.coupling.timeout),
        # run.release_time: the free spheres are held (blocked, at rest) over every fluid
        # step that starts before it (workflow.exchange.held_over), then released; null: never held
        "release_time": None if scene.run.release_time is None else float(scene.run.release_time),
        "materials": [_material_entry(m) for m in materials],
        "wall_material": 0,
        "frame_origin": origin.tolist(),
        "periodic_cell": cell,
        "walls": walls,
        "spheres": {
            "count": spheres.count,
            "id": spheres.id.tolist(),
            "position": spheres.position.tolist(),
            "radius": spheres.radius.tolist(),
            "density": spheres.density.tolist(),
            "fixed": spheres.fixed.tolist(),
            "material": material.tolist(),
            "velocity": spheres.initial_velocity.tolist(),
            "angular_velocity": np.zeros((spheres.count, 3)).tolist(),
        },
    }


class YadeParticipant(ParticleParticipant):
    """``YadeParticipant(scene, derived, command=None, spheres=None)``: the spheres of ``scene`` in YADE.

    ``derived`` must carry the DEM step (``dem.backend: yade``). ``command``
    replaces the client's argv before ``--input``/``--socket`` (tests only);
    ``spheres`` (``ParticleArrays``) replaces the scene's particles (tests and
    benchmarks of the client alone).
    ``timeout`` (``coupling.timeout``) bounds every receive.
    """

    name = "yade"

    @classmethod
    def for_scene(cls, scene: Scene, derived: Derived) -> YadeParticipant:
        return cls(scene, derived)

    def __init__(
        self, scene: Scene, derived: Derived, command: Sequence[str] | None = None,
        spheres: ParticleArrays | None = None,
    ) -> None:
        super().__init__()
        if derived.dem_time_step is None:
            raise ValueError(
                f"dem.backend: got {scene.dem.backend!r}; accepted: yade (the DEM step is "
                f"derived for a DEM backend only)"
            )
        self.scene = scene
        self.derived = derived
        self.command = list(command) if command is not None else None
        self.timeout = float(scene.coupling.timeout)
        self.spheres = spheres if spheres is not None else derived.particles
        self.ids = self.spheres.id
        self.run_dir: Path | None = None
        self.program: processes.Program | None = None
        self._transport: SocketTransport | None = None
        self._initial: ParticleStates | None = None
        self._write_step: int | None = None
        self._resume: tuple[Path, int, float] | None = None

    @property
    def input_path(self) -> Path:
        return self.run_dir / INPUT_NAME

    @property
    def log_path(self) -> Path:
        return self.run_dir / "logs" / f"{self.name}.log"

    def argv(self) -> list[str]:
        client = self.command if self.command is not None else [YADE_PYTHON, str(yade_client())]
        return [
            *client,
            "--input", str(self.input_path),
            "--socket", str(self.run_dir / SOCKET_NAME),
            "--yade-modules", YADE_MODULE_DIR,
            "--checkpoint-dir", str(self.run_dir / "checkpoints"),
            *(() if self._resume is None else ("--resume", str(self._resume[0]), "--resume-step", str(self._resume[1]),
                                               "--resume-time", repr(self._resume[2]))),
        ]

    def environment(self, token: str) -> dict[str, str]:
        """This process's environment without the venv's Python variables, plus the token.

        YADE's OpenMP threads default to one (one core per sphere-scale DEM is
        plenty); an ``OMP_NUM_THREADS`` already set is kept.
        """
        env = {key: value for key, value in os.environ.items() if key not in _PYTHON_VARIABLES}
        env["ENTRAIN_TOKEN"] = token
        env.setdefault("OMP_NUM_THREADS", "1")
        return env

    def prepare(self, run_dir: Path) -> None:
        """Write ``run_dir/yade_input.json``."""
        self.run_dir = Path(run_dir).resolve()
        self.run_dir.mkdir(parents=True, exist_ok=True)
        text = json.dumps(render_input(self.scene, self.derived, self.spheres), indent=1)
        self.input_path.write_text(text + "\n", encoding="utf-8")

    def start(self) -> None:
        """Listen, launch the client, accept its HELLO and receive ``STATES(0)``."""
        if self.run_dir is None:
            raise RuntimeError(f"{self.name}: prepare(run_dir) must come before start()")
        with self._timed():
            self._transport = SocketTransport(
                self.run_dir, "unix", timeout=self.timeout, peer=self.name, socket_name=SOCKET_NAME
            )
            self.program = processes.Program(
                self.name, self.argv(), self.run_dir, self.log_path,
                self.environment(self._transport.token),
            ).start()
            with self._reporting():
                self._transport.accept(alive=self.program.alive)
                self._transport.expect_records(len(self.ids))  # STATES(0): one per sphere
                step, at = (0, 0.0) if self._resume is None else self._resume[1:]
                states = self._transport.receive_states(step, at, alive=self.program.alive)
            self._initial = self._checked(states, step)

    def request_checkpoint(self, step: int) -> None:
        """``FORCES(step)`` will carry WRITE: the client saves YADE's scene at t(step)."""
        self._write_step = step

    def save_checkpoint(self, step: int, directory: Path) -> None:
        """The scene the client saved after step ``step`` (``O.save``), moved into ``directory``."""
        saved = self.run_dir / "checkpoints" / f".dem-{step}.yade"
        if not saved.is_file():
            raise CouplingError(f"{self.name}: no saved scene {saved} after FORCES({step}) with WRITE")
        os.replace(saved, Path(directory) / SAVED_NAME)

    def resume_from(self, directory: Path, step: int, time: float) -> None:
        """The client loads ``directory``'s saved scene (``O.load``) and answers STATES(step) at ``time``."""
        self._resume = (Path(directory) / SAVED_NAME, int(step), float(time))

    def initial_states(self) -> ParticleStates:
        """``STATES(0)``: the spheres at t = 0, which the fluid imposes during step 1 (resumed:
        ``STATES(n)`` of the loaded scene)."""
        if self._initial is None:
            raise RuntimeError(f"{self.name}: start() must come before initial_states()")
        return self._initial

    def advance(
        self, step: int, time: float, dt: float, forces: HydroForces, next_time: float | None = None
    ) -> ParticleStates:
        """``FORCES(step)`` to YADE; its ``STATES(step)`` at ``time``, imposed during step + 1."""
        with self._timed(), self._reporting():
            self._transport.send_forces(step, time, forces, write=step == self._write_step)
            states = self._transport.receive_states(
                step, time, timeout=self.timeout, alive=self.program.alive
            )
        return self._checked(states, step)

    def stop(self) -> None:
        """``STOP``, a moment to exit, then the client's process group ends; safe to repeat."""
        if self.program is not None:
            if self.program.alive() and self._transport is not None:
                self._transport.send_stop()
                self.program.wait(_STOP_GRACE_S)
            self.program.stop(reason="the coupler stopped the run")
        if self._transport is not None:
            self._transport.close()

    def log_tail(self, lines: int = 20) -> str:
        return self.program.log_tail(lines) if self.program is not None else ""

    def _checked(self, states: ParticleStates, step: int) -> ParticleStates:
        if not np.array_equal(states.id, self.ids):
            raise CouplingError(
                f"{self.name}: STATES({step}) id: got {states.id[:5].tolist()}; expected "
                f"{self.ids[:5].tolist()} (the scene's particles, in order)"
            )
        return states

    @contextmanager
    def _reporting(self) -> Iterator[None]:
        """A broken exchange with a client that exited is the client's failure: say so.

        Unless it is merely silent (a timeout) or wrong (a malformed message),
        the client is given a moment to exit; a non-zero exit raises
        ``ProgramFailed`` with its log tail. Any other ``CouplingError`` leaves
        with the log tail in ``log_tail``.
        """
        try:
            yield
        except CouplingError as error:
            raise_if_exited(self.program, error)
            error.log_tail = self.program.log_tail()
            raise
