"""The validation framework of the configuration: field declarations and their checks.

`param(...)` declares a field with its documentation, unit and constraints (numeric range,
allowed values, vector length, ...), stored in the field metadata (`FieldInfo`); `sub(...)` a
nested block; `@block` makes a frozen, keyword-only dataclass. From these declarations
`parse_value` and `build` check and convert plain data (YAML/JSON) into the dataclasses, with
one-line `ConfigError` messages that name the full dotted key, the value and what is allowed;
`to_dict` turns them back into plain data. The type helpers (`type_hints`, `is_block`,
`strip_optional`, `tuple_elem`, `mapping_elem`, `block_fields`) are shared with the loader
(`rich_ocp/config/load.py`) and the JSON schema (`rich_ocp/config/schema.py`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from rich_ocp.core.errors import ConfigError


# --------------------------------------------------------------------------------------
# YAML with YAML-1.2 floats (PyYAML reads `1e-3` as a string otherwise)
# --------------------------------------------------------------------------------------
class _Loader(yaml.SafeLoader):
    pass


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def load_yaml(text: str) -> Any:
    """Parse YAML text (safe loader; `1e-3` is a float, as in YAML 1.2 and JSON)."""
    return yaml.load(text, Loader=_Loader)


# --------------------------------------------------------------------------------------
# Field declarations
# --------------------------------------------------------------------------------------
_RANGE_RE = re.compile(r"^\s*([\[(])\s*([^,]+?)\s*,\s*([^,]+?)\s*([\])])\s*$")


@dataclass(frozen=True)
class Range:
    """A numeric interval; `Range.parse("(0, 5]")` is 0 < x <= 5, `inf` allowed."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = True
    hi_open: bool = True

    @classmethod
    def parse(cls, text: str) -> Range:
        m = _RANGE_RE.match(text)
        if not m:
            raise ValueError(f"bad range {text!r}; write e.g. '(0, 5]' or '[0, inf)'")
        lo, hi = float(m.group(2)), float(m.group(3))
        return cls(lo, hi, m.group(1) == "(", m.group(4) == ")")

    def contains(self, x: float) -> bool:
        if math.isnan(x):
            return False
        lo_ok = x > self.lo if self.lo_open else x >= self.lo
        hi_ok = x < self.hi if self.hi_open else x <= self.hi
        return lo_ok and hi_ok

    def __str__(self) -> str:
        def num(v: float) -> str:
            if math.isinf(v):
                return "inf" if v > 0 else "-inf"
            return f"{v:g}"

        return f"{'(' if self.lo_open else '['}{num(self.lo)}, {num(self.hi)}{')' if self.hi_open else ']'}"


_META = "rich_ocp"


@dataclass(frozen=True)
class FieldInfo:
    doc: str
    unit: str = ""
    range: Range | None = None
    choices: tuple[Any, ...] | None = None
    length: int | None = None
    min_length: int | None = None
    max_length: int | None = None
    distinct: bool = False
    nonzero: bool = False


def param(
    default: Any = dataclasses.MISSING,
    doc: str = "",
    *,
    unit: str = "",
    range: str | None = None,  # noqa: A002 - reads well at the call site
    choices: Sequence[Any] | None = None,
    length: int | None = None,
    min_length: int | None = None,
    max_length: int | None = None,
    distinct: bool = False,
    nonzero: bool = False,
) -> Any:
    """Declare a config field with its documentation and constraints.

    `range` applies to a number or to every element of a vector (e.g. ``"(0, 5]"``);
    `choices` restricts a string (or each element) beyond what a `Literal` says; `length`
    fixes a tuple's length; `distinct` forbids repeated elements; `nonzero` forbids the
    zero vector. Omit `default` for a required field (e.g. inside list items).
    """
    if not doc:
        raise TypeError("every config field needs a doc string")
    info = FieldInfo(
        doc=doc,
        unit=unit,
        range=Range.parse(range) if range is not None else None,
        choices=tuple(choices) if choices is not None else None,
        length=length,
        min_length=min_length,
        max_length=max_length,
        distinct=distinct,
        nonzero=nonzero,
    )
    if isinstance(default, (list, dict, set)):
        raise TypeError("config defaults must be immutable: use a tuple")
    return field(default=default, metadata={_META: info})


