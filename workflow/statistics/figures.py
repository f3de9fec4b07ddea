"""The figures of ``entrain stats`` beside ``profiles.png`` (matplotlib, Agg), each a PNG in ``stats/``.

- :func:`plot_fluid_profiles`: ``fluid.png``, the SI profiles against the wall
  distance (mean streamwise velocity and fluid fraction; rms velocities; the
  Reynolds, viscous and total shear stresses), drawn for every run with a
  fluid profile, wall units or not;
- :func:`plot_series`: one PNG of curves against a shared axis (the particle
  phase's concentration and flux against height, PDFs), each panel a dict of
  labelled curves.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .profiles import AXES, FluidProfiles

__all__ = ["plot_fluid_profiles", "plot_series"]


def _pyplot():
    import matplotlib  # deferred: matplotlib (a third of a second), only where a figure is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred: matplotlib (a third of a second), only where a figure is drawn

    return plt


def plot_fluid_profiles(profiles: FluidProfiles, path: Path, title: str = "") -> Path:
    """``path`` (PNG): U_s and the fluid fraction, the rms velocities, the shear stresses, against
    the distance from the wall (m)."""
    plt = _pyplot()
    y = profiles.wall_distance
    figure, (left, middle, right) = plt.subplots(1, 3, figsize=(13, 4.5), sharey=True)
    left.plot(profiles.streamwise_velocity, y, "o-", ms=3, label=f"U_{profiles.streamwise}")
    left.set_xlabel("mean streamwise velocity, m/s")
    left.set_ylabel(f"distance from the wall along {profiles.axis}, m")
    twin = left.twiny()
    twin.plot(profiles.fluid_fraction, y, "k:", lw=1)
    twin.set_xlabel("fluid fraction (dotted)")
    for k, axis in enumerate(AXES):
        middle.plot(profiles.rms_velocity[:, k], y, "o-", ms=3, label=f"{axis}'")
    middle.set_xlabel("rms velocity, m/s")
    middle.legend(fontsize=8)
    right.plot(-profiles.reynolds_shear_stress, y, "o-", ms=3, label="-<u'v'> (Reynolds)")
    right.plot(profiles.viscous_shear_stress, y, "s-", ms=3, label="nu dU/dy (viscous)")
    right.plot(profiles.total_shear_stress, y, "k-", lw=1.5, label="total")
    right.set_xlabel("shear stress, m²/s²")
    right.legend(fontsize=8)
    for axes in (left, middle, right):
        axes.grid(True, alpha=0.3)
    figure.suptitle(title or f"{len(profiles.times)} snapshots, t = {min(profiles.times):.4g} to "
                             f"{max(profiles.times):.4g} s")
    figure.tight_layout()
    return _save(figure, path)


def plot_series(panels: Sequence[tuple[str, str, Mapping[str, tuple[np.ndarray, np.ndarray]]]], path: Path,
                title: str = "", vertical: bool = True) -> Path:
    """``path`` (PNG), one panel per ``(x label, y label, {label: (x, y)})``; with ``vertical``
    the profiles are drawn against height on the vertical axis (``(x, y)`` is then (value, height))."""
    plt = _pyplot()
    figure, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 4.5), squeeze=False)
    for ax, (x_label, y_label, curves) in zip(axes[0], panels):
        for label, (x, y) in curves.items():
            ax.plot(np.asarray(x), np.asarray(y), "o-", ms=3, label=label)
        ax.set_xlabel(x_label)
        ax.set_ylabel(y_label)
        ax.grid(True, alpha=0.3)
        if len(curves) > 1:
            ax.legend(fontsize=8)
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    return _save(figure, path)


def _save(figure, path: Path) -> Path:
    import matplotlib.pyplot as plt  # deferred: matplotlib (a third of a second), only where a figure is drawn

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path
