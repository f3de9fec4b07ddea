"""Loading: a scene from a built-in name or a file, ``--set`` overrides, validation.

:func:`load_scene` reads the YAML strictly (workflow/scene/reader.py), applies
the overrides, validates the data into a :class:`Scene`
(workflow/scene/models.py) and derives its numbers, spheres included
(workflow/scene/derived.py), so the scene it returns carries them
(``scene.derived``); the first problem becomes one SceneError line.
"""

from __future__ import annotations

import os
import stat
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from ..errors import SceneError
from ..safe_read import open_regular
from .derived import derive
from .messages import HERE, _cut, _fmt, _key_text
from .keys import items_of, reach
from .models import _MOTION_KINDS, Scene, _Refused
from .particles import SOURCE_TEXT, replacement_key
from .reader import MAX_YAML_BYTES, _check_data, _parse_yaml

_SCENES_DIR = Path(__file__).resolve().parent.parent / "scenes"
MAX_OVERRIDES = 1000  # --set options in one command


# --------------------------------------------------------------------------- errors


def _field_info(loc: Sequence[Any]) -> tuple[list[str | int], Any, type[BaseModel] | None]:
    """Follow a pydantic error location through the models (workflow/scene/keys.py ``reach``).

    Returns the key parts (field names, list indices and table keys; union
    tags dropped, an unknown field's name kept), the FieldInfo of the deepest
    field reached (None past an unknown one), and the model that holds it.
    """
    at = reach(loc, tags=True)
    keys, info, owner = list(at.keys), at.info, at.owner
    if at.matched < len(loc) and at.container is None and isinstance(loc[at.matched], str):
        keys.append(loc[at.matched])  # a field the models do not have
        info, owner = None, at.models[0] if at.models else None
    return keys, info, owner


def _lookup(raw: Any, keys: Sequence[str | int]) -> tuple[bool, Any]:
    for key in keys:
        if isinstance(key, int) and isinstance(raw, list) and 0 <= key < len(raw):
            raw = raw[key]
        elif isinstance(raw, Mapping) and key in raw:
            raw = raw[key]
        else:
            return False, None
    return True, raw


def _dotted(keys: Sequence[str | int]) -> str:
    """``particles.spheres[2].lattice`` from its parts (table keys quoted when odd)."""
    text = ""
    for key in keys:
        text += f"[{key}]" if isinstance(key, int) else (("." if text else "") + _key_text(str(key)))
    return text


def _located(error: SceneError, loc: Sequence[Any]) -> SceneError:
    """A SceneError raised inside a model, its ``<here>`` replaced by the model's key."""
    text = str(error)
    if HERE not in text:
        return error
    keys, _, _ = _field_info(loc)
    return SceneError(text.replace(HERE, _dotted(keys) or "scene"))


def _scene_error(error: ValidationError, raw: Any) -> SceneError:
    """The first problem of a pydantic ValidationError, as one SceneError line."""
    first = error.errors(include_url=False)[0]
    context = first.get("ctx") or {}
    if isinstance(context.get("error"), SceneError):
        return _located(context["error"], first["loc"])
    keys, info, owner = _field_info(first["loc"])
    found, value = _lookup(raw, keys)
    key = _dotted(keys) if keys else "scene"
    kind = first["type"]
    if kind == "union_tag_invalid" or kind == "union_tag_not_found":
        if keys and keys[-1] != "motion" and isinstance(keys[-1], int):
            return SceneError(f"{key}: got {_fmt(value)}; accepted: {SOURCE_TEXT}")
        _, tag = _lookup(raw, [*keys, "kind"])
        return SceneError(f"{key}.kind: got {_fmt(tag)}; accepted: fixed, constant, sine or table")
    if kind == "extra_forbidden":
        parent = _dotted(keys[:-1]) or "the scene"
        allowed = ", ".join(owner.model_fields) if owner else "none"
        where = parent
        if owner in _MOTION_KINDS.values():
            where = f"{parent} of kind {typing.get_args(owner.model_fields['kind'].annotation)[0]}"
            allowed = ", ".join(owner.model_fields)
        return SceneError(f"{key}: got {_fmt(value)}; accepted: no such key ({where} takes {allowed})")
    if kind == "missing":
        accepted = info.description if info is not None and info.description else "a value"
        if found:  # a list too short, for example
            return SceneError(f"{key}: got {_fmt(value)}; accepted: {accepted}")
        return SceneError(f"{key}: got nothing (the key is required); accepted: {accepted}")
    if isinstance(context.get("error"), _Refused):
        accepted = str(context["error"])
    elif info is not None and info.description:
        accepted = info.description
    else:
        accepted = _cut(first["msg"].lower(), 200)
    if not found:
        value = first.get("input")
    return SceneError(f"{key}: got {_fmt(value)}; accepted: {accepted}")


