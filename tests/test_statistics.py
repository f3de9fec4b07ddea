"""Unit tests of workflow.statistics on synthetic fields with known answers.

A structured mesh (graded across z) carries a known mean profile and known
fluctuations, built so that their plane mean is exactly zero in every layer:
the averages, rms and covariances must come back to round-off.
"""

import gzip
import json
import shutil

import numpy as np
import pytest
from foamlib import FoamFieldFile, FoamFile

from workflow.statistics import (
    BULK_VELOCITY_PLUS,
    CaseFields,
    CellGeometry,
    ProfileAccumulator,
    channel_reference,
    compare_with_reference,
    friction_velocity,
    height_layers,
    in_wall_units,
    parse_window,
    plane_time_average,
)
from workflow.statistics.wall_units import WallProfiles

ROUND_OFF = 1e-12


def structured_mesh(nx=8, ny=6, nz=10, lengths=(2.0, 1.0, 1.0), growth=1.15):
    """Cell centres and volumes of a box graded geometrically across z (index order x fastest)."""
    edges_x = np.linspace(0, lengths[0], nx + 1)
    edges_y = np.linspace(0, lengths[1], ny + 1)
    widths = growth ** np.arange(nz)
    edges_z = np.concatenate([[0], np.cumsum(widths)]) * lengths[2] / widths.sum()
    cx, cy, cz = (0.5 * (e[1:] + e[:-1]) for e in (edges_x, edges_y, edges_z))
    dx, dy, dz = (np.diff(e) for e in (edges_x, edges_y, edges_z))
    z, y, x = np.meshgrid(cz, cy, cx, indexing="ij")
    vz, vy, vx = np.meshgrid(dz, dy, dx, indexing="ij")
    centres = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    return CellGeometry(centres=centres, volumes=(vx * vy * vz).ravel()), (nx, ny, nz), cz


def test_layers_of_a_graded_mesh_are_found_exactly_with_round_off_in_the_centres():
    geometry, (nx, ny, nz), cz = structured_mesh()
    noisy = geometry.centres[:, 2] * (1 + 1e-15 * np.random.default_rng(1).standard_normal(geometry.cells))
    layer, heights = height_layers(noisy)
    assert heights.size == nz
    np.testing.assert_allclose(heights, cz, rtol=ROUND_OFF)
    assert (np.bincount(layer) == nx * ny).all()


def _signs(shape, axis):
    """+1/-1 alternating along one index: zero sum over every layer of an even count."""
    nz, ny, nx = shape
    k = np.indices((nz, ny, nx))[axis]
    return np.where(k % 2 == 0, 1.0, -1.0).ravel()


