"""The ``entrain`` command line: scenes, check, bed, case, run, sweep, compare, stats, report.

Bad input of any kind (scene, ``--set``, ``--np``, ``--out``, click's own
usage errors) prints ONE line, ``entrain: error: <message>``, on stderr and
exits with status 2 before anything is written or launched. So does a run
the machine cannot hold: a path beyond NAME_MAX/PATH_MAX, Unix sockets beyond
107 bytes, an ``--out`` that cannot be created, estimated memory beyond the
machine's or CPU time beyond ``--max-cpu-hours`` (``workflow/prelaunch.py``).
``--overwrite`` empties only a directory entrain made and marked
(``workflow/rundir.py``). A run that starts but does not complete exits with
status 1.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn

import click
import numpy as np
import yaml

from . import phase_costs, prelaunch, rundir, stages
from .bed import make_bed
from .bed.report import plot_bed, report_lines
from .case import decomposition_blocks, write_case
from .checkpoint import resume as resuming
from .checkpoint import runlock
from .cluster import DEFAULT_LAUNCHER, check_launcher, render_job_script
from .errors import CouplingError, ProgramFailed, SceneError
from .paths import library_path
from .phases import describe as describe_phases
from .processes import exit_code
from .reference_data import load_study
from .run_record import RunRecord
from .scene import Derived, Scene, builtin_scenes, checks, derive, load_scene
from .scene.bed_file import bed_frame, bed_sources, write_bed
from .scene.flow import driving_gradient
from .scene.wall_units import DNS_LIMITS, LES_LIMITS, wall_units
from .timesplit import describe

__all__ = ["main", "cli"]

BAD_INPUT = 2
RUN_FAILED = 1


# click >= 8.2 raises this for a group called without a command.
_NO_ARGS_IS_HELP: type[Exception] = getattr(click.exceptions, "NoArgsIsHelpError", type("_Never", (Exception,), {}))


class _BadInput(click.ClickException):
    exit_code = BAD_INPUT


class _RunFailed(click.ClickException):
    exit_code = RUN_FAILED


class _EntrainGroup(click.Group):
    """A click group whose every error is one ``entrain: error:`` line."""

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None, **extra: Any) -> NoReturn:
        extra.pop("standalone_mode", None)
        try:
            code = super().main(args=args, prog_name=prog_name or "entrain", standalone_mode=False, **extra)
        except _NO_ARGS_IS_HELP as error:  # bare `entrain`: the help, as click does
            click.echo(error.ctx.get_help() if error.ctx else error.format_message(), err=True)
            sys.exit(BAD_INPUT)
        except click.ClickException as error:  # usage errors included
            _say_error(error.format_message())
            sys.exit(error.exit_code)
        except click.exceptions.Abort as abort:  # Ctrl-C or SIGTERM: exit 128 + signum (130, 143)
            interrupt = abort.__cause__ if isinstance(abort.__cause__, KeyboardInterrupt) else KeyboardInterrupt()
            _say_error(str(interrupt) or "interrupted by SIGINT (Ctrl-C)")
            sys.exit(exit_code(interrupt))
        sys.exit(code if isinstance(code, int) else 0)


def _say_error(message: str) -> None:
    line = " ".join(str(message).split())
    click.echo(f"entrain: error: {line}", err=True)


@contextmanager
def _bad_input() -> Iterator[None]:
    """A SceneError inside becomes the one-line exit-2 refusal."""
    try:
        yield
    except SceneError as error:
        raise _BadInput(str(error)) from None


def _scene(source: str, overrides: Sequence[str]) -> tuple[Scene, Derived]:
    with _bad_input():
        if source not in builtin_scenes():  # a path: one the system can hold, or one line
            prelaunch.check_path_limits("scene", source)
        scene = load_scene(source, overrides)
        return scene, derive(scene)


def _cost_guard(derived: Derived, max_cpu_hours: float, n_procs: int = 1, precursor: Scene | None = None) -> None:
    """Print the estimate (of both stages with a precursor); refuse (exit 2) a run beyond the machine's
    memory or --max-cpu-hours."""
    with _bad_input():
        prelaunch.check_max_cpu_hours(max_cpu_hours)
        found = phase_costs.total_estimate(derived, n_procs, precursor)
        memory = prelaunch.machine_memory_bytes()
        click.echo(f"estimate: {found} (limits: {prelaunch.format_bytes(memory)} memory, "
                   f"--max-cpu-hours {max_cpu_hours:g})")
        prelaunch.check_cost(found, max_cpu_hours, memory)


def _check_n_procs(n_procs: int, derived: Derived, scene: Scene) -> None:
    try:
        decomposition_blocks(scene, derived, n_procs)
    except ValueError as error:
        raise _BadInput(str(error)) from None


def _precursor(scene: Scene, n_procs: int | None = None) -> Scene | None:
    """The precursor stage of a scene with run.precursor (its --np checked too), else None."""
    if scene.run.precursor is None:
        return None
    with _bad_input():
        precursor = stages.precursor_scene(scene)
    if n_procs is not None:
        _check_n_procs(n_procs, precursor.derived, precursor)
    return precursor


_SET = click.option(
    "--set", "overrides", multiple=True, metavar="KEY=VALUE",
    help="Override a scene key, e.g. --set particles.defaults.diameter=0.01 or "
         "--set particles.spheres.0.position=[0,0,0.01] (repeatable).",
)
_NP = click.option("--np", "n_procs", type=int, default=1, show_default=True, help="MPI ranks for pimpleFoam.")
_SCENE = click.argument("scene", metavar="SCENE")
_MAX_CPU_HOURS = click.option(
    "--max-cpu-hours", "max_cpu_hours", type=float, default=prelaunch.DEFAULT_MAX_CPU_HOURS,
    show_default=True, metavar="H",
    help="Refuse a run whose estimated CPU time (all ranks) exceeds H hours: the default, a day of "
         "one core, is 15 times the longest validation run (ten Cate E1 at 16 cells per diameter, "
         "1.6 CPU h) and stops a typo like mesh.cells_per_diameter=100; inf: no limit.",
)


@click.group(cls=_EntrainGroup, context_settings={"help_option_names": ["-h", "--help"]})
def cli() -> None:
    """Particle-resolved sediment transport: pimpleFoam + immersed boundaries + DEM.

    SCENE is a built-in scene name (see `entrain scenes`) or a YAML file.
    """


@cli.command()
def scenes() -> None:
    """List the built-in scenes."""
    for name, path in builtin_scenes().items():
        scene = load_scene(path)
        click.echo(f"{name:24s} {scene.description}")


def _describe(scene: Scene, derived: Derived, n_procs: int | None = None) -> list[str]:
    lo, hi = derived.refined_box
    nx, ny, nz = derived.cells_per_axis
    rx, ry, rz = derived.refined_cells_per_axis

    def vec(values: Any) -> str:
        return "(" + ", ".join(f"{v:.6g}" for v in values) + ")"

    box = (f"refined box         {vec(lo)} to {vec(hi)} m  ({rx} x {ry} x {rz} = {derived.cells_refined} cells)"
           if derived.uniform_box else "refined box         none  (no spheres: no uniform cells needed)")
    return [
        f"scene               {scene.name}",
        _reynolds(derived) if derived.particles.count else
        f"velocity scale      {derived.velocity_scale:.6g} m/s  (1.5 x the bulk velocity the drive gives, or the "
        f"turbulent start if faster, plus the start's perturbations)",
        f"cell size h         {derived.cell_size:.6g} m  ("
        + (f"{scene.mesh.cells_per_diameter} per diameter)" if scene.mesh.cells_per_diameter is not None
           else "the smallest cell of mesh.cells)"),
        f"cells per axis      {nx} x {ny} x {nz}"
        + (f"  (blockMesh's; refineHexMesh then splits the box's cells 2 x 2 x 2, mesh.refinement_levels "
           f"{derived.refinement_levels}; the far field grows by {derived.far_field_expansion:g})"
           if derived.refinement_levels else ""),
        f"cells               {derived.cells}",
        box,
        f"time step           {derived.time_step:.6g} s  (Courant number {derived.courant:.3g}"
        + (f" at the terminal speed {derived.speed_estimate:.3g} m/s)" if derived.speed_from == "terminal_speed"
           else ")")
        + (f"; adaptive: the first, then up to {derived.max_time_step:.6g} s at a largest cell "
           f"Courant number of {scene.run.cfl:g}" if derived.adaptive else ""),
        f"steps               {derived.steps}  (end time {derived.end_time:.6g} s"
        + ("; an estimate at the first step" if derived.adaptive else "") + ")",
        f"viscous number      {derived.viscous_number:.3g}  (nu dt / h^2; {derived.n_correctors} "
        f"pressure corrector{'s' if derived.n_correctors != 1 else ''} per outer corrector)",
        f"outer correctors    {derived.n_outer_correctors}  (PIMPLE; auto: 1 unless a particle "
        f"translates)",
        f"estimated memory    {prelaunch.format_bytes(derived.estimated_memory_bytes)}  (pimpleFoam's peak "
        f"resident memory, serial)",
        f"estimated cost      {derived.estimated_total_cost_s:.3g} s of CPU time  (pimpleFoam"
        + (f" {derived.estimated_cost_s:.3g} s and the DEM {derived.estimated_dem_cost_s:.3g} s"
           if derived.dem_substeps is not None else " alone")
        + ", rough: ~1 us per cell, step, outer corrector and pressure corrector + 1, serial)",
    ] + _flow(scene, derived) + _shields(derived) + (_spheres(scene, derived, n_procs) if derived.particles.count else [
        "spheres             none  (a flow without particles)"]) + (
        [f"DEM time step       {derived.dem_time_step:.6g} s  ({derived.dem_substeps} per fluid "
         f"step; {scene.dem.backend}, {_contact(derived)})"]
        if derived.dem_time_step is not None else []
    ) + (
        [f"reference           {scene.reference.quantity} {scene.reference.value:g}  "
         f"({scene.reference.source})"]
        if scene.reference is not None else []
    )


def _reynolds(derived: Derived) -> str:
    """Re at the speed the run is sized by: the velocity scale, or a settling sphere's terminal speed."""
    if derived.speed_from == "terminal_speed":
        known = ("the spheres start at rest" if derived.velocity_scale == 0.0
                 else f"above the velocity scale {derived.velocity_scale:.6g} m/s")
        return (f"Reynolds number     {derived.reynolds:.6g}  (terminal speed {derived.speed_estimate:.6g} m/s of "
                f"the fastest free sphere, estimated from its Galileo number with Schiller & Naumann's drag; "
                f"{known})")
    return f"Reynolds number     {derived.reynolds:.6g}  (velocity scale {derived.velocity_scale:.6g} m/s)"


