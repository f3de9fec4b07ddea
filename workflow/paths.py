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
        raise FileNotFoundError(f"IBM library not found at {path}: run `make setup`")
    return path


def openfoam_env(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment to run Debian's OpenFOAM tools in.

    ``base`` (default ``os.environ``) plus ``WM_PROJECT_DIR`` (unless already
    set) and the two variables Open MPI needs to start as root.
    """
    env = dict(os.environ if base is None else base)
    if not env.get("WM_PROJECT_DIR"):
        env["WM_PROJECT_DIR"] = OPENFOAM_DIR
    env["OMPI_ALLOW_RUN_AS_ROOT"] = "1"
    env["OMPI_ALLOW_RUN_AS_ROOT_CONFIRM"] = "1"
    return env


def yade_client() -> Path:
    """The script that runs inside YADE's Python: ``yade_scripts/entrain_yade_client.py``."""
    return repo_root() / "yade_scripts" / "entrain_yade_client.py"
