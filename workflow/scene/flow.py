"""The flow's boundary kinds, its drive, its initial field and its turbulence model.

``boundaries`` says what each face of the box is; ``flow.drive`` what pushes a
periodic flow along +x; ``flow.initial`` what the velocity is at t = 0;
``solver.turbulence`` / ``solver.les`` the model (docs/scene-schema.md,
"The channel"). The checks that relate them to the domain (a periodic axis
has both faces periodic, a drive needs a periodic x axis and something to
resist it) are in :func:`check_flow`, called by the Scene model.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, Any, Literal, Union

from pathlib import Path

import numpy as np

from pydantic import Discriminator, Field, Tag, ValidationInfo, field_validator, model_validator

from ..errors import SceneError
from ..safe_read import open_regular, read_text
from .base import MAX_SPEED, Count, Number, _Model, _Refused
from .messages import _fmt
from .reader import MAX_YAML_BYTES, _parse_yaml

if TYPE_CHECKING:
    from .models import Scene

__all__ = [
    "BoundaryKind", "Boundaries", "PressureGradientDrive", "FrictionVelocityDrive", "BulkVelocityDrive",
    "Drive", "RestStart", "TurbulentStart", "MappedStart", "InitialFlow", "LESSpec", "FACES",
    "boundary_kinds", "wall_normal", "check_flow", "driving_gradient", "fluid_moments", "friction_velocity_estimate",
    "dean_friction_velocity", "wall_distance",
]

FACES = ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax")
_AXES = "xyz"
BoundaryKind = Literal["wall", "slip", "inlet", "outlet", "periodic"]
_KINDS = "wall (no-slip), slip (free-slip lid), inlet (xmin only), outlet (xmax only) or periodic"

# Smooth-wall log law, U+ = ln(y+) / kappa + B (REFERENCE.md section 7)
KAPPA, LOG_B = 0.41, 5.2


def _kind(default: None = None) -> Any:
    return Field(default, description=f"null (from domain.periodic and flow.inflow_velocity) or {_KINDS}")


class Boundaries(_Model):
    """What each face of the box is; null: today's rule (periodic from domain.periodic;
    otherwise inlet at xmin, outlet at xmax and slip sides with flow.inflow_velocity,
    no-slip walls without)."""

    xmin: BoundaryKind | None = _kind()
    xmax: BoundaryKind | None = _kind()
    ymin: BoundaryKind | None = _kind()
    ymax: BoundaryKind | None = _kind()
    zmin: BoundaryKind | None = _kind()
    zmax: BoundaryKind | None = _kind()


Speed = Annotated[Number, Field(gt=0, le=MAX_SPEED)]


class PressureGradientDrive(_Model):
    kind: Literal["pressure_gradient"] = Field(description="pressure_gradient")
    gradient: Number = Field(
        gt=0, le=1e4,
        description="a kinematic pressure gradient -dp/dx / rho > 0 along +x, m/s2, at most 1e4 "
                    "(a body force per unit mass on the fluid)",
    )


class FrictionVelocityDrive(_Model):
    kind: Literal["friction_velocity"] = Field(description="friction_velocity")
    friction_velocity: Speed = Field(
        description="a friction velocity u_tau > 0, m/s, at most 1000: the gradient u_tau^2 / depth "
                    "(depth: the half-height between two walls, the depth under a free-slip lid)",
    )


class BulkVelocityDrive(_Model):
    kind: Literal["bulk_velocity"] = Field(description="bulk_velocity")
    velocity: Speed = Field(
        description="a bulk (volume-mean) velocity > 0 along +x, m/s, at most 1000, held by "
                    "OpenFOAM's meanVelocityForce (averaged over every cell, solid ones included)",
    )
    relaxation: Number = Field(
        1.0, gt=0, le=1, description="a number 0 < r <= 1: meanVelocityForce's relaxation of the gradient"
    )


def _tagged(*models: type[_Model]) -> Any:
    def kind_of(value: Any) -> Any:
        if isinstance(value, dict):
            return value.get("kind")
        return getattr(value, "kind", None)

    return Annotated[
        Union[tuple(Annotated[m, Tag(m.model_fields["kind"].description)] for m in models)],  # type: ignore[misc]
        Discriminator(kind_of),
    ]


Drive = _tagged(PressureGradientDrive, FrictionVelocityDrive, BulkVelocityDrive)
DRIVE_KINDS = {"pressure_gradient": PressureGradientDrive, "friction_velocity": FrictionVelocityDrive,
               "bulk_velocity": BulkVelocityDrive}  # for the loader's error locations


class RestStart(_Model):
    kind: Literal["rest"] = Field(description="rest")


class TurbulentStart(_Model):
    """A mean profile plus divergence-free perturbations (workflow/initial_field.py)."""

    kind: Literal["turbulent"] = Field(description="turbulent")
    bulk_velocity: Speed | None = Field(
        None,
        description="null (from the drive: its bulk velocity, or the log law at its friction velocity) "
                    "or a bulk velocity > 0 along +x, m/s, at most 1000",
    )
    amplitude: Number = Field(
        0.2, ge=0, le=2, description="a number 0 to 2: the perturbations' peak over the bulk velocity"
    )
    modes: Count = Field(4, ge=1, le=64, description="an integer 1 to 64: random modes per axis")
    seed: Count = Field(0, ge=0, le=2**32 - 1, description="an integer seed from 0 to 2^32 - 1")


class MappedStart(_Model):
    """The fields of an earlier run, interpolated onto this mesh by v1912's ``mapFieldsPar``."""

    kind: Literal["map"] = Field(description="map")
    run: str = Field(
        description="the directory of an earlier run (relative to the scene file) whose case/ holds "
                    "reconstructed fields at a written time",
    )
    time: Number | Literal["latest"] = Field(
        "latest", description="latest, or a time >= 0, s, of a written field of that run"
    )

    @field_validator("run")
    @classmethod
    def _a_run(cls, run: str, info: ValidationInfo) -> str:
        path = Path(run).expanduser()
        if not path.is_absolute():
            base = (info.context or {}).get("base_dir")
            path = (Path(base) if base is not None else Path.cwd()) / path
        case = path / "case"
        if not (case / "system" / "controlDict").is_file() or not source_times(case):
            raise _Refused(
                "the directory of an earlier entrain run: its case/system/controlDict and a written "
                "time directory with U in case/ (a decomposed run: reconstructPar it first)"
            )
        return str(path.resolve())

    @model_validator(mode="after")
    def _time_written(self) -> MappedStart:
        if self.time != "latest":
            times = source_times(Path(self.run) / "case")
            if not any(abs(t - self.time) <= 1e-9 * max(1.0, abs(t)) for t in times):
                raise SceneError(
                    f"flow.initial.time: got {_fmt(self.time)}; accepted: latest or a written time of "
                    f"{self.run}/case ({_fmt(times)})"
                )
        return self

    @property
    def source_time(self) -> float:
        """The time mapped from: ``time``, or the latest written."""
        return max(source_times(Path(self.run) / "case")) if self.time == "latest" else float(self.time)


