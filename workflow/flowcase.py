"""The channel's part of the OpenFOAM case: the drive, the turbulence model, wall-shear monitors.

Pure functions from a scene to plain dictionaries, merged into the case by
``workflow/case.py``. Choices made here:

- A constant pressure gradient (``flow.drive`` ``pressure_gradient`` or
  ``friction_velocity``) is a uniform body force on every cell, v1912's
  ``vectorSemiImplicitSource`` with ``volumeMode specific`` (the value is the
  force per unit mass, m/s2; the pressure p stays periodic). Cells inside a
  sphere get it too: the immersed-boundary forcing holds that fluid still
  against it, so the sphere's force, summed from the forcing, carries its
  share of the driving force exactly once (the pressure-gradient part of the
  drag; the periodic-box test checks the balance).
- A bulk velocity is held by v1912's ``meanVelocityForce``, which averages
  U over every cell (solid ones included) and corrects U after each solve.
- LES: ``constant/turbulenceProperties`` with the model and filter of
  ``solver.les``; the van Driest filter is cubeRootVol damped towards the
  walls (A+ 26, C_delta 0.158: the coefficients of OpenFOAM's channel395
  tutorial). nut is computed, zeroGradient on walls (wall-resolved LES, as in
  channel395); the k-equation models get a k field, 0 on the walls.
  Convection: without spheres ``Gauss linear`` (central, as channel395; a
  DNS or LES needs it: linearUpwind relaminarised the Re_tau 180 channel);
  with spheres and LES ``LUST`` (75 % linear, 25 % linearUpwind), the usual
  OpenFOAM LES choice, bounded enough for the immersed boundary's sharp
  forcing; with spheres and no model, the case's linearUpwind.
- The realised friction velocity: ``wallShearStress`` on every no-slip face,
  its area average each step by ``surfaceFieldValue`` in
  ``postProcessing/wallShear_<face>/`` (read by workflow/drive_report.py).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .foam_values import dimensions

from .scene.flow import boundary_kinds, driving_gradient, fluid_moments

if TYPE_CHECKING:
    from .scene import Scene

__all__ = ["drive_options", "turbulence_properties", "turbulence_fields", "function_objects",
           "les_schemes", "needs_k", "wall_faces", "MONITOR_PREFIX"]

MONITOR_PREFIX = "wallShear_"
_KINEMATIC_VISCOSITY = {"length": 2, "time": -1}
_KINETIC_ENERGY = {"length": 2, "time": -2}
_K_MODELS = ("kEqn", "dynamicKEqn")


def wall_faces(scene: Scene) -> list[str]:
    return [face for face, kind in scene.derived.boundary_kinds.items() if kind == "wall"]


def drive_options(scene: Scene) -> dict[str, Any]:
    """The fvOptions entry of ``flow.drive`` (empty without a drive)."""
    drive = scene.flow.drive
    if drive is None:
        return {}
    if drive.kind == "bulk_velocity":
        return {"drive": {
            "type": "meanVelocityForce", "active": True, "selectionMode": "all", "fields": ["U"],
            "Ubar": [float(drive.velocity), 0.0, 0.0], "relaxation": float(drive.relaxation),
        }}
    gradient = driving_gradient(scene)
    return {"drive": {
        "type": "vectorSemiImplicitSource", "active": True, "selectionMode": "all",
        "volumeMode": "specific",
        "injectionRateSuSp": {"U": [[float(gradient), 0.0, 0.0], 0.0]},
    }}


def needs_k(scene: Scene) -> bool:
    return scene.solver.turbulence == "les" and scene.solver.les.model in _K_MODELS


def turbulence_properties(scene: Scene) -> dict[str, Any]:
    if scene.solver.turbulence == "laminar":
        return {"simulationType": "laminar"}
    les = scene.solver.les
    cube = {"deltaCoeff": 1}
    return {
        "simulationType": "LES",
        "LES": {
            "LESModel": les.model,
            "turbulence": True,
            "printCoeffs": True,
            "delta": les.delta,
            "filter": "simple",  # the test filter of dynamicKEqn (the others ignore it)
            "cubeRootVolCoeffs": cube,
            "maxDeltaxyzCoeffs": {"deltaCoeff": 1},
            "vanDriestCoeffs": {"delta": "cubeRootVol", "cubeRootVolCoeffs": cube, "Aplus": 26,
                                "Cdelta": 0.158},
        },
    }


def turbulence_fields(scene: Scene, kinds: dict[str, str]) -> dict[str, dict[str, Any]]:
    """0/nut (and 0/k) for LES; nothing for a laminar flow."""
    if scene.solver.turbulence == "laminar":
        return {}
    nut, k = {}, {}
    for patch, kind in kinds.items():
        if kind == "cyclic":
            nut[patch] = k[patch] = {"type": "cyclic"}
        elif kind == "wall":
            nut[patch] = {"type": "zeroGradient"}
            k[patch] = {"type": "fixedValue", "value": 0.0}
        else:
            nut[patch] = {"type": "calculated", "value": 0.0}
            k[patch] = {"type": "zeroGradient"} if kind != "inlet" else {"type": "fixedValue", "value": 0.0}
    files = {"0/nut": {"dimensions": dimensions(_KINEMATIC_VISCOSITY), "internalField": 0.0, "boundaryField": nut}}
    if needs_k(scene):
        files["0/k"] = {"dimensions": dimensions(_KINETIC_ENERGY), "internalField": 0.0, "boundaryField": k}
    return files


def les_schemes(scene: Scene, schemes: dict[str, Any]) -> dict[str, Any]:
    """fvSchemes of a turbulent flow: central convection without spheres (``Gauss linear``, as
    channel395: linearUpwind's dissipation, with Euler's, relaminarised the Re_tau 180 channel on
    its LES grid), LUST with them; for LES the k equation's scheme and meshWave wall distance."""
    div = dict(schemes["divSchemes"])
    if not scene.particles.spheres:
        div["div(phi,U)"] = ("Gauss", "linear")
    elif scene.solver.turbulence == "les":
        div["div(phi,U)"] = ("Gauss", "LUST", "grad(U)")
    if scene.solver.turbulence == "laminar":
        return {**schemes, "divSchemes": div}
    if needs_k(scene):
        div["div(phi,k)"] = ("Gauss", "limitedLinear", 1)
    return {**schemes, "divSchemes": div, "wallDist": {"method": "meshWave"}}


