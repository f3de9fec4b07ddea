"""Beds (workflow/bed/, workflow/scene/bed_file.py): structure, the bed file, the bed: source, entrain bed.

Unit tests of the geometry against hand-computed answers; the bed file's round
trip and refusals; the overlap tolerance of settled spheres; and system tests
that run the real YADE deposition on a tiny cell (the same seed gives the same
bed, bit for bit; the packing lands in the random dense range).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from workflow.bed.structure import (
    BULK_MARGIN_D,
    bulk_fraction,
    protrusion,
    solid_fraction_profile,
    surface_heights,
    surface_spheres,
    water_work,
)
from workflow.cli import cli
from workflow.errors import SceneError
from workflow.scene import load_scene
from workflow.scene.bed_file import (
    BedContents,
    BedFrame,
    expected_packing,
    expected_recipe,
    read_bed,
    sphere_count,
    write_bed,
)
from workflow.scene.checks import SETTLED_OVERLAP_TOLERANCE

D = 1e-3


def _frame(nx=4, ny=4) -> BedFrame:
    return BedFrame(low=np.zeros(3), high=np.array([nx * D, ny * D, 1.0]), axis=2, diameter=D)


def _square_layer(nx=4, ny=4) -> np.ndarray:
    """Spheres touching on a square lattice, centres at D/2 above the wall."""
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    return np.column_stack([(i.ravel() + 0.5) * D, (j.ravel() + 0.5) * D, np.full(nx * ny, 0.5 * D)])


# --------------------------------------------------------------------------- structure


def test_solid_fraction_of_a_square_layer_integrates_to_its_volume():
    frame, layer = _frame(), _square_layer()
    edges, fraction = solid_fraction_profile(frame, layer, np.full(16, D), slice_d=0.25)
    # reference: 16 spheres of pi/6 D^3 over a 4 D x 4 D cell: sum(fraction) * slice = (pi/6) D (exact caps)
    assert np.sum(fraction) * 0.25 * D == pytest.approx(math.pi / 6 * D, rel=1e-12)
    # the slice at the equator (0.5 D to 0.75 D holds the cap between them) is the densest; symmetric about 0.5 D
    assert fraction[1] == pytest.approx(fraction[2], rel=1e-12) and fraction[1] > fraction[0]


def test_bulk_fraction_leaves_out_the_margins():
    edges = np.arange(0, 10.25, 0.25) * D
    fraction = np.where(edges[:-1] < 2 * D, 0.3, 0.6)
    # reference: the 28 slices from 1.5 D to 8.5 D, two of them (1.5 D to 2 D) at 0.3, 26 at 0.6
    assert bulk_fraction(edges, fraction, 10 * D, D) == pytest.approx((2 * 0.3 + 26 * 0.6) / 28, rel=1e-12)
    assert math.isnan(bulk_fraction(edges, fraction, 2.0 * BULK_MARGIN_D * D - 0.01 * D, D))


def test_surface_heights_of_one_sphere():
    frame = _frame()
    centre = np.array([[2.0 * D, 2.0 * D, 0.5 * D]])
    heights, owner = surface_heights(frame, centre, np.array([D]))
    # reference: the columns D/4 apart whose centre lies within R of the sphere's axis see
    # z_c + sqrt(R^2 - r^2); the others see the wall (0)
    x = (np.arange(16) + 0.5) * D / 4 - 2 * D
    r2 = x[:, None] ** 2 + x[None, :] ** 2
    expected = np.where(r2 < (D / 2) ** 2, 0.5 * D + np.sqrt(np.maximum((D / 2) ** 2 - r2, 0)), 0.0)
    np.testing.assert_allclose(heights, expected, rtol=0, atol=1e-15)
    assert set(np.unique(owner)) == {-1, 0}


def test_a_perched_grain_protrudes_and_water_working_takes_it_alone():
    frame, layer = _frame(6, 6), _square_layer(6, 6)
    # one grain in the pocket of four: its centre sqrt(2)/2 D above theirs, its top 0.707 D above their tops
    perched = np.array([[3.0 * D, 3.0 * D, 0.5 * D + math.sqrt(0.5) * D]])
    position = np.vstack([layer, perched])
    diameter = np.full(len(position), D)
    p = protrusion(frame, position, diameter, window_d=3.0)
    assert p[-1] == pytest.approx(math.sqrt(0.5), abs=0.02)  # reference: the geometry above
    assert np.abs(p[:-1]).max() < 0.05  # a flat layer: its grains stand at their neighbours' mean crest
    assert len(surface_spheres(frame, position, diameter)) == len(position)
    kept, rounds = water_work(frame, position, diameter, threshold_d=0.6, window_d=3.0)
    assert kept.sum() == len(layer) and not kept[-1] and rounds == 1
    kept, rounds = water_work(frame, position, diameter, threshold_d=0.8, window_d=3.0)
    assert kept.all() and rounds == 0


def test_water_working_that_erodes_the_bed_is_refused():
    frame = _frame(6, 6)
    layers = [_square_layer(6, 6) + [0, 0, k * D] for k in range(2)]
    rng = np.random.default_rng(3)
    position = np.vstack(layers) + rng.uniform(-0.02, 0.02, (72, 3)) * D * [0, 0, 1]
    with pytest.raises(ValueError, match="erodes the bed layer by layer"):
        water_work(frame, position, np.full(72, D), threshold_d=0.01, window_d=3.0)


# --------------------------------------------------------------------------- recipe and file


def _scene_data(tmp_path: Path, **bed) -> dict:
    return {
        "name": "bed-unit",
        "domain": {"min": [0, 0, 0], "max": [0.005, 0.005, 0.01], "periodic": [True, True, False]},
        "gravity": [0, 0, -9.81],
        "fluid": {"density": 1000, "kinematic_viscosity": 1e-6},
        "boundaries": {"zmin": "wall", "zmax": "slip"},
        "flow": {"drive": {"kind": "friction_velocity", "friction_velocity": 0.02}},
        "particles": {"defaults": {"diameter": D, "density": 2650},
                      "spheres": [{"bed": {"file": str(tmp_path / "bed.h5"), **bed}}]},
        "dem": {"backend": "yade"},
        "mesh": {"cells_per_diameter": 6},
        "run": {"end_time": 0.002, "time_step": 0.001},
    }


def _write_scene(tmp_path: Path, **bed) -> Path:
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(_scene_data(tmp_path, **bed)))
    return path


def _layer_bed(tmp_path: Path, scene_path: Path, gap: float = 0.0, **changes) -> Path:
    """A bed file of a 5 x 5 square layer (spheres ``gap`` D apart) with the scene's own recipe."""
    scene = load_scene(scene_path, derive_numbers=False)
    recipe = {**expected_recipe(scene, 0), **changes}
    i, j = np.meshgrid(np.arange(5), np.arange(5), indexing="ij")
    position = np.column_stack([(i.ravel() + 0.5) * D, (j.ravel() + 0.5) * D, np.full(25, 0.5 * D)])
    position[:, 0] *= 1.0 + gap
    bed = BedContents(position=position, diameter=np.full(25, D), fixed=np.ones(25, bool), recipe=recipe,
                      settle={"settled": True}, report={"spheres": 25}, made_by="test")
    path = tmp_path / "bed.h5"
    write_bed(path, bed, (np.array([0.0, D]), np.array([0.5])), (np.zeros(3), np.zeros(2)))
    return path


