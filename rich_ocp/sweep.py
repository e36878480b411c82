"""Parameter sweeps (docs/sweep.md): a grid of config points, one grasp-quality job per point.

The ``sweep:`` block's ``grid`` maps dotted config keys to lists of values, e.g.
``{friction.mu: [0.5, 1.0, 1.5], friction.c_max: [5, 10], pen.radius: [0.004, 0.005, 0.006]}``;
the points are every combination of the values (the first key varies slowest: point ``p000``
takes every first value). :func:`plan` expands and checks it against the rest of the config:

* a key must name a scalar (number, string, boolean) of a block that a swept stage reads:
  the workspace and grasp stages (``rich_ocp.cli.stage_blocks``, passed in by the caller:
  this module does not import the CLI), and with
  ``sweep.simulate`` the simulate stage (its ``paths`` list excepted); anything else is a
  one-line `ConfigError` naming the key and the allowed ones;
* every point's config must be valid: the values are checked by the ordinary config checks
  (the point's config is the base config with the values set, built by `from_dict`).

Each point runs the grasp stage on its own config. Its workspace: a point whose workspace
blocks (``stage_blocks("workspace")``) equal the base config's reuses the workflow's
workspace (``results/workspace/``); the others get one workspace job per distinct set of
workspace blocks (``workspace/<key>/`` in the sweep's directory), so a sweep over
``friction`` alone computes no workspace of its own and one over ``pen.radius`` computes one
per radius other than the base radius.

Outputs (under ``results/sweep/<hash>/``; the hash covers the grid, the sweep's options and
the base config's blocks of the swept stages, so another sweep or another base config never
reuses these results): ``points/<id>/grasp/`` (the grasp stage's outputs),
``points/<id>/sim/`` (with ``sweep.simulate``), and from :func:`run_summary`:
``summary.csv`` (one row per point, columns in :data:`SUMMARY_COLUMNS` after the swept
keys), ``sweep.json`` (the spec, the points and their values, the base blocks),
``summary.png|pdf`` and ``summary_plot.csv`` (the figure and the data it plots, see
:mod:`rich_ocp.figures.sweep`).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import itertools
import json
import math
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from rich_ocp import config
from rich_ocp.errors import ConfigError, UserError

SWEPT_STAGES = ("workspace", "grasp")  # plus "simulate" with sweep.simulate
ALL_SWEPT_STAGES = (*SWEPT_STAGES, "simulate")
StageBlocks = Mapping[str, "tuple[str, ...]"]  # stage -> the config blocks it reads (rich_ocp.cli.stage_blocks)
SIM_VARIANTS = ("rich", "norich")
HASH_LENGTH = 12
SPEC_VERSION = 1  # part of the hash: bump when the meaning of a sweep's outputs changes

# the summary table's columns after `point` and the swept keys (docs/data.md)
SUMMARY_COLUMNS = (
    "workspace",                 # "base" or the key of the point's own workspace job
    "samples", "unreachable", "object_collision", "finger_collision", "kept", "evaluated",
    "n_nondegenerate", "n_nondegenerate_norich", "n_both",
    "q_g_opt", "q_g_opt_norich", "q_g_opt_gain_percent",
    "mean_q_g_both", "mean_q_g_norich_both", "rich_gain_percent", "fraction_rich_higher",
    "solver_failures", "solver_failures_norich",
)
SIM_COLUMNS = (
    "sim_status", "sim_status_norich", "rms_tip_error_mm", "rms_tip_error_mm_norich",
    "mean_total_force_N", "mean_total_force_N_norich", "sim_force_reduction_percent",
)


@dataclass(frozen=True)
class Point:
    """One grid point: its id, the values of the swept keys, its whole config."""

    id: str
    values: tuple[tuple[str, Any], ...]  # (dotted key, value as the config holds it), grid order
    cfg: config.Config
    workspace: str | None  # None: the base workspace; else the key of its own workspace job

    def value(self, key: str) -> Any:
        return dict(self.values)[key]


@dataclass(frozen=True)
class Sweep:
    """The expanded sweep of a config (see :func:`plan`)."""

    hash: str
    keys: tuple[str, ...]
    axes: tuple[tuple[Any, ...], ...]  # each key's values (as the config holds them)
    points: tuple[Point, ...]
    stages: tuple[str, ...]  # the stages run per point
    blocks: tuple[str, ...]  # the base config's blocks the sweep depends on
    spec: dict[str, Any]  # what the hash covers
    stage_blocks: dict[str, tuple[str, ...]]  # the blocks of each stage a sweep may run

    @property
    def workspaces(self) -> dict[str, config.Config]:
        """Key -> config of each workspace job of the sweep's own (grid order)."""
        out: dict[str, config.Config] = {}
        for p in self.points:
            if p.workspace is not None and p.workspace not in out:
                out[p.workspace] = p.cfg
        return out

    def point(self, point_id: str) -> Point:
        for p in self.points:
            if p.id == point_id:
                return p
        raise KeyError(point_id)


