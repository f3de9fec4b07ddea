"""Issue 9, scene side: every probe example and every class gets a named regression test.

Classes (docs/reliability.md):

1. numbers: every number is finite and in a physical range before any
   arithmetic uses it, and the derived numbers (cells, steps, Courant and
   viscous numbers, DEM steps) are bounded, each refusal one line naming the key;
2. YAML: read strictly (core-schema scalars, no anchors, aliases or tags,
   bounded depth, size, node count and integer length, duplicate keys refused);
3. bounds on work: `entrain check` of any scene answers within 2 s and in
   bounded memory; nothing proportional to the mesh or the motion is built first;
4. the cost estimate: cells, memory and CPU time, printed by `entrain check`.

Time bounds below are bounds on hangs (the issue's 2 s), not benchmarks: the
measured times are milliseconds.
"""

from __future__ import annotations

import csv

import math
import os
import subprocess
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from workflow.cli import cli
from workflow.scene.derived import (
    MAX_CELLS,
    derive,
)
from workflow.errors import SceneError
from workflow.mesh import grade_axis, growth_cells, place_refined_box
from workflow.scene import (
    MAX_TIMEOUT,
    SineMotion,
    TableMotion,
    _fmt,
    builtin_scenes,
    load_scene,
    validate_scene,
)

ROOT = Path(__file__).resolve().parent.parent
ENTRAIN = ROOT / ".venv" / "bin" / "entrain"
CHECK_BOUND_S = 2.0  # issue 9: `entrain check` answers any scene within 2 s
MEMORY_BOUND_BYTES = 64 << 20  # the check of any scene: far below the 18 GiB it once tried
SETTLING = str(ROOT / "tests" / "data" / "scenes" / "settling-sphere.yaml")
TOP_KEYS = ("name", "description", "domain", "gravity", "fluid", "flow", "particles", "mesh", "ibm",
            "coupling", "dem", "run", "solver", "reference")


def refused(source: str | Path, *overrides: str) -> str:
    """The one-line SceneError of loading and deriving ``source`` with ``overrides``."""
    with pytest.raises(SceneError) as caught:
        derive(load_scene(source, overrides))
    message = str(caught.value)
    assert len(message.splitlines()) == 1, message
    assert ": got " in message and "; accepted: " in message, message
    return message


def _check(source: str | Path, overrides: tuple[str, ...]) -> str | None:
    try:
        derive(load_scene(source, overrides))
    except SceneError as error:
        return str(error)
    return None


def bounded_check(source: str | Path, *overrides: str) -> str | None:
    """load + derive within CHECK_BOUND_S and MEMORY_BOUND_BYTES; the refusal, or None.

    Timed on its own (tracemalloc slows Python several times), then traced for
    its peak Python and numpy allocations.
    """
    started = time.process_time()
    message = _check(source, overrides)
    elapsed = time.process_time() - started
    assert elapsed < CHECK_BOUND_S, f"{elapsed:.2f} s"
    tracemalloc.start()
    try:
        assert _check(source, overrides) == message
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < MEMORY_BOUND_BYTES, f"{peak / 2**20:.1f} MiB"
    return message


