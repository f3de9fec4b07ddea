"""Numbers that follow from a scene: its spheres, Reynolds number, mesh, markers, time step.

:func:`derive` is the one place these are computed: it loads the spheres
into arrays (workflow/scene/sources.py), checks them (checks.py) and derives
the rest. ``load_scene`` calls it, so a loaded scene carries its derived
numbers (``scene.derived``) and a scene whose spheres or refined box cannot
be placed is refused at load time; later calls return the same object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from ..errors import SceneError
from ..mesh import AxisGrading, grade_axis, place_refined_box
from .checks import (
    check_dem_client, check_in_uniform_box, check_inside, check_overlap, check_reference_spheres, check_release,
    check_speed, check_velocities, motion_peak_speeds, path_bounds, peak_speed,
)
from .arrays import ParticleArrays
from .dem_step import MAX_DEM_STEPS, STEPS_PER_CONTACT, check_contact_softness, dem_steps
from .dem_step import dem_step_limit as _dem_step_limit
from .sources import build_particles
from .swept import check_paths_clear
from .cells import cells_mesh, flow_speed_scale
from .flow import boundary_kinds, depth, fluid_moments, wall_normal
from .sediment import SceneShields, scene_shields
from workflow.phases import planned_release

if TYPE_CHECKING:
    from .models import Scene

__all__ = [
    "Derived",
    "SpeedSource",
    "derive",
    "settling_speed",
    "stencil_reach",
    "COST_PER_CELL_STEP_S",
    "MEMORY_PER_CELL_BYTES",
    "MEMORY_OVERHEAD_BYTES",
    "RUNNING_MEANS_BYTES_PER_CELL",
    "FLUID_MOMENTS_BYTES_PER_CELL",
    "MAX_CELLS",
    "MAX_STEPS",
    "MAX_DEM_STEPS",
    "MAX_COURANT",
    "MAX_VISCOUS_NUMBER",
    "ONE_CORRECTOR_VISCOUS_NUMBER",
    "STEPS_PER_CONTACT",
    "OUTPUT_BYTES_PER_SPHERE_ROW",
    "OUTPUT_BUDGET_BYTES",
    "VTP_FILES",
    "auto_output_every",
    "auto_vtp_every",
    "dem_step_limit",
    "output_bytes",
]

_AXES = "xyz"

SpeedSource = Literal["velocity_scale", "terminal_speed"]
"""What ``Derived.speed_estimate`` is: the velocity scale (inflow, prescribed motion, the
flow's drive, a DEM's initial speeds), or the free spheres' terminal settling speed
estimated from their Galileo number (:func:`settling_speed`) where that is faster."""


# pimpleFoam's CPU time per cell, serial, on this machine kind, for one unit of
# cell work: estimated_cost_s = steps x outer correctors x (cells x (PISO
# correctors + 1) x this + markers x COST_PER_MARKER_STEP_S), the momentum
# equation of an outer corrector and each pressure corrector one unit. The
# CPU time of pimpleFoam's steps (not blockMesh, start-up, the DEM or the
# coupler). benchmarks/cost_model.py measures it on the runs the benchmarks
# leave (benchmarks/results/cost_model.md): 72 runs, median 0.75 us, 90th
# percentile 0.95 us, the largest 1.71 us; this is the 90th rounded up: the
# estimate over the measured CPU is 1.33 at the median, 1.05 at the 10th
# percentile, 0.58 at the least (it was 5.8-15 with 10 us before issue 10).
COST_PER_CELL_STEP_S = 1e-6

# pimpleFoam's peak resident memory (VmHWM), serial, with the IBM library
# loaded: MEMORY_OVERHEAD_BYTES + MEMORY_PER_CELL_BYTES x cells. Measured by
# benchmarks/memory_calibration.py (entrain run fixed-sphere-re20 for 3 steps at
# 6 to 32 cells per diameter, VmHWM polled from /proc; Debian OpenFOAM 1912,
# 32-bit labels, double precision; glibc's malloc kept from mmap, workflow/paths.py):
# 37 026 cells -> 148 220 kB up to 787 152 -> 1 193 548 kB
# (benchmarks/results/memory_calibration.csv); the least-squares line is
# 100.5 MB + 1432 B per cell, and these constants, rounded up, are 0.4-2.9 %
# above every measurement. Each further MPI rank adds about the overhead
# (workflow/prelaunch.estimate).
MEMORY_PER_CELL_BYTES = 1470.0
MEMORY_OVERHEAD_BYTES = 100e6

# The IBM library's share: with 1 to 4096 fixed spheres it took 0.56-1.87 us
# per marker and step (benchmarks/results/many_particles.md; a linear fit over
# them, 6.6 ms + 1.509 us per marker, R^2 0.999, before the 4096 rows' re-run
# on a quieter machine); rounded up to 2 us per marker per outer corrector. With one
# sphere it is 0.1 % of a step's cost, with thousands it matters.
COST_PER_MARKER_STEP_S = 2e-6
# The DEM's CPU time: COST_PER_DEM_STEP_S + COST_PER_SPHERE_DEM_STEP_S x spheres per DEM step.
# YADE 2023.02a here: one sphere 3.5 us a step inside a coupled run (`entrain run tencate-e4
# --set particles.materials.nylon.contact_time=1e-6 --set run.end_time=0.015`: 3 fluid steps of
# 10^5 substeps, 3e5 DEM steps in its summary's time_split dem_s of 1.06 s); without contacts 0.66
# us per sphere at 1000 and 1.0 at 6355 (benchmarks/results/yade_exchange.md, "DEM step"). Rounded
# up to 6 us + 2 us per sphere for contacts, which were not measured: counted, not calibrated.
COST_PER_DEM_STEP_S = 6e-6
COST_PER_SPHERE_DEM_STEP_S = 2e-6
# Markers' memory in the library (position, weights, stencil of 64 cells:
# about 1 kB each), per rank that holds them.
MEMORY_PER_MARKER_BYTES = 1024.0
# run.average_from: fieldAverage's UMean, UPrime2Mean and pMean (10 doubles a
# cell), and with spheres alphaSolidMean plus the library's fluidU, fluidUU
# and their means (19 more): counted, not measured (the calibration above ran
# without running means).
RUNNING_MEANS_BYTES_PER_CELL = 8.0 * 10
FLUID_MOMENTS_BYTES_PER_CELL = 8.0 * 19

# particles.h5 per row: 6 vectors (position, velocity, angular velocity,
# force, torque, probe velocity) and slip_rms per sphere, as doubles; time,
# step, time_step and courant per row; id, radius, density, fixed once per sphere.
OUTPUT_BYTES_PER_SPHERE_ROW = 19 * 8
_OUTPUT_BYTES_PER_ROW = 4 * 8
_OUTPUT_CONSTANT_BYTES = 4 * 8
# run.output_every: auto keeps every step unless the uncompressed estimate passes this budget
# (a few GB on disk for a day-long run of 10 000 spheres; gzip takes it lower: docs/outputs.md)
OUTPUT_BUDGET_BYTES = 2 * 1024**3
VTP_FILES = 100  # run.vtp_every: auto writes about this many .vtp files over a run

# Derived limits, each refused with one line naming the key behind it.
MAX_CELLS = 2**31 - 1  # OpenFOAM's label: Debian's build has WM_LABEL_SIZE=32
MAX_STEPS = 10**9  # fluid time steps in one run
MAX_COURANT = 100.0  # with a given run.time_step: the particle would cross 100 cells a step
# With run.adaptive_time_step and no run.time_step, the first step is this
# fraction of run.cfl h / velocity scale: the velocity scale underestimates the
# largest cell Courant number (1.26 x beside a fixed sphere at Re 20, where the
# flow speeds up around it), and the controller grows the step to its target by
# at most 1.2 a step (4 steps from 0.5).
ADAPTIVE_FIRST_STEP = 0.5
MAX_VISCOUS_NUMBER = 1e6  # nu dt / h^2: "auto" gives 12 pressure correctors there
# Without run.time_step the scene's speed sets the step (run.cfl h / speed); a speed that
# crosses less than this fraction of a cell in the whole run is as good as zero and sets none
# (a run at 1e-300 m/s was one step long).
MIN_CELLS_CROSSED = 0.01


# At most this viscous number, with two or more outer correctors, one PISO
# corrector per outer corrector is enough (auto_correctors).
ONE_CORRECTOR_VISCOUS_NUMBER = 0.15


def _means_bytes(scene: Scene) -> float:
    """Bytes a cell of the running means takes (``RUNNING_MEANS_BYTES_PER_CELL`` and, with
    spheres, ``FLUID_MOMENTS_BYTES_PER_CELL``); 0 without ``run.average_from``."""
    if scene.run.average_from is None:
        return 0.0
    return RUNNING_MEANS_BYTES_PER_CELL + (FLUID_MOMENTS_BYTES_PER_CELL if fluid_moments(scene) else 0.0)


def auto_correctors(viscous_number: float, n_outer: int) -> int:
    """PISO pressure correctors for ``solver.n_correctors: auto``: 2, plus one per factor 4
    of the viscous number nu dt / h^2 above 1 (1.09 and 2.46 -> 3, 7.2 and 12.8 -> 4);
    1 with ``n_outer`` >= 2 outer correctors at a viscous number of at most
    ``ONE_CORRECTOR_VISCOUS_NUMBER`` (two pressure solves a step either way).

    Measured (docs/accuracy.md, closed boxes): with 2 correctors pimpleFoam diverged from
    the graded far field at viscous numbers 2.46 (ten Cate E1, 12 cells per diameter) and
    3.6-7.2 (rotating sphere, 12); with 3 they ran, up to 7.2, and diverged at 12.8
    (rotating sphere, 16), which ran with 4; a 4th corrector at 7.2, or a 5th and 6th at
    12.8, changed the torque by < 1e-4 at a cost within 3 % (converged correctors are
    cheap). Below 1 (every drag and E4 run) 2 are enough. With two outer correctors
    one PISO corrector ran ten Cate's E1 (8 cells per diameter) at a viscous number of
    0.136 and E4 at 0.086 (peak speed 0.26 points closer to the measured one, u(t)
    0.16 points, for 0.71 of the CPU), and diverged within 16 steps at 0.27, 0.55 and
    1.09 (E1 with a shorter step): the limit 0.15 keeps a factor 1.8 from the first
    divergence.
    """
    if n_outer >= 2 and viscous_number <= ONE_CORRECTOR_VISCOUS_NUMBER:
        return 1
    if viscous_number <= 1.0:
        return 2
    return 2 + math.ceil(math.log(viscous_number, 4))


def auto_outer_correctors(scene: Scene, particles: ParticleArrays) -> int:
    """PIMPLE outer correctors for ``solver.n_outer_correctors: auto``.

    1 when no particle's markers move through the mesh (every particle fixed,
    or spinning in place at a constant rate): the IBM forcing is kept from
    step to step and converges over the steps, so one corrector per step
    reaches the same steady drag and torque (fixed sphere, Re 20, 8 cells per
    diameter: Cd 2.8712 with 1 against 2.8663 with 2; rotating sphere: torque
    -4.67 % against -4.64 %; each at about half the cost). 2 when a particle
    translates (a DEM code moves it, or a prescribed velocity): with one
    corrector the forcing lags the moving markers, the slip doubles and ten
    Cate's E4 peak speed reads 0.6 points lower (docs/accuracy.md, "Solver
    settings").
    """
    return 2 if translating(scene, particles).any() else 1


def translating(scene: Scene, particles: ParticleArrays) -> np.ndarray:
    """Per particle, whether its markers move through the mesh: a free sphere the DEM moves, or
    a prescribed motion other than fixed or spinning in place."""
    if scene.dem.moves_particles:
        return ~np.asarray(particles.fixed, dtype=bool)
    moving = np.array([not (m.kind == "fixed" or (m.kind == "constant" and not any(m.velocity)))
                       for m in particles.motions], dtype=bool)
    return moving[particles.motion] if len(moving) else np.zeros(particles.count, dtype=bool)


@dataclass(frozen=True, eq=False)
class Derived:
    """Derived numbers of one scene (SI units)."""

    particles: ParticleArrays  # every sphere, as arrays (workflow/scene/arrays.py)
    velocity_scale: float  # m/s: max(inflow, peak surface speed of the particles, the flow's): the CFL step's
    reynolds: float  # speed_estimate D / nu, D the largest diameter
    cell_size: float  # h = D_min / cells_per_diameter, m (the smallest sphere's diameter)
    refined_box: tuple[np.ndarray, np.ndarray]  # (min, max), nodes at min + i h
    cells_per_axis: tuple[int, int, int]
    cells: int
    cells_refined: int
    markers_per_particle: int  # of the largest sphere
    time_step: float  # s
    steps: int
    courant: float  # speed_estimate time_step / h
    estimated_cost_s: float  # CPU s of pimpleFoam: steps x outer x (cells x (PISO + 1) x 1 us + markers x 2 us)
    estimated_memory_bytes: float  # pimpleFoam's peak resident memory, serial
    grading: tuple[AxisGrading, AxisGrading, AxisGrading]  # blockMesh's (before refineHexMesh)
    refinement_levels: int = 0  # mesh.refinement_levels resolved: refineHexMesh's passes over the box
    far_field_expansion: float = 1.2  # the growth ratio outside the box (mesh.max_expansion, or auto's)
    dem_time_step: float | None = None  # s; None when no DEM runs (prescribed motion)
    dem_substeps: int | None = None  # DEM steps per fluid step: dem_time_step = time_step / it
    viscous_number: float = 0.0  # nu time_step / h^2
    n_correctors: int = 2  # solver.n_correctors resolved ("auto": see auto_correctors)
    n_outer_correctors: int = 2  # solver.n_outer_correctors resolved ("auto": see auto_outer_correctors)
    # run.adaptive_time_step: time_step is the initial step and steps (so the cost
    # estimate) an estimate at that step; the coupler picks each step up to max_time_step
    adaptive: bool = False
    max_time_step: float | None = None  # s; None with a fixed step
    markers: int = 0  # every sphere's markers
    estimated_step_cost_s: float = 0.0  # CPU s of one fluid step (all outer correctors)
    # CPU s of the DEM: its steps x (COST_PER_DEM_STEP_S + spheres x COST_PER_SPHERE_DEM_STEP_S); 0 without one
    estimated_dem_cost_s: float = 0.0
    estimated_output_bytes: float = 0.0  # particles.h5 at output_every, uncompressed
    output_every: int = 1  # run.output_every resolved ("auto": auto_output_every)
    vtp_every: int = 1  # run.vtp_every resolved ("auto": auto_vtp_every)
    # False in a scene without spheres on a mesh.cells mesh: no uniform box, the
    # library is told so (refined_box then spans one cell at domain.min, unused)
    uniform_box: bool = True
    # the Shields number the scene sets (a channel with spheres: workflow/scene/sediment.py), else None
    shields: SceneShields | None = None
    # m/s: the fastest speed known before the run, max(velocity_scale, settling_speed), and which
    # of the two it is: what reynolds and courant are at, the contact check's impact speed
    speed_estimate: float = 0.0
    speed_from: SpeedSource = "velocity_scale"
    # the channel: every face's kind (wall, slip, inlet, outlet, periodic), the wall-normal axis and its
    # no-slip faces (None without a channel), the drive's length (half the gap between two walls, the
    # whole gap under a lid; None without a wall): workflow/scene/flow.py, computed here once
    boundary_kinds: dict[str, str] = field(default_factory=dict)
    wall_normal: tuple[int, list[str]] | None = None
    depth: float | None = None
    # m: the statistics' sphere diameter D, the mean of the free spheres' (of all, without free ones;
    # 0 without spheres: ParticleArrays.reference_diameter): the Shields number, the slots, q*
    reference_diameter: float = 0.0

    @property
    def end_time(self) -> float:
        return self.steps * self.time_step

    @property
    def estimated_total_cost_s(self) -> float:
        """CPU s of the run's programs: pimpleFoam's estimate and the DEM's (what the cost guard judges)."""
        return self.estimated_cost_s + self.estimated_dem_cost_s

    @property
    def refined_cells_per_axis(self) -> tuple[int, int, int]:
        lo, hi = self.refined_box
        return tuple(int(round(n)) for n in (hi - lo) / self.cell_size)  # type: ignore[return-value]


