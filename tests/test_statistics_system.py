"""System test of the statistics package on real pimpleFoam runs (tiny, seconds).

The fixed sphere at Re 20, coarse (6 cells per diameter) and short (0.05 s,
five written times), run twice: serial with ASCII fields, and on 2 ranks with
every file binary (controlDict writeFormat binary: mesh, cellProcAddressing,
U, alphaSolid), pimpleFoam started through $ENTRAIN_MPI_LAUNCHER. The reader
must get every cell, a profile that obeys continuity and a solid fraction
where the sphere is, and the same profiles both ways.
"""

import json

import numpy as np
import pytest

import workflow.case
from adapters.openfoam import OpenFOAMFluid
from workflow.cli import cli
from workflow.cluster import LAUNCHER_VARIABLE
from workflow.coupler import run_scene
from workflow.scene import derive, load_scene
from workflow.statistics import cell_geometry, height_layers, run_fluid_profiles

pytestmark = pytest.mark.system

_OVERRIDES = ["mesh.cells_per_diameter=6", "run.end_time=0.05", "run.write_interval=0.01",
              "run.decomposition=z"]
_INFLOW = 0.1  # fixed-sphere-re20's flow.inflow_velocity, m/s


def _run(run_dir, n_procs):
    scene = load_scene("fixed-sphere-re20", _OVERRIDES)
    derived = derive(scene)
    summary = run_scene(scene, run_dir, n_procs=n_procs, fluid=OpenFOAMFluid(scene, derived, n_procs),
                        progress=False, derived=derived)
    assert summary["status"] == "completed", summary.get("reason")
    return summary, scene, derived


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("stats")
    serial = _run(base / "serial", 1)
    with pytest.MonkeyPatch.context() as patch:
        render = workflow.case.render_case

        def binary(*args, **kwargs):
            files = render(*args, **kwargs)
            files["system/controlDict"]["writeFormat"] = "binary"
            return files

        patch.setattr(workflow.case, "render_case", binary)
        patch.setenv(LAUNCHER_VARIABLE, "mpirun -np {np} --oversubscribe")
        parallel = _run(base / "parallel", 2)
    return {"serial": (base / "serial", *serial), "parallel": (base / "parallel", *parallel)}


@pytest.mark.parametrize("which", ["serial", "parallel"])
def test_the_reader_gets_every_cell_and_a_sensible_profile(runs, which):
    run_dir, summary, scene, derived = runs[which]
    if which == "parallel":
        head = (run_dir / "case/processor1/0.05/U").read_bytes()[:1000]
        assert b"format      binary;" in head and (run_dir / "case/processor1").is_dir()
        assert "nProcs : 2" in (run_dir / "logs/pimpleFoam.log").read_text()
    profiles = run_fluid_profiles(run_dir)
    assert int(profiles.cells_per_layer.sum()) == summary["cells"] == derived.cells
    assert profiles.height.size == derived.cells_per_axis[2]
    assert (profiles.cells_per_layer == derived.cells_per_axis[0] * derived.cells_per_axis[1]).all()
    assert len(profiles.times) == 5 and profiles.times[-1] == pytest.approx(0.05)
    assert profiles.wall == pytest.approx(scene.domain.min[2], rel=1e-12)  # binary points: every digit
    geometry = cell_geometry(run_dir / "case", run_dir / "stats/mesh", run_dir / "logs")
    layer_volume = np.bincount(height_layers(geometry.centres[:, 2])[0], weights=geometry.volumes)
    # Continuity: the inlet's flux U A crosses every x-plane, so the volume mean of U_x is the
    # inflow velocity; the IBM's interior holds little momentum (U ~ 0 there), so the fluid-weighted
    # bulk velocity is U_in V / V_fluid. Tolerance 1e-4: the cell-centre velocities are not the
    # conservative face fluxes, and the interior is not quite at rest (measured 3.4e-6).
    fluid_volume = (profiles.fluid_fraction * layer_volume).sum()
    assert profiles.bulk_velocity == pytest.approx(_INFLOW * layer_volume.sum() / fluid_volume, rel=1e-4)
    # The solid lies where the sphere is: fluid fraction 1 in layers beyond its radius (and half a
    # cell), below 1 in the layers through it; the solid volume is the sphere's within 5 %
    # (measured -3.9 % at 6 cells per diameter: the library's alphaSolid, docs/outputs.md).
    centre, radius = derived.particles.position[0, 2], derived.particles.radius[0]
    reach = radius + 0.5 * derived.cell_size
    through = np.abs(profiles.height - centre) < radius - 0.5 * derived.cell_size
    beyond = np.abs(profiles.height - centre) > reach
    assert (profiles.fluid_fraction[beyond] == 1.0).all()
    assert (profiles.fluid_fraction[through] < 1.0).all() and through.sum() >= 4
    solid = ((1 - profiles.fluid_fraction) * layer_volume).sum()
    assert solid == pytest.approx(np.pi / 6 * (2 * radius) ** 3, rel=0.05)
    assert np.isfinite(profiles.mean_velocity).all() and np.isfinite(profiles.covariance).all()
    # far above and below the sphere the mean stream is the inflow's within 1 % (the sphere's
    # blockage speeds it up a little there: measured +4e-4)
    assert profiles.streamwise_velocity[[0, -1]] == pytest.approx([_INFLOW, _INFLOW], rel=0.01)


def test_serial_ascii_and_two_rank_binary_give_the_same_profiles(runs):
    serial = run_fluid_profiles(runs["serial"][0])
    parallel = run_fluid_profiles(runs["parallel"][0])
    # alphaSolid is geometry only: round-off (measured 4e-15)
    np.testing.assert_allclose(parallel.fluid_fraction, serial.fluid_fraction, rtol=0, atol=1e-12)
    # the flow differs by the solvers' tolerances across ranks (docs/accuracy.md: ~2e-4 of the
    # forces) and ASCII's 12 digits: measured 2.6e-7 of 0.1 m/s
    np.testing.assert_allclose(parallel.mean_velocity, serial.mean_velocity, rtol=0, atol=1e-4 * _INFLOW)


def test_entrain_stats_writes_its_files(runs, runner):
    run_dir = runs["parallel"][0]
    result = runner.invoke(cli, ["stats", str(run_dir), "--window", "0.02:", "--u-tau", "0.01"])
    assert result.exit_code == 0, result.stderr
    assert "U_b 0.1" in result.stdout
    record = json.loads((run_dir / "stats/stats.json").read_text())
    assert record["window"]["snapshots"] == 3 and record["window"]["start_time"] >= 0.02
    assert record["u_tau"]["used"] == 0.01 and record["u_tau"]["used_from"] == "given"
    assert record["cells"] == runs["parallel"][1]["cells"]
    lines = (run_dir / "stats/profiles.csv").read_text().splitlines()
    header = [line for line in lines if not line.startswith("#")]
    assert len(header) == 1 + record["layers"]
    assert (run_dir / "stats/profiles.png").stat().st_size > 10_000
