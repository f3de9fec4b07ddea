"""The strict YAML reader of scene files and ``--set`` values.

YAML 1.2 core-schema scalars; no anchors, aliases or tags; bounded size,
depth, node count and integer length; duplicate keys refused; each problem
one :class:`SceneError` line naming its key. :func:`_check_data` holds plain
data (not read from YAML) to the same bounds.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

import yaml
from yaml.composer import Composer
from yaml.constructor import SafeConstructor
from yaml.resolver import Resolver

from ..errors import SceneError
from .messages import _cut, _fmt, _key_text

MAX_YAML_BYTES = 1 << 20  # a scene file or a --set value: 1 MiB
MAX_YAML_DEPTH = 32  # nested lists and mappings (a scene needs 5)
MAX_YAML_VALUES = 60_000  # nodes: a 10000-row motion table is 50001
MAX_INT_DIGITS = 30

_CORE = "tag:yaml.org,2002:"
_STRICT = "plain YAML: no anchors, aliases or tags"

try:  # libyaml's parser, events only: faster than PyYAML's pure-Python one
    from yaml._yaml import CParser as _Parser
except ImportError:  # pragma: no cover - PyYAML built without libyaml
    from yaml.parser import Parser as _PyParser
    from yaml.reader import Reader
    from yaml.scanner import Scanner

    class _Parser(Reader, Scanner, _PyParser):  # type: ignore[no-redef]
        def __init__(self, stream: str) -> None:
            Reader.__init__(self, stream)
            Scanner.__init__(self)
            _PyParser.__init__(self)


class _SceneLoader(Composer, _Parser, SafeConstructor, Resolver):
    """PyYAML's safe loader, composed strictly.

    The pieces of ``yaml.CSafeLoader`` (PyYAML's own composer over libyaml's
    events, its safe constructor and resolver), with the YAML 1.2 core schema
    for implicit types: ``1e-5`` is a number; ``0x10``, ``0o17``, ``1_000``,
    ``1:30`` and ``yes``/``no``/``on``/``off`` are strings, which the typed
    fields then refuse. While composing it refuses anchors and aliases (a
    scene never needs them; they make alias bombs and cycles), more than
    ``MAX_YAML_DEPTH`` levels and more than ``MAX_YAML_VALUES`` nodes, and
    records explicit tags, which :func:`_check_nodes` refuses with their key.
    """

    yaml_implicit_resolvers: dict = {}

    def __init__(self, text: str, what: str) -> None:
        _Parser.__init__(self, text)
        Composer.__init__(self)
        SafeConstructor.__init__(self)
        Resolver.__init__(self)
        self.what = what
        self.tags: dict[int, str] = {}
        self._depth = 0
        self._nodes = 0

    def _refuse(self, got: str, mark: Any, accepted: str = _STRICT) -> SceneError:
        return SceneError(f"{self.what}: got {got}{_at(mark)}; accepted: {accepted}")

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            raise self._refuse(f"the alias *{_cut(event.anchor)}", event.start_mark)
        if event.anchor is not None:
            raise self._refuse(f"the anchor &{_cut(event.anchor)}", event.start_mark)
        self._nodes += 1
        if self._nodes > MAX_YAML_VALUES:
            raise self._refuse(
                f"more than {MAX_YAML_VALUES} values", event.start_mark,
                f"a scene of at most {MAX_YAML_VALUES} YAML values",
            )
        node = super().compose_node(parent, index)
        if event.tag is not None:
            self.tags[id(node)] = event.tag
        return node

    def _nested(self, compose: Any, anchor: Any) -> Any:
        self._depth += 1
        if self._depth > MAX_YAML_DEPTH:
            raise self._refuse(
                f"lists or mappings nested deeper than {MAX_YAML_DEPTH} levels",
                self.peek_event().start_mark, f"at most {MAX_YAML_DEPTH} levels",
            )
        try:
            return compose(anchor)
        finally:
            self._depth -= 1

    def compose_sequence_node(self, anchor: Any) -> Any:
        return self._nested(super().compose_sequence_node, anchor)

    def compose_mapping_node(self, anchor: Any) -> Any:
        return self._nested(super().compose_mapping_node, anchor)

    def construct_yaml_int(self, node: Any) -> int:
        text = self.construct_scalar(node)
        if len(text.lstrip("+-")) > MAX_INT_DIGITS:  # checked with its key before; a backstop
            raise yaml.constructor.ConstructorError(None, None, "an integer too long", node.start_mark)
        return int(text, 10)  # "017" is 17 (YAML 1.2), not octal


for _name, _pattern, _first in (
    ("null", r"~|null|Null|NULL|", ["~", "n", "N", ""]),
    ("bool", r"true|True|TRUE|false|False|FALSE", list("tTfF")),
    ("int", r"[-+]?[0-9]+", list("-+0123456789")),
    ("float",
     r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN)",
     list("-+0123456789.")),
):
    _SceneLoader.add_implicit_resolver(_CORE + _name, re.compile(rf"^(?:{_pattern})\Z"), _first)
_SceneLoader.add_constructor(_CORE + "int", _SceneLoader.construct_yaml_int)



def _at(mark: Any) -> str:
    return f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""


def _check_nodes(loader: _SceneLoader, node: Any, keys: list[str], name: Any) -> None:
    """Refuse tags, long integers, odd or repeated keys, naming the key (``name(keys)``).

    The depth is bounded by the composer, so the recursion is too.
    """
    tag = loader.tags.get(id(node))
    if tag is not None:
        short = tag.replace(_CORE, "!!")
        raise SceneError(f"{name(keys)}: got the YAML tag {_cut(short)}{_at(node.start_mark)}; accepted: {_STRICT}")
    if isinstance(node, yaml.ScalarNode):
        digits = len(node.value.lstrip("+-"))
        if node.tag == _CORE + "int" and digits > MAX_INT_DIGITS:
            raise SceneError(
                f"{name(keys)}: got an integer of {digits} digits{_at(node.start_mark)}; "
                f"accepted: at most {MAX_INT_DIGITS} digits"
            )
    elif isinstance(node, yaml.SequenceNode):
        for item in node.value:
            _check_nodes(loader, item, keys, name)
    elif isinstance(node, yaml.MappingNode):
        lines: dict[str, int] = {}
        for key_node, value_node in node.value:
            plain = isinstance(key_node, yaml.ScalarNode) and key_node.tag == _CORE + "str"
            if not plain or id(key_node) in loader.tags:
                if isinstance(key_node, yaml.ScalarNode):
                    tag = loader.tags.get(id(key_node), "").replace(_CORE, "!!")
                    got = f"the key {_cut((tag + ' ' + key_node.value).strip())}"
                else:
                    got = "a list or mapping as a key"
                raise SceneError(
                    f"{name(keys)}: got {got}{_at(key_node.start_mark)}; accepted: keys that are "
                    f"plain names (text, no tags)"
                )
            key, line = key_node.value, key_node.start_mark.line + 1
            if key in lines:
                raise SceneError(
                    f"{name([*keys, key])}: got the key twice (lines {lines[key]} and {line}); "
                    f"accepted: each key once"
                )
            lines[key] = line
            _check_nodes(loader, value_node, [*keys, key], name)


def _parse_yaml(text: str, what: str, keys: Sequence[str] = (), prefix: str = "") -> Any:
    """YAML ``text`` read strictly (see :class:`_SceneLoader`), or :class:`SceneError`.

    ``what`` names the text in messages about it as a whole; a problem at a
    key is named ``prefix`` + the dotted key (``keys`` leading).
    """
    if len(text) > MAX_YAML_BYTES or len(text.encode("utf-8", "surrogatepass")) > MAX_YAML_BYTES:
        raise SceneError(f"{what}: got more than {MAX_YAML_BYTES} bytes of YAML; accepted: at most 1 MiB")

    def name(path: Sequence[str]) -> str:
        return prefix + _key_text(".".join(path)) if path else what

    loader = None
    try:
        loader = _SceneLoader(text, what)
        node = loader.get_single_node()
        if node is None:
            return None
        _check_nodes(loader, node, list(keys), name)
        return loader.construct_document(node)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        accepted = "a YAML mapping" if not keys else "a YAML value"
        raise SceneError(f"{what}: got text that is not YAML ({_cut(problem, 80)}{_at(mark)}); accepted: {accepted}") from None
    except UnicodeError:
        raise SceneError(f"{what}: got text that is not valid Unicode; accepted: UTF-8 text") from None
    finally:
        if loader is not None:
            loader.dispose()


def _check_data(value: Any, keys: list[str], depth: int = 0) -> None:
    """Plain data held to what the strict YAML reader lets through: nesting at
    most ``MAX_YAML_DEPTH`` deep (so cycles end too), text keys, integers of at
    most ``MAX_INT_DIGITS`` digits (pydantic would otherwise turn a huge one
    into a decimal string)."""
    def refuse(got: str, accepted: str) -> SceneError:
        name = _key_text(".".join(keys)) if keys else "scene"
        return SceneError(f"{name}: got {got}; accepted: {accepted}")

    if isinstance(value, (float, str, bool)) or value is None:
        return
    if isinstance(value, int):
        if abs(value) >= 10**MAX_INT_DIGITS:
            raise refuse(_fmt(value), f"an integer of at most {MAX_INT_DIGITS} digits")
        return
    if not isinstance(value, (Mapping, list, tuple)):
        return
    if depth >= MAX_YAML_DEPTH:
        raise refuse(_fmt(value), f"lists and mappings at most {MAX_YAML_DEPTH} levels deep")
    if isinstance(value, Mapping):
        for key, item in value.items():
            if not isinstance(key, str):
                raise refuse(f"the key {_fmt(key)}", "keys that are plain names (text, no tags)")
            _check_data(item, [*keys, key], depth + 1)
    else:
        for item in value:
            _check_data(item, keys, depth + 1)