def _fmt_vector(values) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in values) + "]"


def stencil_reach(scene: Scene, h: float, radius: float | np.ndarray | None = None) -> float | np.ndarray:
    """How far from a sphere's centre its marker stencils reach, m (per sphere for an array).

    The radius (by default the largest sphere's), plus the kernel half-width
    (1.5 cells roma3, 2 peskin4), plus one cell; the inward marker retraction
    is ignored (conservative). Where this crosses a wall, the uniform box must
    reach the wall.
    """
    if radius is None:
        radius = float(derive(scene).particles.radius.max())
    return radius + (scene.ibm.kernel_half_width + 1.0) * h


def _markers(diameter: np.ndarray, h: float, retraction: float) -> np.ndarray:
    # The C++ library uses exactly this count per sphere (Fibonacci points on
    # the retracted shell, spacing about h).
    return np.round(np.pi * ((np.asarray(diameter) - 2.0 * retraction * h) / h) ** 2).astype(np.int64)


def _check_whole_cells(length: float, h: float, what: str, where: str) -> None:
    cells = length / h
    if abs(cells - round(cells)) > 1e-6:
        raise SceneError(
            f"domain: got {what} of {length:.6g} m = {cells:.6g} cells of h = {h:.6g} m; "
            f"accepted: a whole number of cells {where}"
        )


