"""System test: OpenFOAM's fieldAverage keeps alphaSolidMean beside UMean when the scene has
spheres (the IBM library registers alphaSolid), and the running-mean profiles weigh the cells by
it (workflow/statistics/running_means.py). The fixed sphere at Re 20, coarse (6 cells per
diameter) and short (0.05 s, averaged from 0.02 s): about 2 s."""

from pathlib import Path

import numpy as np
import pytest

from adapters.openfoam import OpenFOAMFluid
from workflow.coupler import run_scene
from workflow.scene import derive, load_scene
from workflow.statistics import CaseFields, cell_geometry, height_layers, run_fluid_profiles, running_mean_profiles

pytestmark = pytest.mark.system

_INFLOW = 0.1  # fixed-sphere-re20's flow.inflow_velocity, m/s


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("means") / "run"
    scene = load_scene("fixed-sphere-re20", ["mesh.cells_per_diameter=6", "run.end_time=0.05",
                                             "run.write_interval=0.01", "run.average_from=0.02"])
    derived = derive(scene)
    summary = run_scene(scene, run, n_procs=1, fluid=OpenFOAMFluid(scene, derived, 1), progress=False,
                        derived=derived)
    assert summary["status"] == "completed", summary.get("reason")
    return run


def test_field_average_keeps_the_solid_fraction_and_the_means_count_the_fluid_only(run_dir):
    case = run_dir / "case"
    geometry = cell_geometry(case, run_dir / "stats" / "mesh", run_dir / "logs")
    fields = CaseFields(case, geometry.cells)
    last = list(fields.times)[-1]
    alpha_mean = fields.read(last, "alphaSolidMean", 1)
    assert alpha_mean is not None and alpha_mean.max() > 0.5  # the sphere's interior
    means = running_mean_profiles(case, run_dir / "stats-work", u_tau=0.01, nu=1e-6, fold=False)
    assert means.fluid_moments  # from the library's fluidU and fluidUU
    # a fixed sphere: the mean solid fraction is the instantaneous one to round-off (measured 1e-16)
    assert means.solid_change < 1e-12
    snapshots = run_fluid_profiles(run_dir)
    np.testing.assert_allclose(means.fluid_fraction, snapshots.fluid_fraction, rtol=0, atol=1e-12)
    # Continuity: the volume mean of U_x is the inflow's at every step, so the fluid-weighted bulk
    # velocity is U_in V / V_fluid (1.5e-4 above U_in here: the sphere's share of the box). Within
    # 5e-5 (measured 1.9e-5: the interior is not quite at rest early in the window); the unweighted
    # mean would be 1.5e-4 off.
    layer_volume = np.bincount(height_layers(geometry.centres[:, 2])[0], weights=geometry.volumes)
    fluid_volume = (snapshots.fluid_fraction * layer_volume).sum()
    expected = _INFLOW * layer_volume.sum() / fluid_volume
    assert expected / _INFLOW - 1 > 1e-4
    assert means.wall.bulk_plus * 0.01 == pytest.approx(expected, rel=5e-5)


def test_a_moving_sphere_s_fluid_moments_are_the_means_of_every_step_s_fluid_velocity(tmp_path):
    # moving-sphere (0.05 m/s along x, 12.5 ms steps), every step written, averaged from 0.035 s
    # (2.8 steps: fieldAverage samples the steps from 3 on). Its fluidUMean, fluidUUMean and
    # alphaSolidMean at the end must be the plain means, over the same steps as its own UMean, of
    # (1 - alphaSolid) U, (1 - alphaSolid) U U and alphaSolid at each cell as written (binary,
    # 17 digits): to round-off
    run = tmp_path / "run"
    scene = load_scene("moving-sphere", ["run.write_interval=0.0125", "run.average_from=0.035"])
    derived = derive(scene)
    summary = run_scene(scene, run, n_procs=1, fluid=OpenFOAMFluid(scene, derived, 1), progress=False,
                        derived=derived)
    assert summary["status"] == "completed", summary.get("reason")
    case = run / "case"
    geometry = cell_geometry(case, run / "stats" / "mesh", run / "logs")
    fields = CaseFields(case, geometry.cells)
    window = [name for name, t in fields.times.items() if t > 0.035]
    assert len(window) == 6
    u = np.stack([fields.read(name, "U", 3) for name in window])
    fluid = 1.0 - np.stack([fields.read(name, "alphaSolid", 1) for name in window])
    assert np.ptp(fluid, axis=0).max() > 0.5  # the sphere moved through cells
    last = window[-1]
    scale = np.abs(u).max()
    # the window is fieldAverage's own: UMean is the mean of U over it
    np.testing.assert_allclose(fields.read(last, "UMean", 3), u.mean(axis=0), rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(fields.read(last, "fluidUMean", 3), (fluid[..., None] * u).mean(axis=0),
                               rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(fields.read(last, "fluidUUMean", 6)[:, 2],  # xz
                               (fluid * u[..., 0] * u[..., 2]).mean(axis=0), rtol=0, atol=1e-12 * scale**2)
    np.testing.assert_allclose(fields.read(last, "alphaSolidMean", 1), (1.0 - fluid).mean(axis=0),
                               rtol=0, atol=1e-12)
    means = running_mean_profiles(case, run / "stats-work", u_tau=0.01, nu=1e-6, fold=False)
    assert means.fluid_moments and means.solid_change > 0.5
    # The profiles from the running means (entrain stats --means running) are the snapshots' double
    # averages over the same steps (every step written here): the layer means, the total covariance and
    # its dispersive part, the fluid fraction, to round-off (reference: the identities of
    # workflow/statistics/running_means.py's doc; 1e-9 of the scale)
    from workflow.run_record import RunRecord
    from workflow.statistics import parse_window, running_fluid_profiles

    record = RunRecord.open(run, require=("case",))
    running = running_fluid_profiles(record)
    snapshots = run_fluid_profiles(record, parse_window("0.0351:"))
    assert len(snapshots.times) == 6 and running.means == "running" and running.averaging_start == 0.035
    np.testing.assert_allclose(running.mean_velocity, snapshots.mean_velocity, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(running.covariance, snapshots.covariance, rtol=0, atol=1e-9 * scale**2)
    np.testing.assert_allclose(running.dispersive_covariance, snapshots.dispersive_covariance, rtol=0,
                               atol=1e-9 * scale**2)
    assert np.abs(snapshots.dispersive_covariance).max() > 1e-3 * scale**2  # the sphere makes a form stress
    np.testing.assert_allclose(running.fluid_fraction, snapshots.fluid_fraction, rtol=0, atol=1e-12)