def _flow(scene: Scene, derived: Derived) -> list[str]:
    """Boundaries, drive, turbulence model and the grid in wall units (channels)."""
    kinds = derived.boundary_kinds
    lines = ["boundaries          " + ", ".join(f"{face} {kind}" for face, kind in kinds.items())]
    drive = scene.flow.drive
    if drive is not None:
        gradient = driving_gradient(scene)
        text = (f"bulk velocity {drive.velocity:.6g} m/s (meanVelocityForce)" if gradient is None
                else f"pressure gradient {gradient:.6g} m/s2 (-dp/dx / rho, a body force)")
        lines.append(f"drive               {text}")
    turbulence = scene.solver.turbulence
    model = (f"LES, {scene.solver.les.model}, filter {scene.solver.les.delta}" if turbulence == "les"
             else "laminar (no model: a DNS where the grid resolves the flow)")
    lines.append(f"turbulence          {model}")
    units = wall_units(scene, derived)
    if units is not None:
        axes = "xyz"
        lines.append(
            f"wall units          u_tau {units.friction_velocity:.4g} m/s (estimate), Re_tau "
            f"{units.re_tau:.4g}: dx+ {units.dx_plus:.3g}, d{axes[units.span_axis]}+ {units.span_plus:.3g}, "
            f"d{axes[units.wall_axis]}+ {units.wall_plus:.3g} at the wall to {units.core_plus:.3g}"
        )
        lines += _resolution_warnings(scene, derived)
    return lines