def scene_file(tmp_path: Path, text: str, name: str = "scene.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def base_text(name: str = "fixed-sphere-re20") -> str:
    return Path(builtin_scenes()[name]).read_text(encoding="utf-8")


# --------------------------------------------------------------------------- 1. numbers: the probe examples


def test_number_end_time_1e308_is_refused_by_its_range():
    assert refused("fixed-sphere-re20", "run.end_time=1e308").startswith(
        "run.end_time: got 1e+308; accepted: a time > 0, s, from 1e-9 to 1e6")


def test_number_inflow_velocity_1e308_is_refused_by_its_range():
    assert refused("fixed-sphere-re20", "flow.inflow_velocity=1e308").startswith(
        "flow.inflow_velocity: got 1e+308; accepted: a speed >= 0 along +x, m/s, at most 1000")


def test_number_subnormal_cfl_is_refused_before_dividing_by_it():
    assert refused("fixed-sphere-re20", "run.cfl=5e-324").startswith("run.cfl: got 4.94066e-324; accepted:")


def test_number_viscosity_1e308_is_refused_before_auto_correctors():
    assert refused("tencate-e4", "fluid.kinematic_viscosity=1e308").startswith(
        "fluid.kinematic_viscosity: got 1e+308; accepted: a kinematic viscosity > 0, m2/s, from 1e-8 to 100")


def test_number_hertz_young_modulus_1e300_is_refused_before_the_contact_time():
    message = refused(
        "tencate-e4", "particles.materials.nylon={model: hertz, young_modulus: 1e300, poisson_ratio: 0.3}"
    )
    assert message.startswith("particles.materials.nylon.young_modulus: got 1e+300; accepted:")
    assert "from 1e3 to 1e13" in message


def test_number_stiffest_hertz_material_gives_finite_dem_steps():
    # E = 1e13 Pa (twice diamond's): the Rayleigh step of a 15 mm sphere is ~1e-7 s;
    # finite, and within the DEM-step limit for E4's 260 fluid steps.
    derived = derive(load_scene(
        "tencate-e4", ["particles.materials.nylon={model: hertz, young_modulus: 1e13, poisson_ratio: 0.3}"]))
    assert 0 < derived.dem_time_step < 1e-6 and derived.dem_substeps * derived.steps < 1e10


def test_number_diameter_1e_minus_308_is_refused_at_once():
    assert bounded_check("fixed-sphere-re20", "particles.defaults.diameter=1e-308").startswith(
        "particles.defaults.diameter: got 1e-308; accepted: null or a diameter > 0, m, from 1e-6 to 1000")


@pytest.mark.parametrize("override, key", [
    ("gravity=[0, 0, -1e5]", "gravity"),
    ("fluid.density=1e-9", "fluid.density"),
    ("fluid.density=1e9", "fluid.density"),
    ("particles.defaults.density=1e300", "particles.defaults.density"),
    ("particles.materials.default.friction=1e3", "particles.materials.default.friction"),
    ("particles.materials.default.contact_time=1e-12", "particles.materials.default.contact_time"),
    ("particles.defaults.initial_velocity=[0, 0, -1e4]", "particles.defaults.initial_velocity"),
    ("coupling.timeout=1e308", "coupling.timeout"),
    ("domain.min=[-1e4, -0.05, -0.05]", "domain.min"),
    ("run.time_step=1e-300", "run.time_step"),
    ("dem.substeps=10000000", "dem.substeps"),
    ("mesh.max_cell_size=1e308", "mesh.max_cell_size"),
    ("mesh.refinement_margin=1e308", "mesh.refinement_margin"),
    ("solver.pressure.tolerance=5e-324", "solver.pressure.tolerance"),
    ("solver.velocity.max_iterations=100000", "solver.velocity.max_iterations"),
    ("solver.n_outer_correctors=1000000", "solver.n_outer_correctors"),
])
def test_number_out_of_its_physical_range_is_refused_naming_the_key(override, key):
    assert refused(SETTLING, override).startswith(f"{key}: got ")


@pytest.mark.parametrize("motion, key", [
    ("{kind: sine, amplitude: [1e308, 0, 0], frequency: 1}", "particles.defaults.motion.amplitude"),
    ("{kind: sine, amplitude: [0.001, 0, 0], frequency: 5e-324}", "particles.defaults.motion.frequency"),
    ("{kind: table, table: [[0, 0, 0, 0], [1e308, 1, 0, 0]]}", "particles.defaults.motion.table"),
    ("{kind: table, table: [[0, 1e308, 0, 0], [1, 1, 0, 0]]}", "particles.defaults.motion.table"),
    ("{kind: constant, angular_velocity: [0, 0, 1e300]}", "particles.defaults.motion.angular_velocity"),
])
def test_number_motion_amplitude_frequency_and_table_rows_are_bounded(motion, key):
    assert refused("sphere-at-rest", f"particles.defaults.motion={motion}").startswith(f"{key}: got ")


def test_number_tiny_gravity_is_accepted_and_finite():
    derived = derive(load_scene(SETTLING, ["gravity=[0, 0, -5e-324]"]))
    assert math.isfinite(derived.dem_time_step) and derived.dem_time_step > 0


def test_number_reference_value_zero_is_refused_before_dividing_by_it():
    assert refused("fixed-sphere-re20", "reference.value=0").startswith("reference.value: got 0; accepted: a number other than 0")


def test_number_coupling_timeout_limit_fits_the_platform_waits():
    # socket.settimeout / threading waits take at most threading.TIMEOUT_MAX s;
    # the C++ exchange client waits in int milliseconds.
    assert MAX_TIMEOUT < threading.TIMEOUT_MAX
    assert MAX_TIMEOUT * 1000 < 2**31 - 1
    assert load_scene("fixed-sphere-re20", [f"coupling.timeout={MAX_TIMEOUT}"]).coupling.timeout == MAX_TIMEOUT
    assert refused("fixed-sphere-re20", f"coupling.timeout={MAX_TIMEOUT * 1.01}").startswith("coupling.timeout: got ")


def test_number_description_is_one_line_of_bounded_length(tmp_path):
    two_lines = scene_file(tmp_path, base_text().replace("description: Fixed", 'description: "two\\nlines" #'))
    assert refused(two_lines).startswith("description: got 'two\\nlines'; accepted: one line of text")
    assert refused("fixed-sphere-re20", "description=" + "x" * 301).startswith("description: got 'xxx")


# --------------------------------------------------------------------------- 1. derived numbers


def test_derived_cells_beyond_the_32_bit_label_are_refused_naming_cells_per_diameter():
    message = bounded_check("fixed-sphere-re20", "mesh.cells_per_diameter=2000")
    assert message.startswith("mesh.cells_per_diameter: got 2000, which makes ")
    assert f"at most {MAX_CELLS} cells (OpenFOAM's 32-bit label)" in message


def test_derived_cells_beyond_the_label_from_a_large_domain_name_the_domain():
    message = bounded_check("fixed-sphere-re20", "domain.min=[-1000, -1000, -1000]", "domain.max=[1000, 1000, 1000]")
    assert message.startswith("domain: got [-1000, -1000, -1000] to [1000, 1000, 1000] m, which makes 1e+15 cells")


def test_derived_steps_beyond_a_billion_are_refused_naming_end_time():
    message = refused("fixed-sphere-re20", "run.end_time=1e6", "run.cfl=0.001")
    assert message.startswith("run.end_time: got 1e+06 s, which takes ")
    assert "at most 1e+09 time steps" in message


def test_derived_courant_number_beyond_100_is_refused_naming_time_step():
    # surface speed 100 rad/s x 5 mm = 0.5 m/s; 0.3 s steps on 1.25 mm cells: Courant 120
    message = refused("rotating-sphere", "particles.defaults.motion.angular_velocity=[0, 0, 100]", "run.time_step=0.3")
    assert message.startswith("run.time_step: got 0.3 s, a Courant number of 120 at 0.5 m/s")


def test_derived_viscous_number_beyond_1e6_is_refused():
    # 100 m2/s x 0.05 s / (1.25 mm)^2 = 3.2e6
    message = refused("sphere-at-rest", "fluid.kinematic_viscosity=100", "run.end_time=0.05", "run.time_step=0.05")
    assert message.startswith("run.time_step: got 0.05 s, a viscous number nu dt / h^2 of 3.2e+06; accepted:")


def test_derived_dem_steps_beyond_1e10_are_refused_naming_the_contact_time():
    message = refused("tencate-e4", "particles.materials.nylon.contact_time=1e-8", "run.end_time=100", "run.time_step=0.005")
    assert message.startswith("particles.materials.nylon.contact_time: got 1e-08 s, which takes ")
    assert "at most 1e+10 DEM steps" in message


def test_derived_peak_surface_speed_beyond_1000_m_s_is_refused():
    message = refused("sphere-at-rest", "particles.defaults.motion={kind: constant, angular_velocity: [0, 0, 1e4]}",
                      "domain.min=[-100, -100, -100]", "domain.max=[100, 100, 100]", "particles.defaults.diameter=1")
    assert message.startswith("particles.spheres[0].motion: got a peak surface speed |v| + |omega| R of 5000 m/s")


@pytest.mark.parametrize("name", ["fixed-sphere-re20", "tencate-e4"])
@pytest.mark.parametrize("extreme", ["1e308", "-1e308", "5e-324", "-5e-324", "1e-308", "0", "1e6", "-1e6"])
def test_derived_numbers_are_finite_or_refused_for_extremes_at_every_number(name, extreme):
    scene = load_scene(name)
    leaves = _number_leaves(yaml_data(scene))
    assert len(leaves) > 20
    for key, value in leaves:
        text = f"[{extreme}, {value[1]}, {value[2]}]" if isinstance(value, list) else extreme
        try:
            derived = derive(load_scene(name, [f"{key}={text}"]))
        except SceneError as error:
            message = str(error)  # the key set, or the one a cross-check holds against it
            assert len(message.splitlines()) == 1 and message.split(".")[0].split(":")[0] in TOP_KEYS, message
            continue
        values = [derived.time_step, derived.courant, derived.viscous_number, derived.estimated_cost_s,
                  derived.estimated_memory_bytes, derived.reynolds, derived.cell_size]
        assert all(math.isfinite(v) for v in values), (key, extreme, values)


def yaml_data(scene) -> dict:
    import yaml

    return yaml.safe_load(scene.to_yaml())


def _number_leaves(data: dict, prefix: str = "") -> list[tuple[str, object]]:
    leaves = []
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict):
            leaves += _number_leaves(value, dotted + ".")
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            leaves.append((dotted, value))
        elif isinstance(value, list) and len(value) == 3 and all(isinstance(v, (int, float)) for v in value):
            leaves.append((dotted, value))
    return leaves


