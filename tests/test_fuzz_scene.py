"""Property-based fuzzing of the scene loader (issue 9): whatever the input, a scene or one line.

Three families of input, each through the public loader (``load_scene`` or
``validate_scene``, then ``derive``):

(a) a built-in scene with one schema key set to an arbitrary JSON-like value
    (floats with their extremes, NaN, infinities and subnormals; huge
    integers; strings; lists; nested mappings);
(b) scene files of random YAML shapes built from fragments (anchors, aliases,
    tags, deep nesting, duplicate keys, YAML 1.1 scalars, directives,
    control characters);
(c) ``--set`` strings: schema keys (or not) with random YAML-ish values.

The property: the call returns a scene whose derived numbers are finite, or
raises :class:`SceneError` whose message is one line, at most
``MAX_MESSAGE`` characters, of the form ``KEY: got ...`` with KEY a key name
(a dotted schema key, ``scene ...`` or ``--set ...``); never another
exception; each example within ``EXAMPLE_BOUND_S``. Budget: the hypothesis
profile (tests/conftest.py: ``ci`` 60 examples each, ``long`` 3000 via
benchmarks/fuzz.py).
"""

from __future__ import annotations

import math
import re
import time
import typing
from pathlib import Path

import pytest
import yaml
from hypothesis import event, given
from hypothesis import strategies as st
from pydantic import BaseModel

from workflow.scene.derived import Derived, derive
from workflow.errors import SceneError
from workflow.scene import Scene, builtin_scenes, load_scene, validate_scene

pytestmark = pytest.mark.fuzz

MAX_MESSAGE = 1000  # characters: key (<= 100) + value (<= 100) + accepted text, with room
EXAMPLE_BOUND_S = 2.0  # the issue-9 bound for `entrain check`, in CPU s of this process (time.process_time:
# other programs loading the machine do not count); a bound on runaway work, not a benchmark
BASES = ("fixed-sphere-re20", "moving-sphere", "tencate-e4")

# KEY of "KEY: got ...": "scene [PATH]", "--set [KEY]" or a dotted key (schema keys, or the
# user's own unknown one, quoted when odd: 'a b'), each part cut to 100 characters.
_KEY = re.compile(r"(?:scene|--set)(?: .{1,110})?|[A-Za-z_'\"<][^\n]{0,110}")


