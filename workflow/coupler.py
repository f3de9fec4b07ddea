"""The coupling loop: one fluid participant, one particle participant, one step at a time.

    init      write scene.yaml, make logs/; prepare both participants; open the
              transport and start the fluid (HELLO); open the outputs
    phases    with run.release_time, every step that starts before it is the
              spin-up: the free spheres, held there by the particle participant,
              go to the fluid flagged FIXED (workflow/phases.py); summary.json
              lists the phases
    per fluid step n = 1 … N, t(n) = n dt (or, with run.adaptive_time_step,
    t(n) = t(n−1) + dt(n) from workflow/timestep.py, N when t(N) = end_time):
      exchange  send STATES(n) (FINAL on step N), receive FORCES(n)
      step      choose dt(n+1) from FORCES(n)'s Courant number (adaptive)
      advance   the particle participant to t(n) under FORCES(n)
      output    every run.output_every steps and at step N, append step n to
                particles.h5 (flushed): the particles at t(n) and FORCES(n); a
                .vtp every run.vtp_every steps and at step N
      checkpoint  on the steps run.checkpoint asks for (or after SIGINT/SIGTERM):
                STATES(n) carries WRITE, the coupler's and the particles' state
                at t(n) go into checkpoints/.partial-n/, sealed with the
                fluid's time directory of step n once FORCES(n + 1) is back
                (workflow/checkpoint/); a signal then stops the run
    finish    wait for the fluid to exit; close the outputs; summary.json

``resume`` (``entrain run --resume``, ``workflow.checkpoint.resume``) starts
the loop at step n + 1 of a checkpoint instead of step 1: the fluid from the
time directory of step n, the particles from their saved state, the outputs
cut back to step n.

On any error (a participant exits or hangs past ``coupling.timeout``, a
malformed message) the peers are told to stop, every program is stopped, and
``summary.json`` records ``status: failed`` with a one-line ``reason`` and the
fluid's log tail; ``particles.h5`` keeps every row written. Ctrl-C (SIGINT)
and SIGTERM, in any phase, do the same with ``status: interrupted``; any
number of them during the clean-up only wait for it (``processes.Supervision``),
then the first one is raised again (``Interrupted``; the CLI exits 128 +
signum). ``summary.json``'s ``time_split`` says where the wall time went
(``workflow/timesplit.py``, ``docs/outputs.md``).
"""

from __future__ import annotations

import logging
import resource
import signal
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from adapters.base import FluidParticipant, ParticleParticipant
from workflow import processes, timesplit
from workflow.checkpoint import CheckpointWriter, CouplerState, Schedule
from workflow.drive_report import drive_report
from workflow.errors import CouplingError, ProgramFailed
from workflow.metrics import results_for
from workflow.run_record import RunRecord
from workflow.outputs import ParticleHistory, ParticleSeries, write_summary
from workflow.phases import Release
from workflow.stability import Unstable, check_forces, check_states
from workflow.timestep import AdaptiveSteps, FixedSteps, Step, surface_speed
from workflow.transport import open_transport
from workflow.scene.derived import derive
from adapters.openfoam import OpenFOAMFluid
from workflow.scene.backends import BACKENDS, participant_class

if TYPE_CHECKING:
    from workflow.checkpoint.resume import Resume
    from workflow.scene import Derived, Scene

__all__ = ["run_scene"]

log = logging.getLogger(__name__)

_LOGGERS = ("workflow", "adapters")


