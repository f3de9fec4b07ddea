"""System test: the profiles and u_tau of a real laminar channel (pimpleFoam, 320 cells, ~2 s).

Plane Poiseuille flow between no-slip walls at z = 0 and 2h, periodic in x and
y, driven by a constant kinematic body force G along x (OpenFOAM's
``vectorSemiImplicitSource``, as in its ``planarPoiseuille`` tutorial), run from
rest to steady state. The case is written here, not by ``entrain case``:
scenes get their drive with the channel keys of issue 12, and the statistics
read any case.

Reference, the discrete steady solution, derived for this uniform mesh of
layer thickness dz (Gauss linear Laplacian; the wall flux nu U_1 / (dz/2)):
the interior second differences are exact for a parabola, so the solution is
the exact profile U(z) = G/(2 nu) z (2h − z) shifted by a constant c, and the
balance of the wall layer, nu (U_2 − U_1)/dz − nu U_1/(dz/2) = −G dz, gives
c = G dz² / (8 nu). Hence

- the layer means: U(z_k) + G dz² / (8 nu);
- u_tau from the total stress (a straight line, the constant drops out):
  sqrt(G h), the exact one (force balance);
- u_tau from the wall shear nu U_1 / (dz/2): the wall flux of that balance,
  sqrt(G h) as well (the parabola through the wall and the first two layers
  would see c: sqrt(G h (1 + dz / (3h))), 1.65 % high here).

Tolerance 1e-4 relative: the start from rest decays as exp(−π² nu t / (2h)²),
e^−12 by t = 50 s, the window's start, and the solvers' tolerances are 1e-10.
"""

import json
import math

import numpy as np
import pytest
from foamlib import FoamFieldFile, FoamFile

from workflow import processes
from workflow.cli import cli
from workflow.coupler import run_scene
from workflow.paths import openfoam_env
from workflow.scene import validate_scene
from workflow.statistics import friction_velocity, parse_window, run_fluid_profiles

pytestmark = pytest.mark.system

H, NU, G = 1.0, 0.1, 0.2          # half-height m, m²/s, m/s²: U_max = G h² / (2 nu) = 1 m/s
CELLS = (4, 4, 20)
END_TIME, TIME_STEP = 60.0, 0.1    # 15 decay times (2h)² / (π² nu) = 4.05 s


def _write(path, entries, field=False):
    path.parent.mkdir(parents=True, exist_ok=True)
    with (FoamFieldFile(path) if field else FoamFile(path)) as foam_file:
        for keyword, value in entries.items():
            foam_file[keyword] = value