def test_mean_rms_and_covariances_come_back_to_round_off():
    geometry, (nx, ny, nz), cz = structured_mesh()
    z = geometry.centres[:, 2]
    mean = 3.0 + 10.0 * z * (2 - z)            # a large mean beside small fluctuations
    amp_u, amp_v, amp_w = 0.1 * (1 + z), 0.05 + 0 * z, 0.02 * (2 - z)
    along_x = _signs((nz, ny, nx), 2)          # alternates with x
    along_y = _signs((nz, ny, nx), 1)          # alternates with y: orthogonal to along_x in every layer
    deltas = np.array([0.01, -0.02, 0.03, -0.02])   # a time-varying mean, zero time mean
    snapshots = []
    for s, delta in enumerate(deltas):
        sign = 1.0 if s % 2 == 0 else -1.0     # fluctuations flip in time as well
        u = mean * (1 + delta) + sign * amp_u * along_x
        v = amp_v * along_y
        w = sign * amp_w * along_x
        snapshots.append((np.column_stack([u, v, w]), None))
    profiles = plane_time_average(snapshots, geometry, nu=1e-3, wall=0.0, times=range(4))
    layer_mean = 3.0 + 10.0 * cz * (2 - cz)
    np.testing.assert_allclose(profiles.mean_velocity[:, 0], layer_mean, rtol=ROUND_OFF)
    np.testing.assert_allclose(profiles.mean_velocity[:, 1:], 0, atol=ROUND_OFF)
    a_u, a_w = 0.1 * (1 + cz), 0.02 * (2 - cz)
    # <u'u'> = a_u^2 + U^2 <delta^2>: the plane fluctuation plus the time-varying mean
    expected_uu = a_u**2 + layer_mean**2 * np.mean(deltas**2)
    np.testing.assert_allclose(profiles.covariance[:, 0, 0], expected_uu, rtol=1e-11)
    np.testing.assert_allclose(profiles.rms_velocity[:, 1], 0.05, rtol=1e-11)
    np.testing.assert_allclose(profiles.rms_velocity[:, 2], a_w, rtol=1e-11)
    # u' and w' move together (same signs): <u'w'> = a_u a_w; v' is orthogonal to both
    np.testing.assert_allclose(profiles.reynolds_shear_stress, a_u * a_w, rtol=1e-11)
    np.testing.assert_allclose(profiles.covariance[:, 0, 1], 0, atol=1e-14)
    np.testing.assert_allclose(profiles.covariance, profiles.covariance.transpose(0, 2, 1), atol=0)
    assert profiles.fluid_fraction == pytest.approx(np.ones(nz), abs=ROUND_OFF)
    # viscous stress: nu dU/dz = nu 10 (2 - 2z), exact for a parabola (second-order differences)
    np.testing.assert_allclose(profiles.viscous_shear_stress, 1e-3 * 10 * (2 - 2 * cz), rtol=1e-9)
    # bulk: volume-weighted mean of the layer means
    layer_volume = np.bincount(height_layers(z)[0], weights=geometry.volumes)
    assert profiles.bulk_velocity == pytest.approx((layer_mean * layer_volume).sum() / layer_volume.sum(), rel=ROUND_OFF)


def test_solid_cells_do_not_count_and_partly_solid_cells_count_by_their_fluid():
    geometry, (nx, ny, nz), cz = structured_mesh(nx=4, ny=2, nz=3, growth=1.0)
    velocity = np.zeros((geometry.cells, 3))
    solid = np.zeros(geometry.cells)
    layer = height_layers(geometry.centres[:, 2])[0]
    in_layer = np.flatnonzero(layer == 1)      # 8 cells of equal volume
    velocity[in_layer, 0] = [1, 1, 1, 1, 4, 4, 1000, 1000]
    solid[in_layer] = [0, 0, 0, 0, 0.5, 0.5, 1.0, 1.0]
    profiles = plane_time_average([(velocity, solid)], geometry, nu=1e-6, wall=0.0)
    # weights 1,1,1,1,0.5,0.5,0,0: mean (4 * 1 + 2 * 0.5 * 4) / 5 = 1.6
    assert profiles.mean_velocity[1, 0] == pytest.approx(1.6, rel=ROUND_OFF)
    # variance (4 * 0.6^2 + 1 * 2.4^2) / 5 = 1.44
    assert profiles.covariance[1, 0, 0] == pytest.approx(1.44, rel=ROUND_OFF)
    assert profiles.fluid_fraction[1] == pytest.approx(5 / 8, rel=ROUND_OFF)
    assert profiles.fluid_fraction[0] == profiles.fluid_fraction[2] == 1.0
    # an alphaSolid above 1 (overlapping spheres summed) counts as no fluid, never as negative fluid
    solid[in_layer[0]] = 1.7
    again = plane_time_average([(velocity, solid)], geometry, nu=1e-6, wall=0.0)
    assert again.fluid_fraction[1] == pytest.approx(4 / 8, rel=ROUND_OFF)


