"""The scenario loader under generated input: nothing but the documented InputError (exit 2,
naming the file) escapes, whatever the file holds.

Documents are drawn from the schema's own tables and keys (``teleop_app.scenario.SCHEMA``)
mixed with unknown ones, each value of a random TOML type (strings, integers, floats with
nan and inf, booleans, arrays, inline tables), plus raw text that may not be TOML at all.
"""

from __future__ import annotations

import json
import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from contract.errors import InputError
from teleop_app.scenario import SCHEMA, Scenario, load_scenario

SETTINGS = settings(max_examples=150, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])
NAMES = st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12)


def toml(value) -> str:
    """``value`` as a TOML value (inline tables for dicts)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") \
            if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(toml(v) for v in value) + "]"
    return "{" + ", ".join(f"{k} = {toml(v)}" for k, v in value.items()) + "}"


scalars = st.one_of(st.booleans(), st.integers(-10**6, 10**6),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20),
                    st.sampled_from(["tanks", "tdpa", "off", "dlr_hit_ii", "soft_pinch",
                                     "ipc", "object_stiffness", "squeeze", ""]))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(NAMES, inner, max_size=3)), max_leaves=8)


@st.composite
def documents(draw) -> str:
    tables = draw(st.lists(st.one_of(st.sampled_from(sorted(SCHEMA)), NAMES), min_size=1,
                           max_size=5, unique=True))
    lines = []
    for table in tables:
        known = sorted(SCHEMA.get(table, {}))
        keys = draw(st.lists(st.one_of(st.sampled_from(known), NAMES) if known else NAMES,
                             max_size=6, unique=True))
        lines.append(f"[{table}]")
        lines += [f"{key} = {toml(draw(values))}" for key in keys]
    return "\n".join(lines) + "\n"


def _load(tmp_path, text: str) -> None:
    path = tmp_path / "fuzz.toml"
    path.write_text(text, encoding="utf-8")
    try:
        assert isinstance(load_scenario(path), Scenario)
    except InputError as exc:
        assert str(path) in str(exc)


@SETTINGS
@given(text=documents())
def test_generated_documents_load_or_name_the_file(tmp_path, text):
    _load(tmp_path, text)


@SETTINGS
@given(text=st.text(max_size=200))
def test_arbitrary_text_loads_or_names_the_file(tmp_path, text):
    _load(tmp_path, text)
