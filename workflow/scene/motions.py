"""Prescribed motions and contact materials: the per-sphere models of the scene.

A motion's positions are relative to its sphere's centre at t = 0, so one
motion object serves every sphere that shares it (workflow/scene/arrays.py
keeps one index per sphere into the scene's distinct motions).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import Field, field_validator, model_validator

from ..errors import SceneError
from .base import (
    MAX_TABLE_ROWS,
    Number,
    Rate,
    TableTime,
    Vector,
    Velocity,
    _Model,
    _Refused,
    _POSITION,
    _TABLE,
    _TABLE_ROWS,
    _VECTOR,
    _VELOCITY,
    _ZERO,
)
from .messages import HERE, _fmt

__all__ = ["FixedMotion", "ConstantMotion", "SineMotion", "TableMotion", "Motion", "MaterialSpec"]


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

    def sine_range(self, end_time: float) -> tuple[float, float]:
        """The least and largest sin(2 pi f t) over ``[0, end_time]``: the path is the segment
        from ``amplitude`` times the one to ``amplitude`` times the other."""
        # In closed form, whatever the number of periods: sin over [0, phase]
        # reaches 1 once phase passes pi/2 and -1 once it passes 3 pi/2; before
        # that its extremes are its ends, 0 and sin(phase).
        phase = 2 * math.pi * self.frequency * end_time
        high = 1.0 if phase >= 0.5 * math.pi else math.sin(phase)
        low = -1.0 if phase >= 1.5 * math.pi else min(0.0, math.sin(phase))
        return low, high

    def path_bounds(self, origin: Sequence[float], end_time: float) -> tuple[np.ndarray, np.ndarray]:
        low, high = self.sine_range(end_time)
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
        # t >= 0 (a run's time from the motion's start). The velocity is linear
        # between the knots, so the trapezoid rule on [0, knots inside, t]
        # integrates it exactly.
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
    time and the Hertz contact time (workflow/scene/derived.py).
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
                    f"{HERE}.{key}: got null; accepted: "
                    f"{type(self).model_fields[key].description.split('with model hertz ')[1]} "
                    f"(model hertz needs it)"
                )
            if self.model == "linear" and value is not None:
                raise SceneError(
                    f"{HERE}.{key}: got {_fmt(value)}; accepted: null with model linear "
                    f"(set {HERE}.model: hertz to use it)"
                )
        return self
