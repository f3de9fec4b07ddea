"""Where things are: the IBM library, and the environment OpenFOAM needs."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

__all__ = [
    "repo_root",
    "library_path",
    "require_library",
    "openfoam_env",
    "yade_client",
    "OPENFOAM_DIR",
    "YADE_PYTHON",
    "YADE_MODULE_DIR",
]

OPENFOAM_DIR = "/usr/share/openfoam"  # Debian's OpenFOAM v1912: etc/ lives here
MALLOC_TRIM_THRESHOLD = 1 << 40
"""Free memory glibc keeps before it trims the heap (1 TiB: in effect never, for OpenFOAM's tools)."""

# Debian's YADE 2023.02a, imported as a module from Debian's own Python: the
# `yade` launcher would open network servers (docs/TOOLCHAIN.md).
YADE_PYTHON = "/usr/bin/python3"
YADE_MODULE_DIR = "/usr/lib/x86_64-linux-gnu/yade-double/py"


def repo_root() -> Path:
    """The root of the entrain checkout (the directory holding ``workflow/``)."""
    return Path(__file__).resolve().parent.parent


def library_path() -> Path:
    """The IBM fv::option library: ``$ENTRAIN_LIBRARY``, else ``build/lib/libentrainIBM.so``.

    Always absolute; it may not exist (see :func:`require_library`).
    """
    configured = os.environ.get("ENTRAIN_LIBRARY")
    if configured:
        return Path(configured).expanduser().resolve()
    return repo_root() / "build" / "lib" / "libentrainIBM.so"


def require_library() -> Path:
    """:func:`library_path`, or ``FileNotFoundError`` saying how to build it."""
    path = library_path()
    if not path.is_file():
        if os.environ.get("ENTRAIN_LIBRARY"):
            how = "ENTRAIN_LIBRARY names no file: point it at a built libentrainIBM.so"
        elif (repo_root() / "Makefile").is_file():
            how = "run `make setup` in the checkout"
        else:  # an installed wheel: no build/ beside it
            how = ("an installed entrain has no build/: set ENTRAIN_LIBRARY to the libentrainIBM.so a checkout's "
                   "`make setup` built")
        raise FileNotFoundError(f"IBM library not found at {path}: {how}")
    return path


def openfoam_env(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment to run Debian's OpenFOAM tools in.

    ``base`` (default ``os.environ``) plus ``WM_PROJECT_DIR`` (unless already
    set), the two variables Open MPI needs to start as root, and glibc's
    malloc kept from handing large blocks to ``mmap`` (``MALLOC_MMAP_MAX_=0``)
    and from returning freed memory to the system (``MALLOC_TRIM_THRESHOLD_``;
    either kept when already set). OpenFOAM makes and frees temporary fields
    all through a time step; a field above glibc's largest mmap threshold
    (32 MiB: a vector field of 1.4 M cells) is otherwise mapped fresh and
    unmapped each time, and the kernel faults in and zeroes every page again:
    44 % of pimpleFoam's samples at 4.1 M cells (``perf record``, the 4096-
    sphere box of benchmarks/many_particles.py). Kept in the heap, the same run
    took 40.7 s of CPU instead of 65.9 s (1.6 times faster) at 1 % more peak
    memory (6.13 GB against 6.06); at 512 000 cells, below the threshold, the
    time was the same (6.85 s against 6.74) and the peak 8.6 % higher (docs/outputs.md).
    """
    env = dict(os.environ if base is None else base)
    if not env.get("WM_PROJECT_DIR"):
        env["WM_PROJECT_DIR"] = OPENFOAM_DIR
    env["OMPI_ALLOW_RUN_AS_ROOT"] = "1"
    env["OMPI_ALLOW_RUN_AS_ROOT_CONFIRM"] = "1"
    env.setdefault("MALLOC_MMAP_MAX_", "0")
    env.setdefault("MALLOC_TRIM_THRESHOLD_", str(MALLOC_TRIM_THRESHOLD))
    return env


def yade_client() -> Path:
    """The script that runs inside YADE's Python: ``yade_scripts/entrain_yade_client.py``."""
    return repo_root() / "yade_scripts" / "entrain_yade_client.py"
