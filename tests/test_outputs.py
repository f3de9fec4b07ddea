"""Unit tests of workflow/outputs.py (particles.h5, the .vtp/.pvd series, summary.json)
and workflow/metrics.py (the drag coefficient against its closed form)."""

import json
import math
import shutil
import xml.etree.ElementTree as ElementTree
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

from workflow.exchange import HydroForces, ParticleStates
from workflow import metrics
from workflow.scene import ParticleArrays
from workflow.outputs import (
    UNITS, ParticleHistory, ParticleSeries, load_tail, write_summary, written_rows,
)


def particle(pid, radius, density, fixed):
    return SimpleNamespace(
        id=pid, radius=radius, diameter=2 * radius, density=density, fixed=fixed,
        position=np.zeros(3), motion=SimpleNamespace(kind="fixed" if fixed else "constant"),
    )


# The same two spheres as arrays, what ParticleHistory reads.
PARTICLES = ParticleArrays.of(np.zeros((2, 3)), [0.01, 0.004], [2650.0, 1050.0], fixed=[True, False], id=[4, 9])


def make_scene(inflow=0.1, reference=None):
    particles = [particle(4, 0.005, 2650.0, True), particle(9, 0.002, 1050.0, False)]
    return SimpleNamespace(
        name="outputs-test",
        fluid=SimpleNamespace(density=1000.0, kinematic_viscosity=1e-6),
        flow=SimpleNamespace(inflow_velocity=inflow),
        reference=reference,
        particle_list=lambda: particles,
        to_yaml=lambda: "name: outputs-test\n",
    )


def states_at(step: int) -> ParticleStates:
    return ParticleStates(
        id=[4, 9], flags=[1, 0], radius=[0.005, 0.002],
        position=[[0, 0, 0], [0.001 * step, 0, 0]],
        velocity=[[0, 0, 0], [0.001, 0, 0]],
        angular_velocity=np.zeros((2, 3)),
    )


def forces_at(step: int) -> HydroForces:
    return HydroForces(
        id=[4, 9], force=[[step, 0, 0], [0, step, 0]], torque=np.zeros((2, 3)),
        slip_rms=[1e-4, 2e-4], probe_velocity=[[0.1 * step, 0, -0.01], [np.nan] * 3],
    )


def test_particles_h5_layout_units_and_attributes(tmp_path):
    path = tmp_path / "particles.h5"
    with ParticleHistory(path, make_scene(), PARTICLES) as history:
        for step in (1, 2, 3):
            history.append(step, step * 0.5e-3, states_at(step), forces_at(step))
            # what is on disk after every step is a readable file (as if the run died now)
            snapshot = shutil.copy(path, tmp_path / "snapshot.h5")
            with h5py.File(snapshot, "r") as reader:
                assert written_rows(reader) == step  # grown in blocks: tests/test_many_outputs.py
                np.testing.assert_array_equal(reader["particles/hydro_force"][step - 1], forces_at(step).force)

    with h5py.File(path, "r") as h5:
        np.testing.assert_array_equal(h5["step"][:], [1, 2, 3])
        np.testing.assert_allclose(h5["time"][:], [0.5e-3, 1e-3, 1.5e-3])
        np.testing.assert_array_equal(h5["particles/id"][:], [4, 9])
        np.testing.assert_array_equal(h5["particles/radius"][:], [0.005, 0.002])
        np.testing.assert_array_equal(h5["particles/density"][:], [2650.0, 1050.0])
        np.testing.assert_array_equal(h5["particles/fixed"][:], [True, False])
        for name in ("position", "velocity", "angular_velocity", "hydro_force", "hydro_torque", "probe_velocity"):
            dataset = h5[f"particles/{name}"]
            assert dataset.shape == (3, 2, 3) and dataset.maxshape == (None, 2, 3)
            assert dataset.chunks is not None
        assert h5["particles/slip_rms"].shape == (3, 2)
        np.testing.assert_array_equal(h5["particles/hydro_force"][2], [[3, 0, 0], [0, 3, 0]])
        np.testing.assert_array_equal(h5["particles/position"][1, 1], [0.002, 0, 0])
        np.testing.assert_array_equal(h5["particles/probe_velocity"][2, 0], [0.1 * 3, 0, -0.01])
        assert np.isnan(h5["particles/probe_velocity"][:, 1]).all()  # not sampled: NaN, kept as such
        assert h5["particles/probe_velocity"].attrs["units"] == "m/s"
        units = json.loads(h5.attrs["units"])
        assert units == UNITS
        for name, unit in units.items():
            assert h5[name].attrs["units"] == unit
        assert h5.attrs["scene"] == "name: outputs-test\n"
        software = json.loads(h5.attrs["software"])
        assert set(software) >= {"entrain", "openfoam", "h5py", "numpy", "python"}
        assert software["openfoam"] == "v1912"


