"""Imports inside functions: each defers a heavy or an unavailable module, and says so (issue 24).

An import inside a function can hide an import circle (the module would fail
to import at the top) or postpone a cost. The project keeps only the second
kind, each with its reason on the line: ``# deferred: <why>`` (or on the
comment line just above it). Everything else is imported at the top of its
module, where the import graph can be read.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TREES = ("workflow", "adapters", "yade_scripts")


def _function_imports(path: Path) -> list[tuple[int, str]]:
    """(line, source line) of each import statement inside a function of ``path``."""
    lines = path.read_text(encoding="utf-8").splitlines()
    found = []

    def walk(node: ast.AST, inside: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if inside and isinstance(child, (ast.Import, ast.ImportFrom)):
                found.append((child.lineno, lines[child.lineno - 1]))
            walk(child, inside or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))

    walk(ast.parse("\n".join(lines)), False)
    return found


def _modules() -> list[Path]:
    return sorted(p for tree in TREES for p in (ROOT / tree).rglob("*.py"))


def test_every_import_inside_a_function_says_why_it_is_deferred():
    unexplained = []
    for path in _modules():
        lines = path.read_text(encoding="utf-8").splitlines()
        for number, line in _function_imports(path):
            above = lines[number - 2].strip() if number >= 2 else ""
            if "# deferred:" not in line and not above.startswith("# deferred:"):
                unexplained.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert not unexplained, "imports inside functions without '# deferred: <why>':\n" + "\n".join(unexplained)


def test_the_scan_finds_an_import_inside_a_function(tmp_path):
    # the check above cannot pass vacuously: its scan sees nested imports and skips top-level ones
    module = tmp_path / "m.py"
    module.write_text("import os\n\n\ndef f():\n    import json\n    return json\n", encoding="utf-8")
    assert _function_imports(module) == [(5, "    import json")]


_EACH_ON_ITS_OWN = """
import importlib, sys
failed = []
for name in sys.argv[1:]:
    for loaded in [m for m in sys.modules if m.split(".")[0] in ("workflow", "adapters")]:
        del sys.modules[loaded]  # the project's modules imported afresh, the libraries kept
    try:
        importlib.import_module(name)
    except Exception as error:
        failed.append(f"{name}: {type(error).__name__}: {error}")
print("\\n".join(failed))
sys.exit(1 if failed else 0)
"""


def test_every_module_imports_on_its_own():
    # a module whose top-level imports close a circle fails when it is the first of the project imported
    names = sorted(".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
                   for tree in ("workflow", "adapters") for p in (ROOT / tree).rglob("*.py") if p.name != "__main__.py")
    assert len(names) > 50
    done = subprocess.run([sys.executable, "-c", _EACH_ON_ITS_OWN, *names], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