def run_scene(
    scene: Scene,
    run_dir: Path,
    n_procs: int = 1,
    fluid: FluidParticipant | None = None,
    particles: ParticleParticipant | None = None,
    progress: bool = True,
    derived: Derived | None = None,
    resume: Resume | None = None,
    stages: dict | None = None,
) -> dict:
    """Run ``scene`` in ``run_dir`` and return its summary (also in ``summary.json``).

    ``fluid`` defaults to ``OpenFOAMFluid(scene, derived, n_procs)``,
    ``particles`` to the participant of ``scene.dem.backend``, ``derived`` to
    ``derive(scene)``. A failed run returns its summary with ``status``
    ``"failed"`` (or ``"unstable"``); Ctrl-C and SIGTERM, at any point, leave
    ``status`` ``"interrupted"`` and are raised again as
    ``processes.Interrupted`` once every program is stopped and the summary
    written. A signal that lands only during the clean-up of a run that had
    completed leaves it ``"completed"`` and is raised all the same. In the
    step loop the first signal makes a checkpoint first (at the next step
    boundary that can have one); a second stops at once. ``resume`` (a
    ``workflow.checkpoint.resume.Resume``) continues a run from its checkpoint.
    ``stages`` (``workflow.stages``: the stages before this one, ``{"precursor": {...}}``) goes
    into the summary as it is.
    """
    started, cpu_started = time.perf_counter(), _cpu_seconds()
    clock = timesplit.Clock(started)
    clock.span("startup")
    run_dir = Path(run_dir).resolve()
    if derived is None:
        derived = derive(scene)
    if fluid is None:
        fluid = OpenFOAMFluid(scene, derived, n_procs)
    if particles is None:
        particles = _particle_participant(scene, derived)

    dt, steps = float(derived.time_step), int(derived.steps)
    h = float(derived.cell_size)
    adaptive = bool(derived.adaptive)
    if adaptive:
        clock_steps = AdaptiveSteps(dt, scene.run.end_time, scene.run.cfl, derived.max_time_step, h)
    else:
        clock_steps = FixedSteps(dt, steps)
    summary: dict = {
        "status": "running",
        "reason": None,
        "scene": scene.name,
        "run_dir": str(run_dir),
        "steps": 0,
        "steps_planned": steps,  # with run.adaptive_time_step: the estimate at the initial step
        "sim_time": 0.0,
        "time_step": dt,
        "adaptive_time_step": adaptive,
        "cells": int(derived.cells),
        "particles": int(derived.particles.count),
        "output_every": int(derived.output_every),  # steps between rows of particles.h5
        "vtp_every": int(derived.vtp_every),  # steps between .vtp files
        "n_procs": n_procs,
        "transport": _transport_name(scene),
        "fluid": fluid.name,
        "particle_participant": particles.name,
        "wall_s": {"total": 0.0},
    }
    if stages is not None:  # a staged run's main stage (workflow/stages.py)
        summary.update(stage="main", stages=stages)
    if resume is not None:
        summary["resumed_from"] = {"step": resume.state.step, "time": resume.state.time,
                                   "checkpoint": str(resume.checkpoint.path)}
        summary.update(steps=resume.state.step, sim_time=resume.state.time)
    checkpointing = scene.run.checkpoint
    writer = CheckpointWriter(run_dir, checkpointing.keep, scene, fluid, particles)
    (run_dir / "logs").mkdir(parents=True, exist_ok=True)
    transport = history = None
    release = Release(scene.run.release_time, derived.particles.free, derived.particles.position)
    outcome: BaseException | None = None
    phase = "init"

    with processes.supervised() as supervision, _coupler_log(run_dir / "logs" / "coupler.log"):
        try:
            # Written inside the try: once there is a summary, it ends with the run's status.
            write_summary(run_dir / "summary.json", summary)  # no stale summary while it runs
            # ---- init ----------------------------------------------------------------
            (run_dir / "scene.yaml").write_text(scene.to_yaml(), encoding="utf-8")
            # The fluid's transport first: a refused socket path or exchange
            # directory stops the run before any program has started.
            coupling = scene.coupling
            transport = open_transport(
                coupling.transport, run_dir, coupling.socket, coupling.timeout, peer=fluid.name
            )
            if resume is None:
                fluid.prepare(run_dir)
            else:
                fluid.prepare_resume(run_dir, resume.checkpoint.path)
            particles.prepare(run_dir)
            if resume is not None:
                particles.resume_from(resume.checkpoint.path / "dem", resume.state.step, resume.state.time)
            particles.start()
            fluid.start(transport)
            if resume is None:
                history = ParticleHistory(run_dir / "particles.h5", scene, derived.particles)
                output_every, vtp_every = derived.output_every, derived.vtp_every
                # no .vtp series for a flow without spheres (VTK has no empty point cloud)
                series = ParticleSeries(run_dir) if derived.particles.count else None
                states = particles.initial_states()
            else:  # the outputs cut back to the checkpoint's step, its intervals kept
                history = ParticleHistory.resume(run_dir / "particles.h5", resume.state.rows, scene)
                output_every, vtp_every = resume.state.output_every, resume.state.vtp_every
                series = ParticleSeries(run_dir, keep=resume.state.vtp) if derived.particles.count else None
                states = resume.next_states
                _check_resumed_states(particles, resume)
            summary.update(output_every=int(output_every), vtp_every=int(vtp_every))
            bar = _ProgressLine(
                None if adaptive else steps, scene.run.end_time if adaptive else steps * dt,
                enabled=progress and sys.stderr.isatty(),
                first_step=0 if resume is None else resume.state.step,
                first_time=0.0 if resume is None else resume.state.time,
            )
            if adaptive:
                log.info(
                    "running %s: adaptive steps from %g s (at most %g s, Courant target %g) to "
                    "%g s over %s", scene.name, dt, derived.max_time_step, scene.run.cfl,
                    scene.run.end_time, transport.address,
                )
            else:
                log.info("running %s: %d steps of %g s over %s", scene.name, steps, dt, transport.address)

            phase = "loop"
            clock.span(None)  # the loop's parts are timed one by one
            if resume is None:
                current = clock_steps.first()
                dt_min, dt_max = float("inf"), 0.0
                step_start = 0.0  # t(n - 1)
            else:  # step n + 1, chosen as the run did (with the end_time it has now)
                saved = resume.state
                current = clock_steps.next(
                    Step(saved.step, saved.time, saved.dt, False), saved.courant, saved.speed
                )
                dt_min = saved.dt_min if saved.dt_min is not None else float("inf")
                dt_max = saved.dt_max if saved.dt_max is not None else 0.0
                step_start = saved.time
            schedule = Schedule(checkpointing.every, checkpointing.every_wall, first_step=current.n)
            supervision.checkpointing = True  # a first signal: checkpoint, then stop
            while True:
                step, t, dt = current.n, current.time, current.dt
                checkpoint = schedule.wants(step, current.final, supervision.requested is not None)
                # a resumed run's last step is written whatever OpenFOAM's write interval says (it
                # counts from the restart's time, so the end may fall between two of its writes)
                write = checkpoint or (resume is not None and current.final and step > schedule.first_step)
                if checkpoint:
                    schedule.taken()
                    particles.request_checkpoint(step)
                # ---- phases: held spheres go to the fluid FIXED until the release ------
                with clock.phase("coupler"):
                    sent = release.states_to_send(step, step_start, states)
                # ---- exchange --------------------------------------------------------
                with clock.exchange(transport):
                    # write= only when set: a fluid written before checkpoints takes the call as it was
                    forces = fluid.exchange(step, t, sent, final=current.final, **({"write": True} if write else {}))
                # ---- checkpoint of step n - 1: the fluid wrote it before this step ---------
                if writer.pending is not None:
                    with clock.phase("output"):
                        sealed = writer.complete()
                    if sealed is not None:
                        summary["checkpoint"] = {"step": sealed.step, "time": sealed.time, "path": str(sealed.path)}
                    if supervision.requested is not None:
                        raise processes.Interrupted(supervision.requested)
                with clock.phase("coupler"):
                    check_forces(step, forces, h, dt)
                    # the next step, from this one's Courant number
                    following = None
                    speed = surface_speed(states) if adaptive else 0.0
                    if not current.final:
                        following = clock_steps.next(current, forces.courant, speed)
                # ---- advance ---------------------------------------------------------
                with clock.phase("dem"):
                    next_states = particles.advance(
                        step, t, dt, forces, next_time=None if following is None else following.time
                    )
                with clock.phase("coupler"):
                    check_states(step, next_states, scene, h, dt)
                    at_t = next_states if particles.staggered else states
                # ---- output: the state at t(n) and the load of step n -------------------
                with clock.phase("output"):
                    if step % output_every == 0 or current.final:
                        history.append(step, t, at_t, forces, time_step=dt)
                    if series is not None and (step % vtp_every == 0 or current.final):
                        series.write(step, t, at_t, forces)
                with clock.phase("coupler"):
                    summary.update(steps=step, sim_time=t)
                    if adaptive:
                        dt_min, dt_max = min(dt_min, dt), max(dt_max, dt)
                        summary["time_steps"] = {"min": dt_min, "max": dt_max, "mean": t / step}
                    states = next_states
                    step_start = t
                    bar.update(step, t, forces.courant)
                if checkpoint:  # ---- checkpoint: the coupler's and the particles' part at t(n) ----
                    with clock.phase("output"):
                        writer.start(
                            CouplerState(
                                step=step, time=t, dt=dt, courant=float(forces.courant), speed=speed,
                                rows=history.steps_written,
                                vtp=[list(e) for e in series.entries] if series is not None else [],
                                output_every=int(output_every), vtp_every=int(vtp_every),
                                dt_min=dt_min if adaptive else None, dt_max=dt_max if adaptive else None,
                                n_procs=n_procs, fluid=fluid.name, particle_participant=particles.name,
                            ),
                            states,
                            history,
                        )
                if writer.errors:
                    summary["checkpoint_errors"] = writer.errors[-10:]
                if following is None:
                    break
                current = following
            supervision.checkpointing = False
            bar.close()

            # ---- finish --------------------------------------------------------------
            phase = "finish"
            clock.span("finish")
            fluid.finish(scene.coupling.timeout)
            history.close()
            summary.update(status="completed")
            if scene.flow.drive is not None:
                summary["drive"] = drive_report(scene, run_dir)
            summary["phases"] = release.phases(summary["steps"], summary["sim_time"])
            if scene.reference is not None:
                # judged on the summary as it will be written (a scalar of entrain stats reads
                # the drive's report and the phases)
                summary["results"] = _results(scene, RunRecord(run_dir, scene, summary=summary))
            log.info("completed %d steps", summary["steps"])
        except BaseException as error:  # noqa: BLE001 - every failure is reported, then handled
            outcome = error
        finally:
            # ---- clean-up: a plain store first, so no SIGINT/SIGTERM slips in; from
            # here on they are deferred until the stops have run and the summary is written
            supervision.deferring = True
            clock.span("finish")  # the clean-up belongs to finish (a failed startup's ends here)
            if outcome is not None:
                try:
                    _record_failure(summary, outcome, summary["steps"] + 1, phase, fluid)
                except Exception:  # noqa: BLE001 - a report that cannot be made must not skip a stop
                    log.exception("while recording the failure")
                    summary.update(status="failed", reason=f"{type(outcome).__name__}: {outcome}")
            for stop in (fluid.stop, particles.stop):
                try:
                    stop()
                except Exception:  # noqa: BLE001 - stopping the other one matters more
                    log.exception("while stopping the participants")
            if history is not None:
                history.close()
            if transport is not None:
                transport.close()
            if "phases" not in summary:  # a run that did not complete (a completed one has them)
                summary["phases"] = release.phases(summary["steps"], summary["sim_time"])
            if summary["status"] == "interrupted" and "checkpoint" in summary:
                summary["reason"] += (f"; resumable from {Path(summary['checkpoint']['path']).name} "
                                      f"(entrain run --resume {run_dir})")
            figures = timesplit.figures_of(fluid, summary["sim_time"])
            summary["time_split"] = timesplit.split(clock.close(), figures)
            summary["wall_s"] = {"total": summary["time_split"]["total_s"]}
            summary["cpu_s"] = _cpu_seconds() - cpu_started
            write_summary(run_dir / "summary.json", summary)
    # supervised() has raised Interrupted by now if a signal arrived at any point;
    # what is left: a KeyboardInterrupt raised by hand, SystemExit and the like
    if outcome is not None and not isinstance(outcome, Exception):
        raise outcome
    return summary