def _shields(derived: Derived) -> list[str]:
    """The Shields number a channel with spheres sets (workflow/scene/sediment.py), or nothing."""
    found = derived.shields
    if found is None:
        return []
    if found.laminar:
        return [
            f"Shields number      {found.theta:.4g}  (tau / ((s - 1) g D), tau = 6 mu q / h_f^2 (3 under a slip lid) by plane Poiseuille "
            f"over the clear fluid h_f {found.depth - found.crest:.4g} m above the crest {found.crest:.4g} m, the "
            f"laminar bed load's (6 Re_b / Ga^2)(D / h_f)^2; s {found.density_ratio:.4g}, D {found.diameter:.4g} m)",
            f"critical Shields    {found.critical:.4g}  (Soulsby & Whitehouse 1997 at D* {found.d_star:.4g}, a "
            f"turbulent-flow curve: laminar thresholds differ): theta / theta_c {found.ratio:.3g}",
        ]
    return [
        f"Shields number      {found.theta:.4g}  (u_tau^2 (1 - y_b/d) / ((s - 1) g D): u_tau {found.u_tau:.4g} m/s "
        f"({'estimated by ' if found.u_tau_from != 'drive' else 'of the '}{found.u_tau_from}), y_b "
        f"{found.bed_level:.4g} m = 0.84 k estimated from the crest k {found.crest:.4g} m (the study's Table I "
        f"ratio), d {found.depth:.4g} m, s {found.density_ratio:.4g}, D {found.diameter:.4g} m)",
        f"critical Shields    {found.critical:.4g}  (Soulsby & Whitehouse 1997 at D* {found.d_star:.4g}): "
        f"theta / theta_c {found.ratio:.3g}",
    ]


def _resolution_warnings(scene: Scene, derived: Derived) -> list[str]:
    """What a turbulent channel's grid misses, as a DNS or as a wall-resolved LES (empty if nothing)."""
    units = wall_units(scene, derived)
    if units is None:
        return []
    laminar = scene.solver.turbulence == "laminar"
    missing = units.unresolved(DNS_LIMITS if laminar else LES_LIMITS)
    if not missing:
        return []
    if laminar:
        return ["DNS resolution      not resolved as a DNS: " + ", ".join(missing)
                + " (docs/scene-schema.md; use solver.turbulence: les or more mesh.cells)"]
    return ["LES resolution      too coarse for a wall-resolved LES: " + ", ".join(missing)
            + " (docs/scene-schema.md; more mesh.cells)"]


def _contact(derived: Derived) -> str:
    particles = derived.particles
    texts = []
    for index in particles.used_materials():
        material, name = particles.materials[index], particles.material_names[index]
        if material.model == "hertz":
            texts.append(f"{name}: Hertz-Mindlin, E {material.young_modulus:.6g} Pa, nu {material.poisson_ratio:.6g}")
        else:
            texts.append(f"{name}: contact time {material.contact_time:.6g} s")
    return "; ".join(texts)


def _spheres(scene: Scene, derived: Derived, n_procs: int | None = None) -> list[str]:
    particles = derived.particles
    fixed = int(particles.fixed.sum())
    diameters = particles.diameter
    size = (f"diameter {diameters[0]:.6g} m" if np.ptp(diameters) == 0
            else f"diameters {diameters.min():.6g} to {diameters.max():.6g} m")
    ranks = "; ".join(
        f"{n} rank{'s' if n > 1 else ''} {prelaunch.format_bytes(prelaunch.memory_per_rank(derived, n))}"
        for n in sorted({1, 2, 4, n_procs or 1})
    )
    return [
        f"spheres             {particles.count}  ({particles.count - fixed} free, {fixed} fixed; {size})",
        f"markers             {derived.markers}  (total; {derived.markers_per_particle} on the largest sphere)",
        f"memory per rank     {ranks}  (pimpleFoam's peak resident memory, estimated)",
        f"cost per step       {derived.estimated_step_cost_s:.3g} s of CPU time  (cells and markers, "
        f"all outer correctors)",
        f"particles.h5        {prelaunch.format_bytes(derived.estimated_output_bytes)}  (a row "
        f"{_every(derived.output_every, scene.run.output_every)}, uncompressed; gzip makes it smaller)",
        f".vtp series         {math.ceil(derived.steps / derived.vtp_every)} files  (one "
        f"{_every(derived.vtp_every, scene.run.vtp_every)} and at the last)",
        _probe(scene, derived),
        _phases(scene, derived),
    ]