def _laminar_channel(case):
    corners = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 2 * H], [1, 0, 2 * H], [1, 1, 2 * H], [0, 1, 2 * H]]
    faces = {"xmin": [0, 4, 7, 3], "xmax": [1, 2, 6, 5], "ymin": [0, 1, 5, 4], "ymax": [3, 7, 6, 2],
             "zmin": [0, 3, 2, 1], "zmax": [4, 5, 6, 7]}
    boundary = []
    for name, face in faces.items():
        if name[0] in "xy":
            partner = name[0] + ("max" if name.endswith("min") else "min")
            boundary.append((name, {"type": "cyclic", "neighbourPatch": partner, "faces": [face]}))
        else:
            boundary.append((name, {"type": "wall", "faces": [face]}))
    _write(case / "system/blockMeshDict", {
        "scale": 1, "vertices": corners, "blocks": ["hex", list(range(8)), list(CELLS), "simpleGrading", [1, 1, 1]],
        "edges": [], "boundary": boundary, "mergePatchPairs": [],
    })
    _write(case / "system/controlDict", {
        "application": "pimpleFoam", "startFrom": "startTime", "startTime": 0, "stopAt": "endTime",
        "endTime": END_TIME, "deltaT": TIME_STEP, "writeControl": "runTime", "writeInterval": 10.0,
        "purgeWrite": 0, "writeFormat": "ascii", "writePrecision": 15, "writeCompression": False,
        "timeFormat": "general", "timePrecision": 8, "runTimeModifiable": False,
    })
    _write(case / "system/fvSchemes", {
        "ddtSchemes": {"default": "Euler"}, "gradSchemes": {"default": ("Gauss", "linear")},
        "divSchemes": {"default": "none", "div(phi,U)": ("Gauss", "linear"),
                       "div((nuEff*dev2(T(grad(U)))))": ("Gauss", "linear")},
        "laplacianSchemes": {"default": ("Gauss", "linear", "corrected")},
        "interpolationSchemes": {"default": "linear"}, "snGradSchemes": {"default": "corrected"},
    })
    solver = {"solver": "PBiCGStab", "preconditioner": "DILU", "tolerance": 1e-10, "relTol": 0}
    _write(case / "system/fvSolution", {
        "solvers": {"p": {"solver": "PCG", "preconditioner": "DIC", "tolerance": 1e-10, "relTol": 0},
                    "pFinal": {"solver": "PCG", "preconditioner": "DIC", "tolerance": 1e-10, "relTol": 0},
                    "U": solver, "UFinal": solver},
        "PIMPLE": {"nOuterCorrectors": 1, "nCorrectors": 2, "nNonOrthogonalCorrectors": 0,
                   "momentumPredictor": True, "pRefCell": 0, "pRefValue": 0},
    })
    _write(case / "constant/transportProperties", {
        "transportModel": "Newtonian", "nu": FoamFile.Dimensioned(NU, FoamFile.DimensionSet(length=2, time=-1), "nu"),
    })
    _write(case / "constant/turbulenceProperties", {"simulationType": "laminar"})
    _write(case / "constant/fvOptions", {"drive": {
        "type": "vectorSemiImplicitSource", "timeStart": 0.0, "duration": 1e6, "selectionMode": "all",
        "volumeMode": "specific", "injectionRateSuSp": {"U": [[G, 0, 0], 0]},
    }})
    patches_u = {name: ({"type": "cyclic"} if name[0] in "xy" else {"type": "noSlip"}) for name in faces}
    patches_p = {name: ({"type": "cyclic"} if name[0] in "xy" else {"type": "zeroGradient"}) for name in faces}
    _write(case / "0/U", {"dimensions": FoamFile.DimensionSet(length=1, time=-1), "internalField": [0.0, 0.0, 0.0],
                          "boundaryField": patches_u}, field=True)
    _write(case / "0/p", {"dimensions": FoamFile.DimensionSet(length=2, time=-2), "internalField": 0.0,
                          "boundaryField": patches_p}, field=True)


