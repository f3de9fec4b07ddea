"""``stats/report.md``: a run's numbers beside a reference study's (``entrain report``).

:func:`write_report` reads ``stats/stats.json`` (``entrain stats`` writes it;
:func:`render_report` takes its body) and the study's numbers from the
project's reference data (``workflow/reference_data/<name>.json``, with their
source), and writes one Markdown file: the run and its window, then one table
per theme (the bed and the flow: the study's Tables I and II; sediment
transport; the hydrodynamic forces; entrainment), our number beside the
study's, and the figures linked. Lengths are given in sphere diameters D
(the study's in its roughness height k converted through its k/d and D/d).
A number of ours that the run does not give reads ``n/a`` with the reason
stats.json records (``why``); a key ``entrain stats`` did not compute at all
reads ``not computed``.

``stats.json`` is read through ``workflow.run_layout.read_stats`` (a regular
JSON object, bounded, of the layout ``entrain stats`` writes) and must be of
the run's scene; ``report.md`` is written atomically (a temporary file, then
a rename), so a FIFO or a link left at its name is replaced, never written
through.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from workflow.reference_data import load_study
from workflow.run_layout import read_stats
from workflow.safe_read import UnreadableFile, shown

if TYPE_CHECKING:
    from workflow.run_record import RunRecord

__all__ = ["REPORT", "render_report", "write_report"]

REPORT = "report.md"

_ABSENT = object()


def _lookup(body: dict, path: str) -> object:
    """The value at dotted ``path``; None inside a null section (``bed``: null), _ABSENT if never computed."""
    node: object = body
    for part in path.split("."):
        if node is None:
            return None
        if not isinstance(node, dict) or part not in node:
            return _ABSENT
        node = node[part]
    return node


def _format(value: object, digits: int = 4) -> str:
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


class _Ours:
    """Our numbers from stats.json's body, with ``n/a (why)`` or ``not computed``."""

    def __init__(self, body: dict) -> None:
        self.body = body
        self.why = body.get("why") or {}

    def __call__(self, path: str, scale: Callable[[float], float | None] | None = None) -> str:
        value = _lookup(self.body, path)
        if value is _ABSENT:
            return "not computed"
        if value is None:
            parts = path.split(".")
            reason = next((self.why[key] for key in (".".join(parts[:n]) for n in range(len(parts), 0, -1))
                           if self.why.get(key)), None)
            return f"n/a ({reason})" if reason else "n/a"
        if isinstance(value, (int, float)) and scale is not None:
            scaled = scale(float(value))
            return "n/a (no length scale)" if scaled is None else _format(scaled)
        return _format(value)


def _table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines + [""]