def test_expected_packing_and_count():
    assert expected_packing(0) == 0.64 and expected_packing(0.45) == pytest.approx(0.60)
    assert expected_packing(1) == expected_packing(5) == 0.55
    scene = load_scene(_write_scene(Path("/tmp")), derive_numbers=False)
    frame = BedFrame(np.zeros(3), np.array([5 * D, 5 * D, 0.01]), 2, D)
    # reference: round(phi A h / (pi/6 D^3)) at phi(0.4) = 0.6044..., A = 25 D^2, h = 3 D
    assert sphere_count(scene.particles.spheres[0].bed, frame) == round(
        expected_packing(0.4) * 25 * 3 / (math.pi / 6))


def test_a_cell_yade_cannot_hold_is_refused_before_any_deposition(tmp_path):
    # reference: more than 2 (D_max + 0.5 D_min) across (workflow/scene/dem_step.py): 3 D for equal
    # spheres; a 3 D cell let settled spheres pass through each other in YADE
    data = _scene_data(tmp_path)
    data["domain"]["max"] = [3 * D, 5 * D, 0.01]
    (tmp_path / "narrow.yaml").write_text(yaml.safe_dump(data))
    scene = load_scene(tmp_path / "narrow.yaml", derive_numbers=False)
    with pytest.raises(SceneError, match=r"bed: got a cell \[0.003, 0.005\] m across for spheres of 0.001 m; "
                                         r"accepted: more than 0.003 m, 2 \(D_max \+ 0.5 D_min\)"):
        expected_recipe(scene, 0)
    # polydispersity 0.2: D_max 1.2 D, D_min 0.8 D, so 3.2 D is the bound (3.1 D refused)
    wider = load_scene(tmp_path / "narrow.yaml", ["domain.max=[0.0031, 0.005, 0.01]",
                                                  "particles.spheres.0.bed.polydispersity=0.2"], derive_numbers=False)
    with pytest.raises(SceneError, match="accepted: more than 0.0032 m"):
        expected_recipe(wider, 0)
    assert expected_recipe(load_scene(tmp_path / "narrow.yaml", ["domain.max=[0.0031, 0.005, 0.01]"],
                                      derive_numbers=False), 0)["cell_max"][0] == pytest.approx(3.1 * D)


