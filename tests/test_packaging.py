"""The wheel built from the repository runs without the checkout (pyproject.toml's packages.find).

Built offline from a copy of the tracked files (``pip wheel --no-build-isolation --no-index``,
the venv's setuptools), installed without dependencies into a directory of its own, and run
from outside the repository by the venv's interpreter under ``-S``: the site module, and
with it the editable install's ``.pth`` finder, is never loaded, so every import resolves
to the installed copy first and to the venv's site-packages (the dependencies) after it.
"""

from __future__ import annotations

import configparser
import fnmatch
import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from workflow.paths import YADE_PYTHON, repo_root

pytestmark = pytest.mark.system  # a wheel built and installed, three interpreters started: ~15 s

PACKAGES = ("workflow", "adapters")
"""The installed packages whose every module the venv's interpreter imports."""
YADE_SCRIPTS = ("entrain_yade_client.py", "entrain_bed.py", "entrain_dem.py")
"""Run by Debian's Python beside YADE (adapters/yade.py, workflow/bed/deposit.py), from the installed tree."""
NOT_SHIPPED = ("workflow/scenes/beds/*.png",)
"""Tracked files under the packages that the code never reads: the figure ``entrain bed`` draws of a bed."""
_PYTHON_VARIABLES = ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "VIRTUAL_ENV")


def _tracked(root: Path) -> list[str]:
    """The repository's files as git sees them (tracked, and new ones not ignored)."""
    listed = subprocess.run(["git", "-C", str(root), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                            check=True, capture_output=True).stdout.decode().split("\0")
    return sorted(name for name in listed if name and (root / name).is_file())


def _module_names(files: list[str]) -> list[str]:
    """The dotted name of every module of ``PACKAGES`` among ``files`` (paths in the repository): each ``.py``,
    and each C source (an extension module, setup.py)."""
    names = []
    for name in files:
        parts = Path(name).with_suffix("").parts
        if parts[0] in PACKAGES and name.endswith((".py", ".c")) and parts[-1] != "__main__":
            names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def _run(argv: list[str], cwd: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """``site/``: the wheel of a copy of the repository, installed there alone."""
    work = tmp_path_factory.mktemp("wheel")
    root, source = repo_root(), work / "source"
    for name in _tracked(root):
        (source / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / name, source / name)
    built = _run([sys.executable, "-m", "pip", "wheel", str(source), "--no-deps", "--no-build-isolation",
                  "--no-index", "-w", str(work / "dist")], work)
    assert built.returncode == 0, built.stdout[-2000:] + built.stderr[-2000:]
    (wheel,) = (work / "dist").glob("entrain-*.whl")
    site = work / "site"
    done = _run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--target", str(site), str(wheel)],
                work)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return site


def _outside(site: Path) -> tuple[Path, dict[str, str]]:
    """A working directory outside the repository, and the environment that sees ``site`` first."""
    cwd = site.parent / "elsewhere"
    cwd.mkdir(exist_ok=True)
    env = {key: value for key, value in os.environ.items() if key not in _PYTHON_VARIABLES}
    env["PYTHONPATH"] = os.pathsep.join([str(site), sysconfig.get_paths()["purelib"]])
    return cwd, env


_IMPORT_ALL = """
import importlib, json, pkgutil, sys
found = {}
for top in sys.argv[1:]:
    package = importlib.import_module(top)
    found[top] = package.__file__
    for module in pkgutil.walk_packages(package.__path__, top + "."):
        if not module.name.endswith(".__main__"):  # a program: run with -m below
            found[module.name] = importlib.import_module(module.name).__file__
print(json.dumps(found))
"""


def test_every_module_imports_from_the_installed_wheel(installed: Path) -> None:
    cwd, env = _outside(installed)
    done = _run([sys.executable, "-S", "-c", _IMPORT_ALL, *PACKAGES], cwd, env)
    assert done.returncode == 0, done.stderr[-3000:]
    found = json.loads(done.stdout)
    # every module of the checkout's packages, each from the installed copy (not the editable one)
    assert set(found) == set(_module_names(_tracked(repo_root())))
    elsewhere = {name: file for name, file in found.items() if not Path(file).is_relative_to(installed)}
    assert not elsewhere
    # the one __main__: the wire codec's verdict on an example message (tests/data/wire)
    example = repo_root() / "tests" / "data" / "wire" / "stop.bin"
    verdict = _run([sys.executable, "-S", "-m", "workflow.exchange", str(example)], cwd, env)
    assert verdict.returncode == 0 and verdict.stdout == "ok\n", verdict.stdout + verdict.stderr[-2000:]


def test_the_yade_scripts_start_from_the_installed_tree(installed: Path) -> None:
    """Debian's Python imports each script beside YADE's, and the exchange package from the wheel."""
    if not Path(YADE_PYTHON).is_file():
        pytest.fail(f"{YADE_PYTHON} missing: `make setup` installs Debian's YADE and its Python")
    scripts = installed / "yade_scripts"
    env = {key: value for key, value in os.environ.items() if key not in _PYTHON_VARIABLES}
    code = ("import json, sys; sys.path.insert(0, sys.argv[1]); import entrain_yade_client, entrain_bed, "
            "entrain_dem, workflow.exchange; print(json.dumps({m.__name__: m.__file__ for m in (entrain_yade_client,"
            " entrain_bed, entrain_dem, workflow.exchange)}))")
    done = _run([YADE_PYTHON, "-c", code, str(scripts)], installed.parent, env)
    assert done.returncode == 0, done.stderr[-3000:]
    files = json.loads(done.stdout)
    assert {Path(file).name for name, file in files.items() if name != "workflow.exchange"} == set(YADE_SCRIPTS)
    assert all(Path(file).is_relative_to(installed) for file in files.values()), files
    # as adapters/yade.py starts it: the script by its path
    started = _run([YADE_PYTHON, str(scripts / "entrain_yade_client.py"), "--help"], installed.parent, env)
    assert started.returncode == 0 and "--socket" in started.stdout, started.stderr[-3000:]


def test_every_file_under_the_packages_is_installed(installed: Path) -> None:
    root = repo_root()
    wanted = {name for name in _tracked(root)
              if name.split("/")[0] in (*PACKAGES, "yade_scripts")
              and not any(fnmatch.fnmatch(name, pattern) for pattern in NOT_SHIPPED)}
    missing = sorted(name for name in wanted if not (installed / name).is_file())
    assert not missing


def _console_script(site: Path) -> str:
    """``entrain``'s entry point as the wheel declares it (``module:function``)."""
    (record,) = site.glob("entrain-*.dist-info/entry_points.txt")
    points = configparser.ConfigParser()
    points.read(record)
    return points["console_scripts"]["entrain"]


@pytest.mark.parametrize("scene", ["tencate-e4", "bedload-laminar-a1"])  # the second reads its bed's .h5
def test_entrain_check_runs_from_the_installed_wheel(installed: Path, scene: str) -> None:
    module, function = _console_script(installed).split(":")
    cwd, env = _outside(installed)
    code = f"import sys; sys.argv[0] = 'entrain'; from {module} import {function}; {function}()"
    done = _run([sys.executable, "-S", "-c", code, "check", scene], cwd, env)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert done.stdout.startswith(f"scene               {scene}\n")
