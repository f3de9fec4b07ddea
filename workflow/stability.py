"""Run-time divergence checks: stop a run that has gone unstable, and say why.

After each exchange the coupler calls ``check_forces`` and, after the particle
participant has advanced, ``check_states``. Either raises ``Unstable`` (one
line naming the step, the particle and the criterion); ``run_scene`` then stops
the programs, keeps ``particles.h5`` up to the last complete step, and writes
``status: unstable``. The criteria, with h the uniform cell size and dt the
fluid step:

- a non-finite hydrodynamic force, torque, position or velocity;
- marker slip above h / dt: the forcing no longer imposes the particle's
  velocity (at Courant numbers below 1 the imposed speeds are below h / dt);
- a particle that moves more than one cell per fluid step (|v| dt > h);
- a particle centre outside the domain on an axis that is not periodic.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from workflow.scene import Scene

__all__ = ["Unstable", "check_forces", "check_states"]


class Unstable(RuntimeError):
    """The coupled run diverged; ``str`` is the one-line reason."""


def check_forces(step: int, forces: object, cell_size: float, dt: float) -> None:
    """Non-finite forces, or marker slip above h/dt, raise ``Unstable``."""
    for name in ("force", "torque", "slip_rms"):
        values = np.asarray(getattr(forces, name))
        bad = ~np.isfinite(values.reshape(len(values), -1 if values.size else 0)).all(axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            raise Unstable(
                f"unstable at step {step}: non-finite hydrodynamic {name} of particle "
                f"{int(forces.id[i])}"
            )
    limit = cell_size / dt
    slip = np.asarray(forces.slip_rms)
    if (slip > limit).any():
        i = int(np.argmax(slip))
        raise Unstable(
            f"unstable at step {step}: marker slip {slip[i]:.3g} m/s of particle "
            f"{int(forces.id[i])} exceeds h/dt = {limit:.3g} m/s (the forcing has lost the "
            f"particle; try a smaller run.time_step or more ibm.forcing_iterations)"
        )


def check_states(step: int, states: object, scene: Scene, cell_size: float, dt: float) -> None:
    """Non-finite states, more than one cell per step, or leaving the domain raise ``Unstable``."""
    position = np.asarray(states.position)
    velocity = np.asarray(states.velocity)
    for name, values in (("position", position), ("velocity", velocity),
                         ("angular velocity", np.asarray(states.angular_velocity))):
        bad = ~np.isfinite(values).all(axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            raise Unstable(f"unstable at step {step}: non-finite {name} of particle {int(states.id[i])}")
    speed = np.linalg.norm(velocity, axis=1)
    if (speed * dt > cell_size).any():
        i = int(np.argmax(speed))
        raise Unstable(
            f"unstable at step {step}: particle {int(states.id[i])} moves {speed[i]:.3g} m/s, "
            f"more than one cell (h = {cell_size:.3g} m) per fluid step of {dt:.3g} s"
        )
    lo, hi = np.asarray(scene.domain.min), np.asarray(scene.domain.max)
    walled = ~np.asarray(scene.domain.periodic, dtype=bool)
    outside = (((position < lo) | (position > hi)) & walled).any(axis=1)
    if outside.any():
        i = int(np.argmax(outside))
        raise Unstable(
            f"unstable at step {step}: particle {int(states.id[i])} left the domain at "
            f"{np.round(position[i], 6).tolist()} m"
        )