def _phases(scene: Scene, derived: Derived) -> str:
    free = int(derived.particles.free.sum())
    text = describe_phases(scene.run.release_time, float(derived.time_step), int(derived.steps),
                           bool(derived.adaptive), scene.run.end_time, free)
    return f"phases              {text}"


def _every(steps: int, key: int | str) -> str:
    """'every step', 'every 71 steps (auto)': a resolved output interval and whether auto chose it."""
    text = "every step" if steps == 1 else f"every {steps} steps"
    return f"{text} (auto)" if key == "auto" else text


def _probe(scene: Scene, derived: Derived) -> str:
    count = derived.particles.count
    inside = checks.probes_in_uniform_box(scene, derived.particles, *derived.refined_box, derived.cell_size)
    offset = "(" + ", ".join(f"{v:g}" for v in scene.ibm.probe_offset) + ") D"
    note = "" if inside == count else "; elsewhere probe_velocity is NaN (the uniform box ends)"
    return f"probe               {offset} from each centre: in the uniform box for {inside} of {count} spheres{note}"


@cli.command()
@_SCENE
@_SET
@click.option("--np", "n_procs", type=int, default=None,
              help="MPI ranks: the memory per rank and the decomposition judged at N [default: 1, 2 and 4 "
                   "printed].")
def check(scene: str, overrides: tuple[str, ...], n_procs: int | None) -> None:
    """Validate SCENE and print its derived numbers, and the cost of every stage and phase."""
    resolved, derived = _scene(scene, overrides)
    if n_procs is not None:
        _check_n_procs(n_procs, derived, resolved)
    precursor = _precursor(resolved, n_procs)
    click.echo("\n".join(_describe(resolved, derived, n_procs)
                          + phase_costs.describe(resolved, derived, n_procs or 1, precursor)))


@cli.command()
@_SCENE
@click.option("--out", "out", type=click.Path(path_type=Path), default=None,
              help="The bed file (.h5) to write [default: the file the scene's bed source names].")
@click.option("--source", "source_index", type=int, default=None, metavar="I",
              help="The particles.spheres entry to make, a bed: source [default: the scene's only one].")
@click.option("--overwrite", is_flag=True, help="Replace an existing bed file.")
@click.option("--figure/--no-figure", default=True, show_default=True, help="Write FILE.png beside the bed.")
@_SET
def bed(scene: str, out: Path | None, source_index: int | None, overwrite: bool, figure: bool,
        overrides: tuple[str, ...]) -> None:
    """Make the bed of SCENE's bed: source: spheres rained into its periodic cell, settled by YADE,
    water-worked, the lowest fixed; write the bed file and print its report (docs/beds.md)."""

    with _bad_input():
        if scene not in builtin_scenes():
            prelaunch.check_path_limits("scene", scene)
        model = load_scene(scene, overrides, derive_numbers=False)
        found = bed_sources(model)
        if not found:
            raise SceneError("particles.spheres: got no bed: source; accepted: a scene with a "
                             "{bed: {file, ...}} entry (docs/beds.md)")
        if source_index is None:
            if len(found) > 1:
                raise SceneError(f"--source: got nothing, and the scene has bed sources {found}; accepted: one of them")
            source_index = found[0]
        elif source_index not in found:
            raise SceneError(f"--source: got {source_index}; accepted: the index of a bed: source ({found})")
        target = Path(out) if out is not None else Path(model.particles.spheres[source_index].bed.file)
        if target.suffix.lower() not in (".h5", ".hdf5"):
            raise SceneError(f"--out: got {str(target)[:200]!r}; accepted: a file ending in .h5 or .hdf5")
        prelaunch.check_path_limits("--out", str(target))
        if not target.parent.is_dir():
            raise SceneError(f"--out: got {target}, whose folder does not exist; accepted: a file in an existing folder")
        if os.path.lexists(target) and not overwrite:
            raise SceneError(f"--out: got {target}, which exists; accepted: a new file, or --overwrite to replace it")
        contents, arrays = make_bed(model, source_index)
    write_bed(target, contents, (arrays["slice_edges"], arrays["solid_fraction"]),
              (arrays["protrusion_before"], arrays["protrusion_after"]))
    click.echo(f"bed of {model.name} (particles.spheres[{source_index}]): {target}")
    click.echo("\n".join(report_lines(contents.report, contents.settle, arrays["slice_edges"],
                                       arrays["solid_fraction"], contents.recipe["diameter"])))
    if figure:
        frame = bed_frame(model, source_index, contents.recipe["diameter"])
        picture = target.with_suffix(".png")
        plot_bed(picture, frame, contents.position, contents.diameter, contents.fixed, arrays["slice_edges"],
                 arrays["solid_fraction"], arrays["protrusion_before"], arrays["protrusion_after"],
                 f"{model.name}: {contents.report['spheres']} spheres, bulk fraction "
                 f"{contents.report['bulk_fraction'] or float('nan'):.3f}")
        click.echo(f"figure: {picture}")
    if out is not None and target.resolve() != Path(model.particles.spheres[source_index].bed.file).resolve():
        click.echo(f"to use it: --set particles.spheres.{source_index}.bed.file={target.resolve()}")