def test_bed_file_round_trip_and_the_scene_reads_it(tmp_path):
    scene_path = _write_scene(tmp_path)
    path = _layer_bed(tmp_path, scene_path)
    contents = read_bed("k", path)
    assert contents.position.shape == (25, 3) and contents.fixed.all() and contents.made_by == "test"
    scene = load_scene(scene_path)
    particles = scene.derived.particles
    assert particles.count == 25 and particles.fixed.all()
    np.testing.assert_array_equal(particles.position, contents.position)  # the spheres as given


def test_a_missing_bed_file_says_how_to_make_it(tmp_path):
    with pytest.raises(SceneError, match=r"particles.spheres\[0\].bed.file: got .*bed.h5', which does not exist; "
                                         r"accepted: a bed file made by `entrain bed SCENE`"):
        load_scene(_write_scene(tmp_path))


def test_a_bed_made_with_another_recipe_is_refused_naming_the_key(tmp_path):
    scene_path = _write_scene(tmp_path, friction=0.4)
    _layer_bed(tmp_path, scene_path, friction=0.0)
    with pytest.raises(SceneError, match=r"particles.spheres\[0\].bed.friction: got 0.4 in the scene, but .* was "
                                         r"made with 0(\.0)?; accepted: the bed's own recipe"):
        load_scene(scene_path)
    _layer_bed(tmp_path, scene_path)
    with pytest.raises(SceneError, match=r"bed.diameter: got 0.0011 in the scene"):
        load_scene(scene_path, ["particles.defaults.diameter=0.0011"])


@pytest.mark.parametrize("damage", ["format", "position", "recipe"])
def test_a_damaged_bed_file_is_refused_in_one_line(tmp_path, damage):
    scene_path = _write_scene(tmp_path)
    path = _layer_bed(tmp_path, scene_path)
    with h5py.File(path, "a") as f:
        if damage == "format":
            f.attrs["format"] = "something-else"
        elif damage == "position":
            del f["spheres/position"]
            f["spheres/position"] = np.zeros((25, 2))
        else:
            f.attrs["recipe"] = "[1, 2"
    with pytest.raises(SceneError) as refused:
        load_scene(scene_path)
    message = str(refused.value)
    assert "\n" not in message and "bed.file: got" in message and "accepted: a bed file written by `entrain bed`" in message


def test_settled_spheres_may_overlap_within_the_tolerance(tmp_path):
    scene_path = _write_scene(tmp_path)
    # reference: SETTLED_OVERLAP_TOLERANCE (0.01) of the radius sum; spacing (1 - 0.5 %) D is inside, 2 % is not
    _layer_bed(tmp_path, scene_path, gap=-0.5 * SETTLED_OVERLAP_TOLERANCE)
    assert load_scene(scene_path).derived.particles.count == 25
    _layer_bed(tmp_path, scene_path, gap=-2.0 * SETTLED_OVERLAP_TOLERANCE)
    with pytest.raises(SceneError, match=r"got spheres that overlap, gap -2e-05 m .*between two spheres a DEM "
                                         r"settled, an overlap up to 0.01 of the radius sum"):
        load_scene(scene_path)


