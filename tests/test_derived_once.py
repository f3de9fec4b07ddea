"""The channel's numbers are computed once, with the scene (issue 24).

``boundary_kinds``, ``wall_normal`` and ``depth`` (workflow/scene/flow.py) are
called only while a scene is validated (workflow/scene/); everything after
reads ``scene.derived.boundary_kinds``, ``.wall_normal``, ``.depth`` and
``.reference_diameter`` (workflow/scene/derived.py), so that the case, the
initial field, the statistics and the CLI cannot disagree on them.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CALL = re.compile(r"(?<![\w.])(boundary_kinds|wall_normal|depth)\(")


def test_outside_the_scene_package_the_channel_is_read_from_the_derived_numbers():
    found = []
    for path in sorted(p for tree in ("workflow", "adapters") for p in (ROOT / tree).rglob("*.py")):
        if path.is_relative_to(ROOT / "workflow" / "scene"):
            continue
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            code = line.split("#")[0]
            if CALL.search(code) and not code.lstrip().startswith("def "):
                found.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert not found, "computed again outside workflow/scene (read scene.derived):\n" + "\n".join(found)


def test_the_pattern_sees_a_call_and_not_an_attribute():
    assert CALL.search("d = depth(scene)") and CALL.search("x = wall_normal(kinds)")
    assert not CALL.search("d = scene.derived.depth") and not CALL.search("n = self.depth(")