def test_the_axis_is_an_argument():
    geometry, (nx, ny, nz), cz = structured_mesh(nx=6, ny=8, nz=4, growth=1.0)
    y = geometry.centres[:, 1]
    velocity = np.column_stack([y**2, np.zeros_like(y), np.zeros_like(y)])
    accumulator = ProfileAccumulator(geometry, axis="y", streamwise="x")
    accumulator.add(velocity)
    profiles = accumulator.result(nu=1.0, wall=0.0)
    assert profiles.height.size == 8
    np.testing.assert_allclose(profiles.streamwise_velocity, profiles.height**2, rtol=ROUND_OFF)
    with pytest.raises(ValueError, match="^streamwise: got 'y'; accepted"):
        ProfileAccumulator(geometry, axis="y", streamwise="y")
    with pytest.raises(ValueError, match="^axis: got 'w'; accepted: x, y or z"):
        ProfileAccumulator(geometry, axis="w")


def test_friction_velocity_of_a_laminar_channel_is_exact():
    # Plane Poiseuille flow between walls at z = 0 and 2h under a kinematic
    # gradient G, as a finite-volume solver has it on N uniform layers of
    # thickness dz: U = G/(2 nu) z (2h - z) + G dz^2 / (8 nu) (derived in
    # tests/test_statistics_channel.py, checked there against pimpleFoam).
    # tau_w = G h, u_tau = sqrt(G h) exactly: nu U_1 / (dz / 2) is the wall
    # flux the discrete balance holds, and the total stress nu dU/dz =
    # G (h - z) is linear (the line extrapolated to z = 0), both to round-off.
    geometry, (nx, ny, nz), cz = structured_mesh(nx=2, ny=2, nz=20, growth=1.0, lengths=(1.0, 1.0, 2.0))
    g, nu, h, dz = 0.5, 1e-3, 1.0, 0.1
    z = geometry.centres[:, 2]
    velocity = np.column_stack([g / (2 * nu) * z * (2 * h - z) + g * dz**2 / (8 * nu), 0 * z, 0 * z])
    profiles = plane_time_average([(velocity, None)], geometry, nu=nu, wall=0.0)
    estimate = friction_velocity(profiles)
    assert estimate.wall_shear == pytest.approx(np.sqrt(g * h), rel=1e-10)
    assert estimate.total_stress == pytest.approx(np.sqrt(g * h), rel=1e-10)
    wall = in_wall_units(profiles)
    np.testing.assert_allclose(wall.y_plus, cz * np.sqrt(g * h) / nu, rtol=1e-10)
    np.testing.assert_allclose(wall.total_stress_plus, (h - cz) / h, rtol=1e-8, atol=1e-12)
    with pytest.raises(ValueError, match="^u_tau: got"):
        in_wall_units(profiles, u_tau=-1.0)


def _reference_as_ours(scale=1.0):
    reference = channel_reference()
    keep = slice(1, None)  # y+ > 0
    return WallProfiles(
        u_tau=1.0, y_plus=reference.y_plus[keep], u_plus=scale * reference.u_plus[keep],
        rms_plus=reference.rms_plus[keep], uv_plus=reference.uv_plus[keep],
        total_stress_plus=np.zeros(reference.y_plus.size - 1), bulk_plus=15.0,
    )


def test_the_reference_against_itself_has_no_error_and_a_scaled_profile_its_scale():
    exact = compare_with_reference(_reference_as_ours())
    assert exact["u_plus"]["max_relative_error"] == 0.0
    assert exact["rms_plus"]["u"]["max"] == 0.0 and exact["rms_plus"]["uv"]["max"] == 0.0
    assert exact["u_plus"]["layers"] == int((channel_reference().y_plus > 5).sum())
    assert exact["bulk_plus"]["relative_error"] == pytest.approx((15.0 - 15.69) / 15.69, rel=ROUND_OFF)
    assert BULK_VELOCITY_PLUS == 15.69  # Lee & Moser 2015, Re_tau 182 (REFERENCE.md §7)
    near_wall = compare_with_reference(_reference_as_ours(), y_plus_max=0.3 * 178.12)  # an open channel's range
    assert near_wall["y_plus_range"][1] == pytest.approx(53.436)
    assert near_wall["layers"] == int((channel_reference().y_plus[1:] <= 0.3 * 178.12).sum()) < exact["layers"]
    high = compare_with_reference(_reference_as_ours(scale=1.02))
    assert high["u_plus"]["max_relative_error"] == pytest.approx(0.02, rel=1e-9)
    assert high["u_plus"]["mean_relative_error"] == pytest.approx(0.02, rel=1e-9)