def sub(cls: type, doc: str | None = None) -> Any:
    """A nested block field whose default is the block's defaults."""
    doc = doc or (cls.__doc__ or cls.__name__).strip().splitlines()[0]
    return field(default_factory=cls, metadata={_META: FieldInfo(doc=doc)})


def block(cls: type) -> type:
    """Decorator for a config block: a frozen, keyword-only dataclass.

    A block may define ``check(self) -> None`` for cross-field checks; it should raise
    `ConfigError` with a message naming the keys (relative to the block; `from_dict` adds
    the block's dotted prefix).
    """
    return dataclass(frozen=True, kw_only=True)(cls)


class Scalar:
    """Field element type: any one number, string or boolean (what it must be is checked
    elsewhere, e.g. the values of a `sweep.grid` axis against the key they set)."""


class FrozenMap(Mapping):
    """An immutable, hashable mapping that keeps its order: the value of a `dict[str, T]` field."""

    def __init__(self, items: Mapping[str, Any] | Sequence[tuple[str, Any]] = ()):
        self._items = tuple(dict(items).items())

    def __getitem__(self, key: str) -> Any:
        for k, v in self._items:
            if k == key:
                return v
        raise KeyError(key)

    def __iter__(self):
        return (k for k, _ in self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        return hash(self._items)

    def __repr__(self) -> str:
        return f"FrozenMap({dict(self._items)!r})"


# --------------------------------------------------------------------------------------
# Type introspection
# --------------------------------------------------------------------------------------
def type_hints(cls: type) -> dict[str, Any]:
    """The resolved type annotations of a config block's fields."""
    return typing.get_type_hints(cls)


def _info(f: dataclasses.Field) -> FieldInfo:
    info = f.metadata.get(_META)
    if info is None:
        raise TypeError(f"config field {f.name!r} must be declared with param() or sub()")
    return info


def is_block(tp: Any) -> bool:
    """Whether a field's type is a nested config block (a dataclass)."""
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def strip_optional(tp: Any) -> tuple[Any, bool]:
    """``(T, True)`` for ``T | None``, ``(tp, False)`` otherwise."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(tp)) == 2:
            return args[0], True
        raise TypeError(f"unsupported union type {tp!r} in config")
    return tp, False


def tuple_elem(tp: Any) -> Any | None:
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return args[0]
        raise TypeError(f"config tuples must be tuple[T, ...], got {tp!r}")
    return None


def mapping_elem(tp: Any) -> Any | None:
    """The value type `T` of a `dict[str, T]` field (None for other types)."""
    if typing.get_origin(tp) is dict:
        key, value = typing.get_args(tp)
        if key is not str:
            raise TypeError(f"config mappings must be dict[str, T], got {tp!r}")
        return value
    return None


def block_fields(cls: type) -> list[tuple[dataclasses.Field, Any, FieldInfo]]:
    """A config block's fields with their resolved types and :func:`param` metadata."""
    hints = type_hints(cls)
    return [(f, hints[f.name], _info(f)) for f in dataclasses.fields(cls)]


# --------------------------------------------------------------------------------------
# Building from dicts
# --------------------------------------------------------------------------------------
def _show(value: Any) -> str:
    try:
        text = json.dumps(value)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def number_from_str(value: str) -> Any:
    """Parse a numeric string the way YAML 1.2 would (Snakemake passes strings)."""
    try:
        return load_yaml(value)
    except yaml.YAMLError:
        return value


def _describe(tp: Any, info: FieldInfo) -> str:
    """What a scalar type allows, for error messages."""
    if typing.get_origin(tp) is Literal:
        return "one of: " + ", ".join(str(c) for c in typing.get_args(tp))
    if info.choices is not None:
        return "one of: " + ", ".join(str(c) for c in info.choices)
    if tp is Scalar:
        return "a number, string or boolean"
    name = {bool: "a boolean", int: "an integer", float: "a number", str: "a string", Path: "a path string"}.get(
        tp, str(tp)
    )
    if info.range is not None and tp in (int, float):
        name += f" in {info.range}"
    return name


def _scalar(tp: Any, info: FieldInfo, value: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    want = _describe(tp, info)
    if origin is Literal:
        allowed = typing.get_args(tp)
        if value not in allowed or isinstance(value, bool) != any(isinstance(a, bool) for a in allowed):
            raise ConfigError(f"{key} = {_show(value)} is not allowed; must be {want}")
        out = value
    elif tp is bool:
        if isinstance(value, str):
            value = number_from_str(value)
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {_show(value)} has the wrong type; must be {want}")
        out = value
    elif tp in (int, float):
        if isinstance(value, str):
            value = number_from_str(value)
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if tp is int and ok and isinstance(value, float):
            ok = value.is_integer()
        if not ok:
            raise ConfigError(f"{key} = {_show(value)} has the wrong type; must be {want}")
        out = tp(value)
        if info.range is not None and not info.range.contains(float(out)):
            raise ConfigError(f"{key} = {_show(value)} is out of range; must be {want}")
    elif tp is str or tp is Path:
        if not isinstance(value, str) and not (tp is Path and isinstance(value, Path)):
            raise ConfigError(f"{key} = {_show(value)} has the wrong type; must be {want}")
        out = Path(value) if tp is Path else value
    elif tp is Scalar:
        if not isinstance(value, (bool, int, float, str)):
            raise ConfigError(f"{key} = {_show(value)} has the wrong type; must be {want}")
        out = value
    else:
        raise TypeError(f"unsupported config type {tp!r} at {key}")
    if info.choices is not None and out not in info.choices:
        raise ConfigError(f"{key} = {_show(value)} is not allowed; must be {want}")
    return out


def parse_value(tp: Any, info: FieldInfo, value: Any, key: str) -> Any:
    """``value`` (from YAML/JSON) checked and converted to the field type ``tp`` with the
    field's metadata ``info``; a :class:`ConfigError` naming ``key`` when it does not fit."""
    tp, optional = strip_optional(tp)
    if value is None:
        if optional:
            return None
        raise ConfigError(f"{key} must not be empty (null); must be {_describe(tp, info)}")
    if is_block(tp):
        return build(tp, value, key)
    if (velem := mapping_elem(tp)) is not None:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key} = {_show(value)} has the wrong type; must be a mapping of names to values")
        out_map = {}
        for k, v in value.items():
            if not isinstance(k, str) or not k.strip():
                raise ConfigError(f"{key}: key {_show(k)} must be a non-empty string")
            out_map[k] = parse_value(velem, info, v, f"{key}[{k}]")
        return FrozenMap(out_map)
    elem = tuple_elem(tp)
    if elem is None:
        return _scalar(tp, info, value, key)
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
        raise ConfigError(f"{key} = {_show(value)} has the wrong type; must be {_describe_list(elem, info)}")
    n = len(value)
    if info.length is not None and n != info.length:
        raise ConfigError(
            f"{key} = {_show(value)} has {n} elements; must be {_describe_list(elem, info)}"
        )
    if info.min_length is not None and n < info.min_length:
        raise ConfigError(f"{key} has {n} elements; must have at least {info.min_length}")
    if info.max_length is not None and n > info.max_length:
        raise ConfigError(f"{key} has {n} elements; must have at most {info.max_length}")
    elem_info = dataclasses.replace(info, length=None, min_length=None, max_length=None, distinct=False, nonzero=False)
    out = tuple(parse_value(elem, elem_info, v, f"{key}[{i}]") for i, v in enumerate(value))
    if info.distinct and len(set(out)) != len(out):
        raise ConfigError(f"{key} = {_show(value)} has repeated elements; they must be distinct")
    if info.nonzero and all(v == 0 for v in out):
        raise ConfigError(f"{key} = {_show(value)} is the zero vector; must be non-zero")
    return out


def _describe_list(elem: Any, info: FieldInfo) -> str:
    count = f"{info.length} " if info.length is not None else ""
    if is_block(elem):
        return f"a list of {count}{elem.__name__} mappings"
    return f"a list of {count}elements, each {_describe(strip_optional(elem)[0], info)}"


def build(cls: type, data: Any, prefix: str) -> Any:
    where = f"'{prefix}'" if prefix else "the top level"
    if not isinstance(data, Mapping):
        raise ConfigError(f"{prefix or 'config'} = {_show(data)} has the wrong type; must be a mapping (keys: "
                          f"{', '.join(f.name for f in dataclasses.fields(cls))})")
    fields = block_fields(cls)
    names = [f.name for f, _, _ in fields]
    for k in data:
        if k not in names:
            full = f"{prefix}.{k}" if prefix else str(k)
            raise ConfigError(f"unknown key '{full}'; allowed keys at {where}: {', '.join(sorted(names))}")
    kwargs = {}
    for f, tp, info in fields:
        key = f"{prefix}.{f.name}" if prefix else f.name
        if f.name in data:
            kwargs[f.name] = parse_value(tp, info, data[f.name], key)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"missing required key '{key}' ({info.doc})")
    obj = cls(**kwargs)
    check = getattr(obj, "check", None)
    if callable(check):
        try:
            check()
        except ConfigError as exc:
            raise ConfigError(f"{prefix}.{exc}" if prefix else str(exc)) from None
    return obj


