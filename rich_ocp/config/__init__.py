"""Typed, validated configuration.

Every config block is a frozen dataclass whose fields are declared with `param(...)`, which
stores the field's documentation, unit and constraints (numeric range, allowed values,
vector length, ...) in the field metadata. From these declarations alone this package:

* builds and validates the dataclasses from plain dicts (`from_dict`), with one-line
  `ConfigError` messages that name the full dotted key, the value and what is allowed;
* merges YAML/JSON files and overrides (`load_config`);
* generates the JSON schema (`json_schema`, committed as `configs/schema.json`, used by
  the Snakefile's `validate`).

Its modules, from the bottom up: `framework` (`param`, `sub`, `@block`, the type helpers,
checking plain data into dataclasses and back, `to_dict`), `blocks` (the blocks and
`Config`), `load` (`from_dict`, `load_config`, merging, `select_blocks`, `restrict`) and
`schema` (the JSON schema). Every public name is importable from `rich_ocp.config`.

Adding a block: write a `@block` dataclass in `blocks.py` and add one field to `Config`, e.g.
``grasp: GraspConfig = sub(GraspConfig)``. Supported field types: `bool`, `int`, `float`,
`str`, `pathlib.Path`, `typing.Literal[...]`, `X | None`, a nested block,
`tuple[T, ...]` of any of these (vectors, lists of strings, lists of sub-blocks), and
`dict[str, T]` (a mapping of names to values, held as a `FrozenMap`; `Scalar` as `T` or
its element is any one number, string or boolean, e.g. the values of `sweep.grid`).
"""

from __future__ import annotations

from rich_ocp.config.blocks import (
    DEFAULT_PATHS,
    FINGERS,
    HYPOTHESIS_VARIANTS,
    ClaimsConfig,
    Config,
    Direction,
    DisturbanceConfig,
    Finger,
    FrictionConfig,
    GraspConfig,
    GraspTaskConfig,
    HandConfig,
    HypothesisConfig,
    HypothesisVariant,
    MinimalFig2Config,
    MpcConfig,
    OcpConfig,
    PaperConfig,
    PathEntry,
    PenConfig,
    RenderConfig,
    SimConfig,
    SimHandConfig,
    SweepConfig,
    WorkspaceConfig,
    WrenchConfig,
    WritingBlock,
)
from rich_ocp.config.framework import (
    FieldInfo,
    FrozenMap,
    Range,
    Scalar,
    UndeclaredBlockError,
    block,
    block_fields,
    is_block,
    load_yaml,
    param,
    parse_value,
    strip_optional,
    sub,
    to_dict,
    type_hints,
)
from rich_ocp.config.load import (
    DEFAULT_CONFIG_PATH,
    coerce_scalars,
    deep_merge,
    from_dict,
    load_config,
    merged_dict,
    parse_overrides,
    read_config_file,
    restrict,
    select_blocks,
)
from rich_ocp.config.schema import REPO_ROOT, SCHEMA_PATH, json_schema, schema_text
from rich_ocp.core.errors import ConfigError

__all__ = [
    "ConfigError",
    "Range",
    "Scalar",
    "FrozenMap",
    "param",
    "sub",
    "block",
    "Config",
    "from_dict",
    "to_dict",
    "load_config",
    "parse_overrides",
    "deep_merge",
    "select_blocks",
    "restrict",
    "coerce_scalars",
    "json_schema",
    "schema_text",
    "load_yaml",
    "type_hints",
    "is_block",
    "strip_optional",
    "block_fields",
    "parse_value",
    "SCHEMA_PATH",
    "DEFAULT_CONFIG_PATH",
]