def test_the_reference_profile_is_moser_kim_mansour_at_re_tau_178():
    reference = channel_reference()
    # REFERENCE.md §7: u_rms+ peak 2.66 at y+ ~ 15; the centreline at y+ 178.12
    peak = np.argmax(reference.rms_plus[:, 0])
    assert reference.rms_plus[peak, 0] == pytest.approx(2.66, abs=0.01)
    assert 12 < reference.y_plus[peak] < 18
    assert reference.y_plus[-1] == pytest.approx(178.12)


def _write_field(path, values, binary, cls):
    path.parent.mkdir(parents=True, exist_ok=True)
    with FoamFieldFile(path) as field:
        field["FoamFile"] = {"version": 2.0, "format": "binary" if binary else "ascii",
                             "class": cls, "object": path.name}
        field["dimensions"] = FoamFieldFile.DimensionSet(length=1, time=-1)
        field.internal_field = values
        field.boundary_field = {}


@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
def test_a_two_rank_decomposed_case_reads_in_the_whole_mesh_order(tmp_path, binary):
    cells = 10
    whole_u = np.arange(cells * 3, dtype=float).reshape(cells, 3) + 0.25
    whole_alpha = np.linspace(0, 0.9, cells)
    ranks = [np.array([7, 0, 3, 9, 4]), np.array([1, 8, 2, 6, 5])]   # each rank's cells, scattered
    case = tmp_path / "case"
    for rank, cell_ids in enumerate(ranks):
        processor = case / f"processor{rank}"
        (processor / "constant" / "polyMesh").mkdir(parents=True)
        with FoamFile(processor / "constant" / "polyMesh" / "cellProcAddressing") as addressing:
            addressing[None] = cell_ids.astype(np.int32)
        for time in ("0", "0.5"):
            _write_field(processor / time / "U", whole_u[cell_ids] * float(time != "0"), binary, "volVectorField")
        _write_field(processor / "0.5" / "alphaSolid", whole_alpha[cell_ids], binary, "volScalarField")
    _write_field(case / "1" / "U", 2 * whole_u, binary, "volVectorField")  # a reconstructed time beside them
    with open(case / "1" / "U", "rb") as plain, gzip.open(case / "1" / "U.gz", "wb") as packed:
        packed.write(plain.read())  # writeCompression on: U.gz only
    (case / "1" / "U").unlink()
    fields = CaseFields(case, cells)
    assert fields.times == {"0": 0.0, "0.5": 0.5, "1": 1.0}
    assert fields.is_decomposed("0.5") and not fields.is_decomposed("1")
    np.testing.assert_array_equal(fields.read("0.5", "U", 3), whole_u)
    np.testing.assert_array_equal(fields.read("0.5", "alphaSolid", 1), whole_alpha)
    np.testing.assert_array_equal(fields.read("1", "U", 3), 2 * whole_u)
    assert fields.read("1", "alphaSolid", 1) is None  # a particle-free time: no solid
    assert fields.read("0", "alphaSolid", 1) is None
    # a rank whose addressing misses a cell is refused, not read with a hole
    with FoamFile(case / "processor1" / "constant" / "polyMesh" / "cellProcAddressing") as addressing:
        addressing[None] = np.array([1, 8, 2, 6, 6], dtype=np.int32)
    with pytest.raises(ValueError, match="cellProcAddressing hold 10 cells; expected each of the mesh's 10 once"):
        CaseFields(case, cells).read("0.5", "U", 3)


