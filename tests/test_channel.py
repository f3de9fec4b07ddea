"""The channel: boundary kinds, drives, LES, mesh.cells, the turbulent start, wall units.

Unit tier: scenes rendered and read back with foamlib, refusals (one line,
exit 2). System tier (real pimpleFoam): plane Poiseuille flow between walls
and the half-Poiseuille open channel under a constant gradient against the
exact profiles, a bulk-velocity drive, each LES model a few steps, a start
mapped from an earlier run, and blockMesh's cell order against the one the
turbulent start assumes.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from foamlib import FoamFieldFile, FoamFile

from workflow.case import patch_kinds, write_case
from workflow.coupler import run_scene
from workflow.errors import SceneError
from workflow.initial_field import cell_centres, initial_velocity, near_wall_structures
from workflow.scene.flow import friction_velocity_estimate
from workflow.mesh import stretched_axis
from workflow.paths import openfoam_env
from workflow.scene import load_scene, validate_scene
from workflow.scene.derived import derive
from workflow.scene.wall_units import wall_units

LIBRARY = Path("/opt/entrain/lib/libentrainIBM.so")
ENTRAIN = str(Path(sys.executable).parent / "entrain")
HAVE_OPENFOAM = shutil.which("pimpleFoam") is not None
needs_openfoam = pytest.mark.skipif(not HAVE_OPENFOAM, reason="pimpleFoam is not installed")

NU, G, H = 1.0e-4, 0.01, 0.02  # m2/s, m/s2, m: the laminar channels below


def channel(**changes) -> dict:
    """A laminar channel 2 x 2 x 20 cells, walls at z = 0 and H, driven by G along x."""
    raw = {
        "name": "poiseuille",
        "domain": {"min": [0, 0, 0], "max": [0.004, 0.004, H], "periodic": [True, True, False]},
        "gravity": [0, 0, 0],
        "fluid": {"density": 1000, "kinematic_viscosity": NU},
        "flow": {"drive": {"kind": "pressure_gradient", "gradient": G}},
        "mesh": {"cells": [2, 2, 20]},
        "run": {"end_time": 3.0, "time_step": 0.05},
    }
    for dotted, value in changes.items():
        node = raw
        keys = dotted.split("__")
        for key in keys[:-1]:
            node = node.setdefault(key, {})
        node[keys[-1]] = value
    return raw


def scene_of(**changes):
    return validate_scene(channel(**changes))


def render(tmp_path: Path, scene) -> Path:
    write_case(scene, derive(scene), tmp_path, LIBRARY)
    return tmp_path


# --------------------------------------------------------------------------- boundaries


@pytest.mark.parametrize("top, patch_type, u_type", [
    ("wall", "wall", "noSlip"),
    ("slip", "patch", "slip"),
])
def test_each_wall_kind_is_rendered_and_read_back(tmp_path, top, patch_type, u_type):
    scene = scene_of(boundaries={"zmax": top})
    case = render(tmp_path, scene)
    boundary = dict(FoamFile(case / "system/blockMeshDict")["boundary"])
    assert boundary["zmax"]["type"] == patch_type and boundary["zmin"]["type"] == "wall"
    assert boundary["xmin"]["type"] == "cyclic" and boundary["xmin"]["neighbourPatch"] == "xmax"
    u = FoamFieldFile(case / "0/U").boundary_field
    assert u["zmax"]["type"] == u_type and u["zmin"]["type"] == "noSlip" and u["ymin"]["type"] == "cyclic"


def test_inlet_and_outlet_are_the_x_faces():
    raw = channel(**{"flow": {"inflow_velocity": 0.1}, "domain__periodic": [False, True, False],
                     "boundaries": {"zmin": "wall", "zmax": "slip"}})
    kinds = patch_kinds(validate_scene(raw))
    assert kinds == {"xmin": "inlet", "xmax": "outlet", "ymin": "cyclic", "ymax": "cyclic",
                     "zmin": "wall", "zmax": "slip"}


@pytest.mark.parametrize("changes, key", [
    ({"boundaries": {"xmin": "wall"}}, "boundaries.xmin"),  # periodic axis, one face a wall
    ({"boundaries": {"zmin": "periodic"}}, "boundaries.zmin"),  # periodic face on a walled axis
    ({"boundaries": {"zmin": "inlet"}}, "boundaries.zmin"),  # an inlet not at xmin
    ({"domain__periodic": [False, True, False], "boundaries": {"xmin": "inlet", "xmax": "outlet"},
      "flow": {}}, "boundaries.xmin"),  # an inlet with no inflow velocity
    ({"domain__periodic": [False, True, False]}, "flow.drive"),  # a drive needs periodic x
    ({"flow": {"drive": {"kind": "friction_velocity", "friction_velocity": 0.01}},
      "domain__periodic": [True, True, True]}, "flow.drive.kind"),  # u_tau needs a wall
    ({"flow": {"drive": {"kind": "pressure_gradient", "gradient": -1}}}, "flow.drive.gradient"),
    ({"flow": {"drive": {"kind": "push", "gradient": 1}}}, "flow.drive"),
    ({"flow": {"drive": {"kind": "pressure_gradient", "gradient": G}},
      "domain__periodic": [True, True, True]}, "flow.drive"),  # nothing resists the drive
    ({"flow": {"drive": {"kind": "pressure_gradient", "gradient": G}, "initial": {"kind": "turbulent"}},
      "domain__periodic": [True, True, True]}, "flow.initial.kind"),
    ({"mesh": {"cells": [2, 2, 20], "cells_per_diameter": 8}}, "mesh.cells"),
    ({"mesh": {"cells_per_diameter": 8}}, "mesh.cells"),  # no sphere to measure
    ({"mesh": {"cells": [2, 2, 21], "wall_stretching": 4}}, "mesh.cells"),  # odd between two walls
    ({"mesh": {"cells": [2, 2, 0]}}, "mesh.cells"),
    ({"mesh": {"cells": [2, 2, 20], "wall_stretching": 4}, "domain__periodic": [True, True, True],
      "flow": {}}, "mesh.wall_stretching"),  # nothing to stretch towards
    ({"solver": {"turbulence": "rans"}}, "solver.turbulence"),
    ({"solver": {"turbulence": "les", "les": {"model": "kOmega"}}}, "solver.les.model"),
    ({"run": {"end_time": 3.0, "time_step": 0.05, "average_from": 3.0}}, "run.average_from"),
    ({"flow": {"drive": {"kind": "pressure_gradient", "gradient": G}, "initial": {"kind": "map", "run": "/nonexistent"}}},
     "flow.initial.run"),
])
def test_bad_combinations_are_refused_in_one_line(changes, key):
    with pytest.raises(SceneError) as refused:
        validate_scene(channel(**changes))
    message = str(refused.value)
    assert message.startswith(key) and "accepted" in message and "\n" not in message


def test_spheres_need_cubic_unstretched_cells():
    sphere = {"defaults": {"diameter": 0.002, "density": 2650, "motion": {"kind": "fixed"}},
              "spheres": [{"position": [0.002, 0.002, 0.002]}]}
    with pytest.raises(SceneError, match=r"^mesh.cells: .*cubic cells"):
        validate_scene(channel(particles=sphere))  # cells 2 x 2 x 1 mm
    # 8 cells per diameter, cubes, a sphere in a triply periodic box: accepted
    raw = channel(particles=sphere, **{"domain__periodic": [True, True, True], "domain__max": [0.004, 0.004, 0.004],
                                       "mesh": {"cells": [16, 16, 16]}})
    derived = derive(validate_scene(raw))
    assert derived.uniform_box and derived.cell_size == pytest.approx(0.00025)
    np.testing.assert_allclose(derived.refined_box[1], [0.004] * 3)


def test_the_bad_scene_exits_2_from_the_cli(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(channel(boundaries={"zmin": "inlet"})))
    result = subprocess.run([ENTRAIN, "check", str(path)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "boundaries.zmin" in result.stderr


# --------------------------------------------------------------------------- drives and models


def fv_options(tmp_path: Path, scene) -> dict:
    return FoamFile(render(tmp_path, scene) / "constant/fvOptions").as_dict()


def test_pressure_gradient_is_a_body_force(tmp_path):
    drive = fv_options(tmp_path, scene_of())["drive"]
    assert drive["type"] == "vectorSemiImplicitSource" and drive["volumeMode"] == "specific"
    assert drive["selectionMode"] == "all"
    np.testing.assert_allclose(drive["injectionRateSuSp"]["U"][0], [G, 0, 0])


def test_friction_velocity_sets_the_gradient_through_the_depth(tmp_path):
    u_tau = 0.003
    closed = fv_options(tmp_path / "a", scene_of(flow={"drive": {"kind": "friction_velocity", "friction_velocity": u_tau}}))
    opened = fv_options(tmp_path / "b", scene_of(flow={"drive": {"kind": "friction_velocity", "friction_velocity": u_tau}},
                                                 boundaries={"zmax": "slip"}))
    # G = u_tau^2 / d: d the half-height between walls, the depth under a lid (REFERENCE.md section 7)
    assert closed["drive"]["injectionRateSuSp"]["U"][0][0] == pytest.approx(u_tau**2 / (H / 2))
    assert opened["drive"]["injectionRateSuSp"]["U"][0][0] == pytest.approx(u_tau**2 / H)


def test_bulk_velocity_is_mean_velocity_force(tmp_path):
    drive = fv_options(tmp_path, scene_of(flow={"drive": {"kind": "bulk_velocity", "velocity": 0.002}}))["drive"]
    assert drive["type"] == "meanVelocityForce" and drive["fields"] == ["U"]
    np.testing.assert_allclose(drive["Ubar"], [0.002, 0, 0])


@pytest.mark.parametrize("model, delta, fields", [
    ("WALE", "vanDriest", ["0/nut"]),
    ("Smagorinsky", "vanDriest", ["0/nut"]),
    ("dynamicKEqn", "cubeRootVol", ["0/nut", "0/k"]),
])
def test_les_models_render(tmp_path, model, delta, fields):
    scene = scene_of(solver={"turbulence": "les", "les": {"model": model, "delta": delta}})
    case = render(tmp_path, scene)
    les = FoamFile(case / "constant/turbulenceProperties").as_dict()
    assert les["simulationType"] == "LES" and les["LES"]["LESModel"] == model and les["LES"]["delta"] == delta
    for field in fields:
        patches = FoamFieldFile(case / field).boundary_field
        assert patches["xmin"]["type"] == "cyclic"
    assert (case / "0/k").exists() == ("0/k" in fields)
    schemes = FoamFile(case / "system/fvSchemes").as_dict()
    # central convection without spheres (channel395's; linearUpwind relaminarised the channel)
    assert list(schemes["divSchemes"]["div(phi,U)"]) == ["Gauss", "linear"]


def test_average_from_writes_field_average(tmp_path):
    scene = scene_of(run={"end_time": 3.0, "time_step": 0.05, "average_from": 1.5})
    functions = FoamFile(render(tmp_path, scene) / "system/controlDict").as_dict()["functions"]
    assert functions["fieldAverage"]["timeStart"] == 1.5
    assert set(functions) >= {"wallShearStress", "wallShear_zmin", "wallShear_zmax"}


# --------------------------------------------------------------------------- mesh and start


@pytest.mark.parametrize("walls", [(True, True), (True, False), (False, True)])
def test_stretched_axis(walls):
    axis = stretched_axis(0.0, 2.0, 24, 10.0, *walls)
    sizes = axis.cell_sizes
    assert sizes.sum() == pytest.approx(2.0, rel=1e-12) and len(sizes) == 24
    assert sizes.max() / sizes.min() == pytest.approx(10.0, rel=1e-9)
    smallest_at = {0 if walls[0] else None, 23 if walls[1] else None} - {None}
    assert set(np.flatnonzero(np.isclose(sizes, sizes.min()))) == smallest_at
    np.testing.assert_allclose(axis.nodes()[[0, -1]], [0.0, 2.0])


def turbulent(**extra):
    initial = {"kind": "turbulent", "bulk_velocity": 0.002, "amplitude": 0.3, "seed": 7, **extra}
    return scene_of(flow={"drive": {"kind": "pressure_gradient", "gradient": G}, "initial": initial},
                    mesh={"cells": [16, 12, 20]})


def envelope_peak(scene, derived) -> float:
    """max over the cell centres of (y+/40) exp(-0.00055 y+^2 + 1/2), y the distance to a wall."""
    z = cell_centres(derived)[2]
    y_plus = np.minimum(z, H - z) * friction_velocity_estimate(scene) / NU
    return float(((y_plus / 40) * np.exp(-0.00055 * y_plus**2 + 0.5)).max())


def test_turbulent_start_is_divergence_free_seeded_and_zero_at_walls():
    # one mode per axis: 16 and 12 cells per wavelength, so central differences see the
    # divergence to a few per cent (at 4 cells per wavelength they would not)
    scene = turbulent(modes=1)
    derived = derive(scene)
    u = initial_velocity(scene, derived)
    nx, ny, nz = derived.cells_per_axis
    grid = u.reshape(nz, ny, nx, 3)
    assert initial_velocity(scene, derived).tobytes() == u.tobytes()  # reproducible
    other = initial_velocity(turbulent(modes=1, seed=8), derive(turbulent(modes=1, seed=8)))
    assert np.abs(other - u).max() > 1e-4  # another seed, another field
    mean = initial_velocity(turbulent(modes=1, amplitude=0.0), derived)
    # the mean of the 1/7 law over the depth is the bulk velocity (to the midpoint rule's error)
    assert mean[:, 0].mean() == pytest.approx(0.002, rel=0.02) and not mean[:, 1:].any()
    # the near-wall streaks peak at amplitude x U_b x their envelope's peak; the random modes
    # at a quarter of amplitude x U_b
    walls = near_wall_structures(scene, derived, 0.002, friction_velocity_estimate(scene))
    # (to 2 %: the cosine across 12 cells peaks between two centres)
    assert np.abs(walls[:, 0]).max() == pytest.approx(0.3 * 0.002 * envelope_peak(scene, derived), rel=0.02)
    assert np.abs(u - mean - walls).max() == pytest.approx(0.25 * 0.3 * 0.002, rel=1e-12)
    fluctuation = grid - mean.reshape(grid.shape)
    # at the wall cells (dz/2 from it) the perturbation is small: g ~ (pi dz/2H)^2
    assert np.abs(fluctuation[[0, -1]]).max() < 0.05 * np.abs(fluctuation).max()
    # central differences of the periodic x, y and the interior z: divergence against |grad u|
    x, y, z = cell_centres(derived)
    dx, dy, dz = x[1] - x[0], y[1] - y[0], z[1] - z[0]
    div = ((np.roll(grid[..., 0], -1, 2) - np.roll(grid[..., 0], 1, 2)) / (2 * dx)
           + (np.roll(grid[..., 1], -1, 1) - np.roll(grid[..., 1], 1, 1)) / (2 * dy))[1:-1]
    div += (grid[2:, ..., 2] - grid[:-2, ..., 2]) / (2 * dz)
    scale = np.abs((np.roll(grid[..., 0], -1, 2) - np.roll(grid[..., 0], 1, 2)) / (2 * dx)).max()
    assert np.abs(div).max() < 0.1 * scale  # truncation error of a few modes on 12-20 cells


def test_wall_units_and_the_dns_warning():
    # Re_tau 180 on 32 cells over 4 delta: dx+ 22.5, a DNS would need <= 12
    scene = load_scene("channel-les", ["solver.turbulence=laminar"])
    units = wall_units(scene, derive(scene))
    assert units.re_tau == pytest.approx(180) and units.dx_plus == pytest.approx(22.5)
    assert units.span_plus == pytest.approx(11.25) and 1.0 < units.wall_plus < 1.6
    assert any(text.startswith("dx+") for text in units.unresolved())
    result = subprocess.run([ENTRAIN, "check", "channel-les",
                             "--set", "solver.turbulence=laminar"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and "not resolved as a DNS" in result.stdout
    assert "wall units" in result.stdout and "dx+ 22.5" in result.stdout


# --------------------------------------------------------------------------- real runs


def velocity_profile(run_dir: Path, nz: int) -> np.ndarray:
    times = sorted((p for p in (run_dir / "case").iterdir() if p.name.replace(".", "").isdigit()),
                   key=lambda p: float(p.name))
    u = np.asarray(FoamFieldFile(times[-1] / "U").internal_field)
    return u.reshape(nz, -1, 3)[..., 0].mean(axis=1)


@pytest.mark.system
@needs_openfoam
@pytest.mark.parametrize("top", ["wall", "slip"])
def test_poiseuille_and_half_poiseuille_match_the_exact_profile(tmp_path, top):
    """Laminar flow under a constant gradient G from rest, 3 s = 7 viscous times H^2/(pi^2 nu):
    plane Poiseuille u = G z (H - z) / (2 nu) between walls, the half-Poiseuille
    u = G z (2H - z) / (2 nu) of an open channel of depth H (the closed channel of twice the
    depth, cut at its centre). Reference: the exact profiles; tolerance 1 % of the peak (the
    second-order wall gradient on 20 cells and the undecayed transient, e^-7 at most, are
    below 0.5 %)."""
    scene = scene_of(boundaries={"zmax": top}, **({} if top == "wall" else {"run": {"end_time": 12.0, "time_step": 0.08}}))
    summary = run_scene(scene, tmp_path / "run", progress=False)
    assert summary["status"] == "completed", summary.get("reason")
    z = (np.arange(20) + 0.5) * (H / 20)
    exact = G * z * (H - z) / (2 * NU) if top == "wall" else G * z * (2 * H - z) / (2 * NU)
    u = velocity_profile(tmp_path / "run", 20)
    assert np.abs(u - exact).max() < 0.01 * exact.max()
    # the drive's report: u_tau = sqrt(G d), d = H/2 (closed) or H (open), realised by the wall shear
    drive = summary["drive"]
    depth = H / 2 if top == "wall" else H
    assert drive["gradient_applied"] == G
    assert drive["friction_velocity_expected"] == pytest.approx(math.sqrt(G * depth))
    assert drive["friction_velocity_realised"] == pytest.approx(math.sqrt(G * depth), rel=0.01)
    saved = json.loads((tmp_path / "run/summary.json").read_text())
    assert saved["drive"] == drive


@pytest.mark.system
@needs_openfoam
def test_bulk_velocity_drive_holds_the_bulk_and_reports_its_gradient(tmp_path):
    """meanVelocityForce at U_b = 2 mm/s between walls: the laminar gradient it must apply at
    steady state is 3 nu U_b / (H/2)^2 (plane Poiseuille); within 2 % after 7 viscous times."""
    ub = 0.002
    scene = scene_of(flow={"drive": {"kind": "bulk_velocity", "velocity": ub}})
    summary = run_scene(scene, tmp_path / "run", progress=False)
    assert summary["status"] == "completed", summary.get("reason")
    u = velocity_profile(tmp_path / "run", 20)
    assert u.mean() == pytest.approx(ub, rel=1e-3)
    assert summary["drive"]["gradient_last"] == pytest.approx(3 * NU * ub / (H / 2) ** 2, rel=0.02)


@pytest.mark.system
@needs_openfoam
@pytest.mark.parametrize("model, delta", [("WALE", "vanDriest"), ("Smagorinsky", "vanDriest"),
                                          ("dynamicKEqn", "cubeRootVol")])
def test_each_les_model_runs_a_turbulent_start(tmp_path, model, delta):
    scene = load_scene("channel-les", [f"solver.les.model={model}", f"solver.les.delta={delta}",
                                       "mesh.cells=[8, 8, 12]", "mesh.wall_stretching=4", "run.end_time=0.2",
                                       "run.average_from=0.1", "run.write_interval=0.1"])
    summary = run_scene(scene, tmp_path / "run", progress=False)
    assert summary["status"] == "completed", summary.get("reason")
    log = (tmp_path / "run/logs/pimpleFoam.log").read_text()
    assert f"Selecting LES turbulence model {model}" in log and f"Selecting LES delta type {delta}" in log
    assert (tmp_path / "run/case/0.2/UMean").is_file() and (tmp_path / "run/case/0.2/nut").is_file()


@pytest.mark.system
@needs_openfoam
def test_block_mesh_numbers_cells_as_the_turbulent_start_assumes(tmp_path):
    """The start's cell order (x fastest, then y, then z) against OpenFOAM's own cell centres."""
    scene = turbulent(modes=2)
    derived = derive(scene)
    case = render(tmp_path, scene)
    env = openfoam_env()
    for command in (["blockMesh"], ["postProcess", "-func", "writeCellCentres", "-time", "0"]):
        result = subprocess.run(command, cwd=case, env=env, capture_output=True, text=True, timeout=120)
        assert result.returncode == 0, result.stdout[-2000:]
    centres = np.asarray(FoamFieldFile(case / "0/C").internal_field)
    x, y, z = cell_centres(derived)
    expected = np.stack(np.meshgrid(x, y, z, indexing="ij"), axis=-1).transpose(2, 1, 0, 3).reshape(-1, 3)
    np.testing.assert_allclose(centres, expected, rtol=0, atol=1e-12)


@pytest.mark.system
@needs_openfoam
def test_a_start_mapped_from_an_earlier_run(tmp_path):
    first = scene_of(run={"end_time": 1.0, "time_step": 0.05})
    assert run_scene(first, tmp_path / "first", progress=False)["status"] == "completed"
    raw = channel(mesh={"cells": [2, 2, 10]}, run={"end_time": 0.05, "time_step": 0.05})
    raw["flow"]["initial"] = {"kind": "map", "run": str(tmp_path / "first")}
    summary = run_scene(validate_scene(raw), tmp_path / "second", progress=False)
    assert summary["status"] == "completed", summary.get("reason")
    mapped = np.asarray(FoamFieldFile(tmp_path / "second/case/0/U").internal_field).reshape(10, 4, 3)[..., 0].mean(axis=1)
    source = velocity_profile(tmp_path / "first", 20)
    # each coarse cell centre lies between two fine ones: the mapped value is near their mean
    np.testing.assert_allclose(mapped, 0.5 * (source[0::2] + source[1::2]), rtol=0.05)


def test_time_scheme_is_backward_without_spheres_and_euler_with_them(tmp_path):
    schemes = FoamFile(render(tmp_path / "a", scene_of()) / "system/fvSchemes").as_dict()
    assert schemes["ddtSchemes"]["default"] == "backward"
    sphere = {"defaults": {"diameter": 0.002, "density": 2650, "motion": {"kind": "fixed"}},
              "spheres": [{"position": [0.002, 0.002, 0.002]}]}
    raw = channel(particles=sphere, **{"domain__periodic": [True, True, True], "domain__max": [0.004, 0.004, 0.004],
                                       "mesh": {"cells": [16, 16, 16]}})
    schemes = FoamFile(render(tmp_path / "b", validate_scene(raw)) / "system/fvSchemes").as_dict()
    assert schemes["ddtSchemes"]["default"] == "Euler"
    raw["solver"] = {"time_scheme": "backward"}
    with pytest.raises(SceneError, match=r"^solver.time_scheme: got backward; accepted: auto or Euler"):
        validate_scene(raw)
