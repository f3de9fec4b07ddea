"""Unit and integration tests of run.release_time: the rule, the scene key, the participants, the coupler.

The system test (real pimpleFoam + YADE, 1 and 2 ranks) is tests/test_system_release.py.
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from fakes.participants import stand_in_scene

from adapters.prescribed import PrescribedMotion
from adapters.yade import render_input
from workflow.cli import cli
from workflow.coupler import run_scene
from workflow.errors import CouplingError, SceneError
from workflow.exchange import FLAG_FIXED, HydroForces, held_over
from workflow.phases import Release, planned_release
from workflow.scene import ConstantMotion, ParticleArrays, load_scene

SETTLING = "tests/data/scenes/settling-sphere.yaml"  # 10 steps of 0.5 ms, one free YADE sphere


def refused(*overrides: str, source: str = SETTLING) -> str:
    with pytest.raises(SceneError) as caught:
        load_scene(source, list(overrides))
    message = str(caught.value)
    assert "\n" not in message
    return message


# --------------------------------------------------------------------------- the rule


def test_a_step_is_held_when_it_starts_before_the_release_time():
    assert held_over(0.0, 0.0025)
    assert held_over(0.002, 0.0025)
    assert not held_over(0.0025, 0.0025)              # starts at T: free
    assert not held_over(5 * 0.0005, 0.0025)          # t(5) = 0.0025000000000000005 > T: free
    assert not held_over(0.0025 * (1 - 5e-10), 0.0025)  # within the round-off allowance: free
    assert held_over(0.0025 * (1 - 2e-9), 0.0025)
    assert not held_over(0.0, None)                   # no release_time: never held


def test_planned_release_is_the_first_step_boundary_at_or_after_t():
    assert planned_release(None, 1e-3, 10) is None
    assert planned_release(0.005, 1e-3, 10) == (5, 0.005)        # a whole number of steps: at T
    k, at = planned_release(0.0052, 1e-3, 10)
    assert k == 6 and at == pytest.approx(0.006)                  # rounded up to a step
    k, at = planned_release(0.0025, 0.0005, 10)                   # 0.0025 / 0.0005 = 4.999999999999999
    assert k == 5 and at == pytest.approx(0.0025, rel=1e-15)
    # the same as counting, step by step, the steps that start before T
    for release in (1e-9, 0.0013, 0.0025, 0.0031, 0.0044999):
        counted = sum(held_over((n - 1) * 0.0005, release) for n in range(1, 11))
        assert planned_release(release, 0.0005, 10)[0] == counted


# --------------------------------------------------------------------------- the scene key


def test_release_time_is_accepted_between_zero_and_the_end_time():
    scene = load_scene(SETTLING, ["run.release_time=0.0025"])
    assert scene.run.release_time == 0.0025
    assert load_scene(SETTLING).run.release_time is None
    assert "release_time: 0.0025" in scene.to_yaml()


@pytest.mark.parametrize("value", ["0", "-0.001", "0.005", "0.01", "true", "'soon'"])
def test_release_time_outside_zero_to_end_time_is_refused_in_one_line(value):
    message = refused(f"run.release_time={value}")
    assert message.startswith("run.release_time: got ")
    assert "accepted:" in message and "run.end_time" in message


def test_release_time_in_the_last_step_is_refused_the_released_phase_needs_a_step():
    message = refused("run.release_time=0.0049")
    assert message == (
        "run.release_time: got 0.0049 s; accepted: at most t(9) = 0.0045 s at this step of 0.0005 s "
        "(the spheres are released at the first step boundary at or after it, and the released phase "
        "needs a step)"
    )
    load_scene(SETTLING, ["run.release_time=0.0045"])  # the last whole step: accepted


def test_release_time_with_nothing_to_release_is_refused():
    # Decided: refused, not accepted without effect (every sphere fixed: the phases would be names only)
    message = refused("run.release_time=0.002", source="sphere-at-rest")
    assert message == ("run.release_time: got 0.002 s; accepted: null when no sphere is free "
                       "(1 sphere(s), none free: nothing to hold and release)")


def test_release_time_in_a_flow_without_spheres_is_refused():
    message = refused("run.release_time=1", source="channel-les")
    assert message.endswith("accepted: null when no sphere is free (0 sphere(s), none free: nothing to "
                            "hold and release)")


def test_release_time_refuses_a_free_sphere_started_with_a_velocity():
    message = refused("run.release_time=0.002", "particles.defaults.initial_velocity=[0, 0, -0.1]")
    assert message.startswith("particles.spheres[0].initial_velocity: got [0, 0, -0.1]; accepted: [0, 0, 0] "
                              "with run.release_time")


def test_yade_input_carries_the_release_time():
    scene = load_scene(SETTLING, ["run.release_time=0.0025"])
    spec = render_input(scene, scene.derived)
    assert spec["version"] == 3 and spec["release_time"] == 0.0025
    plain = load_scene(SETTLING)
    assert render_input(plain, plain.derived)["release_time"] is None


def test_check_prints_the_phases():
    result = CliRunner().invoke(cli, ["check", SETTLING, "--set", "run.release_time=0.0026"])
    assert result.exit_code == 0, result.output
    line = next(line for line in result.output.splitlines() if line.startswith("phases"))
    assert "spin_up 0 to 0.003 s (1 free sphere(s) held, FIXED), released 0.003 to 0.005 s" in line
    assert "after step 6 of 10, T = 0.0026 s rounded up to a step" in line
    plain = CliRunner().invoke(cli, ["check", SETTLING])
    assert "phases              one (run: 0 to 0.005 s; no run.release_time)" in plain.output


# --------------------------------------------------------------------------- the coupler's side


def states_of(position, velocity=None, flags=(0, FLAG_FIXED)):
    from workflow.exchange import ParticleStates

    position = np.asarray(position, dtype=float)
    velocity = np.zeros_like(position) if velocity is None else np.asarray(velocity, dtype=float)
    return ParticleStates(id=[0, 1], flags=list(flags), radius=[0.005, 0.005], position=position,
                          velocity=velocity, angular_velocity=np.zeros_like(position))


def test_release_flags_held_spheres_fixed_and_refuses_one_that_moved():
    initial = np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.0]])
    release = Release(0.002, free=[True, False], initial=initial)
    sent = release.states_to_send(1, 0.0, states_of(initial))
    np.testing.assert_array_equal(sent.flags, [FLAG_FIXED, FLAG_FIXED])
    with pytest.raises(CouplingError, match=r"STATES\(2\): particle 0 is held until run.release_time"):
        release.states_to_send(2, 0.001, states_of(initial + [[1e-12, 0, 0], [0, 0, 0]]))
    with pytest.raises(CouplingError, match="particle 0 is held"):
        release.states_to_send(2, 0.001, states_of(initial, velocity=[[0, 0, -1e-9], [0, 0, 0]]))
    moved = states_of(initial + [[0, 0, -1e-4], [0, 0, 0]], velocity=[[0, 0, -0.1], [0, 0, 0]])
    free = release.states_to_send(3, 0.002, moved)  # starts at T: the release
    np.testing.assert_array_equal(free.flags, [0, FLAG_FIXED])
    assert release.phases(5, 0.005) == [
        {"name": "spin_up", "start": 0.0, "end": 0.002, "first_step": 1, "last_step": 2},
        {"name": "released", "start": 0.002, "end": 0.005, "first_step": 3, "last_step": 5},
    ]
    # a run that stopped before its release has only the spin-up, to where it got
    early = Release(0.002, free=[True, False], initial=initial)
    early.states_to_send(1, 0.0, states_of(initial))
    assert early.phases(1, 0.001) == [{"name": "spin_up", "start": 0.0, "end": 0.001, "first_step": 1,
                                       "last_step": 1}]
    assert Release(None, [True, False], initial).phases(4, 0.004) == [
        {"name": "run", "start": 0.0, "end": 0.004, "first_step": 1, "last_step": 4}]


def test_prescribed_motion_starts_at_the_release_instant():
    spheres = ParticleArrays.of([(0.1, 0.0, 0.0)], 0.01, 2500.0, id=[4],
                                motions=[ConstantMotion(kind="constant", velocity=(0.2, 0.0, 0.0))])
    dt = 1e-3
    motion = PrescribedMotion(spheres, time_step=dt, release_time=0.0025)
    zeros = HydroForces.zeros([4])
    steps = {1: motion.initial_states()}
    for n in range(1, 6):
        steps[n + 1] = motion.advance(n, n * dt, dt, zeros)
    for n in (1, 2, 3):  # start at 0, 1, 2 ms < 2.5 ms: held at x0, at rest
        np.testing.assert_array_equal(steps[n].position, [[0.1, 0.0, 0.0]])
        np.testing.assert_array_equal(steps[n].velocity, [[0.0, 0.0, 0.0]])
    # step 4 starts at 3 ms, the first boundary after T: the motion runs from T_r = 3 ms,
    # x(t(n)) = x0 + v (t(n) - T_r) (reference: the constant motion's closed form)
    for n in (4, 5, 6):
        np.testing.assert_allclose(steps[n].position, [[0.1 + 0.2 * (n * dt - 0.003), 0.0, 0.0]], rtol=1e-14)
        np.testing.assert_array_equal(steps[n].velocity, [[0.2, 0.0, 0.0]])
    assert motion.released_at == pytest.approx(0.003, rel=1e-15)


class RecordingFluid:
    """A fluid in the coupler's own process that keeps the STATES it is sent and answers zero force."""

    name = "recording"

    def __init__(self):
        self.sent = []

    def prepare(self, run_dir):
        pass

    def start(self, transport):
        pass

    def exchange(self, step, time, states, final):
        self.sent.append((step, time, states.flags.copy(), states.position.copy()))
        return HydroForces.zeros(states.id)

    def finish(self, timeout):
        pass

    def stop(self):
        pass

    def log_tail(self, lines=20):
        return ""


