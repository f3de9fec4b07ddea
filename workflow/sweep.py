"""Parameter sweeps: every combination of ``--param`` values, one run after another.

A sweep directory holds

    .entrain-sweep      the marker: entrain made this directory (workflow/rundir.py)
    sweep.json          the scene, the fixed ``--set`` overrides and the parameters
    runs/<label>/       one entrain run directory per combination (label: its values),
                        each with its .entrain-run marker
    sweep.csv           one row per combination (written after every run)
    error_vs_cost.png   the error metric of the scene's reference against CPU seconds

A combination whose run directory holds a final summary (``completed`` or
``unstable``) for the same overrides, and a case with the same mesh and
numerics as today's settings give (``case.stale_files``: blockMeshDict,
fvSchemes, fvSolution, fvOptions, so that a changed default or ``auto`` rule
is not mixed into the table), is not run again, so an interrupted sweep
resumes where it stopped; a ``failed`` or interrupted run is repeated.
A kept run's results are recomputed from its ``particles.h5`` with the
current metrics (workflow.metrics), so that every row is judged alike.
Every combination is validated before the first run is launched: its scene,
its run directory (path limits, Unix socket length, a directory to re-run
must carry its marker) and its cost (``workflow.prelaunch``). A run
directory is only ever emptied through ``workflow.rundir``, which removes
marked directories only.

A label is a safe file name, the same for the same values whatever else the
sweep holds: the values with every character outside ``A-Za-z0-9.+-``
replaced by ``-`` and joined by ``_``; a label that would be only dots
(``.``, ``..``), begin with ``.`` or ``-``, or exceed 64 bytes is replaced by
its first characters and 8 hex digits of a SHA-256 of the values, and so is a
label that another combination already took.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from . import prelaunch, processes, rundir
from .case import stale_files
from .scene.derived import derive
from .errors import ProgramFailed, SceneError
from .safe_read import read_json, shown
from .metrics import result_columns, results_for
from .run_record import RunRecord
from .timesplit import columns
from .scene import Scene, load_scene
from .coupler import run_scene

__all__ = ["Param", "Point", "Sweep", "parse_param", "plan", "FINAL_STATUSES", "COLUMNS", "MAX_POINTS"]

SWEEP_STAMP_BYTES = 1 << 20
"""sweep.json of at most 1 MiB (a sweep of a few hundred combinations takes a few kB)."""

MAX_POINTS = 1000
"""The most combinations one sweep runs: each is a whole coupled run (minutes to hours)."""

FINAL_STATUSES = ("completed", "unstable")
"""Statuses a resumed sweep keeps; any other run is repeated."""

COLUMNS = (*result_columns({}), "reason")
"""The columns of ``sweep.csv`` after ``run`` and the parameter columns."""


@dataclass(frozen=True)
class Param:
    """One ``--param KEY=V1,V2,...``: a scene key and the values it takes, as written."""

    key: str
    values: tuple[str, ...]


@dataclass(frozen=True)
class Point:
    """One combination: its label (the run directory's name) and its ``KEY=VALUE`` overrides."""

    label: str
    values: tuple[tuple[str, str], ...]

    @property
    def overrides(self) -> list[str]:
        return [f"{key}={value}" for key, value in self.values]


def _split_top_level(text: str) -> list[str]:
    """Split at commas outside brackets, so ``a=[0,0,1],[1,0,0]`` gives two vectors."""
    parts, depth, current = [], 0, []
    for char in text:
        if char in "[{(":
            depth += 1
        elif char in "]})":
            depth -= 1
        if char == "," and depth == 0:
            parts.append("".join(current))
            current = []
        else:
            current.append(char)
    parts.append("".join(current))
    return [p.strip() for p in parts]


def parse_param(text: str) -> Param:
    """``KEY=V1,V2,...`` -> Param; SceneError naming ``--param`` on anything else."""
    key, sep, rest = text.partition("=")
    key = key.strip()
    values = _split_top_level(rest) if sep else []
    if not sep or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(\.([A-Za-z_][A-Za-z0-9_-]*|[0-9]{1,9}))+", key) or not all(values):
        raise SceneError(
            f"--param: got {_shown(text)}; accepted: KEY=V1,V2,... with KEY a dotted scene key "
            f"(e.g. mesh.cells_per_diameter=6,8,12) and no empty value"
        )
    if len(set(values)) != len(values):
        raise SceneError(f"--param: got {_shown(text)}; accepted: distinct values (one appears twice)")
    return Param(key, tuple(values))


def _shown(text: str, limit: int = 100) -> str:
    """``text`` quoted for a one-line message, cut to ``limit`` characters."""
    shown = repr(text)
    return shown if len(shown) <= limit else shown[: limit - 3] + "..."


_LABEL_MAX = 64
"""Bytes of a label: far below NAME_MAX (255), and short because the run directory
holds a Unix socket whose path may not exceed 107 bytes."""


def _digest(values: Sequence[tuple[str, str]]) -> str:
    """8 hex digits that tell the combination apart, from its exact keys and values."""
    text = "\0".join(f"{key}={value}" for key, value in values)
    return hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:8]


