"""The release rule (``run.release_time``): over which fluid steps the free spheres are held.

One rule, evaluated on the same numbers by every participant and by the
coupler, so that they agree to the bit on the step of the release: a sphere
free in the scene is held (at its initial position, at rest, flagged
``FIXED`` in ``STATES``) over every fluid step that *starts* before the
release time T, and free over every step that starts at or after it. The
release therefore comes at the first step boundary t(n) >= T: at T itself
when T is a whole number of steps, otherwise at the boundary just after it
(``summary.json``'s ``phases`` record the instant). "Starts before" allows
for the round-off of a sum of steps: t < T (1 - 1e-9).

The start of a step is the coupler's t(n - 1) (0 for step 1), which every
participant receives: the fluid as the time of ``STATES(n - 1)``, YADE as the
time of ``FORCES(n - 1)``, the prescribed motion as ``advance``'s ``time``.
"""

from __future__ import annotations

__all__ = ["RELEASE_TOLERANCE", "held_over"]

RELEASE_TOLERANCE = 1e-9
"""A step that starts within this fraction of T before T counts as starting at T."""


def held_over(step_start: float, release_time: float | None) -> bool:
    """Whether the free spheres are held over the fluid step that starts at ``step_start``, s."""
    return release_time is not None and step_start < release_time * (1.0 - RELEASE_TOLERANCE)
