"""The scene schema: frozen pydantic models, from Domain to Scene.

Every key is documented in ``docs/scene-schema.md``; the ``description`` of
each field below is the "accepted" half of the one-line error a bad value
produces. SI units throughout. The building blocks are in ``base``, the
motions and materials in ``motions``, the ``particles:`` block in
``particles``; the checks that need the spheres themselves (overlap, walls,
the uniform box) run on their arrays (``checks``, ``derived``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import Field, PrivateAttr, ValidationInfo, field_validator, model_validator

from ..errors import SceneError
from .base import (
    Box,
    MAX_ACCELERATION,
    MAX_ANGULAR_VELOCITY,
    MAX_COORDINATE,
    MAX_SPEED,
    MAX_TABLE_ROWS,
    MAX_TIME,
    MAX_TIMEOUT,
    MIN_TIME,
    Acceleration,
    CellCount,
    Count,
    Flag,
    Number,
    Vector,
    _Model,
    _Refused,
    _check_max_above_min,
    _one_line,
    _POSITION,
    _TEXT,
    _VECTOR,
)
from .backends import BACKENDS
from .messages import _fmt

ProbeOffset = Annotated[Number, Field(ge=-10, le=10)]  # diameters: the probe samples the sphere's neighbourhood
Blocks = Annotated[Count, Field(ge=1, le=1000)]  # decomposition blocks per axis
from .motions import (  # _MOTION_KINDS: for loading's error locations
    _MOTION_KINDS,
    ConstantMotion,
    FixedMotion,
    MaterialSpec,
    Motion,
    SineMotion,
    TableMotion,
)
from .particles import MAX_SPHERES, ParticlesSpec, refuse_one_particle_block
from .flow import Boundaries, Drive, InitialFlow, LESSpec, RestStart, check_flow
from .cells import check_cells_mesh
from .precursor import PrecursorSpec, check_precursor
from ..reference_data import available

if TYPE_CHECKING:
    from .derived import Derived

__all__ = [
    "Scene", "Domain", "Box", "Fluid", "Flow", "MeshSpec", "IBMSpec", "CouplingSpec", "DEMSpec",
    "RunSpec", "SolverSpec", "Reference", "ParticlesSpec", "MaterialSpec", "Motion", "FixedMotion",
    "ConstantMotion", "SineMotion", "TableMotion", "MAX_ACCELERATION", "MAX_ANGULAR_VELOCITY",
    "MAX_COORDINATE", "MAX_SPEED", "MAX_TABLE_ROWS", "MAX_TIME", "MAX_TIMEOUT", "MIN_TIME",
]


class Domain(_Model):
    min: Vector = Field(description=_POSITION)
    max: Vector = Field(description=f"{_POSITION}, each above domain.min")
    periodic: tuple[Flag, Flag, Flag] = Field(
        (False, False, False), description="three booleans [x, y, z]"
    )

    @model_validator(mode="after")
    def _max_above_min(self) -> Domain:
        _check_max_above_min(self.min, self.max, "domain")
        return self

    @property
    def lengths(self) -> np.ndarray:
        return np.subtract(self.max, self.min)


class Fluid(_Model):
    density: Number = Field(ge=1e-3, le=1e5, description="a density > 0, kg/m3, from 0.001 to 1e5")
    kinematic_viscosity: Number = Field(
        ge=1e-8, le=1e2, description="a kinematic viscosity > 0, m2/s, from 1e-8 to 100"
    )


class Flow(_Model):
    inflow_velocity: Number | None = Field(
        None, ge=0, le=MAX_SPEED,
        description="a speed >= 0 along +x, m/s, at most 1000, or null for a closed box",
    )
    drive: Drive | None = Field(
        None,
        description="null, {kind: pressure_gradient, gradient}, {kind: friction_velocity, "
                    "friction_velocity} or {kind: bulk_velocity, velocity, relaxation}",
    )
    initial: InitialFlow = Field(
        default_factory=lambda: RestStart(kind="rest"),
        description="{kind: rest}, {kind: turbulent, bulk_velocity, amplitude, modes, seed} or "
                    "{kind: map, run, time}",
    )




class MeshSpec(_Model):
    cells_per_diameter: Count | None = Field(
        None, ge=6, le=10_000,
        description="an integer >= 6 (the IBM kernel needs at least 6 cells per diameter), at most "
                    "10000, or null (with mesh.cells)",
    )
    cells: tuple[CellCount, CellCount, CellCount] | None = Field(
        None,
        description="null (with mesh.cells_per_diameter) or three integers [nx, ny, nz] from 1 to "
                    "100000: the cells across the domain (uniform, or stretched by mesh.wall_stretching)",
    )
    wall_stretching: Number = Field(
        1.0, ge=1, le=1000,
        description="a ratio from 1 to 1000 (with mesh.cells): largest over smallest cell along the "
                    "wall-normal axis, the smallest at the no-slip walls",
    )
    refinement_margin: Number = Field(
        0.75, ge=0, le=1e3,
        description="a number >= 0 of diameters of uniform cells around the particle path, at most 1000",
    )
    max_expansion: Number = Field(1.2, gt=1, le=1.3, description="a growth ratio 1 < r <= 1.3")
    max_cell_size: Number = Field(
        2.0, gt=0, le=1e3, description="a cell size > 0, in diameters, at most 1000"
    )
    refined_box: Box | None = Field(
        None, description="null or {min: [x, y, z], max: [x, y, z]}, m"
    )
    refinement_levels: Count | Literal["auto"] = Field(
        "auto",
        description="auto, 0 or 1 (with mesh.cells_per_diameter): times OpenFOAM's refineHexMesh "
                    "halves the uniform box's cells after blockMesh, the cells outside graded from 2 h "
                    "(auto: 1 where every particle translates and no axis is periodic, the far field grown by at "
                    "most 1.1 below a Reynolds number of 10; else 0)",
    )

    @field_validator("refinement_levels", mode="before")
    @classmethod
    def _levels(cls, value: Any, info: ValidationInfo) -> Any:
        if value == "auto" or (type(value) is int and 0 <= value <= 1):
            return value
        raise _Refused(cls.model_fields[info.field_name].description)


class IBMSpec(_Model):
    kernel: Literal["roma3", "peskin4"] = Field("roma3", description="roma3 or peskin4")
    forcing_iterations: Count = Field(2, ge=1, le=20, description="an integer 1..20")
    retraction: Number = Field(0.4, ge=0, le=1, description="a number 0..1, in cells")
    internal_fluid: Literal["eulerian", "rigid"] = Field(
        "eulerian", description="eulerian (d/dt of the fluid momentum inside the sphere) or rigid (rho_f V du_p/dt)"
    )
    probe_offset: tuple[ProbeOffset, ProbeOffset, ProbeOffset] = Field(
        (-0.75, 0.0, 0.65),
        description=f"{_VECTOR}, in particle diameters from the centre along the domain's x, y, z, each from -10 to 10",
    )

    @property
    def kernel_half_width(self) -> float:
        """Support half-width of the delta kernel, in cells."""
        return {"roma3": 1.5, "peskin4": 2.0}[self.kernel]


class CouplingSpec(_Model):
    transport: Literal["socket", "file"] = Field("socket", description="socket or file")
    socket: Literal["unix", "tcp"] = Field("unix", description="unix or tcp")
    timeout: Number = Field(
        120.0, ge=1e-3, le=MAX_TIMEOUT, description="a timeout > 0, s, from 0.001 to 86400 (a day)"
    )


_DEM_LATER = ("liggghts",)


class DEMSpec(_Model):
    backend: Literal[tuple(BACKENDS)] = Field(  # type: ignore[valid-type]  # workflow/scene/backends.py
        "prescribed", description=" or ".join(BACKENDS))
    time_step: Number | None = Field(
        None, ge=1e-12, le=MAX_TIME,
        description="null or a DEM time step > 0, s, from 1e-12 to 1e6, dividing the fluid time step",
    )
    substeps: Count | None = Field(
        None, ge=1, le=10**6,
        description="null or an integer >= 1 (DEM steps per fluid time step), at most 1e6",
    )

    @field_validator("backend", mode="before")
    @classmethod
    def _not_yet(cls, backend: Any) -> Any:
        if backend in _DEM_LATER:
            raise _Refused(f"{' or '.join(BACKENDS)} ({backend} is not available yet)")
        return backend

    @property
    def moves_particles(self) -> bool:
        """Whether a DEM code (not the prescribed motion) moves the particles."""
        return BACKENDS[self.backend].moves_particles


class CheckpointSpec(_Model):
    """``run.checkpoint``: when the coupled state is saved (docs/reliability.md, "Checkpoints")."""

    every: Count | None = Field(
        None, ge=1, le=10**9,
        description="null (off) or an integer from 1 to 1e9: a checkpoint every that many fluid steps",
    )
    every_wall: Number | None = Field(
        None, ge=1, le=MAX_TIME,
        description="null (off) or seconds of wall time from 1 to 1e6 between checkpoints",
    )
    keep: Count = Field(
        3, ge=1, le=1000, description="an integer from 1 to 1000: the newest checkpoints kept"
    )


class RunSpec(_Model):
    end_time: Number = Field(ge=MIN_TIME, le=MAX_TIME, description="a time > 0, s, from 1e-9 to 1e6")
    cfl: Number = Field(0.5, ge=1e-3, le=1, description="a Courant number 0 < c <= 1, at least 0.001")
    max_courant: Number | None = Field(
        1.0, gt=0, le=1e3,
        description="null (no check) or a Courant number > 0 (at most 1000) above which the run "
                    "stops as unstable",
    )
    time_step: Number | None = Field(
        None, ge=MIN_TIME, le=MAX_TIME, description="null or a time step > 0, s, from 1e-9 to 1e6"
    )
    write_interval: Number | None = Field(
        None, ge=MIN_TIME, le=MAX_TIME,
        description="null (fields only at the end) or an interval > 0, s, from 1e-9 to 1e6",
    )
    output_every: Count | Literal["auto"] = Field(
        "auto",
        description="an integer >= 1 (at most 1e9), time steps between rows of particles.h5, or auto "
                    "(1, or the smallest interval whose estimate fits 2 GiB)",
    )
    vtp_every: Count | Literal["auto"] = Field(
        "auto",
        description="an integer >= 1 (at most 1e9), time steps between .vtp files, or auto "
                    "(about 100 files over the run, never more often than particles.h5)",
    )
    adaptive_time_step: Flag = Field(
        False,
        description="true (the coupler sets each step from the fluid's largest cell Courant number, "
                    "aiming at run.cfl) or false (a fixed step)",
    )
    max_time_step: Number | None = Field(
        None, ge=MIN_TIME, le=MAX_TIME,
        description="null (4 x the initial step, within the DEM and viscous limits) or a time step "
                    "> 0, s, from 1e-9 to 1e6: the adaptive step's cap",
    )
    average_from: Number | None = Field(
        None, ge=0, le=MAX_TIME,
        description="null (no running averages) or a time >= 0, s, from which OpenFOAM's fieldAverage "
                    "keeps the running mean and variance of U (UMean, UPrime2Mean) and p in every written time",
    )
    release_time: Number | None = Field(
        None, ge=MIN_TIME, le=MAX_TIME,
        description="null (every free sphere free from the start) or a time, s, strictly between 0 and "
                    "run.end_time: every free sphere is held at its initial position, at rest and FIXED, "
                    "until then (the spin-up phase), then released",
    )
    decomposition: Literal["x", "y", "z", "scotch"] | tuple[Blocks, Blocks, Blocks] = Field(
        "x",
        description="how the --np ranks split the mesh: x, y or z (slabs across that axis), scotch, or "
                    "three integers [nx, ny, nz] from 1 to 1000 (blocks; their product is --np)",
    )
    checkpoint: CheckpointSpec = Field(
        default_factory=CheckpointSpec, description="{every, every_wall, keep}"
    )
    precursor: PrecursorSpec | None = Field(
        None,
        description="null (one stage) or {cells_per_diameter | cells, turbulence, les, end_time}: a "
                    "coarser stage run first over the held spheres, whose last fields start this scene "
                    "(docs/scene-schema.md, \"Stages\")",
    )


    @field_validator("output_every", "vtp_every", mode="before")
    @classmethod
    def _interval_or_auto(cls, value: Any, info: ValidationInfo) -> Any:
        if value == "auto" or (type(value) is int and 1 <= value <= 10**9):
            return value
        raise _Refused(cls.model_fields[info.field_name].description)


def _absolute_tolerance(field: str) -> Any:
    return Field(
        1e-8, ge=1e-15, lt=1e-2,
        description=f"a number between 0 and 0.01, at least 1e-15 (absolute tolerance of every {field} solve)",
    )


def _relative_tolerance(default: float, what: str) -> Any:
    return Field(default, ge=0, lt=1, description=f"a number in [0, 1) (relTol of {what})")


class PressureSolverSpec(_Model):
    """The pressure equation's linear solver (fvSolution ``p`` and ``pFinal``)."""

    solver: Literal["GAMG", "PCG"] = Field("GAMG", description="GAMG or PCG")
    smoother: Literal["GaussSeidel", "symGaussSeidel", "DICGaussSeidel", "DIC"] = Field(
        "GaussSeidel", description="GaussSeidel, symGaussSeidel, DICGaussSeidel or DIC (GAMG's smoother)"
    )
    preconditioner: Literal["DIC", "GAMG"] = Field("DIC", description="DIC or GAMG (PCG's preconditioner)")
    n_cells_coarsest: Count = Field(
        10, ge=2, le=10**6, description="an integer from 2 to 1e6 (GAMG nCellsInCoarsestLevel)"
    )
    tolerance: Number = _absolute_tolerance("pressure")
    relative_tolerance: Number = _relative_tolerance(0.1, "the pressure solves before the final corrector")
    final_relative_tolerance: Number = _relative_tolerance(
        0.05, "the final pressure corrector of a step; 0: to the tolerance"
    )


