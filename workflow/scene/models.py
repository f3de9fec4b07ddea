"""The scene schema: frozen pydantic models, from Domain to Scene.

Every key is documented in ``docs/scene-schema.md``; the ``description`` of
each field below is the "accepted" half of the one-line error a bad value
produces. SI units throughout.
"""

from __future__ import annotations

import math
import unicodedata
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Annotated, Any, Literal, Union

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

from ..errors import SceneError
from .messages import _fmt

_AXES = "xyz"

# Strict numbers: YAML ``true`` or ``"0.1"`` is not a number; ints are fine.
# Every number is finite, and every field below bounds it to a range a
# sediment-transport user would accept (stated in its description, the
# "accepted" text), so that no derived quantity can overflow, underflow to
# zero or divide by zero (workflow/derived.py guards what follows from them).
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Count = Annotated[int, Field(strict=True)]
Flag = Annotated[bool, Field(strict=True)]

MAX_COORDINATE = 1e3  # m: domains up to 2 km across
MAX_SPEED = 1e3  # m/s: any velocity component, and a particle's peak surface speed
MAX_ANGULAR_VELOCITY = 1e4  # rad/s
MAX_ACCELERATION = 1e4  # m/s2: about 1000 g (geotechnical centrifuges reach ~200 g)
MAX_TIME = 1e6  # s: end times, time steps, table times (11.6 days)
MIN_TIME = 1e-9  # s: the shortest time step or end time
MAX_TIMEOUT = 86400.0  # s: a day; below threading.TIMEOUT_MAX and a C++ int of ms
MAX_TABLE_ROWS = 10_000

Coordinate = Annotated[Number, Field(ge=-MAX_COORDINATE, le=MAX_COORDINATE)]
Velocity = Annotated[Number, Field(ge=-MAX_SPEED, le=MAX_SPEED)]
Rate = Annotated[Number, Field(ge=-MAX_ANGULAR_VELOCITY, le=MAX_ANGULAR_VELOCITY)]
Acceleration = Annotated[Number, Field(ge=-MAX_ACCELERATION, le=MAX_ACCELERATION)]
TableTime = Annotated[Number, Field(ge=-MAX_TIME, le=MAX_TIME)]
Vector = tuple[Coordinate, Coordinate, Coordinate]
Blocks = Annotated[Count, Field(ge=1, le=1000)]

_VECTOR = "three numbers [x, y, z]"
_POSITION = f"{_VECTOR}, m, each from -1000 to 1000"
_VELOCITY = f"{_VECTOR}, m/s, each from -1000 to 1000"
_ZERO = (0.0, 0.0, 0.0)
_LINE_BREAKS = frozenset("\n\r\v\f\x1c\x1d\x1e\x85\u2028\u2029")
_TEXT = "one line of text, at most 300 characters"
_TABLE = (
    "rows [t, vx, vy, vz] (t in s from -1e6 to 1e6, v in m/s from -1000 to 1000), "
    "2 to 10000 of them, t increasing"
)
_TABLE_ROWS = "rows [t, vx, vy, vz] (s, m/s), at least two and at most 10000, t strictly increasing"