def _record_failure(summary: dict, error: BaseException, step: int, phase: str, fluid: object) -> None:
    """Status, reason and log tail of a run that did not complete."""
    error = _as_unstable(error, step)
    if isinstance(error, Unstable):
        status = "unstable"
    elif isinstance(error, KeyboardInterrupt):
        status = "interrupted"
    else:
        status = "failed"
    summary.update(status=status, reason=_reason(error, step, phase))
    summary["log_tail"] = getattr(error, "log_tail", None) or fluid.log_tail()
    log.error("run %s: %s", status, summary["reason"], exc_info=not _expected(error))


_LIBRARY_UNSTABLE = "entrainIBM: unstable: "


def _as_unstable(error: BaseException, step: int) -> BaseException:
    """The IBM library's own divergence stop (pimpleFoam's fatal "entrainIBM: unstable: ...") as Unstable."""
    if isinstance(error, ProgramFailed):
        why = error.why()
        if _LIBRARY_UNSTABLE in why:
            unstable = Unstable(f"unstable at step {step}: {why.split(_LIBRARY_UNSTABLE, 1)[1]}")
            unstable.log_tail = error.log_tail
            return unstable
    return error


def _cpu_seconds() -> float:
    """User + system CPU of this process and of every child it has waited for."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _particle_participant(scene: Scene, derived: Derived) -> ParticleParticipant:
    """The participant of ``scene.dem.backend`` (the table of workflow/scene/backends.py)."""
    return participant_class(BACKENDS[scene.dem.backend]).for_scene(scene, derived)


def _results(scene: Scene, run: RunRecord) -> dict:
    """The reference comparison; a run that completed stays completed if it cannot be made."""
    try:
        return results_for(scene, run)
    except (ValueError, KeyError, OSError) as error:
        log.warning("no results: %s", error)
        return {"error": str(error)}


def _transport_name(scene: Scene) -> str:
    coupling = scene.coupling
    return f"socket/{coupling.socket}" if coupling.transport == "socket" else coupling.transport


def _expected(error: BaseException) -> bool:
    """Failures whose one-line reason says it all (no traceback in coupler.log)."""
    return isinstance(error, (ProgramFailed, CouplingError, KeyboardInterrupt, Unstable))


_WHERE = {
    "init": "while starting (meshing, launching the participants; before step 1)",
    "loop": "at step {step}",
    "finish": "after the final step, waiting for the fluid to exit",
}


def _reason(error: BaseException, step: int, phase: str = "loop") -> str:
    if isinstance(error, KeyboardInterrupt):
        interrupt = error if isinstance(error, processes.Interrupted) else processes.Interrupted(signal.SIGINT)
        text = f"{interrupt} {_WHERE[phase].format(step=step)}"
    elif _expected(error):
        text = str(error)
    else:
        text = f"{type(error).__name__}: {error}"
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[0] if lines else type(error).__name__


@contextmanager
def _coupler_log(path: Path) -> Iterator[None]:
    """Send the workflow's and the adapters' log records to ``logs/coupler.log``."""
    handler = logging.FileHandler(path, encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    loggers = [logging.getLogger(name) for name in _LOGGERS]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.addHandler(handler)
        if logger.getEffectiveLevel() > logging.INFO:
            logger.setLevel(logging.INFO)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels):
            logger.removeHandler(handler)
            logger.setLevel(level)
        handler.close()


def _check_resumed_states(particles: ParticleParticipant, resume: Resume) -> None:
    """A DEM restored from its saved state gives back the states the checkpoint holds (or a warning)."""
    if not particles.staggered:
        return
    restored, saved = particles.initial_states(), resume.next_states
    same = all(np.array_equal(getattr(restored, f), getattr(saved, f))
               for f in ("id", "position", "velocity", "angular_velocity"))
    if not same:
        log.warning("resume: %s's restored states differ from the checkpoint's; the checkpoint's are sent",
                    particles.name)


PROGRESS_LOG_S = 30.0
"""Seconds between the progress lines in logs/coupler.log."""


def _duration(seconds: float) -> str:
    seconds = int(seconds)
    hours, rest = divmod(seconds, 3600)
    minutes, seconds = divmod(rest, 60)
    return f"{hours}h{minutes:02d}m{seconds:02d}s" if hours else f"{minutes}m{seconds:02d}s"


class _ProgressLine:
    """``step 12/400 (3.0 %)  t = 6.000e-03 s  wall 0m12s  ETA 1m20s  Co 0.41`` on stderr, redrawn twice
    a second when ``enabled`` (a terminal, not ``--quiet``), and as a line in logs/coupler.log every
    ``PROGRESS_LOG_S`` s whatever ``enabled`` says.

    ``steps`` is None for an adaptive step (the count is not known): the fraction done is then of the
    simulated time. The ETA follows the simulated time either way, counted from this launch's start
    (``first_step``, ``first_time``: a resumed run's checkpoint).
    """

    def __init__(self, steps: int | None, end_time: float, enabled: bool, first_step: int = 0,
                 first_time: float = 0.0, log_every: float = PROGRESS_LOG_S) -> None:
        self.steps, self.end_time, self.enabled = steps, end_time, enabled
        self.first_step, self.first_time, self.log_every = first_step, first_time, log_every
        self.started = self.drawn = self.logged = time.monotonic()

    def text(self, step: int, t: float, courant: float, now: float) -> str:
        wall = now - self.started
        done = t - self.first_time
        remaining = max(0.0, wall * (self.end_time - t) / done) if done > 0 else 0.0
        fraction = step / self.steps if self.steps else t / self.end_time
        of = "" if self.steps is None else f"/{self.steps}"
        return (f"step {step}{of} ({100 * fraction:.1f} %)  t = {t:.3e} s  wall {_duration(wall)}  "
                f"ETA {_duration(remaining)}  Co {courant:.3g}")

    def update(self, step: int, t: float, courant: float = 0.0) -> None:
        now = time.monotonic()
        last = t >= self.end_time
        if now - self.logged >= self.log_every:
            self.logged = now
            log.info("progress: %s", self.text(step, t, courant, now))
        if not self.enabled or (now - self.drawn < 0.5 and not last):
            return
        self.drawn = now
        sys.stderr.write(f"\r{self.text(step, t, courant, now)}  ")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
