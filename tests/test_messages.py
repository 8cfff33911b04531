"""The wire contract: every message decodes back to itself, and nothing else decodes.

Generated payloads (hypothesis) of every registered type, then corrupted one field at a time:
a decode either returns a message whose fields have their declared types and sizes, or
raises DecodeError — never anything else, whatever the bytes.
"""

from __future__ import annotations

import dataclasses
import math

import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from contract.envelope import envelope_of
from contract.errors import DecodeError
from contract.messages import MAX_ITEMS, MAX_PAYLOAD, Message, decode, message_types
from contract.streams import BY_KEY, STREAMS

TYPES = sorted(message_types().values(), key=lambda c: c.TYPE)
FLOATS = st.floats(allow_nan=False, allow_infinity=False, width=64)
NAMES = st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12)


def _value(f: dataclasses.Field) -> st.SearchStrategy:
    text = str(f.type)
    if text == "float":
        return FLOATS
    if text == "int":
        return st.integers(0, 2**40) if f.name == "seq" else st.integers(-(2**40), 2**40)
    if text == "bool":
        return st.booleans()
    if text == "str":
        return st.text(max_size=40)
    if text == "list[float]":
        n = len(f.default_factory())
        return st.lists(FLOATS, min_size=n, max_size=n) if n else st.lists(FLOATS, max_size=8)
    if text == "dict[str, float]":
        return st.dictionaries(NAMES, FLOATS, max_size=4)
    if text == "dict[str, str]":
        return st.dictionaries(NAMES, st.text(max_size=20), max_size=4)
    if text == "dict[str, int]":
        return st.dictionaries(NAMES, st.integers(0, 2**40), max_size=4)
    if text == "dict[str, list[float]]":
        return st.dictionaries(NAMES, st.lists(FLOATS, min_size=3, max_size=3), max_size=5)
    raise AssertionError(f"no strategy for {text}")


@st.composite
def messages(draw: st.DrawFn) -> Message:
    cls = draw(st.sampled_from(TYPES))
    return cls(**{f.name: draw(_value(f)) for f in dataclasses.fields(cls)})


#: values of the wrong type for any field (a number for a string, a string for a number, …)
WRONG = st.one_of(st.just("a"), st.just("NaN"), st.none(), st.just([]), st.just({}),
                  st.just(["a", "b", "c"]), st.just(True), st.just([1.0] * 10**4),
                  st.just({"k": "v"}), st.just([[1.0]]))


def _wrong_for(f: dataclasses.Field, value: object) -> bool:
    """Whether ``value`` is really of the wrong kind for ``f`` (True is not a number, an
    empty list is a valid variable-length vector, …)."""
    text = str(f.type)
    if text == "bool":
        return type(value) is not bool
    if text in ("float", "int"):
        return type(value) is not (int if text == "int" else float) and not (
            text == "float" and type(value) is int)
    if text == "str":
        return type(value) is not str
    if text == "list[float]":
        n = len(f.default_factory())
        ok = (type(value) is list and all(type(x) in (int, float) for x in value)
              and (len(value) == n if n else len(value) <= MAX_ITEMS))
        return not ok
    if text.startswith("dict"):
        if type(value) is not dict or len(value) > MAX_ITEMS:
            return True
        item = {"dict[str, float]": "float", "dict[str, str]": "str", "dict[str, int]": "int",
                "dict[str, list[float]]": "list[float]"}[text]
        inner = dataclasses.field(default_factory=list)
        inner.type, inner.name = item, f.name
        return any(type(k) is not str or _wrong_for(inner, x) for k, x in value.items())
    raise AssertionError(text)


@settings(max_examples=300, deadline=None)
@given(messages())
def test_every_message_decodes_back_to_itself(msg):
    assert decode(msg.encode()) == msg


@settings(max_examples=300, deadline=None)
@given(messages(), st.data())
def test_a_field_of_the_wrong_type_or_size_is_refused(msg, data):
    f = data.draw(st.sampled_from(dataclasses.fields(msg)))
    bad = data.draw(WRONG.filter(lambda v: _wrong_for(f, v)))
    payload = orjson.loads(msg.encode())
    payload[f.name] = bad
    with pytest.raises(DecodeError, match=rf"\.{f.name}: "):
        decode(orjson.dumps(payload))


@settings(max_examples=200, deadline=None)
@given(messages(), st.data())
def test_a_payload_without_a_required_field_is_refused(msg, data):
    required = ("seq", "stamp", *type(msg).REQUIRED)
    name = data.draw(st.sampled_from(required))
    payload = orjson.loads(msg.encode())
    del payload[name]
    with pytest.raises(DecodeError, match="lacks"):
        decode(orjson.dumps(payload))