def _refined_box(
    scene: Scene, particles: ParticleArrays, h: float, paths: tuple[np.ndarray, np.ndarray],
    block_cell: float, expansion: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The uniform box: the given mesh.refined_box (checked to cover every stencil), or
    one covering every sphere's path plus mesh.refinement_margin diameters (never less
    than the stencil); uniform from wall to wall when the DEM moves a free sphere.
    ``block_cell``: the size of blockMesh's cells in the box (``h`` unless
    mesh.refinement_levels refines them), whole numbers of which it spans; ``expansion``: the
    far field's growth ratio."""
    domain, mesh = scene.domain, scene.mesh
    radius = particles.radius
    reach = stencil_reach(scene, h, radius)
    h = block_cell  # from here on: what the box is placed and graded in
    # Uniform cells beyond each sphere's surface: the margin, never less than the stencil.
    half_width = radius + np.maximum(mesh.refinement_margin * particles.diameter, reach - radius)
    path_lo, path_hi = (paths[0] - half_width[:, None]).min(axis=0), (paths[1] + half_width[:, None]).max(axis=0)
    max_cell = mesh.max_cell_size * float(particles.diameter.min())

    given = mesh.refined_box
    if given is not None:
        check_in_uniform_box(scene, particles, paths[0], paths[1], reach, given)
    # A sphere the DEM moves may go anywhere: unless told otherwise, the mesh
    # is uniform from wall to wall (fixed spheres alone: their extent and margin).
    uniform_everywhere = scene.dem.moves_particles and bool(particles.free.any()) and given is None
    box_lo, box_hi = np.zeros(3), np.zeros(3)
    for axis in range(3):
        lo, hi = domain.min[axis], domain.max[axis]
        name = _AXES[axis]
        if domain.periodic[axis]:
            _check_whole_cells(
                hi - lo, h, f"a periodic {name} length",
                "on a periodic axis (change domain or mesh.cells_per_diameter)",
            )
            box_lo[axis], box_hi[axis] = lo, hi
            continue
        # A stencil may cross a wall: the library drops the lattice points
        # beyond it (no fluid there), provided the uniform box reaches that
        # wall (check_in_uniform_box clips the stencils there too).
        if uniform_everywhere:
            _check_whole_cells(
                hi - lo, h, f"a {name} length",
                f"along every axis with dem.backend {scene.dem.backend} (the DEM may take the "
                f"spheres anywhere, so the mesh is uniform from wall to wall; change domain or "
                f"mesh.cells_per_diameter, or give mesh.refined_box)",
            )
            box_lo[axis], box_hi[axis] = lo, hi
            continue
        if given is not None:
            if not (lo <= given.min[axis] and given.max[axis] <= hi):
                raise SceneError(
                    f"mesh.refined_box: got {name} from {given.min[axis]:.6g} to "
                    f"{given.max[axis]:.6g} m; accepted: a box inside the domain "
                    f"({name} from {lo:.6g} to {hi:.6g} m)"
                )
            need_lo, need_hi, anchor = given.min[axis], given.max[axis], given.min[axis]
        else:
            need_lo = max(lo, path_lo[axis])
            need_hi = min(hi, path_hi[axis])
            anchor = None
        try:
            box_lo[axis], box_hi[axis] = place_refined_box(
                lo, hi, need_lo, need_hi, h, expansion, max_cell, anchor
            )
        except ValueError as error:
            key = "mesh.refined_box" if given is not None else "domain"
            raise SceneError(
                f"{key}: got {name} from {lo:.6g} to {hi:.6g} m; accepted: room for the "
                f"refined box and graded cells along {name} ({error})"
            ) from None
    return box_lo, box_hi


