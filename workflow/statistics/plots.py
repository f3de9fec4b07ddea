"""Profile figures (matplotlib, Agg): U+ against log y+ and the rms velocities against y+."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .reference import ChannelReference, channel_reference
from .wall_units import WallProfiles

__all__ = ["plot_profiles", "LOG_LAW_KAPPA", "LOG_LAW_B"]

LOG_LAW_KAPPA = 0.41
LOG_LAW_B = 5.2
"""The smooth-wall log law U+ = ln(y+)/0.41 + 5.2 (REFERENCE.md §7)."""


def plot_profiles(wall: WallProfiles, path: Path, title: str = "",
                  reference: ChannelReference | None = None) -> Path:
    """Write ``path`` (PNG): left U+ (log y+) with the reference and the log law, right u', v', w' +."""
    import matplotlib  # deferred: matplotlib (a third of a second), only where a figure is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred: matplotlib (a third of a second), only where a figure is drawn

    reference = reference or channel_reference()
    figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4.5))
    positive = wall.y_plus > 0
    left.semilogx(wall.y_plus[positive], wall.u_plus[positive], "o-", ms=3, label="this run")
    left.semilogx(reference.y_plus[1:], reference.u_plus[1:], "k-", lw=1, label=reference.name)
    log_y = np.logspace(1, np.log10(max(200.0, float(np.nanmax(wall.y_plus, initial=1.0)))), 50)
    left.semilogx(log_y, np.log(log_y) / LOG_LAW_KAPPA + LOG_LAW_B, "k--", lw=1,
                  label=f"ln(y+)/{LOG_LAW_KAPPA} + {LOG_LAW_B}")
    viscous = np.logspace(-1, np.log10(11), 30)
    left.semilogx(viscous, viscous, "k:", lw=1, label="U+ = y+")
    left.set_xlabel("y+")
    left.set_ylabel("U+")
    left.legend(fontsize=8)
    for k, (name, colour) in enumerate(zip(("u'", "v'", "w'"), ("C0", "C1", "C2"))):
        right.plot(wall.y_plus, wall.rms_plus[:, k], "o-", ms=3, color=colour, label=f"{name}+ this run")
        right.plot(reference.y_plus, reference.rms_plus[:, k], "-", lw=1, color=colour, alpha=0.6,
                   label=f"{name}+ reference")
    right.set_xlabel("y+")
    right.set_ylabel("rms+")
    right.legend(fontsize=8)
    figure.suptitle(title or f"u_tau = {wall.u_tau:.4g} m/s, U_b+ = {wall.bulk_plus:.4g}")
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path