# --------------------------------------------------------------------------- 2. YAML


def test_yaml_float_tag_is_refused():
    assert refused("fixed-sphere-re20", "run.end_time=!!float abc").startswith(
        "--set run.end_time: got the YAML tag !!float at line 1, column 1; accepted: plain YAML")


@pytest.mark.parametrize("tag", ["!!python/object:os.system x", "!!binary aGk=", "!!str 5", "!local x", "!!int 1e3"])
def test_yaml_explicit_tags_are_refused_naming_the_key(tmp_path, tag):
    path = scene_file(tmp_path, base_text().replace("name: fixed-sphere-re20", f"name: {tag}"))
    assert refused(path).startswith("name: got the YAML tag ")


def test_yaml_5000_digit_integer_is_refused_without_converting_it(tmp_path):
    path = scene_file(tmp_path, base_text().replace("cells_per_diameter: 12", "cells_per_diameter: " + "9" * 5000))
    assert refused(path).startswith("mesh.cells_per_diameter: got an integer of 5000 digits at line ")
    assert refused("fixed-sphere-re20", "mesh.cells_per_diameter=" + "1" * 31).startswith(
        "--set mesh.cells_per_diameter: got an integer of 31 digits")


def test_yaml_huge_integer_through_the_api_is_refused_before_pydantic():
    raw = yaml_data(load_scene("fixed-sphere-re20"))
    raw["mesh"]["cells_per_diameter"] = 10**5000
    with pytest.raises(SceneError, match=r"^mesh.cells_per_diameter: got an integer of about 5001 digits"):
        validate_scene(raw)