def source_times(case: Path) -> list[float]:
    """The written times of a case (time directories holding U), 0 excluded."""
    times = []
    if case.is_dir():
        for entry in case.iterdir():
            try:
                t = float(entry.name)
            except ValueError:
                continue
            if t > 0 and (entry / "U").is_file():
                times.append(t)
    return sorted(times)


InitialFlow = _tagged(RestStart, TurbulentStart, MappedStart)
START_KINDS = {"rest": RestStart, "turbulent": TurbulentStart, "map": MappedStart}


class LESSpec(_Model):
    """OpenFOAM v1912's LES models and filter widths (constant/turbulenceProperties)."""

    model: Literal["WALE", "Smagorinsky", "kEqn", "dynamicKEqn"] = Field(
        "WALE", description="WALE, Smagorinsky, kEqn or dynamicKEqn"
    )
    delta: Literal["cubeRootVol", "vanDriest", "maxDeltaxyz"] = Field(
        "vanDriest",
        description="cubeRootVol, vanDriest (cubeRootVol damped near walls) or maxDeltaxyz",
    )


def boundary_kinds(scene: Scene) -> dict[str, str]:
    """Every face's kind: wall, slip, inlet, outlet or periodic."""
    given = scene.boundaries
    inflow = scene.flow.inflow_velocity is not None
    kinds = {}
    for axis, name in enumerate(_AXES):
        for side in ("min", "max"):
            face = f"{name}{side}"
            kind = getattr(given, face)
            if kind is None:
                if scene.domain.periodic[axis]:
                    kind = "periodic"
                elif not inflow:
                    kind = "wall"
                elif axis == 0:
                    kind = "inlet" if side == "min" else "outlet"
                else:
                    kind = "slip"
            kinds[face] = kind
    return kinds


