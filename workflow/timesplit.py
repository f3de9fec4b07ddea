"""Where a run's wall time went: the coupler's phases and, inside the fluid, its parts.

The coupler times its own phases (``Clock``); after the run the fluid's
figures come from files pimpleFoam leaves in the case (``fluid_figures``):

- ``case/entrainIBM-times.json``: the IBM library's own wall seconds
  (markers, forcing, forces, exchange) and steps, written at the end of the
  step whose ``STATES`` carried ``FINAL`` (the max over MPI ranks);
- ``case/<time>/uniform/profiling`` (``case/processor0/...`` with MPI): ESI's
  profiling, switched on in ``system/controlDict``; the ``fvMatrix::solve.p``
  and ``fvMatrix::solve.U`` triggers are the pressure and velocity solves;
- ``logs/pimpleFoam.log``: pimpleFoam's last ``ClockTime`` (whole seconds).

``split`` joins both into ``summary.json``'s ``time_split``; ``describe``
is the line ``entrain run`` prints, ``columns`` the columns of
``entrain compare`` and ``sweep.csv``. ``docs/outputs.md`` says what each
figure covers and why the parts add up.
"""

from __future__ import annotations

import logging
import math
import os
import re
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from .safe_read import UnreadableFile, open_regular, read_json

__all__ = [
    "PHASES", "LIBRARY_TIMES", "Clock", "library_times", "profiling_file", "solve_times",
    "solver_clock_s", "fluid_figures", "figures_of", "split", "describe", "columns",
]

log = logging.getLogger(__name__)

PHASES = ("startup", "fluid", "exchange", "dem", "output", "coupler", "finish")
"""The coupler's phases, in the order of a run (``docs/outputs.md``)."""

LIBRARY_TIMES = "entrainIBM-times.json"
"""The IBM library's figures, in the case directory."""

_IBM_PARTS = ("markers", "forcing", "forces")
_PRESSURE, _VELOCITY = "fvMatrix::solve.p", "fvMatrix::solve.U"
_TIME_LOOP = "time.run()"  # ESI's trigger around pimpleFoam's time loop ("time.run() <case>")
_CLOCK_TIME = re.compile(rb"ClockTime = (\d+(?:\.\d*)?) s")
_LOG_TAIL_BYTES = 1 << 16  # a solver step logs a few hundred bytes: its last ClockTime is in the last 64 kB


class Clock:
    """Wall seconds of the coupler's phases (``PHASES``), from ``started`` (a ``perf_counter``).

    ``span(name)`` closes the open span and opens ``name`` (startup, finish:
    long stretches of code); ``phase(name)`` times a block (the loop's
    parts); ``exchange(transport)`` times one exchange, the transport's wait
    for the fluid as ``fluid``, the rest as ``exchange``. ``close()`` ends the
    open span and returns the seconds with ``total``.
    """

    def __init__(self, started: float | None = None) -> None:
        self.started = time.perf_counter() if started is None else started
        self.seconds = dict.fromkeys(PHASES, 0.0)
        self._open: tuple[str, float] | None = None

    def span(self, name: str | None) -> None:
        now = time.perf_counter()
        if self._open is not None:
            if self._open[0] == name:
                return
            self.seconds[self._open[0]] += now - self._open[1]
        self._open = None if name is None else (name, now)

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        started = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] += time.perf_counter() - started

    @contextmanager
    def exchange(self, transport: object) -> Iterator[None]:
        started, waited = time.perf_counter(), transport.waiting_s
        try:
            yield
        finally:
            waiting = transport.waiting_s - waited
            self.seconds["fluid"] += waiting
            self.seconds["exchange"] += time.perf_counter() - started - waiting

    def close(self) -> dict[str, float]:
        self.span(None)
        return {"total": time.perf_counter() - self.started, **self.seconds}


def _seconds(value: object) -> float | None:
    number = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan
    return number if math.isfinite(number) and number >= 0 else None


def library_times(case_dir: Path) -> dict | None:
    """The library's ``{steps, ranks, markers_s, forcing_s, forces_s, exchange_s, reduce_s}``, or None.

    None when the file is missing (a stand-in fluid; a run that ended before
    its final step) or not the library's (a figure missing or not a number ≥ 0).
    """
    try:
        raw = read_json(Path(case_dir) / LIBRARY_TIMES, LIBRARY_TIMES, 1 << 20, "the library's time figures")
    except UnreadableFile:
        return None
    if not isinstance(raw, dict):
        return None
    figures = {f"{name}_s": _seconds(raw.get(f"{name}_s")) for name in (*_IBM_PARTS, "exchange")}
    steps, ranks = raw.get("steps"), raw.get("ranks")
    if None in figures.values() or not all(isinstance(n, int) and n >= 0 for n in (steps, ranks)):
        return None
    # The part of the three spent in sums with the other ranks (their wait included);
    # absent from files of libraries before it was timed
    figures["reduce_s"] = _seconds(raw.get("reduce_s"))
    return {"steps": steps, "ranks": ranks, **figures}


