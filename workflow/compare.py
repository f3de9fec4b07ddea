"""Several runs side by side against one reference: a table and a plot.

Each run directory is read through ``workflow.run_record.RunRecord``: it
must hold ``scene.yaml`` and ``summary.json``, and ``particles.h5`` for its
metrics (what ``entrain run`` writes), each judged and checked as the record
reads it (``RunRecord.open``, ``check_consistent``): a damaged or foreign
record is one line, exit 2, before the table. The reference is each run's
own scene reference unless ``reference`` names a built-in scene, whose
reference block is then used for every run; ``spheres`` (an id, ids, or all)
replaces the reference's ``spheres`` for every run, and the curve plotted is
the set's mean. The metrics are recomputed from
``particles.h5`` (workflow.metrics), so runs written before a metric changed
are judged alike.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import yaml

from .errors import SceneError
from .metrics import result_columns, results_for, sphere_columns
from .run_record import RunRecord
from .scene import Scene, builtin_scenes, load_scene
from .reference_data import load_curve

__all__ = ["ComparedRun", "load_runs", "parse_spheres", "table", "plot"]


class ComparedRun:
    """One run (a :class:`workflow.run_record.RunRecord`) judged: its metrics against the reference."""

    def __init__(
        self, run: RunRecord, reference_scene: Scene | None, spheres: int | list[int] | str | None = None,
    ) -> None:
        self.run = run
        scene = run.scene
        judged = scene if reference_scene is None else scene.model_copy(update={"reference": reference_scene.reference})
        if spheres is not None and judged.reference is not None:
            judged = judged.model_copy(update={"reference": judged.reference.model_copy(update={"spheres": spheres})})
        self.judged = judged
        self.results: dict = {}
        if judged.reference is not None and run.has_particles:
            try:
                self.results = results_for(judged, run)
            except SceneError:  # a record that cannot be read (particles.h5): the one-line refusal
                raise
            except (ValueError, KeyError, OSError) as error:
                self.results = {"error_text": str(error)}

    @property
    def run_dir(self) -> Path:
        return self.run.path

    @property
    def scene(self) -> Scene:
        return self.run.scene

    @property
    def summary(self) -> dict:
        return self.run.summary

    @property
    def name(self) -> str:
        return self.run.name


def _reference_scene(name: str | None) -> Scene | None:
    if name is None:
        return None
    scenes = builtin_scenes()
    with_reference = sorted(n for n, p in scenes.items() if load_scene(p).reference is not None)
    if name not in with_reference:
        raise SceneError(f"--reference: got {name!r}; accepted: one of {', '.join(with_reference)}")
    return load_scene(scenes[name])


def parse_spheres(text: str | None) -> int | list[int] | str | None:
    """``--spheres``: ``all``, an id (``3``) or ids (``0,4,7``); SceneError (one line) otherwise."""
    if text is None or text == "all":
        return text
    parts = text.split(",")
    if not all(p.strip().isdigit() for p in parts) or len(set(parts)) != len(parts):
        raise SceneError(f"--spheres: got {text!r}; accepted: all, a sphere id (3) or distinct ids (0,4,7)")
    ids = [int(p) for p in parts]
    return ids[0] if len(ids) == 1 else ids


def _check_spheres(run_dir: Path, scene: Scene, spheres: int | list[int] | str | None) -> None:
    if spheres is None or spheres == "all":
        return
    ids = scene.derived.particles.id
    missing = [i for i in ([spheres] if isinstance(spheres, int) else spheres) if i not in set(ids.tolist())]
    if missing:
        raise SceneError(
            f"--spheres: got id {missing[0]}; accepted: ids of the spheres of {str(run_dir)!r} "
            f"({int(ids.min())} to {int(ids.max())}) or all"
        )


def load_runs(
    run_dirs: Sequence[Path], reference: str | None = None, spheres: str | None = None,
) -> list[ComparedRun]:
    """Read every run directory; SceneError (one line) on a directory that is not a run,
    or ``spheres`` (``--spheres``) naming a sphere a run does not have."""
    reference_scene = _reference_scene(reference)
    chosen = parse_spheres(spheres)
    records = []
    for run_dir in map(Path, run_dirs):
        run = RunRecord.open(run_dir)
        run.check_consistent()
        _check_spheres(run_dir, run.scene, chosen)
        records.append(ComparedRun(run, reference_scene, chosen))
    if reference_scene is None and not any(r.judged.reference for r in records):
        raise SceneError("--reference: none given and no run's scene has one; accepted: a built-in scene "
                         "name with a reference (see `entrain scenes`)")
    return records


def _flatten(tree: object, prefix: str = "") -> dict[str, object]:
    if isinstance(tree, dict):
        flat: dict[str, object] = {}
        for key, value in tree.items():
            flat.update(_flatten(value, f"{prefix}{key}."))
        return flat
    return {prefix[:-1]: tree}


def differing_settings(records: Sequence[ComparedRun]) -> list[str]:
    """Scene keys (dotted) whose values differ between the runs, reference and text aside."""
    flats = [_flatten(yaml.safe_load(r.scene.to_yaml())) for r in records]
    keys = sorted(set().union(*flats))
    skip = ("reference.", "description", "name")
    return [
        k for k in keys
        if not k.startswith(skip) and len({json.dumps(f.get(k), sort_keys=True) for f in flats}) > 1
    ]


def table(records: Sequence[ComparedRun]) -> list[dict]:
    """One row per run: the differing settings, status, metric, error, cost."""
    settings = differing_settings(records)
    rows = []
    for r in records:
        flat = _flatten(yaml.safe_load(r.scene.to_yaml()))
        row = {"run": r.name, "scene": r.scene.name}
        row.update({k: flat.get(k) for k in settings})
        row.update(result_columns(r.summary, r.results))
        if any("spheres" in other.results for other in records):  # a set: how many, and their spread
            found = r.results.get("set") or {}
            row["spheres"] = found.get("count", 1 if r.results.get("value") is not None else None)
            row["min"], row["max"] = found.get("min"), found.get("max")
        rows.append(row)
    return rows


def format_table(rows: Sequence[dict]) -> str:
    """Plain aligned text of ``table`` rows."""
    if not rows:
        return ""
    columns = list(rows[0])

    def cell(value: object) -> str:
        if isinstance(value, float):
            return f"{value:.4g}"
        return "-" if value is None else str(value)

    cells = [[cell(r.get(c)) for c in columns] for r in rows]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(columns)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(columns, widths))]
    lines += ["  ".join(v.ljust(w) for v, w in zip(row, widths)) for row in cells]
    return "\n".join(lines)


def _series(record: ComparedRun) -> tuple[np.ndarray, np.ndarray, str]:
    """The run's time series of the reference quantity, the mean over its spheres: (t, y, y label)."""

    reference = record.judged.reference
    quantity = reference.quantity
    history = record.run.particles
    columns = sphere_columns(history, reference.spheres, quantity)
    t = history["time"]
    velocity = history["velocity"][:, columns]
    if quantity == "peak_settling_speed":
        return t, -velocity[:, :, 2].mean(axis=1), "settling speed -u_z, m/s"
    if quantity == "torque":
        omega = history["angular_velocity"][:, columns]
        axis = omega / np.maximum(np.linalg.norm(omega, axis=2, keepdims=True), 1e-300)
        torque = -np.einsum("tij,tij->ti", history["hydro_torque"][:, columns], axis)
        return t, torque.mean(axis=1), "resisting torque, N m"
    scene = record.scene
    radius = history["radius"][columns]
    relative = np.array([scene.flow.inflow_velocity or 0.0, 0, 0]) - velocity
    speed = np.maximum(np.linalg.norm(relative, axis=2), 1e-300)
    drag = np.einsum("tij,tij->ti", history["hydro_force"][:, columns], relative) / speed
    cd = drag / (0.5 * scene.fluid.density * speed**2 * np.pi * radius**2)
    return t, cd.mean(axis=1), "C_d"


def plot(records: Sequence[ComparedRun], path: Path) -> Path:
    """Every run's time series of the reference quantity beside the reference (value or curve)."""
    import matplotlib  # deferred: matplotlib (a third of a second), only where a figure is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred: matplotlib (a third of a second), only where a figure is drawn

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    drawn: set[str] = set()
    label = ""
    for r in records:
        reference = r.judged.reference
        if reference is None or not r.run.has_particles:
            continue
        t, y, label = _series(r)
        ax.plot(t, y, label=f"{r.name} ({r.summary.get('status')})")
        if reference.name in drawn:
            continue
        drawn.add(reference.name)
        if reference.curve:
            tr, ur = load_curve(reference.curve)
            ax.plot(tr, -ur, "ko", ms=3, label=reference.name)
        else:
            ax.axhline(reference.value, color="k", ls="--", lw=1, label=reference.name)
    ax.set_xlabel("t, s")
    ax.set_ylabel(label)
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