def test_coupler_sends_held_spheres_fixed_until_the_release_and_records_the_phases(tmp_path):
    # 12 steps of 1 ms, T = 4.5 ms: steps 1..5 start before T (held), the release at t(5) = 5 ms
    scene, derived = stand_in_scene(release_time=4.5e-3)
    particles = PrescribedMotion(derived.particles, time_step=1e-3, release_time=4.5e-3)
    fluid = RecordingFluid()
    summary = run_scene(scene, tmp_path / "run", fluid=fluid, particles=particles, progress=False,
                        derived=derived)
    assert summary["status"] == "completed", summary["reason"]
    free = derived.particles.free  # spheres 0 and 2 move, sphere 1 is fixed
    assert free.tolist() == [True, False, True]
    initial = derived.particles.position
    for step, time, flags, position in fluid.sent:
        if step <= 5:
            assert (flags & FLAG_FIXED).all(), (step, flags)
            np.testing.assert_array_equal(position, initial)
        else:
            np.testing.assert_array_equal(flags & FLAG_FIXED, [0, FLAG_FIXED, 0])
            # the motion from T_r = 5 ms: x0 + v (t(n) - T_r)
            np.testing.assert_allclose(position[0], initial[0] + np.array([0.1, 0.0, -0.02]) * (time - 5e-3),
                                       rtol=1e-12, atol=1e-15)
    assert summary["phases"] == [
        {"name": "spin_up", "start": 0.0, "end": pytest.approx(5e-3, rel=1e-15), "first_step": 1, "last_step": 5},
        {"name": "released", "start": pytest.approx(5e-3, rel=1e-15), "end": pytest.approx(0.012, rel=1e-15),
         "first_step": 6, "last_step": 12},
    ]
    written = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert [p["name"] for p in written["phases"]] == ["spin_up", "released"]
    with h5py.File(tmp_path / "run" / "particles.h5") as h5:
        position = h5["particles/position"][:]
    np.testing.assert_array_equal(position[:5], np.broadcast_to(initial, (5, 3, 3)))  # rows at 1..5 ms