def test_a_uniform_field_is_spread_over_the_cells(tmp_path):
    path = tmp_path / "case" / "0" / "U"
    path.parent.mkdir(parents=True)
    with FoamFieldFile(path) as field:
        field["dimensions"] = FoamFieldFile.DimensionSet(length=1, time=-1)
        field.internal_field = [1.0, 2.0, 3.0]
        field.boundary_field = {}
    np.testing.assert_array_equal(CaseFields(tmp_path / "case", 4).read("0", "U", 3), np.tile([1.0, 2.0, 3.0], (4, 1)))


@pytest.mark.parametrize("text, bounds", [("1:2", (1.0, 2.0)), ("1.5:", (1.5, None)), (":3", (None, 3.0)),
                                          (None, (None, None))])
def test_windows_are_parsed(text, bounds):
    window = parse_window(text)
    assert (window.start, window.end) == bounds


@pytest.mark.parametrize("text", ["2:1", "1", "a:b", "1:2:3", "nan:1", "1:inf"])
def test_bad_windows_are_refused_in_one_line(text):
    with pytest.raises(ValueError, match=r"^--window: got .*; accepted: T0:T1"):
        parse_window(text)


def test_the_default_window_leaves_out_the_initial_fields():
    times = {"0": 0.0, "0.1": 0.1, "0.2": 0.2}
    assert parse_window(None).select(times) == {"0.1": 0.1, "0.2": 0.2}
    assert parse_window("0:0.1").select(times) == {"0": 0.0, "0.1": 0.1}
    assert parse_window(None).select({"0": 0.0}) == {"0": 0.0}


def _bare_run(tmp_path):
    """A run directory (scene.yaml, summary.json) with a case whose fields were written at 0 and
    0.5 s (a stand-in mesh: nothing reads it before these refusals)."""
    from workflow.scene import load_scene

    from workflow.outputs import ParticleHistory

    run_dir = tmp_path / "run"
    (run_dir / "case" / "system").mkdir(parents=True)
    scene = load_scene("fixed-sphere-re20")
    (run_dir / "scene.yaml").write_text(scene.to_yaml())
    with ParticleHistory(run_dir / "particles.h5", scene, scene.derived.particles):
        pass
    (run_dir / "summary.json").write_text(json.dumps({"status": "completed"}))
    (run_dir / "case" / "system" / "controlDict").write_text("FoamFile {}\n")
    (run_dir / "case" / "constant" / "polyMesh").mkdir(parents=True)
    (run_dir / "case" / "constant" / "polyMesh" / "owner").write_text("FoamFile {}\n")
    for time in ("0", "0.5"):
        _write_field(run_dir / "case" / time / "U", np.zeros((2, 3)), False, "volVectorField")
    return run_dir


@pytest.mark.parametrize("args, message", [
    (["--window", "5:1"], "--window: got '5:1'; accepted: T0:T1"),
    (["--window", "1:2"], "--window: got '1:2'; accepted: a window holding a written time of"),
    (["--axis", "q"], "--axis: got 'q'; accepted: x, y or z"),
    (["--axis", "x"], "--axis: got 'x'; accepted: an axis other than the streamwise 'x'"),
    (["--u-tau", "0"], "--u-tau: got '0'; accepted: a number > 0"),
    (["--force-spheres", "resting"], "--force-spheres: got 'resting'; accepted: moving (the study's: free spheres "
                                     "faster than 0.1 u_tau at that row), free or all"),
    (["--min-rest", "-1"], "--min-rest: got '-1'; accepted: a number >= 0 (s)"),
    (["--min-rest", "nan"], "--min-rest: got 'nan'; accepted: a number >= 0 (s)"),
    (["--min-displacement", "half"], "--min-displacement: got 'half'; accepted: a number >= 0 (sphere diameters)"),
    (["--min-displacement", "1e9"], "--min-displacement: got '1e9'; accepted: 0 to 100 sphere diameters"),
    (["--fit-from", "0"], "--fit-from: got '0'; accepted: a height > 0, m above the bottom face"),
    (["--fit-from", "inf"], "--fit-from: got 'inf'; accepted: a number >= 0 (m above the bottom face)"),
    (["--means", "mean"], "--means: got 'mean'; accepted: snapshots (the written fields of the window) or running"),
    (["--means", "running", "--window", "0:1"], "--means: got 'running' with a --window or --phase; accepted:"),
])
def test_entrain_stats_refuses_bad_flags_in_one_line_before_running_anything(runner, tmp_path, args, message):
    from workflow.cli import cli

    run_dir = _bare_run(tmp_path)
    result = runner.invoke(cli, ["stats", str(run_dir), *args])
    assert result.exit_code == 2
    assert result.stderr.startswith(f"entrain: error: {message}") and result.stderr.count("\n") == 1
    assert not (run_dir / "stats").exists() and not (run_dir / "logs").exists()  # postProcess never ran