def wall_normal(kinds: dict[str, str]) -> tuple[int, list[str]] | None:
    """The wall-normal axis of a channel and the no-slip faces on it, or None.

    A channel has periodic x and one axis with a wall on at least one face and
    a wall or a slip lid on the other; the first such axis counts."""
    for axis in (2, 1):
        name = _AXES[axis]
        pair = (kinds[f"{name}min"], kinds[f"{name}max"])
        if "wall" in pair and set(pair) <= {"wall", "slip"}:
            return axis, [f"{name}{s}" for s, k in zip(("min", "max"), pair) if k == "wall"]
    return None


def wall_distance(scene: Scene, n: np.ndarray) -> np.ndarray:
    """Distance from each wall-normal coordinate ``n`` to the nearest no-slip wall (a lid is not one)."""
    axis, walls = wall_normal(boundary_kinds(scene))  # type: ignore[misc]  # callers checked a wall exists
    name = _AXES[axis]
    lo, hi = scene.domain.min[axis], scene.domain.max[axis]
    to_lo = n - lo if f"{name}min" in walls else np.full_like(n, np.inf)
    to_hi = hi - n if f"{name}max" in walls else np.full_like(n, np.inf)
    return np.minimum(to_lo, to_hi)


def depth(scene: Scene) -> float | None:
    """The drive's length: half the gap between two walls, the whole gap under a lid."""
    normal = wall_normal(boundary_kinds(scene))
    if normal is None:
        return None
    axis, walls = normal
    gap = scene.domain.max[axis] - scene.domain.min[axis]
    return gap / 2 if len(walls) == 2 else gap


def driving_gradient(scene: Scene) -> float | None:
    """The constant kinematic gradient (m/s2) the drive applies, None for none or a bulk-velocity drive."""
    drive = scene.flow.drive
    if drive is None or drive.kind == "bulk_velocity":
        return None
    if drive.kind == "pressure_gradient":
        return float(drive.gradient)
    return float(drive.friction_velocity) ** 2 / float(depth(scene))  # checked: a wall exists


def friction_velocity_estimate(scene: Scene) -> float | None:
    """u_tau the drive gives at steady state (sqrt(G depth), REFERENCE.md section 7), or from a
    bulk velocity by Dean's correlation Re_tau = 0.09 Re_b^0.88 (Pope 2000, eq. 7.63; Re_b on
    the full height 2 depth); None without a drive or walls."""
    drive, d = scene.flow.drive, depth(scene)
    if drive is None or d is None:
        return None
    if drive.kind == "friction_velocity":
        return float(drive.friction_velocity)
    if drive.kind == "pressure_gradient":
        return math.sqrt(drive.gradient * d)
    return dean_friction_velocity(drive.velocity, d, scene.fluid.kinematic_viscosity)


def dean_friction_velocity(bulk: float, d: float, nu: float) -> float:
    """u_tau of a bulk velocity by Dean's correlation Re_tau = 0.09 Re_b^0.88 (Pope 2000, eq. 7.63;
    Re_b on the full height 2 d), Re_tau at least 1."""
    return max(0.09 * (bulk * 2 * d / nu) ** 0.88, 1.0) * nu / d


def turbulent_bulk_velocity(u_tau: float, d: float, nu: float) -> float:
    """Bulk velocity from the log law integrated over the depth (U_b+ = ln(Re_tau)/kappa + B - 1/kappa),
    never above the laminar value: Re_tau 180 gives 15.3 (DNS: 15.69, Lee & Moser 2015)."""
    re_tau = max(u_tau * d / nu, 1.0)
    turbulent = u_tau * max(math.log(re_tau) / KAPPA + LOG_B - 1 / KAPPA, 1.0)
    return min(turbulent, u_tau * re_tau / 3)


def bulk_velocity_estimate(scene: Scene) -> float | None:
    """The bulk velocity the flow settles at: given by a bulk drive, else the smaller of the laminar
    and the log-law values at the drive's friction velocity; None without a drive or walls."""
    drive = scene.flow.drive
    if drive is None:
        return None
    if drive.kind == "bulk_velocity":
        return float(drive.velocity)
    d, u_tau = depth(scene), friction_velocity_estimate(scene)
    if d is None or u_tau is None:
        return None
    return turbulent_bulk_velocity(u_tau, d, scene.fluid.kinematic_viscosity)


