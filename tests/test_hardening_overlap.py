"""Issue 22, work out of proportion to the answer: the overlap search and the sphere generators.

Classes (docs/reliability.md, "Files handed in and read back"), each with its named regression tests:

1. every pair overlapping: 20 000 identical rows allocated 3 GiB before the
   first overlap was reported (200 000: 298 GiB); now the search stops at the
   first chunk of candidates holding an overlap;
2. a wide spread of sizes: one 20 mm sphere among 5000 of 0.5 mm took 1.9 GB
   (40 000: a traceback), the grid's cell being the largest sphere's; now each
   size class has its own cell list;
3. the random source: a decade of diameters at phi 0.3 took more than 20 s
   and 1.3 GB; now O(spheres), and a fraction it cannot reach is refused as
   soon as the tries left cannot reach it;
4. lattice counts past int64 (an OverflowError traceback) or whose product
   passes MAX_SPHERES: one line before any array.

Time bounds are the issue's "entrain check answers within 2 s" on deliberately
hostile inputs, in CPU s of this process (other programs loading the machine do
not count): bounds on runaway work, not benchmarks (the measured times are
tens to hundreds of ms: benchmarks/results/overlap_search.md).
"""

from __future__ import annotations

import time
import tracemalloc
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from workflow.cli import cli
from workflow.errors import SceneError
from workflow.scene import validate_scene
from workflow.scene.checks import OVERLAP_TOLERANCE, check_overlap
from workflow.scene.derived import derive
from workflow.scene.generators import lattice_centres, random_spheres, solid_fraction
from workflow.scene.neighbours import CHUNK, close_pairs, first_overlaps

CHECK_BOUND_S = 2.0  # issue 22: `entrain check` answers within 2 s whatever the sphere source
MEMORY_BOUND_BYTES = 64 << 20  # the spheres' check: far below the 3 GiB / 1.9 GB it once took


def scene(spheres: list, domain: float = 0.2, periodic=(False, False, False), **defaults) -> dict:
    """A closed box of water ``domain`` m wide holding ``spheres`` (0.5 mm unless said)."""
    return {
        "name": "overlap",
        "domain": {"min": [0.0, 0.0, 0.0], "max": [domain] * 3, "periodic": list(periodic)},
        "gravity": [0.0, 0.0, -9.81],
        "fluid": {"density": 1000.0, "kinematic_viscosity": 1e-6},
        "particles": {"defaults": {"diameter": 0.0005, "density": 2500.0, **defaults}, "spheres": spheres},
        "mesh": {"cells_per_diameter": 6},
        "run": {"end_time": 0.01, "time_step": 0.001},
    }


def csv_file(tmp_path: Path, centres: np.ndarray, diameters: np.ndarray, name: str = "spheres.csv") -> str:
    path = tmp_path / name
    rows = "\n".join(f"{x!r},{y!r},{z!r},{d!r}" for (x, y, z), d in zip(centres.tolist(), diameters.tolist()))
    path.write_text("x,y,z,diameter\n" + rows + "\n", encoding="utf-8")
    return str(path)


def outcome(data: dict) -> str | None:
    """The one-line refusal of validating and deriving ``data``, or None."""
    try:
        derive(validate_scene(data))
    except SceneError as error:
        message = str(error)
        assert len(message.splitlines()) == 1 and ": got " in message and "; accepted: " in message, message
        return message
    return None


def bounded(data: dict) -> str | None:
    """``outcome`` within CHECK_BOUND_S of CPU time, then traced for its peak below MEMORY_BOUND_BYTES."""
    started = time.process_time()
    message = outcome(data)
    elapsed = time.process_time() - started
    assert elapsed < CHECK_BOUND_S, f"{elapsed:.2f} s"
    tracemalloc.start()
    try:
        assert outcome(data) == message
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < MEMORY_BOUND_BYTES, f"{peak / 2**20:.1f} MiB"
    return message


def small_lattice(count: int, spacing: float = 0.0006, corner: float = 0.01) -> np.ndarray:
    side = int(np.ceil(count ** (1 / 3)))
    index = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)[:count]
    return corner + (index + 0.5) * spacing


def traced_peak(call) -> tuple[object, int]:
    tracemalloc.start()
    try:
        result = call()
        return result, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def stand_in(position: np.ndarray, diameter: np.ndarray, periodic=(False, False, False), domain: float = 1.0):
    """The scene and spheres check_overlap reads, without a scene file."""
    particles = SimpleNamespace(
        count=len(position), position=position, radius=0.5 * diameter, name=lambda i: f"sphere {i}",
        source=np.zeros(len(position), dtype=np.int64),
    )
    box = SimpleNamespace(min=(0.0, 0.0, 0.0), max=(domain,) * 3, periodic=tuple(periodic))
    # one inline source (not settled by a DEM: the strict tolerance)
    return SimpleNamespace(domain=box, particles=SimpleNamespace(spheres=[SimpleNamespace()])), particles