def test_yaml_recursive_alias_is_refused(tmp_path):
    path = scene_file(tmp_path, base_text() + "\nextra: &r [1, *r]\n")
    assert refused(path).startswith(f"scene {path}: got the anchor &r at line ")


def test_yaml_alias_bomb_is_refused_before_any_expansion(tmp_path):
    bomb = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{n}: &{n} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n" for p, n in zip("abcdefgh", "bcdefghi"))
    assert bounded_check(scene_file(tmp_path, bomb + base_text())).endswith("accepted: plain YAML: no anchors, aliases or tags")


def test_yaml_alias_reuse_is_refused(tmp_path):
    assert "got the anchor &v" in refused(scene_file(tmp_path, base_text() + "\nfoo: &v 1\nbar: *v\n"))
    assert "got the anchor &a" in refused("fixed-sphere-re20", "mesh.refined_box={min: &a [-0.02, -0.02, -0.02], max: *a}")


def test_yaml_5000_deep_nesting_is_refused(tmp_path):
    # libyaml's scanner stops at 1000 flow levels before the composer's 32 are reached
    path = scene_file(tmp_path, base_text() + "\ndeep: " + "[" * 5000 + "]" * 5000 + "\n")
    message = bounded_check(path)
    assert message.startswith(f"scene {path}: got ") and "nesting depth" in message
    block = base_text() + "\ndeep:" + "".join(f"\n{' ' * (i + 1)}k{i}:" for i in range(1000)) + " 1\n"
    assert "nested deeper than 32 levels" in bounded_check(scene_file(tmp_path, block))


def test_yaml_nesting_limit_is_32_levels(tmp_path):
    def nested(levels: int) -> str:
        return "deep: " + "[" * (levels - 1) + "]" * (levels - 1) + "\n"  # + the top mapping

    assert "no such key" in refused(scene_file(tmp_path, base_text() + nested(32)))
    assert "nested deeper than 32 levels" in refused(scene_file(tmp_path, base_text() + nested(33)))


@pytest.mark.parametrize("text", ["1:30", "0x10", "0o17", "1_000", "yes", "no", "on", "off", "Yes", "y"])
def test_yaml_1_1_forms_stay_strings_and_the_typed_field_refuses_them(text):
    assert refused("fixed-sphere-re20", f"mesh.cells_per_diameter={text}").startswith(
        f"mesh.cells_per_diameter: got '{text}'; accepted: an integer >= 6")


