"""The paper's claims tested one by one, and why RICH's force saving is what it is.

Two stages:

``claims-sensitivity`` (:func:`run_sensitivity`)
    Quick writing simulations of ``claims.path`` (object mode by default) with and without
    RICH, one config change at a time (``claims.sensitivity``: c_max, paper normal force, pen
    mass, writing speed by default), each under the paper's LP (``sim.force_objective:
    margin``) and under the second LP (``margin_then_min_force``) at every
    ``claims.min_force_eps``. Writes ``sensitivity.csv``: one :func:`decomposition_row` per run.

``claims`` (:func:`run`)
    Gathers the pipeline's results (grasp summary, the simulations of every path, the
    disturbance table, the OCP comparison, the sensitivity table, the Fig. 2 hypothesis table,
    the grasp-task study) into ``force_decomposition.csv``, ``xi_decomposition.csv`` (the
    measured palm force taken apart into eq. (6)'s ``ξ*`` and the rest,
    :mod:`rich_ocp.study.xi_balance`), ``claims.csv``, ``headline.csv`` and ``summary.json``.

The force decomposition
-----------------------
Every logged LP force ``f`` (9,) satisfies ``G_f f = w̃`` (``w̃ = w_d − G_r f̃_r``, eqs. 7–8;
``w̃ = w_d`` without RICH). It splits into the *manipulation part* ``f_m = G_f^# w̃`` (the
least-norm forces producing ``w̃``, eq. 19) and the *internal part* ``f_i = f − f_m = N_f λ``
(in the null space of ``G_f``; what the LP adds to maximise its margin ``d``). The parts are
orthogonal, ``‖f‖² = ‖f_m‖² + ‖f_i‖²``. Everything is recomputed from the CSV row alone
(contacts, COM, ``w_d``, ``ξ``, ``p_r``, ``x_o``; see :mod:`rich_ocp.sim.schema`). Means are
over the *RICH-active* rows, ``x_oᵀ F_d > 0`` (the same test in both variants); the
"total force" is the sum of the three fingertip force magnitudes (Figs. 7–8's curve).

Verdicts
--------
Each claim is one entry of :data:`CLAIMS` (:class:`Claim`): its statement, the paper's, what it
measures on the gathered results (:func:`gather`), the named thresholds its rule compares the
measurement with, the rule (``reproduced``, ``partly`` or ``not reproduced``) and its figure.
``claims.csv`` and the report's table (:func:`claims_table`) and tests/test_claims.py are built
from the same entries. ``much smaller`` means a saving of at least ``claims.much_smaller_pct``
per cent (default 25 %).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rich_ocp.core.errors import ConfigError, UserError

log = logging.getLogger(__name__)

__all__ = [
    "XI_CORR_MIN",
    "CLOSED_LOOP_CLAIM",
    "FIG2_CLAIM",
    "FIG2_RAMP_TOL",
    "FIG2_SWEEP_AGREE",
    "fig2_row",
    "grasp_task_claim",
    "Claim",
    "CLAIMS",
    "CLAIMS_BY_KEY",
    "DECOMPOSITION_COLUMNS",
    "CLAIMS_COLUMNS",
    "VERDICTS",
    "SENSITIVITY_BLOCKS",
    "decompose",
    "decomposition_row",
    "settings",
    "run_sensitivity",
    "savings",
    "claims_table",
    "gather",
    "run",
]

DECOMPOSITION_COLUMNS = (
    "path", "mode", "variant", "setting", "objective", "status", "active_steps",
    "mean_total_force_N", "mean_manipulation_N", "mean_internal_N", "mean_w_tilde", "mean_w_d",
    "mean_force_norm_N", "mean_w_tilde_force_N", "mean_w_d_force_N", "mean_xi_N", "rms_tip_error_mm",
    "steps", "mean_total_force_all_N",
)
"""Columns of ``force_decomposition.csv`` and ``sensitivity.csv`` (docs/data.md). The norms of
``w̃`` and ``w_d`` are of the 6-vectors ``[F; M]`` (N and N m mixed, as the paper's wrench
norms); ``*_force_N`` their force parts; ``mean_total_force_all_N`` the mean over every step
(RICH-active or not)."""

XI_CORR_MIN = 0.9
"""The palm force follows eq. (6)'s ``ξ*`` when ``corr(xi_meas, xi*)`` over the RICH-active steps is at
least this (the ξ row's rule)."""

CLOSED_LOOP_CLAIM = "(closed loop) the LP with RICH survives larger pushes than the LP without RICH"
"""The disturbance stage's row: two feedback controllers under the same physics."""

FIG2_CLAIM = "a reaction force resists disturbances two active forces cannot"
"""The paper's Fig. 2 row (Sec. I), judged by :func:`fig2_row`."""


CLAIMS_COLUMNS = ("claim", "paper", "reproduced", "verdict", "figure")
VERDICTS = ("reproduced", "partly", "not reproduced")
SENSITIVITY_BLOCKS = ("friction", "paper", "wrench", "writing", "sim")
"""Blocks whose keys ``claims.sensitivity`` may set (and ``pen.mass``, the registered pen's)."""


# --------------------------------------------------------------------------------------
# The decomposition
# --------------------------------------------------------------------------------------
def _cols(df, names) -> np.ndarray:
    return df[list(names)].to_numpy(float)


def decompose(df) -> dict[str, np.ndarray]:
    """Per-row decomposition of a simulation CSV table (pandas): ``active`` (``x_oᵀ F_d > 0``),
    ``total`` (Σ‖f_i‖), ``norm`` (‖f‖), ``manipulation`` (‖G_f^# w̃‖), ``internal`` (‖f − G_f^# w̃‖),
    ``w_tilde``, ``w_d`` (6-vector norms), ``w_tilde_force``, ``w_d_force``, ``xi``, and the vectors
    ``f_m``, ``f_i`` (N, 9)."""
    from rich_ocp.core import rich

    P = _cols(df, [f"p{i}{a}" for i in (1, 2, 3) for a in "xyz"]).reshape(-1, 3, 3)
    com = _cols(df, ["com_x", "com_y", "com_z"])
    wd = _cols(df, [f"wd{k}" for k in range(6)])
    pr = _cols(df, ["pr_x", "pr_y", "pr_z"])
    xo = _cols(df, ["xo_x", "xo_y", "xo_z"])
    f = _cols(df, [f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"])
    xi = df["xi_pred"].to_numpy(float)
    wt = wd - rich.reaction_wrench(xi, com, pr, xo)
    fm = rich.min_norm_solution(P, com, wt)
    fi = f - fm
    return {
        "active": np.sum(xo * wd[:, :3], axis=1) > 0,
        "total": np.linalg.norm(f.reshape(-1, 3, 3), axis=2).sum(axis=1),
        "norm": np.linalg.norm(f, axis=1),
        "manipulation": np.linalg.norm(fm, axis=1),
        "internal": np.linalg.norm(fi, axis=1),
        "w_tilde": np.linalg.norm(wt, axis=1), "w_d": np.linalg.norm(wd, axis=1),
        "w_tilde_force": np.linalg.norm(wt[:, :3], axis=1), "w_d_force": np.linalg.norm(wd[:, :3], axis=1),
        "xi": xi, "f_m": fm, "f_i": fi,
    }


def _tip_rms_mm(df) -> float:
    pen = df["pen_down"].to_numpy(bool)
    e = np.linalg.norm(_cols(df, ["tip_x", "tip_y", "tip_z"]) - _cols(df, ["tip_des_x", "tip_des_y", "tip_des_z"]),
                       axis=1)[pen] * 1e3
    return float(np.sqrt(np.mean(e**2))) if e.size else float("nan")


def decomposition_row(df, **labels) -> dict[str, Any]:
    """Means of :func:`decompose` over the RICH-active rows of one run, with ``labels`` (path,
    mode, variant, setting, objective, status) in front (:data:`DECOMPOSITION_COLUMNS`)."""
    d = decompose(df)
    a = d["active"]

    def m(key):
        return float(np.mean(d[key][a])) if a.any() else float("nan")

    row = {k: labels.get(k, "") for k in ("path", "mode", "variant", "setting", "objective", "status")}
    row.update({
        "active_steps": int(a.sum()), "mean_total_force_N": m("total"), "mean_manipulation_N": m("manipulation"),
        "mean_internal_N": m("internal"), "mean_w_tilde": m("w_tilde"), "mean_w_d": m("w_d"),
        "mean_force_norm_N": m("norm"), "mean_w_tilde_force_N": m("w_tilde_force"),
        "mean_w_d_force_N": m("w_d_force"), "mean_xi_N": m("xi"), "rms_tip_error_mm": _tip_rms_mm(df),
        "steps": int(len(a)), "mean_total_force_all_N": float(np.mean(d["total"])) if len(a) else float("nan"),
    })
    return row


def objective_label(force_objective: str, eps: float) -> str:
    return "margin" if force_objective == "margin" else f"min_force eps={eps:g}"


# --------------------------------------------------------------------------------------
# Sensitivity
# --------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Setting:
    """One sensitivity run's config change: ``name`` (``default`` or ``key=value``)."""

    name: str
    values: Mapping[str, Any]


def _allowed_keys() -> list[str]:
    from rich_ocp.study import sweep

    return ["pen.mass"] + [k for k in sweep.scalar_keys(SENSITIVITY_BLOCKS)
                           if k not in ("sim.force_objective", "sim.min_force_eps")]


def settings(cfg) -> list[Setting]:
    """``default`` and one setting per value of ``claims.sensitivity`` that differs from the
    configured one (a value equal to it *is* the default run, reported under both names by
    :func:`run_sensitivity`); bad keys or values raise a one-line `ConfigError`."""
    from rich_ocp.study import sweep

    allowed = _allowed_keys()
    out = [Setting("default", {})]
    for key, vals in cfg.claims.sensitivity.items():
        if not vals:            # an empty list drops a key (config files merge into this map)
            continue
        if key not in allowed:
            raise ConfigError(f"claims.sensitivity: key '{key}' cannot be varied; allowed: {', '.join(allowed)}")
        for v in vals:
            if key == "pen.mass":
                if not (isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < float(v) <= 1):
                    raise ConfigError(f"claims.sensitivity[pen.mass] = {v!r}; allowed: a number in (0, 1] (kg)")
            else:
                sweep.assign(cfg, {key: v}, allowed)  # checks the value
            out.append(Setting(f"{key}={v:g}" if isinstance(v, float) else f"{key}={v}", {key: v}))
    return out


def _current(cfg, reg, key: str) -> Any:
    if key == "pen.mass":
        return float(reg.pen_mass)
    obj = cfg
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def _cut_plan(plan, t_end: float | None):
    if t_end is None:
        return plan
    n = min(len(plan.t), int(np.floor(t_end / plan.dt + 1e-9)) + 1)
    return dataclasses.replace(plan, t=plan.t[:n], pos=plan.pos[:n], vel=plan.vel[:n], acc=plan.acc[:n],
                               pen_down=plan.pen_down[:n], stroke=plan.stroke[:n], paper_xy=plan.paper_xy[:n],
                               height_mm=plan.height_mm[:n])


def _setting_inputs(cfg, base_inputs, st: Setting, cc, base_dir: Path):
    """One setting's config and simulation inputs (the plan cut to ``claims.max_plan_s``), and
    whether its values are the configured ones (then its runs are the default's)."""
    from rich_ocp.study import sweep

    same = bool(st.values) and all(_current(cfg, base_inputs.reg, k) == v for k, v in st.values.items())
    cfg_s = sweep.assign(cfg, {k: v for k, v in st.values.items() if k != "pen.mass"}) if st.values else cfg
    reg = base_inputs.reg
    if "pen.mass" in st.values:
        reg = dataclasses.replace(reg, pen_mass=float(st.values["pen.mass"]))
    inputs = base_inputs
    if st.values and not same:
        from rich_ocp.sim.inputs import make_plan

        inputs = dataclasses.replace(base_inputs, reg=reg, plan=make_plan(cfg_s, reg, cc.path, base_dir))
    return cfg_s, dataclasses.replace(inputs, plan=_cut_plan(inputs.plan, cc.max_plan_s)), same


def _sensitivity_row(inputs, cfg_o, st: Setting, label: str, mode: str, variant: str, path: str) -> dict[str, Any]:
    """One sensitivity run: its :func:`decomposition_row` and LP fallbacks (a run that is not
    ``ok`` is logged)."""
    from rich_ocp import sim

    try:
        sr = sim.simulate(inputs, cfg_o, mode=mode, rich=variant == "rich")
    except ValueError as exc:
        raise UserError(f"claims sensitivity {st.name} {mode}: {exc}") from None
    status = sr.summary["status"]
    if status != "ok":
        log.warning("claims sensitivity %s %s %s %s: %s (%s)", st.name, label, mode, variant, status,
                    sr.summary.get("failure_reason", ""))
    row = decomposition_row(sr.rows, path=path, mode=mode, variant=variant, setting=st.name, objective=label,
                            status=status)
    row["lp_fallbacks"] = int(sr.summary.get("lp_fallbacks", 0))
    return row


def run_sensitivity(cfg, out_dir: Path, *, registration: Path, grasp: Path | None,
                    base_dir: Path = Path(".")) -> dict:
    """The ``claims-sensitivity`` stage: writes ``sensitivity.csv`` and ``sensitivity.json``."""
    import pandas as pd

    from rich_ocp.study import sweep
    from rich_ocp.core.io import write_json
    from rich_ocp.core.progress import Progress
    from rich_ocp.sim.inputs import load_inputs

    cc = cfg.claims
    sets = settings(cfg)
    base_inputs = load_inputs(cfg, registration, grasp, cc.path, base_dir)
    objectives = [("margin", float(cfg.sim.min_force_eps))] + [("margin_then_min_force", float(e))
                                                                for e in cc.min_force_eps]
    rows: list[dict] = []
    failures = 0
    t0 = time.perf_counter()
    done: dict[tuple, dict] = {}
    with Progress(len(sets) * len(objectives) * len(cc.modes) * 2, f"claims sensitivity {cc.path}") as prog:
        for st in sets:
            cfg_s, inputs, same = _setting_inputs(cfg, base_inputs, st, cc, base_dir)
            for obj, eps in objectives:
                cfg_o = sweep.assign(cfg_s, {"sim.force_objective": obj, "sim.min_force_eps": eps})
                label = objective_label(obj, eps)
                for mode in cc.modes:
                    for variant in ("rich", "norich"):
                        key = (label, mode, variant)
                        if same and key in done:      # the value is the configured one: the default run
                            rows.append({**done[key], "setting": st.name})
                        else:
                            rows.append(_sensitivity_row(inputs, cfg_o, st, label, mode, variant, cc.path))
                            failures += rows[-1]["status"] != "ok"
                            if st.name == "default":
                                done.setdefault(key, rows[-1])
                        prog.update(1)
    table = pd.DataFrame(rows, columns=[*DECOMPOSITION_COLUMNS, "lp_fallbacks"])
    table.to_csv(out_dir / "sensitivity.csv", index=False, float_format="%.6g")
    summary = {"path": cc.path, "modes": list(cc.modes), "settings": [s.name for s in sets],
               "objectives": [objective_label(o, e) for o, e in objectives], "runs": len(rows),
               "failed_runs": int(failures), "max_plan_s": cc.max_plan_s,
               "wall_time_s": time.perf_counter() - t0}
    write_json(out_dir / "sensitivity.json", summary)
    log.info("claims sensitivity: %d runs (%d not ok) in %.1f s", len(rows), failures, summary["wall_time_s"])
    return summary


# --------------------------------------------------------------------------------------
# Savings and verdicts
# --------------------------------------------------------------------------------------
def _pct_saving(rich: float, norich: float) -> float:
    """Per cent by which ``rich`` is below ``norich`` (positive: RICH needs less)."""
    if not (math.isfinite(rich) and math.isfinite(norich)) or norich == 0:
        return float("nan")
    return 100.0 * (1.0 - rich / norich)


def savings(table) -> "Any":
    """RICH's effect per (path, mode, setting, objective) of a decomposition table: savings in
    per cent of the total force, the manipulation part, the internal part, and the change of
    ``‖w̃‖`` against ``‖w_d‖`` (both of the rich run)."""
    import pandas as pd

    out = []
    for keys, g in table.groupby(["path", "mode", "setting", "objective"], sort=False):
        r, n = g[g.variant == "rich"], g[g.variant == "norich"]
        if r.empty or n.empty:
            continue
        r, n = r.iloc[0], n.iloc[0]
        out.append({
            **dict(zip(["path", "mode", "setting", "objective"], keys)),
            "status_rich": r.status, "status_norich": n.status,
            "active_fraction": r.active_steps / r.steps if r.steps else float("nan"),
            "total_rich_N": r.mean_total_force_N, "total_norich_N": n.mean_total_force_N,
            "saving_total_pct": _pct_saving(r.mean_total_force_N, n.mean_total_force_N),
            "saving_total_all_steps_pct": _pct_saving(r.mean_total_force_all_N, n.mean_total_force_all_N),
            "saving_manipulation_pct": _pct_saving(r.mean_manipulation_N, n.mean_manipulation_N),
            "saving_internal_pct": _pct_saving(r.mean_internal_N, n.mean_internal_N),
            "w_tilde_vs_w_d_pct": 100.0 * (r.mean_w_tilde / r.mean_w_d - 1.0) if r.mean_w_d else float("nan"),
            "manipulation_share_norich": n.mean_manipulation_N / n.mean_force_norm_N if n.mean_force_norm_N else
            float("nan"),
        })
    return pd.DataFrame(out)


def _fmt(x: float, nd: int = 1) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{nd}f}"


def _verdict(all_ok: bool, some_ok: bool) -> str:
    return "reproduced" if all_ok else ("partly" if some_ok else "not reproduced")


_CAUSES = {
    "fingertips": "the fingertips' measured forces differ from the LP's (fingertip contact dynamics)",
    "paper": "the paper's measured force differs from eq. (17)'s",
    "inertia": "the pen accelerates other than commanded (pen inertia)",
    "other_contacts": "other hand contacts (ring finger, proximal links) push the pen",
    "residual": "a force the log does not hold",
}
_TAKERS = {
    "fingertips": "the fingertips", "paper": "the paper's reaction", "inertia": "the pen's acceleration",
    "other_contacts": "the other hand contacts", "residual": "the unlogged forces",
}
OTHER_CONTACT_NONE_N = 1e-3
"""N: other hand contacts (ring finger, proximal links) count as touching the pen when the RMS of
their force along x_o exceeds this (no force of interest is below 1 mN)."""


def _hand_cause(dec) -> str:
    """The measured cause of the hand-mode mismatch ``xi_meas − xi*`` (:mod:`rich_ocp.study.xi_balance`'s
    table ``dec``): the term with the largest variance share over the hand-mode runs' RICH-active
    steps, the one with the most negative share (what takes it up), and whether any other hand
    contact touches the pen; "" without hand-mode runs."""
    from rich_ocp.study import xi_balance as X

    if dec is None or not len(dec) or "hand" not in set(dec["mode"]):
        return ""
    hand = dec[(dec["mode"] == "hand") & (dec.subset == "rich_active")]
    shares = {t: float(hand[f"share_{t}"].mean()) for t in X.TERMS[:-1]}
    main = max(shares, key=lambda t: shares[t])
    taker = min(shares, key=lambda t: shares[t])
    txt = _CAUSES[main]
    if shares[taker] < 0:
        txt += f", and {_TAKERS[taker]} takes up most of it"
    if float(hand["rms_other_contacts_N"].max()) <= OTHER_CONTACT_NONE_N:
        txt += "; the ring finger and the proximal links do not touch the pen"
    return txt


def _xi_cause(dec) -> str:
    """The ξ row's addition: the hand-mode correlations of the three subsets, the variance shares
    and the cause (:func:`_hand_cause`)."""
    from rich_ocp.study import xi_balance as X

    cause = _hand_cause(dec)
    if not cause:
        return ""
    return (f"; hand mode taken apart (the pen's Newton-Euler equation along x_o, measured forces): "
            f"{X.describe(dec.to_dict('records'))}; cause: {cause}")


FIG2_RAMP_TOL = 0.05
"""The minimal model agrees with Fig. 2 when each case's measured ramp break (the ratio
``|f_e|/|f_f|`` at which it starts to move) is within this fraction of the predicted one (and
both are absent for the loading case), and its largest held pulse equals the predicted one."""

FIG2_SWEEP_AGREE = 0.9
"""The writing hand agrees with Fig. 2 when at least this fraction of the constant-disturbance
sweep's cells (frozen grip, with and without the palm, along the palm's line) is held or moves
as predicted."""


FIG2_RAMP_FLOOR = 0.05
"""|f_e|/|f_f|: the ramp-break tolerance :data:`FIG2_RAMP_TOL` is a fraction of the predicted break,
but of at least this (a break predicted near 0, the two active forces', is not judged to 1e-3)."""

FIG2_PULSE_TOL = 1e-9
"""|f_e|/|f_f|: the largest held pulse equals the predicted one when they differ by at most this
(both are grid values of the same pulse sequence; the tolerance is round-off)."""

GRASP_SAMPLES_PAPER = 64000
"""The paper's number of fingertip-contact samples (Sec. III-B: 8 radial × 5 axial contact points
per finger, (8 · 5)³ for three fingers)."""
GRASP_KEPT_PAPER = 2500
"""The paper's samples kept by the collision filter (Sec. III-B: "reduces the number of samples to
2,500")."""
GRASP_KEPT_TOL = 0.2
"""The kept count reproduces "about 2,500" when within this fraction of it."""

Q_G_HIGHER_FRACTION = 0.9
"""RICH raises Q_g when it is higher on at least this fraction of the samples non-degenerate with
and without RICH (and higher on average)."""

TIP_RMS_MAX_MM = 0.3
"""mm: the hand writes the path when every run is ``ok`` with an RMS tip error (pen down) of at
most this."""

DISTURBANCE_MARGIN_RESOLUTIONS = 2.0
"""One variant survives a larger pulse than the other when its limit is larger by more than this
many search resolutions (``disturbance.resolution_N``; the limits are known to one resolution)."""
DISTURBANCE_BETTER_SHARE = 0.5
"""The closed-loop row is reproduced when RICH survives a larger pulse in at least this share of
the (mode, direction) pairs, and a smaller one in none."""

GRASP_TASK_RHO = -0.5
"""Q_g "predicts" a cost when Spearman's ρ(Q_g, OCP torque effort) is at most this (a higher Q_g
goes with a lower effort)."""
GRASP_TASK_SAVING_PCT = 10.0
"""... and the task optimum saves less than this over the Q_g optimum."""

ROBUST_EFFORT_RATIO = 0.2
"""The MPC's torque effort "less than the per-step LP's" in the closed-loop optimal-control row:
at most this fraction of the hand-mode RICH LP's, on the nominal plant."""
ROBUST_PULSE_RESOLUTIONS = 1.0
"""The MPC survives a pulse "at least as large as the LP's" along a direction when its largest
survivable pulse is at least the LP's minus this many search resolutions
(``disturbance.resolution_N``), or a lower bound at the LP's value."""

CONFIGURED_THRESHOLDS = {"much_smaller_pct": "claims.much_smaller_pct"}
"""Thresholds that are config keys, not constants: "much smaller" is a saving of at least
``claims.much_smaller_pct`` per cent (default 25 %; the gathered results' ``much_smaller_pct``)."""


@dataclasses.dataclass(frozen=True)
class Claim:
    """One claim, one row of ``claims.csv``: ``statement`` (the ``claim`` column), ``paper`` (what
    the paper says), ``figure``; ``stages`` whose results it reads (the claims stage's inputs:
    ``sim``, ``grasp``, ``sensitivity``, ``hypothesis``, ``disturbance``, ``ocp``,
    ``grasp_task``, ``robustness``); ``thresholds``, the names of the module's constants its rule compares with
    (or of a configured threshold, :data:`CONFIGURED_THRESHOLDS`).

    ``measure(ctx)`` takes the gathered results (:func:`gather`) to the measurement (a dict; None
    when its inputs were not given: the row is left out); ``rule(m, th)`` the measurement and the
    thresholds' values to ``(holds everywhere, holds somewhere)``, hence ``reproduced``,
    ``partly`` or ``not reproduced``; ``report(m, th)`` the ``reproduced`` column. ``statement``
    and ``figure`` are format strings over the thresholds' values and the measurement's keys.
    ``best``: the best verdict the rule can give (``partly`` for a scope the paper does not
    state)."""

    key: str
    statement: str
    paper: str
    figure: str
    stages: tuple[str, ...]
    thresholds: tuple[str, ...]
    measure: Callable[[Mapping[str, Any]], dict[str, Any] | None]
    rule: Callable[[Mapping[str, Any], Mapping[str, float]], tuple[bool, bool]]
    report: Callable[[Mapping[str, Any], Mapping[str, float]], str]
    best: str = "reproduced"

    def limits(self, ctx: Mapping[str, Any]) -> dict[str, float]:
        """The thresholds' values: the module's constants, the configured ones from ``ctx``."""
        return {n: float(ctx[n]) if n in CONFIGURED_THRESHOLDS else globals()[n] for n in self.thresholds}

    def verdict(self, m: Mapping[str, Any], th: Mapping[str, float]) -> str:
        return _verdict(*self.rule(m, th))

    def row(self, ctx: Mapping[str, Any]) -> dict[str, str] | None:
        """The ``claims.csv`` row (:data:`CLAIMS_COLUMNS`) on the gathered results ``ctx``."""
        m = self.measure(ctx)
        if m is None:
            return None
        th = self.limits(ctx)
        names = {**m, **th}
        return {"claim": self.statement.format(**names), "paper": self.paper, "reproduced": self.report(m, th),
                "verdict": self.verdict(m, th), "figure": self.figure.format(**names)}


def _all_any(values, threshold: float) -> tuple[bool, bool]:
    ok = np.asarray(values, float) >= threshold
    return bool(np.all(ok)), bool(np.any(ok))


# --- the grasp stage (Fig. 5) ---------------------------------------------------------
def _grasp_counts(ctx) -> dict[str, Any] | None:
    g = ctx.get("grasp")
    if not g:
        return None
    c = g["counts"]
    return {"total": int(c["total"]), "kept": int(c["kept"]), "holdable": int(c.get("holdable", 0))}


def _grasp_counts_rule(m, th) -> tuple[bool, bool]:
    samples = m["total"] == th["GRASP_SAMPLES_PAPER"]
    close = abs(m["kept"] - th["GRASP_KEPT_PAPER"]) / th["GRASP_KEPT_PAPER"] <= th["GRASP_KEPT_TOL"]
    return samples and close, samples


def _grasp_counts_report(m, th) -> str:
    return (f"{m['total']:,} samples; {m['kept']:,} kept ({100 * m['kept'] / m['total']:.1f} %); "
            f"{m['holdable']} holdable")


def _q_g(ctx) -> dict[str, Any] | None:
    g = ctx.get("grasp")
    if not g:
        return None
    cmp = g["comparison"]
    return {"mean_norich": cmp["mean_q_g_norich_both"], "mean_rich": cmp["mean_q_g_both"], "n_both": int(cmp["n_both"]),
            "fraction_higher": float(cmp["fraction_rich_higher"]), "n_nondegenerate_norich":
            cmp["n_nondegenerate_norich"], "n_nondegenerate": cmp["n_nondegenerate"]}


def _q_g_rule(m, th) -> tuple[bool, bool]:
    higher = m["mean_rich"] > m["mean_norich"]
    return m["fraction_higher"] >= th["Q_G_HIGHER_FRACTION"] and higher, higher


def _q_g_report(m, th) -> str:
    return (f"mean Q_g {m['mean_norich']:.3f} -> {m['mean_rich']:.3f} over the {m['n_both']} samples non-degenerate "
            f"both ways; higher on {100 * m['fraction_higher']:.0f} %; non-degenerate {m['n_nondegenerate_norich']} "
            f"-> {m['n_nondegenerate']}")


# --- the simulations: RICH's saving (Figs. 7-8) ----------------------------------------
def _default_savings(ctx, column: str) -> dict[str, Any] | None:
    """``column`` of the default runs under the paper's LP, per (path, mode) (:func:`savings`)."""
    sv = ctx.get("savings")
    d = sv[(sv.setting == "default") & (sv.objective == "margin")] if sv is not None and len(sv) else None
    if d is None or not len(d):
        return None
    return {"runs": [f"{r.path} {r['mode']}" for _, r in d.iterrows()], "saving_pct": d[column].to_numpy(),
            "w_tilde_vs_w_d_pct": d.w_tilde_vs_w_d_pct.to_numpy()}


def _saving_rule(m, th) -> tuple[bool, bool]:
    return _all_any(m["saving_pct"], th["much_smaller_pct"])


def _listing(m) -> str:
    return "; ".join(f"{run} {-s:+.1f} %" for run, s in zip(m["runs"], m["saving_pct"]))


def _manipulation_report(m, th) -> str:
    wt = m["w_tilde_vs_w_d_pct"]
    return (f"manipulation part: {_listing(m)}; ||w~|| vs ||w_d||: {np.nanmin(wt):+.0f} to {np.nanmax(wt):+.0f} % "
            "(the palm's moment arm replaces finger moments)")


def _second_lp(ctx) -> dict[str, Any] | None:
    """The total-force saving of the default setting under the second LP (every eps), from the
    sensitivity runs."""
    ss = ctx.get("sensitivity_savings")
    if ss is None or not len(ss):
        return None
    mf = ss[(ss.setting == "default") & (ss.objective != "margin")]
    if not len(mf):
        return None
    return {"runs": [f"{r.objective} {r['mode']}" for _, r in mf.iterrows()],
            "saving_pct": mf.saving_total_pct.to_numpy()}


def _sensitivity(ctx) -> dict[str, Any] | None:
    ss = ctx.get("sensitivity_savings")
    return {"savings": ss} if ss is not None and len(ss) else None


def _conditions_rule(m, th) -> tuple[bool, bool]:
    return False, bool((m["savings"].saving_total_pct >= th["much_smaller_pct"]).any())


def _conditions_report(m, th) -> str:
    ss = m["savings"]
    big = ss[ss.saving_total_pct >= th["much_smaller_pct"]]
    ok = ss[(ss.status_rich == "ok") & (ss.status_norich == "ok")]
    best = ok.loc[ok.saving_total_pct.idxmax()] if len(ok) else None
    where = "; ".join(sorted({f"{r.setting} ({r.objective})" for _, r in big.iterrows()})) if len(big) else "no setting"
    never = sorted({r.setting for _, r in ss.iterrows() if r.active_fraction == 0})
    return ((f"{where}; largest: {_fmt(best.saving_total_pct)} % at {best.setting} ({best.objective})"
             if best is not None else "no run succeeded")
            + (f"; RICH never active (x_o F_d <= 0 on every step) at {', '.join(never)}" if never else ""))


# --- the simulations: the palm force and the writing (Figs. 6-8) ------------------------
def _xi(ctx) -> dict[str, Any] | None:
    sims = ctx.get("sim_summaries") or {}
    xi = {(p, m): s.get("xi_corr", float("nan")) for (p, m, v), s in sims.items() if v == "rich"}
    return {"corr": xi, "cause": _xi_cause(ctx.get("xi_decomposition"))} if xi else None


def _xi_rule(m, th) -> tuple[bool, bool]:
    lim = th["XI_CORR_MIN"]
    obj = [c for (p, mode), c in m["corr"].items() if mode == "object"]
    return all(c >= lim for c in m["corr"].values()), bool(obj) and all(c >= lim for c in obj)


def _xi_report(m, th) -> str:
    return ("corr(xi_meas, xi*): " + "; ".join(f"{p} {mode} {_fmt(c, 2)}" for (p, mode), c in sorted(m["corr"].items()))
            + m["cause"])


def _writing(ctx) -> dict[str, Any] | None:
    runs = sorted((ctx.get("sim_summaries") or {}).items())
    if not runs:
        return None
    return {"rms_mm": [s.get("rms_tip_error_mm", float("nan")) for _, s in runs],
            "ok": [s.get("status") == "ok" for _, s in runs]}


def _writing_rule(m, th) -> tuple[bool, bool]:
    return all(m["ok"]) and max(m["rms_mm"]) <= th["TIP_RMS_MAX_MM"], any(m["ok"])


def _writing_report(m, th) -> str:
    return (f"{sum(m['ok'])}/{len(m['ok'])} runs ok; RMS tip error {min(m['rms_mm']):.3f}-{max(m['rms_mm']):.3f} mm")


# --- the hypothesis stage (Fig. 2) ----------------------------------------------------
def _fig2(ctx) -> dict[str, Any] | None:
    """The minimal model's ramp breaks and held pulses per case, the writing hand's sweep cells
    held or moving as predicted, and the frozen grips' pulse table (the hypothesis stage's
    tables, :func:`_read_hypothesis`)."""
    h = ctx.get("hypothesis")
    if h is None:
        return None
    mt, sw, tb = h["minimal_table"], h["sweep"], h["table"]
    cases = [(str(r.case), float(r.ramp_break_measured), float(r.ramp_break_predicted), float(r.pulse_held_measured),
              float(r.pulse_held_predicted)) for _, r in mt.iterrows()]
    held = sw["held"].astype(str).str.lower() == "true"
    pred = sw["predicted_held"].astype(str).str.lower() == "true"
    pulses = []
    for mode, g in tb[tb.variant.astype(str).str.startswith("frozen")].groupby("mode", sort=False):
        piv = g.pivot_table(index="direction", columns="variant", values="max_pulse_N", aggfunc="first")
        pulses.append(f"{mode}: " + ", ".join(
            f"{k} {piv.loc[k].get('frozen_palm', float('nan')):.2f}/{piv.loc[k].get('frozen_nopalm', float('nan')):.2f}"
            for k in piv.index))
    return {"cases": cases, "agree": float((held == pred).mean()) if len(sw) else float("nan"), "cells": len(sw),
            "pulses": pulses}


def _fig2_case_ok(case, th) -> bool:
    _, meas, pred, pulse_meas, pulse_pred = case
    ramp_ok = (math.isnan(meas) and math.isnan(pred)) or (
        math.isfinite(meas) and math.isfinite(pred)
        and abs(meas - pred) <= th["FIG2_RAMP_TOL"] * max(pred, th["FIG2_RAMP_FLOOR"]))
    return bool(ramp_ok and abs(pulse_meas - pulse_pred) <= th["FIG2_PULSE_TOL"])


def _fig2_rule(m, th) -> tuple[bool, bool]:
    ok_min = all(_fig2_case_ok(c, th) for c in m["cases"])
    hand_ok = math.isfinite(m["agree"]) and m["agree"] >= th["FIG2_SWEEP_AGREE"]
    return ok_min and hand_ok, ok_min


def _fig2_report(m, th) -> str:
    def brk(x):
        return "never" if math.isnan(x) else f"{x:.3f}"

    cells = [f"{case} breaks at {brk(meas)} (predicted {brk(pred)})" for case, meas, pred, _, _ in m["cases"]]
    return (f"minimal model, |f_e|/|f_f|: {'; '.join(cells)}; writing hand, frozen forces, constant disturbance on "
            f"the palm's line: {m['agree']:.0%} of {m['cells']} cells as predicted; frozen grips' largest pulse at the "
            f"tip, palm/no palm [N]: {' | '.join(m['pulses'])}")


# --- the disturbance stage -------------------------------------------------------------
def _closed_loop(ctx) -> dict[str, Any] | None:
    """The largest survivable pulse with and without RICH per (mode, direction), and the search's
    resolution."""
    dist = ctx.get("disturbance")
    if dist is None or not len(dist):
        return None
    pairs = []
    for (mode, direction), g in dist.groupby(["mode", "direction"], sort=False):
        r, nr = g[g.variant == "rich"].max_pulse_N, g[g.variant == "norich"].max_pulse_N
        if not (r.empty or nr.empty):
            pairs.append((float(r.iloc[0]), float(nr.iloc[0])))
    parts = []
    for mode, g in dist.groupby("mode", sort=False):
        r = g[g.variant == "rich"].set_index("direction").max_pulse_N
        nr = g[g.variant == "norich"].set_index("direction").max_pulse_N
        parts.append(f"{mode}: " + ", ".join(f"{d} {r[d]:.2f}/{nr[d]:.2f}" for d in r.index if d in nr.index))
    return {"pairs": pairs, "resolution_N": float(ctx.get("disturbance_resolution_N", 0.05)), "parts": parts}


def _closed_loop_counts(m, th) -> tuple[int, int, int]:
    """(pairs where RICH survives a larger pulse, a smaller one, all pairs)."""
    margin = th["DISTURBANCE_MARGIN_RESOLUTIONS"] * m["resolution_N"]
    better = sum(a > b + margin for a, b in m["pairs"])
    worse = sum(a < b - margin for a, b in m["pairs"])
    return better, worse, len(m["pairs"])


def _closed_loop_rule(m, th) -> tuple[bool, bool]:
    better, worse, n = _closed_loop_counts(m, th)
    return better >= th["DISTURBANCE_BETTER_SHARE"] * n and worse == 0, better > worse


def _closed_loop_report(m, th) -> str:
    better, worse, n = _closed_loop_counts(m, th)
    return (f"largest survivable pulse, RICH/no RICH [N]: {' | '.join(m['parts'])}; RICH larger in {better}/{n}, "
            f"smaller in {worse}/{n}")


# --- the OCP (Sec. V) -------------------------------------------------------------------
def _ocp(ctx) -> dict[str, Any] | None:
    """The OCP's torque effort and mean total force against the hand-mode LP's (planned, and as
    applied in the MuJoCo replay when the comparison has that row; :func:`_ocp_record`)."""
    ocp = ctx.get("ocp")
    if not ocp or ocp.get("torque_effort_ocp") is None or ocp.get("torque_effort_lp") is None:
        return None
    return {"effort_ocp": ocp["torque_effort_ocp"], "effort_lp": ocp["torque_effort_lp"],
            "effort_replay": ocp.get("torque_effort_replay"), "force_ocp": ocp.get("force_ocp"),
            "force_lp": ocp.get("force_lp"), "force_replay": ocp.get("force_replay"), "path": ocp.get("path", ""),
            "status": ocp.get("status", ""), "success": bool(ocp.get("success", True))}


def _ocp_rule(m, th) -> tuple[bool, bool]:
    less = bool(m["effort_ocp"] < m["effort_lp"]) and (m["effort_replay"] is None
                                                       or bool(m["effort_replay"] < m["effort_lp"]))
    return less and m["success"], less


def _ocp_report(m, th) -> str:
    er = m["effort_replay"]
    replay = "" if er is None else f"; applied in the MuJoCo replay {er:.4g} N^2 m^2 s, {_fmt(m['force_replay'], 2)} N"
    return (f"{m['path']}: torque effort {m['effort_ocp']:.4g} vs {m['effort_lp']:.4g} N^2 m^2 s; mean total force "
            f"{_fmt(m['force_ocp'], 2)} vs {_fmt(m['force_lp'], 2)} N{replay}; OCP status {m['status']}")


# --- the grasp-task study ---------------------------------------------------------------
def _grasp_task(ctx) -> dict[str, Any] | None:
    """Per path Spearman's ρ of Q_g with the OCP's effort (and with the LP's effort and the
    smallest friction margin, quoted), the task optimum's saving over the Q_g optimum (the
    study's ``summary.json``)."""
    gt = ctx.get("grasp_task")
    if not gt:
        return None
    sp = gt.get("spearman") or {}
    paths = list(gt.get("paths") or sp)
    if not paths:
        return None
    margin = ("lp" if gt.get("margin_from") == "hand_lp" else "ocp") + "_min_friction_margin_N"

    def rho(p, col):
        d = sp.get(p, {}).get(col) or {}
        return float("nan") if d.get("rho") is None else float(d["rho"]), int(d.get("n", 0))

    ov = gt.get("overall") or {}
    to = ov.get("task_optimum")
    return {"paths": paths, "rho": {p: rho(p, "ocp_torque_effort_Nm2s") for p in paths},
            "rho_lp": {p: rho(p, "lp_torque_effort_Nm2s")[0] for p in paths},
            "rho_margin": {p: rho(p, margin)[0] for p in paths}, "task_optimum": to,
            "q_g_optimum": ov.get("q_g_optimum"),
            "saving_pct": float("nan") if not to else float(to.get("saving_percent", float("nan"))),
            "available": int((gt.get("counts") or {}).get("available", 0)),
            "min_margin_N": gt.get("min_margin_N", float("nan")),
            "margin_from": "LP" if gt.get("margin_from", "hand_lp") == "hand_lp" else "OCP"}


def _grasp_task_rule(m, th) -> tuple[bool, bool]:
    predicts = all(m["rho"][p][0] <= th["GRASP_TASK_RHO"] for p in m["paths"])
    small = (m["task_optimum"] is not None and math.isfinite(m["saving_pct"])
             and m["saving_pct"] < th["GRASP_TASK_SAVING_PCT"])
    return predicts and small, predicts or small


def _grasp_task_report(m, th) -> str:
    rho_txt = "; ".join(f"{p} {_fmt(m['rho'][p][0], 2)} (with the hand-mode LP's effort {_fmt(m['rho_lp'][p], 2)}, "
                        f"with the {m['margin_from']}'s smallest margin {_fmt(m['rho_margin'][p], 2)}; "
                        f"n = {m['rho'][p][1]})" for p in m["paths"])
    to, qo = m["task_optimum"], m["q_g_optimum"]
    if to is None:
        opt_txt = f"no grasp keeps a friction margin >= {m['min_margin_N']:g} N"
    elif qo is not None and to["point"] == qo["point"]:
        opt_txt = "the task optimum is the Q_g optimum"
    else:
        opt_txt = (f"task optimum sample {to['sample_id']} (Q_g rank {to['rank']}) needs {_fmt(m['saving_pct'])} % "
                   f"less OCP effort than the Q_g optimum (sample {qo['sample_id'] if qo else 'n/a'})")
    return f"{m['available']} holdable grasps; Spearman rho(Q_g, OCP torque effort): {rho_txt}; {opt_txt}"


# --- optimal control in closed loop (the robustness stage) ----------------------------------
def _robust(ctx) -> dict[str, Any] | None:
    """The MPC against the hand-mode RICH LP in the robustness stage's tables (its
    ``summary.json``): model-error cases held, pulse directions where the MPC survives at least
    the LP's pulse, and the effort ratio on the nominal plant."""
    rb = ctx.get("robustness")
    if not rb:
        return None
    table = {(r["controller"], r["case"]): r for r in rb.get("table", [])}
    cases = [c for (k, c) in table if k == "mpc"]
    if not cases or ("lp_rich", "nominal") not in table or ("mpc", "nominal") not in table:
        return None
    pulses = rb.get("pulses") or {}
    mx, bound = pulses.get("max_pulse_N") or {}, pulses.get("bound") or {}
    res = float(pulses.get("resolution_N", float("nan")))
    dirs = sorted({k.split("/", 1)[1] for k in mx if k.startswith("mpc/")})
    pulse = {d: (float(mx[f"mpc/{d}"]), float(mx.get(f"lp_rich/{d}", float("nan"))), bound.get(f"mpc/{d}", ""))
             for d in dirs}
    e_lp = float(table[("lp_rich", "nominal")]["torque_effort_Nm2s"])
    e_mpc = float(table[("mpc", "nominal")]["torque_effort_Nm2s"])
    return {"path": rb.get("path", ""), "cases": cases, "held": [c for c in cases if table[("mpc", c)]["held"]],
            "lp_held": [c for c in cases if ("lp_rich", c) in table and table[("lp_rich", c)]["held"]],
            "pulse": pulse, "resolution_N": res, "effort_mpc": e_mpc, "effort_lp": e_lp,
            "effort_ratio": e_mpc / e_lp if e_lp > 0 else float("nan")}


def _robust_pulse_ok(m, th) -> dict[str, bool]:
    tol = th["ROBUST_PULSE_RESOLUTIONS"] * m["resolution_N"]
    return {d: b == "lower" or v >= lp - tol for d, (v, lp, b) in m["pulse"].items()}


def _robust_rule(m, th) -> tuple[bool, bool]:
    held_all = len(m["held"]) == len(m["cases"])
    ok = _robust_pulse_ok(m, th)
    pulses_all = bool(ok) and all(ok.values())
    effort = bool(m["effort_ratio"] <= th["ROBUST_EFFORT_RATIO"])
    return held_all and pulses_all and effort, effort and (held_all or any(ok.values()))


def _robust_report(m, th) -> str:
    ok = _robust_pulse_ok(m, th)
    lost = [c for c in m["cases"] if c not in m["held"]]
    pulse_txt = ", ".join(f"{d} {'>= ' if b == 'lower' else ''}{v:.2f} vs {lp:.2f} N" for d, (v, lp, b) in
                          m["pulse"].items())
    return (f"{m['path']}, hand mode: the MPC holds the pen in {len(m['held'])} of {len(m['cases'])} model-error cases"
            f"{' (lost: ' + ', '.join(lost) + ')' if lost else ''} (the LP in {len(m['lp_held'])}); it survives at "
            f"least the LP's pulse along {sum(ok.values())} of {len(ok)} directions (MPC vs LP: {pulse_txt or 'n/a'}); "
            f"torque effort {m['effort_mpc']:.4g} vs {m['effort_lp']:.4g} N^2 m^2 s "
            f"({m['effort_ratio']:.3g} x the LP's)")


_MUCH = "finger force much smaller with RICH"
CLAIMS: tuple[Claim, ...] = (
    Claim("grasp_filter", "grasp samples and collision filter",
          "64,000 contact samples; about 2,500 kept by the collision filter", "fig5", ("grasp",),
          ("GRASP_SAMPLES_PAPER", "GRASP_KEPT_PAPER", "GRASP_KEPT_TOL"),
          _grasp_counts, _grasp_counts_rule, _grasp_counts_report),
    Claim("q_g", "RICH raises the grasp quality Q_g", "Q_g is higher with RICH than without (Fig. 5 e)", "fig5",
          ("grasp",), ("Q_G_HIGHER_FRACTION",), _q_g, _q_g_rule, _q_g_report),
    Claim("total_force", f"{_MUCH}: total force (the paper's LP)",
          "\"the magnitude of finger force gets much smaller when RICH takes effect\" (Figs. 7-8)",
          "fig7, fig8, fig_claims", ("sim",), ("much_smaller_pct",),
          lambda ctx: _default_savings(ctx, "saving_total_pct"), _saving_rule,
          lambda m, th: f"total force on RICH-active steps: {_listing(m)}"),
    Claim("manipulation", f"{_MUCH}: manipulation part G_f^# w~",
          "the same sentence, read as the force that produces the wrench (the internal force excluded)",
          "fig7, fig8, fig_claims", ("sim",), ("much_smaller_pct",),
          lambda ctx: _default_savings(ctx, "saving_manipulation_pct"), _saving_rule, _manipulation_report),
    Claim("second_lp", f"{_MUCH}: total force with the second LP (least force at d >= (1 - eps) d*)",
          "(not in the paper: sim.force_objective margin_then_min_force)", "fig_claims", ("sensitivity",),
          ("much_smaller_pct",), _second_lp, _saving_rule, lambda m, th: _listing(m)),
    Claim("conditions", "conditions for a total saving >= {much_smaller_pct:g} %",
          "(the claim's scope: the paper states no conditions)", "fig_claims", ("sensitivity",), ("much_smaller_pct",),
          _sensitivity, _conditions_rule, _conditions_report, best="partly"),
    Claim("xi", "the internal force behaves as a reaction (measured xi = predicted xi*)",
          "the palm force follows eq. (6)'s xi* (Sec. III, Figs. 7-8)", "fig7, fig8, fig_claims", ("sim",),
          ("XI_CORR_MIN",), _xi, _xi_rule, _xi_report),
    Claim("writing", "the hand writes the triangle and the logo", "stable writing of a triangle and a logo (Figs. 6-8)",
          "fig6, fig7, fig8", ("sim",), ("TIP_RMS_MAX_MM",), _writing, _writing_rule, _writing_report),
    Claim("fig2", FIG2_CLAIM, "Fig. 2: one constant active force and a reaction keep equilibrium under a disturbance "
          "up to the active force's magnitude; two constant active forces do not", "fig2", ("hypothesis",),
          ("FIG2_RAMP_TOL", "FIG2_RAMP_FLOOR", "FIG2_PULSE_TOL", "FIG2_SWEEP_AGREE"), _fig2, _fig2_rule, _fig2_report),
    # two controllers under the same physics (the pen rests on the palm in both runs), not the
    # paper's Fig. 2 (one active force and a reaction against two active forces: the row above)
    Claim("closed_loop", CLOSED_LOOP_CLAIM,
          "(not the paper's experiment: Fig. 2 argues with constant forces; here both controllers feed back, the "
          "palm's reaction acts in both runs, and RICH only changes what the LP plans for)", "fig_disturbance",
          ("disturbance",), ("DISTURBANCE_MARGIN_RESOLUTIONS", "DISTURBANCE_BETTER_SHARE"),
          _closed_loop, _closed_loop_rule, _closed_loop_report),
    Claim("ocp", "(future work) trajectory optimisation with finger dynamics needs less effort than the per-step LP",
          "Sec. V: optimise the whole trajectory with the finger and object dynamics", "fig_ocp_{path}", ("ocp",), (),
          _ocp, _ocp_rule, _ocp_report),
    Claim("grasp_task", "(beyond the paper) does Q_g predict the cost of writing?",
          "(not in the paper: the grasp is chosen by the static Q_g, Sec. III-B)", "fig_grasp_task", ("grasp_task",),
          ("GRASP_TASK_RHO", "GRASP_TASK_SAVING_PCT"), _grasp_task, _grasp_task_rule, _grasp_task_report),
    Claim("robust_ocp", "(beyond the paper) optimal control in closed loop holds the pen under disturbance and model "
          "error with less effort than the per-step LP",
          "(not in the paper: Sec. V's trajectory optimisation, re-planned from the measured state)", "fig_robustness",
          ("robustness",), ("ROBUST_EFFORT_RATIO", "ROBUST_PULSE_RESOLUTIONS"), _robust, _robust_rule, _robust_report),
)
"""The claims in the paper's order: the rows of ``claims.csv`` and the cases of tests/test_claims.py."""
CLAIMS_BY_KEY = {c.key: c for c in CLAIMS}


def claims_table(ctx: Mapping[str, Any], much: float) -> list[dict[str, str]]:
    """The rows of :data:`CLAIMS` whose inputs ``ctx`` holds (:func:`gather`), in their order;
    "much smaller" is a saving of at least ``much`` per cent."""
    ctx = {**ctx, "much_smaller_pct": much}
    return [r for r in (c.row(ctx) for c in CLAIMS) if r is not None]


def _read_hypothesis(hypothesis_dir: Path) -> dict[str, Any]:
    """The hypothesis stage's three tables the Fig. 2 row reads (docs/data.md)."""
    d = Path(hypothesis_dir)
    return {"minimal_table": _read_csv(d / "minimal_table.csv", "hypothesis minimal table",
                                       ["case", "ramp_break_measured", "ramp_break_predicted", "pulse_held_measured",
                                        "pulse_held_predicted"]),
            "sweep": _read_csv(d / "sweep.csv", "hypothesis sweep", ["mode", "variant", "direction", "ratio", "held",
                                                                      "predicted_held"]),
            "table": _read_csv(d / "table.csv", "hypothesis table", ["mode", "variant", "direction", "max_pulse_N"])}


def fig2_row(hypothesis_dir: Path | None = None) -> dict[str, str] | None:
    """The paper's Fig. 2 row (Sec. I: "unlike two constant active forces, one constant active force
    and one reaction force can make equilibrium in spite of external disturbance unless its
    magnitude is greater than that of the active force"), judged on the hypothesis stage's outputs
    (``results/hypothesis/<path>/``, docs/data.md); ``None`` without them.

    Two parts: (1) the minimal model (``minimal_table.csv``): every case's ramp break within
    :data:`FIG2_RAMP_TOL` of the prediction and its largest held pulse as predicted; (2) the writing
    hand with frozen fingertip forces (``sweep.csv``: a constant disturbance along the palm's line,
    0 to 1.5 |f_f|, with and without the palm contact): the fraction of cells held or moving as
    predicted, at least :data:`FIG2_SWEEP_AGREE`. Reproduced: both; partly: (1) only; not
    reproduced: neither. The frozen grips' pulse table (``table.csv``) is quoted beside them."""
    if hypothesis_dir is None:
        return None
    return CLAIMS_BY_KEY["fig2"].row({"hypothesis": _read_hypothesis(hypothesis_dir)})


def grasp_task_claim(gt: Mapping[str, Any]) -> tuple[str, str, str, str, str] | None:
    """The claims row of the grasp-task study (its ``summary.json``) as a tuple of
    :data:`CLAIMS_COLUMNS`: ``reproduced`` when ρ(Q_g, OCP effort) ≤ :data:`GRASP_TASK_RHO` on
    every path and the task optimum saves less than :data:`GRASP_TASK_SAVING_PCT` % over the Q_g
    optimum; ``partly`` when one of the two holds; ``not reproduced`` otherwise."""
    row = CLAIMS_BY_KEY["grasp_task"].row({"grasp_task": gt})
    return None if row is None else tuple(row[k] for k in CLAIMS_COLUMNS)


# --------------------------------------------------------------------------------------
# Gathering
# --------------------------------------------------------------------------------------
def _read_json(path: Path, what: str) -> dict:
    if not path.is_file():
        raise UserError(f"{what}: {path} does not exist (run its stage first)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise UserError(f"{what}: {path} is not valid JSON ({exc.msg}, line {exc.lineno})") from None


def _read_csv(path: Path, what: str, columns: Sequence[str]):
    import pandas as pd

    if not path.is_file():
        raise UserError(f"{what}: {path} does not exist (run its stage first)")
    try:
        df = pd.read_csv(path)
    except Exception as exc:  # noqa: BLE001 - any unreadable CSV is the same user error
        raise UserError(f"{what}: {path} is not a readable CSV ({exc})") from None
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise UserError(f"{what}: {path} lacks the column(s) {', '.join(missing)}")
    return df


def _ocp_record(ocp_dir: Path) -> dict | None:
    """The OCP against the LP: the OCP summary and its comparison table (rows ocp, rich_lp)."""
    summ = _read_json(ocp_dir / "summary.json", "ocp summary")
    comp_path = ocp_dir / "comparison.csv"
    rec = {"path": summ.get("path", ocp_dir.name), "status": summ.get("status", ""),
           "success": bool(summ.get("success", False))}
    if comp_path.is_file():
        comp = _read_csv(comp_path, "ocp comparison", ["method", "mode", "torque_effort_Nm2s", "mean_total_force_N"])
        o = comp[comp.method == "ocp"]
        lp = comp[(comp.method == "rich_lp") & (comp["mode"] == "hand")]
        if lp.empty:
            lp = comp[comp.method == "rich_lp"]
        if len(o) and len(lp):
            rec.update(torque_effort_ocp=float(o.torque_effort_Nm2s.iloc[0]),
                       torque_effort_lp=float(lp.torque_effort_Nm2s.iloc[0]),
                       force_ocp=float(o.mean_total_force_N.iloc[0]), force_lp=float(lp.mean_total_force_N.iloc[0]),
                       lp_mode=str(lp["mode"].iloc[0]))
            if "tip_rms_error_mm" in comp.columns:
                rec.update(tip_rms_ocp_mm=float(o.tip_rms_error_mm.iloc[0]),
                           tip_rms_lp_mm=float(lp.tip_rms_error_mm.iloc[0]))
            rp = comp[comp.method == "ocp_replay"]
            if len(rp):
                # what the hand applied in MuJoCo when replaying the optimum (feedforward + feedback)
                rec.update(torque_effort_replay=float(rp.torque_effort_Nm2s.iloc[0]),
                           force_replay=float(rp.mean_total_force_N.iloc[0]))
    return rec


def _head(quantity: str, value: Any, unit: str, source: str) -> dict[str, Any]:
    return {"quantity": quantity, "value": value, "unit": unit, "source": source}


def _grasp_headline(ctx: Mapping[str, Any]) -> list[dict[str, Any]]:
    g = ctx.get("grasp")
    if not g:
        return []
    c, cmp, src = g["counts"], g["comparison"], "results/grasp/summary.json"
    out = [_head("grasp samples", int(c["total"]), "", src),
           _head("kept by the collision filter", int(c["kept"]), "", src),
           _head("holdable", int(c.get("holdable", 0)), "", src),
           _head("mean Q_g without RICH (non-degenerate both ways)", cmp["mean_q_g_norich_both"], "", src),
           _head("mean Q_g with RICH (non-degenerate both ways)", cmp["mean_q_g_both"], "", src)]
    opt = g.get("optimal", {})
    if "q_g" in opt:
        out.append(_head("Q_g of the optimum (RICH)", opt["q_g"], "", src))
    return out


def _sim_headline(ctx: Mapping[str, Any]) -> list[dict[str, Any]]:
    out = []
    for (p, m, v), s in sorted((ctx.get("sim_summaries") or {}).items()):
        src = f"results/sim/{p}/{m}_{v}_summary.json"
        out += [_head(f"{p} {m} {v}: RMS tip error", s.get("rms_tip_error_mm"), "mm", src),
                _head(f"{p} {m} {v}: mean total force (RICH-active steps)", s.get("mean_total_force_rich_active_N"),
                      "N", src)]
    sv = ctx.get("savings")
    if sv is not None:
        src = "results/claims/force_decomposition.csv"
        for _, r in sv[sv.setting == "default"].iterrows():
            out += [_head(f"{r.path} {r['mode']}: RICH's saving of the total force", r.saving_total_pct, "%", src),
                    _head(f"{r.path} {r['mode']}: RICH's saving of the manipulation part", r.saving_manipulation_pct,
                          "%", src)]
    xd = ctx.get("xi_decomposition")
    if xd is not None:
        labels = {"rich_active": "RICH-active steps", "quasi_static": "quasi-static steps"}
        for _, r in xd.iterrows():
            which = labels.get(r.subset, f"RICH-active steps low-passed to {r.cutoff_hz:g} Hz")
            out.append(_head(f"{r.path} {r['mode']}: corr(xi_meas, xi*), {which}", r["corr"], "",
                             "results/claims/xi_decomposition.csv"))
    return out


def _disturbance_headline(ctx: Mapping[str, Any]) -> list[dict[str, Any]]:
    dist = ctx.get("disturbance")
    if dist is None:
        return []
    return [_head(f"disturbance {r['mode']} {r.variant} {r.direction}: largest survivable pulse", r.max_pulse_N, "N",
                  ctx.get("disturbance_source", "results/disturbance")) for _, r in dist.iterrows()]


def _ocp_headline(ctx: Mapping[str, Any]) -> list[dict[str, Any]]:
    ocp = ctx.get("ocp")
    if not (ocp and "torque_effort_ocp" in ocp):
        return []
    src = f"results/ocp/{ocp['path']}/comparison.csv"
    out = [_head("OCP torque effort", ocp["torque_effort_ocp"], "N^2 m^2 s", src),
           _head(f"LP ({ocp['lp_mode']} mode) torque effort", ocp["torque_effort_lp"], "N^2 m^2 s", src),
           _head("OCP mean total force", ocp["force_ocp"], "N", src),
           _head(f"LP ({ocp['lp_mode']} mode) mean total force", ocp["force_lp"], "N", src)]
    if "torque_effort_replay" in ocp:
        out.append(_head("OCP replay torque effort (applied in MuJoCo)", ocp["torque_effort_replay"], "N^2 m^2 s", src))
    if "tip_rms_ocp_mm" in ocp:
        out.append(_head("OCP replay RMS tip error", ocp["tip_rms_ocp_mm"], "mm", src))
    return out


def _grasp_task_headline(ctx: Mapping[str, Any]) -> list[dict[str, Any]]:
    gt = ctx.get("grasp_task")
    if not gt:
        return []
    src = ctx.get("grasp_task_source", "results/grasp_task/summary.json")
    out = [_head(f"grasp task {p}: Spearman rho(Q_g, OCP torque effort)", (d.get("ocp_torque_effort_Nm2s") or {})
                 .get("rho"), "", src) for p, d in (gt.get("spearman") or {}).items()]
    to = (gt.get("overall") or {}).get("task_optimum")
    if to:
        out.append(_head("grasp task: OCP effort saved by the task optimum over the Q_g optimum",
                         to.get("saving_percent"), "%", src))
    return out


def headline(ctx: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The report's headline numbers: ``quantity, value, unit, source``."""
    return [h for part in (_grasp_headline, _sim_headline, _disturbance_headline, _ocp_headline, _grasp_task_headline)
            for h in part(ctx)]


def _gather_sims(cfg, sim_dirs: Sequence[Path], modes: Sequence[str]) -> tuple[list[dict], dict, list[dict]]:
    """Every simulation's decomposition row (:func:`decomposition_row`), its summary by (path,
    mode, variant) and the RICH runs' palm force taken apart (:func:`rich_ocp.study.xi_balance.table`)."""
    from rich_ocp.study import xi_balance

    dec_rows, sims, xi_rows = [], {}, []
    objective = objective_label(cfg.sim.force_objective, cfg.sim.min_force_eps)
    for d in sim_dirs:
        d = Path(d)
        for mode in modes:
            if mode not in ("object", "hand"):
                raise UserError(f"--modes: {mode!r} is not allowed; must be among: object, hand")
            for variant in ("rich", "norich"):
                csv = d / f"{mode}_{variant}.csv"
                s = _read_json(d / f"{mode}_{variant}_summary.json", "simulation summary")
                sims[(d.name, mode, variant)] = s
                df = _read_csv(csv, "simulation", ["xi_pred", "pr_x", "xo_x", "f1x", "wd0", "com_x", "p1x",
                                                    *xi_balance.REQUIRED_COLUMNS])
                dec_rows.append(decomposition_row(df, path=d.name, mode=mode, variant=variant, setting="default",
                                                  objective=objective, status=s.get("status", "")))
                if variant == "rich":
                    try:
                        xi_rows += xi_balance.table(df, path=d.name, mode=mode, cutoff_hz=float(cfg.wrench.pos_hz))
                    except ValueError as exc:
                        raise UserError(f"simulation {csv}: {exc}") from None
    return dec_rows, sims, xi_rows


def _gather_disturbance(disturbance_dir: Path) -> dict[str, Any]:
    d = Path(disturbance_dir)
    out: dict[str, Any] = {"disturbance": _read_csv(d / "table.csv", "disturbance table",
                                                     ["mode", "variant", "direction", "max_pulse_N"]),
                           "disturbance_source": str(d / "table.csv")}
    if (d / "summary.json").is_file():
        out["disturbance_resolution_N"] = float(_read_json(d / "summary.json", "disturbance summary")
                                                .get("resolution_N", 0.05))
    return out


def gather(cfg, *, sim_dirs: Sequence[Path] = (), modes: Sequence[str] = ("object", "hand"),
           grasp_dir: Path | None = None, disturbance_dir: Path | None = None, ocp_dir: Path | None = None,
           sensitivity_dir: Path | None = None, hypothesis_dir: Path | None = None,
           grasp_task_dir: Path | None = None, robustness_dir: Path | None = None) -> dict[str, Any]:
    """The claims stage's inputs (see :func:`run`) read into the gathered results the claims
    measure (:data:`CLAIMS`): ``much_smaller_pct``, ``grasp``, ``sim_summaries``,
    ``xi_decomposition``, ``hypothesis``, ``decomposition`` (the default runs' and the sensitivity
    runs' rows), ``savings``, ``sensitivity_savings``, ``disturbance``, ``ocp``, ``grasp_task``,
    ``robustness``; an input not given leaves its keys out."""
    import pandas as pd

    from rich_ocp.study import xi_balance

    ctx: dict[str, Any] = {"much_smaller_pct": float(cfg.claims.much_smaller_pct)}
    if grasp_dir is not None:
        ctx["grasp"] = _read_json(Path(grasp_dir) / "summary.json", "grasp summary")
    if hypothesis_dir is not None and not (Path(hypothesis_dir) / "table.csv").is_file():
        raise UserError(f"hypothesis table: {Path(hypothesis_dir) / 'table.csv'} does not exist (run its stage first)")
    dec_rows, ctx["sim_summaries"], xi_rows = _gather_sims(cfg, sim_dirs, modes)
    ctx["xi_decomposition"] = pd.DataFrame(xi_rows, columns=list(xi_balance.COLUMNS))
    if hypothesis_dir is not None:
        ctx["hypothesis"] = _read_hypothesis(hypothesis_dir)
    dec = pd.DataFrame(dec_rows, columns=list(DECOMPOSITION_COLUMNS))
    if sensitivity_dir is not None:
        sens = _read_csv(Path(sensitivity_dir) / "sensitivity.csv", "claims sensitivity", DECOMPOSITION_COLUMNS)
        sens = sens.astype({"setting": str, "objective": str})
        dec = pd.concat([dec, sens[list(DECOMPOSITION_COLUMNS)].assign(
            setting=lambda t: "sensitivity: " + t.setting)], ignore_index=True)
        ctx["sensitivity_savings"] = savings(sens)
    ctx["decomposition"] = dec
    ctx["savings"] = savings(dec[dec.setting == "default"])
    if disturbance_dir is not None:
        ctx.update(_gather_disturbance(disturbance_dir))
    if ocp_dir is not None:
        ctx["ocp"] = _ocp_record(Path(ocp_dir))
    if grasp_task_dir is not None:
        ctx["grasp_task"] = _read_json(Path(grasp_task_dir) / "summary.json", "grasp-task summary")
        ctx["grasp_task_source"] = str(Path(grasp_task_dir) / "summary.json")
    if robustness_dir is not None:
        ctx["robustness"] = _read_json(Path(robustness_dir) / "summary.json", "robustness summary")
    return ctx


def _write_tables(out_dir: Path, ctx: Mapping[str, Any], claims: Sequence[Mapping[str, str]]) -> None:
    """``claims.csv``, ``force_decomposition.csv``, ``xi_decomposition.csv``, ``savings.csv`` (the
    default runs', then the sensitivity runs' with their setting prefixed) and ``headline.csv``."""
    import pandas as pd

    pd.DataFrame(claims, columns=list(CLAIMS_COLUMNS)).to_csv(out_dir / "claims.csv", index=False)
    ctx["decomposition"].to_csv(out_dir / "force_decomposition.csv", index=False, float_format="%.6g")
    ctx["xi_decomposition"].to_csv(out_dir / "xi_decomposition.csv", index=False, float_format="%.6g")
    all_sav = ctx["savings"] if "sensitivity_savings" not in ctx else pd.concat(
        [ctx["savings"], ctx["sensitivity_savings"].assign(setting=lambda t: "sensitivity: " + t.setting)],
        ignore_index=True)
    all_sav.to_csv(out_dir / "savings.csv", index=False, float_format="%.6g")
    pd.DataFrame(headline(ctx), columns=["quantity", "value", "unit", "source"]).to_csv(
        out_dir / "headline.csv", index=False, float_format="%.6g")


def run(cfg, out_dir: Path, *, sim_dirs: Sequence[Path], modes: Sequence[str] = ("object", "hand"),
        grasp_dir: Path | None = None, disturbance_dir: Path | None = None, ocp_dir: Path | None = None,
        sensitivity_dir: Path | None = None, hypothesis_dir: Path | None = None,
        grasp_task_dir: Path | None = None, robustness_dir: Path | None = None) -> dict:
    """The ``claims`` stage. ``sim_dirs``: ``results/sim/<path>`` directories, each with
    ``<mode>_<variant>.csv`` and ``_summary.json`` for every mode of ``modes`` and both variants;
    the other inputs are optional (their claims are left out when not given; ``hypothesis_dir``
    holds the Fig. 2 table ``table.csv``, :func:`fig2_row`). Writes ``claims.csv``,
    ``force_decomposition.csv``, ``savings.csv``, ``xi_decomposition.csv`` (the palm force taken
    apart, :mod:`rich_ocp.study.xi_balance`, one row per RICH run and subset), ``headline.csv``,
    ``summary.json`` and ``report.rst`` (the report's first page)."""
    from rich_ocp.core.io import write_json

    ctx = gather(cfg, sim_dirs=sim_dirs, modes=modes, grasp_dir=grasp_dir, disturbance_dir=disturbance_dir,
                 ocp_dir=ocp_dir, sensitivity_dir=sensitivity_dir, hypothesis_dir=hypothesis_dir,
                 grasp_task_dir=grasp_task_dir, robustness_dir=robustness_dir)
    much = ctx["much_smaller_pct"]
    claims = claims_table(ctx, much)
    _write_tables(out_dir, ctx, claims)
    summary = {
        "much_smaller_pct": much,
        "verdicts": {r["claim"]: r["verdict"] for r in claims},
        "counts": {v: sum(r["verdict"] == v for r in claims) for v in VERDICTS},
        "force_reading": _force_reading(ctx, much),
        "disturbance_reading": _disturbance_reading(ctx),
        "xi_reading": _xi_reading(ctx),
    }
    write_json(out_dir / "summary.json", summary)
    (out_dir / "report.rst").write_text(report_rst(claims, headline(ctx), summary["force_reading"],
                                                   summary["disturbance_reading"], summary["xi_reading"]))
    for r in claims:
        log.info("%-16s %s: %s", r["verdict"], r["claim"], r["reproduced"])
    return summary


def _rst_escape(text: Any) -> str:
    out = str(text)
    for ch in ("\\", "*", "`", "|", "_"):
        out = out.replace(ch, "\\" + ch)
    return out


def _rst_table(header: Sequence[str], rows: Sequence[Sequence[Any]], widths: Sequence[int]) -> str:
    lines = [".. list-table::", "   :header-rows: 1", f"   :widths: {' '.join(map(str, widths))}", ""]
    for r in [header, *rows]:
        for i, cell in enumerate(r):
            lines.append(f"   {'*' if i == 0 else ' '} - {_rst_escape(cell) or '..'}")
    return "\n".join(lines) + "\n"


def _num_text(v: Any) -> str:
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return f"{int(v):,}"
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    return "n/a" if not math.isfinite(x) else f"{x:.4g}"


def report_rst(claims: Sequence[Mapping[str, str]], head: Sequence[Mapping[str, Any]], reading: str,
               disturbance: str = "", xi: str = "") -> str:
    """The Snakemake report's first page (included by workflow/report/workflow.rst): the claims
    table, the reading of "much smaller", the headline numbers."""
    parts = [
        "Claims\n======\n",
        "Each of the paper's claims, the number this reproduction measured, and the verdict "
        "(``reproduced``, ``partly``, ``not reproduced``; rules in ``rich_ocp/study/claims.py``).\n",
        _rst_table(CLAIMS_COLUMNS, [[c[k] for k in CLAIMS_COLUMNS] for c in claims], (18, 22, 42, 8, 10)),
        "\nWhy the force saving is small\n-----------------------------\n",
        _rst_escape(reading) + "\n",
        *(["\nWhy the disturbance limits hardly differ\n----------------------------------------\n",
            _rst_escape(disturbance) + "\n"] if disturbance else []),
        *(["\nWhy the measured palm force differs from xi* in hand mode\n"
           "---------------------------------------------------------\n", _rst_escape(xi) + "\n"] if xi else []),
        "\nHeadline numbers\n----------------\n",
        _rst_table(("quantity", "value", "unit", "source"),
                   [[h["quantity"], _num_text(h["value"]), h["unit"], h["source"]] for h in head], (45, 12, 10, 33)),
    ]
    return "\n".join(parts)


XI_RESIDUAL_NEGLIGIBLE_N = 1e-9
"""N: a residual of Newton's law of the pen whose RMS is below this is the arithmetic's (MuJoCo's
forces summed in double precision, ~1e-14 N per step); the text then gives this bound, not the
rounding noise itself, which changes from one machine to the next."""


def _residual_text(rms_N: float) -> str:
    if math.isfinite(rms_N) and rms_N < XI_RESIDUAL_NEGLIGIBLE_N:
        return f"largest RMS below {1e3 * XI_RESIDUAL_NEGLIGIBLE_N:.0e} mN: the log holds every force on the pen"
    return f"largest RMS {1e3 * rms_N:.2g} mN"


def _xi_reading(ctx: Mapping[str, Any]) -> str:
    """One paragraph: the palm force taken apart (:mod:`rich_ocp.study.xi_balance`), every RICH run."""
    from rich_ocp.study import xi_balance as X

    dec = ctx.get("xi_decomposition")
    if dec is None or not len(dec):
        return ""
    recs = dec.to_dict("records")
    act = dec[dec.subset == "rich_active"]
    modes = list(dict.fromkeys(dec["mode"]))
    txt = ("Newton's law of the pen along x_o, with the forces measured at the physics step of xi_meas, splits "
           "xi_meas - xi* exactly into the fingertips' force error, the paper's, the pen's inertia (commanded "
           "minus measured acceleration), the other hand contacts and a residual ("
           + _residual_text(float(act.rms_residual_N.max())) + "). "
           + " ".join(X.describe(recs, m) + "." for m in modes))
    cause = _hand_cause(dec)
    if cause:
        txt += f" In hand mode, {cause}."
    return txt


def _disturbance_reading(ctx: Mapping[str, Any]) -> str:
    """One paragraph: how much RICH changes the disturbance limits, and why."""
    dist = ctx.get("disturbance")
    if dist is None or not len(dist):
        return ""
    piv = dist.pivot_table(index=["mode", "direction"], columns="variant", values="max_pulse_N")
    if not {"rich", "norich"} <= set(piv.columns):
        return ""
    diff = (piv["rich"] - piv["norich"]).abs()
    xi = [s.get("xi_pred_mean_N") for (p, m, v), s in (ctx.get("sim_summaries") or {}).items()
          if v == "rich" and s.get("xi_pred_mean_N") is not None]
    pre = f"a pre-load xi* of {np.nanmean(xi) * 1e3:.0f} mN on average" if xi else "its pre-load xi*"
    return (f"The palm contact is physically there in both variants; RICH only changes whether the controller "
            f"counts on it ({pre}, against pulses of newtons), so the largest survivable pulse changes by at most "
            f"{diff.max():.2f} N (median {diff.median():.2f} N) over the {len(diff)} mode-direction pairs. The "
            f"paper's Fig. 2 argument is about the palm's reaction, which both variants have.")


def _force_reading(ctx: Mapping[str, Any], much: float) -> str:
    """One paragraph: which reading of "much smaller" reproduces, and under which conditions."""
    sv = ctx.get("savings")
    if sv is None or not len(sv):
        return "no simulation given"
    d = sv[(sv.setting == "default") & (sv.objective == "margin")]
    txt = (f"With the paper's LP (maximise the margin d) RICH lowers the total fingertip force by "
           f"{d.saving_total_pct.min():.1f}-{d.saving_total_pct.max():.1f} % and the manipulation part "
           f"G_f^# w~ by {d.saving_manipulation_pct.min():.0f}-{d.saving_manipulation_pct.max():.0f} %: "
           f"the internal part that maximises d is {100 * (1 - d.manipulation_share_norich.mean()):.0f} % of "
           f"the force norm without RICH and hardly changes, so \"much smaller\" (>= {much:g} %) holds for the "
           f"manipulation part, " + ("and for the total force too." if (d.saving_total_pct >= much).all()
                                     else "not for the total force."))
    ss = ctx.get("sensitivity_savings")
    if ss is not None and len(ss):
        big = ss[(ss.saving_total_pct >= much) & (ss.status_rich == "ok") & (ss.status_norich == "ok")]
        txt += (" The total force is much smaller in: "
                + "; ".join(f"{r.setting} with {r.objective} ({r.saving_total_pct:.0f} %)" for _, r in big.iterrows())
                + "." if len(big) else " No sensitivity setting makes the total force much smaller "
                f"(largest {ss.saving_total_pct.max():.1f} %).")
    return txt
