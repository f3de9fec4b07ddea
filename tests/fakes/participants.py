"""``FakeFluid`` and a stand-in scene, for the coupler's integration tests only."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from adapters.openfoam import OpenFOAMFluid
from workflow.scene import ConstantMotion, FixedMotion, ParticleArrays
from workflow.scene.models import CheckpointSpec

FAKE_FLUID = Path(__file__).with_name("fake_fluid.py")


class FakeFluid(OpenFOAMFluid):
    """The real fluid adapter (launch, handshake, exchange, stop) around fake_fluid.py.

    Only what needs OpenFOAM is replaced: no case is written or meshed, and the
    program gets the test's own environment instead of the OpenFOAM one.
    """

    name = "fake_fluid"

    def __init__(self, scene: object, derived: object, *options: str) -> None:
        super().__init__(scene, derived, command=[sys.executable, str(FAKE_FLUID), *options])

    def prepare(self, run_dir: Path) -> None:
        self.run_dir = Path(run_dir).resolve()
        self.case_dir.mkdir(parents=True, exist_ok=True)

    def prepare_resume(self, run_dir: Path, checkpoint: Path) -> None:
        from workflow.checkpoint.foam_times import restore_step

        self.run_dir = Path(run_dir).resolve()
        restore_step(self.case_dir, checkpoint)

    def environment(self, transport: object) -> dict[str, str]:
        return {
            **os.environ,
            "ENTRAIN_EXCHANGE": transport.address,
            "ENTRAIN_TOKEN": transport.token,
        }


def _particle(pid: int, position, velocity, angular_velocity=(0.0, 0.0, 0.0), fixed=False):
    kind = "fixed" if fixed else "constant"
    return SimpleNamespace(
        id=pid,
        diameter=0.01,
        radius=0.005,
        density=2650.0,
        position=np.asarray(position, dtype=float),
        fixed=fixed,
        motion=SimpleNamespace(
            kind=kind, velocity=velocity, angular_velocity=angular_velocity,
            amplitude=None, frequency=None, table=None,
        ),
    )


def arrays_of(particles) -> ParticleArrays:
    """The ParticleArrays of the stand-in records (each with its own motion)."""
    motions = [
        FixedMotion() if p.fixed else ConstantMotion(
            kind="constant", velocity=tuple(p.motion.velocity), angular_velocity=tuple(p.motion.angular_velocity))
        for p in particles
    ]
    return ParticleArrays.of(
        [p.position for p in particles], [p.diameter for p in particles], [p.density for p in particles],
        fixed=[p.fixed for p in particles], id=[p.id for p in particles], motions=motions,
    )


def stand_in_scene(
    transport: str = "socket",
    socket: str = "unix",
    timeout: float = 10.0,
    steps: int = 12,
    time_step: float = 1e-3,
    output_every: int = 1,
    vtp_every: int = 5,
    reference: dict | None = None,
    inflow_velocity: float | None = None,
    adaptive: bool = False,
    max_time_step: float | None = None,
    cfl: float = 0.5,
    release_time: float | None = None,
) -> tuple[SimpleNamespace, SimpleNamespace]:
    """A (scene, derived) pair with the attributes the coupler, outputs and metrics read."""
    particles = [
        _particle(0, (0.0, 0.0, 0.0), (0.1, 0.0, -0.02), angular_velocity=(0.0, 2.0, 0.0)),
        _particle(1, (0.03, 0.01, 0.0), (0.0, 0.0, 0.0), fixed=True),
        _particle(2, (-0.02, 0.0, 0.01), (0.0, -0.05, 0.0)),
    ]
    scene = SimpleNamespace(
        name="stand-in",
        fluid=SimpleNamespace(density=1000.0, kinematic_viscosity=1e-6),
        domain=SimpleNamespace(min=(-1.0, -1.0, -1.0), max=(1.0, 1.0, 1.0), periodic=(False, False, False)),
        flow=SimpleNamespace(inflow_velocity=inflow_velocity, drive=None),
        gravity=(0.0, 0.0, -9.81),
        coupling=SimpleNamespace(transport=transport, socket=socket, timeout=timeout),
        run=SimpleNamespace(end_time=steps * time_step, output_every=output_every, vtp_every=vtp_every, cfl=cfl,
                            release_time=release_time, checkpoint=CheckpointSpec()),
        dem=SimpleNamespace(backend="prescribed"),
        reference=reference,
        particle_list=lambda: particles,
        to_yaml=lambda: f"name: stand-in\ncoupling: {{transport: {transport}, socket: {socket}}}\n",
    )
    derived = SimpleNamespace(
        time_step=time_step, steps=steps, cells=1000, cell_size=1e-3, reynolds=1.0,
        velocity_scale=0.1, adaptive=adaptive, max_time_step=max_time_step,
        particles=arrays_of(particles), output_every=output_every, vtp_every=vtp_every,
    )
    return scene, derived