# --------------------------------------------------------------------------------------
# Keys
# --------------------------------------------------------------------------------------
def swept_stages(simulate: bool) -> tuple[str, ...]:
    return SWEPT_STAGES + (("simulate",) if simulate else ())


def sweepable_blocks(simulate: bool, stage_blocks: StageBlocks) -> tuple[str, ...]:
    """Top-level config entries whose scalars a sweep may set (the swept stages' blocks)."""
    out: list[str] = []
    for st in swept_stages(simulate):
        for b in stage_blocks[st]:
            if b not in out and b != "paths":  # a list of entries: no dotted key reaches into it
                out.append(b)
    return tuple(out)


def _read_blocks(simulate: bool, stage_blocks: StageBlocks) -> set[str]:
    return {b for st in swept_stages(simulate) for b in stage_blocks[st]}


def _is_scalar_type(tp: Any) -> bool:
    tp, _ = config.strip_optional(tp)
    return tp in (bool, int, float, str, Path) or typing.get_origin(tp) is Literal


def _scalar_keys(cls: type, prefix: str) -> list[str]:
    """Dotted names of every scalar field of block `cls` (nested blocks included)."""
    out = []
    for f, tp, _ in config.block_fields(cls):
        name = f"{prefix}.{f.name}" if prefix else f.name
        inner, _ = config.strip_optional(tp)
        if config.is_block(inner):
            out += _scalar_keys(inner, name)
        elif _is_scalar_type(tp):
            out.append(name)
    return out


def sweepable_keys(simulate: bool, stage_blocks: StageBlocks) -> list[str]:
    """Every dotted key a sweep may set."""
    hints = config.type_hints(config.Config)
    out: list[str] = []
    for b in sweepable_blocks(simulate, stage_blocks):
        tp, _ = config.strip_optional(hints[b])
        out += _scalar_keys(tp, b) if config.is_block(tp) else ([b] if _is_scalar_type(tp) else [])
    return out