def test_yaml_1_1_booleans_are_not_booleans():
    assert refused("fixed-sphere-re20", "solver.momentum_predictor=yes").startswith(
        "solver.momentum_predictor: got 'yes'; accepted: true or false")
    assert load_scene("fixed-sphere-re20", ["solver.momentum_predictor=False"]).solver.momentum_predictor is False


def test_yaml_core_schema_numbers_are_numbers():
    scene = load_scene("fixed-sphere-re20", ["mesh.cells_per_diameter=012", "run.end_time=1e0", "fluid.density=+1E3"])
    assert scene.mesh.cells_per_diameter == 12  # YAML 1.2: decimal, not octal
    assert scene.run.end_time == 1.0 and scene.fluid.density == 1000.0


def test_yaml_duplicate_key_is_refused_naming_the_key_and_lines(tmp_path):
    path = scene_file(tmp_path, base_text().replace("  density: 1000.0\n", "  density: 1000.0\n  density: 998.0\n"))
    message = refused(path)
    assert message.startswith("fluid.density: got the key twice (lines 17 and 18); accepted: each key once")
    assert refused("fixed-sphere-re20", "mesh={cells_per_diameter: 8, cells_per_diameter: 9}").startswith(
        "--set mesh.cells_per_diameter: got the key twice")


def test_yaml_top_level_duplicate_key_is_refused(tmp_path):
    assert refused(scene_file(tmp_path, base_text() + "\nname: another\n")).startswith("name: got the key twice")


def test_yaml_merge_key_does_not_merge(tmp_path):
    assert refused(scene_file(tmp_path, base_text() + "\n<<: {name: x}\n")).startswith("'<<': got {name: 'x'}; accepted: no such key")


def test_yaml_keys_that_are_not_text_are_refused(tmp_path):
    assert "got the key 1 at line" in refused(scene_file(tmp_path, base_text() + "\n1: 2\n"))
    assert "got a list or mapping as a key" in refused(scene_file(tmp_path, base_text() + "\n? [a, b]\n: 1\n"))


def test_yaml_document_over_1_mib_is_refused_by_its_size_before_reading(tmp_path):
    path = tmp_path / "huge.yaml"
    with path.open("wb") as stream:  # sparse: 4 GiB long, no blocks written
        stream.truncate(4 << 30)
    started = time.process_time()
    assert refused(path).startswith(f"scene {path}: got a file of more than 1048576 bytes")
    assert time.process_time() - started < CHECK_BOUND_S


def test_yaml_set_value_over_1_mib_is_refused():
    assert refused("fixed-sphere-re20", "description=" + "x" * ((1 << 20) + 1)).startswith(
        "--set description: got more than 1048576 bytes of YAML")


def test_yaml_more_than_60000_values_are_refused(tmp_path):
    path = scene_file(tmp_path, base_text() + "\nx: [" + ",".join(["0"] * 300_000) + "]\n")
    assert bounded_check(path).startswith(f"scene {path}: got more than 60000 values")


def test_yaml_scene_that_is_not_a_regular_file_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    assert refused(fifo).startswith("scene: got ")  # reading a FIFO would block
    assert refused(tmp_path).startswith("scene: got ")


def test_yaml_scene_path_too_long_or_with_nul_is_refused():
    assert refused("/" + "d" * 5000 + ".yaml").startswith("scene: got '/ddd")
    assert refused("a\x00b.yaml").startswith("scene: got 'a\\x00b.yaml'")


def test_yaml_invalid_unicode_in_set_is_refused():
    assert refused("fixed-sphere-re20", "description=\ud800").startswith(
        "--set description: got text that is not valid Unicode")


def test_yaml_error_formatter_is_bounded_on_huge_deep_and_cyclic_values():
    cyclic: list = []
    cyclic.append(cyclic)
    deep: list = []
    for _ in range(100_000):
        deep = [deep]
    for value in (cyclic, deep, list(range(10**6)), {"k": "x" * 10**7}, 10**5000, np.zeros(10**6)):
        started = time.process_time()
        text = _fmt(value)
        assert time.process_time() - started < 0.05  # s: it stops after 100 characters
        assert len(text) <= 100 and "\n" not in text
    assert _fmt([1, "a  b", None, True, 2.5, {"x": (1, 2)}]) == "[1, 'a b', null, true, 2.5, {x: [1, 2]}]"


def test_yaml_odd_keys_are_quoted_and_cut_in_messages(tmp_path):
    message = refused(scene_file(tmp_path, base_text() + '\n"a\\nb": 1\n'))
    assert message.startswith("'a\\nb': got 1; accepted: no such key")
    # found by the fuzz suite: a key that does not start like a name is quoted too
    assert refused(scene_file(tmp_path, base_text() + "\n---x: 1\n")).startswith("'---x': got 1; accepted:")
    assert len(refused("fixed-sphere-re20", "k" * 5000 + "=1").partition(":")[0]) <= 110


