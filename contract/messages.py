"""Typed, versioned messages: the only things that cross between nodes.

Every message carries ``seq`` (per-stream sequence number) and ``stamp`` (sender time, s),
both filled in by the runtime when it publishes. On the wire a message is one JSON object
``{"type": ..., "v": SCHEMA_VERSION, "seq": ..., "stamp": ..., <fields>}``; the same JSON is
what the MCAP recording stores. Vectors are lists of floats, SI units, frame in the name.
:func:`decode` checks every field against its declared type and size and refuses an unknown
field; a field added to a message later gets a default and is not in the class's
``REQUIRED``, so an older recording without it still decodes. The Zenoh bus also refuses a
message whose type is not its stream's (``contract.streams``).

Master <-> slave messages are object-level only (telemanipulation §III): the master virtual
object (o_m, orientation, d_m) one way; the object wrench w_s, internal-force magnitude and
contact count the other; both carry the passivity layer's energy packet.

Messages are plain (not slotted) dataclasses: orjson writes a dataclass from its
``__dict__`` about 4x faster than a slotted one (0.24 against 1.16 µs for a ForceCommand
in a batch), the same bytes. So no code may set an attribute that is not a field on a
message: it would go out with it.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import orjson

from contract.errors import DecodeError

SCHEMA_VERSION = 1


_REGISTRY: dict[str, type[Message]] = {}


@dataclass
class Message:
    """Base of every message: sequence number and sender timestamp."""

    TYPE: ClassVar[str] = "message"
    #: fields a payload must carry to decode (besides ``seq`` and ``stamp``); fields added
    #: to a message later are not required, so older recordings still decode
    REQUIRED: ClassVar[tuple[str, ...]] = ()
    seq: int = 0
    stamp: float = 0.0

    #: ``{"type":"<TYPE>","v":<SCHEMA_VERSION>,``: what :meth:`encode` puts before the fields
    HEAD: ClassVar[bytes]

    def __init_subclass__(cls) -> None:
        cls.HEAD = _head(cls.TYPE)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"type": self.TYPE, "v": SCHEMA_VERSION}
        for name in _field_names(type(self)):
            d[name] = getattr(self, name)
        return d

    def encode(self) -> bytes:
        """JSON bytes; raises ValueError on NaN/inf so a non-finite value never goes out.

        The :attr:`HEAD` and :meth:`encode_fields` without its ``{``: no dict is built.
        """
        data = self.encode_fields()
        if b"null" in data:  # orjson writes NaN/inf as null: let the strict encoder raise
            _STRICT_ENCODER.encode(self.to_dict())
        return self.HEAD + data[1:]

    def encode_fields(self) -> bytes:
        """The fields alone as one JSON object (orjson writes the dataclass, fields in order).

        Unchecked: NaN/inf come out as ``null`` (see :func:`refuse_null`).
        """
        return _dumps(self, default=_float_subclass, option=_OPTIONS)

    @classmethod
    def json_schema(cls) -> dict[str, Any]:
        """A JSON schema for MCAP channels (types of the fields, loosely)."""
        props: dict[str, Any] = {"type": {"const": cls.TYPE}, "v": {"type": "integer"}}
        for f in dataclasses.fields(cls):
            props[f.name] = _schema_of(f.type)
        return {"title": cls.TYPE, "type": "object", "properties": props}


def _schema_of(annotation: Any) -> dict[str, Any]:
    text = str(annotation)
    if text.startswith("list"):
        return {"type": "array"}
    if text.startswith("dict"):
        return {"type": "object"}
    return {
        "int": {"type": "integer"},
        "float": {"type": "number"},
        "bool": {"type": "boolean"},
        "str": {"type": "string"},
    }.get(text, {})


_STRICT_ENCODER = json.JSONEncoder(allow_nan=False)


def _float_subclass(obj: object) -> float:
    """orjson's fallback: accept what json accepts (float subclasses such as numpy.float64)."""
    if isinstance(obj, float):
        return float(obj)
    raise TypeError(f"Object of type {type(obj).__name__} is not JSON serializable")


def encode_fields_of(msgs: Sequence[Message]) -> bytes:
    """One JSON array of the messages' :meth:`~Message.encode_fields` objects, unchecked: one
    orjson call for a batch (the recording writer parses it back; see record_writer)."""
    return _dumps(msgs, default=_float_subclass, option=_OPTIONS)


def refuse_null(payload: bytes) -> None:
    """ValueError if a JSON payload holds a ``null`` (a NaN/inf that :meth:`encode_fields` let
    through: no message field may be null); ``null`` inside a string is fine."""
    if b"null" in payload and _holds_none(orjson.loads(payload)):
        raise ValueError("Out of range float values are not JSON compliant")


def _holds_none(value: Any) -> bool:
    if value is None:
        return True
    if isinstance(value, dict):
        value = value.values()
    elif not isinstance(value, list):
        return False
    return any(_holds_none(v) for v in value)


def _head(type_name: str) -> bytes:
    return orjson.dumps({"type": type_name, "v": SCHEMA_VERSION})[:-1] + b","


Message.HEAD = _head(Message.TYPE)
_dumps = orjson.dumps
_OPTIONS = orjson.OPT_NON_STR_KEYS


@functools.cache
def _field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


#: Largest payload decoded, bytes (a full SlaveTelemetry of five fingers is under 2 KiB).
MAX_PAYLOAD = 64 * 1024
#: Longest variable-length list (joint vectors of five fingers) and largest dict of a message.
MAX_ITEMS = 64
MAX_STR = 512

Check = Callable[[Any], Any]
_FLOAT_ONLY = {float}


def _number(v: Any) -> float:
    if type(v) is float:
        return v
    if type(v) is int:
        return float(v)
    raise DecodeError(f"{v!r:.40} is not a number")


def _integer(v: Any) -> int:
    if type(v) is int:
        return v
    raise DecodeError(f"{v!r:.40} is not an integer")


def _boolean(v: Any) -> bool:
    if type(v) is bool:
        return v
    raise DecodeError(f"{v!r:.40} is not true or false")


def _string(v: Any) -> str:
    if type(v) is str and len(v) <= MAX_STR:
        return v
    raise DecodeError(f"{v!r:.40} is not a string of at most {MAX_STR} characters")


def _numbers(n: int | None) -> Check:
    def check(v: Any) -> list[float]:
        if type(v) is not list or (len(v) != n if n is not None else len(v) > MAX_ITEMS):
            size = f"{n}" if n is not None else f"at most {MAX_ITEMS}"
            raise DecodeError(f"{v!r:.40} is not a list of {size} numbers")
        if not v or set(map(type, v)) == _FLOAT_ONLY:  # what the product itself sends
            return v
        return [_number(x) for x in v]
    return check


def _mapping(value: Check) -> Check:
    def check(v: Any) -> dict[str, Any]:
        if type(v) is not dict or len(v) > MAX_ITEMS:
            raise DecodeError(f"{v!r:.40} is not an object of at most {MAX_ITEMS} entries")
        return {_string(k): value(x) for k, x in v.items()}
    return check


def _check_of(f: dataclasses.Field) -> Check:
    """The validator of one field, from its annotation (and, for a vector, its default's
    length: ``_vec(3)`` fields take exactly 3 numbers)."""
    text = str(f.type)
    scalar = {"float": _number, "int": _integer, "bool": _boolean, "str": _string}
    if text in scalar:
        return scalar[text]
    if text == "list[float]":
        n = len(f.default_factory()) if f.default_factory is not dataclasses.MISSING else 0
        return _numbers(n or None)
    if text == "dict[str, float]":
        return _mapping(_number)
    if text == "dict[str, int]":
        return _mapping(_integer)
    if text == "dict[str, str]":
        return _mapping(_string)
    if text == "dict[str, list[float]]":
        return _mapping(_numbers(None))
    raise TypeError(f"no wire check for a field of type {text}")


@functools.cache
def _checks(cls: type[Message]) -> tuple[dict[str, Check], frozenset[str]]:
    """Per field its validator, and the fields a payload must carry (``seq``, ``stamp`` and
    the class's :attr:`Message.REQUIRED`)."""
    checks = {f.name: _check_of(f) for f in dataclasses.fields(cls)}
    return checks, frozenset(("seq", "stamp", *cls.REQUIRED))


def decode(payload: bytes | str) -> Message:
    """Decode one JSON payload into its message class; DecodeError when it is not valid.

    Every field is checked against its declared type (numbers, integers, booleans, strings,
    fixed-length vectors, bounded lists and string-keyed objects), the payload's size
    against :data:`MAX_PAYLOAD`, and the fields the class requires must be present; a field
    missing from an older payload that the class does not require takes its default.
    orjson refuses NaN/Infinity literals and numbers that overflow to inf (``1e999``), so a
    decoded message never holds a non-finite value.
    """
    if len(payload) > MAX_PAYLOAD:
        raise DecodeError(f"payload of {len(payload)} bytes (at most {MAX_PAYLOAD})",
                          "too large")
    try:
        d = orjson.loads(payload)
    except orjson.JSONDecodeError as exc:
        kind = "non-finite value" if "infinity" in str(exc) else "not JSON"
        raise DecodeError(f"{kind}: {exc}", kind) from exc
    if type(d) is not dict:
        raise DecodeError("not a JSON object")
    type_name = d.pop("type", None)
    cls = _REGISTRY.get(type_name) if type(type_name) is str else None
    if cls is None:
        raise DecodeError("unknown message type")
    if d.pop("v", None) != SCHEMA_VERSION:
        raise DecodeError(f"schema version is not {SCHEMA_VERSION}")
    checks, required = _checks(cls)
    present = 0
    for name, value in d.items():
        check = checks.get(name)
        if check is None:
            raise DecodeError(f"{cls.TYPE}: unknown field {name!r:.40}",
                              f"{cls.TYPE}: unknown field")
        if type(value) is not float or check is not _number:  # floats pass as they are
            try:
                d[name] = check(value)
            except DecodeError as exc:
                raise DecodeError(f"{cls.TYPE}.{name}: {exc}",
                                  f"{cls.TYPE}.{name}: wrong type or size") from None
        present += name in required
    if present != len(required):
        raise DecodeError(f"{cls.TYPE} lacks {sorted(required - d.keys())}",
                          f"{cls.TYPE}: a required field missing")
    if d["seq"] < 0:
        raise DecodeError(f"{cls.TYPE}: seq {d['seq']} is negative", f"{cls.TYPE}: negative seq")
    return cls(**d)


def message_types() -> dict[str, type[Message]]:
    """All registered message classes by type name."""
    return dict(_REGISTRY)


def register(cls: type[Message]) -> type[Message]:
    """Class decorator: make a message type decodable by its TYPE name."""
    _REGISTRY[cls.TYPE] = cls
    return cls


def _vec(n: int) -> Any:
    return field(default_factory=lambda: [0.0] * n)


# --- device <-> master station (f_m, default 1 kHz) -------------------------------------


@register
@dataclass
class DeviceState(Message):
    """One Omega.3 as its driver reports it, in the master frame {N_m}."""

    TYPE: ClassVar[str] = "device_state"
    REQUIRED = ("p_Nm", "v_Nm", "f_Nm", "force_enabled", "status")
    p_Nm: list[float] = _vec(3)  # effector position, m (quantised like the driver)
    v_Nm: list[float] = _vec(3)  # estimated velocity, m/s
    f_Nm: list[float] = _vec(3)  # force actually applied on the operator's finger, N
    force_enabled: bool = False
    status: str = "ok"  # "ok", "brake", "watchdog", "velocity_trip"
    operator_target_Nm: list[float] = _vec(3)  # the scripted operator's trace point, m


@register
@dataclass
class ForceCommand(Message):
    """Force the master station asks a device to render on the operator, N, {N_m}."""

    TYPE: ClassVar[str] = "force_cmd"
    REQUIRED = ("f_Nm", "enable")
    f_Nm: list[float] = _vec(3)
    enable: bool = True


# --- master station <-> slave (f_s, default 200 Hz), object level only ------------------


@register
@dataclass
class ObjectCommand(Message):
    """Master virtual object, averaged over the master cycles since the last send (§IV)."""

    TYPE: ClassVar[str] = "object_cmd"
    REQUIRED = ("o_m", "rotvec_m", "d_m", "energy_j")
    o_m: list[float] = _vec(3)  # virtual-object centre in {N_m}, m
    rotvec_m: list[float] = _vec(3)  # orientation of {B_m} in {N_m} as a rotation vector, rad
    d_m: float = 0.0  # opening ||p2 - p1||, m
    energy_j: float = 0.0  # passivity energy packet sent with this message, J
    energy_total_j: float = 0.0  # tanks: energy sent on this stream so far, this packet included


@register
@dataclass
class ObjectFeedback(Message):
    """Object-level feedback from the slave (backward mapping, telemanipulation eq. 12)."""

    TYPE: ClassVar[str] = "object_feedback"
    REQUIRED = ("w_s", "internal_force", "n_contacts", "energy_j", "scale_factor")
    w_s: list[float] = _vec(6)  # estimated object wrench [f; m] about o_s in {N_s}
    internal_force: float = 0.0  # ||(I - G_s# G_s) lambda_s||, N
    n_contacts: int = 0
    energy_j: float = 0.0  # passivity energy packet, J
    scale_factor: float = 1.0  # s_f of eq. 10 (computed once at the start)
    energy_total_j: float = 0.0  # tanks: energy sent on this stream so far, this packet included
    # the master's wall box from the slave's grasp (mapping/workspace.py), absolute in {N_m},
    # m; empty = no box yet (the master keeps its configured default)
    walls_lower_Nm: list[float] = field(default_factory=list)
    walls_upper_Nm: list[float] = field(default_factory=list)


# --- telemetry (recorded and plotted) ---------------------------------------------------


@register
@dataclass
class MasterTelemetry(Message):
    TYPE: ClassVar[str] = "master_telemetry"
    REQUIRED = ("p_Nm_thumb", "p_Nm_index", "f_Nm_thumb", "f_Nm_index", "o_m", "d_m")
    p_Nm_thumb: list[float] = _vec(3)
    p_Nm_index: list[float] = _vec(3)
    f_Nm_thumb: list[float] = _vec(3)  # force commanded to the thumb device, N
    f_Nm_index: list[float] = _vec(3)
    o_m: list[float] = _vec(3)
    o_m_Ns: list[float] = _vec(3)  # o_m rotated into the slave palm frame {N_s}: R_Ns_Nm o_m
    d_m: float = 0.0
    feedback_fresh: bool = False
    fade: float = 1.0  # 1 = full force, 0 = faded out after a fault
    passivity: dict[str, float] = field(default_factory=dict)
    walls_lower_Nm: list[float] = field(default_factory=list)  # the wall box in use, {N_m}, m
    walls_upper_Nm: list[float] = field(default_factory=list)  # (empty in older recordings)


@register
@dataclass
class SlaveTelemetry(Message):
    TYPE: ClassVar[str] = "slave_telemetry"
    REQUIRED = ("palm_T_object", "o_s", "internal_force")
    palm_T_object: list[float] = _vec(7)  # true object pose [x y z qw qx qy qz] in {N_s}
    o_s: list[float] = _vec(3)  # slave virtual-object centre (mean of contacts), m
    internal_force: float = 0.0
    contact_force_true: dict[str, list[float]] = field(default_factory=dict)  # finger -> N
    contact_force_est: dict[str, list[float]] = field(default_factory=dict)  # finger -> N
    q: list[float] = field(default_factory=list)
    q_ref: list[float] = field(default_factory=list)
    phase: str = "hold"  # "pregrasp", "closing", "lifting", "hold", "teleop"
    passivity: dict[str, float] = field(default_factory=dict)


@register
@dataclass
class LoopStats(Message):
    """Rate-loop statistics of one node over the last reporting window."""

    TYPE: ClassVar[str] = "loop_stats"
    REQUIRED = ("node", "rate_hz", "cycles")
    node: str = ""
    rate_hz: float = 0.0
    cycles: int = 0
    overruns: int = 0
    period_err_p50_ms: float = 0.0
    period_err_p99_ms: float = 0.0
    period_err_max_ms: float = 0.0
    late_share: float = 0.0  # cycles later than 1 ms / cycles
    latency_p50_ms: float = 0.0
    latency_p99_ms: float = 0.0
    dropped_decode: int = 0
    period_err_p999_ms: float = 0.0
    e2e_latency_p50_ms: float = 0.0  # device sample -> the force it causes at that device
    e2e_latency_p99_ms: float = 0.0
    faults: dict[str, str] = field(default_factory=dict)  # stale input key -> reason
    stale_inputs: int = 0  # input-cycles passed as None for staleness (faulted or not)
    duplicates: int = 0  # input messages whose seq was already held (dropped)
    reordered: int = 0  # input messages older than the one held (dropped)
    gaps: int = 0  # input messages never seen (seq gaps: lost on the way)
    #: payloads refused on arrival, "<stream>: <reason>" -> count (DecodeError.reason)
    rejected: dict[str, int] = field(default_factory=dict)
    resyncs: int = 0  # input streams followed to a restarted (older seq, newer stamp) numbering