class VelocitySolverSpec(_Model):
    """The momentum predictor's linear solver (fvSolution ``U`` and ``UFinal``)."""

    solver: Literal["smoothSolver", "PBiCGStab"] = Field("PBiCGStab", description="smoothSolver or PBiCGStab")
    smoother: Literal["symGaussSeidel", "GaussSeidel", "DILUGaussSeidel"] = Field(
        "symGaussSeidel", description="symGaussSeidel, GaussSeidel or DILUGaussSeidel (smoothSolver's smoother)"
    )
    tolerance: Number = _absolute_tolerance("velocity")
    relative_tolerance: Number = _relative_tolerance(0.1, "the velocity solves of outer correctors before the final one")
    final_relative_tolerance: Number = _relative_tolerance(0.0, "the velocity solve of the final outer corrector")
    max_iterations: Count = Field(
        50, ge=1, le=10**4,
        description="an integer from 1 to 10000 (sweeps or iterations per velocity solve: the cap)",
    )


class SolverSpec(_Model):
    n_outer_correctors: Count | Literal["auto"] = Field(
        "auto",
        description="an integer >= 1 (at most 100), or auto (1 when every particle is fixed or spins in "
                    "place at a constant rate, else 2)",
    )
    n_correctors: Count | Literal["auto"] = Field(
        "auto",
        description="an integer >= 1 (at most 100), or auto (2, and one more per factor 4 of the viscous "
                    "number nu dt / h^2 above 1; 1 with two or more outer correctors at a viscous number "
                    "of at most 0.15)",
    )
    momentum_predictor: Flag = Field(True, description="true or false")
    consistent: Flag = Field(False, description="true or false (PIMPLE's consistent formulation, SIMPLEC's rAtU)")
    time_scheme: Literal["auto", "Euler", "backward"] = Field(
        "auto",
        description="auto (backward without spheres, Euler with them), Euler or backward (the ddt "
                    "scheme; the IBM forcing is written in Euler's form, so spheres need Euler)",
    )
    turbulence: Literal["laminar", "les"] = Field(
        "laminar", description="laminar (DNS where the grid resolves the flow) or les (solver.les)"
    )
    les: LESSpec = Field(default_factory=LESSpec, description="{model, delta}")
    pressure: PressureSolverSpec = Field(
        default_factory=PressureSolverSpec,
        description="{solver, smoother, preconditioner, n_cells_coarsest, tolerance, relative_tolerance, final_relative_tolerance}",
    )
    velocity: VelocitySolverSpec = Field(
        default_factory=VelocitySolverSpec,
        description="{solver, smoother, tolerance, relative_tolerance, final_relative_tolerance, max_iterations}",
    )

    @field_validator("n_outer_correctors", "n_correctors", mode="before")
    @classmethod
    def _count_or_auto(cls, value: Any, info: ValidationInfo) -> Any:
        if value == "auto" or (type(value) is int and 1 <= value <= 100):
            return value
        raise _Refused(cls.model_fields[info.field_name].description)