# --------------------------------------------------------------------------- 3. bounds on work


ABSURD = [
    ("cells_per_diameter_1e9", "fixed-sphere-re20", ["mesh.cells_per_diameter=1000000000"], "mesh.cells_per_diameter"),
    ("cells_per_diameter_10000", "fixed-sphere-re20", ["mesh.cells_per_diameter=10000"], "mesh.cells_per_diameter"),
    ("domain_2_km", "fixed-sphere-re20", ["domain.min=[-1000, -1000, -1000]", "domain.max=[1000, 1000, 1000]"], "domain"),
    ("domain_2_km_uniform_dem", SETTLING, ["domain.min=[-1000, -1000, -1000]", "domain.max=[1000, 1000, 1000]"],
     "domain"),
    ("diameter_1e-308", "fixed-sphere-re20", ["particles.defaults.diameter=1e-308"], "particles.defaults.diameter"),
    ("diameter_1e-6", "fixed-sphere-re20", ["particles.defaults.diameter=1e-6"], "domain"),
    ("sine_1e12_hz", "moving-sphere", ["particles.defaults.motion={kind: sine, amplitude: [0.001, 0, 0], frequency: 1e12}"],
     "particles.defaults.motion.frequency"),
    ("expansion_1_plus_1e-16", "fixed-sphere-re20", ["mesh.max_expansion=1.0000000000000002"], None),
    ("max_cell_one_uniform_cell", "fixed-sphere-re20", ["mesh.max_cell_size=0.08333333333333333"], None),
    ("end_time_1e6_cfl_0.001", "fixed-sphere-re20", ["run.end_time=1e6", "run.cfl=0.001"], "run.end_time"),
]


@pytest.mark.parametrize("source, overrides, key", [a[1:] for a in ABSURD], ids=[a[0] for a in ABSURD])
def test_bounds_check_of_an_absurd_scene_is_fast_and_small(source, overrides, key):
    message = bounded_check(source, *overrides)
    if key is not None:
        assert message is not None and message.startswith(f"{key}: got "), message


def test_bounds_sine_at_1_mhz_over_a_long_run_is_judged_in_closed_form():
    # 1e6 Hz for 1000 s: 4e9 quarter periods, which the check once enumerated.
    overrides = ["particles.defaults.motion={kind: sine, amplitude: [1e-9, 0, 0], frequency: 1e6}",
                 "run.end_time=1000", "run.time_step=0.001"]
    assert bounded_check("sphere-at-rest", *overrides) is None


def test_bounds_table_motion_of_10000_rows_is_judged_vectorised(tmp_path):
    rows = ", ".join(f"[{i * 1e-4:.4f}, {(-1) ** i * 1e-3}, 0, {1e-3 if i % 3 else -1e-3}]" for i in range(10_000))
    text = base_text().replace("motion: {kind: fixed}", f"motion: {{kind: table, table: [{rows}]}}")
    assert bounded_check(scene_file(tmp_path, text)) is None  # once ~n^2.8: 13 s at 400 rows


def test_bounds_table_of_more_than_10000_rows_is_refused():
    rows = ", ".join(f"[{i}, 0, 0, 0]" for i in range(10_001))
    assert refused("sphere-at-rest", f"particles.defaults.motion={{kind: table, table: [{rows}]}}").startswith(
        "particles.defaults.motion.table: got [[0, 0, 0, 0], [1, 0, 0, 0]")


def test_bounds_sine_path_bounds_match_dense_sampling():
    rng = np.random.default_rng(9)
    for _ in range(200):
        motion = SineMotion(kind="sine", amplitude=tuple(rng.uniform(-1, 1, 3)), frequency=float(rng.uniform(0.1, 3)))
        end = float(rng.uniform(0.01, 2))
        lo, hi = motion.path_bounds((0.1, 0.2, 0.3), end)
        t = np.linspace(0, end, 20001)
        samples = 0.1 + np.outer(np.sin(2 * np.pi * motion.frequency * t), motion.amplitude) + [0, 0.1, 0.2]
        # sampling misses the peak by at most (A w dt)^2 / 2: below 1e-5 here
        np.testing.assert_allclose(lo, samples.min(axis=0), atol=1e-5)
        np.testing.assert_allclose(hi, samples.max(axis=0), atol=1e-5)
        # and the closed form is exact: every sample lies inside it
        assert np.all(lo <= samples.min(axis=0) + 1e-12) and np.all(hi >= samples.max(axis=0) - 1e-12)


