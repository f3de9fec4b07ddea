"""The layouts of a run's JSON records (``docs/outputs.md``) as checks: ``summary.json``, ``stats.json``.

A record is read through :func:`workflow.safe_read.read_json` (a regular
file, bounded in size and depth, an object at the top) and then checked
here, key by key, against what ``docs/outputs.md`` says it holds, before any
reader uses a value of it: a refusal is one
:class:`~workflow.safe_read.UnreadableFile` line naming the file and the key,
``summary.json: got 'RUN/summary.json', whose phases[0].end is 'x'; accepted: ...``.
Only the keys the readers use are checked; a key that is absent where the
document allows it (an older run's summary) passes.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from typing import Any

from .safe_read import UnreadableFile, read_json, shown

__all__ = ["SUMMARY_LIMIT", "STATS_LIMIT", "STATUSES", "read_summary", "read_stats", "check_summary",
           "check_stats"]

SUMMARY_LIMIT = 16 << 20
"""The largest ``summary.json`` read (a ten Cate run's is 6 KiB)."""

STATS_LIMIT = 64 << 20
"""The largest ``stats/stats.json`` read (its ``window.times`` list grows with the written times)."""

STATUSES = ("running", "completed", "failed", "unstable", "interrupted")
"""``summary.json``'s ``status`` values (``running`` only while the coupler is alive, or was killed)."""

_Check = Callable[[Any], bool]


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _is_count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _or_null(check: _Check) -> _Check:
    return lambda value: value is None or check(value)


_NUMBER, _COUNT = _or_null(_is_number), _or_null(_is_count)
_TEXT = _or_null(lambda value: isinstance(value, str))
_NUMBER_OR_TEXT = _or_null(lambda value: _is_number(value) or isinstance(value, str))
_SAYS = {_NUMBER: "a finite number or null", _COUNT: "an integer >= 0 or null", _TEXT: "a string or null",
         _NUMBER_OR_TEXT: "a finite number, a string (why there is none) or null"}


def _refuse(key: str, path: str | os.PathLike[str], where: str, value: Any, accepted: str) -> UnreadableFile:
    text = repr(value) if isinstance(value, (int, float, bool)) or value is None else type(value).__name__
    if isinstance(value, str):
        text = repr(value[:40] + ("..." if len(value) > 40 else ""))
    return UnreadableFile(f"{key}: got {shown(path)}, whose {where} is {text}; accepted: {accepted}")


def _leaves(body: Mapping, checks: Mapping[str, _Check], key: str, path: str | os.PathLike[str],
            prefix: str = "") -> None:
    """Each of ``checks`` (dotted key -> predicate) that is present in ``body`` passes; an object on the way."""
    for dotted, check in checks.items():
        node: Any = body
        parts = dotted.split(".")
        for depth, part in enumerate(parts):
            if node is None:  # a null section: every key inside it null
                break
            if not isinstance(node, dict):
                where = prefix + ".".join(parts[:depth])
                raise _refuse(key, path, where, node, "an object (docs/outputs.md)")
            if part not in node:
                node = _ABSENT
                break
            node = node[part]
        if node is not _ABSENT and not check(node):
            raise _refuse(key, path, prefix + dotted, node, _SAYS.get(check, "what docs/outputs.md says"))


_ABSENT = object()

_SUMMARY = {
    "reason": _TEXT, "scene": _TEXT, "run_dir": _TEXT,
    "steps": _COUNT, "steps_planned": _COUNT, "cells": _COUNT, "particles": _COUNT, "n_procs": _COUNT,
    "output_every": _COUNT, "vtp_every": _COUNT, "sim_time": _NUMBER, "time_step": _NUMBER, "cpu_s": _NUMBER,
    "wall_s.total": _NUMBER, "time_split.dem_s": _NUMBER, "time_split.fluid.pressure_solve_s": _NUMBER,
    "time_split.fluid.velocity_solve_s": _NUMBER, "time_split.fluid.ibm_s": _NUMBER,
    "drive.gradient_applied": _NUMBER, "drive.friction_velocity_realised": _NUMBER,
    "drive.friction_velocity_expected": _NUMBER,
    "results.quantity": _TEXT, "results.value": _NUMBER, "results.reference": _NUMBER,
    "results.relative_error": _NUMBER, "results.curve.l2_relative_error": _NUMBER, "results.metric": _TEXT,
    # the metric's value, or why the run gives none (a run that covers none of a curve's times)
    "results.error": _NUMBER_OR_TEXT,
    # a staged run (run.precursor): the stage it is in, and its precursor's record
    "stage": _TEXT, "stages.precursor.dir": _TEXT, "stages.precursor.status": _TEXT,
    "stages.precursor.reason": _TEXT, "stages.precursor.steps": _COUNT, "stages.precursor.sim_time": _NUMBER,
    "stages.precursor.cells": _COUNT, "stages.precursor.n_procs": _COUNT, "stages.precursor.wall_s": _NUMBER,
    "stages.precursor.cpu_s": _NUMBER,
}
_PHASES = ("spin_up", "released", "run")


def check_summary(body: dict, path: str | os.PathLike[str]) -> dict:
    """``body`` (summary.json's) if it holds what ``docs/outputs.md`` says; UnreadableFile otherwise."""
    key = "summary.json"
    status = body.get("status", _ABSENT)
    if status not in STATUSES:
        shown_status = "absent" if status is _ABSENT else status
        raise _refuse(key, path, "status", shown_status, "one of " + ", ".join(STATUSES))
    _leaves(body, _SUMMARY, key, path)
    phases = body.get("phases", [])
    if not isinstance(phases, list) or len(phases) > len(_PHASES):
        raise _refuse(key, path, "phases", phases, f"a list of at most {len(_PHASES)} phases")
    for n, phase in enumerate(phases):
        where = f"phases[{n}]"
        if not isinstance(phase, dict):
            raise _refuse(key, path, where, phase, "an object {name, start, end, first_step, last_step}")
        if phase.get("name") not in _PHASES:
            raise _refuse(key, path, f"{where}.name", phase.get("name"), "one of " + ", ".join(_PHASES))
        for name in ("start", "end"):
            if not _is_number(phase.get(name)) or phase[name] < 0:
                raise _refuse(key, path, f"{where}.{name}", phase.get(name), "a finite time >= 0, s")
        if phase["end"] < phase["start"]:
            raise _refuse(key, path, f"{where}.end", phase["end"], f"a time >= its start {phase['start']!r}")
        _leaves(phase, {"first_step": _COUNT, "last_step": _COUNT}, key, path, prefix=f"{where}.")
    return body


def read_summary(path: str | os.PathLike[str]) -> dict:
    """``summary.json`` read (:func:`read_json`) and checked (:func:`check_summary`)."""
    return check_summary(read_json(path, "summary.json", SUMMARY_LIMIT, "a run's summary.json"), path)


_STATS_REQUIRED = ("run", "scene", "window", "u_tau", "scales", "why", "files")
_STATS = {
    "run": _TEXT, "scene": _TEXT, "axis": _TEXT, "streamwise": _TEXT,
    "window.phase": _TEXT, "window.means": _TEXT, "window.start_time": _NUMBER, "window.end_time": _NUMBER, "window.snapshots": _COUNT,
    **{f"u_tau.{name}": _NUMBER for name in ("used", "given", "wall_shear", "total_stress", "driving_force",
                                             "total_stress_at_bed", "wall_shear_monitor")},
    "u_tau.used_from": _TEXT,
    **{f"scales.{name}": _NUMBER for name in ("diameter", "depth", "density_ratio", "submerged_weight")},
    **{f"bed.{name}": _NUMBER for name in ("y_b", "k_s", "k_s_plus", "h", "bulk_velocity_plus", "re_h_plus", "k",
                                           "y_b_over_k", "k_s_over_k")},
    "bed.fit_from": _TEXT,
    **{f"shields.{name}": _NUMBER for name in ("theta", "theta_drive", "theta_scene", "critical", "d_star", "ratio",
                                               "excess", "ratio_scene")},
    "shields.phi_formulas_at": _TEXT, "force_spheres": _TEXT, "force_spheres_requested": _TEXT,
    **{name: _NUMBER for name in ("wall", "nu", "bulk_velocity", "bulk_velocity_plus", "surface_velocity",
                                  "surface_velocity_plus", "peak_rms_streamwise_plus", "q_s", "q_s_profile",
                                  "phi", "lift_band_mean", "lift_band_std", "lift_exceeds_weight_probability",
                                  "lift_band_free_mean", "lift_band_free_std", "lift_exceeds_weight_probability_free",
                                  "drag_mean_peak", "entrainment_probability", "entrainment_events",
                                  "entrainment_min_rest", "entrainment_min_displacement",
                                  "fraction_preceded_by_sweep", "sweep_correlation")},
    "cells": _COUNT, "layers": _COUNT,
}


def check_stats(body: dict, path: str | os.PathLike[str]) -> dict:
    """``body`` (stats/stats.json's) if it holds what ``entrain stats`` writes (``docs/outputs.md``)."""
    key = "stats.json"
    missing = [name for name in _STATS_REQUIRED if name not in body]
    if missing:
        raise UnreadableFile(f"{key}: got {shown(path)}, which has no {', '.join(missing)}; accepted: the "
                             f"stats.json `entrain stats` writes (docs/outputs.md: {', '.join(_STATS_REQUIRED)}, ...)")
    _leaves(body, _STATS, key, path)
    for name in ("window", "u_tau", "scales", "why", "files"):
        if not isinstance(body[name], dict):
            raise _refuse(key, path, name, body[name], "an object (docs/outputs.md)")
    for name in ("why", "files"):
        for entry, value in body[name].items():
            if not (value is None or isinstance(value, str)):
                raise _refuse(key, path, f"{name}.{entry}", value, "a string or null")
    return body


def read_stats(path: str | os.PathLike[str]) -> dict:
    """``stats/stats.json`` read (:func:`read_json`) and checked (:func:`check_stats`)."""
    return check_stats(read_json(path, "stats.json", STATS_LIMIT, "a run's stats/stats.json"), path)
