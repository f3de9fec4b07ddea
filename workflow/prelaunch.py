"""Limits of the machine a run needs, checked before anything is written or launched.

    check_path_limits(key, path)       no component beyond NAME_MAX, the path within PATH_MAX
    check_creatable(key, path)         the nearest existing ancestor is a writable directory
    check_sockets(key, scene, run_dir) the run's Unix sockets fit in sun_path (107 bytes)
    machine_memory_bytes()             MemTotal, or the cgroup (v2 or v1) limit if smaller
    estimate(derived) / check_cost()   the cost guard: estimated memory and CPU time

Each check raises :class:`~workflow.errors.SceneError` with one line,
``KEY: got VALUE; accepted: WHAT`` and how to go ahead; the CLI turns it
into exit status 2. Nothing here writes a file or starts a process.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .scene.backends import BACKENDS
from .scene.derived import Derived, MEMORY_OVERHEAD_BYTES
from .errors import SceneError
from .safe_read import shown
from .transport import SOCKET_NAME as FLUID_SOCKET_NAME
from .transport import _UNIX_PATH_MAX as UNIX_PATH_MAX  # the transport's own limit: one number

if TYPE_CHECKING:
    from .scene import Scene

__all__ = [
    "check_path_limits",
    "check_creatable",
    "check_sockets",
    "socket_paths",
    "machine_memory_bytes",
    "Estimate",
    "estimate",
    "check_cost",
    "check_max_cpu_hours",
    "format_bytes",
    "DEFAULT_MAX_CPU_HOURS",
    "ROOM_INSIDE_RUN_DIR",
    "UNIX_PATH_MAX",
]

DEFAULT_MAX_CPU_HOURS = 24.0
"""The default ``--max-cpu-hours``: one day of one core. The longest validation
run (ten Cate E1 at 16 cells per diameter) took 1.6 CPU h (estimated 1.1 h;
benchmarks/results/tencate_settling.csv), so 24 h leaves a factor 15 for real
work, while a slip such as ``mesh.cells_per_diameter=100`` (estimated weeks)
is stopped before it starts."""

ROOM_INSIDE_RUN_DIR = 128
"""Bytes a run directory's path leaves for the files the run writes inside it
(``case/processor15/0.0123456789/uniform/time`` is about 45 bytes)."""

_NAME_MAX, _PATH_MAX = 255, 4096  # Linux's, when pathconf cannot tell
def _nearest_existing(path: Path) -> Path:
    """The deepest ancestor of ``path`` (or itself) that exists; ``/`` at worst."""
    for candidate in (path, *path.parents):
        try:
            os.lstat(candidate)
            return candidate
        except OSError:
            continue
    return Path("/")


def _limit(path: Path, name: str, fallback: int) -> int:
    try:
        return int(os.pathconf(_nearest_existing(path), name))
    except (OSError, ValueError):
        return fallback


def check_path_limits(key: str, path: str | os.PathLike[str], room: int = 0) -> None:
    """Refuse a path the system cannot hold: a component longer than NAME_MAX
    (255 bytes on Linux) or, with ``room`` bytes to spare inside it, a path
    longer than PATH_MAX (4096 bytes including the NUL)."""
    try:
        absolute = Path(os.path.abspath(os.fspath(path)))
    except (ValueError, OSError) as error:  # a NUL byte, or the cwd is gone
        raise SceneError(f"{key}: got {shown(os.fspath(path))}; accepted: a path ({error})") from None
    name_max = _limit(absolute, "PC_NAME_MAX", _NAME_MAX)
    for part in absolute.parts:
        size = len(os.fsencode(part))
        if size > name_max:
            raise SceneError(
                f"{key}: got {shown(path)}; accepted: path components of at most {name_max} "
                f"bytes (NAME_MAX; one is {size}): use a shorter name"
            )
    path_max = _limit(absolute, "PC_PATH_MAX", _PATH_MAX) - 1  # the NUL
    size = len(os.fsencode(absolute)) + room
    if size > path_max:
        room_text = f" plus {room} for the files inside it" if room else ""
        raise SceneError(
            f"{key}: got {shown(path)}; accepted: a path of at most {path_max} bytes (PATH_MAX; "
            f"this one is {len(os.fsencode(absolute))}{room_text}): use a shorter one"
        )


def check_creatable(key: str, path: str | os.PathLike[str]) -> None:
    """Refuse a directory that cannot be made: its nearest existing ancestor
    must be a directory this user may write into."""
    absolute = Path(os.path.abspath(os.fspath(path)))
    if os.path.lexists(absolute):
        return
    ancestor = _nearest_existing(absolute.parent)
    if not ancestor.is_dir():
        raise SceneError(
            f"{key}: got {shown(path)}; accepted: a directory that can be created "
            f"({shown(ancestor)} is not a directory): choose another {key}"
        )
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise SceneError(
            f"{key}: got {shown(path)}; accepted: a directory that can be created "
            f"({shown(ancestor)} is not writable): choose another {key}"
        )


def socket_paths(scene: Scene, run_dir: str | os.PathLike[str]) -> list[tuple[str, Path]]:
    """The Unix sockets a run of ``scene`` in ``run_dir`` binds, as the
    transport will name them (the run directory resolved)."""
    resolved = Path(run_dir).resolve()
    sockets = []
    coupling = scene.coupling
    if coupling.transport == "socket" and coupling.socket == "unix":
        sockets.append(("the fluid's", resolved / FLUID_SOCKET_NAME))
    backend = BACKENDS[scene.dem.backend]
    if backend.socket is not None:
        sockets.append((f"{backend.label}'s", resolved / backend.socket))
    return sockets


def check_sockets(key: str, scene: Scene, run_dir: str | os.PathLike[str]) -> None:
    """Refuse a run directory whose Unix socket paths exceed sun_path
    (107 bytes): today's failure would come after blockMesh and YADE start."""
    for whose, path in socket_paths(scene, run_dir):
        size = len(os.fsencode(path))
        if size <= UNIX_PATH_MAX:
            continue
        if whose != "the fluid's":  # a DEM client's socket
            how = f"a shorter directory ({whose} socket is always a Unix socket)"
        else:
            how = "a shorter directory, or --set coupling.socket=tcp"
        raise SceneError(
            f"{key}: got {shown(run_dir)}; accepted: a run directory whose Unix sockets fit in "
            f"{UNIX_PATH_MAX} bytes ({whose} {path.name} would be {size} bytes at {shown(path)}): "
            f"use {how}"
        )


