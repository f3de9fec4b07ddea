"""System test: the particle-phase statistics on a real pimpleFoam + YADE run give finite output.

Three spheres D = 10 mm in a closed 6 D box of fluid at rest (``tests/data/scenes/settling-sphere.yaml``'s
box, fluid and mesh): one fixed near the floor, two free side by side at mid-height, held for 5
steps (``run.release_time``) and then falling for 5, 10 steps of 0.5 ms (seconds). The statistics
read ``particles.h5`` (with its probe velocities) and the scene's numbers; u_tau is given (the box
has no drive), 0.05 m/s, so the threshold 0.1 u_tau = 5 mm/s is crossed a few steps after the
release (the buoyant free fall reaches it in 1.3 ms: (rho_p − rho_f)/(rho_p + rho_f/2) g = 3.9 m/s²).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from adapters.openfoam import OpenFOAMFluid
from workflow.coupler import run_scene
from workflow.scene import load_scene
from workflow.statistics.entrainment import entrainment_statistics
from workflow.statistics.forces import force_statistics
from workflow.statistics.particle_history import read_particle_history
from workflow.statistics.particle_scene import ParticleScene
from workflow.statistics.slots import slot_statistics
from workflow.statistics.transport import transport_statistics

pytestmark = pytest.mark.system

SCENE = """\
name: settling-three
description: Two free spheres held, then released, beside a fixed one in a closed box (YADE)
domain: {min: [-0.03, -0.03, -0.03], max: [0.03, 0.03, 0.03]}
gravity: [0.0, 0.0, -9.81]
fluid: {density: 1000.0, kinematic_viscosity: 1.0e-4}
particles:
  defaults: {diameter: 0.01, density: 2000.0}
  spheres:
    - {position: [0.0, 0.0, -0.018], fixed: true}
    - {position: [-0.012, 0.0, 0.0]}
    - {position: [0.012, 0.0, 0.0]}
mesh: {cells_per_diameter: 8}
dem: {backend: yade}
run: {end_time: 0.005, time_step: 0.0005, release_time: 0.0025}
"""


def test_every_particle_statistic_is_finite_on_a_real_run(tmp_path):
    path = tmp_path / "settling-three.yaml"
    path.write_text(SCENE, encoding="utf-8")
    scene = load_scene(path)
    derived = scene.derived
    run_dir = tmp_path / "run"
    summary = run_scene(scene, run_dir, n_procs=1, fluid=OpenFOAMFluid(scene, derived, 1), progress=False,
                        derived=derived)
    assert summary["status"] == "completed", summary.get("reason")
    history = read_particle_history(run_dir / "particles.h5")
    numbers = ParticleScene.of_scene(scene, u_tau=0.05)
    assert numbers.axis == 2 and numbers.diameter == pytest.approx(0.01) and numbers.u_tau == 0.05
    assert np.isfinite(history["probe_velocity"]).all()  # the probes lie in the uniform box

    slots = slot_statistics(history, numbers)
    assert slots.concentration.size == 60  # 0.1 D slots over the 6 D box
    assert np.isfinite(slots.concentration).all() and np.isfinite(slots.flux_density).all()
    solid = slots.concentration > 0
    assert np.isfinite(slots.mean_velocity[solid]).all()
    # Three spheres in the box: Σ c Δz A = 3 π D³ / 6, to 1e-12 (the slots hold them whole).
    assert slots.concentration @ slots.height * numbers.plane_area == pytest.approx(3 * math.pi * 1e-6 / 6, rel=1e-12)

    transport = transport_statistics(history, numbers)
    values = [transport.q_s_profile, transport.q_s_particles, transport.phi_profile, transport.phi_particles]
    assert np.isfinite(values).all() and transport.density_ratio == pytest.approx(2.0)
    assert abs(transport.relative_difference) < 0.05  # the agreement; measured: round-off

    # the free spheres' heights, 2.5..3.5 D up; every free sphere at every row
    forces = force_statistics(history, numbers, band=(0.45, 0.55), spheres="free")
    assert forces.unit == "G" and forces.spheres == "free"
    filled = forces.profiles.samples > 0
    assert filled.any() and forces.profiles.samples.sum() == 2 * 10
    for values in (forces.profiles.drag_mean, forces.profiles.drag_std, forces.profiles.lift_mean,
                   forces.profiles.lift_std):
        assert np.isfinite(values[filled]).all()
    band = forces.band
    assert band.samples == 20
    assert np.isfinite([band.mean, band.std, band.exceedance, band.exceedance_standard_error]).all()
    assert np.isfinite(band.pdf_density).all()

    released = [p for p in summary["phases"] if p["name"] == "released"][0]
    # Every rest-to-motion transition (min_displacement 0): released for 5 steps, the spheres fall about
    # g t^2 / 2 = 3e-5 m, 0.003 D, far short of the default's 0.5 D reach
    entrainment = entrainment_statistics(history, numbers, min_displacement=0.0)
    assert entrainment.events.count == 2  # each free sphere once, after the release
    assert entrainment_statistics(history, numbers).events.count == 0  # neither left its place by 0.5 D
    assert (entrainment.events.time > released["start"]).all()
    assert entrainment.entrainment_probability == 1.0 and entrainment.sphere_count == 2
    assert (entrainment.events.quadrant_before > 0).all() and (entrainment.events.quadrant_at_event > 0).all()
    assert np.isfinite([entrainment.entrainment_rate, entrainment.event_probability]).all()
    assert np.isfinite(entrainment.moving_fraction).all()
    assert entrainment.cluster_sizes.sum() == 2

    # The default set: the moving spheres (above 0.1 u_tau at that row), the rows entrainment calls moving.
    moving = force_statistics(history, numbers, band=(0.45, 0.55))
    assert moving.spheres == "moving" and moving.threshold == pytest.approx(0.005)
    assert moving.band.samples == round(entrainment.moving_fraction.sum() * 2) > 0
    assert np.isfinite([moving.band.mean, moving.band.std, moving.band.exceedance]).all()
    assert moving.free_band.samples == 20

    # The scalars stats.json takes: valid JSON (no NaN), the keys present and finite here
    # (sweep_correlation is not: in fluid near rest no candidate sample saw a sweep, P(E | Q4) is 0/0).
    scalars = transport.scalars() | forces.scalars() | entrainment.scalars()
    json.dumps(scalars, allow_nan=False)
    for key in ("q_s", "phi", "q_s_profile", "phi_profile", "entrainment_probability", "lift_band_mean",
                "lift_exceeds_weight_probability", "drag_mean_peak", "event_probability", "moving_fraction"):
        assert scalars[key] is not None and math.isfinite(scalars[key]), key