PARTICLE_QUANTITIES = ("drag_coefficient", "peak_settling_speed", "torque")
"""Reference quantities measured from ``particles.h5`` alone (``workflow.metrics``)."""

STATISTICS_QUANTITIES = (
    "u_tau", "bulk_velocity_plus", "phi", "q_s", "entrainment_probability",
    "bed.y_b", "bed.k_s", "bed.k_s_plus", "lift_exceeds_weight_probability",
)
"""Reference quantities that are scalars of ``stats/stats.json``, by their dotted key: the one list
(``workflow.statistics.run_statistics`` computes each, with the same code as ``entrain stats``)."""

REFERENCE_QUANTITIES = (*PARTICLE_QUANTITIES, *STATISTICS_QUANTITIES)


class Reference(_Model):
    name: str = Field(description=f"a name: {_TEXT}")
    quantity: Literal[REFERENCE_QUANTITIES] = Field(  # type: ignore[valid-type]
        description=f"{', '.join(PARTICLE_QUANTITIES)}, or a scalar of entrain stats: "
                    f"{', '.join(STATISTICS_QUANTITIES)}"
    )
    value: Number = Field(description="a number other than 0 (errors are relative to it), 1e-30 <= |value| <= 1e30")
    source: str = Field(description=f"a citation: {_TEXT}")
    curve: str | None = Field(
        None,
        description="null or a file in workflow/reference_data: columns t [s], u_z [m/s]",
    )
    curve_min_gap: Number | None = Field(
        None, ge=0, le=1e3,
        description="null (the whole curve) or a gap >= 0, in diameters, at most 1000: compare "
                    "u_z(t) only before the sphere first comes that close to the floor",
    )
    metric: Literal["relative_error", "curve_l2_error"] = Field(
        "relative_error",
        description="relative_error (of the quantity) or curve_l2_error (of u_z(t), needs a curve)",
    )
    spheres: Count | list[Count] | Literal["all"] | None = Field(
        None,
        description="null (all for drag_coefficient, else the first sphere), a sphere id >= 0, a list "
                    "of distinct ids (at most 200000), or all: the spheres the quantity is about "
                    "(a set: their mean)",
    )

    @field_validator("spheres", mode="before")
    @classmethod
    def _sphere_ids(cls, value: Any) -> Any:
        def is_id(v: Any) -> bool:
            return type(v) is int and 0 <= v < MAX_SPHERES

        if value is None or value == "all" or is_id(value):
            return value
        if (isinstance(value, list) and 0 < len(value) <= MAX_SPHERES and all(map(is_id, value))
                and len(set(value)) == len(value)):
            return value
        raise _Refused(cls.model_fields["spheres"].description)

    @model_validator(mode="after")
    def _statistics_quantity_alone(self) -> Reference:
        if self.quantity in STATISTICS_QUANTITIES:
            for key in ("curve", "spheres"):
                if getattr(self, key) is not None:
                    raise SceneError(
                        f"reference.{key}: got {_fmt(getattr(self, key))}; accepted: null with "
                        f"reference.quantity {self.quantity} (a scalar of entrain stats, about the whole run)"
                    )
        return self

    @model_validator(mode="after")
    def _metric_has_data(self) -> Reference:
        if self.metric == "curve_l2_error" and self.curve is None:
            raise SceneError(
                "reference.metric: got 'curve_l2_error'; accepted: relative_error, or "
                "curve_l2_error together with reference.curve"
            )
        return self

    @field_validator("name", "source")
    @classmethod
    def _single_line(cls, text: str) -> str:
        return _one_line(text)

    @field_validator("value")
    @classmethod
    def _nonzero(cls, value: float) -> float:
        if not 1e-30 <= abs(value) <= 1e30:
            raise _Refused(cls.model_fields["value"].description)
        return value

    @field_validator("curve")
    @classmethod
    def _known_curve(cls, curve: str | None) -> str | None:
        if curve is not None:
            if curve not in available():
                raise _Refused("one of " + ", ".join(sorted(available())))
        return curve


