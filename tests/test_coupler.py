"""Integration tests of workflow/coupler.py: the real loop, a fake fluid over real transports.

The fake fluid (tests/fakes/fake_fluid.py) answers FORCES = −c·v, so every
recorded force is known exactly; the particles follow prescribed constant
velocities, so every recorded position is x0 + v t(n).
"""

import json
import os
import signal
import time
import xml.etree.ElementTree as ElementTree

import h5py
import numpy as np
import pytest
from fakes.participants import FakeFluid, stand_in_scene
from test_processes import gone_soon

from adapters.prescribed import PrescribedMotion
from workflow import metrics
from workflow.coupler import run_scene

DRAG = 0.5  # N s/m, the fake's default c


def run(tmp_path, *options, particles=None, **scene_options):
    scene, derived = stand_in_scene(**scene_options)
    pid_file = tmp_path / "pids"
    fluid = FakeFluid(scene, derived, "--pid-file", str(pid_file), *options)
    run_dir = tmp_path / "run"
    started = time.monotonic()
    summary = run_scene(
        scene, run_dir, fluid=fluid, particles=particles, progress=False, derived=derived
    )
    elapsed = time.monotonic() - started
    return summary, run_dir, elapsed, pid_file


def recorded_pids(pid_file):
    return [int(line) for line in pid_file.read_text().split()] if pid_file.exists() else []


def assert_nothing_left(pid_file):
    pids = recorded_pids(pid_file)
    assert pids, "the fake fluid recorded no pid"
    for pid in pids:
        assert gone_soon(pid, within=1.0), f"process {pid} outlived the coupler"


def read_history(run_dir):
    with h5py.File(run_dir / "particles.h5", "r") as history:
        return {
            "step": history["step"][:],
            "time": history["time"][:],
            "position": history["particles/position"][:],
            "velocity": history["particles/velocity"][:],
            "hydro_force": history["particles/hydro_force"][:],
            "hydro_torque": history["particles/hydro_torque"][:],
            "slip_rms": history["particles/slip_rms"][:],
        }


def test_full_run_gives_the_same_numbers_over_every_transport(tmp_path):
    histories = {}
    for transport, family in [("socket", "unix"), ("socket", "tcp"), ("file", "unix")]:
        where = tmp_path / f"{transport}-{family}"
        where.mkdir()
        summary, run_dir, _, pid_file = run(where, transport=transport, socket=family)
        assert summary["status"] == "completed", summary["reason"]
        assert summary["reason"] is None
        assert_nothing_left(pid_file)
        histories[transport, family] = read_history(run_dir)

    scene, derived = stand_in_scene()
    history = histories["socket", "unix"]
    steps = np.arange(1, 13)
    np.testing.assert_array_equal(history["step"], steps)
    np.testing.assert_allclose(history["time"], steps * 1e-3, rtol=1e-15)
    # prescribed constant velocity: x(t(n)) = x0 + v t(n), recorded with the forces of step n
    for index, particle in enumerate(scene.particle_list()):
        velocity = np.zeros(3) if particle.fixed else np.asarray(particle.motion.velocity)
        expected = particle.position + velocity * (steps * 1e-3)[:, None]
        np.testing.assert_allclose(history["position"][:, index], expected, rtol=1e-14, atol=1e-17)
    # the fake's linear drag, exactly
    np.testing.assert_allclose(history["hydro_force"], -DRAG * history["velocity"], rtol=1e-15)
    np.testing.assert_allclose(history["hydro_torque"][:, 0], [[0.0, -DRAG * 2.0, 0.0]] * 12)
    np.testing.assert_allclose(history["slip_rms"][:, 0], steps * 1e-6)
    for other in histories.values():
        for name, values in history.items():
            np.testing.assert_array_equal(other[name], values)


def test_adaptive_run_follows_the_fluids_courant_number_through_the_exchange(tmp_path):
    # The fake reports Co(n) = 0.25 dt(n) / dt(1); target 0.5: the step grows by 1.2 a step
    # (1, 1.2, 1.44, 1.728 ms) and holds at 2 ms, the last two split to land on 12 ms.
    summary, run_dir, _, pid_file = run(
        tmp_path, "--courant", "0.25", adaptive=True, max_time_step=4e-3
    )
    assert summary["status"] == "completed", summary["reason"]
    assert_nothing_left(pid_file)
    scene, _ = stand_in_scene()
    with h5py.File(run_dir / "particles.h5", "r") as history:
        time_step, courant = history["time_step"][:], history["courant"][:]
        times, position = history["time"][:], history["particles/position"][:]
    np.testing.assert_allclose(time_step[:5], [1e-3, 1.2e-3, 1.44e-3, 1.728e-3, 2e-3], rtol=1e-12)
    assert times[-1] == 0.012 and time_step.sum() == pytest.approx(0.012, rel=1e-14)
    np.testing.assert_allclose(np.diff(times), time_step[1:], rtol=1e-12)
    assert time_step[-1] == pytest.approx(time_step[-2], rel=1e-12)  # the last two split evenly
    np.testing.assert_allclose(courant, 0.25 * time_step / 1e-3, rtol=1e-12)  # what the fake sent
    # the prescribed motion is imposed at each t(n) of the varying steps
    velocity = np.asarray(scene.particle_list()[0].motion.velocity)
    np.testing.assert_allclose(position[:, 0], velocity * times[:, None], rtol=1e-13, atol=1e-18)
    assert summary["steps"] == len(times) < 12
    assert summary["time_steps"]["max"] == pytest.approx(2e-3, rel=1e-12)
    assert summary["time_steps"]["min"] == pytest.approx(1e-3, rel=1e-12)
    assert summary["time_steps"]["mean"] == pytest.approx(0.012 / len(times), rel=1e-12)