def _time_name(path: Path) -> float | None:
    try:
        value = float(path.name)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def profiling_file(case_dir: Path) -> tuple[float, Path] | None:
    """(time, path) of the latest ``<time>/uniform/profiling`` (serial, or processor0's), or None."""
    found = []
    for root in (Path(case_dir), Path(case_dir) / "processor0"):
        if not root.is_dir():
            continue
        for directory in root.iterdir():
            value = _time_name(directory)
            if value is not None and (directory / "uniform" / "profiling").is_file():
                found.append((value, directory / "uniform" / "profiling"))
    return max(found) if found else None


def solve_times(path: Path) -> dict | None:
    """``{pressure_solve_s, velocity_solve_s, assembly_s}`` from one profiling file, or None if unreadable.

    The solves are the summed ``totalTime`` of their ``fvMatrix::solve``
    triggers (the linear solver and what fvMatrix does around it: boundary
    coefficients, residuals); a solve that never ran is 0. ``assembly_s`` is
    the time loop's own time, ``time.run()``'s ``totalTime`` less its
    ``childTime`` (every trigger inside it: the solves, the fvOptions, the
    function objects): what pimpleFoam does in its PIMPLE loop outside them,
    assembling the equations (fvm::div, laplacian, ddt), interpolating,
    gradients, fluxes, the Courant number, the temporaries' allocation;
    None in a file without the trigger. A sampling profile of a 512-sphere box
    puts 44 % of pimpleFoam's samples there, 46 % in the linear solvers
    (docs/outputs.md).
    """
    from foamlib import FoamFile  # deferred: foamlib imports asyncio and rich

    try:
        triggers = FoamFile(path)["profiling"]
        totals = {_PRESSURE: 0.0, _VELOCITY: 0.0}
        assembly = None
        for key in triggers:
            trigger = triggers[key]
            description = str(trigger["description"]).strip('"')
            if description in totals:
                totals[description] += float(trigger["totalTime"])
            elif description.startswith(_TIME_LOOP):
                own = float(trigger["totalTime"]) - float(trigger["childTime"])
                assembly = (assembly or 0.0) + max(own, 0.0)
    except Exception as error:  # noqa: BLE001 - foamlib's parse errors have no common base
        log.warning("cannot read %s: %s", path, error)
        return None
    return {"pressure_solve_s": totals[_PRESSURE], "velocity_solve_s": totals[_VELOCITY], "assembly_s": assembly}


def solver_clock_s(log_path: Path) -> float | None:
    """The last ``ClockTime = N s`` in the solver's log (OpenFOAM prints whole seconds), or None."""
    try:  # the last line that says it is near the end: read the log's last 64 kB only, whatever its size
        with open_regular(log_path, "log", 1 << 50, "a solver log") as log_file:
            size = os.fstat(log_file.fileno()).st_size
            log_file.seek(max(0, size - _LOG_TAIL_BYTES))
            text = log_file.read(_LOG_TAIL_BYTES)
    except UnreadableFile:
        return None
    found = _CLOCK_TIME.findall(text)
    return float(found[-1]) if found else None


def fluid_figures(case_dir: Path, log_path: Path, sim_time: float) -> dict:
    """What pimpleFoam left about its time; None for each figure it did not leave.

    The profiling counts only if its time directory is ``sim_time``, the
    simulated time the run reached: an earlier one would cover fewer steps
    than the coupler's wait for the fluid (``run.write_interval`` not
    dividing the run, a failed run).
    """
    figures: dict = {"pressure_solve_s": None, "velocity_solve_s": None, "assembly_s": None,
                     "library": library_times(case_dir),
                     "solver_wall_s": solver_clock_s(log_path)}
    latest = profiling_file(case_dir)
    if latest is not None:
        at, path = latest
        if sim_time > 0 and math.isclose(at, sim_time, rel_tol=1e-9):
            figures.update(solve_times(path) or {})
        else:
            log.info("profiling at t = %g s, not the run's %g s: no solve times", at, sim_time)
    return figures


