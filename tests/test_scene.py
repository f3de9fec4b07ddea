"""Scene schema, overrides, one-line errors, and derived numbers (unit tier)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from workflow.scene.derived import derive, stencil_reach
from workflow.errors import SceneError
from workflow.scene.arrays import DEM_MOVED
from workflow.scene import (
    ConstantMotion,
    FixedMotion,
    Scene,
    SineMotion,
    TableMotion,
    builtin_scenes,
    load_scene,
)

BUILTINS = ["fixed-sphere-re20", "fixed-sphere-re100", "sphere-at-rest", "moving-sphere", "rotating-sphere", "tencate-e1", "tencate-e4",
            "channel-les", "open-channel-les", "bedload-laminar-a1", "bedload-laminar-a2", "fixed-bed-channel",
            "smooth-channel-dns", "ji2013-mini", "ji2013"]


def refused(source: str, *overrides: str) -> str:
    with pytest.raises(SceneError) as caught:
        load_scene(source, overrides)
    message = str(caught.value)
    assert "\n" not in message
    return message


# --------------------------------------------------------------------------- loading


def test_builtin_scenes_are_named_after_their_files():
    scenes = builtin_scenes()
    assert sorted(scenes) == sorted(BUILTINS)
    for name, path in scenes.items():
        scene = load_scene(path)
        assert scene.name == name
        assert scene.description


@pytest.mark.parametrize("name", BUILTINS)
def test_resolved_yaml_round_trips(name, tmp_path):
    scene = load_scene(name)
    path = tmp_path / "scene.yaml"
    path.write_text(scene.to_yaml())
    assert load_scene(path) == scene
    resolved = yaml.safe_load(path.read_text())
    # every default is filled in
    assert resolved["ibm"] == {"kernel": "roma3", "forcing_iterations": 2, "retraction": 0.4, "internal_fluid": "eulerian",
                               "probe_offset": [-0.75, 0.0, 0.65]}
    assert resolved["mesh"]["max_expansion"] == 1.2
    # theirs (the fixed spheres', Biegert's CFL 0.1 for the laminar beds), or the default
    assert resolved["run"]["cfl"] == (0.9 if name.startswith("fixed-sphere") else 0.1 if name.startswith("bedload")
                                      else 0.5)


def test_exponent_without_dot_is_a_number(tmp_path):
    text = Path(builtin_scenes()["fixed-sphere-re100"]).read_text()
    path = tmp_path / "s.yaml"
    path.write_text(text.replace("kinematic_viscosity: 1.0e-5", "kinematic_viscosity: 1e-5"))
    assert load_scene(path).fluid.kinematic_viscosity == 1e-5


def test_overrides_are_yaml_values():
    scene = load_scene(
        "moving-sphere",
        ["particles.spheres.0.position=[0,0,0.001]", "run.time_step=1e-3", "flow.inflow_velocity=0.01"],
    )
    assert scene.particles.spheres[0].position == (0.0, 0.0, 0.001)
    np.testing.assert_array_equal(scene.derived.particles.position, [[0.0, 0.0, 0.001]])
    assert scene.run.time_step == 1e-3
    assert scene.flow.inflow_velocity == 0.01


def test_override_into_absent_optional_section():
    scene = load_scene(
        "sphere-at-rest",
        ["mesh.refined_box={min: [-0.02, -0.02, -0.02], max: [0.02, 0.02, 0.02]}"],
    )
    assert scene.mesh.refined_box is not None
    assert scene.mesh.refined_box.max == (0.02, 0.02, 0.02)


def test_override_switches_motion_kind():
    scene = load_scene(
        "sphere-at-rest", ["particles.defaults.motion.kind=sine", "particles.defaults.motion.amplitude=[0.001,0,0]",
                           "particles.defaults.motion.frequency=2"]
    )
    assert isinstance(scene.particles.defaults.motion, SineMotion)
    assert isinstance(scene.derived.particles.motions[0], SineMotion)


def test_unknown_override_key_is_named():
    message = refused("moving-sphere", "particles.colour=red")
    assert message.startswith("--set particles.colour: got an unknown key;")
    assert "defaults, materials, spheres" in message


def test_old_particle_keys_are_refused_naming_what_replaces_them():
    message = refused("moving-sphere", "particle.position=[0, 0, 0]")
    assert message.startswith("--set particle.position: got a key of the one-particle form; accepted: "
                              "particles.spheres.0.position")
    assert refused("moving-sphere", "particle.density=2000").split("accepted: ")[1].startswith(
        "particles.defaults.density")
    assert "particles.materials.NAME.friction" in refused("tencate-e4", "particle.material.friction=0.1")


def test_override_without_equals_sign():
    assert refused("moving-sphere", "run.end_time").startswith("--set: got 'run.end_time'")


def test_unknown_scene_lists_builtins():
    message = refused("no-such-scene")
    assert message.startswith("scene: got 'no-such-scene'")
    assert "fixed-sphere-re20" in message


def test_yaml_syntax_error_is_one_line(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: [unclosed\n")
    assert "not YAML" in refused(str(path))


def test_yaml_that_is_not_a_mapping(tmp_path):
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    assert "accepted: a YAML mapping" in refused(str(path))


# --------------------------------------------------------------------------- messages

# (override, the exact start of the message, something the 'accepted' part says)
BAD_VALUES = [
    ("mesh.cells_per_diameter=4", "mesh.cells_per_diameter: got 4; accepted: an integer >= 6",
     "at least 6 cells per diameter"),
    ("mesh.cells_per_diameter=12.5", "mesh.cells_per_diameter: got 12.5;", "integer"),
    ("dem.backend=foo", "dem.backend: got 'foo'; accepted: prescribed or yade", "prescribed or yade"),
    ("dem.backend=liggghts", "dem.backend: got 'liggghts';", "liggghts is not available yet"),
    ("fluid.density=-1", "fluid.density: got -1;", "> 0"),
    ("fluid.density=abc", "fluid.density: got 'abc';", "> 0"),
    ("fluid.kinematic_viscosity=true", "fluid.kinematic_viscosity: got true;", "> 0"),
    ("particles.spheres.0.position=[0,0]", "particles.spheres[0].position: got [0, 0];", "three numbers"),
    ("particles.spheres.0.position=[0,x,0]", "particles.spheres[0].position: got [0, 'x', 0];", "three numbers"),
    ("mesh.max_expansion=1.5", "mesh.max_expansion: got 1.5;", "1 < r <= 1.3"),
    ("mesh.refinement_margin=-1", "mesh.refinement_margin: got -1;", ">= 0"),
    ("ibm.kernel=peskin", "ibm.kernel: got 'peskin';", "roma3 or peskin4"),
    ("ibm.forcing_iterations=21", "ibm.forcing_iterations: got 21;", "1..20"),
    ("ibm.retraction=1.5", "ibm.retraction: got 1.5;", "0..1"),
    ("ibm.internal_fluid=solid", "ibm.internal_fluid: got 'solid';", "eulerian"),
    ("ibm.probe_offset=[0, 0, 11]", "ibm.probe_offset: got [0, 0, 11];", "in particle diameters"),
    ("ibm.probe_offset=[-0.75, 0.65]", "ibm.probe_offset: got [-0.75, 0.65];", "three numbers [x, y, z]"),
    ("ibm.probe_offset=[0, 0, true]", "ibm.probe_offset: got [0, 0, true];", "each from -10 to 10"),
    ("run.max_courant=0", "run.max_courant: got 0;", "null (no check) or a Courant number > 0"),
    ("solver.n_correctors=many", "solver.n_correctors: got 'many';", "or auto"),
    ("reference={name: a, quantity: torque, value: 1, source: b, metric: curve_l2_error}",
     "reference.metric: got 'curve_l2_error';", "together with reference.curve"),
    ("coupling.transport=pipe", "coupling.transport: got 'pipe';", "socket or file"),
    ("coupling.socket=udp", "coupling.socket: got 'udp';", "unix or tcp"),
    ("coupling.timeout=0", "coupling.timeout: got 0;", "> 0"),
    ("run.cfl=2", "run.cfl: got 2;", "0 < c <= 1"),
    ("run.end_time=0", "run.end_time: got 0;", "> 0"),
    ("run.output_every=0", "run.output_every: got 0;", ">= 1"),
    ("solver.momentum_predictor=maybe", "solver.momentum_predictor: got 'maybe';", "true or false"),
    ("solver.turbulence=kOmegaSST", "solver.turbulence: got 'kOmegaSST';", "laminar"),
    ("solver.n_correctors=0", "solver.n_correctors: got 0;", ">= 1"),
    ("name=a/b", "name: got 'a/b';", "letters"),
    ("particles.defaults.motion.kind=spin", "particles.defaults.motion.kind: got 'spin';", "fixed, constant, sine or table"),
    ("particles.defaults.motion.velocity=[1,0,0]", "particles.defaults.motion.velocity: got [1, 0, 0];",
     "no such key (particles.defaults.motion of kind fixed takes kind)"),
    ("particles.defaults.motion={kind: constant, amplitude: [1, 0, 0]}", "particles.defaults.motion.amplitude: got [1, 0, 0];",
     "no such key (particles.defaults.motion of kind constant takes kind, velocity, angular_velocity)"),
    ("particles.defaults.motion={kind: sine, amplitude: [0.001, 0, 0]}",
     "particles.defaults.motion.frequency: got nothing (the key is required);", "Hz"),
    ("particles.defaults.motion={kind: table, table: [[0, 0, 0, 0], [0, 1, 0, 0]]}",
     "particles.defaults.motion.table: got [[0, 0, 0, 0], [0, 1, 0, 0]];", "t strictly increasing"),
    ("reference={name: a, quantity: lift, value: 1, source: b}", "reference.quantity: got 'lift';",
     "drag_coefficient"),
    ("run=5", "run: got 5;", "end_time"),
]


@pytest.mark.parametrize("override, start, accepted", BAD_VALUES, ids=[b[0] for b in BAD_VALUES])
def test_bad_value_is_one_line_naming_key_value_and_accepted(override, start, accepted):
    message = refused("sphere-at-rest", override)
    assert message.startswith(start), message
    assert "accepted: " in message
    assert accepted in message.split("accepted: ", 1)[1], message


def test_missing_required_key(tmp_path):
    raw = yaml.safe_load(Path(builtin_scenes()["sphere-at-rest"]).read_text())
    del raw["particles"]["defaults"]["diameter"]
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(raw))
    assert refused(str(path)).startswith("particles.spheres[0].diameter: got nothing; accepted: a diameter")


def test_unknown_key_in_file(tmp_path):
    raw = yaml.safe_load(Path(builtin_scenes()["sphere-at-rest"]).read_text())
    raw["fluid"]["colour"] = "blue"
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(raw))
    message = refused(str(path))
    assert message.startswith("fluid.colour: got 'blue'; accepted: no such key")
    assert "density, kinematic_viscosity" in message


# --------------------------------------------------------------------------- cross-checks


def test_domain_max_must_exceed_min():
    message = refused("sphere-at-rest", "domain.max=[0.03, 0.03, -0.04]")
    assert message.startswith("domain.max: got [0.03, 0.03, -0.04]; accepted: above domain.min")
    assert "(not on z)" in message


def test_particle_cutting_a_wall():
    message = refused("sphere-at-rest", "particles.spheres.0.position=[0, 0, 0.028]")
    assert message.startswith("particles.spheres[0].position: got [0, 0, 0.028]; accepted:")
    assert "radius 0.005 m" in message


def test_particle_outside_domain():
    assert refused("sphere-at-rest", "particles.spheres.0.position=[1, 0, 0]").startswith("particles.spheres[0].position: got [1, 0, 0]")


def test_marker_stencil_may_cross_a_wall_when_the_uniform_box_reaches_it():
    # 8 cells per diameter, h = 1.25 mm: reach = 5 mm + 2.5 h = 8.125 mm; the
    # centre 6 mm from the wall at z = 0.03: the stencil crosses the wall, which
    # the library handles (it drops the points beyond), so the scene is
    # accepted and the uniform box extends to that wall.
    scene = load_scene("sphere-at-rest", ["particles.spheres.0.position=[0, 0, 0.024]"])
    lo, hi = derive(scene).refined_box
    assert hi[2] == pytest.approx(scene.domain.max[2], abs=1e-12)


def test_given_refined_box_must_reach_the_wall_the_stencil_crosses():
    message = refused(
        "sphere-at-rest", "particles.spheres.0.position=[0, 0, 0.024]",
        "mesh.refined_box={min: [-0.01, -0.01, 0.01], max: [0.01, 0.01, 0.0275]}",
    )
    assert message.startswith("mesh.refined_box: got z from 0.01 to 0.0275 m; accepted:")
    assert "0.03 m at least" in message


def test_motion_path_must_stay_inside():
    # 0.05 m/s for 1 s takes the centre 50 mm along x; the wall is 35 mm away.
    message = refused("moving-sphere", "run.end_time=1.0")
    assert message.startswith("particles.spheres[0].motion: got a path reaching x = ")
    assert "run.end_time" in message


def test_given_refined_box_must_cover_the_stencils():
    message = refused("sphere-at-rest", "mesh.refined_box={min: [-0.007, -0.02, -0.02], max: [0.02, 0.02, 0.02]}")
    assert message.startswith("mesh.refined_box: got x from -0.007 to 0.02 m; accepted: a box covering")


def test_given_refined_box_must_be_inside_the_domain():
    message = refused("sphere-at-rest", "mesh.refined_box={min: [-0.02, -0.02, -0.02], max: [0.02, 0.02, 0.04]}")
    assert message.startswith("mesh.refined_box: got z from -0.02 to 0.04 m; accepted: a box inside the domain")


def test_refined_box_max_above_min():
    assert refused(
        "sphere-at-rest", "mesh.refined_box={min: [0.02, -0.02, -0.02], max: [-0.02, 0.02, 0.02]}"
    ).startswith("mesh.refined_box.max: got [-0.02, 0.02, 0.02]; accepted: above")


def test_periodic_axis_must_hold_whole_cells():
    # 0.061 m / 1.25 mm = 48.8 cells
    message = refused("sphere-at-rest", "domain.max=[0.031, 0.03, 0.03]", "domain.periodic=[true, false, false]")
    assert message.startswith("domain: got a periodic x length of 0.061 m")
    assert "whole number of cells" in message


def test_inflow_needs_a_non_periodic_x():
    message = refused("fixed-sphere-re20", "domain.periodic=[true, false, false]")
    assert message.startswith("flow.inflow_velocity: got 0.1; accepted: null when domain.periodic[0] is true")


def test_nothing_moving_needs_a_time_step():
    message = refused("sphere-at-rest", "run.time_step=null")
    assert message.startswith("run.time_step: got null; accepted: a time step > 0")


def test_max_cell_size_at_least_one_cell():
    assert refused("sphere-at-rest", "mesh.max_cell_size=0.1").startswith(
        "mesh.max_cell_size: got 0.1; accepted: >= 1/mesh.cells_per_diameter = 0.125"
    )


# --------------------------------------------------------------------------- particles and motion


def test_particle_arrays_of_a_builtin_scene():
    particles = load_scene("moving-sphere").derived.particles
    assert particles.count == 1 and particles.id.tolist() == [0]
    assert particles.diameter.tolist() == [0.01] and particles.radius.tolist() == [0.005]
    assert particles.density.tolist() == [2650.0]
    np.testing.assert_array_equal(particles.position, [[0.0, 0.0, 0.0]])
    assert particles.fixed.tolist() == [False]
    assert isinstance(particles.motions[particles.motion[0]], ConstantMotion)
    at_rest = load_scene("sphere-at-rest").derived.particles
    assert at_rest.fixed.tolist() == [True] and isinstance(at_rest.motions[at_rest.motion[0]], FixedMotion)


def test_constant_motion():
    motion = ConstantMotion(kind="constant", velocity=(0.05, 0.0, -0.01))
    np.testing.assert_allclose(motion.position_at((1.0, 0.0, 0.0), 2.0), [1.1, 0.0, -0.02])
    lo, hi = motion.path_bounds((0, 0, 0), 2.0)
    np.testing.assert_allclose(lo, [0, 0, -0.02])
    np.testing.assert_allclose(hi, [0.1, 0, 0])


def test_sine_motion_and_its_bounds():
    motion = SineMotion(kind="sine", amplitude=(0.002, 0.0, -0.001), frequency=5.0)
    # quarter period 0.05 s: x peaks at +A
    np.testing.assert_allclose(motion.position_at((0, 0, 0), 0.05), [0.002, 0, -0.001], atol=1e-15)
    np.testing.assert_allclose(motion.velocity_at(0.0), [0.002 * 2 * math.pi * 5, 0, -0.001 * 2 * math.pi * 5])
    lo, hi = motion.path_bounds((0, 0, 0), 0.06)  # past the first peak, not the trough
    np.testing.assert_allclose(lo, [0, 0, -0.001], atol=1e-15)
    np.testing.assert_allclose(hi, [0.002, 0, 0], atol=1e-15)
    lo, hi = motion.path_bounds((0, 0, 0), 1.0)
    np.testing.assert_allclose(lo, [-0.002, 0, -0.001], atol=1e-15)
    assert motion.peak_speed(1.0, 0.005) == pytest.approx(2 * math.pi * 5 * math.hypot(0.002, 0.001))


def test_table_motion_integrates_exactly():
    # v_x: 0 at t=0 rising to 1 at t=1, then falling to -1 at t=3; held after.
    motion = TableMotion(kind="table", table=((0, 0, 0, 0), (1, 1, 0, 0), (3, -1, 0, 0)))
    assert motion.velocity_at(2.0)[0] == pytest.approx(0.0)
    # x(1) = 0.5; x(2) = 0.5 + 0.5 = 1.0; x(3) = 1.0 - 0.5 = 0.5; x(4) = 0.5 - 1 = -0.5
    for t, x in [(1.0, 0.5), (2.0, 1.0), (3.0, 0.5), (4.0, -0.5)]:
        assert motion.position_at((0, 0, 0), t)[0] == pytest.approx(x)
    lo, hi = motion.path_bounds((0, 0, 0), 2.5)
    assert hi[0] == pytest.approx(1.0)  # the turning point at t = 2
    assert lo[0] == pytest.approx(0.0)
    assert motion.peak_speed(4.0, 0.0) == pytest.approx(1.0)


# --------------------------------------------------------------------------- derived numbers


def test_reynolds_numbers_by_hand():
    assert derive(load_scene("fixed-sphere-re20")).reynolds == pytest.approx(0.1 * 0.01 / 5e-5)  # 20
    assert derive(load_scene("fixed-sphere-re100")).reynolds == pytest.approx(100.0)
    assert derive(load_scene("moving-sphere")).reynolds == pytest.approx(0.05 * 0.01 / 1e-5)  # 50
    assert derive(load_scene("sphere-at-rest")).reynolds == 0.0


def test_markers_by_hand():
    # 12 cells per diameter, retraction 0.4 (the default): pi * (12 - 0.8)^2 = 394.08 -> 394
    assert derive(load_scene("fixed-sphere-re20")).markers_per_particle == 394
    # 8 cells per diameter, retraction 0.3: pi * 7.4^2 = 172.03 -> 172
    assert derive(load_scene("sphere-at-rest", ["ibm.retraction=0.3"])).markers_per_particle == 172
    # no retraction: pi * 12^2 = 452.39 -> 452
    assert derive(load_scene("fixed-sphere-re20", ["ibm.retraction=0"])).markers_per_particle == 452


def test_time_step_from_cfl():
    derived = derive(load_scene("moving-sphere"))
    # h = 1.25 mm; dt = 0.5 * 1.25e-3 / 0.05 = 12.5 ms; 0.1 s / 12.5 ms = 8 steps
    assert derived.cell_size == pytest.approx(1.25e-3)
    assert derived.time_step == pytest.approx(0.0125)
    assert derived.steps == 8
    assert derived.courant == pytest.approx(0.5)


def test_given_time_step_is_reduced_to_whole_steps():
    derived = derive(load_scene("sphere-at-rest", ["run.time_step=0.0011"]))
    # 0.005 / 0.0011 = 4.55 -> 5 steps of 1 ms
    assert derived.steps == 5
    assert derived.time_step == pytest.approx(0.001)
    assert derived.end_time == pytest.approx(0.005)


def test_cfl_time_step_is_reduced_not_enlarged():
    derived = derive(load_scene("fixed-sphere-re20"))
    assert derived.time_step <= 0.5 * derived.cell_size / 0.1 * (1 + 1e-12)
    assert derived.steps * derived.time_step == pytest.approx(1.5)


def test_refined_box_is_snapped_and_covers_the_path():
    scene = load_scene("moving-sphere")
    derived = derive(scene)
    lo, hi = derived.refined_box
    h = derived.cell_size
    cells = (hi - lo) / h
    np.testing.assert_allclose(cells, np.round(cells), atol=1e-9)
    assert np.all(lo >= np.array(scene.domain.min)) and np.all(hi <= np.array(scene.domain.max))
    path_lo, path_hi = np.array([0.0, 0, 0]), np.array([0.005, 0, 0])  # 0.05 m/s for 0.1 s
    margin = 0.005 + 0.75 * 0.01
    assert np.all(lo <= path_lo - margin + 1e-12) and np.all(hi >= path_hi + margin - 1e-12)
    assert derived.cells_refined == math.prod(int(round(c)) for c in cells)


def test_stencil_reach():
    scene = load_scene("fixed-sphere-re20")
    h = 0.01 / 12
    assert stencil_reach(scene, h) == pytest.approx(0.005 + 2.5 * h)
    peskin = load_scene("fixed-sphere-re20", ["ibm.kernel=peskin4"])
    assert stencil_reach(peskin, h) == pytest.approx(0.005 + 3.0 * h)


def test_zero_margin_still_covers_the_stencil():
    derived = derive(load_scene("sphere-at-rest", ["mesh.refinement_margin=0"]))
    lo, hi = derived.refined_box
    reach = 0.005 + 2.5 * 1.25e-3
    assert np.all(lo <= -reach) and np.all(hi >= reach)


def test_periodic_axis_is_uniform_end_to_end():
    scene = load_scene("fixed-sphere-re20", ["domain.periodic=[false, true, false]"])
    derived = derive(scene)
    lo, hi = derived.refined_box
    assert lo[1] == -0.07 and hi[1] == 0.07
    assert derived.cells_per_axis[1] == 168  # 0.14 m / (0.01 m / 12)


def test_running_means_add_their_fields_to_the_memory_estimate():
    # fieldAverage's 10 doubles a cell, and with spheres the fluid moments' 19 (derived.py)
    plain = derive(load_scene("moving-sphere"))
    means = derive(load_scene("moving-sphere", ["run.average_from=0.05"]))
    assert means.estimated_memory_bytes - plain.estimated_memory_bytes == pytest.approx(8 * (10 + 19) * plain.cells)
    channel = derive(load_scene("channel-les"))
    no_means = derive(load_scene("channel-les", ["run.average_from=null"]))
    assert load_scene("channel-les").run.average_from is not None  # the scene averages
    assert channel.estimated_memory_bytes - no_means.estimated_memory_bytes == pytest.approx(8 * 10 * channel.cells)


def test_cost_estimate_formula():
    scene = load_scene("moving-sphere", ["solver.n_outer_correctors=3"])
    derived = derive(scene)
    # 1 us per cell and PISO corrector + 1, 2 us per marker, per step and outer corrector
    # (workflow/scene/derived.py; moving-sphere's viscous number 0.08 with 3 outer: 1 PISO corrector)
    assert derived.n_correctors == 1
    step = derived.cells * (1 + 1) * 1e-6 + derived.markers * 2e-6
    assert derived.estimated_cost_s == pytest.approx(step * derived.steps * 3)
    assert derived.estimated_step_cost_s == pytest.approx(step * 3)


@pytest.mark.parametrize("name, overrides, outer", [
    ("fixed-sphere-re20", [], 1),  # fixed
    ("rotating-sphere", [], 1),  # constant spin
    ("moving-sphere", [], 2),  # constant velocity: the markers move through the mesh
    ("moving-sphere", ["particles.defaults.motion={kind: constant, angular_velocity: [0, 0, 1]}"], 1),
    ("moving-sphere", ["particles.defaults.motion={kind: sine, amplitude: [0.001, 0, 0], frequency: 1}"], 2),
    ("tencate-e4", [], 2),  # moved by YADE
    ("tencate-e4", ["solver.n_outer_correctors=3"], 3),  # a number is taken as it is
])
def test_auto_outer_correctors_follow_whether_particles_accelerate(name, overrides, outer):
    derived = derive(load_scene(name, overrides))
    assert derived.n_outer_correctors == outer
    step = derived.cells * (derived.n_correctors + 1) * 1e-6 + derived.markers * 2e-6  # per outer corrector
    assert derived.estimated_cost_s == pytest.approx(step * derived.steps * outer)


def test_adaptive_first_step_is_half_the_cfl_step_and_the_cap_four_times_it():
    scene = load_scene("fixed-sphere-re20")  # adaptive, run.cfl 0.9, 0.1 m/s, h = 0.01 / 12 m
    derived = derive(scene)
    assert scene.run.adaptive_time_step and scene.run.cfl == 0.9
    assert derived.time_step == pytest.approx(0.5 * 0.9 * (0.01 / 12) / 0.1, rel=1e-3)
    assert derived.max_time_step == pytest.approx(4 * derived.time_step)
    given = derive(load_scene("fixed-sphere-re20", ["run.time_step=0.004"]))
    assert given.time_step == pytest.approx(0.004, rel=1e-3)  # a given first step is taken as it is


def test_builtin_fixed_spheres_stay_near_200k_cells():
    for name in ("fixed-sphere-re20", "fixed-sphere-re100"):
        assert derive(load_scene(name)).cells <= 210_000


def test_scene_is_frozen():
    scene = load_scene("moving-sphere")
    with pytest.raises(Exception):
        scene.name = "other"  # type: ignore[misc]
    assert isinstance(scene, Scene)


# --------------------------------------------------------------------------- DEM backend (yade)

SETTLING = str(Path(__file__).parent / "data" / "scenes" / "settling-sphere.yaml")


def test_yade_scene_has_a_free_particle_with_default_material():
    scene = load_scene(SETTLING)
    assert scene.dem.backend == "yade"
    particles = scene.derived.particles
    assert particles.fixed.tolist() == [False] and particles.motion.tolist() == [DEM_MOVED]
    np.testing.assert_array_equal(particles.initial_velocity, [[0.0, 0.0, 0.0]])
    assert particles.material_names == ("default",)
    material = particles.materials[particles.material[0]]
    assert (material.contact_time, material.restitution, material.friction) == (1e-3, 0.9, 0.4)


def test_yade_resolved_yaml_has_no_motion_and_round_trips(tmp_path):
    scene = load_scene(SETTLING, ["particles.defaults.initial_velocity=[0.01, 0, 0]"])
    path = tmp_path / "scene.yaml"
    path.write_text(scene.to_yaml())
    resolved = yaml.safe_load(path.read_text())
    assert resolved["particles"]["defaults"]["motion"] is None
    assert resolved["particles"]["materials"] == {"default": {
        "model": "linear", "contact_time": 1e-3, "restitution": 0.9, "friction": 0.4, "young_modulus": None,
        "poisson_ratio": None}}
    assert load_scene(path) == scene


DEM_BAD_VALUES = [
    ("particles.materials.default.restitution=0", "particles.materials.default.restitution: got 0;", "0 < e <= 1"),
    ("particles.materials.default.restitution=1.5", "particles.materials.default.restitution: got 1.5;", "0 < e <= 1"),
    ("particles.materials.default.friction=-0.1", "particles.materials.default.friction: got -0.1;", ">= 0"),
    ("particles.materials.default.contact_time=0", "particles.materials.default.contact_time: got 0;", "> 0"),
    ("particles.defaults.initial_velocity=[0, 0]", "particles.defaults.initial_velocity: got [0, 0];", "three numbers"),
    ("dem.time_step=-1", "dem.time_step: got -1;", "> 0"),
    ("dem.substeps=0", "dem.substeps: got 0;", ">= 1"),
    ("dem.substeps=2.5", "dem.substeps: got 2.5;", "integer"),
    ("particles.defaults.motion={kind: constant, velocity: [0.01, 0, 0]}",
     "particles.defaults.motion: got {kind: 'constant', velocity: [0.01, 0, 0], angular_velocity: [0, 0, 0]};",
     "null with dem.backend yade"),
    ("particles.defaults.motion.kind=fixed", "particles.defaults.motion: got {kind: 'fixed'};", "the DEM moves the spheres"),
]


@pytest.mark.parametrize("override, start, accepted", DEM_BAD_VALUES, ids=[b[0] for b in DEM_BAD_VALUES])
def test_bad_dem_value_is_one_line(override, start, accepted):
    message = refused(SETTLING, override)
    assert message.startswith(start), message
    assert accepted in message.split("accepted: ", 1)[1], message


def test_prescribed_backend_refuses_dem_only_keys():
    assert refused("moving-sphere", "particles.defaults.initial_velocity=[0.1, 0, 0]").startswith(
        "particles.spheres[0].initial_velocity: got [0.1, 0, 0]; accepted: [0, 0, 0] with dem.backend prescribed"
    )
    assert refused("moving-sphere", "dem.substeps=10").startswith(
        "dem.substeps: got 10; accepted: null with dem.backend prescribed"
    )
    assert derive(load_scene("moving-sphere")).dem_time_step is None


def test_dem_time_step_and_substeps_exclude_each_other():
    message = refused(SETTLING, "dem.time_step=2.5e-5", "dem.substeps=20")
    assert message.startswith("dem.substeps: got 20; accepted: null when dem.time_step is given")


def test_default_dem_step_resolves_a_contact_with_20_steps():
    derived = derive(load_scene(SETTLING))
    # fluid step 0.5 ms, contact time 1 ms: at most 50 us per DEM step -> 10 substeps
    assert derived.dem_substeps == 10
    assert derived.dem_time_step == pytest.approx(5e-5, rel=1e-15)
    # a shorter contact: 0.5 ms / (0.3 ms / 20) = 33.3 -> 34 substeps
    derived = derive(load_scene(SETTLING, ["particles.materials.default.contact_time=3e-4"]))
    assert derived.dem_substeps == 34
    assert derived.dem_time_step <= 3e-4 / 20


def test_given_dem_time_step_must_divide_the_fluid_step():
    derived = derive(load_scene(SETTLING, ["dem.time_step=2.5e-5"]))
    assert derived.dem_substeps == 20
    message = refused(SETTLING, "dem.time_step=3e-5")
    assert message.startswith("dem.time_step: got 3e-05 s; accepted: a step that divides the fluid time step 0.0005 s")
    assert "16.6667" in message


def test_dem_step_must_resolve_a_contact():
    # REFERENCE.md section 8: resolve a contact with >= 20 steps; 1 ms / 20 = 50 us
    message = refused(SETTLING, "dem.time_step=1e-4")
    assert message.startswith("dem.time_step: got 0.0001 s; accepted: at most contact_time / 20 = 5e-05 s")
    message = refused(SETTLING, "dem.substeps=5")
    assert message.startswith("dem.substeps: got 5; accepted: at least 10 with the fluid time step 0.0005 s")
    assert derive(load_scene(SETTLING, ["dem.substeps=10"])).dem_time_step == pytest.approx(5e-5)


def test_yade_needs_a_time_step_unless_a_velocity_is_known():
    message = refused(SETTLING, "run.time_step=null")
    assert message.startswith("run.time_step: got null; accepted: a time step > 0")
    assert "the DEM moves the spheres from rest" in message
    derived = derive(load_scene(
        SETTLING, ["run.time_step=null", "run.end_time=0.1", "particles.defaults.initial_velocity=[0, 0, -0.05]"]
    ))
    assert derived.velocity_scale == pytest.approx(0.05)
    assert derived.time_step == pytest.approx(0.5 * 1.25e-3 / 0.05)  # CFL 0.5, h = 1.25 mm: 8 steps


def test_yade_mesh_is_uniform_from_wall_to_wall():
    derived = derive(load_scene(SETTLING))
    lo, hi = derived.refined_box
    np.testing.assert_array_equal(lo, [-0.03] * 3)
    np.testing.assert_array_equal(hi, [0.03] * 3)
    assert derived.cells_per_axis == (48, 48, 48)
    # 0.061 m / 1.25 mm = 48.8 cells: no uniform mesh fits
    message = refused(SETTLING, "domain.max=[0.031, 0.03, 0.03]")
    assert message.startswith("domain: got a x length of 0.061 m = 48.8 cells of h = 0.00125 m")
    assert "with dem.backend yade" in message
    # an explicit refined box is the user's choice
    boxed = derive(load_scene(SETTLING, ["mesh.refined_box={min: [-0.015, -0.015, -0.02], max: [0.015, 0.015, 0.015]}"]))
    assert boxed.cells < derived.cells


def test_yade_particle_may_start_next_to_the_floor():
    # The centre 6 mm above the floor at z = -0.03: its stencil crosses the
    # floor; with YADE the mesh is uniform from wall to wall anyway.
    scene = load_scene(SETTLING, ["particles.spheres.0.position=[0, 0, -0.024]"])
    lo, hi = derive(scene).refined_box
    assert lo[2] == pytest.approx(scene.domain.min[2], abs=1e-12)



@pytest.mark.parametrize("name, levels", [
    ("tencate-e4", 1), ("moving-sphere", 1),  # a sphere translates in a closed box (Re 32, 50)
    ("tencate-e1", 0),  # Re 1.6: a far field grown by 1.1 from 2 h does not fit above its box at 8
    ("fixed-sphere-re20", 0), ("fixed-sphere-re100", 0),  # fixed: the wake runs out of the box
    ("rotating-sphere", 0), ("sphere-at-rest", 0),  # spinning or resting in place
    ("channel-les", 0), ("open-channel-les", 0),  # mesh.cells, periodic
])
def test_auto_refinement_levels(name, levels):
    """mesh.refinement_levels auto (reference: the rule of derived.auto_refinement_levels and
    its measurements in docs/accuracy.md)."""
    derived = derive(load_scene(name))
    assert derived.refinement_levels == levels


def test_one_refinement_level_counts_the_split_cells_and_coarsens_the_far_field():
    """tencate-e4 at 8 cells per diameter: the same uniform box of h either way; blockMesh's
    cells in it are 2 h with one level, and the cells are those refineHexMesh gives
    (34 272, its log: "Refined from 16800 to 34272 cells")."""
    fine = derive(load_scene("tencate-e4", ["mesh.refinement_levels=0"]))
    coarse = derive(load_scene("tencate-e4", ["mesh.refinement_levels=1"]))
    assert fine.cell_size == coarse.cell_size
    np.testing.assert_allclose(coarse.refined_box, fine.refined_box)
    assert coarse.refined_cells_per_axis == fine.refined_cells_per_axis == (16, 16, 78)
    assert coarse.cells_refined == fine.cells_refined == 16 * 16 * 78
    assert (fine.cells, coarse.cells) == (84992, 34272)
    assert math.prod(coarse.cells_per_axis) == 16800
    assert coarse.estimated_cost_s < 0.5 * fine.estimated_cost_s


@pytest.mark.parametrize("overrides, message", [
    (["mesh.refinement_levels=2"], "mesh.refinement_levels: got 2; accepted: auto, 0 or 1"),
    (["mesh.refinement_levels=1", "mesh.cells=[8, 8, 16]", "mesh.cells_per_diameter=null",
      "particles.spheres=[]"],
     "mesh.refinement_levels: got 1; accepted: 0 with mesh.cells"),
])
def test_refinement_levels_refused_in_one_line(overrides, message):
    with pytest.raises(SceneError) as error:
        derive(load_scene("tencate-e4", overrides))
    assert str(error.value).startswith(message), str(error.value)
    assert len(str(error.value).splitlines()) == 1


def test_a_dem_scene_emptied_of_spheres_is_refused_in_one_line():
    """It crashed in peak_speed (the largest initial speed of no sphere) before it was refused."""
    with pytest.raises(SceneError) as error:
        load_scene("tencate-e4", ["particles.spheres=[]"])
    assert str(error.value).startswith("mesh.cells: got null; accepted: three cell counts")


@pytest.mark.parametrize("name, measured", [("tencate-e1", 1.5), ("tencate-e4", 31.9)])
def test_the_terminal_reynolds_number_estimated_before_the_run(name, measured):
    """translation_reynolds of a settling sphere, from the Galileo number and Schiller & Naumann's
    drag. Reference: ten Cate et al. (2002)'s measured Re (in a box, whose walls slow the sphere:
    the unbounded estimate is higher); tolerance 10 %."""
    from workflow.scene.derived import translation_reynolds

    scene = load_scene(name)
    estimate = translation_reynolds(scene, derive(scene).particles)
    assert measured <= estimate <= 1.1 * measured, estimate


@pytest.mark.parametrize("name, overrides, speed, source", [
    # ten Cate's E4 from rest: no velocity scale, the terminal speed (Re 32.0 at D 15 mm, nu 6.04e-5)
    ("tencate-e4", [], 0.128967, "terminal_speed"),
    # started downward faster than it settles: the initial speed is the velocity scale
    ("tencate-e4", ["particles.spheres.0.initial_velocity=[0, 0, -0.2]"], 0.2, "velocity_scale"),
    # started slower: still the terminal speed
    ("tencate-e4", ["particles.spheres.0.initial_velocity=[0, 0, -0.05]"], 0.128967, "terminal_speed"),
    # a DEM under a flow faster than its spheres settle (laminar bed load A1: 1.5 U_b 7.9 mm/s, 2.3 settling)
    ("bedload-laminar-a1", [], 0.00787605, "velocity_scale"),
    # prescribed motion: never a settling speed
    ("fixed-sphere-re20", [], 0.1, "velocity_scale"),
])
def test_the_speed_estimate_is_the_faster_of_the_velocity_scale_and_the_settling_speed(name, overrides, speed,
                                                                                     source):
    """Derived.speed_estimate: what Re and the Courant number are at (``entrain check`` prints them).
    References: the velocity scale of each scene (docs/scene-schema.md) and the terminal speed
    of Schiller & Naumann's drag at E4's Galileo number, both to the 6 digits shown."""
    derived = derive(load_scene(name, overrides))
    assert derived.speed_from == source
    assert derived.speed_estimate == pytest.approx(speed, rel=1e-5)
    assert derived.reynolds == pytest.approx(speed * float(derived.particles.diameter.max())
                                             / load_scene(name).fluid.kinematic_viscosity, rel=1e-5)
    assert derived.courant == pytest.approx(speed * derived.time_step / derived.cell_size, rel=1e-5)


def test_a_slow_sphere_grows_its_far_field_by_at_most_1_1():
    """Below COARSE_FAR_FIELD_REYNOLDS (10) the far field from 2 h grows by at most
    STOKES_FAR_FIELD_EXPANSION (1.1), and where that does not fit, level 0: moving-sphere at
    0.05 m/s is Re 50 (1.2), at 0.005 m/s Re 5 (1.1); ten Cate's E1 (Re 1.6) at 12 cells per
    diameter (1.1, 115 164 cells) and at 8 (the 13.75 mm above its box hold no cells growing
    by 1.1 from 3.75 mm: 0); a sphere neutrally buoyant under YADE, Re 0, at 8 likewise."""
    from workflow.scene.derived import COARSE_FAR_FIELD_REYNOLDS, STOKES_FAR_FIELD_EXPANSION, translation_reynolds

    assert (COARSE_FAR_FIELD_REYNOLDS, STOKES_FAR_FIELD_EXPANSION) == (10.0, 1.1)
    fast = derive(load_scene("moving-sphere"))
    assert (fast.refinement_levels, fast.far_field_expansion) == (1, 1.2)
    slow = load_scene("moving-sphere", ["particles.defaults.motion.velocity=[0.005, 0, 0]"])
    assert translation_reynolds(slow, derive(slow).particles) == pytest.approx(5.0)
    assert (derive(slow).refinement_levels, derive(slow).far_field_expansion) == (1, 1.1)
    e1 = derive(load_scene("tencate-e1", ["mesh.cells_per_diameter=12"]))
    assert (e1.refinement_levels, e1.far_field_expansion, e1.cells) == (1, 1.1, 115164)
    assert derive(load_scene("tencate-e1")).refinement_levels == 0
    neutral = load_scene("tencate-e4", ["particles.defaults.density=960"])
    assert translation_reynolds(neutral, derive(neutral).particles) == 0.0
    assert derive(neutral).refinement_levels == 0


def test_a_fixed_sphere_beside_a_moving_one_keeps_the_fine_far_field():
    """auto gives 1 only when every particle translates: a fixed sphere would shed its wake into
    the coarse cells (fixed spheres: Cd +0.14 to +0.62 points with 1, docs/accuracy.md)."""
    mixed = load_scene("moving-sphere", [
        "particles.spheres=[{position: [0.0, 0.0, 0.0]}, {position: [0.0, 0.0, 0.0125], motion: {kind: fixed}}]"])
    derived = derive(mixed)
    assert derived.particles.count == 2 and derived.n_outer_correctors == 2  # one translates
    assert derived.refinement_levels == 0