def _label(values: Sequence[tuple[str, str]]) -> str:
    """``mesh.cells_per_diameter=8, ibm.kernel=roma3`` -> ``8_roma3``: the values only, so
    that the run directory (and the Unix socket in it, at most 107 bytes) stays short;
    a safe file name always (module doc)."""
    pieces = [re.sub(r"[^A-Za-z0-9.+-]+", "-", value).strip("-") or "-" for _, value in values]
    label = "_".join(pieces) or "base"
    if label.startswith((".", "-")) or len(label) > _LABEL_MAX:  # ".", "..", hidden, an option
        stem = label.lstrip(".-")[: _LABEL_MAX - 9] or "v"
        label = f"{stem}_{_digest(values)}"
    return label


def plan(params: Sequence[Param]) -> list[Point]:
    """Every combination of the parameters' values, the first parameter varying slowest."""
    keys = [p.key for p in params]
    if len(set(keys)) != len(keys):
        raise SceneError(f"--param: got the key {next(k for k in keys if keys.count(k) > 1)!r} twice; "
                         f"accepted: each key once (list all its values in one --param)")
    count = math.prod(len(p.values) for p in params)
    if count > MAX_POINTS:  # judged before a single combination is built
        raise SceneError(
            f"--param: got {' x '.join(str(len(p.values)) for p in params)} = {count} combinations; "
            f"accepted: at most {MAX_POINTS} (split the sweep into several)"
        )
    points, labels = [], set()
    for combo in itertools.product(*(p.values for p in params)):
        values = tuple(zip(keys, combo))
        label = _label(values)
        if label in labels:  # values differing only in characters a directory name drops
            label = f"{label[: _LABEL_MAX - 9]}_{_digest(values)}"
        if label in labels:  # a value spelling another's digest: refuse rather than share
            raise SceneError(
                f"--param: got values that name the run directory {label!r} twice; accepted: "
                f"values that differ in letters, digits or '.+-'"
            )
        labels.add(label)
        points.append(Point(label, values))
    return points