def render_report(body: dict, study: dict) -> str:
    """The Markdown text of the report of stats.json's ``body`` against ``study`` (module doc)."""
    ours = _Ours(body)
    scales = body.get("scales") or {}
    diameter, depth = scales.get("diameter"), scales.get("depth")

    def per_diameter(value: float) -> float | None:
        return value / diameter if diameter else None

    one, two = study["single_phase"], study["two_phase"]
    d_over_D = 1.0 / study["setup"]["sphere_diameter_over_d"]

    def in_diameters(table: dict, key: str) -> str:
        return _format(table[key] * table["roughness_height_over_d"] * d_over_D)

    bed_bulk = isinstance(_lookup(body, "bed.bulk_velocity_plus"), (int, float))
    window = body.get("window") or {}
    u_tau = body.get("u_tau") or {}
    lines = [
        f"# {body.get('run')}: against {study['title']}",
        "",
        f"Study: {study['citation']}, doi [{study['doi']}](https://doi.org/{study['doi']}); its numbers are "
        f"`workflow/reference_data/{study['name']}.json` (from {study['source']}).",
        "",
        f"Run: `{body.get('run')}`, scene `{body.get('scene')}`; window "
        f"{'phase ' + window['phase'] + ', ' if window.get('phase') else ''}"
        f"t = {_format(window.get('start_time'))} to {_format(window.get('end_time'))} s "
        f"({window.get('snapshots', 0)} fluid snapshots). u_tau = {ours('u_tau.used')} m/s "
        f"(from {u_tau.get('used_from') or 'none'}; the sources: wall shear {ours('u_tau.wall_shear')}, "
        f"total stress {ours('u_tau.total_stress')}, driving force {ours('u_tau.driving_force')}). "
        f"D = {ours('scales.diameter')} m, d = {ours('scales.depth')} m.",
        "",
        "## The bed and the flow (the study's Tables I and II)",
        "",
        "Lengths in sphere diameters D; velocities in u_tau. The study's single phase is a fixed bed "
        "(Table I, k = 0.3 d), its two phase the released spheres (Table II, k = 0.35 d).",
        "",
    ]
    rows = [
        ("y_b / D, effective bed", ours("bed.y_b", per_diameter), in_diameters(one, "y_b_over_k"),
         in_diameters(two, "y_b_over_k")),
        ("k_s / D, equivalent roughness", ours("bed.k_s", per_diameter), in_diameters(one, "k_s_over_k"),
         in_diameters(two, "k_s_over_k")),
        ("k_s+", ours("bed.k_s_plus"), _format(one["k_s_plus"]), _format(two["k_s_plus"])),
        ("h / D, flow depth above y_b", ours("bed.h", per_diameter), in_diameters(one, "h_over_k"),
         in_diameters(two, "h_over_k")),
        ("U_b / u_tau" + (" above y_b" if bed_bulk else ""),
         ours("bed.bulk_velocity_plus" if bed_bulk else "bulk_velocity_plus"), _format(one["bulk_velocity_plus"]),
         _format(two["bulk_velocity_plus"])),
        ("U_c / u_tau, surface", ours("surface_velocity_plus"), _format(one["surface_velocity_plus"]),
         _format(two["surface_velocity_plus"])),
        ("Re_h+ = h u_tau / nu", ours("bed.re_h_plus"), _format(one["re_h_plus"]), "-"),
        ("peak u_rms / u_tau", ours("peak_rms_streamwise_plus"), _format(one["peak_rms_streamwise_plus"]), "-"),
    ]
    lines += _table(("quantity", "this run", "study, single phase (I)", "study, two phase (II)"), rows)
    transport = study["transport"]
    lines += ["## Sediment transport", ""]
    lines += _table(("quantity", "this run", "study"), [
        ("q_s from the profile integral (ours m²/s; the study's as it reports it)", ours("q_s_profile"),
         _format(transport["q_s_profile"])),
        ("q_s from the particle sum (ours m²/s; the study's as it reports it)", ours("q_s"),
         _format(transport["q_s_particles"])),
        ("Phi = q_s / sqrt((s - 1) g D^3)", ours("phi"), _format(transport["phi"])),
    ])
    forces = study["forces"]
    band = forces["band_y_over_d"]
    lines += ["## Hydrodynamic forces (G: the submerged weight)", "",
              f"In the band {band[0]} < y/d < {band[1]}:", ""]
    lines += _table(("quantity", "this run", "study"), [
        ("mean lift F_L / G", ours("lift_band_mean"), _format(forces["band_mean_lift_over_g"])),
        ("standard deviation of F_L / G", ours("lift_band_std"), _format(forces["band_lift_std_over_g"])),
        ("P(F_L > G)", ours("lift_exceeds_weight_probability"),
         f"{_format(forces['lift_exceedance'])} (Wu & Chou's model: {_format(forces['lift_exceedance_wu_chou'])})"),
        ("peak of the mean drag F_D / G", ours("drag_mean_peak"),
         f"{_format(forces['mean_drag_over_g_peak'])} (at {forces['mean_drag_peak_at']})"),
    ])
    lines += ["## Entrainment", "",
              f"A sphere moves when its speed exceeds {study['entrainment']['moving_speed_over_u_tau']} u_tau "
              f"(the study's); the probe at {tuple(study['entrainment']['probe_offset_over_D'])} D from its centre.",
              ""]
    lines += _table(("quantity", "this run"), [
        ("spheres entrained at least once (entrainment_probability)", ours("entrainment_probability")),
        ("entrainment events", ours("entrainment_events")),
        ("events preceded by a sweep (Q4)", ours("fraction_preceded_by_sweep")),
        ("P(E \\| Q4) / P(E)", ours("sweep_correlation")),
    ])
    files = body.get("files") or {}
    figures = [(name, path) for name, path in files.items() if path and str(path).endswith(".png")]
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{name}]({Path(path).name})" for name, path in figures]
        lines.append("")
    return "\n".join(lines)


def write_report(run_dir: Path, reference: str, record: RunRecord | None = None) -> Path:
    """``RUN/stats/report.md`` from ``RUN/stats/stats.json`` against study ``reference``.

    ValueError (one line) for a study not shipped (``--reference``);
    FileNotFoundError when ``entrain stats`` has not been run; UnreadableFile
    (one line) for a stats.json that is not what ``entrain stats`` writes, or,
    given the run's ``record``, one of another scene than the run's.
    """
    study = load_study(reference)
    source = Path(run_dir) / "stats" / "stats.json"
    if not os.path.lexists(source):
        raise FileNotFoundError(f"RUN_DIR: got {str(run_dir)!r}, which has no stats/stats.json; accepted: a run "
                                f"`entrain stats RUN_DIR` has been run on")
    body = read_stats(source)
    if record is not None and body["scene"] != record.scene.name:
        raise UnreadableFile(f"stats.json: got {shown(source)}, the statistics of scene {body['scene']!r} while the "
                             f"run's scene.yaml is {record.scene.name!r}; accepted: the run's own (run `entrain stats "
                             f"RUN_DIR` again)")
    path = source.parent / REPORT
    temporary = source.parent / f".{REPORT}.tmp"
    temporary.unlink(missing_ok=True)
    temporary.write_text(render_report(body, study), encoding="utf-8")
    os.replace(temporary, path)
    return path