def check_key(key: str, simulate: bool, stage_blocks: StageBlocks) -> None:
    """Raise a one-line `ConfigError` unless `key` is a dotted key a sweep may set."""
    where = "sweep.grid"
    stages = ", ".join(swept_stages(simulate))
    allowed_blocks = sweepable_blocks(simulate, stage_blocks)
    parts = key.split(".")
    top = [f.name for f in dataclasses.fields(config.Config)]
    if any(not p for p in parts):
        raise ConfigError(f"{where}: bad key '{key}'; write a dotted config key such as friction.mu")
    if parts[0] not in top:
        raise ConfigError(f"{where}: unknown key '{key}'; the first part must be one of the sweepable blocks: "
                          f"{', '.join(allowed_blocks)}")
    if parts[0] == "paths" and "paths" in _read_blocks(simulate, stage_blocks):
        raise ConfigError(f"{where}: key '{key}': 'paths' is a list of paths, whose entries a sweep cannot "
                          f"set; sweepable blocks: {', '.join(allowed_blocks)}")
    if parts[0] not in allowed_blocks:
        more = "" if simulate else " (with sweep.simulate: true also those of the simulate stage)"
        raise ConfigError(f"{where}: key '{key}' is in '{parts[0]}', which no swept stage ({stages}) reads; "
                          f"sweepable blocks: {', '.join(allowed_blocks)}{more}")
    if key in sweepable_keys(simulate, stage_blocks):
        return
    # walk down to say exactly what is wrong
    cls: Any = config.Config
    for i, part in enumerate(parts):
        hints = config.type_hints(cls)
        here = ".".join(parts[:i])
        if part not in hints:
            scal = [k for k in _scalar_keys(cls, here)]
            raise ConfigError(f"{where}: unknown key '{key}'; sweepable keys in '{here}': {', '.join(scal)}")
        tp, _ = config.strip_optional(hints[part])
        if config.is_block(tp):
            if i == len(parts) - 1:
                raise ConfigError(f"{where}: '{key}' is a block, not a value; sweepable keys in it: "
                                  f"{', '.join(_scalar_keys(tp, key))}")
            cls = tp
            continue
        name = ".".join(parts[: i + 1])
        if i < len(parts) - 1:
            raise ConfigError(f"{where}: unknown key '{key}': '{name}' is a value, not a block")
        if not _is_scalar_type(hints[part]):
            scope = here or parts[0]
            scal = _scalar_keys(cls, here) if here else [parts[0]]
            raise ConfigError(f"{where}: '{name}' is not a single number, string or boolean; sweepable keys "
                              f"in '{scope}': {', '.join(scal) or 'none'}")
    raise ConfigError(f"{where}: key '{key}' cannot be swept")  # pragma: no cover - covered above


# --------------------------------------------------------------------------------------
# Planning
# --------------------------------------------------------------------------------------
def _get(cfg: Any, key: str) -> Any:
    obj = cfg
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def _plain(value: Any) -> Any:
    return str(value) if isinstance(value, Path) else value


def _set(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    node = data
    for part in parts[:-1]:
        nxt = node.get(part)
        if not isinstance(nxt, dict):
            nxt = {}
            node[part] = nxt
        node = nxt
    node[parts[-1]] = value


def _show(value: Any) -> str:
    return json.dumps(_plain(value))


def _digest(obj: Any, n: int = HASH_LENGTH) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:n]


def stage_data(cfg: config.Config, blocks: Sequence[str], path: str | None = None) -> dict[str, Any]:
    """The config `blocks` (those a stage reads) as plain data; `paths` cut down to `path` if given."""
    data = config.select_blocks(cfg, blocks)
    if path is not None and "paths" in data:
        data["paths"] = [p for p in data["paths"] if p["name"] == path]
    return data


def _rebuild(base_cfg: config.Config, base: dict[str, Any], assign: Mapping[str, Any],
             cache: dict[Any, Any]) -> config.Config:
    """`base_cfg` with the dotted keys of `assign` set. Only the top-level entries they touch
    are rebuilt, through the ordinary checks (`check()` of every block included); `cache`
    holds the rebuilt entries, so that a block is built once per distinct set of its values."""
    fields = {f.name: (tp, info) for f, tp, info in config.block_fields(config.Config)}
    by_top: dict[str, list[tuple[str, Any]]] = {}
    for k, v in assign.items():
        by_top.setdefault(k.split(".")[0], []).append((k, _plain(v)))
    changes = {}
    for top, items in by_top.items():
        ck = (top, json.dumps(items))
        if ck not in cache:
            data = {top: copy.deepcopy(base[top])}
            for k, v in items:
                _set(data, k, v)
            tp, info = fields[top]
            cache[ck] = config.parse_value(tp, info, data[top], top)
        changes[top] = cache[ck]
    out = dataclasses.replace(base_cfg, **changes)
    out.check()  # the cross-block checks of Config (its sweep block is the default: no recursion)
    return out


def assign(cfg: config.Config, values: Mapping[str, Any], keys: Sequence[str] | None = None) -> config.Config:
    """`cfg` with the dotted keys of `values` set, through the ordinary config checks (a bad
    value is a one-line `ConfigError` naming the key). `keys`, when given, are the keys allowed
    (anything else is a `ConfigError` listing them)."""
    for k in values:
        if keys is not None and k not in keys:
            raise ConfigError(f"key '{k}' cannot be set here; allowed: {', '.join(keys)}")
    return _rebuild(cfg, cfg.to_dict(), values, {})


