"""Unit tests of the run-time divergence checks (workflow/stability.py)."""

from types import SimpleNamespace

import numpy as np
import pytest

from workflow.exchange import HydroForces, ParticleStates
from workflow.stability import Unstable, check_forces, check_states

H, DT = 1e-3, 1e-3   # one cell per step is 1 m/s


def forces(slip=1e-4, force=(0.0, 0.0, 1e-3)):
    return HydroForces(
        id=np.array([7]), force=np.array([force]), torque=np.zeros((1, 3)), slip_rms=np.array([slip])
    )


def states(position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, -0.1)):
    return ParticleStates(
        id=np.array([7]), flags=np.zeros(1, dtype=np.uint32), radius=np.array([1e-3]),
        position=np.array([position]), velocity=np.array([velocity]), angular_velocity=np.zeros((1, 3)),
    )


SCENE = SimpleNamespace(domain=SimpleNamespace(min=(-1, -1, -1), max=(1, 1, 1), periodic=(True, False, False)))


def test_sound_step_passes():
    check_forces(4, forces(), H, DT)
    check_states(4, states(), SCENE, H, DT)


def test_slip_beyond_one_cell_per_step_is_unstable():
    with pytest.raises(Unstable, match=r"step 4: marker slip 1.5 m/s of particle 7 exceeds h/dt = 1 m/s"):
        check_forces(4, forces(slip=1.5), H, DT)


def test_non_finite_force_is_unstable():
    with pytest.raises(Unstable, match="non-finite hydrodynamic force of particle 7"):
        check_forces(4, forces(force=(0.0, np.inf, 0.0)), H, DT)


def test_more_than_one_cell_per_step_is_unstable():
    with pytest.raises(Unstable, match="moves 1.2 m/s, more than one cell"):
        check_states(4, states(velocity=(0.0, 0.0, -1.2)), SCENE, H, DT)


def test_leaving_the_domain_through_a_wall_is_unstable_but_not_through_a_periodic_side():
    with pytest.raises(Unstable, match="left the domain"):
        check_states(4, states(position=(0.0, 0.0, -1.01)), SCENE, H, DT)
    check_states(4, states(position=(1.01, 0.0, 0.0)), SCENE, H, DT)   # periodic in x


def test_non_finite_velocity_is_unstable():
    with pytest.raises(Unstable, match="non-finite velocity of particle 7"):
        check_states(4, states(velocity=(np.nan, 0.0, 0.0)), SCENE, H, DT)


def test_the_librarys_own_stop_becomes_unstable_and_other_failures_stay_failures(tmp_path):
    from workflow.coupler import _as_unstable
    from workflow.errors import ProgramFailed

    tail = ("Time = 0.125\n\n--> FOAM FATAL ERROR: (openfoam-1912)\n"
            "entrainIBM: unstable: the fluid Courant number 1.36 exceeds its limit 1 (run.max_courant)\n\n"
            "    From void Foam::fv::entrainIBM::fail(const string&) const\n")
    error = _as_unstable(ProgramFailed("pimpleFoam", 1, ["pimpleFoam"], tmp_path / "log", tail), 25)
    assert isinstance(error, Unstable)
    assert str(error) == ("unstable at step 25: the fluid Courant number 1.36 exceeds its limit 1 "
                          "(run.max_courant)")
    assert error.log_tail == tail
    other = ProgramFailed("pimpleFoam", 1, ["pimpleFoam"], tmp_path / "log",
                          "--> FOAM FATAL ERROR:\nentrainIBM: count: STATES of step 3 has 2 particles\n")
    assert _as_unstable(other, 3) is other