def test_append_refuses_the_wrong_particle_count(tmp_path):
    with ParticleHistory(tmp_path / "p.h5", make_scene(), PARTICLES) as history:
        one = ParticleStates([4], [1], [0.005], np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)))
        with pytest.raises(ValueError, match="for 2 particles"):
            history.append(1, 1e-3, one, HydroForces.zeros([4]))


def _history_killed_after_its_checkpoint(tmp_path, checkpoint_row=6, rows=10):
    """particles.h5 of ``rows`` steps whose checkpoint was taken after ``checkpoint_row`` (its
    tail saved then), and its first ``checkpoint_row`` rows as written."""
    path, tail = tmp_path / "particles.h5", tmp_path / "particles-tail.npz"
    history = ParticleHistory(path, make_scene(), PARTICLES)
    for step in range(1, rows + 1):
        history.append(step, 0.01 * step, states_at(step), forces_at(step))
        if step == checkpoint_row:
            history.save_tail(tail)
    written = {name: history._file[name][:checkpoint_row] for name in (
        "time", "step", "particles/position", "particles/hydro_force", "particles/slip_rms")}
    history.close()
    # the tail as a resume reads it, judged (outputs.load_tail)
    return path, load_tail(tail, checkpoint_row, PARTICLES.count, checkpoint_row, 0.01 * checkpoint_row), written


