"""The fluid participant: stock ``pimpleFoam`` with the ``entrainIBM`` fv::option.

``prepare(run_dir)`` writes ``run_dir/case`` from the scene and meshes it
(``blockMesh``, and ``decomposePar`` when ``n_procs`` > 1), logs in
``run_dir/logs/``. ``start(transport)`` launches the solver with the
transport's address and token in its environment (``ENTRAIN_EXCHANGE``,
``ENTRAIN_TOKEN``) and completes the HELLO handshake. ``exchange`` sends the
states of one step and returns its forces. ``finish`` waits for the solver to
exit after the final step; ``stop`` ends it whatever its state.

A solver that dies surfaces as ``ProgramFailed`` with the tail of
``logs/pimpleFoam.log``, not as a broken connection.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from adapters.base import raise_if_exited
from workflow import processes
from workflow.errors import CouplingError
from workflow.exchange import HydroForces, ParticleStates
from workflow.scene.flow import source_times
from workflow.scene.precursor import mapped_source
from workflow.transport import Transport
from workflow.paths import openfoam_env, require_library
from workflow.case import REFINED_SET, write_case, write_resumed_control_dict
from workflow.checkpoint.foam_times import FLUID, restore_step, time_dict
from workflow.timesplit import fluid_figures
from workflow.cluster import LAUNCHER_VARIABLE, launcher_argv

if TYPE_CHECKING:
    from workflow.scene import Derived, Scene

__all__ = ["OpenFOAMFluid"]

_STOP_GRACE_S = 1.0
"""How long a solver that was sent STOP is given to exit by itself before SIGTERM."""
_MESHING_TIMEOUT_S = 3600.0


class OpenFOAMFluid:
    """``OpenFOAMFluid(scene, derived, n_procs=1, command=None)``.

    ``command`` replaces the solver's argv (the coupler's tests put a fake
    fluid there); by default it is ``pimpleFoam``, or
    ``mpirun -np N --oversubscribe pimpleFoam -parallel`` when ``n_procs`` > 1,
    or ``$ENTRAIN_MPI_LAUNCHER`` (``{np}`` for N) before ``pimpleFoam -parallel``
    when that is set (``workflow/cluster.py``).
    """

    name = "pimpleFoam"

    def __init__(
        self,
        scene: Scene,
        derived: Derived,
        n_procs: int = 1,
        command: Sequence[str] | None = None,
    ) -> None:
        if n_procs < 1:
            raise ValueError(f"n_procs: got {n_procs}; accepted: an integer >= 1")
        self.scene = scene
        self.derived = derived
        self.n_procs = n_procs
        self.command = list(command) if command is not None else None
        self.run_dir: Path | None = None
        self.program: processes.Program | None = None
        self._transport: Transport | None = None

    @property
    def case_dir(self) -> Path:
        return self.run_dir / "case"

    @property
    def log_dir(self) -> Path:
        return self.run_dir / "logs"

    def argv(self) -> list[str]:
        if self.command is not None:
            return self.command
        if self.n_procs > 1:
            template = os.environ.get(LAUNCHER_VARIABLE)
            if template:  # a cluster's launcher (the job script of `entrain case` exports it)
                return launcher_argv(template, self.n_procs)
            return ["mpirun", "-np", str(self.n_procs), "--oversubscribe", "pimpleFoam", "-parallel"]
        return ["pimpleFoam"]

    def environment(self, transport: Transport) -> dict[str, str]:
        """OpenFOAM's environment and what the library needs from the coupler.

        ``ENTRAIN_COUPLER_PID`` lets the library notice a coupler that died
        while it polls for files (docs/wire-format.md, "Liveness"); the token
        is passed here only, never written to a file.
        """

        return {
            **openfoam_env(),
            "ENTRAIN_EXCHANGE": transport.address,
            "ENTRAIN_TOKEN": transport.token,
            "ENTRAIN_COUPLER_PID": str(os.getpid()),
        }

    def prepare(self, run_dir: Path) -> None:
        """Write ``run_dir/case`` and mesh it; raises ``ProgramFailed`` if meshing fails."""

        self.run_dir = Path(run_dir).resolve()
        write_case(self.scene, self.derived, self.case_dir, require_library(), n_procs=self.n_procs)
        env = openfoam_env()
        processes.run_to_completion(
            "blockMesh", ["blockMesh"], self.case_dir, self.log_dir, env, _MESHING_TIMEOUT_S
        )
        for _ in range(self.derived.refinement_levels):  # the uniform box's cells split 2 x 2 x 2
            processes.run_to_completion(
                "topoSet", ["topoSet"], self.case_dir, self.log_dir, env, _MESHING_TIMEOUT_S
            )
            processes.run_to_completion(
                "refineHexMesh", ["refineHexMesh", REFINED_SET, "-overwrite"], self.case_dir,
                self.log_dir, env, _MESHING_TIMEOUT_S,
            )
        mapped = mapped_source(self.scene, self.run_dir)  # flow.initial map, or run.precursor's last time
        if mapped is not None:
            source, source_time = mapped
            written = source_times(source)
            if not any(abs(t - source_time) <= 1e-9 * max(1.0, t) for t in written):  # a precursor on ranks
                processes.run_to_completion(
                    "reconstructPar", ["reconstructPar", "-time", f"{source_time:.12g}"], source,
                    self.log_dir, env, _MESHING_TIMEOUT_S,
                )
            # v1912's mapFieldsPar: the source's cell values interpolated onto this mesh at
            # t = 0 (-consistent: the same geometry and patch names; cellVolumeWeight, its
            # default, conserves the volume integral); the boundary conditions stay this case's
            # own. Only the fields this case writes at t = 0 (U, p, the LES model's): not the
            # IBM library's forcing or the running means of the source, which start afresh
            fields = "(" + " ".join(sorted(p.name for p in (self.case_dir / "0").iterdir() if p.is_file())) + ")"
            processes.run_to_completion(
                "mapFieldsPar",
                ["mapFieldsPar", str(source), "-consistent", "-sourceTime", f"{source_time:.12g}",
                 "-fields", fields],
                self.case_dir, self.log_dir, env, _MESHING_TIMEOUT_S,
            )
        if self.n_procs > 1:
            processes.run_to_completion(
                "decomposePar", ["decomposePar", "-force"], self.case_dir, self.log_dir, env,
                _MESHING_TIMEOUT_S,
            )

    def prepare_resume(self, run_dir: Path, checkpoint: Path) -> None:
        """Put the case back at a checkpoint's step (``workflow.checkpoint.foam_times``): later time
        directories removed, the checkpoint's copied back, controlDict from the scene (whose
        end_time may have grown) with ``startFrom latestTime``; nothing is meshed again.

        With the adaptive step deltaT is the step the library had set for the next step
        (the ``deltaT`` of the checkpoint's ``uniform/time``, written at full precision).
        """

        self.run_dir = Path(run_dir).resolve()
        restore_step(self.case_dir, checkpoint)
        delta_t = None
        if getattr(self.derived, "adaptive", False):
            saved = next(p for p in sorted((Path(checkpoint) / FLUID).rglob("time")) if p.parent.name == "uniform")
            delta_t = float(time_dict(saved.parent.parent)["deltaT"])
        write_resumed_control_dict(self.scene, self.derived, self.case_dir, require_library(), delta_t)

    def start(self, transport: Transport) -> None:
        """Launch the solver and wait (``coupling.timeout``) for its HELLO."""
        if self.run_dir is None:
            raise RuntimeError(f"{self.name}: prepare(run_dir) must come before start()")
        self._transport = transport
        self.program = processes.Program(
            self.name,
            self.argv(),
            self.case_dir,
            self.log_dir / f"{self.name}.log",
            self.environment(transport),
        ).start()
        try:
            transport.accept(alive=self.program.alive)
        except CouplingError as error:
            self._raise_if_exited(error)
            raise

    def exchange(
        self, step: int, time: float, states: ParticleStates, final: bool, write: bool = False
    ) -> HydroForces:
        """Send ``STATES(step)`` and return ``FORCES(step)``, checked against the states' ids.

        ``write``: OpenFOAM writes step ``step`` (a checkpoint's; ``WRITE``).
        """
        transport = self._transport
        try:
            transport.send_states(step, time, states, final, write)
            forces = transport.receive_forces(step, alive=self.program.alive)
        except CouplingError as error:
            self._raise_if_exited(error)
            raise
        if not np.array_equal(forces.id, states.id):
            raise CouplingError(
                f"{self.name}: FORCES({step}) id: got {forces.id[:5].tolist()}...; "
                f"expected the ids of STATES({step}) in the same order"
            )
        return forces

    def finish(self, timeout: float) -> None:
        """Wait up to ``timeout`` s for the solver to exit after the final step."""
        if self.program.wait(timeout) is None:
            raise CouplingError(
                f"{self.name} did not exit within {timeout:g} s after the final step"
            )
        self.program.check()

    def stop(self) -> None:
        """Ask the solver to stop (STOP), give it a moment, then end its process group."""
        if self.program is None:
            return
        if self.program.alive() and self._transport is not None:
            self._transport.send_stop()
            self.program.wait(_STOP_GRACE_S)
        self.program.stop(reason="the coupler stopped the run")

    def log_tail(self, lines: int = 20) -> str:
        return self.program.log_tail(lines) if self.program is not None else ""

    def time_figures(self, sim_time: float) -> dict:
        """The solves' and the IBM library's seconds the run left in the case (``workflow.timesplit``)."""

        if self.run_dir is None:
            return {}
        return fluid_figures(self.case_dir, self.log_dir / f"{self.name}.log", sim_time)

    def _raise_if_exited(self, error: CouplingError) -> None:
        raise_if_exited(self.program, error)
