"""Loading the configuration: files and overrides merged, then validated into a `Config`.

`load_config(files, overrides)` deep-merges YAML/JSON files in order and `key.sub=value`
overrides, and builds the `Config` (`from_dict`); `coerce_scalars` parses the numeric strings
Snakemake passes; `select_blocks` and `restrict` give a stage the blocks it declared.
"""

from __future__ import annotations

import copy
import dataclasses
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from rich_ocp.config.blocks import Config
from rich_ocp.config.framework import (
    Scalar,
    Undeclared,
    build,
    is_block,
    load_yaml,
    mapping_elem,
    number_from_str,
    strip_optional,
    to_dict,
    tuple_elem,
    type_hints,
)
from rich_ocp.core.errors import ConfigError

DEFAULT_CONFIG_PATH = Path("configs") / "config.yaml"


# --------------------------------------------------------------------------------------
# Building the Config
# --------------------------------------------------------------------------------------
def from_dict(data: Mapping[str, Any] | None, cls: type = Config) -> Any:
    """Build and validate a config block (default: the whole `Config`) from a plain dict."""
    return build(cls, {} if data is None else data, "")


def coerce_scalars(data: Any, cls: type = Config) -> Any:
    """Copy of `data` with numeric/boolean strings at numeric/boolean fields parsed.

    Snakemake's `--config key='{a: 1}'` passes nested values as strings; `from_dict`
    accepts such strings, and the Snakefile calls this before its JSON-schema validation so
    that both accept the same inputs. Anything else is left for validation to reject.
    """

    def walk(tp: Any, value: Any) -> Any:
        tp, _ = strip_optional(tp)
        if is_block(tp) and isinstance(value, Mapping):
            hints = type_hints(tp)
            return {k: walk(hints[k], v) if k in hints else v for k, v in value.items()}
        velem = mapping_elem(tp)
        if velem is not None and isinstance(value, Mapping):
            return {k: walk(velem, v) for k, v in value.items()}
        elem = tuple_elem(tp)
        if elem is not None and isinstance(value, list):
            return [walk(elem, v) for v in value]
        if tp is Scalar and isinstance(value, str):
            parsed = number_from_str(value)
            if isinstance(parsed, (int, float)) and not isinstance(parsed, bool):
                return parsed
        if tp in (int, float, bool) and isinstance(value, str):
            parsed = number_from_str(value)
            if isinstance(parsed, (int, float, bool)):
                return parsed
        return value

    return walk(cls, data)


# --------------------------------------------------------------------------------------
# Loading and merging
# --------------------------------------------------------------------------------------
def deep_merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """Recursive merge: mappings merge key by key, anything else (lists too) replaces."""
    out = dict(copy.deepcopy(base))
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """`["friction.mu=0.8", "hand.writing_fingers=[thumb, index, ring]"]` -> nested dict.

    The value is parsed as YAML (so `0.8` is a number, `[a, b]` a list, `1e-3` a float).
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"bad override {item!r}; write key.sub=value, e.g. friction.mu=0.8")
        parts = key.split(".")
        if any(not p for p in parts):
            raise ConfigError(f"bad override key {key!r}; write key.sub=value, e.g. friction.mu=0.8")
        try:
            value = load_yaml(text) if text.strip() else None
        except yaml.YAMLError as exc:
            raise ConfigError(f"override {key}: value {text!r} is not valid YAML ({_oneline(exc)})") from None
        node = out
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"override {key!r} conflicts with an earlier override of {p!r}")
            node = nxt
        node[parts[-1]] = value
    return out


def _oneline(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read one YAML or JSON config file into a dict (an empty file is `{}`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except OSError as exc:
        raise ConfigError(f"cannot read config file {path}: {_oneline(exc)}") from None
    try:
        data = json.loads(text) if path.suffix == ".json" else load_yaml(text)
    except (yaml.YAMLError, json.JSONDecodeError) as exc:
        raise ConfigError(f"config file {path} is not valid YAML/JSON: {_oneline(exc)}") from None
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"config file {path} must contain a mapping at the top level, got {type(data).__name__}")
    return dict(data)


def merged_dict(
    files: Sequence[str | Path] = (),
    overrides: Sequence[str] | Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The merged plain dict of `load_config`, before validation."""
    data: dict[str, Any] = {}
    for f in files:
        data = deep_merge(data, read_config_file(f))
    if overrides:
        if isinstance(overrides, Mapping):
            data = deep_merge(data, overrides)
        else:
            data = deep_merge(data, parse_overrides(list(overrides)))
    return data


def load_config(
    files: Sequence[str | Path] = (),
    overrides: Sequence[str] | Mapping[str, Any] | None = None,
) -> Config:
    """Deep-merge the files in order, then the overrides, then validate into a `Config`.

    `overrides` is a list of `key.sub=value` strings (YAML-parsed values) or a nested dict.
    Missing keys take the dataclass defaults.
    """
    return from_dict(merged_dict(files, overrides))


def select_blocks(cfg: Config | Mapping[str, Any], names: Sequence[str]) -> dict[str, Any]:
    """The named top-level entries (blocks or scalars) of a config, as a plain dict."""
    data = to_dict(cfg) if dataclasses.is_dataclass(cfg) else dict(cfg)
    allowed = [f.name for f in dataclasses.fields(Config)]
    out = {}
    for n in names:
        if n not in allowed:
            raise ConfigError(f"unknown config block '{n}'; allowed: {', '.join(allowed)}")
        if n in data:
            out[n] = copy.deepcopy(data[n])
    return out


def restrict(cfg: Config, names: Sequence[str], stage: str) -> Config:
    """A copy of `cfg` where every top-level entry not in `names` raises when used."""
    select_blocks(cfg, names)  # validates the names
    hidden = {f.name: Undeclared(f.name, stage) for f in dataclasses.fields(cfg) if f.name not in names}
    return dataclasses.replace(cfg, **hidden)