def damage_chunk(path, name, row):
    """Overwrite the stored bytes of the chunk of dataset ``name`` that holds ``row``."""
    with h5py.File(path, "r") as h5:
        dataset = h5[name]
        index = (row // dataset.chunks[0],) + (0,) * (dataset.ndim - 1)
        info = dataset.id.get_chunk_info_by_coord(tuple(i * c for i, c in zip(index, dataset.chunks)))
        offset, size = info.byte_offset, info.size
    with open(path, "r+b") as f:
        f.seek(offset)
        f.write(b"\xff" * size)


def test_a_history_damaged_after_its_checkpoint_is_rebuilt_from_the_checkpoint(tmp_path):
    """A kill in the middle of a write can leave the open chunks unreadable (the scalar datasets'
    chunk holds rows 0-255, so rows before the checkpoint too): those rows come back from the
    checkpoint's tail, the earlier ones from the file, exactly, and the file then appends on."""
    path, tail, written = _history_killed_after_its_checkpoint(tmp_path)
    for name in ("time", "step", "particles/position", "particles/hydro_force"):
        damage_chunk(path, name, 5)  # rows 0-255 of the scalars, 4-7 of the vectors
    with h5py.File(path, "r") as h5, pytest.raises(OSError):
        h5["particles/position"][:]  # the damage is real: the chunk no longer decompresses
    assert ParticleHistory.rebuild(path, tail, make_scene(), PARTICLES) == 6
    with h5py.File(path, "r") as h5:
        assert written_rows(h5) == 6
        for name, rows in written.items():
            np.testing.assert_array_equal(h5[name][:], rows, err_msg=name)  # bit for bit
    assert not list(tmp_path.glob(".*rebuilt"))
    resumed = ParticleHistory.resume(path, 6, make_scene())
    resumed.append(7, 0.07, states_at(7), forces_at(7))
    resumed.close()
    with h5py.File(path, "r") as h5:
        assert list(h5["step"][:]) == [1, 2, 3, 4, 5, 6, 7]


def test_a_history_damaged_before_its_checkpoint_is_refused_in_one_line_and_kept(tmp_path):
    path, tail, _ = _history_killed_after_its_checkpoint(tmp_path)
    damage_chunk(path, "particles/velocity", 1)  # rows 0-3: before the tail, never rewritten
    before = path.read_bytes()
    with pytest.raises(ValueError) as error:
        ParticleHistory.rebuild(path, tail, make_scene(), PARTICLES)
    assert len(str(error.value).splitlines()) == 1
    assert str(error.value).startswith("particles.h5: its rows up to the checkpoint cannot be read (")
    assert path.read_bytes() == before and not list(tmp_path.glob(".*rebuilt"))


def test_vtp_series_and_pvd_collection(tmp_path):
    import pyvista

    series = ParticleSeries(tmp_path)
    assert ElementTree.parse(tmp_path / "particles.pvd").getroot().tag == "VTKFile"  # valid empty
    for step in (2, 4):
        series.write(step, step * 1e-3, states_at(step), forces_at(step))
    root = ElementTree.parse(tmp_path / "particles.pvd").getroot()
    assert root.get("type") == "Collection"
    datasets = list(root.iter("DataSet"))
    assert [(d.get("timestep"), d.get("file")) for d in datasets] == [
        ("0.002", "particles/particles_00000002.vtp"),
        ("0.004", "particles/particles_00000004.vtp"),
    ]
    cloud = pyvista.read(tmp_path / datasets[1].get("file"))
    assert cloud.n_points == 2
    np.testing.assert_array_equal(cloud.points[1], [0.004, 0, 0])
    np.testing.assert_array_equal(cloud.point_data["hydro_force"], [[4, 0, 0], [0, 4, 0]])
    for name in ("id", "radius", "diameter", "velocity", "angular_velocity", "hydro_torque"):
        assert name in cloud.point_data


def test_write_summary_is_json_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "summary.json"
    write_summary(path, {"status": "completed", "steps": np.int64(3), "value": np.float64(0.5)})
    assert json.loads(path.read_text()) == {"status": "completed", "steps": 3, "value": 0.5}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_drag_coefficient_of_a_fixed_sphere_is_mean_x_force_over_dynamic_pressure():
    # C_d = <F_x> / (½ ρ U² π R²), <·> over the last 10 % of the steps (ceil: 3 of 21)
    steps, radius, density, inflow = 21, 0.005, 1000.0, 0.1
    force_x = np.linspace(1.0, 3.0, steps) * 1e-4  # a transient decaying to the window
    history = {
        "time": np.arange(1, steps + 1) * 1e-3,
        "radius": np.array([radius]),
        "velocity": np.zeros((steps, 1, 3)),
        "hydro_force": np.stack([force_x, np.zeros(steps), np.zeros(steps)], axis=1)[:, None, :],
    }
    scene = SimpleNamespace(fluid=SimpleNamespace(density=density),
                            flow=SimpleNamespace(inflow_velocity=inflow))
    expected = force_x[-3:].mean() / (0.5 * density * inflow**2 * math.pi * radius**2)
    assert metrics.drag_coefficient(history, scene) == pytest.approx(expected, rel=1e-12)
    assert metrics.averaging_window(21) == slice(18, 21)
    assert metrics.averaging_window(5) == slice(4, 5)


def test_drag_coefficient_of_a_towed_sphere_uses_the_relative_velocity():
    # a sphere towed at −0.2 x̂ through still fluid feels the same drag as a fixed one in +0.2 x̂
    history = {
        "time": np.arange(1, 11) * 1e-3,
        "radius": np.array([0.01]),
        "velocity": np.tile([-0.2, 0.0, 0.0], (10, 1, 1)),
        "hydro_force": np.tile([0.05, 0.0, 0.0], (10, 1, 1)),
    }
    scene = SimpleNamespace(fluid=SimpleNamespace(density=1000.0),
                            flow=SimpleNamespace(inflow_velocity=None))
    expected = 0.05 / (0.5 * 1000.0 * 0.04 * math.pi * 1e-4)
    assert metrics.drag_coefficient(history, scene) == pytest.approx(expected, rel=1e-12)


def test_results_for_compares_with_the_reference(tmp_path):
    reference = SimpleNamespace(name="Clift", quantity="drag_coefficient", value=2.0, source="book")
    scene = make_scene(inflow=0.1, reference=reference)
    with ParticleHistory(tmp_path / "particles.h5", scene, PARTICLES) as history:
        for step in range(1, 11):
            history.append(step, step * 1e-3, states_at(step), forces_at(step))
    results = metrics.results_for(scene, tmp_path)
    value = metrics.drag_coefficient(tmp_path / "particles.h5", scene)
    assert results["quantity"] == "drag_coefficient"
    assert results["value"] == value
    assert results["reference"] == 2.0 and results["source"] == "book"
    assert results["relative_error"] == pytest.approx((value - 2.0) / 2.0)
    assert results["averaging_window"] == {"start_time": 0.01, "end_time": 0.01, "steps": 1}
    assert metrics.results_for(make_scene(), tmp_path) == {}