class Scene(_Model):
    name: str = Field(
        pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$", max_length=100,
        description="a name of letters, digits, '.', '_', '-' (it names the run directory), at most 100 characters",
    )
    description: str = Field("", description=_TEXT)
    domain: Domain = Field(description="{min: [x, y, z], max: [x, y, z], periodic: [x, y, z]}")
    gravity: tuple[Acceleration, Acceleration, Acceleration] = Field(
        description=f"{_VECTOR}, m/s2, each from -1e4 to 1e4"
    )
    fluid: Fluid = Field(description="{density, kinematic_viscosity}")
    boundaries: Boundaries = Field(
        default_factory=Boundaries, description="{xmin, xmax, ymin, ymax, zmin, zmax}"
    )
    flow: Flow = Field(default_factory=Flow, description="{inflow_velocity, drive, initial}")
    particles: ParticlesSpec = Field(
        default_factory=ParticlesSpec, description="{defaults, materials, spheres}"
    )
    mesh: MeshSpec = Field(description="{cells_per_diameter, ...}")
    ibm: IBMSpec = Field(default_factory=IBMSpec, description="{kernel, forcing_iterations, retraction, internal_fluid, probe_offset}")
    coupling: CouplingSpec = Field(default_factory=CouplingSpec, description="{transport, socket, timeout}")
    dem: DEMSpec = Field(default_factory=DEMSpec, description="{backend, time_step, substeps}")
    run: RunSpec = Field(description="{end_time, cfl, time_step, write_interval, output_every, vtp_every, release_time, precursor}")
    solver: SolverSpec = Field(default_factory=SolverSpec, description="{n_outer_correctors, ...}")
    reference: Reference | None = Field(None, description="null or {name, quantity, value, source}")

    # The derived numbers, spheres included (workflow/scene/derived.py), set
    # once by workflow/scene/loading.py; typed Any only because pydantic
    # would otherwise resolve Derived at class creation (see ``derived``).
    _derived: Any = PrivateAttr(None)

    @model_validator(mode="before")
    @classmethod
    def _one_form(cls, data: Any) -> Any:
        refuse_one_particle_block(data)
        return data

    @field_validator("description")
    @classmethod
    def _single_line(cls, text: str) -> str:
        return _one_line(text)

    @model_validator(mode="after")
    def _consistent(self) -> Scene:
        # What needs the spheres themselves (walls, overlaps, speeds, the
        # refined box, the periodic lattice) is checked on their arrays when
        # the scene is loaded (workflow/scene/checks.py, derived.py).
        self._check_inflow()
        check_flow(self)
        self._check_time_scheme()
        self._check_dem()
        self._check_mesh()
        self._check_adaptive()
        self._check_release()
        check_precursor(self)
        return self

    @property
    def derived(self) -> Derived:
        """The derived numbers, spheres included, computed when the scene was loaded."""
        if self._derived is None:
            raise RuntimeError(
                "scene: its derived numbers are computed by workflow.scene.load_scene / "
                "validate_scene (or workflow.scene.derived.derive)"
            )
        return self._derived

    def __eq__(self, other: Any) -> bool:
        """Scenes are equal when their keys are (whether their numbers were derived aside)."""
        if not isinstance(other, Scene):
            return NotImplemented
        return self.__dict__ == other.__dict__

    __hash__ = None  # a materials table is a dict

    def model_copy(self, *, update: dict[str, Any] | None = None, deep: bool = False) -> Scene:
        """A copy; its derived numbers are computed again (by ``derive``) when asked for."""
        copied = super().model_copy(update=update, deep=deep)
        copied._derived = None
        return copied

    def _check_inflow(self) -> None:
        if self.flow.inflow_velocity is not None and self.domain.periodic[0]:
            raise SceneError(
                f"flow.inflow_velocity: got {_fmt(self.flow.inflow_velocity)}; accepted: null "
                f"when domain.periodic[0] is true (a periodic x axis has no inlet)"
            )

    def _check_time_scheme(self) -> None:
        if self.solver.time_scheme == "backward" and self.particles.spheres:
            raise SceneError(
                "solver.time_scheme: got backward; accepted: auto or Euler in a scene with spheres (the "
                "IBM direct forcing (U_target - U*) / dt and its force sum are written in Euler's form)"
            )

    def _check_mesh(self) -> None:
        mesh = self.mesh
        if (mesh.cells is None) == (mesh.cells_per_diameter is None):
            raise SceneError(
                f"mesh.cells: got {_fmt(mesh.cells)}; accepted: exactly one of mesh.cells and "
                f"mesh.cells_per_diameter (got cells_per_diameter {_fmt(mesh.cells_per_diameter)})"
            )
        if mesh.cells is not None:
            check_cells_mesh(self)
            return
        if mesh.wall_stretching != 1:
            raise SceneError(
                f"mesh.wall_stretching: got {_fmt(mesh.wall_stretching)}; accepted: 1 with "
                "mesh.cells_per_diameter (the mesh is graded around the spheres; give mesh.cells to stretch)"
            )
        smallest = 1.0 / self.mesh.cells_per_diameter
        if self.mesh.max_cell_size < smallest:
            raise SceneError(
                f"mesh.max_cell_size: got {_fmt(self.mesh.max_cell_size)}; accepted: >= "
                f"1/mesh.cells_per_diameter = {smallest:.6g} diameters (one uniform cell)"
            )

    def _check_dem(self) -> None:
        dem = self.dem
        if not dem.moves_particles:
            for key in ("time_step", "substeps"):
                value = getattr(dem, key)
                if value is not None:
                    raise SceneError(
                        f"dem.{key}: got {_fmt(value)}; accepted: null with dem.backend "
                        f"{dem.backend} (no DEM steps are taken)"
                    )
            return
        if dem.time_step is not None and dem.substeps is not None:
            raise SceneError(
                f"dem.substeps: got {dem.substeps}; accepted: null when dem.time_step is given "
                f"(one of the two sets the DEM step)"
            )

    def _check_adaptive(self) -> None:
        run = self.run
        if run.average_from is not None and run.average_from >= run.end_time:
            raise SceneError(
                f"run.average_from: got {run.average_from:.6g} s; accepted: null or a time before "
                f"run.end_time ({run.end_time:.6g} s)"
            )
        if not run.adaptive_time_step:
            if run.max_time_step is not None:
                raise SceneError(
                    f"run.max_time_step: got {run.max_time_step:.6g} s; accepted: null unless "
                    "run.adaptive_time_step is true"
                )
            return
        if run.max_courant is not None and run.cfl >= run.max_courant:
            raise SceneError(
                f"run.cfl: got {run.cfl:.6g}; accepted: below run.max_courant ({run.max_courant:.6g}) "
                "with run.adaptive_time_step (the target Courant number must leave room under the stop)"
            )
        if self.dem.time_step is not None:
            raise SceneError(
                f"dem.time_step: got {self.dem.time_step:.6g} s; accepted: null with "
                "run.adaptive_time_step (the DEM step follows the fluid step: set dem.substeps)"
            )

    def _check_release(self) -> None:
        # The spheres' side (is there a free sphere to release?) is checked on
        # their arrays: workflow/scene/checks.py check_release
        run = self.run
        if run.release_time is not None and not run.release_time < run.end_time:
            raise SceneError(
                f"run.release_time: got {_fmt(run.release_time)}; accepted: null or a time > 0, s, "
                f"below run.end_time ({_fmt(run.end_time)}), so that both phases (spin-up, released) "
                "have steps"
            )

    def to_yaml(self) -> str:
        """The resolved scene, every default filled in, as YAML that loads back to it.

        A sphere file's path is written absolute (it was resolved against the
        scene file's folder), so the copy in a run directory loads the same spheres.
        """
        header = f"# entrain scene {self.name!r}, resolved: every default filled in\n"
        data = self.model_dump(mode="json")
        # A sphere source's null keys mean "from the defaults": left out, so that
        # thousands of inline spheres stay one short line each.
        data["particles"]["spheres"] = [
            {key: value for key, value in source.items() if value is not None}
            for source in data["particles"]["spheres"]
        ]
        body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
        return header + body