def test_bounds_table_path_bounds_and_peak_speed_match_dense_integration():
    rng = np.random.default_rng(10)
    for _ in range(50):
        times = np.sort(rng.uniform(-0.5, 3, 12))
        table = tuple((float(t), *map(float, rng.uniform(-1, 1, 3))) for t in np.unique(times))
        motion = TableMotion(kind="table", table=table)
        end = float(rng.uniform(0.1, 3.5))
        lo, hi = motion.path_bounds((0, 0, 0), end)
        knots = [r[0] for r in table if 0 < r[0] < end]
        t = np.unique(np.concatenate((np.linspace(0, end, 40001), knots)))
        velocity = np.column_stack([np.interp(t, [r[0] for r in table], [r[a] for r in table]) for a in (1, 2, 3)])
        path = np.vstack((np.zeros(3), np.cumsum(0.5 * (velocity[1:] + velocity[:-1]) * np.diff(t)[:, None], axis=0)))
        np.testing.assert_allclose(lo, path.min(axis=0), atol=2e-4)  # the sampled path's own error
        np.testing.assert_allclose(hi, path.max(axis=0), atol=2e-4)
        assert motion.peak_speed(end, 0.0) == pytest.approx(np.linalg.norm(velocity, axis=1).max(), rel=1e-12)
        np.testing.assert_allclose(motion.position_at((0, 0, 0), end), path[-1], atol=2e-4)


def test_bounds_grading_of_a_2_km_axis_is_closed_form_and_lazy():
    h = 1e-6 / 12
    started = time.process_time()
    lo, hi = place_refined_box(-1000.0, 1000.0, -2e-6, 2e-6, h, 1.2, 2e-6)
    axis = grade_axis(-1000.0, 1000.0, lo, hi, h, 1.2, 2e-6)
    assert time.process_time() - started < 0.5
    assert axis.cells == pytest.approx(2000 / 2e-6, rel=1e-3)  # ~1e9 cells of the capped size
    assert sum(s.length for s in axis.sections) == pytest.approx(2000.0, rel=1e-12)
    assert "cell_sizes" not in axis.__dict__  # nothing per cell was built


def test_bounds_placement_with_cells_capped_at_h_does_not_scan_the_axis():
    # max_cell = h: only whole numbers of cells can be graded; the search once tried every size.
    h = 1e-3
    started = time.process_time()
    with pytest.raises(ValueError, match="no uniform box"):
        place_refined_box(0.0, 1000.0000005, 0.0105, 0.0205, h, 1.2, h)
    assert time.process_time() - started < 0.5


def test_bounds_growth_in_closed_form_matches_the_cell_by_cell_sum():
    h, gap = 1e-4, 3.0  # ~15000 cells at the cap of 2e-4 m, beyond the cell-by-cell limit
    cells = growth_cells(gap, h, 1.2, 2e-4)
    assert len(cells) > 4096
    assert math.fsum(cells) == pytest.approx(gap, rel=1e-9)
    ratios = np.diff(cells) / np.array(cells[:-1])
    assert cells[0] <= 1.2 * h * (1 + 1e-12) and np.all(ratios >= -1e-12) and np.all(ratios <= 0.2 + 1e-12)
    # the closed form (geometric series, then the cap) against the cell-by-cell sum, past 4096 cells
    from workflow.mesh import _total

    for n, q in ((5000, 1.0001), (15_000, 1.05), (50_000, 1.2)):
        with np.errstate(over="ignore"):  # 1.2**50000 is inf, capped like any other
            by_cell = np.minimum(h * q ** np.arange(1, n + 1), 2e-4).sum()
        assert _total(n, q, h, 2e-4) == pytest.approx(by_cell, rel=1e-12)


def test_bounds_derive_never_builds_per_cell_arrays():
    derived = derive(load_scene("fixed-sphere-re20"))
    assert all("cell_sizes" not in axis.__dict__ for axis in derived.grading)
    assert len(derived.grading[0].cell_sizes) == derived.cells_per_axis[0]  # on demand, still right


# --------------------------------------------------------------------------- through the CLI


