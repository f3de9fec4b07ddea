"""Messages: the bounded formatter of values and keys in the one-line errors.

Every refusal reads ``KEY: got VALUE; accepted: WHAT``; :func:`_fmt` writes
the VALUE and :func:`_key_text` the KEY, each cut to one short line whatever
the input (workflow/scene/loading.py turns pydantic's errors into such lines).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import numpy as np

_FMT_WIDTH = 100

HERE = "<here>"
"""Stands, in a SceneError raised inside a model, for that model's dotted key
(workflow/scene/loading.py puts the key in): a material's checks do not know
the name it has in ``particles.materials``."""


class _Full(Exception):
    """The line being written by :func:`_fmt` is long enough."""


class _Line:
    """The text of :func:`_fmt`, whitespace collapsed, that stops at its width."""

    def __init__(self, width: int) -> None:
        self.width, self.parts, self.length, self.cut = width, [], 0, False

    def put(self, text: str) -> None:
        if len(text) > self.width:
            text, self.cut = text[: self.width + 1], True
        if any(c.isspace() for c in text):
            edge = (" " if text[:1].isspace() else "", " " if text[-1:].isspace() else "")
            text = edge[0] + " ".join(text.split()) + edge[1]
            if self.parts and self.parts[-1].endswith(" ") and text.startswith(" "):
                text = text[1:]
        self.parts.append(text)
        self.length += len(text)
        if self.cut or self.length > self.width:
            raise _Full

    def write(self, value: Any) -> None:
        if isinstance(value, np.ndarray) and value.ndim == 0:
            value = value.item()
        if isinstance(value, str):
            self.put(repr(value[: self.width + 1]))
            if len(value) > self.width:
                self.cut = True
                raise _Full
        elif value is None:
            self.put("null")
        elif isinstance(value, bool):
            self.put("true" if value else "false")
        elif isinstance(value, float):
            self.put(f"{value:.6g}")
        elif isinstance(value, int):
            digits = int(value.bit_length() * 0.30103) + 1
            self.put(str(value) if digits <= 40 else f"an integer of about {digits} digits")
        elif isinstance(value, (list, tuple, np.ndarray, set, frozenset)):
            self.put("[")
            for index, item in enumerate(value):
                if index:
                    self.put(", ")
                self.write(item)
            self.put("]")
        elif isinstance(value, Mapping):
            self.put("{")
            for index, (key, item) in enumerate(value.items()):
                self.put((", " if index else "") + (key if isinstance(key, str) else _fmt(key)) + ": ")
                self.write(item)
            self.put("}")
        else:
            self.put(str(value))


def _fmt(value: Any) -> str:
    """A value as it would read in YAML, cut to one short line.

    The work is bounded by the width, not by the value: writing stops once the
    line is long enough, however large, deep or self-referencing the value is.
    """
    line = _Line(_FMT_WIDTH)
    try:
        line.write(value)
    except _Full:
        pass
    text = "".join(line.parts).strip()
    if line.cut or len(text) > _FMT_WIDTH:
        return text[: _FMT_WIDTH - 3] + "..."
    return text


_PLAIN_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*|[0-9]{1,9}")


def _key_text(key: str) -> str:
    """A dotted key for a message: its odd parts quoted, the whole cut to 100 characters."""
    parts = key.split(".", 20)
    text = ".".join(part if _PLAIN_KEY.fullmatch(part) else _fmt(part) for part in parts)
    return text if len(text) <= 100 else text[:97] + "..."


def _cut(text: str, width: int = 40) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= width else text[: width - 3] + "..."