def check_flow(scene: Scene) -> None:
    """Boundaries, drive and start against the domain; one SceneError line otherwise."""
    given, periodic = scene.boundaries, scene.domain.periodic
    inflow = scene.flow.inflow_velocity is not None
    for axis, name in enumerate(_AXES):
        for side in ("min", "max"):
            face = f"{name}{side}"
            kind = getattr(given, face)
            if kind is None:
                continue
            if (kind == "periodic") != bool(periodic[axis]):
                raise SceneError(
                    f"boundaries.{face}: got {kind}; accepted: "
                    + (f"periodic, or null (domain.periodic[{axis}] is true: both {name} faces are periodic)"
                       if periodic[axis] else
                       f"wall, slip, inlet or outlet (periodic needs domain.periodic[{axis}] true, "
                       f"which makes both {name} faces periodic)")
                )
            if kind == "inlet" and face != "xmin" or kind == "outlet" and face != "xmax":
                raise SceneError(
                    f"boundaries.{face}: got {kind}; accepted: wall or slip (the flow runs along +x: "
                    "the inlet is xmin, the outlet xmax)"
                )
            if kind in ("inlet", "outlet") and not inflow:
                raise SceneError(
                    f"boundaries.{face}: got {kind}; accepted: wall or slip without "
                    "flow.inflow_velocity (an inlet needs the velocity it lets in)"
                )
    kinds = boundary_kinds(scene)
    if inflow and kinds["xmin"] != "inlet":
        raise SceneError(
            f"flow.inflow_velocity: got {_fmt(scene.flow.inflow_velocity)}; accepted: null when "
            f"boundaries.xmin is {kinds['xmin']} (only an inlet lets the flow in)"
        )
    if (kinds["xmin"] == "inlet") != (kinds["xmax"] == "outlet"):
        raise SceneError(
            f"boundaries.xmax: got {kinds['xmax']}; accepted: outlet exactly when xmin is an inlet "
            f"(xmin is {kinds['xmin']})"
        )
    drive = scene.flow.drive
    if drive is not None:
        if not periodic[0]:
            raise SceneError(
                f"flow.drive: got {drive.kind}; accepted: null unless domain.periodic[0] is true "
                "(the drive pushes a periodic flow along +x)"
            )
        if drive.kind == "friction_velocity" and depth(scene) is None:
            raise SceneError(
                "flow.drive.kind: got friction_velocity; accepted: pressure_gradient or bulk_velocity "
                "without a wall (u_tau sets the gradient through the depth between a wall and the "
                "opposite wall or lid)"
            )
    initial = scene.flow.initial
    if initial.kind == "turbulent":
        if wall_normal(kinds) is None:
            raise SceneError(
                "flow.initial.kind: got turbulent; accepted: rest or map unless the box has a "
                "wall along y or z (the perturbations vanish at the walls of a channel)"
            )
        if initial.bulk_velocity is None and bulk_velocity_estimate(scene) is None:
            raise SceneError(
                "flow.initial.bulk_velocity: got null; accepted: a bulk velocity, m/s, when "
                "flow.drive gives none"
            )
        _check_turbulent_start(scene)
    elif initial.kind == "map":
        check_map_source(scene)


def _check_turbulent_start(scene: Scene) -> None:
    """A given start's bulk velocity no faster than the drive holds."""
    initial, fastest = scene.flow.initial, fastest_held_bulk_velocity(scene)
    if initial.bulk_velocity is not None and fastest is not None and initial.bulk_velocity > fastest:
        raise SceneError(
            f"flow.initial.bulk_velocity: got {_fmt(initial.bulk_velocity)} m/s; accepted: at most "
            f"{fastest:.3g} m/s, the fastest flow flow.drive holds (the larger of its laminar bulk "
            f"velocity and twice its turbulent estimate {bulk_velocity_estimate(scene):.3g} m/s; a "
            f"faster start only decays, at a time step chosen for the drive's flow)"
        )


_FOAM_HEADER_BYTES = 4096


def _time_directory(case: Path, time: float) -> Path | None:
    for entry in case.iterdir():
        try:
            value = float(entry.name)
        except ValueError:
            continue
        if abs(value - time) <= 1e-9 * max(1.0, abs(time)):
            return entry
    return None


