"""Scenario files: one TOML file per run, whose keys are the parts' own config fields.

Each table is served by config dataclasses (:data:`TABLES`). A field declared with
``param(..., key=...)`` (``teleop_app/params.py``) is a key of its table: the key's type is the
field's type hint, its default, unit, range, choices and help are the field's. :data:`SCHEMA`,
the validation, ``--set table.key=value`` overrides and the key table of docs/scenarios.md
(:func:`schema_markdown`) are all derived from those declarations, and the validated values
are the constructor arguments of the parts' configs (``teleop_app/configs.py``). Any problem
raises :class:`InputError` naming the file, the key and the reason, e.g.
``scenarios/hold.toml: network.loss: 1.5 must be <= 1``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar

from contract.errors import InputError
from contract.params import Param, ParamError, check_params, key_name, param, params
from devices.config import MasterConfig, OperatorConfig, WallsConfig
from passivity.config import MODES as PASSIVITY_MODES
from passivity.config import PassivityConfig
from slave_hand.config import ObjectConfig, SlaveConfig
from teleop_app.configs import WIRED, WIRED_PASSIVITY_MODES, SystemConfig, system_configs
from teleop_app.expect_config import ExpectConfig
from teleop_app.impairment import NetworkConfig


@dataclass(frozen=True)
class RunConfig:
    """The ``[scenario]`` table: the run's name, length and seed."""

    LABEL: ClassVar[str] = "scenario"

    name: str = param("unnamed", key=True, help="name shown in reports and summary.json")
    duration_s: float = param(5.0, unit="s", range=(0.0, 3600.0), open="lo", key=True,
                              help="simulated/wall time of the run")
    seed: int = param(0, range=(0, None), key=True,
                      help="seed of the network impairment draws (nothing else is random)")

    def __post_init__(self) -> None:
        check_params(self)


#: table -> the config dataclasses whose keyed fields are its keys, in this order.
TABLES: Mapping[str, tuple[type, ...]] = MappingProxyType({
    "scenario": (RunConfig,),
    "slave": (SlaveConfig,),
    "object": (ObjectConfig,),
    "master": (MasterConfig, WallsConfig),
    "operator": (OperatorConfig,),
    "network": (NetworkConfig,),
    "passivity": (PassivityConfig,),
    "expect": (ExpectConfig,),
})


def passivity_modes() -> tuple[str, ...]:
    """Modes of passivity.config.MODES the nodes are built with now (teleop_app.configs)."""
    return tuple(m for m in PASSIVITY_MODES if m in WIRED_PASSIVITY_MODES)


#: Keys whose admissible values the application narrows to what is implemented now; their
#: default is checked too (a default mode that is not wired is an error, never a fallback).
IMPLEMENTED: Mapping[str, Callable[[], tuple[str, ...]]] = MappingProxyType({
    "passivity.mode": passivity_modes,
})


@dataclass(frozen=True)
class Key:
    """One scenario key: the config field it sets, with that field's type, default and Param."""

    table: str
    name: str
    owner: type  # the config dataclass
    field: str  # its field
    type: Any  # the field's type hint
    default: Any
    param: Param

    @property
    def path(self) -> str:
        """``table.key``"""
        return f"{self.table}.{self.name}"

    def allowed(self) -> tuple[str, ...] | None:
        """The choices of a string key (narrowed to what is implemented now), else None."""
        narrowed = IMPLEMENTED.get(self.path)
        return narrowed() if narrowed is not None else self.param.choices


def _keys(table: str, classes: tuple[type, ...]) -> Mapping[str, Key]:
    out: dict[str, Key] = {}
    for cls in classes:
        hints = typing.get_type_hints(cls)
        for f, p in params(cls):
            name = key_name(f, p)
            if name is None:
                continue
            if name in out:
                raise TypeError(f"scenario key {table}.{name} is declared twice")
            default = f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
            out[name] = Key(table, name, cls, f.name, hints[f.name], default, p)
    return MappingProxyType(out)


#: table -> key -> Key, derived from the keyed fields of :data:`TABLES`.
SCHEMA: Mapping[str, Mapping[str, Key]] = MappingProxyType(
    {table: _keys(table, classes) for table, classes in TABLES.items()})