def scalar_keys(blocks: Sequence[str]) -> list[str]:
    """Every dotted scalar key of the top-level config entries `blocks`."""
    hints = config.type_hints(config.Config)
    out: list[str] = []
    for b in blocks:
        tp, _ = config.strip_optional(hints[b])
        out += _scalar_keys(tp, b) if config.is_block(tp) else ([b] if _is_scalar_type(tp) else [])
    return out


def plan(cfg: config.Config, stage_blocks: StageBlocks) -> Sweep | None:
    """Expand and check the config's sweep; None when `sweep.grid` is empty. `stage_blocks`
    maps each stage of `ALL_SWEPT_STAGES` to the blocks it reads (``{st:
    rich_ocp.cli.stage_blocks(st) for st in ALL_SWEPT_STAGES}``).

    Raises `ConfigError` (one line, naming the key) for a key that is unknown, not a scalar
    or in a block no swept stage reads, for a value its key does not allow, and for a grid
    larger than `sweep.max_points`. The result of the last few configs is cached (the
    Snakefile plans the sweep of one config several times).
    """
    blocks = tuple((st, tuple(stage_blocks[st])) for st in ALL_SWEPT_STAGES)
    try:
        return _plan_cached(cfg, blocks)
    except TypeError:  # an unhashable config (cannot happen with from_dict's): no cache
        return _plan(cfg, dict(blocks))


@functools.lru_cache(maxsize=4)
def _plan_cached(cfg: config.Config, blocks: tuple[tuple[str, tuple[str, ...]], ...]) -> Sweep | None:
    return _plan(cfg, dict(blocks))


def _plan(cfg: config.Config, stage_blocks: dict[str, tuple[str, ...]]) -> Sweep | None:
    sw = cfg.sweep
    if not sw.grid:
        return None
    keys = tuple(sw.grid)
    for key in keys:
        check_key(key, sw.simulate, stage_blocks)
    if sw.simulate and sw.path not in [p.name for p in cfg.paths]:
        raise ConfigError(f"sweep.path = {_show(sw.path)} is not in paths:; must be one of: "
                          f"{', '.join(p.name for p in cfg.paths)}")
    sizes = [len(sw.grid[k]) for k in keys]
    n = math.prod(sizes)
    if n > sw.max_points:
        raise ConfigError(f"sweep.grid has {n} points ({' x '.join(map(str, sizes))}); more than "
                          f"sweep.max_points = {sw.max_points}")
    base = cfg.to_dict()
    base.pop("sweep")
    base_cfg = config.from_dict(base)
    cache: dict[Any, Any] = {}
    # each value checked on its own first, so that the error names it
    axes: list[tuple[Any, ...]] = []
    for key in keys:
        vals = []
        for i, v in enumerate(sw.grid[key]):
            try:
                vals.append(_get(_rebuild(base_cfg, base, {key: v}, cache), key))
            except ConfigError as exc:
                raise ConfigError(f"sweep.grid[{key}][{i}] = {_show(v)}: {exc}") from None
        if len({json.dumps(_plain(x)) for x in vals}) != len(vals):
            raise ConfigError(f"sweep.grid[{key}] has repeated values {[_plain(x) for x in vals]}; "
                              "they must be distinct")
        axes.append(tuple(vals))
    width = max(3, len(str(n - 1)))
    ws_blocks = stage_blocks["workspace"]
    ws_keys = [k for k in keys if k.split(".")[0] in ws_blocks]
    base_ws = stage_data(base_cfg, ws_blocks)
    ws_of: dict[str, str | None] = {}
    points = []
    for i, combo in enumerate(itertools.product(*axes)):
        values = dict(zip(keys, combo))
        try:
            pcfg = _rebuild(base_cfg, base, values, cache)
        except ConfigError as exc:
            label = ", ".join(f"{k} = {_show(v)}" for k, v in values.items())
            raise ConfigError(f"sweep point {label}: {exc}") from None
        ws_id = json.dumps([_plain(values[k]) for k in ws_keys])
        if ws_id not in ws_of:
            ws = stage_data(pcfg, ws_blocks)
            ws_of[ws_id] = None if ws == base_ws else "w" + _digest(ws, 10)
        points.append(Point(id=f"p{i:0{width}d}", values=tuple(values.items()), cfg=pcfg,
                            workspace=ws_of[ws_id]))
    stages = swept_stages(sw.simulate)
    blocks: list[str] = []
    for st in stages:
        blocks += [b for b in stage_blocks[st] if b not in blocks]
    spec = {
        "version": SPEC_VERSION,
        "grid": [[k, [_plain(v) for v in vals]] for k, vals in zip(keys, axes)],  # a list: order matters
        "simulate": sw.simulate,
        **({"path": sw.path, "mode": sw.mode} if sw.simulate else {}),
        "base": {b: v for b, v in config.select_blocks(base_cfg, blocks).items() if b != "paths"},
    }
    if sw.simulate:
        spec["base"]["paths"] = stage_data(base_cfg, stage_blocks["simulate"], sw.path)["paths"]
    return Sweep(hash=_digest(spec), keys=keys, axes=tuple(axes), points=tuple(points),
                 stages=stages, blocks=tuple(blocks), spec=spec, stage_blocks=dict(stage_blocks))