def test_a_csv_source_keeps_the_strict_tolerance(tmp_path):
    rows = ["x,y,z"] + [f"{(k + 0.5) * D * 0.995},{0.5 * D},{0.5 * D}" for k in range(3)]
    (tmp_path / "s.csv").write_text("\n".join(rows) + "\n")
    data = _scene_data(tmp_path)
    data["particles"]["spheres"] = [{"file": str(tmp_path / "s.csv")}]
    with pytest.raises(SceneError, match="got spheres that overlap"):
        from workflow.scene import validate_scene

        validate_scene(data)


# --------------------------------------------------------------------------- entrain bed


def test_entrain_bed_refuses_bad_input_before_any_work(runner, tmp_path):
    scene_path = _write_scene(tmp_path)
    out = runner.invoke(cli, ["bed", str(scene_path), "--out", str(tmp_path / "bed.txt")])
    assert out.exit_code == 2 and "--out: got" in out.output and "accepted: a file ending in .h5 or .hdf5" in out.output
    (tmp_path / "bed.h5").write_bytes(b"mine")
    out = runner.invoke(cli, ["bed", str(scene_path)])
    assert out.exit_code == 2 and "which exists; accepted: a new file, or --overwrite" in out.output
    assert (tmp_path / "bed.h5").read_bytes() == b"mine"  # nothing deleted
    out = runner.invoke(cli, ["bed", "tencate-e4"])
    assert out.exit_code == 2 and "particles.spheres: got no bed: source" in out.output
    out = runner.invoke(cli, ["bed", str(scene_path), "--source", "3", "--out", str(tmp_path / "b.h5")])
    assert out.exit_code == 2 and "--source: got 3; accepted: the index of a bed: source ([0])" in out.output
    data = _scene_data(tmp_path)
    data["gravity"] = [0, -9.81, 0]
    (tmp_path / "g.yaml").write_text(yaml.safe_dump(data))
    out = runner.invoke(cli, ["bed", str(tmp_path / "g.yaml"), "--out", str(tmp_path / "b.h5")])
    assert out.exit_code == 2 and "accepted: a wall at ymin and the two other axes periodic" in out.output


@pytest.mark.system
def test_entrain_bed_settles_a_tiny_bed_the_same_way_twice(runner, tmp_path):
    """Real YADE: a 5 D x 5 D cell, 2 D thick (about 30 spheres), made twice with seed 7."""
    scene_path = _write_scene(tmp_path, height=2.0, seed=7, fixed_below=0.75)
    first = runner.invoke(cli, ["bed", str(scene_path), "--out", str(tmp_path / "a.h5")])
    assert first.exit_code == 0, first.output
    second = runner.invoke(cli, ["bed", str(scene_path), "--out", str(tmp_path / "b.h5"), "--no-figure"])
    assert second.exit_code == 0, second.output
    a, b = read_bed("a", tmp_path / "a.h5"), read_bed("b", tmp_path / "b.h5")
    assert a.position.tobytes() == b.position.tobytes()  # the same seed, the same bed, bit for bit
    assert a.settle["settled"] and a.settle["unbalanced_force"] < 0.01
    assert (tmp_path / "a.png").is_file() and not (tmp_path / "b.png").exists()
    assert a.fixed.sum() == int((a.position[:, 2] < 0.75 * D).sum()) > 0
    # every centre above the wall by a radius to the settled tolerance, inside the cell
    assert (a.position[:, 2] >= 0.5 * D * (1 - 2 * SETTLED_OVERLAP_TOLERANCE)).all()
    assert (a.position[:, :2] >= 0).all() and (a.position[:, :2] < 5 * D).all()
    # the deposit is near the expected count: within 2 % of round(phi A h / v)
    assert a.report["rained"] == round(expected_packing(0.4) * 25 * 2 / (math.pi / 6))
    assert "bulk solid fraction" in first.output and "made in" in first.output
    # a scene naming the bed reads it
    scene = load_scene(scene_path, [f"particles.spheres.0.bed.file={tmp_path / 'a.h5'}"])
    assert scene.derived.particles.count == a.report["spheres"]
    assert json.loads(json.dumps(a.report))["spheres"] == len(a.position)