@pytest.fixture(scope="module")
def channel(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("channel") / "run"
    case = run_dir / "case"
    _laminar_channel(case)
    env = openfoam_env()
    for program in ("blockMesh", "pimpleFoam"):
        processes.run_to_completion(program, [program], case, run_dir / "logs", env, 300.0)
    # what makes it a run directory for entrain stats: the scene of this channel, and a summary
    scene = validate_scene({
        "name": "laminar-channel", "gravity": [0, 0, 0], "fluid": {"density": 1000, "kinematic_viscosity": NU},
        "domain": {"min": [0, 0, 0], "max": [1, 1, 2 * H], "periodic": [True, True, False]},
        "flow": {"drive": {"kind": "pressure_gradient", "gradient": G}},
        "mesh": {"cells": list(CELLS)}, "run": {"end_time": END_TIME, "time_step": TIME_STEP},
    })
    (run_dir / "scene.yaml").write_text(scene.to_yaml())
    (run_dir / "summary.json").write_text(json.dumps({"status": "completed"}))
    return run_dir


def test_a_laminar_channel_gives_the_discrete_poiseuille_profile_and_u_tau(channel):
    profiles = run_fluid_profiles(channel, parse_window("50:"))
    assert profiles.times == (50.0, 60.0)
    dz = 2 * H / CELLS[2]
    z = profiles.wall_distance
    assert profiles.wall == 0.0
    np.testing.assert_allclose(z, dz * (np.arange(CELLS[2]) + 0.5), rtol=1e-12)
    discrete = G / (2 * NU) * z * (2 * H - z) + G * dz**2 / (8 * NU)
    np.testing.assert_allclose(profiles.streamwise_velocity, discrete, rtol=1e-4)
    assert np.abs(profiles.mean_velocity[:, 1:]).max() < 1e-6
    assert profiles.rms_velocity.max() < 1e-4 and np.abs(profiles.reynolds_shear_stress).max() < 1e-8
    assert (profiles.fluid_fraction == 1.0).all()  # no alphaSolid written: all fluid
    estimate = friction_velocity(profiles)
    assert estimate.total_stress == pytest.approx(math.sqrt(G * H), rel=1e-4)
    assert estimate.wall_shear == pytest.approx(math.sqrt(G * H), rel=1e-4)
    # U_b: the layers' mean (equal volumes) of the discrete solution, 2/3 U_max + G dz²/(24 nu) + c
    assert profiles.bulk_velocity == pytest.approx(discrete.mean(), rel=1e-4)
    assert discrete.mean() == pytest.approx(G * H**2 / (3 * NU) + G * dz**2 / (24 * NU) + G * dz**2 / (8 * NU))


def test_entrain_stats_on_the_laminar_channel(channel, runner):
    result = runner.invoke(cli, ["stats", str(channel), "--window", "50:"])
    assert result.exit_code == 0, result.stderr
    record = json.loads((channel / "stats/stats.json").read_text())
    assert record["u_tau"]["used_from"] == "wall_shear"
    assert record["bulk_velocity_plus"] == pytest.approx(record["bulk_velocity"] / record["u_tau"]["used"])
    # a laminar profile is far from the turbulent reference, but every error is a number
    assert record["reference"]["u_plus"]["layers"] > 0
    assert all(math.isfinite(v) for v in record["reference"]["rms_plus"]["u"].values())
    assert (channel / "stats/profiles.png").is_file()


def test_entrain_stats_averages_one_phase(channel, runner):
    (channel / "summary.json").write_text(json.dumps({"status": "completed", "phases": [
        {"name": "spin_up", "start": 0.0, "end": 40.0, "first_step": 1, "last_step": 400},
        {"name": "released", "start": 40.0, "end": 60.0, "first_step": 401, "last_step": 600}]}))
    result = runner.invoke(cli, ["stats", str(channel), "--phase", "released"])
    assert result.exit_code == 0, result.stderr
    assert result.stdout.startswith("window: phase released, 2 snapshots, t = 50 to 60 s")
    record = json.loads((channel / "stats/stats.json").read_text())
    assert record["window"]["phase"] == "released" and record["window"]["times"] == [50.0, 60.0]


def test_a_particle_free_scene_on_a_stretched_mesh(tmp_path):
    # The channel keys' own laminar channel (walls at z = 0 and H = 20 mm, no spheres, so no
    # alphaSolid; 20 layers stretched 5:1 towards the walls), 5 s = 12 viscous times H²/(π² nu):
    # reference the exact U = G z (H − z) / (2 nu), u_tau = sqrt(G H / 2) = 0.01 m/s. Tolerances:
    # U 1 % of the peak (the stretched second-order Laplacian: measured 0.97 %); u_tau from the
    # wall shear 1e-3 (measured 2.2e-5) and beside the drive's report of the same wall flux, which
    # averages the run's second half (measured 2.1e-4); from the total stress 1 % (the line through
    # a stretched mesh's one-sided differences: measured 0.25 %).
    nu, g, depth = 1.0e-4, 0.01, 0.02
    scene = validate_scene({
        "name": "poiseuille", "gravity": [0, 0, 0], "fluid": {"density": 1000, "kinematic_viscosity": nu},
        "domain": {"min": [0, 0, 0], "max": [0.004, 0.004, depth], "periodic": [True, True, False]},
        "flow": {"drive": {"kind": "pressure_gradient", "gradient": g}},
        "mesh": {"cells": [2, 2, 20], "wall_stretching": 5.0},
        "run": {"end_time": 5.0, "time_step": 0.05, "write_interval": 1.0},
    })
    summary = run_scene(scene, tmp_path / "run", progress=False)
    assert summary["status"] == "completed", summary.get("reason")
    profiles = run_fluid_profiles(tmp_path / "run", parse_window("4:"))
    assert profiles.times == (4.0, 5.0) and profiles.height.size == 20
    assert (profiles.fluid_fraction == 1.0).all()
    z = profiles.wall_distance
    exact = g * z * (depth - z) / (2 * nu)
    assert np.abs(profiles.streamwise_velocity - exact).max() < 0.01 * exact.max()
    estimate = friction_velocity(profiles)
    u_tau = math.sqrt(g * depth / 2)
    assert estimate.wall_shear == pytest.approx(u_tau, rel=1e-3)
    assert estimate.wall_shear == pytest.approx(summary["drive"]["friction_velocity_realised"], rel=1e-3)
    assert estimate.total_stress == pytest.approx(u_tau, rel=0.01)