def _sorted_keys(obj: Any, keep_order: bool = False) -> Any:
    if isinstance(obj, Mapping):
        items = list(obj.items()) if keep_order else sorted(obj.items())
        return {k: _sorted_keys(v) for k, v in items}
    if isinstance(obj, list):
        return [_sorted_keys(v) for v in obj]
    return obj


def stage_json(cfg: config.Config, blocks: Sequence[str]) -> str:
    """`--config-json` of a stage that reads `blocks`, like ``stage_config`` in
    workflow/rules/common.smk (keys sorted), except that ``sweep.grid`` keeps its order, which
    orders the points."""
    data = _sorted_keys(config.select_blocks(cfg, blocks))
    if "sweep" in data:
        data["sweep"]["grid"] = _sorted_keys(config.to_dict(cfg.sweep.grid), keep_order=True)
    return json.dumps(data)


def point_json(point: Point, stage: str, sweep: Sweep) -> str:
    """`--config-json` of a point's job of `stage` (the blocks it reads, sorted JSON; for the
    simulate stage, `paths` cut down to the swept path)."""
    path = sweep.spec.get("path") if stage == "simulate" else None
    return json.dumps(stage_data(point.cfg, sweep.stage_blocks[stage], path), sort_keys=True)


# --------------------------------------------------------------------------------------
# Summary
# --------------------------------------------------------------------------------------
def _pct(a: float | None, b: float | None) -> float:
    if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) or b <= 0:
        return math.nan
    return 100.0 * (a / b - 1.0)


def _num(x: Any) -> float:
    return math.nan if x is None else float(x)


def point_row(point: Point, grasp: Mapping[str, Any], sims: Mapping[str, Mapping[str, Any]] | None = None
              ) -> dict[str, Any]:
    """One row of summary.csv from the point's grasp summary.json (and its simulations'
    summaries, by variant)."""
    c = grasp["counts"]
    cmp_ = grasp["comparison"]
    opt, opt_n = grasp.get("optimal"), grasp.get("optimal_norich")
    row: dict[str, Any] = {"point": point.id}
    for k, v in point.values:
        row[k] = _plain(v)
    q_opt = _num(opt["q_g"]) if opt else math.nan
    q_opt_n = _num(opt_n["q_g"]) if opt_n else math.nan
    row.update({
        "workspace": point.workspace or "base",
        "samples": c["total"], "unreachable": c["unreachable"], "object_collision": c["object_collision"],
        "finger_collision": c["finger_collision"], "kept": c["kept"], "evaluated": c["evaluated"],
        "n_nondegenerate": cmp_["n_nondegenerate"], "n_nondegenerate_norich": cmp_["n_nondegenerate_norich"],
        "n_both": cmp_["n_both"],
        "q_g_opt": q_opt, "q_g_opt_norich": q_opt_n, "q_g_opt_gain_percent": _pct(q_opt, q_opt_n),
        "mean_q_g_both": _num(cmp_["mean_q_g_both"]), "mean_q_g_norich_both": _num(cmp_["mean_q_g_norich_both"]),
        "rich_gain_percent": _num(cmp_["mean_q_g_gain_percent"]),
        "fraction_rich_higher": _num(cmp_["fraction_rich_higher"]),
        "solver_failures": c.get("solver_failures", 0), "solver_failures_norich": c.get("solver_failures_norich", 0),
    })
    if sims is not None:
        r, nr = sims.get("rich", {}), sims.get("norich", {})
        f_r, f_n = _num(r.get("mean_total_force_N")), _num(nr.get("mean_total_force_N"))
        row.update({
            "sim_status": r.get("status", "missing"), "sim_status_norich": nr.get("status", "missing"),
            "rms_tip_error_mm": _num(r.get("rms_tip_error_mm")),
            "rms_tip_error_mm_norich": _num(nr.get("rms_tip_error_mm")),
            "mean_total_force_N": f_r, "mean_total_force_N_norich": f_n,
            "sim_force_reduction_percent": -_pct(f_r, f_n) if math.isfinite(_pct(f_r, f_n)) else math.nan,
        })
    return row