def _models(annotation: typing.Any) -> list[type[BaseModel]]:
    """The pydantic models an annotation may hold (through Optional, Union, Annotated)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models(arg)]


def _schema_keys() -> list[str]:
    keys: list[str] = []

    def walk(models: list[type[BaseModel]], prefix: list[str]) -> None:
        for model in models:
            for name, info in model.model_fields.items():
                key = [*prefix, name]
                keys.append(".".join(key))
                walk(_models(info.annotation), key)

    walk([Scene], [])
    return sorted(set(keys))


SCHEMA_KEYS = _schema_keys()


def _base(name: str) -> dict:
    """A built-in scene as plain data, every default filled in (``motion`` left out under a DEM)."""
    return yaml.safe_load(load_scene(name).to_yaml())


def _set(raw: dict, dotted: str, value: typing.Any) -> dict:
    node = raw
    parts = dotted.split(".")
    for part in parts[:-1]:
        if not isinstance(node.get(part), dict):
            node[part] = {}
        node = node[part]
    node[parts[-1]] = value
    return raw


def _finite(derived: Derived) -> None:
    numbers = [
        derived.velocity_scale, derived.reynolds, derived.cell_size, derived.time_step,
        derived.courant, derived.estimated_cost_s, derived.estimated_memory_bytes,
        derived.viscous_number, *derived.refined_box[0], *derived.refined_box[1],
    ]
    assert all(math.isfinite(x) for x in numbers), numbers
    assert derived.cells >= 1 and derived.steps >= 1
    assert derived.time_step > 0 and derived.cell_size > 0


def scene_or_one_line(load: typing.Callable[[], Scene]) -> str | None:
    """Run ``load`` and ``derive``; check the property; the message if refused."""
    started = time.process_time()
    try:
        _finite(derive(load()))
        message = None
    except SceneError as error:
        message = str(error)
        assert len(message.splitlines()) == 1 and "\n" not in message, repr(message)
        assert len(message) <= MAX_MESSAGE, message
        key, got, _ = message.partition(": got ")
        assert got, message
        assert _KEY.fullmatch(key), message
        assert "; accepted: " in message, message
    elapsed = time.process_time() - started
    assert elapsed < EXAMPLE_BOUND_S, f"{elapsed:.2f} s"
    event("accepted" if message is None else "refused")  # counts in --hypothesis-show-statistics
    return message


# --------------------------------------------------------------------------- values

EXTREME_FLOATS = [
    0.0, -0.0, 5e-324, -5e-324, 1e-308, 2.2250738585072014e-308, 1e308, -1e308,
    1.7976931348623157e308, math.inf, -math.inf, math.nan, 1e-12, 1e12, 0.5, 1.0, 6.0,
]
floats = st.one_of(st.floats(), st.sampled_from(EXTREME_FLOATS))
small_integers = st.one_of(
    st.integers(min_value=-(10**40), max_value=10**40),
    st.sampled_from([0, 1, -1, 6, 2**31, 2**63, 10**30]),
)
# huge integers, built by a function: hypothesis cannot repr a 5000-digit literal
huge_integers = st.tuples(st.sampled_from([1, -1]), st.sampled_from([31, 300, 5000])).map(
    lambda sign_digits: sign_digits[0] * 10 ** sign_digits[1]
)
words = st.sampled_from(
    ["auto", "fixed", "constant", "sine", "table", "yade", "prescribed", "hertz", "linear",
     "roma3", "peskin4", "socket", "file", "tcp", "unix", "1:30", "0x10", "yes", "off", ""]
)


def _json_values(integers: st.SearchStrategy) -> st.SearchStrategy:
    scalars = st.one_of(st.none(), st.booleans(), floats, integers, st.text(max_size=40), words)
    vectors = st.lists(floats, min_size=3, max_size=3)
    rows = st.lists(st.lists(floats, min_size=4, max_size=4), min_size=0, max_size=8)
    return st.recursive(
        st.one_of(scalars, vectors, rows),
        lambda children: st.one_of(
            st.lists(children, max_size=5),
            st.dictionaries(st.one_of(st.text(max_size=8), st.sampled_from(SCHEMA_KEYS)), children, max_size=4),
        ),
        max_leaves=20,
    )


json_values = _json_values(st.one_of(small_integers, huge_integers))


@given(base=st.sampled_from(BASES), key=st.sampled_from(SCHEMA_KEYS), value=json_values)
def test_any_value_at_any_key_gives_a_scene_or_one_line(base, key, value):
    raw = _set(_base(base), key, value)
    scene_or_one_line(lambda: validate_scene(raw))


# --------------------------------------------------------------------------- YAML shapes

FRAGMENTS = [
    "&a 1", "*a", "&r [1, *r]", "!!float abc", "!!int 1e3", "!!binary aGk=", "!!python/object:os.system x",
    "!custom x", "!!str 5", "[" * 40 + "]" * 40, "{a: {b: {c: {d: 1}}}}", "1:30", "0x10", "0o17", "1_000",
    "yes", "no", "on", "off", "~", "null", ".inf", "-.inf", ".nan", "1e999", "-0", "010", "+12",
    "9" * 5000, "'" + "x" * 300 + "'", '"a\\nb"', '"\\u2028"', "|\n  two\n  lines", ">\n  folded",
    "[1, 2, 3]", "[1e308, 1e308, 1e308]", "{}", "[]", "''", "? [a, b]\n: 1", "\t1", '"\\x00"',
]
TOP_KEYS = ["name", "description", "domain", "fluid", "particles", "mesh", "run", "extra", "1", "<<"]


@st.composite
def yaml_texts(draw):
    base = Path(builtin_scenes()[draw(st.sampled_from(BASES))]).read_text(encoding="utf-8")
    lines = base.splitlines()
    for _ in range(draw(st.integers(min_value=1, max_value=4))):
        fragment = draw(st.sampled_from(FRAGMENTS))
        how = draw(st.sampled_from(["append", "replace", "nest", "directive"]))
        if how == "append":
            lines.append(f"{draw(st.sampled_from(TOP_KEYS))}: {fragment}")
        elif how == "replace":
            index = draw(st.integers(min_value=0, max_value=len(lines) - 1))
            head = lines[index].partition(":")[0]
            lines[index] = f"{head}: {fragment}" if head.strip() else fragment
        elif how == "nest":
            depth = draw(st.integers(min_value=1, max_value=40))
            lines.append("deep:" + "".join(f"\n{' ' * (i + 1)}k{i}:" for i in range(depth)) + f" {fragment}")
        else:
            lines.insert(0, draw(st.sampled_from(["%YAML 1.1\n---", "%TAG !e! tag:example.com,2000:\n---", "---", "..."])))
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz-scenes")


@given(text=yaml_texts())
def test_any_yaml_shape_gives_a_scene_or_one_line(scene_dir, text):
    path = scene_dir / "scene.yaml"
    path.write_text(text, encoding="utf-8")
    scene_or_one_line(lambda: load_scene(path))


# --------------------------------------------------------------------------- --set strings

set_keys = st.one_of(st.sampled_from(SCHEMA_KEYS), st.text(max_size=30))
set_values = st.one_of(
    st.sampled_from(FRAGMENTS),
    st.text(max_size=60),
    floats.map(repr),
    st.floats(min_value=1e-3, max_value=1.0).map(repr),  # often valid: the accepted path too
    small_integers.map(str),
    st.sampled_from([31, 300, 5000]).map(lambda digits: "9" * digits),
    _json_values(small_integers).map(lambda v: yaml.safe_dump(v, default_flow_style=True, width=10**9).strip()),
)


@given(base=st.sampled_from(BASES), key=set_keys, value=set_values, equals=st.booleans())
def test_any_set_string_gives_a_scene_or_one_line(base, key, value, equals):
    override = f"{key}={value}" if equals else f"{key}{value}"
    scene_or_one_line(lambda: load_scene(base, [override]))