def _graded_block(
    scene: Scene, particles: ParticleArrays, h: float, paths: tuple[np.ndarray, np.ndarray], levels: int,
    expansion: float,
) -> tuple[np.ndarray, np.ndarray, tuple[AxisGrading, AxisGrading, AxisGrading]]:
    """The uniform box and blockMesh's grading for cells of ``h`` in the box after ``levels``
    refinements: blockMesh's cells there are 2^levels h, and the far field grows from them by
    ``expansion`` at most."""
    mesh, block_cell = scene.mesh, 2**levels * h
    box_lo, box_hi = _refined_box(scene, particles, h, paths, block_cell=block_cell, expansion=expansion)
    max_cell = mesh.max_cell_size * float(particles.diameter.min())
    grading = tuple(
        grade_axis(
            scene.domain.min[axis], scene.domain.max[axis], box_lo[axis], box_hi[axis],
            block_cell, expansion, max_cell, scene.domain.periodic[axis],
        )
        for axis in range(3)
    )
    return box_lo, box_hi, grading  # type: ignore[return-value]


def auto_refinement_levels(
    scene: Scene, particles: ParticleArrays, h: float, paths: tuple[np.ndarray, np.ndarray],
) -> tuple[int, tuple, float]:
    """``mesh.refinement_levels: auto``: 1 where the uniform box holds the spheres' paths and
    their wakes, in a far field that is there only to hold the walls away; else 0. With the
    box, blockMesh's grading and the far field's growth ratio it gives.

    1 needs: every particle translating (its box is its whole path, so the wake it leaves
    stays in the box; a fixed sphere's wake runs out into the coarse far field), no periodic
    axis (a periodic flow, a channel or an array, is resolved along it everywhere), a start
    that is not ``turbulent`` (written in blockMesh's cell order), a box that leaves a graded
    far field on some axis, and one that can be placed and graded from blockMesh cells of
    2 h. Below a Reynolds number of ``COARSE_FAR_FIELD_REYNOLDS`` (``translation_reynolds``)
    the disturbance decays as D / r, as in Stokes flow, and the far field out to the walls
    carries part of the drag: there it grows by at most ``STOKES_FAR_FIELD_EXPANSION``,
    which puts nearly as many cells across a gap as level 0's 1.2 from h does, and where no
    such far field fits, 0. Measured (docs/accuracy.md, "The far field from 2 h"), against
    0: ten Cate's E4 (Re 32) at 6-16 cells per diameter, peak speed and u(t) within 0.07
    points for 0.31-0.38 of the CPU; E1 (Re 1.5) grown by 1.2 read its peak 0.2-0.37
    points higher, by 1.1 within 0.1 at 6 and 12; fixed spheres at 12 cells per diameter,
    Cd +0.14 points at Re 20, +0.35 at Re 50 and +0.62 at Re 100: why a fixed sphere keeps 0.
    """
    expansion = scene.mesh.max_expansion
    if (translating(scene, particles).all() and not any(scene.domain.periodic)
            and scene.flow.initial.kind != "turbulent"):
        coarse_expansion = expansion
        if translation_reynolds(scene, particles) < COARSE_FAR_FIELD_REYNOLDS:
            coarse_expansion = min(expansion, STOKES_FAR_FIELD_EXPANSION)
        try:
            coarse = _graded_block(scene, particles, h, paths, 1, coarse_expansion)
        except SceneError:  # no such far field fits
            coarse = None
        # a box uniform wall to wall leaves nothing to coarsen
        if coarse is not None and not (np.allclose(coarse[0], scene.domain.min)
                                       and np.allclose(coarse[1], scene.domain.max)):
            return 1, coarse, coarse_expansion
    return 0, _graded_block(scene, particles, h, paths, 0, expansion), expansion