def summary_table(sweep: Sweep, points_dir: Path):
    """summary.csv as a DataFrame, from ``<points_dir>/<id>/grasp/summary.json`` (and
    ``<id>/sim/<mode>_<variant>_summary.json``); a missing file raises `UserError`."""
    import pandas as pd

    from rich_ocp.io import read_json

    rows = []
    for p in sweep.points:
        gpath = Path(points_dir) / p.id / "grasp" / "summary.json"
        if not gpath.exists():
            raise UserError(f"{gpath} not found: the grasp job of sweep point {p.id} has not run")
        sims = None
        if sweep.spec["simulate"]:
            sims = {}
            for v in SIM_VARIANTS:
                spath = Path(points_dir) / p.id / "sim" / f"{sweep.spec['mode']}_{v}_summary.json"
                if not spath.exists():
                    raise UserError(f"{spath} not found: the {v} simulation of sweep point {p.id} has not run")
                sims[v] = read_json(spath)
        rows.append(point_row(p, read_json(gpath), sims))
    cols = ["point", *sweep.keys, *SUMMARY_COLUMNS, *(SIM_COLUMNS if sweep.spec["simulate"] else ())]
    return pd.DataFrame(rows, columns=cols)


def sweep_record(sweep: Sweep) -> dict[str, Any]:
    """sweep.json: the hash, what it covers, and every point's values and workspace."""
    return {
        "hash": sweep.hash,
        "spec": sweep.spec,
        "stages": list(sweep.stages),
        "points": [{"id": p.id, "values": {k: _plain(v) for k, v in p.values},
                    "workspace": p.workspace or "base"} for p in sweep.points],
    }


def run_summary(cfg: config.Config, out_dir: Path, points_dir: Path, stage_blocks: StageBlocks,
                expect_hash: str | None = None) -> dict[str, Any]:
    """`rich-ocp sweep-summary`: summary.csv, sweep.json and the summary figure into `out_dir`."""
    from rich_ocp.figures import sweep as fig
    from rich_ocp.io import write_json

    sweep = plan(cfg, stage_blocks)
    if sweep is None:
        raise UserError("sweep.grid is empty: nothing to summarise (set sweep.grid, e.g. "
                        "--set 'sweep.grid={friction.mu: [0.5, 1.0]}')")
    if expect_hash is not None and sweep.hash != expect_hash:
        raise UserError(f"the config's sweep has hash {sweep.hash}, not {expect_hash}: pass the config "
                        "the sweep was run with")
    df = summary_table(sweep, points_dir)
    out_dir = Path(out_dir)
    df.to_csv(out_dir / "summary.csv", index=False, float_format="%.10g", na_rep="nan")
    write_json(out_dir / "sweep.json", sweep_record(sweep))
    fig.make(df, list(sweep.keys), out_dir)
    return {"hash": sweep.hash, "points": len(sweep.points), "keys": list(sweep.keys),
            "q_g_opt": [None if not math.isfinite(x) else x for x in df["q_g_opt"]],
            "rich_gain_percent": [None if not math.isfinite(x) else x for x in df["rich_gain_percent"]]}
