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
    :mod:`rich_ocp.xi_balance`), ``claims.csv``, ``headline.csv`` and ``summary.json``.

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
Each claim gets ``reproduced``, ``partly`` or ``not reproduced`` by the rule written in its
row's function below (:func:`claims_table`); ``much smaller`` means a saving of at least
``claims.much_smaller_pct`` per cent (default 25 %).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rich_ocp.errors import ConfigError, UserError

log = logging.getLogger(__name__)

__all__ = [
    "XI_CORR_MIN",
    "CLOSED_LOOP_CLAIM",
    "FIG2_CLAIM",
    "FIG2_RAMP_TOL",
    "FIG2_SWEEP_AGREE",
    "fig2_row",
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
    from rich_ocp import rich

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
    from rich_ocp import sweep

    return ["pen.mass"] + [k for k in sweep.scalar_keys(SENSITIVITY_BLOCKS)
                           if k not in ("sim.force_objective", "sim.min_force_eps")]


def settings(cfg) -> list[Setting]:
    """``default`` and one setting per value of ``claims.sensitivity`` that differs from the
    configured one (a value equal to it *is* the default run, reported under both names by
    :func:`run_sensitivity`); bad keys or values raise a one-line `ConfigError`."""
    from rich_ocp import sweep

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


def run_sensitivity(cfg, out_dir: Path, *, registration: Path, grasp: Path | None,
                    base_dir: Path = Path(".")) -> dict:
    """The ``claims-sensitivity`` stage: writes ``sensitivity.csv`` and ``sensitivity.json``."""
    import pandas as pd

    from rich_ocp import sim, sweep
    from rich_ocp.io import write_json
    from rich_ocp.progress import Progress
    from rich_ocp.sim.inputs import load_inputs

    cc = cfg.claims
    sets = settings(cfg)
    base_inputs = load_inputs(cfg, registration, grasp, cc.path, base_dir)
    objectives = [("margin", float(cfg.sim.min_force_eps))] + [("margin_then_min_force", float(e))
                                                                for e in cc.min_force_eps]
    rows: list[dict] = []
    failures = 0
    t0 = time.perf_counter()
    done: dict[tuple, list[dict]] = {}
    with Progress(len(sets) * len(objectives) * len(cc.modes) * 2, f"claims sensitivity {cc.path}") as prog:
        for st in sets:
            same = st.values and all(_current(cfg, base_inputs.reg, k) == v for k, v in st.values.items())
            cfg_s = sweep.assign(cfg, {k: v for k, v in st.values.items() if k != "pen.mass"}) if st.values else cfg
            reg = base_inputs.reg
            if "pen.mass" in st.values:
                reg = dataclasses.replace(reg, pen_mass=float(st.values["pen.mass"]))
            inputs = base_inputs
            if st.values and not same:
                from rich_ocp.sim.inputs import make_plan

                inputs = dataclasses.replace(base_inputs, reg=reg, plan=make_plan(cfg_s, reg, cc.path, base_dir))
            inputs = dataclasses.replace(inputs, plan=_cut_plan(inputs.plan, cc.max_plan_s))
            for obj, eps in objectives:
                cfg_o = sweep.assign(cfg_s, {"sim.force_objective": obj, "sim.min_force_eps": eps})
                label = objective_label(obj, eps)
                for mode in cc.modes:
                    for variant in ("rich", "norich"):
                        key = (label, mode, variant)
                        if same and key in done:      # the value is the configured one: the default run
                            base = done[key][0]
                            rows.append({**base, "setting": st.name})
                            prog.update(1)
                            continue
                        try:
                            sr = sim.simulate(inputs, cfg_o, mode=mode, rich=variant == "rich")
                        except ValueError as exc:
                            raise UserError(f"claims sensitivity {st.name} {mode}: {exc}") from None
                        status = sr.summary["status"]
                        failures += status != "ok"
                        if status != "ok":
                            log.warning("claims sensitivity %s %s %s %s: %s (%s)", st.name, label, mode, variant,
                                        status, sr.summary.get("failure_reason", ""))
                        row = decomposition_row(sr.rows, path=cc.path, mode=mode, variant=variant, setting=st.name,
                                                objective=label, status=status)
                        row["lp_fallbacks"] = int(sr.summary.get("lp_fallbacks", 0))
                        rows.append(row)
                        if st.name == "default":
                            done.setdefault(key, []).append(row)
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
    """The measured cause of the hand-mode mismatch ``xi_meas − xi*`` (:mod:`rich_ocp.xi_balance`'s
    table ``dec``): the term with the largest variance share over the hand-mode runs' RICH-active
    steps, the one with the most negative share (what takes it up), and whether any other hand
    contact touches the pen; "" without hand-mode runs."""
    from rich_ocp import xi_balance as X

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
    from rich_ocp import xi_balance as X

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


def fig2_row(hypothesis_dir: Path | None = None, resolution_N: float = 0.05) -> dict[str, str] | None:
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
    d = Path(hypothesis_dir)
    mt = _read_csv(d / "minimal_table.csv", "hypothesis minimal table",
                   ["case", "ramp_break_measured", "ramp_break_predicted", "pulse_held_measured",
                    "pulse_held_predicted"])
    sw = _read_csv(d / "sweep.csv", "hypothesis sweep", ["mode", "variant", "direction", "ratio", "held",
                                                          "predicted_held"])
    tb = _read_csv(d / "table.csv", "hypothesis table", ["mode", "variant", "direction", "max_pulse_N"])
    ok_min, cells = True, []
    for _, r in mt.iterrows():
        meas, pred = float(r.ramp_break_measured), float(r.ramp_break_predicted)
        ramp_ok = (math.isnan(meas) and math.isnan(pred)) or (
            math.isfinite(meas) and math.isfinite(pred) and abs(meas - pred) <= FIG2_RAMP_TOL * max(pred, 0.05))
        pulse_ok = abs(float(r.pulse_held_measured) - float(r.pulse_held_predicted)) <= 1e-9
        ok_min &= bool(ramp_ok and pulse_ok)
        br = "never" if math.isnan(meas) else f"{meas:.3f}"
        brp = "never" if math.isnan(pred) else f"{pred:.3f}"
        cells.append(f"{r.case} breaks at {br} (predicted {brp})")
    held = sw["held"].astype(str).str.lower() == "true"
    pred = sw["predicted_held"].astype(str).str.lower() == "true"
    agree = float((held == pred).mean()) if len(sw) else float("nan")
    hand_ok = math.isfinite(agree) and agree >= FIG2_SWEEP_AGREE
    pulses = []
    for mode, g in tb[tb.variant.astype(str).str.startswith("frozen")].groupby("mode", sort=False):
        piv = g.pivot_table(index="direction", columns="variant", values="max_pulse_N", aggfunc="first")
        pulses.append(f"{mode}: " + ", ".join(
            f"{k} {piv.loc[k].get('frozen_palm', float('nan')):.2f}/{piv.loc[k].get('frozen_nopalm', float('nan')):.2f}"
            for k in piv.index))
    verdict = "reproduced" if (ok_min and hand_ok) else "partly" if ok_min else "not reproduced"
    return {"claim": FIG2_CLAIM,
            "paper": "Fig. 2: one constant active force and a reaction keep equilibrium under a disturbance up to "
                     "the active force's magnitude; two constant active forces do not",
            "reproduced": f"minimal model, |f_e|/|f_f|: {'; '.join(cells)}; writing hand, frozen forces, constant "
                          f"disturbance on the palm's line: {agree:.0%} of {len(sw)} cells as predicted; frozen grips' "
                          f"largest pulse at the tip, palm/no palm [N]: {' | '.join(pulses)}",
            "verdict": verdict, "figure": "fig2"}


def claims_table(ctx: Mapping[str, Any], much: float) -> list[dict[str, str]]:
    """The claims, in the paper's order, from the gathered results ``ctx`` (see :func:`run`)."""
    rows: list[dict[str, str]] = []

    def add(claim, paper, reproduced, verdict, figure):
        assert verdict in VERDICTS, verdict
        rows.append({"claim": claim, "paper": paper, "reproduced": reproduced, "verdict": verdict, "figure": figure})

    g = ctx.get("grasp")
    if g:
        c = g["counts"]
        total, kept = int(c["total"]), int(c["kept"])
        # reproduced: 64,000 samples and the kept count within 20 % of the paper's ~2,500
        close = abs(kept - 2500) / 2500 <= 0.2
        add("grasp samples and collision filter", "64,000 contact samples; about 2,500 kept by the collision filter",
            f"{total:,} samples; {kept:,} kept ({100 * kept / total:.1f} %); {int(c.get('holdable', 0))} holdable",
            _verdict(total == 64000 and close, total == 64000), "fig5")
        cmp = g["comparison"]
        qn, qr, n_both = cmp["mean_q_g_norich_both"], cmp["mean_q_g_both"], int(cmp["n_both"])
        frac = float(cmp["fraction_rich_higher"])
        # reproduced: RICH's Q_g is higher on >= 90 % of the samples non-degenerate both ways
        add("RICH raises the grasp quality Q_g", "Q_g is higher with RICH than without (Fig. 5 e)",
            f"mean Q_g {qn:.3f} -> {qr:.3f} over the {n_both} samples non-degenerate both ways; higher on "
            f"{100 * frac:.0f} %; non-degenerate {cmp['n_nondegenerate_norich']} -> {cmp['n_nondegenerate']}",
            _verdict(frac >= 0.9 and qr > qn, qr > qn), "fig5")

    sv = ctx.get("savings")
    default = sv[(sv.setting == "default") & (sv.objective == "margin")] if sv is not None and len(sv) else None
    if default is not None and len(default):
        def listing(col):
            return "; ".join(f"{r.path} {r['mode']} {-r[col]:+.1f} %" for _, r in default.iterrows())

        tot = default.saving_total_pct.to_numpy()
        # "much smaller": saving >= much_smaller_pct; reproduced on every run, partly on some
        add("finger force much smaller with RICH: total force (the paper's LP)",
            "\"the magnitude of finger force gets much smaller when RICH takes effect\" (Figs. 7-8)",
            f"total force on RICH-active steps: {listing('saving_total_pct')}",
            _verdict(bool(np.all(tot >= much)), bool(np.any(tot >= much))), "fig7, fig8, fig_claims")
        man = default.saving_manipulation_pct.to_numpy()
        wt = default.w_tilde_vs_w_d_pct.to_numpy()
        add("finger force much smaller with RICH: manipulation part G_f^# w~",
            "the same sentence, read as the force that produces the wrench (the internal force excluded)",
            f"manipulation part: {listing('saving_manipulation_pct')}; ||w~|| vs ||w_d||: "
            f"{np.nanmin(wt):+.0f} to {np.nanmax(wt):+.0f} % (the palm's moment arm replaces finger moments)",
            _verdict(bool(np.all(man >= much)), bool(np.any(man >= much))), "fig7, fig8, fig_claims")
    ss = ctx.get("sensitivity_savings")
    if ss is not None and len(ss):
        mf = ss[(ss.setting == "default") & (ss.objective != "margin")]
        if len(mf):
            v = mf.saving_total_pct.to_numpy()
            add("finger force much smaller with RICH: total force with the second LP (least force at "
                "d >= (1 - eps) d*)", "(not in the paper: sim.force_objective margin_then_min_force)",
                "; ".join(f"{r.objective} {r['mode']} {-r.saving_total_pct:+.1f} %" for _, r in mf.iterrows()),
                _verdict(bool(np.all(v >= much)), bool(np.any(v >= much))), "fig_claims")
        big = ss[ss.saving_total_pct >= much]
        ok = ss[(ss.status_rich == "ok") & (ss.status_norich == "ok")]
        best = ok.loc[ok.saving_total_pct.idxmax()] if len(ok) else None
        where = ("; ".join(sorted({f"{r.setting} ({r.objective})" for _, r in big.iterrows()}))
                 if len(big) else "no setting")
        never = sorted({r.setting for _, r in ss.iterrows() if r.active_fraction == 0})
        add(f"conditions for a total saving >= {much:g} %",
            "(the claim's scope: the paper states no conditions)",
            (f"{where}; largest: {_fmt(best.saving_total_pct)} % at {best.setting} ({best.objective})"
             if best is not None else "no run succeeded")
            + (f"; RICH never active (x_o F_d <= 0 on every step) at {', '.join(never)}" if never else ""),
            _verdict(False, len(big) > 0), "fig_claims")

    sims = ctx.get("sim_summaries") or {}
    xi = {(p, m): s.get("xi_corr", float("nan")) for (p, m, v), s in sims.items() if v == "rich"}
    if xi:
        obj = [c for (p, m), c in xi.items() if m == "object"]
        # reproduced: corr >= XI_CORR_MIN on every run; partly: on the object-mode runs
        add("the internal force behaves as a reaction (measured xi = predicted xi*)",
            "the palm force follows eq. (6)'s xi* (Sec. III, Figs. 7-8)",
            "corr(xi_meas, xi*): " + "; ".join(f"{p} {m} {_fmt(c, 2)}" for (p, m), c in sorted(xi.items()))
            + _xi_cause(ctx.get("xi_decomposition")),
            _verdict(all(c >= XI_CORR_MIN for c in xi.values()), bool(obj) and all(c >= XI_CORR_MIN for c in obj)),
            "fig7, fig8, fig_claims")
    if sims:
        runs = sorted(sims.items())
        rms = [s.get("rms_tip_error_mm", float("nan")) for _, s in runs]
        oks = [s.get("status") == "ok" for _, s in runs]
        # reproduced: every run ok with RMS tip error <= 0.3 mm
        add("the hand writes the triangle and the logo", "stable writing of a triangle and a logo (Figs. 6-8)",
            f"{sum(oks)}/{len(oks)} runs ok; RMS tip error {min(rms):.3f}-{max(rms):.3f} mm",
            _verdict(all(oks) and max(rms) <= 0.3, any(oks)), "fig6, fig7, fig8")

    fig2 = ctx.get("fig2_row")
    if fig2 is not None:
        add(**fig2)

    dist = ctx.get("disturbance")
    if dist is not None and len(dist):
        res = float(ctx.get("disturbance_resolution_N", 0.05))
        parts, better, worse, n = [], 0, 0, 0
        for (mode, direction), g2 in dist.groupby(["mode", "direction"], sort=False):
            r = g2[g2.variant == "rich"].max_pulse_N
            nr = g2[g2.variant == "norich"].max_pulse_N
            if r.empty or nr.empty:
                continue
            a, b = float(r.iloc[0]), float(nr.iloc[0])
            n += 1
            better += a > b + 2 * res
            worse += a < b - 2 * res
        for mode, g2 in dist.groupby("mode", sort=False):
            r = g2[g2.variant == "rich"].set_index("direction").max_pulse_N
            nr = g2[g2.variant == "norich"].set_index("direction").max_pulse_N
            parts.append(f"{mode}: " + ", ".join(f"{d} {r[d]:.2f}/{nr[d]:.2f}" for d in r.index if d in nr.index))
        # a comparison of two controllers under the same physics (the pen rests on the palm in
        # both runs), not the paper's Fig. 2 (one active force and a reaction against two active
        # forces: fig2_row). reproduced: RICH survives a larger pulse (by > 2 resolutions) in at
        # least half of the (mode, direction) pairs and a smaller one in none; partly: larger in
        # more pairs than smaller
        add(CLOSED_LOOP_CLAIM,
            "(not the paper's experiment: Fig. 2 argues with constant forces; here both controllers feed back, the "
            "palm's reaction acts in both runs, and RICH only changes what the LP plans for)",
            f"largest survivable pulse, RICH/no RICH [N]: {' | '.join(parts)}; RICH larger in {better}/{n}, "
            f"smaller in {worse}/{n}", _verdict(better >= n / 2 and worse == 0, better > worse), "fig_disturbance")

    ocp = ctx.get("ocp")
    if ocp:
        eo, el = ocp.get("torque_effort_ocp"), ocp.get("torque_effort_lp")
        fo, fl = ocp.get("force_ocp"), ocp.get("force_lp")
        if eo is not None and el is not None:
            # reproduced: the OCP's integrated squared torque is below the LP controller's (planned,
            # and as applied in the MuJoCo replay when the comparison has that row)
            er = ocp.get("torque_effort_replay")
            less = bool(eo < el) and (er is None or bool(er < el))
            replay_txt = ("" if er is None else f"; applied in the MuJoCo replay {er:.4g} N^2 m^2 s, "
                          f"{_fmt(ocp.get('force_replay'), 2)} N")
            add("(future work) trajectory optimisation with finger dynamics needs less effort than the per-step LP",
                "Sec. V: optimise the whole trajectory with the finger and object dynamics",
                f"{ocp.get('path', '')}: torque effort {eo:.4g} vs {el:.4g} N^2 m^2 s; mean total force "
                f"{_fmt(fo, 2)} vs {_fmt(fl, 2)} N{replay_txt}; OCP status {ocp.get('status', '')}",
                _verdict(less and bool(ocp.get("success", True)), less), f"fig_ocp_{ocp.get('path', '')}")

    gt = ctx.get("grasp_task")
    if gt:
        row = grasp_task_claim(gt)
        if row is not None:
            add(*row)
    return rows


GRASP_TASK_RHO = -0.5
"""Q_g "predicts" a cost when Spearman's ρ(Q_g, OCP torque effort) is at most this (a higher Q_g
goes with a lower effort)."""
GRASP_TASK_SAVING_PCT = 10.0
"""... and the task optimum saves less than this over the Q_g optimum."""


def grasp_task_claim(gt: Mapping[str, Any]) -> tuple[str, str, str, str, str] | None:
    """The claims row of the grasp-task study (its ``summary.json``): ``reproduced`` when
    ρ(Q_g, OCP effort) ≤ :data:`GRASP_TASK_RHO` on every path and the task optimum saves less
    than :data:`GRASP_TASK_SAVING_PCT` % over the Q_g optimum; ``partly`` when one of the two
    holds; ``not reproduced`` otherwise."""
    sp = gt.get("spearman") or {}
    paths = list(gt.get("paths") or sp)
    if not paths:
        return None
    rhos = {p: (sp.get(p, {}).get("ocp_torque_effort_Nm2s") or {}) for p in paths}
    lp = {p: (sp.get(p, {}).get("lp_torque_effort_Nm2s") or {}) for p in paths}
    mg = {p: (sp.get(p, {}).get(("lp" if gt.get("margin_from") == "hand_lp" else "ocp") + "_min_friction_margin_N")
              or {}) for p in paths}

    def val(d):
        v = d.get("rho")
        return float("nan") if v is None else float(v)

    predicts = all(val(rhos[p]) <= GRASP_TASK_RHO for p in paths)
    ov = gt.get("overall") or {}
    to, qo = ov.get("task_optimum"), ov.get("q_g_optimum")
    sav = float("nan") if not to else float(to.get("saving_percent", float("nan")))
    small = to is not None and math.isfinite(sav) and sav < GRASP_TASK_SAVING_PCT
    where = "LP" if gt.get("margin_from", "hand_lp") == "hand_lp" else "OCP"
    rho_txt = "; ".join(f"{p} {_fmt(val(rhos[p]), 2)} (with the hand-mode LP's effort {_fmt(val(lp[p]), 2)}, with the "
                        f"{where}'s smallest margin {_fmt(val(mg[p]), 2)}; n = {int(rhos[p].get('n', 0))})"
                        for p in paths)
    if to is None:
        opt_txt = f"no grasp keeps a friction margin >= {gt.get('min_margin_N', float('nan')):g} N"
    elif qo is not None and to["point"] == qo["point"]:
        opt_txt = "the task optimum is the Q_g optimum"
    else:
        opt_txt = (f"task optimum sample {to['sample_id']} (Q_g rank {to['rank']}) needs {_fmt(sav)} % less OCP "
                   f"effort than the Q_g optimum (sample {qo['sample_id'] if qo else 'n/a'})")
    n = int((gt.get("counts") or {}).get("available", 0))
    return ("(beyond the paper) does Q_g predict the cost of writing?",
            "(not in the paper: the grasp is chosen by the static Q_g, Sec. III-B)",
            f"{n} holdable grasps; Spearman rho(Q_g, OCP torque effort): {rho_txt}; {opt_txt}",
            _verdict(predicts and small, predicts or small), "fig_grasp_task")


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


def headline(ctx: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The report's headline numbers: ``quantity, value, unit, source``."""
    out: list[dict[str, Any]] = []

    def add(q, v, unit, src):
        out.append({"quantity": q, "value": v, "unit": unit, "source": src})

    g = ctx.get("grasp")
    if g:
        c, cmp = g["counts"], g["comparison"]
        add("grasp samples", int(c["total"]), "", "results/grasp/summary.json")
        add("kept by the collision filter", int(c["kept"]), "", "results/grasp/summary.json")
        add("holdable", int(c.get("holdable", 0)), "", "results/grasp/summary.json")
        add("mean Q_g without RICH (non-degenerate both ways)", cmp["mean_q_g_norich_both"], "",
            "results/grasp/summary.json")
        add("mean Q_g with RICH (non-degenerate both ways)", cmp["mean_q_g_both"], "", "results/grasp/summary.json")
        opt = g.get("optimal", {})
        if "q_g" in opt:
            add("Q_g of the optimum (RICH)", opt["q_g"], "", "results/grasp/summary.json")
    for (p, m, v), s in sorted((ctx.get("sim_summaries") or {}).items()):
        src = f"results/sim/{p}/{m}_{v}_summary.json"
        add(f"{p} {m} {v}: RMS tip error", s.get("rms_tip_error_mm"), "mm", src)
        add(f"{p} {m} {v}: mean total force (RICH-active steps)", s.get("mean_total_force_rich_active_N"), "N", src)
    sv = ctx.get("savings")
    if sv is not None:
        for _, r in sv[sv.setting == "default"].iterrows():
            add(f"{r.path} {r['mode']}: RICH's saving of the total force", r.saving_total_pct, "%",
                "results/claims/force_decomposition.csv")
            add(f"{r.path} {r['mode']}: RICH's saving of the manipulation part", r.saving_manipulation_pct, "%",
                "results/claims/force_decomposition.csv")
    xd = ctx.get("xi_decomposition")
    if xd is not None:
        labels = {"rich_active": "RICH-active steps", "quasi_static": "quasi-static steps"}
        for _, r in xd.iterrows():
            which = labels.get(r.subset, f"RICH-active steps low-passed to {r.cutoff_hz:g} Hz")
            add(f"{r.path} {r['mode']}: corr(xi_meas, xi*), {which}", r["corr"], "",
                "results/claims/xi_decomposition.csv")
    dist = ctx.get("disturbance")
    if dist is not None:
        for _, r in dist.iterrows():
            add(f"disturbance {r['mode']} {r.variant} {r.direction}: largest survivable pulse", r.max_pulse_N, "N",
                ctx.get("disturbance_source", "results/disturbance"))
    ocp = ctx.get("ocp")
    if ocp and "torque_effort_ocp" in ocp:
        src = f"results/ocp/{ocp['path']}/comparison.csv"
        add("OCP torque effort", ocp["torque_effort_ocp"], "N^2 m^2 s", src)
        add(f"LP ({ocp['lp_mode']} mode) torque effort", ocp["torque_effort_lp"], "N^2 m^2 s", src)
        add("OCP mean total force", ocp["force_ocp"], "N", src)
        add(f"LP ({ocp['lp_mode']} mode) mean total force", ocp["force_lp"], "N", src)
        if "torque_effort_replay" in ocp:
            add("OCP replay torque effort (applied in MuJoCo)", ocp["torque_effort_replay"], "N^2 m^2 s", src)
        if "tip_rms_ocp_mm" in ocp:
            add("OCP replay RMS tip error", ocp["tip_rms_ocp_mm"], "mm", src)
    gt = ctx.get("grasp_task")
    if gt:
        src = ctx.get("grasp_task_source", "results/grasp_task/summary.json")
        for p, d in (gt.get("spearman") or {}).items():
            add(f"grasp task {p}: Spearman rho(Q_g, OCP torque effort)",
                (d.get("ocp_torque_effort_Nm2s") or {}).get("rho"), "", src)
        to = (gt.get("overall") or {}).get("task_optimum")
        if to:
            add("grasp task: OCP effort saved by the task optimum over the Q_g optimum", to.get("saving_percent"),
                "%", src)
    return out


def run(cfg, out_dir: Path, *, sim_dirs: Sequence[Path], modes: Sequence[str] = ("object", "hand"),
        grasp_dir: Path | None = None, disturbance_dir: Path | None = None, ocp_dir: Path | None = None,
        sensitivity_dir: Path | None = None, hypothesis_dir: Path | None = None,
        grasp_task_dir: Path | None = None) -> dict:
    """The ``claims`` stage. ``sim_dirs``: ``results/sim/<path>`` directories, each with
    ``<mode>_<variant>.csv`` and ``_summary.json`` for every mode of ``modes`` and both variants;
    the other inputs are optional (their claims are left out when not given; ``hypothesis_dir``
    holds the Fig. 2 table ``table.csv``, :func:`fig2_row`). Writes ``claims.csv``,
    ``force_decomposition.csv``, ``savings.csv``, ``xi_decomposition.csv`` (the palm force taken
    apart, :mod:`rich_ocp.xi_balance`, one row per RICH run and subset), ``headline.csv``,
    ``summary.json`` and ``report.rst`` (the report's first page)."""
    import pandas as pd

    from rich_ocp import xi_balance
    from rich_ocp.io import write_json

    much = float(cfg.claims.much_smaller_pct)
    ctx: dict[str, Any] = {}
    if grasp_dir is not None:
        ctx["grasp"] = _read_json(Path(grasp_dir) / "summary.json", "grasp summary")
    if hypothesis_dir is not None and not (Path(hypothesis_dir) / "table.csv").is_file():
        raise UserError(f"hypothesis table: {Path(hypothesis_dir) / 'table.csv'} does not exist (run its stage first)")
    dec_rows, sims, xi_rows = [], {}, []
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
                                                  objective=objective_label(cfg.sim.force_objective,
                                                                            cfg.sim.min_force_eps),
                                                  status=s.get("status", "")))
                if variant == "rich":
                    try:
                        xi_rows += xi_balance.table(df, path=d.name, mode=mode, cutoff_hz=float(cfg.wrench.pos_hz))
                    except ValueError as exc:
                        raise UserError(f"simulation {csv}: {exc}") from None
    ctx["sim_summaries"] = sims
    ctx["xi_decomposition"] = pd.DataFrame(xi_rows, columns=list(xi_balance.COLUMNS))
    ctx["fig2_row"] = fig2_row(hypothesis_dir)
    dec = pd.DataFrame(dec_rows, columns=list(DECOMPOSITION_COLUMNS))
    sens = None
    if sensitivity_dir is not None:
        sens = _read_csv(Path(sensitivity_dir) / "sensitivity.csv", "claims sensitivity", DECOMPOSITION_COLUMNS)
        sens = sens.astype({"setting": str, "objective": str})
        dec = pd.concat([dec, sens[list(DECOMPOSITION_COLUMNS)].assign(
            setting=lambda t: "sensitivity: " + t.setting)], ignore_index=True)
        ctx["sensitivity_savings"] = savings(sens)
    ctx["savings"] = savings(dec[dec.setting == "default"])
    if disturbance_dir is not None:
        ctx["disturbance"] = _read_csv(Path(disturbance_dir) / "table.csv", "disturbance table",
                                       ["mode", "variant", "direction", "max_pulse_N"])
        ctx["disturbance_source"] = str(Path(disturbance_dir) / "table.csv")
        js = Path(disturbance_dir) / "summary.json"
        if js.is_file():
            ctx["disturbance_resolution_N"] = float(_read_json(js, "disturbance summary").get("resolution_N", 0.05))
    if ocp_dir is not None:
        ctx["ocp"] = _ocp_record(Path(ocp_dir))
    if grasp_task_dir is not None:
        ctx["grasp_task"] = _read_json(Path(grasp_task_dir) / "summary.json", "grasp-task summary")
        ctx["grasp_task_source"] = str(Path(grasp_task_dir) / "summary.json")
    claims = claims_table(ctx, much)
    pd.DataFrame(claims, columns=list(CLAIMS_COLUMNS)).to_csv(out_dir / "claims.csv", index=False)
    dec.to_csv(out_dir / "force_decomposition.csv", index=False, float_format="%.6g")
    ctx["xi_decomposition"].to_csv(out_dir / "xi_decomposition.csv", index=False, float_format="%.6g")
    all_sav = ctx["savings"] if sens is None else pd.concat(
        [ctx["savings"], ctx["sensitivity_savings"].assign(setting=lambda t: "sensitivity: " + t.setting)],
        ignore_index=True)
    all_sav.to_csv(out_dir / "savings.csv", index=False, float_format="%.6g")
    pd.DataFrame(headline(ctx), columns=["quantity", "value", "unit", "source"]).to_csv(
        out_dir / "headline.csv", index=False, float_format="%.6g")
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
        "(``reproduced``, ``partly``, ``not reproduced``; rules in ``rich_ocp/claims.py``).\n",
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
    """One paragraph: the palm force taken apart (:mod:`rich_ocp.xi_balance`), every RICH run."""
    from rich_ocp import xi_balance as X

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