# --------------------------------------------------------------------------- loading


def builtin_scenes() -> dict[str, Path]:
    """The built-in scenes, by name (the file stem)."""
    return {path.stem: path for path in sorted(_SCENES_DIR.glob("*.yaml"))}


def _regular_file(path: Path) -> os.stat_result | None:
    """The status of ``path`` if it is a regular file (symlinks followed), else None."""
    try:
        status = path.stat()
    except (OSError, ValueError):  # missing, a name too long, a NUL in it, ...
        return None
    return status if stat.S_ISREG(status.st_mode) else None


def _source_text(source: str | Path) -> tuple[str, str, Path]:
    """The YAML text of a scene, how to name it in messages, and its folder.

    The file's size is judged from its status before a byte is read, and at
    most ``MAX_YAML_BYTES`` + 1 bytes are read in any case.
    """
    builtins = builtin_scenes()
    path = Path(source)
    status = _regular_file(path)
    if status is None and isinstance(source, str) and source in builtins:
        path = builtins[source]
        status = _regular_file(path)
    if status is None:
        names = ", ".join(builtins)
        raise SceneError(
            f"scene: got {_fmt(str(source))}; accepted: a built-in scene ({names}) or the path "
            f"of a YAML file"
        )
    where = _cut(str(path), 100)
    too_big = SceneError(
        f"scene {where}: got a file of more than {MAX_YAML_BYTES} bytes; accepted: a scene of at most 1 MiB"
    )
    if status.st_size > MAX_YAML_BYTES:
        raise too_big
    try:
        # judged again on the open descriptor (it may have become a FIFO since the stat)
        with open_regular(path, "scene", MAX_YAML_BYTES, "a scene YAML file") as stream:
            data = stream.read(MAX_YAML_BYTES + 1)
        if len(data) > MAX_YAML_BYTES:
            raise too_big
        return data.decode("utf-8"), where, path.resolve().parent
    except (OSError, UnicodeDecodeError) as error:
        why = _cut(getattr(error, "strerror", None) or str(error), 60)
        raise SceneError(f"scene: got {_fmt(str(source))}; accepted: a readable UTF-8 file ({why})") from None


def _walk(keys: Sequence[str]) -> tuple[int, list[type[BaseModel]]]:
    """How many leading parts of a dotted key name the schema, and the models reached (``reach``)."""
    at = reach(keys)
    return at.matched, at.models


def _items_of(keys: Sequence[str]) -> str | None:
    """``"list"`` or ``"table"`` if the dotted key ``keys`` names a list or table field of models."""
    if not keys:
        return None
    matched, models = _walk(keys[:-1])
    if matched != len(keys) - 1:
        return None
    holders = [m for m in models if keys[-1] in m.model_fields]
    found = items_of(holders[0].model_fields[keys[-1]].annotation) if holders else None
    return found[0] if found else None


def _is_schema_key(keys: Sequence[str]) -> bool:
    """Whether a dotted key names a field of the schema (or an entry of a list or table)."""
    matched, models = _walk(keys)
    return matched == len(keys)


def _known_keys(keys: Sequence[str]) -> str:
    """The keys accepted next to the last valid prefix of ``keys``, for a message."""
    matched, models = _walk(keys)
    names = list(dict.fromkeys(name for m in models for name in m.model_fields))
    where = ".".join(keys[:matched]) or "the scene"
    if not names:
        return f"{where} takes no keys"
    return f"{where} takes {', '.join(names)}"


