"""Our profiles in wall units against the channel DNS of Moser, Kim & Mansour (1999).

The reference (``workflow/reference_data/mkm1999_chan180_profiles.csv``,
Re_tau = 178, wall to centreline) is interpolated linearly in y+ at our
layers' y+; layers beyond its range (y+ above the centreline's 178.12) are
left out. :func:`compare_with_reference` returns

- ``u_plus``: relative error |U+ − U+_ref| / U+_ref over the layers with y+ > 5
  (below, U+ ≈ y+ and the relative error of a tiny number says little):
  ``max``, ``mean``, and the ``layers`` compared;
- ``rms_plus``: for u', v', w' (streamwise, wall-normal, spanwise) and the
  Reynolds shear stress uv+, the ``max`` and ``mean`` absolute differences in
  wall units over every layer in range;
- ``bulk_plus``: U_b+ against 15.69 (Lee & Moser 2015, Re_tau 182; REFERENCE.md
  §7), ``value``, ``reference``, ``relative_error``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..reference_data import load_columns
from .wall_units import WallProfiles

__all__ = ["BULK_VELOCITY_PLUS", "ChannelReference", "channel_reference", "compare_with_reference"]

BULK_VELOCITY_PLUS = 15.69
"""U_b / u_tau of the closed channel at Re_tau 182: Lee & Moser (2015), J. Fluid Mech. 774, 395."""

MKM180_FILE = "mkm1999_chan180_profiles.csv"
U_PLUS_FROM = 5.0
"""The U+ error is judged above this y+ (REFERENCE: issue 12, "U+ within 5 % for y+ > 5")."""


@dataclass(frozen=True)
class ChannelReference:
    """The reference profile: ``y_plus``, ``u_plus``, ``rms_plus`` (n, 3: u', v', w'), ``uv_plus``."""

    name: str
    y_plus: np.ndarray
    u_plus: np.ndarray
    rms_plus: np.ndarray
    uv_plus: np.ndarray


@lru_cache(maxsize=1)
def channel_reference() -> ChannelReference:
    """Moser, Kim & Mansour (1999) at Re_tau 178, read from the project's reference data."""
    column = load_columns(MKM180_FILE)
    rms = np.sqrt(np.clip(np.stack([column["uu_plus"], column["vv_plus"], column["ww_plus"]], axis=1), 0, None))
    return ChannelReference(
        name="Moser, Kim & Mansour (1999), Re_tau 178", y_plus=column["y_plus"],
        u_plus=column["U_plus"], rms_plus=rms, uv_plus=column["uv_plus"],
    )


def _differences(ours: np.ndarray, theirs: np.ndarray) -> dict[str, float]:
    gap = np.abs(ours - theirs)
    gap = gap[np.isfinite(gap)]
    if gap.size == 0:
        return {"max": float("nan"), "mean": float("nan")}
    return {"max": float(gap.max()), "mean": float(gap.mean())}


def compare_with_reference(wall: WallProfiles, reference: ChannelReference | None = None,
                           y_plus_max: float | None = None) -> dict:
    """Errors of ``wall`` against ``reference`` (default: :func:`channel_reference`); see the module.

    ``y_plus_max`` ends the comparison below the reference's centreline: an
    open channel (free-slip lid) is compared near the wall and in the log
    region only, y/d < 0.3 (REFERENCE.md §7), i.e. ``y_plus_max = 0.3 Re_tau``.
    """
    reference = reference or channel_reference()
    top = reference.y_plus[-1] if y_plus_max is None else min(float(y_plus_max), reference.y_plus[-1])
    inside = (wall.y_plus >= reference.y_plus[0]) & (wall.y_plus <= top)
    y = wall.y_plus[inside]

    def at(values: np.ndarray) -> np.ndarray:
        return np.interp(y, reference.y_plus, values)

    judged = y > U_PLUS_FROM
    u_ref = at(reference.u_plus)
    relative = np.abs(wall.u_plus[inside] - u_ref)[judged] / u_ref[judged]
    relative = relative[np.isfinite(relative)]
    rms = {
        name: _differences(wall.rms_plus[inside, k], at(reference.rms_plus[:, k]))
        for k, name in enumerate(("u", "v", "w"))
    }
    rms["uv"] = _differences(wall.uv_plus[inside], at(reference.uv_plus))
    return {
        "reference": reference.name,
        "y_plus_range": [float(reference.y_plus[0]), float(top)],
        "layers": int(inside.sum()),
        "u_plus": {
            "above_y_plus": U_PLUS_FROM,
            "layers": int(relative.size),
            "max_relative_error": float(relative.max()) if relative.size else float("nan"),
            "mean_relative_error": float(relative.mean()) if relative.size else float("nan"),
        },
        "rms_plus": rms,
        "bulk_plus": {
            "value": wall.bulk_plus,
            "reference": BULK_VELOCITY_PLUS,
            "relative_error": (wall.bulk_plus - BULK_VELOCITY_PLUS) / BULK_VELOCITY_PLUS,
            "source": "Lee & Moser (2015), J. Fluid Mech. 774, 395: Re_tau 182",
        },
    }
