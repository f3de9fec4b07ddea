"""Loading: a scene from a built-in name or a file, ``--set`` overrides, validation.

:func:`load_scene` reads the YAML strictly (workflow/scene/reader.py), applies
the overrides and validates the data into a :class:`Scene`
(workflow/scene/models.py); the first problem becomes one SceneError line.
"""

from __future__ import annotations

import os
import stat
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Union

from pydantic import BaseModel, ValidationError

from ..errors import SceneError
from .messages import _cut, _fmt, _key_text
from .models import _MOTION_KINDS, Scene, _Refused
from .reader import MAX_YAML_BYTES, _check_data, _parse_yaml

_SCENES_DIR = Path(__file__).resolve().parent.parent / "scenes"
MAX_OVERRIDES = 1000  # --set options in one command


# --------------------------------------------------------------------------- errors


def _unwrap(annotation: Any) -> list[Any]:
    """The model classes an annotation may hold (through Optional, Union, Annotated)."""
    origin = typing.get_origin(annotation)
    if origin is Annotated:
        return _unwrap(typing.get_args(annotation)[0])
    if origin in (Union, types.UnionType):
        return [m for arg in typing.get_args(annotation) for m in _unwrap(arg)]
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return []


def _field_info(loc: Sequence[Any]) -> tuple[list[str], Any, type[BaseModel] | None]:
    """Follow a pydantic error location through the models.

    Returns the dotted key parts (list indices and union tags dropped), the
    FieldInfo of the deepest field reached, and the model that holds it.
    """
    models: list[type[BaseModel]] = [Scene]
    keys: list[str] = []
    info, owner = None, None
    for part in loc:
        if not isinstance(part, str):
            break  # an index into a list: the field itself is what is reported
        at_union = len(models) > 1 and all(m in _MOTION_KINDS.values() for m in models)
        if at_union and part in _MOTION_KINDS:
            models = [_MOTION_KINDS[part]]
            continue
        holders = [m for m in models if part in m.model_fields]
        if not holders:
            keys.append(part)
            info, owner = None, models[0] if models else None
            break
        owner = holders[0]
        info = owner.model_fields[part]
        keys.append(part)
        models = [m for holder in holders for m in _unwrap(holder.model_fields[part].annotation)]
    return keys, info, owner


def _lookup(raw: Any, keys: Sequence[str]) -> tuple[bool, Any]:
    for key in keys:
        if not isinstance(raw, Mapping) or key not in raw:
            return False, None
        raw = raw[key]
    return True, raw


def _scene_error(error: ValidationError, raw: Any) -> SceneError:
    """The first problem of a pydantic ValidationError, as one SceneError line."""
    first = error.errors(include_url=False)[0]
    context = first.get("ctx") or {}
    if isinstance(context.get("error"), SceneError):
        return context["error"]
    keys, info, owner = _field_info(first["loc"])
    found, value = _lookup(raw, keys)
    key = _key_text(".".join(keys)) if keys else "scene"
    kind = first["type"]
    if kind == "union_tag_invalid" or kind == "union_tag_not_found":
        _, tag = _lookup(raw, [*keys, "kind"])
        return SceneError(f"{key}.kind: got {_fmt(tag)}; accepted: fixed, constant, sine or table")
    if kind == "extra_forbidden":
        parent = ".".join(keys[:-1]) or "the scene"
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


def _source_text(source: str | Path) -> tuple[str, str]:
    """The YAML text of a scene and how to name it in messages.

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
        with path.open("rb") as stream:
            data = stream.read(MAX_YAML_BYTES + 1)
        if len(data) > MAX_YAML_BYTES:
            raise too_big
        return data.decode("utf-8"), where
    except (OSError, UnicodeDecodeError) as error:
        why = _cut(getattr(error, "strerror", None) or str(error), 60)
        raise SceneError(f"scene: got {_fmt(str(source))}; accepted: a readable UTF-8 file ({why})") from None


def _is_schema_key(keys: Sequence[str]) -> bool:
    """Whether a dotted key names a field of the schema."""
    models: list[type[BaseModel]] = [Scene]
    for index, key in enumerate(keys):
        holders = [m for m in models if key in m.model_fields]
        if not holders:
            return False
        models = [m for holder in holders for m in _unwrap(holder.model_fields[key].annotation)]
        if index < len(keys) - 1 and not models:
            return False
    return True


def _known_keys(keys: Sequence[str]) -> str:
    """The keys accepted next to the last valid prefix of ``keys``, for a message."""
    models: list[type[BaseModel]] = [Scene]
    prefix: list[str] = []
    for key in keys:
        holders = [m for m in models if key in m.model_fields]
        nested = [m for holder in holders for m in _unwrap(holder.model_fields[key].annotation)]
        if not holders or not nested:
            break
        prefix.append(key)
        models = nested
    names = list(dict.fromkeys(name for m in models for name in m.model_fields))
    where = ".".join(prefix) or "the scene"
    return f"{where} takes {', '.join(names)}"


def _apply_override(raw: dict[str, Any], override: str) -> None:
    key, sep, text = override.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SceneError(
            f"--set: got {_fmt(override)}; accepted: KEY=VALUE with a dotted key, "
            f"e.g. particle.position=[0,0,0.01]"
        )
    keys = key.split(".")
    if not all(keys) or not _is_schema_key(keys):
        raise SceneError(
            f"--set {_key_text(key)}: got an unknown key; accepted: a key of the scene schema "
            f"({_known_keys(keys)})"
        )
    value = _parse_yaml(text, f"--set {key}", keys, "--set ")
    node = raw
    for part in keys[:-1]:
        if not isinstance(node.get(part), dict):
            node[part] = {}
        node = node[part]
    node[keys[-1]] = value


def load_scene(source: str | Path, overrides: Sequence[str] = ()) -> Scene:
    """Load, override and validate a scene.

    ``source`` is a built-in scene name or a YAML path; ``overrides`` are
    ``"dotted.key=VALUE"`` strings whose VALUE is read as YAML, so
    ``particle.position=[0,0,0.01]`` sets a vector. Raises :class:`SceneError`
    (one line) on any problem.
    """
    if len(overrides) > MAX_OVERRIDES:
        raise SceneError(f"--set: got {len(overrides)} overrides; accepted: at most {MAX_OVERRIDES}")
    text, where = _source_text(source)
    raw = _parse_yaml(text, f"scene {where}")
    if not isinstance(raw, dict):
        raise SceneError(f"scene {where}: got {_fmt(raw)}; accepted: a YAML mapping of scene keys")
    for override in overrides:
        _apply_override(raw, override)
    return validate_scene(raw)


def validate_scene(raw: Mapping[str, Any]) -> Scene:
    """A Scene from plain data (as read from YAML); :class:`SceneError` if invalid."""
    _check_data(raw, [])
    try:
        return Scene.model_validate(raw)
    except ValidationError as error:
        raise _scene_error(error, raw) from None