# --------------------------------------------------------------------------- 1. every pair overlapping


def test_twenty_thousand_identical_rows_are_refused_at_the_first_overlap_in_bounded_memory(tmp_path):
    centres = np.full((20_000, 3), 0.1)
    message = bounded(scene([{"file": csv_file(tmp_path, centres, np.full(20_000, 0.0005))}]))
    assert message is not None and " got spheres that overlap, gap -0.0005 m " in message, message
    first_pair = "particles.spheres[0] (file sphere 0; id 0) and particles.spheres[0] (file sphere 1; "
    assert message.startswith(first_pair), message
    assert ", and at least " in message and " more overlapping pairs; accepted: spheres apart" in message


def test_two_hundred_thousand_spheres_at_one_point_cost_one_chunk_of_candidates():
    # once 298 GiB of candidate pairs; now the first chunk (CHUNK pairs) holds the answer
    points = np.full((200_000, 3), 0.5)
    (i, j, gap), peak = traced_peak(lambda: first_overlaps(points, np.full(200_000, 0.01), np.zeros(3)))
    assert 0 < len(i) <= CHUNK and np.all(gap == pytest.approx(-0.02))
    assert peak < MEMORY_BOUND_BYTES, f"{peak / 2**20:.1f} MiB"


def test_the_refusal_names_the_worst_pair_of_its_chunk_and_a_lower_bound_on_the_others():
    position = np.array([[0.1, 0.1, 0.1], [0.1009, 0.1, 0.1], [0.3, 0.3, 0.3], [0.3005, 0.3, 0.3], [0.6, 0.6, 0.6]])
    with pytest.raises(SceneError) as caught:
        check_overlap(*stand_in(position, np.full(5, 0.001)))
    assert str(caught.value).startswith("sphere 2 and sphere 3: got spheres that overlap, gap -0.0005 m")
    assert ", and at least 1 more overlapping pairs; accepted:" in str(caught.value)


def test_the_overlap_tolerance_is_a_parameter_of_the_search():
    # two 1 mm spheres overlapping by 1e-7 of the sum of radii: refused at OVERLAP_TOLERANCE,
    # accepted with the looser tolerance a DEM-settled bed may be given
    position = np.array([[0.1, 0.1, 0.1], [0.1 + 0.001 * (1 - 1e-7), 0.1, 0.1]])
    with pytest.raises(SceneError, match="got spheres that overlap"):
        check_overlap(*stand_in(position, np.full(2, 0.001)))
    check_overlap(*stand_in(position, np.full(2, 0.001)), tolerance=1e-6)
    touching = np.array([[0.1, 0.1, 0.1], [0.1 + 0.001 * (1 - 0.5 * OVERLAP_TOLERANCE), 0.1, 0.1]])
    check_overlap(*stand_in(touching, np.full(2, 0.001)))  # touching, to round-off, is allowed
    # a negative tolerance asks for a clearance: spheres 1 % of their contact distance apart fail 2 %
    apart = np.array([[0.1, 0.1, 0.1], [0.1 + 0.00101, 0.1, 0.1]])
    check_overlap(*stand_in(apart, np.full(2, 0.001)), tolerance=-0.005)
    with pytest.raises(SceneError, match="got spheres that overlap"):
        check_overlap(*stand_in(apart, np.full(2, 0.001)), tolerance=-0.02)


# --------------------------------------------------------------------------- 2. a wide spread of sizes


def test_one_big_sphere_among_forty_thousand_small_is_judged_in_bounded_memory(tmp_path):
    small = small_lattice(40_000)  # 0.5 mm spheres 0.6 mm apart from x = 0.01 m
    centres = np.vstack([small, [[0.15, 0.15, 0.15]]])
    diameters = np.append(np.full(40_000, 0.0005), 0.02)
    (i, _, _), peak = traced_peak(lambda: first_overlaps(centres, 0.5 * diameters, np.zeros(3)))
    assert not len(i) and peak < 16 << 20, f"{peak / 2**20:.1f} MiB"  # once 1.9 GB at 5000
    message = bounded(scene([{"file": csv_file(tmp_path, centres, diameters)}]))
    assert message is None or "overlap" not in message, message
    # the big sphere moved into the small ones: refused, naming it
    centres[-1] = small[20_000]
    message = bounded(scene([{"file": csv_file(tmp_path, centres, diameters, "inside.csv")}]))
    assert message is not None and "(file sphere 40000; id 40000): got spheres that overlap" in message, message