CLI_PROBES = [
    (["fixed-sphere-re20", "--set", "run.end_time=1e308"], "run.end_time"),
    (["fixed-sphere-re20", "--set", "flow.inflow_velocity=1e308"], "flow.inflow_velocity"),
    (["fixed-sphere-re20", "--set", "run.cfl=5e-324"], "run.cfl"),
    (["tencate-e4", "--set", "fluid.kinematic_viscosity=1e308"], "fluid.kinematic_viscosity"),
    (["tencate-e4", "--set", "particles.materials.nylon={model: hertz, young_modulus: 1e300, poisson_ratio: 0.3}"],
     "particles.materials.nylon.young_modulus"),
    (["fixed-sphere-re20", "--set", "particles.defaults.diameter=1e-308"], "particles.defaults.diameter"),
    (["fixed-sphere-re20", "--set", "mesh.cells_per_diameter=1000000000"], "mesh.cells_per_diameter"),
    (["moving-sphere", "--set", "particles.defaults.motion={kind: sine, amplitude: [0.001, 0, 0], frequency: 1e12}"],
     "particles.defaults.motion.frequency"),
    (["fixed-sphere-re20", "--set", "domain.min=[-1000,-1000,-1000]", "--set", "domain.max=[1000,1000,1000]"], "domain"),
    (["fixed-sphere-re20", "--set", "coupling.timeout=1e308"], "coupling.timeout"),
    (["fixed-sphere-re20", "--set", "run.end_time=1:30"], "run.end_time"),
    (["fixed-sphere-re20", "--set", "mesh.cells_per_diameter=0x10"], "mesh.cells_per_diameter"),
    (["fixed-sphere-re20", "--set", "run.end_time=!!float abc"], "--set run.end_time"),
    (["fixed-sphere-re20", "--set", "mesh.refined_box=&r [1, *r]"], "--set mesh.refined_box"),
    (["fixed-sphere-re20", "--set", "mesh.cells_per_diameter=" + "9" * 5000], "--set mesh.cells_per_diameter"),
]


@pytest.mark.parametrize("args, key", CLI_PROBES, ids=[" ".join(a[2:])[:60] for a, _ in CLI_PROBES])
def test_cli_probe_is_refused_in_one_line_with_exit_2(args, key):
    started = time.process_time()
    result = CliRunner().invoke(cli, ["check", *args])
    assert time.process_time() - started < CHECK_BOUND_S
    assert result.exit_code == 2, (result.stdout, result.stderr)
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"entrain: error: {key}: got "), result.stderr
    assert result.stdout == ""


def test_cli_real_process_refuses_a_5000_digit_integer_in_one_line(tmp_path):
    path = scene_file(tmp_path, base_text().replace("cells_per_diameter: 12", "cells_per_diameter: " + "9" * 5000))
    done = subprocess.run([str(ENTRAIN), "check", str(path)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.splitlines() == [
        "entrain: error: mesh.cells_per_diameter: got an integer of 5000 digits at line 29, column 23; "
        "accepted: at most 30 digits"]


# --------------------------------------------------------------------------- 4. the cost estimate


def _memory_calibration() -> list[dict]:
    path = Path(__file__).resolve().parent.parent / "benchmarks" / "results" / "memory_calibration.csv"
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


@pytest.mark.parametrize("row", _memory_calibration(), ids=lambda row: f"cpd{row['cells_per_diameter']}")
def test_cost_memory_estimate_covers_the_measured_peak_within_5_percent(row):
    # pimpleFoam's VmHWM measured by benchmarks/memory_calibration.py (the committed table):
    # the estimate of the same mesh errs high, by less than 5 %.
    scene = load_scene("fixed-sphere-re20", [f"mesh.cells_per_diameter={row['cells_per_diameter']}"])
    derived = derive(scene)
    assert derived.cells == int(row["cells"])
    measured = int(row["vmhwm_kib"]) * 1024
    assert measured <= derived.estimated_memory_bytes <= 1.05 * measured


def test_cost_check_prints_cells_memory_and_cpu_time():
    result = CliRunner().invoke(cli, ["check", "fixed-sphere-re20"])
    assert result.exit_code == 0, result.stderr
    derived = derive(load_scene("fixed-sphere-re20"))
    memory = derived.estimated_memory_bytes / 2**20
    assert f"cells               {derived.cells}" in result.stdout
    assert f"estimated memory    {memory:.3g} MiB" in result.stdout
    assert f"estimated cost      {derived.estimated_cost_s:.3g} s of CPU time" in result.stdout


def test_cost_memory_of_a_large_mesh_prints_in_gib():
    result = CliRunner().invoke(cli, ["check", "fixed-sphere-re20", "--set", "mesh.cells_per_diameter=48"])
    assert result.exit_code == 0, result.stderr
    assert " GiB  (pimpleFoam's peak resident memory" in result.stdout