def test_fixed_run_records_its_constant_step(tmp_path):
    summary, run_dir, _, _ = run(tmp_path)
    with h5py.File(run_dir / "particles.h5", "r") as history:
        np.testing.assert_array_equal(history["time_step"][:], [1e-3] * 12)
    assert not summary["adaptive_time_step"] and "time_steps" not in summary


def test_run_directory_and_summary(tmp_path):
    summary, run_dir, _, _ = run(tmp_path)
    for name in ("scene.yaml", "case", "logs/fake_fluid.log", "logs/coupler.log",
                 "particles.h5", "particles.pvd", "summary.json"):
        assert (run_dir / name).exists(), name
    on_disk = json.loads((run_dir / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(summary))
    assert on_disk["scene"] == "stand-in"
    assert (on_disk["steps"], on_disk["particles"], on_disk["cells"]) == (12, 3, 1000)
    assert on_disk["sim_time"] == pytest.approx(0.012)
    # the split itself: tests/test_timesplit.py
    assert on_disk["wall_s"] == {"total": on_disk["time_split"]["total_s"]}
    assert "results" not in on_disk
    # a .vtp every vtp_every = 5 steps and at the last one
    collection = ElementTree.parse(run_dir / "particles.pvd").getroot()
    files = [dataset.get("file") for dataset in collection.iter("DataSet")]
    assert files == [f"particles/particles_{n:08d}.vtp" for n in (5, 10, 12)]
    assert not (run_dir / "entrain.sock").exists()


def test_crash_fails_fast_naming_the_program_with_its_log_tail(tmp_path):
    summary, run_dir, elapsed, pid_file = run(tmp_path, "--crash-at", "4", "--grandchild")
    assert elapsed < 5
    assert summary["status"] == "failed"
    assert summary["reason"] == (
        "fake_fluid failed (exit 3): fake fluid: floating point exception at step 4 (asked to crash)"
    )
    assert "fake fluid: step 3 t = 3.000000e-03" in summary["log_tail"]
    assert json.loads((run_dir / "summary.json").read_text())["status"] == "failed"
    assert_nothing_left(pid_file)
    history = read_history(run_dir)  # readable, with the completed steps
    np.testing.assert_array_equal(history["step"], [1, 2, 3])


def test_a_diverged_force_stops_the_run_as_unstable(tmp_path):
    summary, run_dir, elapsed, pid_file = run(tmp_path, "--nan-at", "3")
    assert summary["status"] == "unstable"
    assert summary["reason"] == "unstable at step 3: non-finite hydrodynamic force of particle 0"
    assert elapsed < 5
    assert_nothing_left(pid_file)
    np.testing.assert_array_equal(read_history(run_dir)["step"], [1, 2])


def test_hang_fails_after_the_coupling_timeout(tmp_path):
    summary, run_dir, elapsed, pid_file = run(tmp_path, "--hang-at", "5", "--grandchild", timeout=1.0)
    assert summary["status"] == "failed"
    assert summary["reason"].startswith("fake_fluid sent no FORCES(5) within 1 s")
    assert 1.0 <= elapsed < 6
    assert_nothing_left(pid_file)
    np.testing.assert_array_equal(read_history(run_dir)["step"], [1, 2, 3, 4])


@pytest.mark.parametrize("transport", ["socket", "file"])
def test_bad_token_is_refused(tmp_path, transport):
    summary, run_dir, elapsed, pid_file = run(tmp_path, "--bad-token", transport=transport)
    assert summary["status"] == "failed"
    assert summary["reason"].startswith("fake_fluid failed (exit 2)")
    assert "wrong token" in (run_dir / "logs" / "coupler.log").read_text()
    assert elapsed < 6
    assert_nothing_left(pid_file)


def test_garbage_is_reported_naming_the_field(tmp_path):
    summary, _, elapsed, pid_file = run(tmp_path, "--garbage")
    assert summary["status"] == "failed"
    assert summary["reason"].startswith("wire format: magic: got b'NOT ")
    assert elapsed < 6
    assert_nothing_left(pid_file)


class InterruptedAt(PrescribedMotion):
    """Prescribed motion that, at one step, behaves as if the user pressed Ctrl-C (or kill)."""

    def __init__(self, particles, time_step, step, signum=None, times=1):
        super().__init__(particles, time_step)
        self.at, self.signum, self.times = step, signum, times

    def advance(self, step, t, dt, forces, next_time=None):
        if step == self.at:
            if self.signum is None:
                raise KeyboardInterrupt
            for _ in range(self.times):
                os.kill(os.getpid(), self.signum)
                time.sleep(0.5)  # a second signal's handler raises before this ends
        return super().advance(step, t, dt, forces)


def test_ctrl_c_raised_in_the_loop_stops_the_fluid_with_stop_and_is_reraised(tmp_path):
    scene, derived = stand_in_scene()
    particles = InterruptedAt(derived.particles, 1e-3, step=3)
    with pytest.raises(KeyboardInterrupt):
        run(tmp_path, particles=particles)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["reason"] == "interrupted by SIGINT (Ctrl-C) at step 3"
    assert_nothing_left(tmp_path / "pids")
    log = (tmp_path / "run" / "logs" / "fake_fluid.log").read_text()
    assert "STOP received before step 4" in log  # interrupted while advancing step 3
    assert not (tmp_path / "run" / "checkpoints").exists()


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["sigterm", "sigint"])
def test_a_signal_in_the_loop_checkpoints_at_the_next_step_boundary_then_stops(tmp_path, signum):
    """Signalled while advancing step 3: STATES(4) asks the fluid to write step 4, the checkpoint
    of step 4 is sealed once FORCES(5) is back, then every program stops (status interrupted)."""
    from workflow.checkpoint import latest

    scene, derived = stand_in_scene()
    particles = InterruptedAt(derived.particles, 1e-3, step=3, signum=signum)
    with pytest.raises(KeyboardInterrupt) as raised:
        run(tmp_path, particles=particles)
    assert raised.value.signum == signum
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    name = signal.Signals(signum).name
    assert summary["reason"].startswith(f"interrupted by {name}")
    assert summary["reason"].endswith(f"resumable from step-00000004 (entrain run --resume {tmp_path / 'run'})")
    assert summary["steps"] == 4 and summary["checkpoint"]["step"] == 4
    checkpoint, skipped = latest(tmp_path / "run")
    assert checkpoint.step == 4 and skipped == []
    assert checkpoint.time == pytest.approx(4e-3, rel=1e-12)
    files = {entry["path"] for entry in checkpoint.manifest["files"]}
    assert {"coupler.json", "states.npz", "scene.yaml", "fluid/0.004/U", "fluid/0.004/uniform/time"} <= files
    assert_nothing_left(tmp_path / "pids")