# --------------------------------------------------------------------------------------
# Back to plain data
# --------------------------------------------------------------------------------------
def to_dict(obj: Any) -> Any:
    """Plain data (dicts, lists, str, numbers) from a config block."""
    if isinstance(obj, Undeclared):
        raise TypeError("undeclared block")
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            f.name: to_dict(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if not isinstance(getattr(obj, f.name), Undeclared)
        }
    if isinstance(obj, Mapping):
        return {k: to_dict(v) for k, v in obj.items()}
    if isinstance(obj, (tuple, list)):
        # items of lists of blocks (e.g. `paths`) leave out their unset optional keys
        return [
            {k: v for k, v in to_dict(x).items() if v is not None}
            if dataclasses.is_dataclass(x) and not isinstance(x, type) else to_dict(x)
            for x in obj
        ]
    if isinstance(obj, Path):
        return str(obj)
    return obj


class UndeclaredBlockError(RuntimeError):
    """A stage read a config block it did not declare (a programming error)."""


class Undeclared:
    """Placeholder for a config block a stage did not declare (see `restrict`)."""

    __slots__ = ("_name", "_stage")

    def __init__(self, name: str, stage: str):
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_stage", stage)

    def _fail(self, *_: Any, **__: Any) -> typing.NoReturn:
        raise UndeclaredBlockError(
            f"stage '{self._stage}' read config '{self._name}' without declaring it: add "
            f"'{self._name}' to the stage's blocks in rich_ocp/cli.py (so that Snakemake "
            f"passes it and reruns the stage when it changes)"
        )

    def __getattr__(self, item: str) -> Any:
        self._fail()

    __int__ = __float__ = __index__ = __bool__ = __iter__ = __len__ = __getitem__ = _fail
    __add__ = __radd__ = __sub__ = __rsub__ = __mul__ = __rmul__ = __truediv__ = _fail

    def __repr__(self) -> str:
        return f"<config '{self._name}' not declared by stage '{self._stage}'>"