@cli.command()
@_SCENE
@click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="Directory to write into.")
@_SET
@_NP
@click.option("--overwrite", is_flag=True,
              help="Empty and reuse a directory entrain made (it holds .entrain-run); nothing else.")
@click.option("--launcher", "launcher", default=None, metavar="COMMAND",
              help="pimpleFoam's MPI launcher in job.slurm, {np} for the ranks "
                   "[default: 'mpirun -np {np}'; e.g. 'srun --mpi=pmix -n {np}'].")
def case(scene: str, out: Path, overrides: tuple[str, ...], n_procs: int, overwrite: bool,
         launcher: str | None) -> None:
    """Write the resolved scene.yaml, the OpenFOAM case/ and the Slurm job.slurm into --out; run nothing.

    With --np N > 1 the case gets its decomposeParDict (decomposePar itself runs
    in the job, with blockMesh: docs/cluster.md says why)."""

    resolved, derived = _scene(scene, overrides)
    _check_n_procs(n_procs, derived, resolved)
    precursor = _precursor(resolved, n_procs)
    launcher = DEFAULT_LAUNCHER if launcher is None else launcher
    try:
        check_launcher(launcher)
    except ValueError as error:
        raise _BadInput(str(error)) from None
    with _bad_input():  # a marked directory a live run holds is refused whole
        rundir.check(out, "run", overwrite)
        lock = runlock.acquire(out) if out.is_dir() and rundir.read_marker(out, "run") else None
    try:
        with _bad_input():
            rundir.create(out, "run", overwrite)
        library = library_path()
        (out / "scene.yaml").write_text(resolved.to_yaml(), encoding="utf-8")
        write_case(resolved, derived, out / "case", library, n_procs)
        job = out / "job.slurm"
        total = phase_costs.total_estimate(derived, n_procs, precursor)
        job.write_text(render_job_script(resolved.name, out, n_procs, launcher, total.cpu_s,
                                         staged=precursor is not None), encoding="utf-8")
        job.chmod(0o755)
    finally:
        if lock is not None:
            lock.release()
    click.echo(f"wrote {out / 'scene.yaml'}, {out / 'case'} and {job} (sbatch {job})")
    if not library.is_file():
        click.echo(f"note: the IBM library {library} does not exist yet (run `make setup`)")


def _plain(value: Any) -> Any:
    """JSON-able form of a summary value (numpy numbers, paths...)."""
    return json.loads(json.dumps(value, default=lambda v: v.tolist() if hasattr(v, "tolist") else str(v)))


DEFAULT_RUN_SCENE = "tencate-e4"
"""What ``entrain run`` runs without a scene: ten Cate's settling sphere, coupled."""


@cli.command()
@click.argument("scene", required=False, default=None)
@click.option("--out", "out", type=click.Path(path_type=Path), default=None, help="Run directory [default: runs/<scene name>].")
@_SET
@_NP
@click.option("--overwrite", is_flag=True,
              help="Empty and reuse a run directory entrain made (it holds .entrain-run); nothing else.")
@_MAX_CPU_HOURS
@click.option("--resume", "resume_dir", type=click.Path(path_type=Path), default=None, metavar="RUN_DIR",
              help="Continue RUN_DIR from its last complete checkpoint (its scene.yaml; --set may change "
                   "run.end_time only).")