COARSE_FAR_FIELD_REYNOLDS = 10.0
"""Below this Reynolds number of a translating sphere, ``mesh.refinement_levels: auto`` grows
the far field by at most ``STOKES_FAR_FIELD_EXPANSION``: between ten Cate's E1 (1.5, moved by
1.2) and E4 (32, not); a limit set between two measured cases, not measured between them
(docs/accuracy.md)."""
STOKES_FAR_FIELD_EXPANSION = 1.1
"""The far field's growth from 2 h below ``COARSE_FAR_FIELD_REYNOLDS``: E1's peak speed within
0.1 points of level 0's at 6 and 12 cells per diameter (1.2: 0.37 and 0.31)."""


def terminal_speeds(scene: Scene, particles: ParticleArrays) -> np.ndarray:
    """Each free sphere's terminal settling speed in an unbounded fluid, m/s (order of ``particles.free``).

    From the Galileo number Ga^2 = |rho_p / rho_f - 1| |g| D^3 / nu^2 and Schiller &
    Naumann's drag (1933; Cd = 24 / Re (1 + 0.15 Re^0.687)): 18 Re (1 + 0.15 Re^0.687) =
    Ga^2, solved by bisection (ten Cate's E1: Re 1.6, measured 1.5; E4: 32, measured 31.9).
    """
    nu = scene.fluid.kinematic_viscosity
    free = particles.free
    diameter, density = particles.diameter[free], particles.density[free]
    gravity = float(np.linalg.norm(scene.gravity))
    galileo2 = np.abs(density / scene.fluid.density - 1.0) * gravity * diameter**3 / nu**2
    low, high = np.zeros_like(galileo2), np.maximum(galileo2 / 18.0, 1e-300)  # Stokes: an upper bound
    for _ in range(80):  # bisection: 18 Re (1 + 0.15 Re^0.687) rises with Re
        middle = 0.5 * (low + high)
        above = 18.0 * middle * (1.0 + 0.15 * middle**0.687) > galileo2
        high, low = np.where(above, middle, high), np.where(above, low, middle)
    return 0.5 * (low + high) * nu / np.where(diameter > 0, diameter, 1.0)


def settling_speed(scene: Scene, particles: ParticleArrays) -> float:
    """The fastest terminal settling speed of the spheres a DEM moves (:func:`terminal_speeds`),
    m/s; 0 with prescribed motion or no free sphere.

    What a settling sphere's run is sized by before it starts: a DEM scene released from
    rest has no velocity scale (its spheres start at rest), and ``mesh.refinement_levels:
    auto`` and the contact check go by this speed (ten Cate's E4: 0.129 m/s, measured 0.122).
    """
    if not scene.dem.moves_particles or not particles.free.any():
        return 0.0
    return float(terminal_speeds(scene, particles).max())


def translation_reynolds(scene: Scene, particles: ParticleArrays) -> float:
    """The Reynolds number a translating sphere is expected to reach, before the run.

    Prescribed motion: its peak surface speed over the run, U D / nu (D the largest
    diameter). A DEM moving free spheres: the least over them of the terminal Reynolds
    number (:func:`terminal_speeds`), or their initial speed if larger.
    """
    nu = scene.fluid.kinematic_viscosity
    if not scene.dem.moves_particles:
        return peak_speed(scene, particles) * float(particles.diameter.max(initial=0.0)) / nu
    free = particles.free
    if not free.any():
        return 0.0
    diameter = particles.diameter[free]
    speed = np.maximum(terminal_speeds(scene, particles), np.linalg.norm(particles.initial_velocity[free], axis=1))
    return float((speed * diameter / nu).min())


