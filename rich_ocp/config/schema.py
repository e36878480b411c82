"""The JSON schema of the configuration, generated from the dataclasses.

`json_schema()` (draft 2020-12) and `schema_text()`, the exact text committed as
`configs/schema.json` (`rich-ocp schema --out configs/schema.json`), which the Snakefile's
`validate` uses.
"""

from __future__ import annotations

import dataclasses
import json
import math
import typing
from pathlib import Path
from typing import Any, Literal

from rich_ocp.config.blocks import Config
from rich_ocp.config.framework import (
    FieldInfo,
    Scalar,
    block_fields,
    is_block,
    mapping_elem,
    strip_optional,
    to_dict,
    tuple_elem,
)

REPO_ROOT = Path(__file__).resolve().parents[2]
SCHEMA_PATH = REPO_ROOT / "configs" / "schema.json"


# --------------------------------------------------------------------------------------
# JSON schema
# --------------------------------------------------------------------------------------
def _scalar_schema(tp: Any, info: FieldInfo) -> dict[str, Any]:
    if tp is Scalar:
        return {"type": ["number", "string", "boolean"]}
    if typing.get_origin(tp) is Literal:
        s: dict[str, Any] = {"enum": list(typing.get_args(tp))}
        if info.choices is not None:
            s["enum"] = [c for c in s["enum"] if c in info.choices]
        return s
    s = {{bool: "boolean", int: "integer", float: "number", str: "string", Path: "string"}[tp]}
    s = {"type": s.pop()}
    if info.choices is not None:
        s["enum"] = list(info.choices)
    r = info.range
    if r is not None and tp in (int, float):
        if not math.isinf(r.lo):
            s["exclusiveMinimum" if r.lo_open else "minimum"] = int(r.lo) if tp is int else r.lo
        if not math.isinf(r.hi):
            s["exclusiveMaximum" if r.hi_open else "maximum"] = int(r.hi) if tp is int else r.hi
    return s


def _type_schema(tp: Any, info: FieldInfo) -> dict[str, Any]:
    tp, optional = strip_optional(tp)
    if is_block(tp):
        s = _block_schema(tp)
    elif (velem := mapping_elem(tp)) is not None:
        s = {"type": "object", "additionalProperties": _type_schema(velem, info)}
    elif (elem := tuple_elem(tp)) is not None:
        elem_info = dataclasses.replace(info, length=None, min_length=None, max_length=None, distinct=False, nonzero=False)
        s = {"type": "array", "items": _type_schema(elem, elem_info)}
        lo = info.length if info.length is not None else info.min_length
        hi = info.length if info.length is not None else info.max_length
        if lo is not None:
            s["minItems"] = lo
        if hi is not None:
            s["maxItems"] = hi
        if info.distinct:
            s["uniqueItems"] = True
        if info.nonzero:
            s["not"] = {"items": {"const": 0}}
    else:
        s = _scalar_schema(tp, info)
    if optional:
        s = {"anyOf": [s, {"type": "null"}]}
    return s


def _block_schema(cls: type) -> dict[str, Any]:
    props: dict[str, Any] = {}
    required = []
    for f, tp, info in block_fields(cls):
        s = _type_schema(tp, info)
        desc = info.doc + (f" [{info.unit}]" if info.unit else "")
        s = {"description": desc, **s}
        if f.default is not dataclasses.MISSING:
            s["default"] = to_dict(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            s["default"] = to_dict(f.default_factory())
        else:
            required.append(f.name)
        props[f.name] = s
    out: dict[str, Any] = {
        "type": "object",
        "description": (cls.__doc__ or cls.__name__).strip().splitlines()[0],
        "properties": props,
        "additionalProperties": False,
    }
    if required:
        out["required"] = required
    return out


def json_schema() -> dict[str, Any]:
    """The JSON schema (draft 2020-12) of `Config`, generated from the dataclasses."""
    s = _block_schema(Config)
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "rich_ocp configuration",
        "$comment": "Generated from rich_ocp/config/ by `rich-ocp schema --out configs/schema.json`; do not edit.",
        **s,
    }


def schema_text() -> str:
    """`json_schema()` as the exact text committed in `configs/schema.json`."""
    return json.dumps(json_schema(), indent=2) + "\n"