@click.option("--quiet", is_flag=True, help="No progress line on the terminal (logs/coupler.log keeps its lines).")
def run(scene: str | None, out: Path | None, overrides: tuple[str, ...], n_procs: int, overwrite: bool,
        max_cpu_hours: float, resume_dir: Path | None, quiet: bool) -> int:
    """Validate SCENE (default: tencate-e4), then run the coupled simulation in --out."""

    resume = None
    if resume_dir is not None:
        for name, given in (("SCENE", scene), ("--out", out), ("--overwrite", overwrite or None)):
            if given is not None:
                raise _BadInput(f"{name}: got {given!r} with --resume; accepted: --resume RUN_DIR alone "
                                f"(the scene is RUN_DIR/scene.yaml; --set, --np, --quiet may be given)")
        run_dir = resume_dir

        # Nothing of the run changes until the checkpoint has verified whole and every check
        # passed (resume.prepare only reads); a refusal leaves the directory as it was.
        with _bad_input():
            prelaunch.check_path_limits("--resume", run_dir)
            resuming.check_run_dir(run_dir)  # before the lock: a foreign directory gets no lock file
            lock = runlock.acquire(run_dir, "--resume", announce=False)
        prepared = precursor = None
        try:
            with _bad_input():
                prepare = stages.prepare_resume if stages.is_staged(run_dir) else resuming.prepare
                resolved, derived, prepared = prepare(run_dir, overrides, n_procs)
                prelaunch.check_sockets("--resume", resolved, run_dir)
            precursor = _precursor(resolved)
            if precursor is not None:
                with _bad_input():
                    prelaunch.check_sockets("--resume", precursor, run_dir / stages.PRECURSOR_DIR)
            _cost_guard(derived, max_cpu_hours, n_procs, precursor)
            prepared.commit()
            lock.announce()
        except BaseException:
            if prepared is not None:
                prepared.abandon()
            lock.release(undo=True)
            raise
        resume = prepared
        for reason in resume.skipped:
            click.echo(f"entrain: skipped checkpoint {reason} (set aside in checkpoints/.skipped-"
                       f"{reason.split(':', 1)[0]}/)", err=True)
        if isinstance(resume, stages.StagedResume):
            click.echo(f"resuming {resolved.name}: {resume.describe()}")
        else:
            click.echo(f"resuming {resolved.name} from {resume.checkpoint.path.name} (t = {resume.checkpoint.time!r} s)")
    else:
        resolved, derived = _scene(scene if scene is not None else DEFAULT_RUN_SCENE, overrides)
        _check_n_procs(n_procs, derived, resolved)
        precursor = _precursor(resolved, n_procs)
        run_dir = out if out is not None else Path("runs") / resolved.name
        with _bad_input():  # every limit before anything is written or launched
            rundir.check(run_dir, "run", overwrite)
            prelaunch.check_sockets("--out", resolved, run_dir)
            if precursor is not None:
                prelaunch.check_sockets("--out", precursor, run_dir / stages.PRECURSOR_DIR)
        _cost_guard(derived, max_cpu_hours, n_procs, precursor)
        for line in _resolution_warnings(resolved, derived):
            click.echo("entrain: warning: " + " ".join(line.split()), err=True)
        with _bad_input():
            # the lock before --overwrite empties anything: a directory in use is refused whole
            lock = runlock.acquire(run_dir, "--out") if run_dir.is_dir() else None
            try:
                rundir.create(run_dir, "run", overwrite)
                if lock is None:
                    lock = runlock.acquire(run_dir, "--out")
            except BaseException:
                if lock is not None:
                    lock.release()
                raise
        (run_dir / "scene.yaml").write_text(resolved.to_yaml(), encoding="utf-8")
    try:  # a scene with run.precursor runs its two stages (workflow/stages.py), any other one run
        summary = stages.run_stages(resolved, run_dir, n_procs=n_procs, resume=resume, progress=not quiet)
    except SceneError as error:
        raise _BadInput(str(error)) from None
    except (ProgramFailed, CouplingError, FileNotFoundError) as error:
        raise _RunFailed(str(error)) from None
    except KeyboardInterrupt as error:  # Ctrl-C, SIGTERM: every program is stopped, summary.json written
        record = run_dir / "summary.json"
        reason = RunRecord(run_dir).summary.get("reason") or str(error) or "interrupted by SIGINT (Ctrl-C)"
        stopped = _RunFailed(f"{reason} (see {record})")
        stopped.exit_code = exit_code(error)  # 128 + signum: 130 for SIGINT, 143 for SIGTERM
        raise stopped from None
    finally:
        lock.release()
    summary = _plain(summary)
    results = summary.pop("results", None) if isinstance(summary, dict) else None
    time_split = summary.pop("time_split", None) if isinstance(summary, dict) else None
    click.echo(yaml.safe_dump(summary, sort_keys=False, default_flow_style=None).rstrip())
    if results:
        click.echo(yaml.safe_dump({"results": results}, sort_keys=False, default_flow_style=None).rstrip())

    click.echo(describe(time_split))  # the whole split is in summary.json
    status = summary.get("status") if isinstance(summary, dict) else None
    return 0 if status == "completed" else RUN_FAILED


@cli.command()
@_SCENE
@click.option(
    "--param", "params", multiple=True, required=True, metavar="KEY=V1,V2,...",
    help="A scene key and the values it takes (repeatable; every combination runs).",
)
@click.option("--out", "out", type=click.Path(path_type=Path), required=True,
              help="Sweep directory (runs/, sweep.csv, error_vs_cost.png); an existing sweep resumes.")
@_SET
@_MAX_CPU_HOURS
def sweep(scene: str, params: tuple[str, ...], out: Path, overrides: tuple[str, ...], max_cpu_hours: float) -> int:
    """Run SCENE at every combination of --param values; sweep.csv and error_vs_cost.png in --out.

    Every combination is judged before the first runs (its scene, its run
    directory, its estimate against the machine's memory and --max-cpu-hours,
    which applies to each run)."""
    from .sweep import Sweep, parse_param  # deferred: the sweep imports the coupler and its participants

    with _bad_input():
        if scene not in builtin_scenes():
            prelaunch.check_path_limits("scene", scene)
        runs = Sweep(scene, [parse_param(p) for p in params], list(overrides), out)
        runs.validate(max_cpu_hours)
    total_s = sum(e.cpu_s for e in runs.estimates.values())
    click.echo(f"sweep of {scene}: {len(runs.points)} runs in {out}, estimated {total_s / 3600:.3g} CPU h "
               f"in all (limits per run: {prelaunch.format_bytes(prelaunch.machine_memory_bytes())} memory, "
               f"--max-cpu-hours {max_cpu_hours:g})")
    for label, found in runs.estimates.items():
        click.echo(f"    {label}: {found}")
    with _bad_input():  # a run directory that changed since validate() is still refused
        rows = runs.run(say=click.echo)
    chart = runs.plot(rows)
    click.echo(f"wrote {out / 'sweep.csv'} and {chart}")
    return 0 if all(r["status"] == "completed" for r in rows) else RUN_FAILED


