"""The fluid time step: workflow/timestep.py, its scene keys and what derive() makes of them.

The controller: dt(n+1) = min(dt_max, 1.2 dt(n), dt(n) target / Co(n), target h / particle
speed), stopped below dt_min = initial / 100, landing exactly on end_time (the last two
steps split evenly rather than a short last one).
"""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from workflow.exchange import ParticleStates
from workflow.cli import cli
from workflow.scene.derived import derive
from workflow.errors import SceneError
from workflow.scene import load_scene
from workflow.stability import Unstable
from workflow.timestep import GROWTH, AdaptiveSteps, FixedSteps, Step, surface_speed


def run_out(controller, courant_of, speed=0.0, limit=100000):
    """Every step of ``controller`` with Co(n) = courant_of(step)."""
    steps = [controller.first()]
    while not steps[-1].final:
        steps.append(controller.next(steps[-1], courant_of(steps[-1]), speed))
        assert len(steps) < limit
    return steps


def test_fixed_steps_are_n_dt_with_final_on_the_last():
    steps = run_out(FixedSteps(0.1, 7), lambda s: 0.0)
    assert [s.n for s in steps] == list(range(1, 8))
    assert [s.time for s in steps] == [n * 0.1 for n in range(1, 8)]  # bit for bit as before
    assert [s.final for s in steps] == [False] * 6 + [True]
    assert FixedSteps(0.5, 1).first() == Step(1, 0.5, 0.5, True)


def test_growth_is_at_most_1_2_per_step_up_to_the_cap():
    controller = AdaptiveSteps(initial=1e-3, end_time=1.0, target=0.5, max_step=4e-3, cell_size=1e-3)
    steps = run_out(controller, lambda s: 0.0)  # no flow: only growth and the cap limit
    dts = np.array([s.dt for s in steps])
    ratios = dts[1:] / dts[:-1]
    assert ratios.max() <= GROWTH * (1 + 1e-12)
    assert dts.max() <= 4e-3 * (1 + 1e-12)
    assert np.isclose(dts[1], 1.2e-3, rtol=1e-12)  # grows by exactly 1.2 while nothing limits
    assert np.isclose(np.median(dts), 4e-3)  # and sits at the cap


def test_the_step_follows_the_target_courant_number():
    # A flow of constant speed: Co(n) = U dt(n) / h, U = 1 m/s, h = 1 mm; target 0.5
    # -> the step settles at 0.5 mm / (1 m/s) = 5e-4 s within round-off.
    controller = AdaptiveSteps(initial=1e-4, end_time=0.05, target=0.5, max_step=1e-2, cell_size=1e-3)
    steps = run_out(controller, lambda s: 1.0 * s.dt / 1e-3)
    courants = np.array([s.dt / 1e-3 for s in steps])
    assert courants.max() <= 0.5 * (1 + 1e-9)
    assert np.allclose(courants[20:-2], 0.5, rtol=1e-9)


def test_a_courant_jump_cuts_the_step_at_once():
    controller = AdaptiveSteps(initial=1e-3, end_time=1.0, target=0.5, max_step=1e-3, cell_size=1e-3)
    step = controller.first()
    after = controller.next(step, courant=2.0)  # four times the target
    assert np.isclose(after.dt, step.dt / 4, rtol=1e-12)


def test_particle_speed_limits_the_step():
    # |v| + |w| r = 3 + 10 x 0.1 = 4 m/s; target 0.5, h 1e-2: dt <= 1.25e-3 s
    states = ParticleStates(id=[0, 1], flags=[0, 0], radius=[0.1, 0.1],
                            position=np.zeros((2, 3)), velocity=[[3, 0, 0], [0, 1, 0]],
                            angular_velocity=[[0, 0, 10], [0, 0, 0]])
    assert surface_speed(states) == pytest.approx(4.0, rel=1e-12)
    controller = AdaptiveSteps(initial=1e-3, end_time=1.0, target=0.5, max_step=1e-2, cell_size=1e-2)
    step = controller.next(controller.first(), courant=0.0, speed=surface_speed(states))
    assert step.dt == pytest.approx(1.2e-3, rel=1e-12)  # growth limits first
    step = controller.next(step, courant=0.0, speed=4.0)
    assert step.dt == pytest.approx(1.25e-3, rel=1e-12)  # then the particle speed


