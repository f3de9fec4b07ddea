"""docs/scene-schema.md's "Every key": the table of every scene key, from the schema (workflow/scene/keys.py).

    .venv/bin/python scripts/key_index.py           # prints the table
    .venv/bin/python scripts/key_index.py --write   # writes it into docs/scene-schema.md, between its markers

tests/test_scene_keys.py fails when the document's table is not the schema's.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from workflow.scene.keys import key_index  # noqa: E402

DOC = ROOT / "docs" / "scene-schema.md"
BEGIN, END = "<!-- every key: begin (scripts/key_index.py --write) -->", "<!-- every key: end -->"


def with_index(text: str) -> str:
    """``text`` (the document) with the table between its markers replaced by the schema's."""
    head, _, rest = text.partition(BEGIN)
    _, _, tail = rest.partition(END)
    return f"{head}{BEGIN}\n{key_index()}{END}{tail}"


if __name__ == "__main__":
    if sys.argv[1:] == ["--write"]:
        DOC.write_text(with_index(DOC.read_text(encoding="utf-8")), encoding="utf-8")
        print(f"wrote {DOC}")
    elif sys.argv[1:]:
        raise SystemExit("usage: key_index.py [--write]")
    else:
        print(key_index(), end="")