@cli.command()
@click.argument("run_dirs", nargs=-1, required=True, type=click.Path(path_type=Path), metavar="RUN_DIR...")
@click.option("--reference", "reference", default=None, metavar="NAME",
              help="Judge every run by this built-in scene's reference [default: each run's own].")
@click.option("--spheres", "spheres", default=None, metavar="IDS",
              help="The spheres the quantity is about: all, an id (3) or ids (0,4,7); a set is "
                   "judged by its mean [default: the reference's spheres].")
@click.option("--plot", "plot_path", type=click.Path(path_type=Path), default=Path("compare.png"),
              show_default=True, help="Where to write the plot.")
def compare(run_dirs: tuple[Path, ...], reference: str | None, spheres: str | None, plot_path: Path) -> None:
    """Several runs side by side against the reference: a table, and a plot of their curves."""
    from . import compare as comparing  # deferred: the comparison imports the statistics and matplotlib

    with _bad_input():
        for run_dir in run_dirs:
            prelaunch.check_path_limits("RUN_DIR", run_dir)
        prelaunch.check_path_limits("--plot", plot_path)
        if plot_path.exists() and plot_path.is_dir():
            raise _BadInput(f"--plot: got {str(plot_path)!r}; accepted: a file path (this is a directory)")
        if plot_path.exists() and not plot_path.is_file():  # savefig would block on a FIFO
            raise _BadInput(f"--plot: got {str(plot_path)!r}, which is not a regular file; accepted: a file path")
        records = comparing.load_runs(run_dirs, reference, spheres)
        click.echo(comparing.format_table(comparing.table(records)))
        comparing.plot(records, plot_path)
    click.echo(f"wrote {plot_path}")


@cli.command()
@click.argument("run_dir", type=click.Path(path_type=Path), metavar="RUN_DIR")
@click.option("--window", "window", default=None, metavar="T0:T1",
              help="Average the fields written from T0 to T1 s (either side may be empty) "
                   "[default: every written time but the initial fields].")
@click.option("--phase", "phase", default=None, metavar="NAME",
              help="Only the fields written in this phase of summary.json's phases (spin_up, released, "
                   "run), the window inside it [default: the whole phase].")
@click.option("--axis", "axis", default="z", show_default=True, metavar="x|y|z",
              help="The wall-normal axis; the other two are averaged over (the flow is along x).")
@click.option("--u-tau", "u_tau", type=str, default=None, metavar="M_PER_S",
              help="Friction velocity for the wall units and entrainment [default: the first the run gives "
                   "of the total stress at the bed, the wall shear, the total stress, the driving force: "
                   "docs/outputs.md].")
@click.option("--force-spheres", "force_spheres", default="moving", show_default=True, metavar="moving|free|all",
              help="The spheres the force statistics, the lift PDF and P(F_L > G) count: moving (the study's: "
                   "free spheres faster than 0.1 u_tau at that instant; free without a friction velocity), "
                   "free, or all.")
@click.option("--min-rest", "min_rest", type=str, default="0", show_default=True, metavar="S",
              help="An entrainment event follows a rest of at least this long (s).")
@click.option("--min-displacement", "min_displacement", type=str, default="0.5", show_default=True, metavar="D",
              help="An entrainment event's motion takes the sphere's centre at least this many diameters from "
                   "its rest (0: every rest-to-motion transition, the study's literal rule).")
@click.option("--fit-from", "fit_from", type=str, default=None, metavar="M",
              help="The bed's log-law fit starts at this height above the bottom face, m [default: the crest, "
                   "the first clear-fluid layer above every layer holding solid].")
@click.option("--means", "means", default="snapshots", show_default=True, metavar="snapshots|running",
              help="The fluid profiles from the written fields of the window, or from OpenFOAM's running means "
                   "(every step since run.average_from; the whole averaging window only).")
@click.option("--quiet", is_flag=True, help="No progress bar on the terminal.")
def stats(run_dir: Path, window: str | None, phase: str | None, axis: str, u_tau: str | None,
          force_spheres: str, min_rest: str, min_displacement: str, fit_from: str | None, means: str,
          quiet: bool) -> None:
    """The run's statistics over a window into RUN_DIR/stats/: stats.json, stats.h5, profiles, figures."""
    from . import statistics  # deferred: the statistics package (tens of ms)
    from .statistics.progress import progress_bar  # deferred: the statistics package (tens of ms)

    try:
        choices = statistics.StatisticsChoices(force_spheres, min_rest, min_displacement, fit_from,
                                               means).checked()  # refused before the run is read
        prelaunch.check_path_limits("RUN_DIR", run_dir)
        record = RunRecord.open(run_dir, require=("case",))
        statistics.stats_files.check_stats_dir(record.stats_dir)
        chosen = statistics.parse_window(window)
        friction = _positive("--u-tau", u_tau) if u_tau is not None else None
        inside = record.phase(phase) if phase is not None else None
        record.check_consistent()
        found = statistics.compute_statistics(record, chosen, phase=inside, axis=axis, u_tau=friction,
                                              progress=progress_bar("reading fields", quiet),
                                              choices=choices)
    except (SceneError, ValueError, FileNotFoundError) as error:
        raise _BadInput(str(error)) from None
    except ProgramFailed as error:  # postProcess (the cell centres and volumes) failed: its log tail
        raise _RunFailed(str(error)) from None
    for name, why in found.scalars.get("skipped", {}).items():
        click.echo(f"entrain: skipped {name}: {why}", err=True)
    body = statistics.write_run_statistics(record, found)
    click.echo(_stats_lines(body, phase, axis))
    click.echo("wrote " + ", ".join(str(run_dir / path) for path in body["files"].values() if path))


