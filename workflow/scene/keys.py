"""The scene's keys: one walk of the schema's models, for errors, ``--set`` and the key index.

A dotted key (``particles.spheres.0.random.seed``) or a pydantic error
location (``("particles", "spheres", 0, "random", "seed")``) is followed
through the pydantic models of workflow/scene/models.py by :func:`reach`: a
part after a list field of models (``particles.spheres``) is an index, one
after a table (``particles.materials``) a name; a discriminated union (the
motions, the sphere sources, the drives, the initial fields) holds the fields
of all its models, and an error location's union tag picks one of them.

:func:`schema_keys` walks every key of the schema the same way (indices
written ``[i]``, names ``NAME``), and :func:`key_index` writes them as the
table of docs/scene-schema.md's "Every key" (``scripts/key_index.py --write``
writes it there; ``tests/test_scene_keys.py`` checks the document against it).
"""

from __future__ import annotations

import re
import types
import typing
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any, Union

from pydantic import BaseModel
from pydantic.fields import FieldInfo  # noqa: TC002 - Reached's field

from .flow import DRIVE_KINDS, START_KINDS
from .models import _MOTION_KINDS, Scene
from .particles import SOURCE_KINDS

__all__ = ["LIST_INDEX", "Reached", "key_index", "reach", "schema_keys"]

LIST_INDEX = re.compile(r"[0-9]{1,9}")
"""A list index in a ``--set`` key: ASCII digits only (``str.isdigit`` takes ``١`` and ``²``)."""
_TAGGED = [_MOTION_KINDS, SOURCE_KINDS, DRIVE_KINDS, START_KINDS]  # the discriminated unions: tag -> model


def models_of(annotation: Any) -> list[type[BaseModel]]:
    """The model classes an annotation may hold (through Optional, Union, Annotated)."""
    origin = typing.get_origin(annotation)
    if origin is Annotated:
        return models_of(typing.get_args(annotation)[0])
    if origin in (Union, types.UnionType):
        return [m for arg in typing.get_args(annotation) for m in models_of(arg)]
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return []


def items_of(annotation: Any) -> tuple[str, list[type[BaseModel]]] | None:
    """``("list", models)`` for a tuple/list of models, ``("table", models)`` for a dict of them."""
    origin = typing.get_origin(annotation)
    if origin is Annotated:
        return items_of(typing.get_args(annotation)[0])
    if origin in (Union, types.UnionType):
        for arg in typing.get_args(annotation):
            found = items_of(arg)
            if found:
                return found
        return None
    if origin in (tuple, list) and typing.get_args(annotation):
        models = models_of(typing.get_args(annotation)[0])
        return ("list", models) if models else None
    if origin is dict:
        models = models_of(typing.get_args(annotation)[1])
        return ("table", models) if models else None
    return None


def _union_of(models: list[type[BaseModel]]) -> dict[str, type[BaseModel]] | None:
    """The discriminated union (tag -> model) whose members ``models`` are, or None."""
    return next((kinds for kinds in _TAGGED if len(models) > 1 and set(models) <= set(kinds.values())), None)


@dataclass
class Reached:
    """Where a walk of the schema stopped."""

    matched: int  # the leading parts that name the schema (a tag of a union counted)
    keys: list[str | int] = field(default_factory=list)  # the key parts: fields, indices, names (no tags)
    models: list[type[BaseModel]] = field(default_factory=list)  # the models the next part is a field of
    info: FieldInfo | None = None  # the deepest field reached
    owner: type[BaseModel] | None = None  # the model that holds it
    container: str | None = None  # "list" or "table": the next part is an index or a name


def reach(parts: Sequence[Any], tags: bool = False) -> Reached:
    """Follow ``parts`` (a dotted key's, or with ``tags`` a pydantic error location's) through the models
    from :class:`Scene`, as far as they name the schema."""
    at = Reached(0, models=[Scene])
    for index, part in enumerate(parts):
        at.matched = index
        if at.container is not None:
            if at.container == "list" and not (isinstance(part, int) or LIST_INDEX.fullmatch(str(part))):
                return at
            at.keys.append(part)
            at.container = None
            continue
        if not isinstance(part, str):
            return at  # an index into a list of plain values: the field itself
        union = _union_of(at.models)
        if tags and union is not None and part in union:
            at.models = [union[part]]
            continue
        holders = [m for m in at.models if part in m.model_fields]
        if not holders:
            return at
        at.owner, at.info = holders[0], holders[0].model_fields[part]
        at.keys.append(part)
        items = items_of(at.info.annotation)
        if items is not None:
            at.container, at.models = items
        else:
            at.models = [m for holder in holders for m in models_of(holder.model_fields[part].annotation)]
    at.matched = len(parts)
    return at


def schema_keys() -> Iterator[tuple[str, str, list[str]]]:
    """Every key of the schema, parents first: ``(dotted key, what it accepts, the union tags that have
    it)`` (tags empty outside a union or where every member has it; a list's entries ``[i]``, a
    table's ``NAME``; a union's ``kind`` accepts its tags)."""
    yield from _keys_of([Scene], "", set())


def _keys_of(models: list[type[BaseModel]], prefix: str, seen: set) -> Iterator[tuple[str, str, list[str]]]:
    union = _union_of(models)
    names = list(dict.fromkeys(name for m in models for name in m.model_fields))
    for name in names:
        holders = [m for m in models if name in m.model_fields]
        info = holders[0].model_fields[name]
        tags = [tag for tag, m in union.items() if m in holders] if union and len(holders) < len(models) else []
        key = f"{prefix}{name}"
        if union is not None and name == "kind":
            yield key, " or ".join(union), []
        else:
            yield key, info.description or "", tags
        items = items_of(info.annotation)
        if items is not None:
            kind, inner = items
            below = f"{key}[i]." if kind == "list" else f"{key}.NAME."
        else:
            inner = list(dict.fromkeys(m for holder in holders for m in models_of(holder.model_fields[name].annotation)))
            below = f"{key}."
        if inner and (tuple(inner), below) not in seen:
            seen.add((tuple(inner), below))
            yield from _keys_of(inner, below, seen)


def key_index() -> str:
    """docs/scene-schema.md's table of every key: the key, where a union has it, what it accepts."""
    rows = ["| key | accepted |", "|---|---|"]
    for key, accepted, tags in schema_keys():
        accepted = accepted.replace("|", "\\|").replace("\n", " ")
        where = f" (kind {', '.join(tags)})" if tags else ""
        rows.append(f"| `{key}`{where} | {accepted} |")
    return "\n".join(rows) + "\n"