def _check_mesh_refinement(scene: Scene) -> None:
    """mesh.refinement_levels needs blockMesh's cell numbering nowhere: not with mesh.cells nor
    a turbulent start (both written cell by cell in blockMesh's order)."""
    if scene.mesh.refinement_levels in ("auto", 0):
        return
    if scene.mesh.cells is not None:
        raise SceneError(
            f"mesh.refinement_levels: got {scene.mesh.refinement_levels}; accepted: 0 with mesh.cells "
            f"(a uniform box of spheres is what it refines)"
        )
    if scene.flow.initial.kind == "turbulent":
        raise SceneError(
            f"mesh.refinement_levels: got {scene.mesh.refinement_levels}; accepted: 0 with "
            f"flow.initial kind turbulent (its field is written in blockMesh's cell order)"
        )


def dem_step_limit(scene: Scene, particles: ParticleArrays | None = None) -> tuple[float, str]:
    """workflow/scene/dem_step.py's limit, for ``scene``'s own spheres by default."""
    return _dem_step_limit(scene, derive(scene).particles if particles is None else particles)


def _max_time_step(scene: Scene, particles: ParticleArrays, initial: float, h: float) -> float:
    """The adaptive step's cap, s: ``run.max_time_step``, by default 4 x the initial step.

    Never beyond the viscous-number limit, nor, with ``dem.substeps`` given, that many
    DEM steps at the contact law's limit; never below the initial step.
    """
    run, nu = scene.run, scene.fluid.kinematic_viscosity
    viscous_cap = MAX_VISCOUS_NUMBER * h**2 / nu
    if run.max_time_step is None:
        cap = min(4.0 * initial, viscous_cap)
        if scene.dem.moves_particles and scene.dem.substeps is not None:
            cap = min(cap, dem_step_limit(scene, particles)[0] * scene.dem.substeps)
        return max(cap, initial)
    cap = float(run.max_time_step)
    if cap < initial * (1 - 1e-12):
        raise SceneError(
            f"run.max_time_step: got {cap:.6g} s; accepted: at least the initial step {initial:.6g} s "
            "(run.time_step, or run.cfl x h / velocity scale)"
        )
    if cap > viscous_cap:
        raise SceneError(
            f"run.max_time_step: got {cap:.6g} s, a viscous number nu dt / h^2 of {nu * cap / h**2:.3g}; "
            f"accepted: at most {viscous_cap:.6g} s (a viscous number of {MAX_VISCOUS_NUMBER:.0e})"
        )
    return cap


def _check_cells(scene: Scene, cells_per_axis: tuple[int, ...], refined: int) -> None:
    """Refuse a mesh beyond OpenFOAM's 32-bit label, naming what makes it so large."""
    cells = math.prod(cells_per_axis)
    if cells <= MAX_CELLS:
        return
    counts = " x ".join(str(n) for n in cells_per_axis)
    limit = f"a mesh of at most {MAX_CELLS} cells (OpenFOAM's 32-bit label)"
    if scene.dem.moves_particles and scene.mesh.refined_box is None:  # uniform wall to wall
        raise SceneError(
            f"domain: got {_fmt_vector(scene.domain.min)} to {_fmt_vector(scene.domain.max)} m, "
            f"which makes {float(cells):.3g} uniform cells ({counts}); accepted: {limit}: a smaller "
            f"domain, fewer mesh.cells_per_diameter, or a mesh.refined_box (with dem.backend "
            f"{scene.dem.backend} and none, the mesh is uniform from wall to wall)"
        )
    if refined > MAX_CELLS:  # the uniform box alone
        mesh = scene.mesh
        raise SceneError(
            f"mesh.cells_per_diameter: got {mesh.cells_per_diameter}, which makes {float(cells):.3g} "
            f"cells ({counts}; {float(refined):.3g} in the uniform box); accepted: {limit}: fewer "
            f"cells per diameter or a smaller refined box"
        )
    domain = scene.domain
    raise SceneError(
        f"domain: got {_fmt_vector(domain.min)} to {_fmt_vector(domain.max)} m, which makes "
        f"{float(cells):.3g} cells ({counts}); accepted: {limit}: a smaller domain, a larger "
        f"mesh.max_cell_size or fewer mesh.cells_per_diameter"
    )


def _check_time_step(scene: Scene, velocity_scale: float) -> None:
    if scene.run.time_step is not None or velocity_scale > 0.0:
        return
    why = (
        "the DEM moves the spheres from rest, so no velocity is known before the run"
        if scene.dem.moves_particles
        else "nothing moves"
    )
    raise SceneError(
        f"run.time_step: got null; accepted: a time step > 0 in s ({why}, "
        f"so the CFL number cannot set one)"
    )


def output_bytes(count: int, steps: int, output_every: int) -> float:
    """The size of ``particles.h5`` written every ``output_every`` steps, uncompressed, bytes
    (a row every ``output_every`` steps and one at the last step: at most steps // k + 1)."""
    rows = steps // output_every + 1
    return float(rows) * (count * OUTPUT_BYTES_PER_SPHERE_ROW + _OUTPUT_BYTES_PER_ROW) + count * _OUTPUT_CONSTANT_BYTES