@cli.command()
@click.argument("run_dir", type=click.Path(path_type=Path), metavar="RUN_DIR")
@click.option("--reference", "reference", required=True, metavar="STUDY",
              help="The study whose numbers stand beside the run's (workflow/reference_data/STUDY.json), e.g. ji2013.")
@click.option("--quiet", is_flag=True, help="No progress bar (when the statistics are computed first).")
def report(run_dir: Path, reference: str, quiet: bool) -> None:
    """RUN_DIR/stats/report.md: the run's statistics beside a reference study's, with the figures.

    Reads RUN_DIR/stats/stats.json; without it runs `entrain stats RUN_DIR` (its defaults) first."""

    from . import statistics  # deferred: the statistics package (tens of ms)
    from .statistics.progress import progress_bar  # deferred: the statistics package (tens of ms)
    from .statistics.report import write_report  # deferred: the statistics package (tens of ms)

    try:
        load_study(reference)
        prelaunch.check_path_limits("RUN_DIR", run_dir)
        record = RunRecord.open(run_dir, require=("case",))
        statistics.stats_files.check_stats_dir(record.stats_dir)
        record.check_consistent()
        if not os.path.lexists(record.stats_dir / statistics.stats_files.STATS_JSON):
            click.echo(f"no {record.stats_dir / 'stats.json'}: computing the statistics first (entrain stats)")
            found = statistics.compute_statistics(record, progress=progress_bar("reading fields", quiet))
            for name, why in found.scalars.get("skipped", {}).items():
                click.echo(f"entrain: skipped {name}: {why}", err=True)
            statistics.write_run_statistics(record, found)
        written, gates = write_report(run_dir, reference, record)
    except (SceneError, ValueError, FileNotFoundError) as error:
        raise _BadInput(str(error)) from None
    except ProgramFailed as error:
        raise _RunFailed(str(error)) from None
    for gate in gates:  # the report's only verdicts; it is written whatever they are
        click.echo(f"gate: {gate.line()}")
    click.echo(f"wrote {written}")


def _number(value: Any) -> str:
    return "n/a" if value is None else f"{value:.6g}"


def _stats_lines(body: dict, phase: str | None, axis: str) -> str:
    window, u_tau = body["window"], body["u_tau"]
    lines = []
    if body["layers"] is not None:
        lines.append(
            f"window: {'phase ' + phase + ', ' if phase else ''}"
            f"{'running means' if window.get('means') == 'running' else str(window['snapshots']) + ' snapshots'}, t = "
            f"{_number(window['start_time'])} to {_number(window['end_time'])} s; {body['layers']} layers of "
            f"{body['cells_per_layer']['min']} to {body['cells_per_layer']['max']} cells across {axis}")
    else:
        lines.append(f"window: no fluid field ({body['why'].get('fluid')})")
    lines.append(
        f"U_b {_number(body['bulk_velocity'])} m/s; u_tau {_number(u_tau['wall_shear'])} m/s (wall shear), "
        f"{_number(u_tau['total_stress'])} m/s (total stress extrapolated), {_number(u_tau['driving_force'])} m/s "
        f"(driving force); used {_number(u_tau['used'])} ({u_tau['used_from'] or 'none'}); "
        f"U_b+ {_number(body['bulk_velocity_plus'])} (15.69: Lee & Moser 2015, Re_tau 182)")
    if body.get("bed"):
        bed = body["bed"]
        lines.append(f"bed: y_b {_number(bed['y_b'])} m, k_s {_number(bed['k_s'])} m, k_s+ {_number(bed['k_s_plus'])}"
                     + (f"; y_b/k {_number(bed['y_b_over_k'])}, k_s/k {_number(bed['k_s_over_k'])} "
                        f"(k {_number(bed['k'])} m; Table I: 0.84, 0.807)" if bed.get("k") else ""))
    if body.get("shields"):
        shields = body["shields"]
        lines.append(
            f"Shields number {_number(shields['theta'])} on the fitted y_b ({_number(shields['theta_drive'])} from "
            f"the drive; the scene's {_number(shields['theta_scene'])}), theta_c {_number(shields['critical'])} at "
            f"D* {_number(shields['d_star'])}")
    if body.get("q_s") is not None:
        lines.append(
            f"q_s {_number(body['q_s'])} m2/s (profile {_number(body['q_s_profile'])}), Phi {_number(body['phi'])}; "
            f"P(F_L > G) {_number(body['lift_exceeds_weight_probability'])} ({body.get('force_spheres')} spheres); "
            f"entrainment_probability {_number(body['entrainment_probability'])}")
    return "\n".join(lines)


def _positive(key: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{key}: got {text!r}; accepted: a number > 0")
    return value


def main(argv: Sequence[str] | None = None) -> NoReturn:
    """Entry point of the ``entrain`` script."""
    cli.main(args=list(argv) if argv is not None else None, prog_name="entrain")