def test_entrain_stats_refuses_a_directory_without_a_case(runner, tmp_path):
    from workflow.cli import cli

    result = runner.invoke(cli, ["stats", str(tmp_path / "nowhere")])
    assert result.exit_code == 2
    assert result.stderr.startswith("entrain: error: RUN_DIR: got ") and "which is not a directory" in result.stderr
    run_dir = _bare_run(tmp_path)
    shutil.rmtree(run_dir / "case")
    (run_dir / "summary.json").unlink()
    result = runner.invoke(cli, ["stats", str(run_dir)])
    assert result.exit_code == 2 and result.stderr.count("\n") == 1
    assert f"RUN_DIR: got {str(run_dir)!r}, which has no summary.json, case/ with system/controlDict and " \
           f"constant/polyMesh; " \
           f"accepted: an entrain run directory" in result.stderr


def test_a_synthetic_channel_made_from_the_reference_comes_back_in_wall_units():
    # Layers at the reference's own y (h = 1 m, Re_tau 178.12), 4 x 4 cells each; the mean U+ and
    # fluctuations of the reference's rms and <u'v'>: streamwise u' = a e1, spanwise w' = c e2,
    # wall-normal v' = b (r e1 + sqrt(1 - r^2) e1 e2), with e1, e2 and e1 e2 mutually orthogonal
    # +-1 patterns of zero plane mean, so every statistic is the reference's.
    reference = channel_reference()
    u_tau, re_tau = 0.02, 178.12
    nu = u_tau * 1.0 / re_tau
    y = reference.y_plus[1:] * nu / u_tau
    edges = np.concatenate([[0.0], 0.5 * (y[1:] + y[:-1]), [1.0]])
    nxy = 4
    gx, gy = np.meshgrid((np.arange(nxy) + 0.5) / nxy, (np.arange(nxy) + 0.5) / nxy, indexing="ij")
    layer = np.repeat(np.arange(y.size), nxy * nxy)
    centres = np.column_stack([np.tile(gx.ravel(), y.size), np.tile(gy.ravel(), y.size), y[layer]])
    volumes = np.diff(edges)[layer] / nxy**2
    e1 = np.tile(np.where((np.arange(nxy * nxy) // nxy) % 2 == 0, 1.0, -1.0), y.size)  # alternates in x
    e2 = np.tile(np.where(np.arange(nxy * nxy) % 2 == 0, 1.0, -1.0), y.size)          # alternates in y
    rms = reference.rms_plus[1:] * u_tau
    a, b, c = rms[layer, 0], rms[layer, 1], rms[layer, 2]
    r = np.clip(reference.uv_plus[1:][layer] * u_tau**2 / np.maximum(a * b, 1e-300), -1, 1)
    velocity = np.column_stack([
        reference.u_plus[1:][layer] * u_tau + a * e1,
        c * e2,                                           # spanwise (y): its own pattern
        b * (r * e1 + np.sqrt(1 - r**2) * e1 * e2),
    ])
    profiles = plane_time_average([(velocity, None)], CellGeometry(centres, volumes), nu=nu, wall=0.0)
    wall = in_wall_units(profiles, u_tau)
    found = compare_with_reference(wall)
    # to round-off (the layers sit at the reference's own points)
    assert found["u_plus"]["max_relative_error"] < 1e-9
    assert found["rms_plus"]["u"]["max"] < 1e-9 and found["rms_plus"]["w"]["max"] < 1e-9
    assert found["rms_plus"]["v"]["max"] < 1e-9 and found["rms_plus"]["uv"]["max"] < 1e-9
    # U_b+ of the half channel: the file's 15.68 (REFERENCE.md §7), 0.1 % from Lee & Moser's 15.69
    assert found["bulk_plus"]["value"] == pytest.approx(15.68, abs=0.005)
    assert abs(found["bulk_plus"]["relative_error"]) < 2e-3
    # u_tau back from the profile: the wall shear (U+ = y+ at the first point, y+ 0.054, to the
    # file's 5 digits: measured 8.5e-5) to 2e-4; the total stress, linear in the DNS only to its
    # statistical convergence (measured 4e-4), to 2e-3
    estimate = friction_velocity(profiles)
    assert estimate.wall_shear == pytest.approx(u_tau, rel=2e-4)
    assert estimate.total_stress == pytest.approx(u_tau, rel=2e-3)


def _with_phases(run_dir, phases):
    (run_dir / "summary.json").write_text(json.dumps({"status": "completed", "phases": phases}))


def test_a_phase_is_the_window_start_exclusive_end_inclusive(tmp_path):
    from workflow.statistics import phase_window, select_times

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    _with_phases(run_dir, [{"name": "spin_up", "start": 0.0, "end": 0.2, "first_step": 1, "last_step": 2},
                           {"name": "released", "start": 0.2, "end": 0.5, "first_step": 3, "last_step": 5}])
    times = {"0": 0.0, "0.1": 0.1, "0.2": 0.2, "0.3": 0.3, "0.4": 0.4, "0.5": 0.5}
    # docs/outputs.md: a time directory at t belongs to the phase with start < t <= end
    assert select_times(times, parse_window(None), phase_window(run_dir, "spin_up")) == {"0.1": 0.1, "0.2": 0.2}
    released = phase_window(run_dir, "released")
    assert select_times(times, parse_window(None), released) == {"0.3": 0.3, "0.4": 0.4, "0.5": 0.5}
    assert select_times(times, parse_window("0.35:"), released) == {"0.4": 0.4, "0.5": 0.5}
    assert select_times(times, parse_window("0:0.2"), released) == {}   # a window outside its phase
    with pytest.raises(ValueError, match=r"^--phase: got 'settled'; accepted: a phase of the run \(spin_up, released\)$"):
        phase_window(run_dir, "settled")
    (run_dir / "summary.json").write_text(json.dumps({"status": "completed"}))  # a run from before phases
    with pytest.raises(ValueError, match=r"^--phase: got 'run'; accepted: a phase of the run \(none: .* records no phases\)$"):
        phase_window(run_dir, "run")


def test_entrain_stats_refuses_a_phase_the_run_does_not_have_or_that_holds_no_written_time(runner, tmp_path):
    from workflow.cli import cli

    run_dir = _bare_run(tmp_path)
    _with_phases(run_dir, [{"name": "run", "start": 0.0, "end": 0.4, "first_step": 1, "last_step": 4}])
    result = runner.invoke(cli, ["stats", str(run_dir), "--phase", "released"])
    assert result.exit_code == 2 and result.stderr.startswith("entrain: error: --phase: got 'released'; accepted: a phase")
    result = runner.invoke(cli, ["stats", str(run_dir), "--phase", "run"])  # fields at 0 and 0.5 only
    assert result.exit_code == 2
    assert result.stderr.startswith("entrain: error: --phase: got 'run'; accepted: a window holding a written "
                                    "time inside phase run (0, 0.4] s")
    assert not (run_dir / "logs").exists()