def test_a_second_signal_stops_at_once_without_a_checkpoint(tmp_path):
    scene, derived = stand_in_scene()
    particles = InterruptedAt(derived.particles, 1e-3, step=3, signum=signal.SIGTERM, times=2)
    with pytest.raises(KeyboardInterrupt):
        run(tmp_path, particles=particles)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["reason"] == "interrupted by SIGTERM at step 3"
    assert "checkpoint" not in summary
    assert not list((tmp_path / "run").glob("checkpoints/step-*"))
    assert_nothing_left(tmp_path / "pids")


def test_reference_scene_gets_results(tmp_path):
    reference = {"name": "test", "quantity": "drag_coefficient", "value": 1.0, "source": "none"}
    summary, run_dir, _, _ = run(tmp_path, reference=reference, inflow_velocity=0.2)
    assert summary["status"] == "completed", summary["reason"]
    results = summary["results"]
    scene, _ = stand_in_scene(inflow_velocity=0.2)
    value = metrics.drag_coefficient(run_dir / "particles.h5", scene)
    assert results["value"] == pytest.approx(value)
    assert results["relative_error"] == pytest.approx(value - 1.0)
    assert results["averaging_window"]["steps"] == 2  # ceil(10 % of 12)


def test_a_real_scene_runs_with_the_fake_fluid(tmp_path):
    from workflow.scene.derived import derive
    from workflow.scene import load_scene

    scene = load_scene("moving-sphere", ["coupling.transport=file", "coupling.timeout=10"])
    derived = derive(scene)
    summary = run_scene(scene, tmp_path / "run", fluid=FakeFluid(scene, derived), progress=False)
    assert summary["status"] == "completed", summary["reason"]
    assert summary["steps"] == derived.steps and summary["cells"] == derived.cells
    with h5py.File(tmp_path / "run" / "particles.h5", "r") as history:
        assert history.attrs["scene"] == scene.to_yaml()
        velocity = np.asarray(scene.particles.defaults.motion.velocity)
        np.testing.assert_allclose(history["particles/hydro_force"][:, 0], [-DRAG * velocity] * derived.steps)
    assert (tmp_path / "run" / "scene.yaml").read_text() == scene.to_yaml()
