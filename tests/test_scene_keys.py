"""The scene's keys: one walk of the schema (workflow/scene/keys.py) and the document's key index."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from workflow.scene.keys import reach, schema_keys

ROOT = Path(__file__).resolve().parent.parent


def _script():
    spec = importlib.util.spec_from_file_location("key_index", ROOT / "scripts" / "key_index.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_document_lists_every_key_of_the_schema_as_the_schema_says():
    script = _script()
    text = (ROOT / "docs" / "scene-schema.md").read_text(encoding="utf-8")
    assert script.BEGIN in text and script.END in text
    assert script.with_index(text) == text, "docs/scene-schema.md's key index is stale: scripts/key_index.py --write"


def test_every_listed_key_is_one_the_walk_accepts_and_the_index_is_complete():
    keys = [key for key, _, _ in schema_keys()]
    assert len(keys) == len(set(keys)) and len(keys) > 150
    for expected in ("run.checkpoint.every_wall", "particles.spheres[i].random.diameter_range",
                     "particles.materials.NAME.friction", "flow.drive.gradient", "solver.les.delta"):
        assert expected in keys
    for key in keys:  # as --set writes it: an index for [i], any name for NAME
        parts = key.replace("[i]", ".0").replace("NAME", "sand").split(".")
        assert reach(parts).matched == len(parts), key
    assert reach(["particles", "spheres", "x", "seed"]).matched == 2  # an index of ASCII digits only
    assert reach(["mesh", "cells_per_diameter", "more"]).matched == 2  # a value has no keys below it
    kinds = dict((key, accepted) for key, accepted, _ in schema_keys())
    assert kinds["flow.drive.kind"] == "pressure_gradient or friction_velocity or bulk_velocity"