@pytest.mark.parametrize("end_time", [0.01, 0.0123, 0.0199, 1.0 / 3.0, 0.7, 2.5e-3])
def test_the_run_ends_exactly_at_end_time_without_a_short_last_step(end_time):
    controller = AdaptiveSteps(initial=1e-3, end_time=end_time, target=0.5, max_step=4e-3, cell_size=1.0)
    steps = run_out(controller, lambda s: 0.0)
    assert steps[-1].time == end_time and steps[-1].final  # exactly, not to round-off
    assert [s.final for s in steps].count(True) == 1
    times = np.array([0.0] + [s.time for s in steps])
    assert np.all(np.diff(times) > 0)
    dts = np.array([s.dt for s in steps])
    assert np.isclose(dts.sum(), end_time, rtol=1e-12)
    if len(steps) > 1:  # the last is never shorter than the one before (to round-off)
        assert dts[-1] >= dts[-2] * (1 - 1e-9)


def test_a_first_step_beyond_end_time_is_the_whole_run():
    controller = AdaptiveSteps(initial=1e-3, end_time=5e-4, target=0.5, max_step=1e-3, cell_size=1.0)
    assert controller.first() == Step(1, 5e-4, 5e-4, True)


def test_below_dt_min_the_run_stops_unstable_in_one_line():
    controller = AdaptiveSteps(initial=1e-3, end_time=1.0, target=0.5, max_step=1e-3, cell_size=1.0)
    step = controller.first()
    assert controller.min_step == pytest.approx(1e-5)
    step = controller.next(step, courant=5.0)  # dt 1e-4: still above dt_min
    with pytest.raises(Unstable) as caught:
        controller.next(step, courant=50.0)  # 1e-6 < dt_min
    message = str(caught.value)
    assert message.startswith("unstable at step 2: the adaptive time step 1e-06 s fell below 1e-05 s")
    assert len(message.splitlines()) == 1
    with pytest.raises(Unstable, match="Courant number is nan"):
        controller.next(step, courant=float("nan"))


def test_no_step_after_the_last():
    controller = AdaptiveSteps(initial=1e-3, end_time=1e-3, target=0.5, max_step=1e-3, cell_size=1.0)
    with pytest.raises(ValueError, match="was the last"):
        controller.next(controller.first(), courant=0.1)


# --------------------------------------------------------------------------- the scene keys and derive()


def test_derive_adaptive_defaults_cap_at_4_initial_steps_and_sizes_the_dem_for_it():
    fixed = derive(load_scene("tencate-e4", ["mesh.cells_per_diameter=6"]))
    adaptive = derive(load_scene("tencate-e4", ["mesh.cells_per_diameter=6", "run.adaptive_time_step=true"]))
    assert not fixed.adaptive and fixed.max_time_step is None
    assert adaptive.adaptive and adaptive.time_step == fixed.time_step  # the initial step
    assert adaptive.max_time_step == pytest.approx(4 * fixed.time_step)
    # E4's contact limit is 1 ms (contact_time 0.02 s / 20): 20 ms needs 20 substeps
    assert adaptive.dem_substeps * 1e-3 >= adaptive.max_time_step * (1 - 1e-12)
    assert adaptive.dem_time_step == pytest.approx(adaptive.time_step / adaptive.dem_substeps)


def test_derive_max_time_step_within_given_substeps():
    derived = derive(load_scene("tencate-e4", ["run.adaptive_time_step=true", "dem.substeps=6"]))
    assert derived.max_time_step == pytest.approx(6e-3)  # 6 DEM steps at the 1 ms contact limit