# ---- the machine's memory --------------------------------------------------------

_MEMINFO = Path("/proc/meminfo")
_SELF_CGROUP = Path("/proc/self/cgroup")
_CGROUP_ROOT = Path("/sys/fs/cgroup")
_NO_LIMIT = 2**60  # cgroup v1 writes "no limit" as ~2^63 rounded to a page


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except (OSError, UnicodeDecodeError):
        return None
    if not text.isdigit():  # v2's "max": no limit
        return None
    value = int(text)
    return value if 0 < value < _NO_LIMIT else None


def _meminfo_total(meminfo: Path) -> int | None:
    try:
        lines = meminfo.read_text().splitlines()
    except (OSError, UnicodeDecodeError):
        return None
    for line in lines:
        name, _, rest = line.partition(":")
        fields = rest.split()
        if name == "MemTotal" and fields and fields[0].isdigit():
            return int(fields[0]) * (1024 if fields[1:2] == ["kB"] else 1)
    return None


def _cgroup_limits(self_cgroup: Path, root: Path) -> list[int]:
    """Memory limits of this process's cgroup and its ancestors (v2 ``memory.max``,
    v1 ``memory.limit_in_bytes``): the smallest of them binds."""
    try:
        lines = self_cgroup.read_text().splitlines()
    except (OSError, UnicodeDecodeError):
        return []
    limits = []
    for line in lines:
        _, controllers, where = (line.split(":", 2) + ["", ""])[:3]
        if controllers == "":  # v2: "0::/path"
            base, name = root, "memory.max"
        elif "memory" in controllers.split(","):  # v1: "4:memory:/path"
            base, name = root / "memory", "memory.limit_in_bytes"
        else:
            continue
        node = base / where.strip().lstrip("/")
        for directory in (node, *node.parents):
            limit = _read_int(directory / name)
            if limit is not None:
                limits.append(limit)
            if directory == base:
                break
    return limits