def check_map_source(scene: Scene) -> None:
    """``flow.initial: map`` from a run of this geometry, whose U at the mapped time is an OpenFOAM field.

    ``mapFieldsPar -consistent`` needs the same domain and the same patches (the boundary
    kinds), so the source run's ``scene.yaml`` must have this scene's ``domain`` and
    ``boundaries`` and, with them, its inlet (``flow.inflow_velocity`` given or not); its
    ``U`` must start with a FoamFile header of a volVectorField (a file of random bytes would
    fail in mapFieldsPar, after the launch). Read through workflow/safe_read.py.
    """
    initial = scene.flow.initial
    key = "flow.initial.run"
    source = Path(initial.run)
    text = read_text(source / "scene.yaml", key, MAX_YAML_BYTES, "an entrain run's scene.yaml")
    saved = _parse_yaml(text, f"{key} {_fmt(str(source / 'scene.yaml'))}")
    if not isinstance(saved, dict) or not isinstance(saved.get("domain"), dict):
        raise SceneError(f"{key}: got {_fmt(str(source))}, whose scene.yaml has no domain; accepted: the "
                         f"directory of an earlier entrain run (its resolved scene.yaml)")
    mine = scene.model_dump(mode="json")
    for name in ("min", "max", "periodic"):
        here, there = mine["domain"][name], saved["domain"].get(name)
        same = isinstance(there, list) and len(there) == 3 and all(
            (a == b) if isinstance(a, bool) else isinstance(b, (int, float)) and not isinstance(b, bool)
            and abs(a - b) <= 1e-9 * max(1.0, abs(a)) for a, b in zip(here, there))
        if not same:
            raise SceneError(
                f"{key}: got a run whose domain.{name} is {_fmt(there)}; accepted: a run of this "
                f"geometry (domain.{name} {_fmt(here)}: mapFieldsPar -consistent maps between the same "
                f"domain and patches)"
            )
    theirs = saved.get("boundaries")
    inlet_here = mine["flow"]["inflow_velocity"] is not None
    flow = saved.get("flow")
    inlet_there = isinstance(flow, dict) and flow.get("inflow_velocity") is not None
    if theirs != mine["boundaries"] or inlet_here != inlet_there:
        raise SceneError(
            f"{key}: got a run whose boundaries are {_fmt(theirs)}"
            + (f" with an inlet {inlet_there}" if inlet_here != inlet_there else "")
            + f"; accepted: a run with this scene's boundaries ({_fmt(mine['boundaries'])}: the same patches)"
        )
    directory = _time_directory(source / "case", initial.source_time)
    field = (directory or source / "case" / "missing") / "U"
    with open_regular(field, key, 1 << 40, "an OpenFOAM field file U") as handle:
        head = handle.read(_FOAM_HEADER_BYTES)
    if b"FoamFile" not in head or b"volVectorField" not in head:
        raise SceneError(
            f"{key}: got {_fmt(str(field))}, which does not start with a FoamFile header of a "
            f"volVectorField; accepted: a run whose U at the mapped time OpenFOAM wrote"
        )


def fastest_held_bulk_velocity(scene: Scene) -> float | None:
    """The fastest bulk velocity the drive holds, m/s: the larger of its laminar value (u_tau^2 d /
    (3 nu): Poiseuille's over the depth d, the most a driving gradient can give) and twice the
    turbulent estimate (:func:`bulk_velocity_estimate`; a bulk drive: twice its velocity); None
    without an estimate."""
    estimate = bulk_velocity_estimate(scene)
    if estimate is None:
        return None
    drive, d = scene.flow.drive, depth(scene)
    laminar = 0.0
    if drive is not None and drive.kind != "bulk_velocity" and d is not None:
        u_tau = friction_velocity_estimate(scene)
        laminar = u_tau * u_tau * d / (3.0 * scene.fluid.kinematic_viscosity) if u_tau is not None else 0.0
    return max(laminar, 2.0 * estimate)


def fluid_moments(scene: Scene) -> bool:
    """Whether the IBM library keeps fluidU = (1 - alphaSolid) U and fluidUU = (1 - alphaSolid) U U
    for fieldAverage: running means (``run.average_from``) of a scene with spheres."""
    return scene.run.average_from is not None and bool(scene.particles.spheres)