_BY_FIELD: dict[tuple[type, str], Key] = {
    (k.owner, k.field): k for keys in SCHEMA.values() for k in keys.values()}
_TABLE_OF: dict[type, str] = {cls: t for t, classes in TABLES.items() for cls in classes}


class Table(Mapping[str, Any]):
    """One table as the scenario gives it (defaults filled in), read-only, with attribute access
    (``scenario.slave.fingers``): TOML-shaped values (lists, tables), JSON-serialisable."""

    def __init__(self, name: str, values: Mapping[str, Any]) -> None:
        self._name = name
        self._values = dict(values)

    def __getitem__(self, key: str) -> Any:
        return self._values[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __getattr__(self, key: str) -> Any:
        try:
            return self.__dict__["_values"][key]
        except KeyError:
            raise AttributeError(f"{self.__dict__.get('_name')}.{key}") from None

    def __repr__(self) -> str:
        return f"Table({self._name!r}, {self._values!r})"


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    ``scenario``, ``network`` and ``expect`` are their tables' own configs (one field per key);
    the parts' configs, which the other tables set (with wiring between them), are
    ``configs``. ``tables`` holds every table as given, defaults filled in (also as
    ``scenario.slave``, ``.object``, ``.master``, ``.operator``, ``.passivity``).
    """

    path: Path
    scenario: RunConfig
    network: NetworkConfig
    expect: ExpectConfig
    configs: SystemConfig
    tables: Mapping[str, Table]
    overrides: tuple[str, ...] = ()

    @property
    def slave(self) -> Table:
        return self.tables["slave"]

    @property
    def object(self) -> Table:
        return self.tables["object"]

    @property
    def master(self) -> Table:
        return self.tables["master"]

    @property
    def operator(self) -> Table:
        return self.tables["operator"]

    @property
    def passivity(self) -> Table:
        return self.tables["passivity"]

    def as_dict(self) -> dict[str, Any]:
        """Every table with every key (defaults filled in), JSON-serialisable."""
        return {name: dict(table) for name, table in self.tables.items()}


# --- loading -----------------------------------------------------------------------------


#: A scenario file larger than this is refused before it is parsed (the shipped ones are
#: about 1 kB; keyframes for minutes of motion fit in a few hundred kB)
MAX_SCENARIO_BYTES = 4 * 2**20


def load_scenario(path: str | Path, overrides: Iterable[str] = ()) -> Scenario:
    """Read, override (``table.key=value``, TOML syntax for the value) and validate a scenario."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_SCENARIO_BYTES:
            raise InputError(f"{path}: {size / 2**20:.1f} MiB, larger than the "
                             f"{MAX_SCENARIO_BYTES / 2**20:g} MiB a scenario file may be "
                             "(long operator paths go in a trace CSV: operator.trace)")
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    if not raw:
        raise InputError(f"{path}: empty: no table and no key (write at least a [scenario] "
                         "table with its name and duration_s)")
    overrides = tuple(overrides)
    for item in overrides:
        _apply_override(raw, item, path)
    values = _validate(raw, path)
    args: dict[type, dict[str, Any]] = {cls: {} for cls in _TABLE_OF}
    for table, keys in SCHEMA.items():
        for name, key in keys.items():
            args[key.owner][key.field] = values[table][name]
    try:
        run = RunConfig(**args[RunConfig])
        network = NetworkConfig(**args[NetworkConfig])
        expect = ExpectConfig(**args[ExpectConfig])
        configs = system_configs(path, args)
    except ParamError as exc:
        raise InputError(f"{path}: {_where(exc)}: {exc.reason}") from None
    except ValueError as exc:
        raise InputError(f"{path}: {exc}") from None
    _resolve_defaults(values, (run, network, expect, *configs))
    tables = MappingProxyType({table: Table(table, {k: _plain(v) for k, v in given.items()})
                               for table, given in values.items()})
    return Scenario(path, run, network, expect, configs, tables, overrides)


def _resolve_defaults(values: dict[str, dict[str, Any]], built: Iterable[Any]) -> None:
    """A key left at a None default that its part fills in (``slave.fingers``: the hand's
    fingers) shows the part's value in the tables."""
    parts: dict[type, Any] = {}
    stack = list(built)
    while stack:
        part = stack.pop()
        if dataclasses.is_dataclass(part) and not isinstance(part, type):
            parts.setdefault(type(part), part)
            stack.extend(getattr(part, f.name) for f in dataclasses.fields(part))
    for table, keys in SCHEMA.items():
        for name, key in keys.items():
            part = parts.get(key.owner)
            if values[table][name] is None and part is not None:
                values[table][name] = getattr(part, key.field)


def _where(exc: ParamError) -> str:
    """The scenario key of a part's rejected field (its own key, or the key it is wired to)."""
    if exc.field is None:
        return _TABLE_OF.get(exc.owner, exc.where)
    key = _BY_FIELD.get((exc.owner, exc.field))
    if key is None and (exc.owner, exc.field) in WIRED:
        key = _BY_FIELD.get(WIRED[(exc.owner, exc.field)])
    return exc.where if key is None else key.path + exc.item


def _apply_override(raw: dict[str, Any], item: str, path: Path) -> None:
    lhs, eq, rhs = item.partition("=")
    table, dot, key = lhs.strip().partition(".")
    if not eq or not dot or not table or not key:
        raise InputError(f"{path}: --set {item!r}: expected table.key=value")
    try:
        value = tomllib.loads(f"v = {rhs.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = rhs.strip()  # a bare word is a string: --set scenario.name=demo
    section = raw.setdefault(table, {})
    if not isinstance(section, dict):
        raise InputError(f"{path}: {table}: is not a table")
    *inner, key = key.split(".")  # a key of a sub-table: --set slave.ipc.xi=1
    for name in inner:
        section = section.setdefault(name, {})
        if not isinstance(section, dict):
            raise InputError(f"{path}: {table}.{name}: is not a table")
    section[key] = value


def _fail(path: Path, where: str, reason: str) -> InputError:
    return InputError(f"{path}: {where}: {reason}")


def _validate(raw: Mapping[str, Any], path: Path) -> dict[str, dict[str, Any]]:
    """Every key's value (given and checked, else its default) as its field's type."""
    unknown = sorted(set(raw) - set(SCHEMA))
    if unknown:
        raise _fail(path, unknown[0], f"unknown table (known: {', '.join(SCHEMA)})")
    out: dict[str, dict[str, Any]] = {}
    for table, keys in SCHEMA.items():
        given = raw.get(table, {})
        if not isinstance(given, dict):
            raise _fail(path, table, "must be a table")
        extra = sorted(set(given) - set(keys))
        if extra:
            raise _fail(path, f"{table}.{extra[0]}", f"unknown key (known: {', '.join(keys)})")
        out[table] = {name: _value(key, given, path) for name, key in keys.items()}
    _runner_checks(out, path)
    return out


def _value(key: Key, given: Mapping[str, Any], path: Path) -> Any:
    if key.name in given:
        written = given[key.name]
        value = _convert(key.type, written, key.path, path)
        reason = key.param.reason(written)  # the value as written, in the message
        if reason is not None:
            raise _fail(path, key.path, reason)
    else:
        value = key.default
    narrowed = IMPLEMENTED.get(key.path)
    if narrowed is not None and value not in narrowed():
        reason = f"{value!r} is not one of {', '.join(narrowed())} (others are not implemented yet)"
        if key.name not in given:
            reason += f" (this is the default: set {key.path} explicitly)"
        raise _fail(path, key.path, reason)
    return value


def _runner_checks(tables: dict[str, dict[str, Any]], path: Path) -> None:
    """What the runners need beyond the parts: whole-Hz rates (lockstep: one common tick)."""
    for where in ("master.rate_hz", "slave.rate_hz"):
        table, name = where.split(".")
        rate = tables[table][name]
        if rate != round(rate):
            raise _fail(path, where, f"{rate:g} Hz is not a whole number of Hz")


# --- TOML values as the fields' types ------------------------------------------------------


def _convert(tp: Any, value: Any, where: str, path: Path) -> Any:
    """A TOML value as type ``tp`` (bool, int, float, str, tuples, dataclasses, X | None)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        members = [a for a in args if a is not type(None)]
        return _convert(str if str in members else members[0], value, where, path)
    if tp is bool:
        if not isinstance(value, bool):
            raise _fail(path, where, f"{value!r} is not true or false")
        return value
    if tp in (int, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _fail(path, where, f"{value!r} is not a number")
        if tp is int and not isinstance(value, int):
            raise _fail(path, where, f"{value!r} is not an integer")
        if not math.isfinite(value):
            raise _fail(path, where, f"{value!r} is not a finite number")
        return tp(value)
    if tp is str:
        if not isinstance(value, str):
            raise _fail(path, where, f"{value!r} is not a string")
        return value
    if origin is tuple:
        return _tuple(args, value, where, path)
    if dataclasses.is_dataclass(tp):
        return _record(tp, value, where, path)
    raise TypeError(f"{where}: no TOML form for {tp!r}")


def _tuple(args: tuple[Any, ...], value: Any, where: str, path: Path) -> tuple[Any, ...]:
    if len(args) == 2 and args[1] is Ellipsis:  # tuple[X, ...]: a list of any length
        if not isinstance(value, list):
            if dataclasses.is_dataclass(args[0]):
                raise _fail(path, where, f"must be an array of tables [[{where}]]")
            raise _fail(path, where, f"{value!r} is not a list")
        return tuple(_convert(args[0], v, f"{where}[{i}]", path) for i, v in enumerate(value))
    if not isinstance(value, list) or len(value) != len(args):
        raise _fail(path, where, f"{value!r} is not a list of {len(args)} {_noun(args)}")
    return tuple(_convert(a, v, f"{where}[{i}]", path)
                 for i, (a, v) in enumerate(zip(args, value, strict=True)))


def _noun(args: tuple[Any, ...]) -> str:
    return "numbers" if all(a in (int, float) for a in args) else "values"


def _record(cls: type, value: Any, where: str, path: Path) -> Any:
    """A TOML table as dataclass ``cls``: exactly its fields, required ones present."""
    if not isinstance(value, dict):
        raise _fail(path, where, f"{value!r} is not a table")
    fields = dataclasses.fields(cls)
    names = [f.name for f in fields]
    extra = sorted(set(value) - set(names))
    if extra:
        raise _fail(path, f"{where}.{extra[0]}", f"unknown key (known: {', '.join(names)})")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in fields:
        if f.name in value:
            kwargs[f.name] = _convert(hints[f.name], value[f.name], f"{where}.{f.name}", path)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise _fail(path, f"{where}.{f.name}", "missing")
    try:
        return cls(**kwargs)
    except ParamError as exc:
        raise _fail(path, f"{where}.{exc.field}", exc.reason) from None


def _plain(value: Any) -> Any:
    """A field value as TOML gives it: lists for tuples, tables for dataclasses."""
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    return value


# --- documentation -----------------------------------------------------------------------


def _type_text(tp: Any) -> str:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        members = [a for a in args if a is not type(None)]
        return _type_text(str if str in members else members[0])
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            if dataclasses.is_dataclass(args[0]):
                return "array of tables"
            return f"list of {_type_text(args[0])}"
        return "[" + ", ".join(_type_text(a) for a in args) + "]"
    return getattr(tp, "__name__", str(tp))


def _allowed_text(key: Key) -> str:
    allowed = key.allowed()
    if allowed is not None:
        return " \\| ".join(f'"{c}"' for c in allowed)
    return key.param.range_text()


def schema_markdown() -> str:
    """The key reference of docs/scenarios.md, generated from the fields behind :data:`SCHEMA`."""
    lines = ["| key | type | default | unit | allowed | meaning |", "|---|---|---|---|---|---|"]
    for keys in SCHEMA.values():
        for key in keys.values():
            default = "—" if key.default is None else f"`{_toml_value(key.default)}`"
            lines.append(f"| `{key.path}` | {_type_text(key.type)} | {default} | "
                         f"{key.param.unit} | {_allowed_text(key)} | {key.param.help} |")
    return "\n".join(lines) + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return f"{value:g}" if isinstance(value, float) else str(value)