def figures_of(fluid: object, sim_time: float) -> dict:
    """``fluid.time_figures(sim_time)`` if the fluid offers it; nothing known otherwise or on error."""
    method = getattr(fluid, "time_figures", None)
    if method is not None:
        try:
            figures = method(sim_time)
            if isinstance(figures, dict):
                return figures
            log.warning("the fluid's time figures are not a dict: %r", figures)
        except Exception:  # noqa: BLE001 - a missing report must not fail the run
            log.exception("while reading the fluid's time figures")
    return {}


def _rounded(value: float | None) -> float | None:
    return None if value is None else round(value, 6)


def split(seconds: Mapping[str, float], figures: Mapping) -> dict:
    """``summary.json``'s ``time_split`` from the coupler's ``Clock.close()`` and ``fluid_figures``.

    ``fluid.other_s`` is the coupler's wait for the fluid less the solves, the
    assembly and the IBM work (at least 0; ``overlap_s`` what they exceed it
    by: the first step's assembly done during the coupler's startup), null
    unless all four are known; ``unaccounted_s`` is the
    total less every phase.
    """
    library = figures.get("library")
    ibm = {f"{part}_s": library[f"{part}_s"] for part in _IBM_PARTS} if library else None
    ibm_s = sum(ibm.values()) if ibm else None

    pressure, velocity = figures.get("pressure_solve_s"), figures.get("velocity_solve_s")
    assembly = figures.get("assembly_s")
    parts = (pressure, velocity, ibm_s, assembly)
    remainder = None if None in parts else seconds["fluid"] - sum(parts)
    # The first step's assembly begins before the library asks for STATES(1) (fvm::ddt and fvm::div
    # come before fvOptions(U) in UEqn), while the coupler is still starting: that part lies in the
    # coupler's startup, not in its wait for the fluid, and the parts may exceed fluid_s by it.
    other = None if remainder is None else max(remainder, 0.0)
    overlap = None if remainder is None else max(-remainder, 0.0)
    fluid = {
        "pressure_solve_s": _rounded(pressure),
        "velocity_solve_s": _rounded(velocity),
        "assembly_s": _rounded(assembly),
        "ibm_s": _rounded(ibm_s),
        "ibm": None if ibm is None else {k: _rounded(v) for k, v in ibm.items()},
        # inside the three parts of ibm (not added to ibm_s): the sums with the sharing ranks
        "ibm_reduce_s": _rounded(library.get("reduce_s")) if library else None,
        "other_s": _rounded(other),
        "overlap_s": _rounded(overlap),
        "library_exchange_s": _rounded(library["exchange_s"]) if library else None,
        "solver_wall_s": figures.get("solver_wall_s"),
    }
    result: dict = {"total_s": _rounded(seconds["total"])}
    for name in PHASES:
        result[f"{name}_s"] = _rounded(seconds[name])
        if name == "fluid":
            result["fluid"] = fluid
    result["unaccounted_s"] = _rounded(seconds["total"] - sum(seconds[name] for name in PHASES))
    return result


def _percent(part: float | None, total: float) -> str:
    if part is None:
        return "n/a"
    share = 100 * part / total
    return f"{share:.2g} %" if share < 10 else f"{share:.0f} %"


def describe(time_split: Mapping | None) -> str:
    """``time: 87 s wall: startup 2 %, fluid 90 % (pressure 21 %, velocity 22 %, assembly 26 %, IBM 0.2 %,
    other 1 %), ...``"""
    if not time_split or not time_split.get("total_s"):
        return "time: not measured"
    total = time_split["total_s"]
    fluid = time_split.get("fluid") or {}
    inside = ", ".join(
        f"{label} {_percent(fluid.get(key), total)}"
        for label, key in (("pressure", "pressure_solve_s"), ("velocity", "velocity_solve_s"),
                           ("assembly", "assembly_s"), ("IBM", "ibm_s"), ("other", "other_s"))
    )
    phases = [f"{name} {_percent(time_split.get(f'{name}_s'), total)}" for name in PHASES]
    phases[1] += f" ({inside})"
    return f"time: {total:.3g} s wall: " + ", ".join(phases) + \
        f"; unaccounted {_percent(time_split.get('unaccounted_s'), total)}"


def columns(summary: Mapping) -> dict:
    """The split's main figures (s) for a table of runs; None where not measured."""
    time_split = summary.get("time_split") or {}
    fluid = time_split.get("fluid") or {}
    return {
        "pressure_s": fluid.get("pressure_solve_s"),
        "velocity_s": fluid.get("velocity_solve_s"),
        "assembly_s": fluid.get("assembly_s"),
        "ibm_s": fluid.get("ibm_s"),
        "dem_s": time_split.get("dem_s"),
    }
