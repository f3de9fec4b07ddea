"""The choices a user makes for a run's statistics (``entrain stats``' options), checked in one place.

:class:`StatisticsChoices` carries them from the command line to
:func:`.run_statistics.compute_statistics`, each with its default and the key
that names it in a refusal:

- ``force_spheres`` (``--force-spheres``): the set the force statistics count,
  ``moving`` (the study's), ``free`` or ``all`` (:mod:`.forces`);
- ``min_rest`` (``--min-rest``, s, default 0) and ``min_displacement``
  (``--min-displacement``, in D, default 0.5): what makes a rest-to-motion
  transition an entrainment event (:mod:`.entrainment`);
- ``fit_from`` (``--fit-from``, m above the bottom face, default None): the
  lower end of the bed's log-law fit and stress line; None takes the crest
  (:mod:`.run_bed`). The study fitted its released bed from a height it chose
  (k = 0.35 d, Table II);
- ``means`` (``--means``): the fluid profiles from the written ``snapshots``
  (default: any window or phase) or from OpenFOAM's ``running`` means, every
  step since ``run.average_from`` (:func:`.running_means.running_fluid_profiles`:
  far more samples; the whole averaging window only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .entrainment import MIN_DISPLACEMENT
from .forces import force_sphere_set

__all__ = ["MEANS", "StatisticsChoices"]

MEANS = ("snapshots", "running")
"""Where the fluid profiles come from (the module doc)."""


def _at_least_zero(value: float, key: str, unit: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not (math.isfinite(number) and number >= 0):
        raise ValueError(f"{key}: got {value!r}; accepted: a number >= 0 ({unit})")
    return number


@dataclass(frozen=True)
class StatisticsChoices:
    """``entrain stats``' choices (the module doc); :meth:`checked` refuses a bad one in one line."""

    force_spheres: str = "moving"
    min_rest: float = 0.0
    min_displacement: float = MIN_DISPLACEMENT
    fit_from: float | None = None
    means: str = "snapshots"

    def checked(self) -> StatisticsChoices:
        """The choices as numbers (text from the command line read as such) if every one is accepted;
        ValueError in one line naming the option otherwise."""
        force_sphere_set(self.force_spheres, "--force-spheres")
        rest = _at_least_zero(self.min_rest, "--min-rest", "s")
        displacement = _at_least_zero(self.min_displacement, "--min-displacement", "sphere diameters")
        if displacement > 100:
            raise ValueError(f"--min-displacement: got {self.min_displacement!r}; accepted: 0 to 100 sphere diameters")
        low = None
        if self.fit_from is not None:
            low = _at_least_zero(self.fit_from, "--fit-from", "m above the bottom face")
            if low == 0:
                raise ValueError(f"--fit-from: got {self.fit_from!r}; accepted: a height > 0, m above the bottom face")
        if self.means not in MEANS:
            raise ValueError(f"--means: got {self.means!r}; accepted: snapshots (the written fields of the window) "
                             f"or running (OpenFOAM's running means since run.average_from)")
        return replace(self, min_rest=rest, min_displacement=displacement, fit_from=low)