@pytest.mark.parametrize("spread", [1, 10, 40, 1000])
def test_the_overlap_search_memory_follows_the_spheres_whatever_the_spread(spread):
    rng = np.random.default_rng(spread)
    count = 20_000
    side = int(np.ceil(count ** (1 / 3)))
    points = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)[:count] * 1.0
    diameters = 10 ** rng.uniform(-np.log10(spread), 0, count)  # none overlaps: spacing 1, diameters <= 1
    diameters[0] = 1.0
    (i, _, _), peak = traced_peak(lambda: first_overlaps(points, 0.5 * diameters, np.zeros(3)))
    assert not len(i)
    assert peak < 400 * count, f"{peak / count:.0f} bytes per sphere"  # the arrays of a few passes


def test_an_overlap_across_size_classes_is_found_also_by_minimum_image():
    # one 100 mm sphere at the +x face of a periodic box and a 1 mm sphere just inside the -x face
    position = np.array([[0.95, 0.5, 0.5], [0.0004, 0.5, 0.5], [0.5, 0.5, 0.5]])
    diameter = np.array([0.1, 0.001, 0.001])
    with pytest.raises(SceneError, match="^sphere 0 and sphere 1: got spheres that overlap, gap -0.0001 m"):
        check_overlap(*stand_in(position, diameter, periodic=(True, False, False)))
    check_overlap(*stand_in(position, diameter))  # bounded: 0.95 m apart


def test_close_pairs_keeps_its_clusters_interface():
    # workflow/statistics/entrainment.py: every pair i < j below the cutoff, with its distance
    points = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.9, 0.0, 0.0], [5.0, 5.0, 5.0]])
    i, j, distance = close_pairs(points, 0.6, np.zeros(3))
    assert sorted(zip(i.tolist(), j.tolist())) == [(0, 1), (1, 2)]
    assert np.all(i < j) and sorted(distance.tolist()) == pytest.approx([0.4, 0.5])


# --------------------------------------------------------------------------- 3. the random source


def test_a_random_source_spanning_a_decade_at_phi_0_3_answers_within_2_s_in_bounded_memory():
    spheres = [{"random": {"box": {"min": [0, 0, 0], "max": [0.1, 0.1, 0.1]}, "solid_fraction": 0.3,
                           "diameter_range": [0.001, 0.01], "seed": 1}}]
    message = bounded(scene(spheres, domain=0.1))  # once more than 20 s and 1.3 GB
    # placed (since the classes of sqrt 2: then the mesh of the 1 mm spheres is refused) or refused as too dense
    assert message is None or message.startswith("domain: got x from 0 to 0.1 m; accepted: room for the refined") \
        or message.startswith("particles.spheres[0].random.solid_fraction: got 0.3; "
                              "accepted: an arrangement random addition can reach"), message
    for periodic in (False, True):
        started = time.process_time()
        try:
            random_spheres(np.zeros(3), np.full(3, 0.1), np.full(3, periodic), 0.3, None, None, (0.001, 0.01), 1, 10**5)
        except ValueError as error:
            assert str(error).startswith("an arrangement random addition can reach: placed ")
        assert time.process_time() - started < CHECK_BOUND_S


def test_random_polydisperse_spheres_of_a_decade_do_not_overlap():
    low, high = np.zeros(3), np.full(3, 0.1)
    centres, diameters = random_spheres(low, high, np.zeros(3, bool), 0.2, None, None, (0.001, 0.01), 4, 10**5)
    assert diameters.min() >= 0.001 and diameters.max() <= 0.01
    assert solid_fraction(diameters, low, high) == pytest.approx(0.2, abs=np.pi / 6 * 0.01**3 / 1e-3)
    assert not len(first_overlaps(centres, 0.5 * diameters, low)[0])
    assert np.all(centres - 0.5 * diameters[:, None] >= 0) and np.all(centres + 0.5 * diameters[:, None] <= 0.1)


def test_random_refuses_a_fraction_it_cannot_reach_within_2_s():
    # phi 0.38 of a closed box 15 diameters wide: random addition stops near 0.33 there (promised: 0.32)
    spheres = [{"random": {"box": {"min": [0, 0, 0], "max": [0.09, 0.09, 0.09]}, "solid_fraction": 0.38}}]
    message = bounded(scene(spheres, domain=0.09, diameter=0.006))
    assert message is not None and message.startswith(
        "particles.spheres[0].random.solid_fraction: got 0.38; accepted: an arrangement random addition can "
        "reach: placed "), message
    assert "in practice it reaches 0.32 in a closed box 15 diameters wide and 0.34 in a periodic one" in message


@pytest.mark.parametrize("periodic, fraction, diameter_range", [
    (False, 0.32, None), (True, 0.34, None), (False, 0.28, (0.001, 0.01)), (True, 0.30, (0.001, 0.01))])
