"""Unit test of workflow/statistics/run_bed.py: the bed of stats.json from a synthetic open channel.

An open channel of depth d = 1 m (free-slip lid) over the study's bed
(REFERENCE.md section 1: y_b = 0.84 k, k_s = 0.807 k, k = 0.3 d, i.e. y_b = 0.252 m,
k_s = 0.2421 m), u_tau = 0.05 m/s: the fully rough log law (kappa 0.41, B 8.5)
above y_b and the linear total stress of a steady drive u_tau² (d − z)/(d − y_b),
solid in the layers below 0.3 d (the crests), 100 layers. The fit range is
chosen by run_bed (the crest to half the clear depth above it). Reference: the
planted y_b, k_s and u_tau within 1e-5 (the fit is exact on the log law;
measured 1e-7 by stfluid's own test), and the Table I numbers from them by
their definitions (k_s+ = k_s u_tau / nu, h = d − y_b, Re_h+ = h u_tau / nu).
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from workflow.scene import validate_scene
from workflow.statistics.bed import log_law
from workflow.statistics.profiles import FluidProfiles
from workflow.statistics.run_bed import bed_statistics

D_DEPTH, Y_B, K_S, U_TAU, NU = 1.0, 0.252, 0.2421, 0.05, 1e-4


def _scene(**extra):
    return validate_scene({
        "name": "bed", "gravity": [0, 0, -9.81], "fluid": {"density": 1000, "kinematic_viscosity": NU},
        "domain": {"min": [0, 0, 0], "max": [1, 0.5, D_DEPTH], "periodic": [True, True, False]},
        "boundaries": {"zmin": "wall", "zmax": "slip"},
        "flow": {"drive": {"kind": "pressure_gradient", "gradient": U_TAU**2 / (D_DEPTH - Y_B)}},
        "particles": {"defaults": {"diameter": 0.1, "density": 2650}, "spheres": [{"position": [0.5, 0.25, 0.25],
                                                                                  "fixed": True}]},
        "mesh": {"cells_per_diameter": 6}, "run": {"end_time": 1.0, "time_step": 0.1}, **extra,
    })


def _profiles():
    layers = 100
    z = (np.arange(layers) + 0.5) / layers * D_DEPTH
    velocity = np.nan_to_num(U_TAU * log_law(z, Y_B, K_S))
    stress = np.where(z > 0.3, U_TAU**2 * (D_DEPTH - z) / (D_DEPTH - Y_B), 0.5 * U_TAU**2)
    fluid = np.where(z < 0.3, 0.6, 1.0)
    mean = np.zeros((layers, 3))
    mean[:, 0] = velocity
    gradient = np.gradient(velocity, z)
    covariance = np.zeros((layers, 3, 3))
    covariance[:, 0, 2] = covariance[:, 2, 0] = NU * gradient - stress  # total = viscous - Reynolds
    return FluidProfiles(axis="z", streamwise="x", wall=0.0, nu=NU, times=(1.0,), height=z,
                         cells_per_layer=np.full(layers, 16), fluid_fraction=fluid, mean_velocity=mean,
                         covariance=covariance, viscous_shear_stress=NU * gradient, bulk_velocity=float(velocity.mean()))


def test_the_bed_of_a_synthetic_open_channel_gives_the_studys_table_numbers():
    profiles = _profiles()
    np.testing.assert_allclose(profiles.total_shear_stress[profiles.height > 0.3],
                               (U_TAU**2 * (D_DEPTH - profiles.height) / (D_DEPTH - Y_B))[profiles.height > 0.3])
    record = SimpleNamespace(scene=_scene(), summary={"drive": {"gradient_applied": U_TAU**2 / (D_DEPTH - Y_B)}})
    why = {}
    bed = bed_statistics(record, profiles, why)
    assert why == {}
    assert bed["y_b"] == pytest.approx(Y_B, rel=1e-5) and bed["k_s"] == pytest.approx(K_S, rel=1e-5)
    assert bed["u_tau"] == pytest.approx(U_TAU, rel=1e-5) and bed["u_tau_from"] == "total_stress"
    assert bed["fit_range"][0] == pytest.approx(0.305)  # the first clear layer above the crests
    assert bed["fit_from"] == "bed"  # the sphere's top, 0.3, the lower of the two crests (0.305 the profile's)
    assert bed["fit_range"][1] == pytest.approx(0.305 + 0.5 * (1 - 0.305))
    assert bed["k_s_plus"] == pytest.approx(K_S * U_TAU / NU, rel=1e-5)
    assert bed["h"] == pytest.approx(D_DEPTH - Y_B, rel=1e-5)
    assert bed["re_h_plus"] == pytest.approx((D_DEPTH - Y_B) * U_TAU / NU, rel=1e-5)
    assert bed["u_tau_drive"] == pytest.approx(U_TAU, rel=1e-5)  # sqrt(G (d - y_b))
    # the layers' mean above y_b against the log law's analytic mean over h: within 2 % (measured +1.5 %:
    # the midpoint sum of 0.01 m layers misses the law's logarithmic singularity just above y_b)
    assert bed["bulk_velocity_plus"] == pytest.approx(bed["log_law_bulk_velocity_plus"], rel=0.02)


def test_no_bed_where_there_is_no_channel_or_no_solid():
    profiles = _profiles()
    why = {}
    assert bed_statistics(SimpleNamespace(scene=_scene(flow={}), summary={}), profiles, why) is None
    assert why["bed"].startswith("not a channel flow")
    clear = FluidProfiles(**{**profiles.__dict__, "fluid_fraction": np.ones(profiles.height.size)})
    why = {}
    assert bed_statistics(SimpleNamespace(scene=_scene(), summary={}), clear, why) is None
    assert why["bed"] == "no layer holds solid: no bed under the flow"


def test_a_profile_that_is_no_log_law_over_the_bed_gives_no_bed():
    # a laminar half-parabola over the same solid layers: the fit's y_b falls outside the bed
    profiles = _profiles()
    z = profiles.height
    mean = profiles.mean_velocity.copy()
    mean[:, 0] = np.where(z > 0.3, 0.1 * (z - 0.3) * (2 * D_DEPTH - 0.3 - z), 0.0)
    laminar = FluidProfiles(**{**profiles.__dict__, "mean_velocity": mean})
    why = {}
    assert bed_statistics(SimpleNamespace(scene=_scene(), summary={}), laminar, why) is None
    assert why["bed"].startswith("the log-law fit") and "outside the bed" in why["bed"] or \
        why["bed"].startswith("the log-law fit failed")


def test_the_shields_number_is_recovered_on_the_fitted_bed_beside_the_scenes():
    from workflow.shields import transport_band
    from workflow.statistics.run_shields import shields_statistics

    gradient = U_TAU**2 / (D_DEPTH - Y_B)
    record = SimpleNamespace(scene=_scene(), summary={"drive": {"gradient_applied": gradient}})
    why = {}
    bed = bed_statistics(record, _profiles(), why)
    found = shields_statistics(record, bed, U_TAU / math.sqrt(1 - Y_B / D_DEPTH), why)  # sqrt(G d)
    weight = 1.65 * 9.81 * 0.1  # (s - 1) g D, m2/s2
    # Recovered on the stress at the fitted y_b: u_tau(y_b)^2 / ((s - 1) g D) = 0.05^2 / 1.61865 = 0.0015445,
    # the planted u_tau within the fit's 1e-5 (so theta within 2e-5); the drive's u_tau^2 (1 - y_b/d), G (d - y_b)
    # at the fitted y_b, the same.
    assert found["theta"] == pytest.approx(U_TAU**2 / weight, rel=2e-5)
    assert found["theta"] == pytest.approx(0.0015445, rel=1e-4)
    assert found["theta_drive"] == pytest.approx(U_TAU**2 / weight, rel=2e-5)
    assert found["bed_level"] == pytest.approx(Y_B, rel=1e-5)
    # The scene's: the sphere at z 0.25 m tops at k = 0.3 m (the profile's solid layers' top), y_b = 0.84 k =
    # 0.252 m, u_tau^2 = G d: G (1 - 0.252) / 1.61865 (by hand).
    assert found["theta_scene"] == pytest.approx(gradient * (D_DEPTH - 0.252) / weight, rel=1e-12)
    assert found["bed_level_scene"] == pytest.approx(0.252, rel=1e-12)
    assert found["ratio"] == pytest.approx(found["theta"] / found["critical"], rel=1e-12)
    assert found["phi_formulas_at"] == "recovered"
    assert found["phi_formulas"] == transport_band(found["theta"])
    assert found["phi_formulas_excess"] == transport_band(found["theta"], found["critical"])
    # No bed fit: theta null with the bed's reason, the formulas at the scene's theta.
    why = {"bed": "no fluid profile"}
    unfitted = shields_statistics(record, None, 0.05, why)
    assert unfitted["theta"] is None and why["shields.theta"] == "no fluid profile"
    assert unfitted["phi_formulas_at"] == "scene"
    assert unfitted["phi_formulas"] == transport_band(unfitted["theta_scene"])
    assert unfitted["theta_drive"] is None and why["shields.theta_drive"] == "no fluid profile"
    assert shields_statistics(SimpleNamespace(scene=_scene(flow={}), summary={}), None, None, why) is None
    assert why["shields"].startswith("the scene sets no Shields number")


def test_the_fit_starts_where_it_is_told_and_the_ratios_take_the_scenes_crest():
    # A thin bed-load layer over the bed (fluid fraction 0.995 up to 0.5): the automatic crest is its
    # top; --fit-from 0.35 (the study's released fit started at k = 0.35 d) starts the fit lower.
    profiles = _profiles()
    z = profiles.height
    saltating = FluidProfiles(**{**profiles.__dict__,
                                 "fluid_fraction": np.where(z < 0.3, 0.6, np.where(z < 0.5, 0.995, 1.0))})
    def on(z):  # the scene with its one sphere's centre at height z
        return _scene(particles={"defaults": {"diameter": 0.1, "density": 2650},
                                 "spheres": [{"position": [0.5, 0.25, z], "fixed": True}]})

    record = SimpleNamespace(scene=on(0.25), summary={"drive": {"gradient_applied": U_TAU**2 / (D_DEPTH - Y_B)}})
    # The bed's crest as made (the sphere's top, 0.3) bounds the start; the profile's crest alone is 0.505
    auto = bed_statistics(record, saltating, {})
    assert auto["fit_from"] == "bed" and auto["fit_range"][0] == pytest.approx(0.305)
    unbounded = SimpleNamespace(scene=on(0.9), summary=record.summary)
    above = bed_statistics(unbounded, saltating, {})
    assert above["fit_from"] == "crest" and above["fit_range"][0] == pytest.approx(0.505)
    given = bed_statistics(record, saltating, {}, fit_from=0.35)
    assert given["fit_from"] == "given" and given["fit_range"][0] == pytest.approx(0.355)  # the first layer at or above
    # reference: the planted log law (y_b 0.252, k_s 0.2421); the fit recovers it from either start, 1e-5
    for bed in (auto, given):
        assert bed["y_b"] == pytest.approx(Y_B, rel=1e-5) and bed["k_s"] == pytest.approx(K_S, rel=1e-5)
    # k: the scene's crest, the sphere's top at 0.25 + 0.05 m; the ratios exact
    assert given["k"] == pytest.approx(0.3, rel=1e-12)
    assert given["y_b_over_k"] == pytest.approx(given["y_b"] / 0.3, rel=1e-12)
    assert given["k_s_over_k"] == pytest.approx(given["k_s"] / 0.3, rel=1e-12)
    with pytest.raises(ValueError, match=r"^--fit-from: got 1.0; accepted: a height above the bottom face below"):
        bed_statistics(record, saltating, {}, fit_from=1.0)
    why = {}
    assert bed_statistics(record, saltating, why, fit_from=0.999) is None
    assert why["bed"].startswith("fewer than three layers from --fit-from")