INTS = st.integers(-(2**63), 2**63 - 1)
JSON = st.recursive(st.none() | st.booleans() | FLOATS | INTS | st.text(max_size=8),
                    lambda kids: st.lists(kids, max_size=4)
                    | st.dictionaries(st.text(max_size=8), kids, max_size=4), max_leaves=20)


@settings(max_examples=400, deadline=None)
@given(st.sampled_from([c.TYPE for c in TYPES]), st.dictionaries(
    st.sampled_from(["seq", "stamp", "o_m", "f_Nm", "node", "faults", "w_s", "q", "x"]), JSON))
def test_any_json_either_decodes_to_typed_fields_or_is_a_decode_error(type_name, fields):
    payload = orjson.dumps({"type": type_name, "v": 1, **fields})
    try:
        msg = decode(payload)
    except DecodeError:
        return
    for f in dataclasses.fields(msg):
        assert not _wrong_for(f, getattr(msg, f.name)), (f.name, getattr(msg, f.name))


def test_the_attacks_seen_on_the_wire_are_refused():
    good = orjson.loads(message_types()["force_cmd"](seq=5, stamp=0.1).encode())
    for change in ({"f_Nm": ["a", "b", "c"]}, {"f_Nm": "NaN"}, {"seq": "x"}, {"stamp": "x"},
                   {"seq": -1}, {"f_Nm": [0.0] * 10**6}, {"enable": 1}):
        with pytest.raises(DecodeError):
            decode(orjson.dumps({**good, **change}))
    with pytest.raises(DecodeError, match="lacks"):
        decode(b'{"type":"object_cmd","v":1}')
    with pytest.raises(DecodeError):  # beyond 64 bits
        decode(b'{"type":"force_cmd","v":1,"seq":123456789012345678901234567890,"stamp":0}')
    with pytest.raises(DecodeError, match="bytes"):
        decode(b" " * (MAX_PAYLOAD + 1))
    faults = orjson.loads(message_types()["loop_stats"](node="slave", rate_hz=1.0).encode())
    with pytest.raises(DecodeError, match="faults"):
        decode(orjson.dumps({**faults, "faults": "boom"}))


def test_every_stream_names_a_registered_type_and_each_key_once():
    assert len(BY_KEY) == len(STREAMS)
    registered = set(message_types().values())
    assert all(s.type in registered for s in STREAMS)


# --- the envelope a recorder reads without decoding (contract.envelope) -------------------


@settings(max_examples=300, deadline=None)
@given(messages())
def test_the_envelope_of_every_encoded_message_is_its_seq_and_stamp(msg):
    assert envelope_of(msg.encode(), type(msg)) == (msg.seq, msg.stamp)
    other = next(c for c in TYPES if c is not type(msg))
    with pytest.raises(DecodeError, match=f"not a payload of type {other.TYPE}"):
        envelope_of(msg.encode(), other)


@settings(max_examples=400, deadline=None)
@given(messages(), st.binary(max_size=24), st.integers(0, 400), st.integers(0, 24))
def test_a_spliced_payload_gives_a_sane_envelope_or_a_decode_error(msg, junk, at, cut):
    payload = msg.encode()
    spliced = payload[:at] + junk + payload[at + cut:]
    try:
        seq, stamp = envelope_of(spliced, type(msg))
    except DecodeError:
        return
    assert seq >= 0 and math.isfinite(stamp)


def test_the_envelope_refuses_what_would_break_a_recording():
    cls = message_types()["force_cmd"]
    good = cls(seq=5, stamp=0.1).encode()
    assert envelope_of(good, cls) == (5, 0.1)
    head = cls.HEAD + b'"seq":'
    for bad, reason in [
        (head + b'5,"stamp":nan,"f_Nm":[0.0,0.0,0.0]}', "non-finite stamp"),
        (head + b'5,"stamp":1e999,"f_Nm":[0.0,0.0,0.0]}', "non-finite stamp"),
        (head + b'-1,"stamp":0.1,"f_Nm":[0.0,0.0,0.0]}', "negative seq"),
        (head + b'"x","stamp":0.1}', "no readable seq and stamp"),
        (head + b'5,"f_Nm":[0.0,0.0,0.0],"stamp":0.1}', "no readable seq and stamp"),
        (head + b'5,"stamp":0.1,"f_Nm":[null,0.0,0.0]}', "null"),
        (head + b'5,"stamp":0.1,"f_Nm":[0.0,0.0,0.0]', "not a payload of type force_cmd"),
        (good + b" " * MAX_PAYLOAD, "bytes"),
    ]:
        with pytest.raises(DecodeError, match=reason):
            envelope_of(bad, cls)