def test_random_reaches_the_fraction_its_documentation_promises(periodic, fraction, diameter_range):
    # docs/scene-schema.md: in a box 15 (largest) diameters wide, three seeds each (0.01 below the
    # measured reach of benchmarks/results/overlap_search.md)
    low, high = np.zeros(3), np.full(3, 0.09 if diameter_range is None else 0.15)
    for seed in range(3):
        centres, diameters = random_spheres(low, high, np.full(3, periodic), fraction, None,
                                            None if diameter_range else 0.006, diameter_range, seed, 10**5)
        assert solid_fraction(diameters, low, high) == pytest.approx(fraction, abs=0.002)


def test_a_random_source_in_a_sparse_box_needs_no_grid_of_the_box():
    # 10 spheres of 1 mm in a 100 m box: once refused for its 10^15-cell occupancy grid
    centres, diameters = random_spheres(np.zeros(3), np.full(3, 100.0), np.zeros(3, bool), None, 10, 0.001, None,
                                        0, 10**5)
    assert len(diameters) == 10 and not len(first_overlaps(centres, 0.5 * diameters, np.zeros(3))[0])


# --------------------------------------------------------------------------- 4. lattice counts


BOX = {"min": [0.0, 0.0, 0.0], "max": [0.06, 0.06, 0.06]}


@pytest.mark.parametrize("counts", [[2**63, 1, 1], [2**64 + 5, 2, 2], [10**29, 10**29, 10**29],
                                    [100_000, 100_000, 100_000], [200_001, 1, 1], [1000, 201, 1], [0, 5, 5]])
def test_lattice_counts_past_int64_or_max_spheres_are_refused_in_one_line(counts):
    message = outcome(scene([{"lattice": {"box": BOX, "counts": counts}}], diameter=0.006))
    # each count 1 to 200000 by the schema's field, their product by the lattice's check: either line
    assert message in (
        f"particles.spheres[0].lattice.counts: got [{counts[0]}, {counts[1]}, {counts[2]}]; accepted: "
        f"integers >= 1 whose product is at most 200000 (the spheres of a scene)",
        f"particles.spheres[0].lattice.counts: got [{counts[0]}, {counts[1]}, {counts[2]}]; accepted: "
        f"null, or spheres per axis [nx, ny, nz], each 1 to 200000: the box split evenly")
    with pytest.raises(ValueError, match="^counts >= 1 whose product is at most 200000"):
        lattice_centres(np.zeros(3), np.full(3, 1e3), 1e-6, None, counts, 0.0, 0, 200_000)


def test_lattice_counts_past_int64_at_the_command_line_exit_2_with_one_line(tmp_path):
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(scene([{"lattice": {"box": BOX, "counts": [1, 1, 1]}}], diameter=0.006)))
    counts = f"particles.spheres.0.lattice.counts=[{2**63}, 1, 1]"
    result = CliRunner().invoke(cli, ["check", str(path), "--set", counts])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "particles.spheres[0].lattice.counts: got [9223372036854775808, 1, 1]" in lines[0]


def test_entrain_check_of_hostile_sphere_sources_answers_within_2_s(tmp_path):
    identical = csv_file(tmp_path, np.full((20_000, 3), 0.1), np.full(20_000, 0.0005), "identical.csv")
    small = small_lattice(40_000)
    spread = csv_file(tmp_path, np.vstack([small, [[0.15, 0.15, 0.15]]]), np.append(np.full(40_000, 0.0005), 0.02),
                      "spread.csv")
    cases = {
        "identical": scene([{"file": identical}]),
        "spread": scene([{"file": spread}]),
        "random": scene([{"random": {"box": {"min": [0, 0, 0], "max": [0.1, 0.1, 0.1]}, "solid_fraction": 0.3,
                                     "diameter_range": [0.001, 0.01]}}], domain=0.1),
        "inline": scene([{"position": [0.1, 0.1, 0.1], "diameter": 0.05}]
                        + [{"position": [0.1 + 0.0004 * k, 0.1, 0.1]} for k in range(200)]),
    }
    for name, data in cases.items():
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(data), encoding="utf-8")
        started = time.process_time()
        result = CliRunner().invoke(cli, ["check", str(path)])
        elapsed = time.process_time() - started
        assert elapsed < CHECK_BOUND_S, f"{name}: {elapsed:.2f} s"
        assert result.exit_code in (0, 2), (name, result.output, result.exception)
        if result.exit_code == 2:
            assert len(result.output.strip().splitlines()) == 1, result.output
        if name in ("identical", "inline"):
            assert result.exit_code == 2 and "got spheres that overlap" in result.output, result.output
