"""The exchange package is a leaf: it runs under Debian's ``/usr/bin/python3`` (the YADE client's).

``workflow.exchange`` must import only the standard library and numpy, so that
the YADE client, which runs under Debian's Python without the project's venv,
uses the same codec as the coupler. Here a fresh Debian ``python3`` imports
it and reports every module that got loaded; anything beyond the standard
library (``sys.stdlib_module_names``), numpy and the package itself fails.
The same interpreter then decodes the example corpus to the same values and
verdicts as the venv's.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
EXAMPLES = ROOT / "tests" / "data" / "wire"
DEBIAN_PYTHON = Path("/usr/bin/python3")

pytestmark = pytest.mark.skipif(not DEBIAN_PYTHON.exists(), reason="Debian's python3 (YADE's) is missing")

_PROBE = r"""
import json, sys
start = set(sys.modules)
import numpy  # what numpy itself loads (numpy.*, and Cython's runtime modules of its extensions)
with_numpy = set(sys.modules)
import workflow.exchange as exchange
loaded = sorted(set(sys.modules) - start)
foreign = [
    name for name in sorted(set(sys.modules) - with_numpy)
    if name.split(".")[0] not in sys.stdlib_module_names
    and name.split(".")[0] != "numpy"
    and name not in ("workflow", "workflow.exchange")
    and not name.startswith("workflow.exchange.")
]
print(json.dumps({"loaded": loaded, "foreign": foreign, "file": exchange.__file__,
                  "by_numpy": sorted(with_numpy - start)}))
"""


def run_debian(code: str, *args: str) -> str:
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)}  # as the client finds it: the repository root
    result = subprocess.run(
        [str(DEBIAN_PYTHON), "-B", "-c", code, *args],
        env=env, capture_output=True, text=True, timeout=60,
    )
    assert result.returncode == 0, result.stderr
    return result.stdout


STDLIB_PROBE = "import sys; print(' '.join(sorted(sys.stdlib_module_names)))"


def _stdlib() -> set[str]:
    return set(run_debian(STDLIB_PROBE).split()) if DEBIAN_PYTHON.exists() else set()


def test_importing_the_package_loads_only_the_standard_library_and_numpy():
    report = json.loads(run_debian(_PROBE))
    assert report["file"] == str(ROOT / "workflow" / "exchange" / "__init__.py")
    assert "workflow.exchange.codec" in report["loaded"]  # the probe saw the package load
    assert "numpy" in report["by_numpy"]
    assert report["foreign"] == []
    # numpy's own imports: numpy.*, the standard library, and Cython's runtime of its extensions
    stdlib = _stdlib()
    assert all(
        name.split(".")[0] == "numpy" or name.split(".")[0] in stdlib or name.startswith("_cython_") or name == "cython_runtime"
        for name in report["by_numpy"]
    ), report["by_numpy"]


def test_the_probe_would_see_a_foreign_module():
    # The check above can fail: a module outside the standard library and numpy is reported.
    code = _PROBE.replace("import workflow.exchange as exchange", "import workflow.exchange as exchange, yaml")
    report = json.loads(run_debian(code))
    assert "yaml" in report["foreign"]


_DECODE = r"""
import json, sys
from pathlib import Path
import numpy as np
from workflow import exchange
examples = Path(sys.argv[1])
forces = exchange.decode((examples / "forces.bin").read_bytes()).forces
states = exchange.decode((examples / "states.bin").read_bytes()).states
again = exchange.encode_forces(12, 0.006, forces) == (examples / "forces.bin").read_bytes()
rows = [line.split(" ", 2) for line in (examples / "malformed" / "verdicts.txt").read_text().splitlines()
        if line and not line.startswith("#")]
wrong = [name for name, expected, _ in rows
         if exchange.verdict((examples / "malformed" / name).read_bytes()) != expected]
print(json.dumps({
    "numpy": np.__version__,
    "force": forces.force.tolist(), "probe": forces.probe_velocity[0].tolist(),
    "probe_nan": bool(np.isnan(forces.probe_velocity[1]).all()), "courant": forces.courant,
    "positions": states.position.tolist(), "fixed": states.fixed.tolist(),
    "forces_round_trip": again, "cases": len(rows), "wrong": wrong,
}))
"""


def test_debian_python_decodes_the_example_corpus():
    report = json.loads(run_debian(_DECODE, str(EXAMPLES)))
    # the values of tests/data/wire/README.md
    assert report["force"] == [[1.25e-3, -2.5e-4, 3.0], [0.0, 0.0, -9.80665]]
    assert report["probe"] == [0.0625, -0.125, 2.5e-3] and report["probe_nan"]
    assert report["courant"] == 0.4375
    assert report["positions"] == [[0.01, -0.02, 0.03], [-1.5, 2.25, 0.001]]
    assert report["fixed"] == [False, True]
    assert report["forces_round_trip"]
    assert report["cases"] >= 60 and report["wrong"] == []