def machine_memory_bytes(
    meminfo: Path | None = None, self_cgroup: Path | None = None, cgroup_root: Path | None = None
) -> int | None:
    """The memory this process may use, bytes: the smaller of MemTotal in
    /proc/meminfo and the memory limit of its cgroup (v2 or v1, the smallest
    along the hierarchy); None when neither can be read. The files default to
    the module's ``_MEMINFO``, ``_SELF_CGROUP``, ``_CGROUP_ROOT`` (tests point them elsewhere)."""
    meminfo = _MEMINFO if meminfo is None else meminfo
    self_cgroup = _SELF_CGROUP if self_cgroup is None else self_cgroup
    cgroup_root = _CGROUP_ROOT if cgroup_root is None else cgroup_root
    found = [v for v in (_meminfo_total(meminfo), *_cgroup_limits(self_cgroup, cgroup_root)) if v]
    return min(found) if found else None


# ---- the cost guard -----------------------------------------------------------------


@dataclass(frozen=True)
class Estimate:
    """What a run is expected to take: cells, memory (bytes, all ranks), CPU s (all ranks)."""

    cells: int
    memory_bytes: float
    cpu_s: float

    def __str__(self) -> str:
        return f"{self.cells} cells, {format_bytes(self.memory_bytes)}, {self.cpu_s / 3600:.3g} CPU h"


def estimate(derived: Derived, n_procs: int = 1) -> Estimate:
    """The estimate in ``workflow.scene.derived.derive``'s numbers: ``estimated_memory_bytes``
    (pimpleFoam's peak resident memory, serial) plus the fixed part of it once more for
    every further MPI rank (each rank loads its own libraries and dictionaries), and
    ``estimated_total_cost_s`` (pimpleFoam's and the DEM's CPU)."""

    ranks = (max(1, int(n_procs)) - 1) * MEMORY_OVERHEAD_BYTES
    return Estimate(int(derived.cells), float(derived.estimated_memory_bytes) + ranks,
                    float(derived.estimated_total_cost_s))


def memory_per_rank(derived: Derived, n_procs: int) -> float:
    """pimpleFoam's estimated peak resident memory on each of ``n_procs`` ranks, bytes: the
    fixed part on every rank, the cells' and markers' part shared out (a rank holds the
    markers of its own spheres)."""

    ranks = max(1, int(n_procs))
    return MEMORY_OVERHEAD_BYTES + (float(derived.estimated_memory_bytes) - MEMORY_OVERHEAD_BYTES) / ranks


def format_bytes(value: float | None) -> str:
    """``1.5 GiB``, ``300 MiB``; ``unknown`` for None."""
    if value is None:
        return "unknown"
    if value >= 2**30:
        return f"{value / 2**30:.3g} GiB"
    return f"{value / 2**20:.3g} MiB"


def check_max_cpu_hours(hours: float) -> float:
    """``--max-cpu-hours``: a number > 0 (``inf``: no limit)."""
    if not (isinstance(hours, (int, float)) and hours > 0 and not math.isnan(hours)):
        raise SceneError(
            f"--max-cpu-hours: got {hours!r}; accepted: a number of hours > 0 (inf: no limit)"
        )
    return float(hours)


def _hours_up(hours: float) -> str:
    return str(math.ceil(hours)) if math.isfinite(hours) else "inf"


def check_cost(found: Estimate, max_cpu_hours: float, memory_limit: int | None) -> None:
    """Refuse a run whose estimated memory exceeds ``memory_limit`` (the whole
    run's, however many ranks share it) or whose estimated CPU time exceeds
    ``max_cpu_hours``."""
    if memory_limit is not None and found.memory_bytes > memory_limit:
        raise SceneError(
            f"estimated memory: got {format_bytes(found.memory_bytes)} for {found.cells} cells; "
            f"accepted: at most this machine's {format_bytes(memory_limit)} (MemTotal or its cgroup limit, "
            f"shared by all --np ranks): use fewer cells (a smaller mesh.cells_per_diameter, domain "
            f"or mesh.refined_box) or a bigger machine"
        )
    hours = found.cpu_s / 3600
    if hours > max_cpu_hours:
        raise SceneError(
            f"estimated CPU time: got {hours:.3g} h for {found.cells} cells; accepted: at most "
            f"--max-cpu-hours {max_cpu_hours:g}: pass --max-cpu-hours {_hours_up(hours)} to run it "
            f"anyway, or use a coarser mesh (a smaller mesh.cells_per_diameter) or a shorter run.end_time"
        )