def _apply_override(raw: dict[str, Any], override: str) -> None:
    key, sep, text = override.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SceneError(
            f"--set: got {_fmt(override)}; accepted: KEY=VALUE with a dotted key, "
            f"e.g. particles.defaults.diameter=0.01"
        )
    keys = key.split(".")
    if keys[0] == "particle" and all(keys):
        raise SceneError(
            f"--set {_key_text(key)}: got a key of the one-particle form; accepted: "
            f"{_key_text(replacement_key(keys))} (the particle block became particles: "
            f"{{defaults, materials, spheres}}; docs/scene-schema.md)"
        )
    matched, _ = _walk(keys)
    if 0 < matched < len(keys) and all(keys) and _items_of(keys[:matched]) == "list":
        raise SceneError(
            f"--set {_key_text(key)}: got index {_fmt(keys[matched])}; accepted: a list index of "
            f"ASCII digits 0-9 (at most 9 of them) after {_key_text('.'.join(keys[:matched]))}"
        )
    if not all(keys) or not _is_schema_key(keys):
        raise SceneError(
            f"--set {_key_text(key)}: got an unknown key; accepted: a key of the scene schema "
            f"({_known_keys(keys)})"
        )
    value = _parse_yaml(text, f"--set {key}", keys, "--set ")
    node: Any = raw
    for depth, part in enumerate(keys[:-1]):
        node = _child(node, part, keys[:depth], key)
    if isinstance(node, list):
        _child(node, keys[-1], keys[:-1], key)  # the index must exist
        node[int(keys[-1])] = value
    else:
        node[keys[-1]] = value


def _child(node: Any, part: str, parents: Sequence[str], key: str) -> Any:
    """The entry ``part`` of ``node`` (under ``parents``) for ``--set key=...`` (a mapping
    made if missing; an index must exist)."""
    if isinstance(node, list):
        index = int(part)
        if index >= len(node):
            raise SceneError(
                f"--set {_key_text(key)}: got index {index}; accepted: an index of the "
                f"{len(node)} entries of {_key_text('.'.join(parents))} (0 to {len(node) - 1})"
            )
        return node[index]
    if not isinstance(node.get(part), (dict, list)):
        node[part] = {}
    return node[part]


def load_scene(source: str | Path, overrides: Sequence[str] = (), derive_numbers: bool = True) -> Scene:
    """Load, override and validate a scene.

    ``source`` is a built-in scene name or a YAML path; ``overrides`` are
    ``"dotted.key=VALUE"`` strings whose VALUE is read as YAML, so
    ``particles.spheres.0.position=[0,0,0.01]`` sets a vector (an index picks
    an entry of a list, a name one of a table: ``particles.materials.NAME.friction``).
    A sphere file's relative path is taken from the scene file's folder.
    The scene returned carries its derived numbers (``scene.derived``), unless
    ``derive_numbers`` is false: then no sphere source is read (``entrain bed``
    makes the file its scene's bed source names).
    Raises :class:`SceneError` (one line) on any problem.
    """
    if len(overrides) > MAX_OVERRIDES:
        raise SceneError(f"--set: got {len(overrides)} overrides; accepted: at most {MAX_OVERRIDES}")
    text, where, base_dir = _source_text(source)
    raw = _parse_yaml(text, f"scene {where}")
    if not isinstance(raw, dict):
        raise SceneError(f"scene {where}: got {_fmt(raw)}; accepted: a YAML mapping of scene keys")
    for override in overrides:
        _apply_override(raw, override)
    return validate_scene(raw, base_dir, derive_numbers)


def validate_scene(raw: Mapping[str, Any], base_dir: str | Path | None = None, derive_numbers: bool = True) -> Scene:
    """A Scene from plain data (as read from YAML), with its derived numbers;
    :class:`SceneError` if invalid. Relative sphere files are taken from ``base_dir``
    (by default the working directory)."""
    _check_data(raw, [])
    try:
        scene = Scene.model_validate(raw, context={"base_dir": base_dir})
    except ValidationError as error:
        raise _scene_error(error, raw) from None
    if derive_numbers:
        derive(scene)
    return scene