def function_objects(scene: Scene) -> dict[str, Any]:
    """Running averages from ``run.average_from``; wall-shear monitors on every no-slip face
    of a driven flow (empty when neither applies)."""
    libs = ['"libfieldFunctionObjects.so"']
    functions: dict[str, Any] = {}
    if scene.run.average_from is not None:
        # UMean, UPrime2Mean (the variance about UMean at each cell), pMean in every
        # written time from then on (workflow/statistics reads them)
        fields: list[Any] = ["U", {"mean": True, "prime2Mean": True, "base": "time"},
                             "p", {"mean": True, "prime2Mean": False, "base": "time"}]
        if fluid_moments(scene):
            # the fluid-weighted means of moving spheres: <(1 - a) U> / <1 - a> and the like
            # (workflow/statistics/running_means.py)
            fields += [name for field in ("alphaSolid", "fluidU", "fluidUU")
                       for name in (field, {"mean": True, "prime2Mean": False, "base": "time"})]
        functions["fieldAverage"] = {
            "type": "fieldAverage", "libs": libs, "timeStart": float(scene.run.average_from),
            "writeControl": "writeTime", "fields": fields,
        }
    walls = wall_faces(scene)
    if scene.flow.drive is None or not walls:
        return functions
    functions.update({
        "wallShearStress": {
            "type": "wallShearStress", "libs": libs, "patches": walls,
            "writeControl": "writeTime", "log": False,
        },
    })
    for face in walls:
        functions[f"{MONITOR_PREFIX}{face}"] = {
            "type": "surfaceFieldValue", "libs": libs, "regionType": "patch", "name": face,
            "operation": "areaAverage", "fields": ["wallShearStress"], "writeFields": False,
            "writeControl": "timeStep", "writeInterval": 1, "log": False,
        }
    return functions