def auto_output_every(count: int, steps: int, budget: float = OUTPUT_BUDGET_BYTES) -> int:
    """``run.output_every: auto``: 1 when every step fits ``budget`` (uncompressed), else the
    smallest interval whose estimate does (every step's row at the least: ``steps``)."""
    if output_bytes(count, steps, 1) <= budget:
        return 1
    per_row = count * OUTPUT_BYTES_PER_SPHERE_ROW + _OUTPUT_BYTES_PER_ROW
    rows = int((budget - count * _OUTPUT_CONSTANT_BYTES) // per_row)  # rows that fit, >= steps // k + 1
    if rows < 2:
        return max(1, steps)
    every = max(1, math.ceil(steps / (rows - 1)))
    while every > 1 and output_bytes(count, steps, every - 1) <= budget:  # the smallest that fits
        every -= 1
    while output_bytes(count, steps, every) > budget and every < steps:
        every += 1
    return every


def auto_vtp_every(steps: int, output_every: int) -> int:
    """``run.vtp_every: auto``: about ``VTP_FILES`` files over ``steps``, and no more often
    than ``particles.h5``'s rows."""
    return max(output_every, math.ceil(steps / VTP_FILES))


def derive(scene: Scene) -> Derived:
    """Every derived number of ``scene``, its spheres first; :class:`SceneError` if a sphere
    or the mesh is refused. Computed once per scene (``scene.derived`` after loading)."""
    if scene._derived is not None:
        return scene._derived
    derived = _derive(scene)
    scene._derived = derived
    return derived


def _derive(scene: Scene) -> Derived:
    mesh, run = scene.mesh, scene.run
    particles = build_particles(scene)
    check_velocities(scene, particles)
    check_dem_client(scene, particles)
    check_reference_spheres(scene, particles)
    check_release(scene, particles)
    check_speed(scene, particles)
    paths = path_bounds(particles, run.end_time)
    check_inside(scene, particles, *paths)
    check_overlap(scene, particles)
    check_paths_clear(scene, particles)
    inflow = scene.flow.inflow_velocity or 0.0
    velocity_scale = max(inflow, peak_speed(scene, particles), flow_speed_scale(scene, particles))
    _check_time_step(scene, velocity_scale)
    settling = settling_speed(scene, particles)
    speed_from: SpeedSource = "terminal_speed" if settling > velocity_scale else "velocity_scale"
    speed_estimate = max(velocity_scale, settling)
    if scene.dem.moves_particles and particles.free.any():
        check_contact_softness(scene, particles, speed_estimate)

    if mesh.cells is not None:  # a mesh given by its cell counts (workflow/scene/cells.py)
        given = cells_mesh(scene, particles)
        h, (box_lo, box_hi), grading, uniform_box = given.cell_size, given.box, given.grading, given.uniform_box
        cells_per_axis = tuple(g.cells for g in grading)
        refined = list(cells_per_axis) if uniform_box else [0, 0, 0]
        _check_mesh_refinement(scene)
        levels, expansion = 0, mesh.max_expansion
    else:
        if particles.count == 0:
            raise SceneError(
                "mesh.cells: got null; accepted: three cell counts [nx, ny, nz] in a scene without "
                "spheres (mesh.cells_per_diameter needs a sphere to measure)"
            )
        uniform_box = True
        h = float(particles.diameter.min()) / mesh.cells_per_diameter
        levels = mesh.refinement_levels
        expansion = mesh.max_expansion
        if levels == "auto":
            levels, block, expansion = auto_refinement_levels(scene, particles, h, paths)
        else:
            _check_mesh_refinement(scene)
            block = _graded_block(scene, particles, h, paths, levels, expansion)
        box_lo, box_hi, grading = block
        cells_per_axis = tuple(g.cells for g in grading)
        refined = [g.uniform.cells * 2**levels for g in grading]
    # blockMesh's cells, of which those in the box are each split into 8 per level
    cells = math.prod(cells_per_axis) + math.prod(refined) - math.prod(refined) // 8**levels
    _check_cells(scene, cells_per_axis, math.prod(refined))
    # The cell the velocity scale crosses: h, or in a flow without spheres on
    # mesh.cells the smallest streamwise (x) cell: the flow runs along x, and the
    # wall-normal cells shrink where the velocity falls to zero (the adaptive
    # step then follows the real cell Courant number)
    flow_cell = h if uniform_box else float(grading[0].cell_sizes.min())

    if run.time_step is not None:
        first_guess = run.time_step
    else:
        first_guess = run.cfl * flow_cell / velocity_scale  # velocity_scale > 0: checked by Scene
        if run.adaptive_time_step:
            first_guess *= ADAPTIVE_FIRST_STEP
    if run.time_step is None and velocity_scale * run.end_time < MIN_CELLS_CROSSED * flow_cell:
        _refuse_slow_scale(scene, particles, inflow, velocity_scale, flow_cell)
    steps_wanted = run.end_time / first_guess  # bounded: end_time <= 1e6 s, the step >= 1e-16 s
    if steps_wanted > MAX_STEPS:
        raise SceneError(
            f"run.end_time: got {run.end_time:.6g} s, which takes {steps_wanted:.3g} time steps of "
            f"{first_guess:.3g} s; accepted: at most {MAX_STEPS:.0e} time steps (a shorter "
            f"run.end_time, a longer run.time_step or a coarser mesh)"
        )
    steps = max(1, math.ceil(steps_wanted - 1e-9))
    time_step = run.end_time / steps
    courant = velocity_scale * time_step / flow_cell
    if courant > MAX_COURANT:  # only a given run.time_step can do this: the CFL one is <= 1
        raise SceneError(
            f"run.time_step: got {run.time_step:.6g} s, a Courant number of {courant:.3g} at "
            f"{velocity_scale:.3g} m/s on cells of {h:.3g} m; accepted: a step giving a Courant "
            f"number of at most {MAX_COURANT:g}"
        )
    _check_release_step(scene, time_step, steps)
    max_time_step = None
    if run.adaptive_time_step:
        max_time_step = _max_time_step(scene, particles, time_step, h)
        # The DEM takes the same substeps every fluid step: enough for the largest
        _, dem_substeps = dem_steps(scene, particles, max_time_step, steps)
        dem_time_step = None if dem_substeps is None else time_step / dem_substeps
    else:
        dem_time_step, dem_substeps = dem_steps(scene, particles, time_step, steps)

    viscous_number = scene.fluid.kinematic_viscosity * time_step / h**2
    if viscous_number > MAX_VISCOUS_NUMBER:
        key, value = ("run.time_step", f"{time_step:.6g} s") if run.time_step is not None else (
            "fluid.kinematic_viscosity", f"{scene.fluid.kinematic_viscosity:.6g} m2/s")
        raise SceneError(
            f"{key}: got {value}, a viscous number nu dt / h^2 of {viscous_number:.3g}; accepted: "
            f"a viscous number of at most {MAX_VISCOUS_NUMBER:.0e} (a shorter run.time_step or a "
            f"smaller run.cfl)"
        )
    n_outer = scene.solver.n_outer_correctors
    if n_outer == "auto":
        n_outer = auto_outer_correctors(scene, particles)
    n_correctors = scene.solver.n_correctors
    if n_correctors == "auto":  # adaptive: enough for the largest step
        n_correctors = auto_correctors(
            viscous_number if max_time_step is None
            else scene.fluid.kinematic_viscosity * max_time_step / h**2,
            int(n_outer),
        )
    markers = _markers(particles.diameter, h, scene.ibm.retraction)
    output_every = run.output_every
    if output_every == "auto":
        output_every = auto_output_every(particles.count, steps)
    vtp_every = run.vtp_every
    if vtp_every == "auto":
        vtp_every = auto_vtp_every(steps, output_every)
    step_cost = (cells * (int(n_correctors) + 1) * COST_PER_CELL_STEP_S
                 + int(markers.sum()) * COST_PER_MARKER_STEP_S) * n_outer
    dem_cost = 0.0 if dem_substeps is None else float(dem_substeps) * steps * (
        COST_PER_DEM_STEP_S + COST_PER_SPHERE_DEM_STEP_S * particles.count)
    return Derived(
        particles=particles,
        velocity_scale=velocity_scale,
        reynolds=speed_estimate * float(particles.diameter.max(initial=0.0)) / scene.fluid.kinematic_viscosity,
        cell_size=h,
        refined_box=(box_lo, box_hi),
        cells_per_axis=cells_per_axis,  # type: ignore[arg-type]
        cells=cells,
        cells_refined=math.prod(refined),
        uniform_box=uniform_box,
        markers_per_particle=int(markers.max(initial=0)),
        time_step=time_step,
        steps=steps,
        courant=speed_estimate * time_step / flow_cell,
        estimated_cost_s=steps * step_cost,
        estimated_memory_bytes=MEMORY_OVERHEAD_BYTES + (MEMORY_PER_CELL_BYTES + _means_bytes(scene)) * cells
        + MEMORY_PER_MARKER_BYTES * int(markers.sum()),
        grading=grading,  # type: ignore[arg-type]
        refinement_levels=int(levels),
        far_field_expansion=float(expansion),
        dem_time_step=dem_time_step,
        dem_substeps=dem_substeps,
        viscous_number=viscous_number,
        n_correctors=int(n_correctors),
        n_outer_correctors=int(n_outer),
        adaptive=bool(run.adaptive_time_step),
        max_time_step=max_time_step,
        markers=int(markers.sum()),
        estimated_step_cost_s=step_cost,
        estimated_dem_cost_s=dem_cost,
        estimated_output_bytes=output_bytes(particles.count, steps, output_every),
        output_every=output_every,
        vtp_every=vtp_every,
        shields=scene_shields(scene, particles),
        speed_estimate=speed_estimate,
        speed_from=speed_from,
        boundary_kinds=boundary_kinds(scene),
        wall_normal=wall_normal(boundary_kinds(scene)),
        depth=depth(scene),
        reference_diameter=particles.reference_diameter(),
    )


def _refuse_slow_scale(scene: Scene, particles: ParticleArrays, inflow: float, velocity_scale: float,
                       cell: float) -> None:
    """The speed that sets the time step moves less than ``MIN_CELLS_CROSSED`` of a cell in the
    whole run: as good as zero, it sets no step (1e-300 m/s made the run one step), named by its key."""
    if velocity_scale == inflow:
        key, value = "flow.inflow_velocity", f"{inflow:.6g} m/s"
    elif velocity_scale == peak_speed(scene, particles) and particles.motions:
        fastest = int(np.argmax(motion_peak_speeds(scene, particles)))
        key = particles.key(int(np.argmax(particles.motion == fastest)), "motion")
        value = f"a peak speed of {velocity_scale:.6g} m/s"
    else:
        key, value = "flow.drive", f"a flow of {velocity_scale:.6g} m/s"
    raise SceneError(
        f"{key}: got {value}, which crosses {velocity_scale * scene.run.end_time / cell:.3g} of a cell "
        f"({cell:.3g} m) by run.end_time {scene.run.end_time:.6g} s, too slow to set the CFL time step; "
        f"accepted: a speed that crosses at least {MIN_CELLS_CROSSED:g} of a cell, or a given run.time_step"
    )


def _check_release_step(scene: Scene, time_step: float, steps: int) -> None:
    """At a fixed step the release (the first step boundary at or after run.release_time) leaves a step."""
    release = scene.run.release_time
    if release is None or scene.run.adaptive_time_step:
        return

    last_held, _ = planned_release(release, time_step, steps)
    if last_held >= steps:
        raise SceneError(
            f"run.release_time: got {release:.6g} s; accepted: at most t({steps - 1}) = "
            f"{(steps - 1) * time_step:.6g} s at this step of {time_step:.6g} s (the spheres are "
            f"released at the first step boundary at or after it, and the released phase needs a step)"
        )