class _Refused(ValueError):
    """Raised by a field validator; its message is the 'accepted' text."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _one_line(text: str) -> str:
    """``text`` unless it breaks a line or runs past 300 characters (raises _Refused)."""
    if len(text) > 300 or any(c in _LINE_BREAKS or unicodedata.category(c) == "Cc" for c in text):
        raise _Refused(_TEXT)
    return text


# --------------------------------------------------------------------------- models


def _check_max_above_min(low: Sequence[float], high: Sequence[float], key: str) -> None:
    """``KEY.max`` above ``KEY.min`` on every axis, or one SceneError line."""
    for axis in range(3):
        if high[axis] <= low[axis]:
            raise SceneError(
                f"{key}.max: got {_fmt(high)}; accepted: above {key}.min "
                f"{_fmt(low)} on every axis (not on {_AXES[axis]})"
            )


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


class Box(_Model):
    min: Vector = Field(description=_POSITION)
    max: Vector = Field(description=f"{_POSITION}, each above min")

    @model_validator(mode="after")
    def _max_above_min(self) -> Box:
        _check_max_above_min(self.min, self.max, "mesh.refined_box")
        return self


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


class _Motion(_Model):
    """What every prescribed motion answers; positions are relative to ``origin``."""

    def velocity_at(self, t: float) -> np.ndarray:
        return np.zeros(3)

    def angular_velocity_at(self, t: float) -> np.ndarray:
        return np.zeros(3)

    def position_at(self, origin: Sequence[float], t: float) -> np.ndarray:
        return np.asarray(origin, dtype=float).copy()

    def _extreme_times(self, end_time: float) -> list[float]:
        """Times in [0, end_time] among which every coordinate has its extremes."""
        return [0.0, end_time]

    def path_bounds(self, origin: Sequence[float], end_time: float) -> tuple[np.ndarray, np.ndarray]:
        """Smallest and largest centre coordinates over ``[0, end_time]``."""
        points = np.array([self.position_at(origin, t) for t in self._extreme_times(end_time)])
        return points.min(axis=0), points.max(axis=0)

    def peak_speed(self, end_time: float, radius: float) -> float:
        """Largest surface speed ``|v| + |omega| R`` over ``[0, end_time]``, m/s."""
        times = self._extreme_times(end_time)
        return max(
            float(np.linalg.norm(self.velocity_at(t)) + np.linalg.norm(self.angular_velocity_at(t)) * radius)
            for t in times
        )


class FixedMotion(_Motion):
    """The particle never moves."""

    kind: Literal["fixed"] = Field("fixed", description="fixed, constant, sine or table")


class ConstantMotion(_Motion):
    """Constant translation and rotation: x(t) = position + velocity t."""

    kind: Literal["constant"] = Field(description="fixed, constant, sine or table")
    velocity: tuple[Velocity, Velocity, Velocity] = Field(_ZERO, description=_VELOCITY)
    angular_velocity: tuple[Rate, Rate, Rate] = Field(
        _ZERO, description=f"{_VECTOR}, rad/s, each from -1e4 to 1e4"
    )

    def velocity_at(self, t: float) -> np.ndarray:
        return np.array(self.velocity)

    def angular_velocity_at(self, t: float) -> np.ndarray:
        return np.array(self.angular_velocity)

    def position_at(self, origin: Sequence[float], t: float) -> np.ndarray:
        return np.asarray(origin, dtype=float) + np.array(self.velocity) * t


class SineMotion(_Motion):
    """Oscillation: x(t) = position + amplitude sin(2 pi f t)."""

    kind: Literal["sine"] = Field(description="fixed, constant, sine or table")
    amplitude: Vector = Field(description=_POSITION)
    frequency: Number = Field(ge=1e-6, le=1e6, description="a frequency > 0, Hz, from 1e-6 to 1e6")

    def velocity_at(self, t: float) -> np.ndarray:
        omega = 2 * math.pi * self.frequency
        return np.array(self.amplitude) * omega * math.cos(omega * t)

    def position_at(self, origin: Sequence[float], t: float) -> np.ndarray:
        omega = 2 * math.pi * self.frequency
        return np.asarray(origin, dtype=float) + np.array(self.amplitude) * math.sin(omega * t)

    def path_bounds(self, origin: Sequence[float], end_time: float) -> tuple[np.ndarray, np.ndarray]:
        # In closed form, whatever the number of periods: sin over [0, phase]
        # reaches 1 once phase passes pi/2 and -1 once it passes 3 pi/2; before
        # that its extremes are its ends, 0 and sin(phase).
        phase = 2 * math.pi * self.frequency * end_time
        high = 1.0 if phase >= 0.5 * math.pi else math.sin(phase)
        low = -1.0 if phase >= 1.5 * math.pi else min(0.0, math.sin(phase))
        amplitude = np.array(self.amplitude)
        reach = np.array([amplitude * low, amplitude * high])
        centre = np.asarray(origin, dtype=float)
        return centre + reach.min(axis=0), centre + reach.max(axis=0)

    def peak_speed(self, end_time: float, radius: float) -> float:
        # |cos| is largest, 1, at t = 0; the motion does not rotate.
        return float(np.linalg.norm(self.velocity_at(0.0)))


class TableMotion(_Motion):
    """Piecewise-linear velocity through rows [t, vx, vy, vz], held outside the table."""

    kind: Literal["table"] = Field(description="fixed, constant, sine or table")
    table: tuple[tuple[TableTime, Velocity, Velocity, Velocity], ...] = Field(
        description=_TABLE
    )

    @field_validator("table", mode="before")
    @classmethod
    def _not_too_long(cls, table: Any) -> Any:
        if isinstance(table, Sequence) and not isinstance(table, str) and len(table) > MAX_TABLE_ROWS:
            raise _Refused(_TABLE_ROWS)
        return table

    @field_validator("table")
    @classmethod
    def _times_increase(cls, table: tuple[tuple[float, ...], ...]) -> tuple[tuple[float, ...], ...]:
        times = np.array([row[0] for row in table])
        if len(table) < 2 or not np.all(np.diff(times) > 0):
            raise _Refused(_TABLE_ROWS)
        return table

    def _columns(self) -> tuple[np.ndarray, np.ndarray]:
        rows = np.array(self.table)
        return rows[:, 0], rows[:, 1:]

    def _velocities(self, times_at: np.ndarray) -> np.ndarray:
        times, velocities = self._columns()
        return np.column_stack([np.interp(times_at, times, velocities[:, axis]) for axis in range(3)])

    def velocity_at(self, t: float) -> np.ndarray:
        return self._velocities(np.array([t]))[0]

    def position_at(self, origin: Sequence[float], t: float) -> np.ndarray:
        # The velocity is linear between the knots, so the trapezoid rule on
        # [0, knots inside, t] integrates it exactly.
        times, _ = self._columns()
        knots = np.unique(np.concatenate(([0.0, t], times[(times > 0.0) & (times < t)])))
        velocity = self._velocities(knots)
        steps = np.diff(knots)[:, None]
        travelled = (0.5 * (velocity[1:] + velocity[:-1]) * steps).sum(axis=0)
        return np.asarray(origin, dtype=float) + travelled

    def _path(self, end_time: float) -> tuple[np.ndarray, np.ndarray]:
        """Times in [0, end_time] among which every coordinate and speed has its
        extremes (the ends, the knots, the zero crossings of each velocity
        component), and the velocities there; O(rows log rows), vectorised."""
        times, velocities = self._columns()
        v0, v1 = velocities[:-1], velocities[1:]
        crossing = (v0 * v1) < 0
        with np.errstate(divide="ignore", invalid="ignore"):
            fractions = np.where(crossing, v0 / np.where(crossing, v0 - v1, 1.0), 0.0)
        crossings = (times[:-1, None] + fractions * np.diff(times)[:, None])[crossing]
        candidates = np.unique(np.concatenate(([0.0, end_time], times, crossings)))
        candidates = candidates[(candidates >= 0.0) & (candidates <= end_time)]
        return candidates, self._velocities(candidates)

    def path_bounds(self, origin: Sequence[float], end_time: float) -> tuple[np.ndarray, np.ndarray]:
        # Between consecutive candidates the velocity is linear (every knot is
        # one), so the cumulative trapezoid rule gives the positions exactly.
        candidates, velocity = self._path(end_time)
        steps = np.diff(candidates)[:, None]
        travelled = np.cumsum(0.5 * (velocity[1:] + velocity[:-1]) * steps, axis=0)
        points = np.asarray(origin, dtype=float) + np.vstack((np.zeros(3), travelled))
        return points.min(axis=0), points.max(axis=0)

    def peak_speed(self, end_time: float, radius: float) -> float:
        # |v| is convex along each linear piece: its maximum is at a candidate.
        _, velocity = self._path(end_time)
        return float(np.linalg.norm(velocity, axis=1).max())


Motion = Annotated[
    Union[FixedMotion, ConstantMotion, SineMotion, TableMotion], Field(discriminator="kind")
]
_MOTION_KINDS = {"fixed": FixedMotion, "constant": ConstantMotion, "sine": SineMotion, "table": TableMotion}


class MaterialSpec(_Model):
    """Contact properties: a linear spring-dashpot, or Hertz-Mindlin.

    ``linear`` (YADE ViscElMat) is set by its contact time and restitution; for
    a contact of effective mass m* (REFERENCE.md section 8)
    k_n = m* (pi^2 + ln^2 e) / t_c^2, c_n = -2 m* ln(e) / t_c. The default
    contact time, 1 ms, is short against the settling and collision times of
    millimetre-to-centimetre grains in water and keeps the DEM step (t_c / 20)
    at 50 us. ``hertz`` (YADE FrictMat + MindlinPhys) is set by the Young
    modulus and Poisson ratio of the grains (the walls are of the same
    material) and the restitution; its DEM step is bounded by the Rayleigh
    time and the Hertz contact time (workflow/derived.py).
    """

    model: Literal["linear", "hertz"] = Field("linear", description="linear or hertz")
    contact_time: Number = Field(
        1e-3, ge=1e-8, le=1e2,
        description="a contact time > 0, s, from 1e-8 to 100 (model linear; hertz ignores it)",
    )
    restitution: Number = Field(
        0.9, gt=0, le=1, description="a restitution coefficient 0 < e <= 1"
    )
    friction: Number = Field(0.4, ge=0, le=10, description="a Coulomb friction coefficient >= 0, at most 10")
    young_modulus: Number | None = Field(
        None, ge=1e3, le=1e13,
        description="null, or with model hertz a Young modulus > 0, Pa, from 1e3 to 1e13",
    )
    poisson_ratio: Number | None = Field(
        None, ge=0, lt=0.5, description="null, or with model hertz a Poisson ratio 0 <= nu < 0.5"
    )

    @model_validator(mode="after")
    def _model_parameters(self) -> MaterialSpec:
        elastic = {"young_modulus": self.young_modulus, "poisson_ratio": self.poisson_ratio}
        for key, value in elastic.items():
            if self.model == "hertz" and value is None:
                raise SceneError(
                    f"particle.material.{key}: got null; accepted: "
                    f"{type(self).model_fields[key].description.split('with model hertz ')[1]} "
                    f"(model hertz needs it)"
                )
            if self.model == "linear" and value is not None:
                raise SceneError(
                    f"particle.material.{key}: got {_fmt(value)}; accepted: null with model linear "
                    f"(set particle.material.model: hertz to use it)"
                )
        return self


class ParticleSpec(_Model):
    diameter: Number = Field(ge=1e-6, le=1e3, description="a diameter > 0, m, from 1e-6 to 1000")
    density: Number = Field(ge=1e-3, le=1e5, description="a density > 0, kg/m3, from 0.001 to 1e5")
    position: Vector = Field(description=f"{_POSITION}: the centre at t = 0")
    motion: Motion = Field(default_factory=FixedMotion, description="kind fixed, constant, sine or table")
    initial_velocity: tuple[Velocity, Velocity, Velocity] = Field(
        _ZERO, description=f"{_VELOCITY}: the velocity at t = 0 (a DEM backend only)"
    )
    material: MaterialSpec = Field(
        default_factory=MaterialSpec,
        description="{model, contact_time, restitution, friction, young_modulus, poisson_ratio}",
    )

    @field_validator("motion", mode="before")
    @classmethod
    def _fixed_by_default(cls, motion: Any) -> Any:
        if isinstance(motion, Mapping) and "kind" not in motion:
            return {"kind": "fixed", **motion}
        return motion

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter


class MeshSpec(_Model):
    cells_per_diameter: Count = Field(
        ge=6, le=10_000,
        description="an integer >= 6 (the IBM kernel needs at least 6 cells per diameter), at most 10000",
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


class IBMSpec(_Model):
    kernel: Literal["roma3", "peskin4"] = Field("roma3", description="roma3 or peskin4")
    forcing_iterations: Count = Field(2, ge=1, le=20, description="an integer 1..20")
    retraction: Number = Field(0.4, ge=0, le=1, description="a number 0..1, in cells")
    internal_fluid: Literal["eulerian", "rigid"] = Field(
        "eulerian", description="eulerian (d/dt of the fluid momentum inside the sphere) or rigid (rho_f V du_p/dt)"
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
    backend: Literal["prescribed", "yade"] = Field("prescribed", description="prescribed or yade")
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
            raise _Refused(f"prescribed or yade ({backend} is not available yet)")
        return backend

    @property
    def moves_particles(self) -> bool:
        """Whether a DEM code (not the prescribed motion) moves the particles."""
        return self.backend != "prescribed"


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
    output_every: Count = Field(1, ge=1, le=10**9, description="an integer >= 1, time steps, at most 1e9")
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
    decomposition: Literal["x", "y", "z", "scotch"] | tuple[Blocks, Blocks, Blocks] = Field(
        "x",
        description="how the --np ranks split the mesh: x, y or z (slabs across that axis), scotch, or "
                    "three integers [nx, ny, nz] from 1 to 1000 (blocks; their product is --np)",
    )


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
        0.01, "the final pressure corrector of a step; 0: to the tolerance"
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
        "auto", description="an integer >= 1 (at most 100), or auto (2, and one more per factor 4 of the viscous number nu dt / h^2 above 1)"
    )
    momentum_predictor: Flag = Field(True, description="true or false")
    turbulence: Literal["laminar"] = Field("laminar", description="laminar")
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


class Reference(_Model):
    name: str = Field(description=f"a name: {_TEXT}")
    quantity: Literal["drag_coefficient", "peak_settling_speed", "torque"] = Field(
        description="drag_coefficient, peak_settling_speed or torque"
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
            from ..reference_data import available

            if curve not in available():
                raise _Refused("one of " + ", ".join(sorted(available())))
        return curve


@dataclass(frozen=True, eq=False)
class Particle:
    """One particle as the coupler and the prescribed adapter see it."""

    id: int
    diameter: float
    radius: float
    density: float
    position: np.ndarray
    fixed: bool
    motion: FixedMotion | ConstantMotion | SineMotion | TableMotion | None  # None: the DEM moves it
    initial_velocity: np.ndarray
    material: MaterialSpec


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
    flow: Flow = Field(default_factory=Flow, description="{inflow_velocity}")
    particle: ParticleSpec = Field(
        description="{diameter, density, position, motion, initial_velocity, material}"
    )
    mesh: MeshSpec = Field(description="{cells_per_diameter, ...}")
    ibm: IBMSpec = Field(default_factory=IBMSpec, description="{kernel, forcing_iterations, retraction, internal_fluid}")
    coupling: CouplingSpec = Field(default_factory=CouplingSpec, description="{transport, socket, timeout}")
    dem: DEMSpec = Field(default_factory=DEMSpec, description="{backend, time_step, substeps}")
    run: RunSpec = Field(description="{end_time, cfl, time_step, write_interval, output_every}")
    solver: SolverSpec = Field(default_factory=SolverSpec, description="{n_outer_correctors, ...}")
    reference: Reference | None = Field(None, description="null or {name, quantity, value, source}")

    @field_validator("description")
    @classmethod
    def _single_line(cls, text: str) -> str:
        return _one_line(text)

    @model_validator(mode="after")
    def _consistent(self) -> Scene:
        self._check_inflow()
        self._check_dem()
        self._check_speed()
        self._check_particle_inside()
        self._check_mesh()
        self._check_time_step()
        self._check_adaptive()
        # The refined box and the periodic lattice are checked where they are
        # computed, so that a Scene is always derivable.
        from ..derived import derive

        derive(self)
        return self

    def _check_inflow(self) -> None:
        if self.flow.inflow_velocity is not None and self.domain.periodic[0]:
            raise SceneError(
                f"flow.inflow_velocity: got {_fmt(self.flow.inflow_velocity)}; accepted: null "
                f"when domain.periodic[0] is true (a periodic x axis has no inlet)"
            )

    def _check_particle_inside(self) -> None:
        radius = self.particle.radius
        position = self.particle.position
        lo, hi = self.particle.motion.path_bounds(position, self.run.end_time)
        for axis in range(3):
            if self.domain.periodic[axis]:
                if not self.domain.min[axis] <= position[axis] <= self.domain.max[axis]:
                    raise SceneError(
                        f"particle.position: got {_fmt(position)}; accepted: a centre inside "
                        f"the domain ({_AXES[axis]} from {self.domain.min[axis]:.6g} to "
                        f"{self.domain.max[axis]:.6g} m)"
                    )
                continue
            low, high = self.domain.min[axis] + radius, self.domain.max[axis] - radius
            if not low <= position[axis] <= high:
                raise SceneError(
                    f"particle.position: got {_fmt(position)}; accepted: a centre at least the "
                    f"radius {radius:.6g} m from every wall ({_AXES[axis]} from {low:.6g} to {high:.6g} m)"
                )
            if lo[axis] < low or hi[axis] > high:
                reach = lo[axis] if lo[axis] < low else hi[axis]
                raise SceneError(
                    f"particle.motion: got a path reaching {_AXES[axis]} = {reach:.6g} m before "
                    f"run.end_time; accepted: a path whose centre stays in {_AXES[axis]} from "
                    f"{low:.6g} to {high:.6g} m (one radius from the walls)"
                )

    def _check_speed(self) -> None:
        if self.dem.moves_particles:
            return  # the initial velocity is bounded component by component
        speed = self.known_peak_speed()
        if speed > MAX_SPEED:
            raise SceneError(
                f"particle.motion: got a peak surface speed |v| + |omega| R of {speed:.6g} m/s "
                f"before run.end_time; accepted: a motion whose surface speed stays at most "
                f"{MAX_SPEED:g} m/s"
            )

    def _check_mesh(self) -> None:
        smallest = 1.0 / self.mesh.cells_per_diameter
        if self.mesh.max_cell_size < smallest:
            raise SceneError(
                f"mesh.max_cell_size: got {_fmt(self.mesh.max_cell_size)}; accepted: >= "
                f"1/mesh.cells_per_diameter = {smallest:.6g} diameters (one uniform cell)"
            )

    def _check_dem(self) -> None:
        particle, dem = self.particle, self.dem
        if not dem.moves_particles:
            if any(particle.initial_velocity):
                raise SceneError(
                    f"particle.initial_velocity: got {_fmt(particle.initial_velocity)}; accepted: "
                    f"[0, 0, 0] with dem.backend {dem.backend} (particle.motion sets the velocity)"
                )
            for key in ("time_step", "substeps"):
                value = getattr(dem, key)
                if value is not None:
                    raise SceneError(
                        f"dem.{key}: got {_fmt(value)}; accepted: null with dem.backend "
                        f"{dem.backend} (no DEM steps are taken)"
                    )
            return
        if "motion" in particle.model_fields_set:
            raise SceneError(
                f"particle.motion: got {_fmt(particle.motion.model_dump(mode='json'))}; accepted: "
                f"no particle.motion with dem.backend {dem.backend} (the DEM moves the particle; "
                f"particle.initial_velocity sets its velocity at t = 0)"
            )
        if dem.time_step is not None and dem.substeps is not None:
            raise SceneError(
                f"dem.substeps: got {dem.substeps}; accepted: null when dem.time_step is given "
                f"(one of the two sets the DEM step)"
            )

    def known_peak_speed(self) -> float:
        """The largest particle surface speed known before the run, m/s.

        That of the prescribed motion over ``[0, run.end_time]``; with a DEM
        backend, the speed of ``particle.initial_velocity``.
        """
        particle = self.particle
        if self.dem.moves_particles:
            return float(np.linalg.norm(particle.initial_velocity))
        return particle.motion.peak_speed(self.run.end_time, particle.radius)

    def _check_time_step(self) -> None:
        if self.run.time_step is not None:
            return
        inflow = self.flow.inflow_velocity or 0.0
        if max(inflow, self.known_peak_speed()) <= 0.0:
            why = (
                "the DEM moves the particle from rest, so no velocity is known before the run"
                if self.dem.moves_particles
                else "nothing moves"
            )
            raise SceneError(
                f"run.time_step: got null; accepted: a time step > 0 in s ({why}, "
                f"so the CFL number cannot set one)"
            )

    def _check_adaptive(self) -> None:
        run = self.run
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

    def particle_list(self) -> list[Particle]:
        """The particles of the scene (one, id 0, for now).

        With a DEM backend a particle has no ``motion`` (None) and is never fixed.
        """
        spec = self.particle
        free = self.dem.moves_particles
        return [
            Particle(
                id=0,
                diameter=spec.diameter,
                radius=spec.radius,
                density=spec.density,
                position=np.array(spec.position, dtype=float),
                fixed=not free and spec.motion.kind == "fixed",
                motion=None if free else spec.motion,
                initial_velocity=np.array(spec.initial_velocity, dtype=float),
                material=spec.material,
            )
        ]

    def to_yaml(self) -> str:
        """The resolved scene, every default filled in, as YAML that loads back to it.

        With a DEM backend ``particle.motion`` is left out: it is refused there.
        """
        header = f"# entrain scene {self.name!r}, resolved: every default filled in\n"
        data = self.model_dump(mode="json")
        if self.dem.moves_particles:
            del data["particle"]["motion"]
        body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
        return header + body

