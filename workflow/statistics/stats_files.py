"""``RUN/stats/``: the files ``entrain stats`` writes from a :class:`.run_statistics.RunStatistics`.

- ``stats.json``: the scalars (``docs/outputs.md`` lists every key), with
  ``files`` (what was written, relative to the run directory);
- ``stats.h5``: one group per section (``fluid``, and the particle phase's),
  each dataset with its ``units`` attribute; the root's attributes hold the
  window (``window_start``, ``window_end``, ``phase``), the run, the scene, a
  ``units`` JSON map and the software versions;
- ``profiles.csv`` (:func:`.run_profiles.write_profiles_csv`), ``profiles.png``
  (wall units, where a u_tau is known), ``fluid.png`` (SI), and the
  figures the sections bring (``figures``: name -> a drawing function).

:func:`check_stats_dir` is called before anything is computed: ``stats/``
must be a directory (or absent), and none of the names written there a FIFO,
a device, a directory or a link (a figure or a CSV is written in place, and
would block on a FIFO or write through a link).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from workflow.safe_read import UnreadableFile, shown

from .figures import plot_fluid_profiles
from .plots import plot_profiles
from .run_profiles import write_profiles_csv
from .run_statistics import RunStatistics
from workflow.outputs import software_versions

if TYPE_CHECKING:
    from workflow.run_record import RunRecord

__all__ = ["check_stats_dir", "write_run_statistics", "STATS_H5", "STATS_JSON", "WRITTEN"]

STATS_H5 = "stats.h5"
STATS_JSON = "stats.json"
WRITTEN = (STATS_JSON, STATS_H5, f"{STATS_JSON}.tmp", "stats.h5.tmp", "profiles.csv", "fluid.png", "profiles.png",
           "concentration_flux.png", "forces.png", "report.md", ".report.md.tmp", "mesh")
"""The names ``entrain stats`` and ``entrain report`` write in ``stats/`` (``mesh`` a directory)."""


def check_stats_dir(stats_dir: Path) -> None:
    """UnreadableFile (one line) unless ``stats_dir`` is absent or a directory (not a link) in which
    each name of ``WRITTEN`` is absent or of its kind (a regular file; ``mesh`` a directory)."""
    stats_dir = Path(stats_dir)
    accepted = "stats/ as entrain stats writes it: a directory of regular files (or none)"
    for path in (stats_dir, *(stats_dir / name for name in WRITTEN)):
        if not os.path.lexists(path):
            if path == stats_dir:
                return
            continue
        directory = path == stats_dir or path.name == "mesh"
        if path.is_symlink() or not (path.is_dir() if directory else path.is_file()):
            kind = "a link" if path.is_symlink() else ("not a directory" if directory else "not a regular file")
            raise UnreadableFile(f"stats: got {shown(path)}, which is {kind}; accepted: {accepted}")


def _write_h5(path: Path, record: RunRecord, stats: RunStatistics) -> Path:
    import h5py  # deferred: h5py


    tmp = path.with_suffix(".h5.tmp")
    window = stats.scalars["window"]
    units: dict[str, str] = {}
    with h5py.File(tmp, "w") as h5:
        for section in stats.sections:
            group = h5.require_group(section.name)
            for name, values in section.arrays.items():
                data = np.asarray(values)
                dataset = group.create_dataset(name, data=data, compression="gzip" if data.size > 1024 else None)
                unit = section.units.get(name, "1")
                dataset.attrs["units"] = unit
                units[f"{section.name}/{name}"] = unit
            for key, value in section.attrs.items():
                group.attrs[key] = value if value is not None else "null"
        h5.attrs["run"] = record.name
        h5.attrs["scene"] = record.scene.name
        h5.attrs["phase"] = window.get("phase") or "none"
        for key in ("start_time", "end_time"):
            value = window.get(key)
            h5.attrs[f"window_{key.split('_')[0]}"] = float("nan") if value is None else float(value)
        h5.attrs["units"] = json.dumps(units)
        h5.attrs["software"] = json.dumps(software_versions())
        h5.attrs["description"] = ("entrain stats: the run's statistics over the window (window_start, "
                                   "window_end, s; phase); one group per section, SI units per dataset")
    tmp.replace(path)
    return path


def write_run_statistics(record: RunRecord, stats: RunStatistics,
                         figures: dict[str, Callable[[Path], Path]] | None = None) -> dict:
    """Write ``RUN/stats/`` (module doc); return stats.json's body as written."""
    out = record.stats_dir
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, str | None] = {}

    def relative(path: Path) -> str:
        return str(Path(path).relative_to(record.path))

    u_tau = stats.scalars["u_tau"]
    if stats.profiles is not None:
        files["profiles"] = relative(write_profiles_csv(out / "profiles.csv", stats.profiles, stats.wall,
                                                        u_tau.get("used_from")))
        files["fluid_figure"] = relative(plot_fluid_profiles(
            stats.profiles, out / "fluid.png", title=f"{record.name}: fluid profiles (SI)"))
    if stats.wall is not None:
        files["figure"] = relative(plot_profiles(
            stats.wall, out / "profiles.png",
            title=f"{record.name}: u_tau {stats.wall.u_tau:.4g} m/s ({u_tau.get('used_from')}), "
                  f"U_b+ {stats.wall.bulk_plus:.4g}"))
    for name, draw in {**stats.figures, **(figures or {})}.items():
        files[name] = relative(draw(out))
    files["stats_h5"] = relative(_write_h5(out / STATS_H5, record, stats))
    files["stats_json"] = relative(out / STATS_JSON)
    body = {**stats.scalars, "files": files}
    tmp = out / (STATS_JSON + ".tmp")
    tmp.write_text(json.dumps(body, indent=2) + "\n", encoding="utf-8")
    tmp.replace(out / STATS_JSON)
    return body