class Sweep:
    """A sweep of ``scene`` (built-in name or YAML path) in ``out``; see the module doc."""

    def __init__(self, scene: str, params: Sequence[Param], fixed: Sequence[str], out: Path) -> None:
        self.scene_source = scene
        self.params = list(params)
        self.fixed = list(fixed)
        self.out = Path(out)
        self.points = plan(self.params)
        self.scenes: dict[str, Scene] = {}
        self.estimates: dict[str, prelaunch.Estimate] = {}
        self.stale: dict[str, list[str]] = {}  # label: the case files of an earlier run today's settings change

    # ---- before anything runs ---------------------------------------------------
    def validate(self, max_cpu_hours: float = prelaunch.DEFAULT_MAX_CPU_HOURS) -> None:
        """Load every combination's scene, judge its run directory and its cost
        (``workflow.prelaunch``); SceneError naming the combination if one is refused."""
        prelaunch.check_max_cpu_hours(max_cpu_hours)
        self._check_out()
        memory = prelaunch.machine_memory_bytes()
        for point in self.points:
            where = ", ".join(point.overrides)
            try:
                scene = load_scene(self.scene_source, [*self.fixed, *point.overrides])
                found = prelaunch.estimate(derive(scene))
                run_dir = self.run_dir(point)
                prelaunch.check_sockets("--out", scene, run_dir)
                prelaunch.check_cost(found, max_cpu_hours, memory)
                if not self._kept(run_dir, point, scene):
                    rundir.check(run_dir, "run", overwrite=True)  # to be re-run: ours to empty?
            except SceneError as error:
                raise SceneError(f"{error} (in the combination {where})") from None
            self.scenes[point.label] = scene
            self.estimates[point.label] = found

    def run_dir(self, point: Point) -> Path:
        """Where the combination ``point`` runs: ``out/runs/<label>``."""
        return self.out / "runs" / point.label

    def _identity(self) -> dict:
        return {
            "scene": self.scene_source,
            "set": self.fixed,
            "params": {p.key: list(p.values) for p in self.params},
        }

    def _check_out(self) -> None:
        out = self.out
        names = rundir.entries(out)  # refuses a link, a file, a path the system cannot hold
        if not names:
            return
        stamp = out / "sweep.json"
        if "sweep.json" not in names or not stamp.is_file() or stamp.is_symlink():
            raise SceneError(
                f"--out: got {shown(out)}, which is not empty and holds no sweep.json; "
                f"accepted: a new or empty directory, or an entrain sweep directory to resume"
            )
        previous = read_json(stamp, "--out", SWEEP_STAMP_BYTES, "an entrain sweep directory's sweep.json")
        if not isinstance(previous, dict) or previous.get("scene") != self.scene_source \
                or previous.get("set") != self.fixed:
            scene, fixed = (previous.get("scene"), previous.get("set")) if isinstance(previous, dict) else (None, None)
            raise SceneError(
                f"--out: got {shown(out)}, a sweep of {scene!r} with --set "
                f"{fixed}; accepted: the same scene and --set to resume it, or a new directory"
            )

    # ---- running ----------------------------------------------------------------
    def run(
        self,
        run_one: Callable[[Scene, Path], dict] | None = None,
        say: Callable[[str], None] = print,
    ) -> list[dict]:
        """Run (or resume) every combination; rows of ``sweep.csv``.

        ``run_one(scene, run_dir)`` returns a run's summary; it defaults to the
        coupler's ``run_scene``. Ctrl-C stops after the current run's clean-up;
        the rows so far are in ``sweep.csv``.
        """
        if not self.scenes:
            self.validate()
        if run_one is None:
            def run_one(scene: Scene, run_dir: Path) -> dict:
                return run_scene(scene, run_dir, progress=False)

        if not rundir.entries(self.out):  # new or empty: ours from now on, marked
            rundir.create(self.out, "sweep")
        identity = self._identity()
        stamp = self.out / "sweep.json"
        if stamp.is_file():  # resuming: the union of the parameters seen so far
            known = read_json(stamp, "--out", SWEEP_STAMP_BYTES, "an entrain sweep directory's sweep.json").get(
                "params", {})
            if not isinstance(known, dict) or not all(isinstance(v, list) for v in known.values()):
                raise SceneError(f"--out: got {shown(self.out)}, whose sweep.json has params "
                                 f"{type(known).__name__}; accepted: an entrain sweep directory to resume")
            for key, values in identity["params"].items():
                known[key] = list(dict.fromkeys([*known.get(key, []), *values]))
            identity["params"] = known
        stamp.write_text(json.dumps(identity, indent=1))

        rows: list[dict] = []
        # Supervised as a whole too: a SIGTERM between two runs (or while sweep.csv
        # is written) unwinds like Ctrl-C, with the rows so far written.
        with processes.supervised():
            try:
                self._run_points(run_one, say, rows)
            except KeyboardInterrupt:
                self._write(rows)
                raise
        self._write(rows)
        return rows

    def _run_points(self, run_one: Callable[[Scene, Path], dict], say: Callable[[str], None],
                    rows: list[dict]) -> None:
        for index, point in enumerate(self.points, 1):
            run_dir = self.run_dir(point)
            summary = self._finished(run_dir, point)
            if summary is None:
                stale = self.stale.pop(point.label, None)
                say(f"[{index}/{len(self.points)}] {point.label}: running"
                    + (f" again (its earlier run's {', '.join(stale)} differ from today's settings)" if stale else ""))
                rundir.create(run_dir, "run", overwrite=True)  # empties only a marked run directory
                scene = self.scenes[point.label]
                (run_dir / "scene.yaml").write_text(scene.to_yaml(), encoding="utf-8")
                (run_dir / "sweep-point.json").write_text(json.dumps(self._overrides(point)))
                summary = run_one(scene, run_dir)
            else:
                say(f"[{index}/{len(self.points)}] {point.label}: kept ({summary.get('status')})")
            rows.append(self._row(point, summary))
            say(f"    {_describe(rows[-1])}")
            self._write(rows)

    def _overrides(self, point: Point) -> list[str]:
        return [*self.fixed, *point.overrides]

    def _kept_summary(self, run_dir: Path, point: Point, scene: Scene) -> dict | None:
        """The final summary of ``point``'s earlier run, if it is to be kept: the same
        overrides, a final status, and the same mesh and numerics as ``scene`` gives today
        (``case.stale_files``; a changed default or ``auto`` rule re-runs it)."""
        run = RunRecord(run_dir)
        summary = run.summary
        if not summary or run.sweep_point() != self._overrides(point) or run.status not in FINAL_STATUSES:
            return None
        stale = stale_files(run.case_dir, scene, derive(scene))
        if stale:
            self.stale[point.label] = stale
            return None
        return summary

    def _kept(self, run_dir: Path, point: Point, scene: Scene) -> bool:
        return self._kept_summary(run_dir, point, scene) is not None

    def _finished(self, run_dir: Path, point: Point) -> dict | None:
        scene = self.scenes[point.label]
        summary = self._kept_summary(run_dir, point, scene)
        if summary is None:
            return None
        if summary.get("status") == "completed" and scene.reference is not None:
            summary = self._judged(scene, run_dir, summary)  # a kept run: today's metrics, like a new one
        return summary

    @staticmethod
    def _judged(scene: Scene, run_dir: Path, summary: dict) -> dict:
        """``summary`` with its results recomputed from the run directory as it now is (a scalar of
        ``entrain stats`` reads the final summary.json: the drive, the phases)."""
        try:
            return {**summary, "results": results_for(scene, RunRecord(run_dir, scene))}
        except (ValueError, KeyError, OSError, ProgramFailed):
            return summary

    def _row(self, point: Point, summary: dict) -> dict:
        row: dict = {"run": point.label, **dict(point.values), **result_columns(summary)}
        row.update(wall_s=_round(row["wall_s"]), cpu_s=_round(row["cpu_s"]))
        row.update({key: _round(row[key], 4) for key in columns({})})  # the IBM's are ms
        row.update(reason=summary.get("reason"))
        return row

    def _write(self, rows: list[dict]) -> None:
        columns = ["run", *(p.key for p in self.params), *COLUMNS]
        tmp = self.out / "sweep.csv.tmp"
        with tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(rows)
        tmp.replace(self.out / "sweep.csv")

    # ---- the chart ----------------------------------------------------------------
    def plot(self, rows: list[dict]) -> Path | None:
        """``error_vs_cost.png``: error against CPU s, log-log, each point labelled."""
        return plot_error_vs_cost(rows, self.out / "error_vs_cost.png", title=self.scene_source,
                                  keys=[p.key for p in self.params])