@pytest.mark.parametrize(
    "overrides, expected",
    [
        (["run.max_time_step=0.01"],
         "run.max_time_step: got 0.01 s; accepted: null unless run.adaptive_time_step is true"),
        (["run.adaptive_time_step=yes"], "run.adaptive_time_step: got 'yes'; accepted: true"),
        (["run.adaptive_time_step=true", "run.max_time_step=0.001"],
         "run.max_time_step: got 0.001 s; accepted: at least the initial step 0.005 s"),
        (["run.adaptive_time_step=true", "run.max_time_step=-1"], "run.max_time_step: got -1; accepted:"),
        (["run.adaptive_time_step=true", "run.cfl=1"],
         "run.cfl: got 1; accepted: below run.max_courant (1) with run.adaptive_time_step"),
        (["run.adaptive_time_step=true", "dem.time_step=0.001"],
         "dem.time_step: got 0.001 s; accepted: null with run.adaptive_time_step"),
        (["run.adaptive_time_step=true", "dem.substeps=5", "run.max_time_step=0.01"],
         "dem.substeps: got 5; accepted: at least 10"),
    ],
)
def test_bad_adaptive_values_are_refused_in_one_line(overrides, expected):
    with pytest.raises(SceneError) as caught:
        derive(load_scene("tencate-e4", overrides))
    message = str(caught.value)
    assert message.startswith(expected), message
    assert len(message.splitlines()) == 1


def test_max_time_step_beyond_the_viscous_limit_is_refused():
    # fixed-sphere-re20: h = 0.83 mm, nu = 5e-5: the limit is 1e6 h^2 / nu = 13 889 s
    with pytest.raises(SceneError, match=r"run.max_time_step: got 20000 s, a viscous number .*"
                                         r"accepted: at most 13888.9 s"):
        derive(load_scene("fixed-sphere-re20", ["run.adaptive_time_step=true", "run.max_time_step=2e4"]))


def test_cli_refuses_a_bad_adaptive_value_with_exit_2_and_launches_nothing(tmp_path):
    result = CliRunner().invoke(
        cli, ["run", "moving-sphere", "--out", str(tmp_path / "run"),
              "--set", "run.adaptive_time_step=true", "--set", "run.max_time_step=1e-4"],
    )
    assert result.exit_code == 2, result.output
    assert "run.max_time_step: got 0.0001 s; accepted: at least the initial step" in result.output
    assert not (tmp_path / "run").exists()


def test_yade_input_carries_the_adaptive_step_and_its_dem_bound():
    from adapters.yade import render_input

    scene = load_scene("tencate-e4", ["mesh.cells_per_diameter=6", "run.adaptive_time_step=true"])
    derived = derive(scene)
    spec = render_input(scene, derived)
    assert spec["adaptive_time_step"] is True
    assert spec["substeps"] == derived.dem_substeps == 20
    # the largest fluid step in 20 DEM steps: 1 ms, the contact limit (0.02 s / 20)
    assert spec["max_dem_time_step"] == pytest.approx(1e-3, rel=1e-12)
    fixed = render_input(load_scene("tencate-e4"), derive(load_scene("tencate-e4")))
    assert fixed["adaptive_time_step"] is False and fixed["max_dem_time_step"] is None


def test_averages_over_varying_steps_are_time_averages():
    from workflow.metrics import resisting_torque

    # 20 steps: the window is the last 2. Torque -1 over a 3 ms step, then -3 over 1 ms:
    # the time average is (1 x 3 + 3 x 1) / 4 = 1.5 N m (the plain mean of the rows, 2).
    torque = np.zeros((20, 1, 3))
    torque[:, 0, 2] = -1.0
    torque[-1, 0, 2] = -3.0
    history = {"time": np.arange(1, 21) * 1e-3, "angular_velocity": np.tile([[[0.0, 0.0, 1.0]]], (20, 1, 1)),
               "hydro_torque": torque}
    assert resisting_torque(history) == pytest.approx(2.0, rel=1e-12)  # equal spacing: the rows' mean
    # a row each adaptive step: the rows' times follow the steps (the weights are the spacing)
    history["time_step"] = np.array([1e-3] * 18 + [3e-3, 1e-3])
    history["time"] = np.cumsum(history["time_step"])
    assert resisting_torque(history) == pytest.approx(1.5, rel=1e-12)
    history["time_step"] = np.full(20, 1e-3)  # constant: the plain mean, as before
    history["time"] = np.arange(1, 21) * 1e-3
    assert resisting_torque(history) == 2.0