def test_a_deposition_whose_spheres_overlap_is_refused():
    from workflow.bed.making import _check_settled

    frame = BedFrame(np.zeros(3), np.array([5 * D, 5 * D, 0.01]), 2, D)
    # two spheres at one centre (what YADE's periodic deposition gave in a 3 D cell): refused, naming them
    position = np.array([[D, D, 0.5 * D], [D, D, 0.5 * D], [3 * D, 3 * D, 0.5 * D]])
    with pytest.raises(SceneError, match=r"bed: got a deposition whose spheres 0 and 1 overlap by 1 D"):
        _check_settled(0, frame, position, np.full(3, D))
    _check_settled(0, frame, position[1:], np.full(2, D))  # apart: accepted


def test_a_tall_bed_deposits_with_a_shorter_contact_and_a_study_bed_does_not():
    from workflow.bed.deposit import CONTACT_TIME_TG, Rain, deposition_input, expected_height

    def rain_of(count, side=10):  # count spheres of D over a side x side D cell
        position = np.zeros((count, 3))
        return Rain(position=position, diameter=np.full(count, D), low=np.zeros(3),
                    high=np.array([side * D, side * D, 30 * D]), axis=2)

    gravity = np.array([0.0, 0.0, -9.81])
    tg = math.sqrt(D / 9.81)
    # 100 D^2 at 0.6: 3 D needs 3 x 60 / (pi / 6) = 343.8 spheres, 8 D 916.7 (by hand)
    assert expected_height(rain_of(344)) == pytest.approx(344 * math.pi / 6 / 60, rel=1e-12)
    study = deposition_input(rain_of(344), gravity, 2650.0, 0.4)["materials"][0]["contact_time"]
    assert study == pytest.approx(CONTACT_TIME_TG * tg, rel=1e-12)  # T_g / 20, unchanged up to 4 D
    tall = rain_of(917)
    contact = deposition_input(tall, gravity, 2650.0, 0.4)["materials"][0]["contact_time"]
    # reference: the module doc's rule, t_c = T_g / 20 sqrt(4 D / H); exact
    assert contact == pytest.approx(CONTACT_TIME_TG * tg * math.sqrt(4.0 / expected_height(tall)), rel=1e-12)
    assert contact < 0.72 * CONTACT_TIME_TG * tg  # H = 8 D: sqrt(1/2)


@pytest.mark.system
def test_a_polydisperse_bed_keeps_its_diameters_in_the_range_and_settles_apart(runner, tmp_path):
    """Real YADE: diameters uniform in D (1 +- 0.2), a 6 D x 6 D cell, 2 D thick."""
    from workflow.scene.neighbours import first_overlaps

    data = _scene_data(tmp_path, height=2.0, seed=3, polydispersity=0.2)
    data["domain"]["max"] = [6 * D, 6 * D, 0.01]
    (tmp_path / "poly.yaml").write_text(yaml.safe_dump(data))
    out = runner.invoke(cli, ["bed", str(tmp_path / "poly.yaml"), "--no-figure"])
    assert out.exit_code == 0, out.output
    bed = read_bed("bed", tmp_path / "bed.h5")
    assert bed.diameter.min() >= 0.8 * D and bed.diameter.max() <= 1.2 * D and bed.diameter.std() > 0.05 * D
    # reference: the count from the mean volume, round(phi A h / (pi/6 D^3 (1 + x^2)))
    assert bed.report["rained"] == round(expected_packing(0.4) * 36 * 2 / (math.pi / 6 * 1.04))
    period = np.array([6 * D, 6 * D, 0.0])
    i, _, _ = first_overlaps(bed.position, 0.5 * bed.diameter, np.array([0, 0, -D]), period, SETTLED_OVERLAP_TOLERANCE)
    assert len(i) == 0 and bed.settle["settled"]