def _round(value: object, digits: int = 2) -> float | None:
    return round(float(value), digits) if isinstance(value, (int, float)) else None


def _describe(row: dict) -> str:
    error = row.get("error")
    text = f"{row['status']}"
    if error is not None:
        text += f", {row['metric']} {error:.4g}"
    if row.get("cpu_s") is not None:
        text += f", {row['cpu_s']:.0f} CPU s"
    if row["status"] != "completed" and row.get("reason"):
        text += f": {row['reason']}"
    return text


def _point_label(row: dict, keys: Sequence[str]) -> str:
    if not keys:
        return str(row["run"])
    return ", ".join(f"{key.rsplit('.', 1)[-1]}={row.get(key)}" for key in keys)


def plot_error_vs_cost(rows: Sequence[dict], path: Path, title: str = "", keys: Sequence[str] = ()) -> Path | None:
    """Log-log error (the scene's metric) against CPU seconds, each point named by its
    parameter values (``keys``); runs without an error are listed below the chart."""
    import matplotlib  # deferred: matplotlib (a third of a second), only where a figure is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred: matplotlib (a third of a second), only where a figure is drawn

    plotted = [r for r in rows if _positive(r.get("error")) and _positive(r.get("cpu_s"))]
    others = [r for r in rows if r not in plotted]
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    if plotted:
        ax.loglog([r["cpu_s"] for r in plotted], [r["error"] for r in plotted], "o")
        for r in plotted:
            ax.annotate(_point_label(r, keys), (r["cpu_s"], r["error"]), textcoords="offset points",
                        xytext=(4, 4), fontsize=7)
    metric = next((r.get("metric") for r in plotted if r.get("metric")), "error")
    ax.set_xlabel("CPU time, s")
    ax.set_ylabel(f"{metric} (absolute)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    if others:
        lines = [f"{_point_label(r, keys)}: {r['status']}" for r in others]
        fig.text(0.01, 0.01, "not plotted: " + "; ".join(lines), fontsize=6, wrap=True)
        fig.subplots_adjust(bottom=0.2)
    fig.tight_layout(rect=(0, 0.06 if others else 0, 1, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _positive(value: object) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0
