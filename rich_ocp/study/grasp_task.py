"""The grasp chosen for the writing task (beyond the paper): does Q_g predict the cost of writing?

The grasp stage (Sec. III-B, Fig. 5) picks the holdable grasp with the largest static quality
``Q_g`` (eq. 14). This study writes with other grasps too: for each grasp of a set, the
per-step RICH LP in the MuJoCo hand mode (Sec. IV; :mod:`rich_ocp.sim.hand_mode`) and the
CasADi trajectory optimisation (:mod:`rich_ocp.ocp`) on every path of ``grasp_task.paths``,
with that grasp's contacts and IK posture instead of the optimum's. It then ranks ``Q_g``
against each cost (Spearman) and finds the grasp the task itself would choose.

The grasps (*points*, :func:`point_ids`): fixed by the config before anything runs, so that the
workflow knows its jobs in advance (one job per grasp, like the points of a parameter sweep;
docs/sweep.md):

* ``top01 .. top<k>`` (``grasp_task.k_top``): the holdable samples (``samples.csv`` column
  ``holdable``) with the largest ``Q_g``, ties to the lowest ``sample_id`` (the grasp stage's
  own rule), so ``top01`` is the grasp stage's optimum (checked);
* ``rnd01 .. rnd<k>`` (``grasp_task.k_random``): the first ``k`` of a permutation, drawn with
  the config's ``seed``, of the other holdable samples in ``sample_id`` order (a larger
  ``k_random`` keeps the earlier draws).

The ranking uses the grasp stage's selected variant (``summary.json["selected"]``: ``Q_g`` with
RICH by default, the ``_norich`` columns otherwise). When fewer samples are holdable than asked,
the missing points are recorded as unavailable (``available`` 0) and left out of the numbers.

Stages (files at the edge, :func:`select`, :func:`grasp_record`, :func:`metrics_row`,
:func:`spearman_table`, :func:`task_optimum` return data):

``grasp-task-select`` (:func:`run_select`)
    ``selection.csv`` (one row per point) and ``grasps/<point>.json``: a grasp summary whose
    ``optimal`` entry is the point's sample, so that ``rich-ocp simulate --grasp`` and
    ``rich-ocp ocp --grasp`` write with that grasp.
``grasp-task`` (:func:`run_point`, one job per grasp)
    every path: the hand-mode RICH-LP run, then the OCP with ``grasp_task.ocp``'s overrides of
    the ``ocp`` block (a coarser OCP than the main stage's: the default 16 knot intervals give
    the optimum's torque effort on the triangle and the logo within 1 % of N = 200's; the
    friction rows hold at the nodes only, so between them the planned margin is negative, down
    to about −1 N: the constraint of the task optimum reads the hand-mode LP's margin by
    default), interpreted unless ``grasp_task.compile``, its initial guess from the hand
    run's forces (``ocp.guess: lp_run``), its dense trajectory sampled every
    ``grasp_task.dense_dt_s`` (the control period with a replay); no verification and,
    unless the overrides set ``replay: true``, no MuJoCo replay (the main ``ocp`` stage
    verifies the method; here only the solver's status counts). The
    metrics are those of the OCP stage's ``comparison.csv`` (:mod:`rich_ocp.ocp.compare`).
    A run that fails (OCP not solved, pen dropped) is a result, recorded with its status.
``grasp-task-summary`` (:func:`run_summary`)
    ``table.csv`` (one row per grasp and path), ``spearman.csv`` (per path and metric) and
    ``summary.json`` (the task optimum and its saving over the ``Q_g`` optimum).

The task optimum: among the *feasible* grasps (both runs succeeded on every path, and the
smallest friction margin of ``grasp_task.margin_from``'s runs is at least
``grasp_task.min_margin_N`` on every path), the one with the least OCP torque effort summed
over the paths (and, per path, the least effort on that path). Ties: larger ``Q_g``, then lower
``sample_id``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rich_ocp.core.errors import UserError

log = logging.getLogger(__name__)

__all__ = [
    "SELECTION_COLUMNS",
    "METRIC_COLUMNS",
    "TABLE_COLUMNS",
    "SPEARMAN_METRICS",
    "point_ids",
    "study_config",
    "select",
    "grasp_record",
    "run_select",
    "metrics_row",
    "run_point",
    "spearman_table",
    "spearman_exact_p",
    "SPEARMAN_EXACT_MAX_N",
    "task_optimum",
    "run_summary",
]

SELECTION_COLUMNS = ("point", "role", "rank", "available", "sample_id", "q_g", "hold_margin")
"""``selection.csv``: ``role`` ``top`` | ``random``; ``rank`` the sample's rank by ``Q_g`` among the
holdable samples (1 = the grasp stage's optimum); ``available`` 0 for a point with no sample
(fewer holdable samples than asked; ``sample_id`` -1)."""

METRIC_COLUMNS = (
    "point", "path",
    "ocp_status", "ocp_success", "ocp_iterations", "ocp_solve_time_s", "ocp_guess",
    "ocp_torque_effort_Nm2s", "ocp_mean_total_force_N", "ocp_peak_total_force_N",
    "ocp_min_friction_margin_N", "ocp_tip_rms_error_mm",
    "lp_status", "lp_torque_effort_Nm2s", "lp_mean_total_force_N", "lp_peak_total_force_N",
    "lp_min_friction_margin_N", "lp_tip_rms_error_mm", "lp_fallbacks", "lp_d_min",
    "wall_time_s",
)
"""``points/<point>/metrics.csv``: one row per path; ``ocp_*`` the OCP as planned (its tip error:
its MuJoCo replay, empty without), ``lp_*`` the hand-mode RICH-LP run (docs/data.md)."""

TABLE_COLUMNS = ("point", "role", "rank", "sample_id", "q_g", "hold_margin", *METRIC_COLUMNS[1:])
"""``table.csv``: the selection's columns and the metrics, one row per available grasp and path."""

SPEARMAN_METRICS = (
    "ocp_torque_effort_Nm2s", "lp_torque_effort_Nm2s", "ocp_mean_total_force_N", "lp_mean_total_force_N",
    "ocp_peak_total_force_N", "lp_peak_total_force_N", "ocp_min_friction_margin_N", "lp_min_friction_margin_N",
    "lp_tip_rms_error_mm", "ocp_tip_rms_error_mm",
)
"""The metrics ``Q_g`` is ranked against (``spearman.csv``)."""

ROLES = ("top", "random")


# --------------------------------------------------------------------------------------
# Points and their grasps
# --------------------------------------------------------------------------------------
def _intervals_text(n, oc) -> int | str:
    """An OCP's knot intervals for the summary: the fixed ``n_intervals``, or its rate."""
    return int(n) if n is not None else f"{float(oc.knots_per_s):g} per s of the path"


def point_ids(k_top: int, k_random: int) -> list[str]:
    """The study's points: ``top01..`` (``k_top`` of them), then ``rnd01..`` (``k_random``)."""
    width = max(2, len(str(max(k_top, k_random))))
    return ([f"top{i:0{width}d}" for i in range(1, k_top + 1)]
            + [f"rnd{i:0{width}d}" for i in range(1, k_random + 1)])


def _columns(selected: str) -> tuple[str, str, str]:
    suffix = "" if selected == "optimal" else "_norich"
    return f"q_g{suffix}", f"holdable{suffix}", f"hold_margin{suffix}"


def select(samples, grasp_summary: Mapping[str, Any], k_top: int, k_random: int, seed: int):
    """The points of the study as a DataFrame (:data:`SELECTION_COLUMNS`) from the grasp stage's
    ``samples.csv`` (a DataFrame) and ``summary.json`` (a dict)."""
    import pandas as pd

    selected = str(grasp_summary.get("selected", "optimal"))
    qcol, hcol, mcol = _columns(selected)
    missing = [c for c in ("sample_id", qcol, hcol, mcol) if c not in samples.columns]
    if missing:
        raise UserError(f"grasp samples.csv lacks the column(s) {', '.join(missing)} (rerun `rich-ocp grasp`)")
    q = samples[qcol].to_numpy(float)
    hold = samples[(samples[hcol].to_numpy() == 1) & np.isfinite(q)]
    order = hold.assign(_neg=-hold[qcol].to_numpy(float)).sort_values(["_neg", "sample_id"], kind="mergesort")
    rank = {int(s): i + 1 for i, s in enumerate(order["sample_id"].to_numpy())}
    top = order.iloc[:k_top]
    opt = grasp_summary.get(selected)
    if len(top) and (not opt or int(opt["sample_id"]) != int(top["sample_id"].iloc[0])):
        raise UserError(f"grasp summary's {selected} (sample {opt and opt.get('sample_id')}) is not the holdable "
                        f"sample of largest {qcol} in samples.csv (sample {int(top['sample_id'].iloc[0])}): the two "
                        "files come from different grasp runs")
    rest = order.iloc[k_top:].sort_values("sample_id", kind="mergesort")
    perm = np.random.default_rng(int(seed)).permutation(len(rest))[:k_random]
    rnd = rest.iloc[perm]
    ids = point_ids(k_top, k_random)
    rows = []
    for i, pid in enumerate(ids):
        role = "top" if i < k_top else "random"
        grp, j = (top, i) if role == "top" else (rnd, i - k_top)
        if j < len(grp):
            r = grp.iloc[j]
            sid = int(r["sample_id"])
            rows.append({"point": pid, "role": role, "rank": rank[sid], "available": 1, "sample_id": sid,
                         "q_g": float(r[qcol]), "hold_margin": float(r[mcol])})
        else:
            rows.append({"point": pid, "role": role, "rank": -1, "available": 0, "sample_id": -1,
                         "q_g": math.nan, "hold_margin": math.nan})
    return pd.DataFrame(rows, columns=list(SELECTION_COLUMNS))


def grasp_record(samples, candidates, sample_id: int, fingers: Sequence[str], selected: str = "optimal"
                 ) -> dict[str, Any]:
    """The grasp stage's description of sample ``sample_id`` (the keys of ``summary.json``'s
    ``optimal`` that ``samples.csv`` and ``candidates.csv`` hold: contacts, IK posture,
    candidate indices, ``Q_g``, holdability), for :func:`rich_ocp.sim.inputs.initial_grasp`."""
    row = samples[samples["sample_id"] == int(sample_id)]
    if row.empty:
        raise UserError(f"grasp sample {sample_id} is not in samples.csv (not evaluated)")
    row = row.iloc[0]
    K = int(candidates["k"].max()) + 1
    sid = int(sample_id)
    ks = [sid // (K * K), (sid // K) % K, sid % K]
    cands = []
    for f, k in zip(fingers, ks):
        c = candidates[(candidates["finger"] == f) & (candidates["k"] == k)]
        if c.empty:
            raise UserError(f"grasp candidates.csv has no candidate {k} of finger {f} (sample {sid})")
        cands.append(c.iloc[0])
    qcol, hcol, mcol = _columns(selected)
    suffix = "" if selected == "optimal" else "_norich"
    return {
        "sample_id": sid, "row": int(np.flatnonzero(samples["sample_id"].to_numpy() == sid)[0]),
        "candidates": ks,
        "i_theta": [int(c["i_theta"]) for c in cands], "i_axial": [int(c["i_axial"]) for c in cands],
        "theta": [float(c["theta"]) for c in cands], "axial": [float(c["axial"]) for c in cands],
        "contacts": [[float(row[f"p{i}{a}"]) for a in "xyz"] for i in (1, 2, 3)],
        "fingertip_centres": [[float(c[f"tip_{a}"]) for a in "xyz"] for c in cands],
        "q": [[float(c[f"q{j}"]) for j in (1, 2, 3, 4)] for c in cands],
        "ik_residual": [float(c["ik_residual"]) for c in cands],
        "passes_filter": bool(row["passes_filter"]), "fingers": list(fingers),
        "q_g": float(row[qcol]), "hold_margin": float(row[mcol]), "holdable": bool(row[hcol]),
        "mean_force": float(row[f"mean_force{suffix}"]), "n_achievable": int(row[f"n_achievable{suffix}"]),
        "selected_by": "rich" if selected == "optimal" else "norich",
        "grid_size": K,
    }


def _read_grasp_dir(grasp_dir: Path):
    import pandas as pd

    from rich_ocp.core.io import read_json

    for f in ("samples.csv", "candidates.csv", "summary.json"):
        if not (grasp_dir / f).is_file():
            raise UserError(f"grasp-task: {grasp_dir / f} does not exist (run `rich-ocp grasp`)")
    return pd.read_csv(grasp_dir / "samples.csv"), pd.read_csv(grasp_dir / "candidates.csv"), \
        read_json(grasp_dir / "summary.json")


def run_select(cfg, out_dir: Path, *, grasp_dir: Path) -> dict[str, Any]:
    """``rich-ocp grasp-task-select``: ``selection.csv`` and ``grasps/<point>.json``."""
    from rich_ocp.core.io import write_json

    gt = cfg.grasp_task
    grasp_dir = Path(grasp_dir)
    samples, candidates, gsum = _read_grasp_dir(grasp_dir)
    sel = select(samples, gsum, gt.k_top, gt.k_random, cfg.seed)
    selected = str(gsum.get("selected", "optimal"))
    fingers = list(gsum.get("fingers") or (gsum.get(selected) or {}).get("fingers") or ())
    if len(fingers) != 3:
        raise UserError(f"grasp summary {grasp_dir / 'summary.json'} names no three writing fingers")
    (out_dir / "grasps").mkdir()
    for r in sel.itertuples(index=False):
        info = {"point": r.point, "role": r.role, "rank": int(r.rank), "available": bool(r.available)}
        rec = None
        if r.available:
            rec = grasp_record(samples, candidates, r.sample_id, fingers, selected)
            rec["source"] = f"grasp sample {r.sample_id} (grasp-task {r.point}, Q_g rank {r.rank})"
        write_json(out_dir / "grasps" / f"{r.point}.json",
                   {"selected": "optimal", "optimal": rec, "fingers": fingers, "grasp_task": info,
                    "grasp_dir": str(grasp_dir)})
    sel.to_csv(out_dir / "selection.csv", index=False, float_format="%.10g")
    n_av = int(sel["available"].sum())
    if n_av < len(sel):
        log.warning("grasp-task: %d of %d points have no grasp (%d holdable samples)", len(sel) - n_av, len(sel),
                    int(gsum.get("counts", {}).get("holdable", -1)))
    return {"points": len(sel), "available": n_av, "sample_ids": sel["sample_id"].tolist()}


# --------------------------------------------------------------------------------------
# One grasp
# --------------------------------------------------------------------------------------
def study_config(cfg):
    """``cfg`` with ``grasp_task.ocp``'s overrides of the ``ocp`` block and no frame recording in
    hand mode (``sim.hand.record_hz: 0``), through the ordinary config checks."""
    from rich_ocp.study import sweep

    values = {f"ocp.{k}": v for k, v in cfg.grasp_task.ocp.items()}
    values["sim.hand.record_hz"] = 0.0
    return sweep.assign(cfg, values)


def _check_paths(cfg) -> None:
    names = [p.name for p in cfg.paths]
    bad = [p for p in cfg.grasp_task.paths if p not in names]
    if bad:
        raise UserError(f"grasp_task.paths: {', '.join(bad)} not in the config's paths; configured: "
                        f"{', '.join(names)}")


def _solve_ocp(cfg, inputs, lp_rows, compile: bool, dt: float) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The OCP of ``inputs`` (its plan and grasp): ``(record, comparison row or None)``."""
    from rich_ocp.ocp import compare, dense, guess, problem, solver, transcription
    from rich_ocp.ocp.stage import replay_hook

    oc = cfg.ocp
    try:
        pb = problem.build_problem(cfg, inputs.reg, inputs.plan, inputs.grasp.contacts, inputs.grasp.q,
                                   desc=inputs.desc)
        tr = transcription.make_transcription(pb)
    except problem.OCPError as exc:
        return {"status": "setup_failed", "success": False, "failure_reason": str(exc), "iterations": 0,
                "solve_time_s": math.nan, "guess": {}}, None
    lp_run = lp_rows if oc.guess == "lp_run" else None
    Zn, ginfo = guess.z_guess(pb, tr.nodes, lp_run, "" if lp_run is not None else "no hand-mode run")
    nlp = tr.build(compile=bool(compile) and tr.kind == "collocation")
    res = solver.solve(tr, nlp, tr.guess(Zn))
    rec: dict[str, Any] = {"status": res.status, "success": bool(res.success), "failure_reason": "",
                           "iterations": int(res.iterations), "solve_time_s": float(res.solve_time_s),
                           "objective": res.objective, "N": tr.N, "transcription": tr.kind, "guess": ginfo,
                           "compiled": bool(nlp.compiled)}
    if not res.success:
        rec["failure_reason"] = f"{res.solver} returned {res.status} after {res.iterations} iterations"
        return rec, None
    if oc.replay:
        dt = 1.0 / cfg.sim.control_hz      # the replay feeds the dense torques forward at the control period
    traj = dense.dense_trajectory(tr, res.sol, dt=dt)
    rec["dense_dt_s"] = float(dt)
    if oc.replay:
        rp = replay_hook(traj, pb, cfg)
        rp.pop("_trace", None)
        rp.pop("_rows", None)
        rec["replay"] = rp
    return rec, compare.ocp_row(rec, traj, pb.mu)


def metrics_row(point: str, path: str, ocp: Mapping[str, Any], ocp_row: Mapping[str, Any] | None,
                lp_summary: Mapping[str, Any], lp_row: Mapping[str, Any], wall_time_s: float) -> dict[str, Any]:
    """One row of ``metrics.csv`` (:data:`METRIC_COLUMNS`) from the OCP's record and comparison
    row (None when it was not solved) and the hand-mode LP run's summary and comparison row."""
    o = ocp_row or {}

    def num(d, k):
        v = d.get(k, math.nan)
        return math.nan if v is None else float(v)

    g = ocp.get("guess") or {}
    return {
        "point": point, "path": path,
        "ocp_status": ocp.get("status", ""), "ocp_success": int(bool(ocp.get("success"))),
        "ocp_iterations": int(ocp.get("iterations", 0)), "ocp_solve_time_s": num(ocp, "solve_time_s"),
        "ocp_guess": g.get("source", ""),
        "ocp_torque_effort_Nm2s": num(o, "torque_effort_Nm2s"), "ocp_mean_total_force_N": num(o, "mean_total_force_N"),
        "ocp_peak_total_force_N": num(o, "peak_total_force_N"),
        "ocp_min_friction_margin_N": num(o, "min_friction_margin_N"), "ocp_tip_rms_error_mm": num(o, "tip_rms_error_mm"),
        "lp_status": lp_summary.get("status", ""),
        "lp_torque_effort_Nm2s": num(lp_row, "torque_effort_Nm2s"),
        "lp_mean_total_force_N": num(lp_row, "mean_total_force_N"),
        "lp_peak_total_force_N": num(lp_row, "peak_total_force_N"),
        "lp_min_friction_margin_N": num(lp_row, "min_friction_margin_N"),
        "lp_tip_rms_error_mm": num(lp_row, "tip_rms_error_mm"),
        "lp_fallbacks": int(lp_summary.get("lp_fallbacks", 0)), "lp_d_min": num(lp_summary, "d_min"),
        "wall_time_s": float(wall_time_s),
    }


def run_point(cfg, out_dir: Path, *, point: str, grasp: Path, registration: Path,
              base_dir: Path = Path(".")) -> dict[str, Any]:
    """``rich-ocp grasp-task``: the grasp ``grasp`` (``grasps/<point>.json`` of the select stage)
    writes every path of ``grasp_task.paths`` with the hand-mode RICH LP and the OCP; writes
    ``metrics.csv`` and ``point.json``."""
    import pandas as pd

    from rich_ocp import sim
    from rich_ocp.core.io import write_json
    from rich_ocp.ocp.compare import lp_row
    from rich_ocp.sim.inputs import load_grasp_summary, load_inputs

    _check_paths(cfg)
    gs = load_grasp_summary(grasp)
    info = gs.get("grasp_task") or {}
    if info.get("point", point) != point:
        raise UserError(f"--grasp {grasp} is the grasp of point {info.get('point')}, not {point}")
    t_start = time.perf_counter()
    rows: list[dict[str, Any]] = []
    record: dict[str, Any] = {"point": point, "grasp_task": info, "paths": {}}
    if not gs.get("optimal"):
        record.update(available=False, sample_id=-1)
        log.warning("grasp-task %s: no grasp (fewer holdable samples than points): nothing to run", point)
    else:
        opt = gs["optimal"]
        record.update(available=True, sample_id=int(opt["sample_id"]), q_g=opt.get("q_g"))
        cs = study_config(cfg)
        for path in cfg.grasp_task.paths:
            t0 = time.perf_counter()
            inputs = load_inputs(cs, registration, grasp, path, base_dir)
            try:
                hand = sim.simulate(inputs, cs, mode="hand", rich=True)
            except ValueError as exc:
                raise UserError(f"grasp-task {point} {path}: {exc}") from None
            hs = hand.summary
            lpr = lp_row(hand.rows, hs, "rich_lp", "hand", float(cs.friction.mu))
            ocp, ocpr = _solve_ocp(cs, inputs, hand.rows, cfg.grasp_task.compile, cfg.grasp_task.dense_dt_s)
            wall = time.perf_counter() - t0
            rows.append(metrics_row(point, path, ocp, ocpr, hs, lpr, wall))
            record["paths"][path] = {"hand": {k: hs.get(k) for k in (
                "status", "failure_reason", "rms_tip_error_mm", "max_tip_error_mm", "mean_total_force_N",
                "lp_fallbacks", "d_min", "max_slip_mm", "contacts_source", "grasp_sample_id")},
                "ocp": ocp, "wall_time_s": wall}
            log.info("grasp-task %s %s: hand LP %s (RMS %.3f mm), OCP %s (%d iterations), effort %.4g N^2 m^2 s; "
                     "%.1f s", point, path, hs.get("status"), hs.get("rms_tip_error_mm", math.nan), ocp["status"],
                     ocp["iterations"], rows[-1]["ocp_torque_effort_Nm2s"], wall)
    record["wall_time_s"] = time.perf_counter() - t_start
    pd.DataFrame(rows, columns=list(METRIC_COLUMNS)).to_csv(out_dir / "metrics.csv", index=False,
                                                             float_format="%.10g")
    write_json(out_dir / "point.json", record)
    return {"point": point, "sample_id": record["sample_id"],
            "ocp_status": {r["path"]: r["ocp_status"] for r in rows},
            "lp_status": {r["path"]: r["lp_status"] for r in rows}}


# --------------------------------------------------------------------------------------
# Summary
# --------------------------------------------------------------------------------------
def _ok(table):
    """Per row: the metric's run succeeded (OCP columns: solved; LP columns: status ok)."""
    return {"ocp": table["ocp_success"].to_numpy(int) == 1, "lp": (table["lp_status"] == "ok").to_numpy()}


SPEARMAN_EXACT_MAX_N = 8
"""Up to this many grasps the p-value is exact (all n! orderings); above it, scipy's t
approximation, which is poor for small n (it gives p = 0 for a perfect rank order of 3)."""


def spearman_exact_p(x, y) -> float:
    """Two-sided p-value of Spearman's rho under the null of exchangeable ranks: the share of
    the n! orderings of ``y``'s ranks whose |rho| is at least the observed one. Distinct rho
    values of n ≤ 8 ranks lie at least 6/(n(n² − 1)) ≥ 0.01 apart, so the comparison is
    decided with a 1e-9 band, never by rounding."""
    import itertools

    from scipy import stats

    rx = stats.rankdata(x) - (len(x) + 1) / 2.0
    ry = stats.rankdata(y) - (len(y) + 1) / 2.0
    norm = math.sqrt(float(rx @ rx) * float(ry @ ry))
    observed = abs(float(rx @ ry)) / norm
    perms = np.array(list(itertools.permutations(range(len(y)))))
    rhos = np.abs(ry[perms] @ rx) / norm
    return float(np.count_nonzero(rhos >= observed - 1e-9)) / len(perms)


def spearman_table(table):
    """Spearman's rank correlation of ``Q_g`` with every metric of :data:`SPEARMAN_METRICS`, per
    path, over the grasps whose run of that metric succeeded and whose value is finite:
    ``path, metric, n, rho, p_value`` (NaN with fewer than 3 grasps or a constant column; the
    p-value exact up to :data:`SPEARMAN_EXACT_MAX_N` grasps, :func:`spearman_exact_p`)."""
    import pandas as pd
    from scipy import stats

    rows = []
    for path in dict.fromkeys(table["path"]):
        t = table[table["path"] == path]
        ok = _ok(t)
        for m in SPEARMAN_METRICS:
            x = t["q_g"].to_numpy(float)
            y = t[m].to_numpy(float)
            keep = ok[m.split("_")[0]] & np.isfinite(x) & np.isfinite(y)
            x, y = x[keep], y[keep]
            rho = p = math.nan
            if len(x) >= 3 and np.ptp(x) > 0 and np.ptp(y) > 0:
                res = stats.spearmanr(x, y)
                rho, p = float(res.statistic), float(res.pvalue)
                if len(x) <= SPEARMAN_EXACT_MAX_N:
                    p = spearman_exact_p(x, y)
            rows.append({"path": path, "metric": m, "n": int(len(x)), "rho": rho, "p_value": p})
    return pd.DataFrame(rows, columns=["path", "metric", "n", "rho", "p_value"])


def _pick(cands) -> Any:
    """The row of least ``effort`` (ties: larger ``q_g``, then lower ``sample_id``)."""
    order = cands.assign(_neg=-cands["q_g"]).sort_values(["effort", "_neg", "sample_id"], kind="mergesort")
    return order.iloc[0]


def task_optimum(table, paths: Sequence[str], min_margin: float, margin_from: str = "hand_lp") -> dict[str, Any]:
    """The grasp of least OCP torque effort among the feasible ones (module docstring), overall
    (effort summed over ``paths``) and per path, with its saving over the ``Q_g`` optimum (the
    ``rank`` 1 grasp): ``saving_percent = 100 (1 − E_task / E_Q_g-optimum)``."""
    mcol = "lp_min_friction_margin_N" if margin_from == "hand_lp" else "ocp_min_friction_margin_N"
    t = table.copy()
    t["feasible_path"] = ((t["ocp_success"] == 1) & (t["lp_status"] == "ok")
                          & np.isfinite(t["ocp_torque_effort_Nm2s"]) & (t[mcol] >= min_margin))
    by = t.groupby("point", sort=False)
    g = by.agg(sample_id=("sample_id", "first"), q_g=("q_g", "first"), rank=("rank", "first"),
               role=("role", "first"), effort=("ocp_torque_effort_Nm2s", "sum"),
               n_paths=("path", "nunique"), n_feasible=("feasible_path", "sum"),
               margin=(mcol, "min"))
    g["feasible"] = (g["n_paths"] == len(paths)) & (g["n_feasible"] == len(paths))
    g = g.reset_index()

    def entry(row, ref) -> dict[str, Any]:
        out = {"point": row["point"], "sample_id": int(row["sample_id"]), "q_g": float(row["q_g"]),
               "rank": int(row["rank"]), "role": row["role"], "effort_Nm2s": float(row["effort"]),
               "margin_N": float(row["margin"])}
        if ref is not None and math.isfinite(float(ref["effort"])) and float(ref["effort"]) > 0:
            out["saving_percent"] = 100.0 * (1.0 - float(row["effort"]) / float(ref["effort"]))
        else:
            out["saving_percent"] = math.nan
        return out

    def optimum_of(rows, feasible) -> dict[str, Any]:
        ref = rows[rows["rank"] == 1]
        ref = ref.iloc[0] if len(ref) else None
        out: dict[str, Any] = {
            "q_g_optimum": None if ref is None else {**entry(ref, None), "feasible": bool(ref["feasible"])},
            "n_grasps": int(len(rows)), "n_feasible": int(feasible.sum()),
        }
        out["task_optimum"] = entry(_pick(rows[feasible]), ref) if feasible.any() else None
        if out["q_g_optimum"] is not None:
            out["q_g_optimum"].pop("saving_percent", None)
        return out

    res: dict[str, Any] = {"min_margin_N": float(min_margin), "margin_from": margin_from, "margin_column": mcol,
                           "paths": list(paths), "overall": optimum_of(g, g["feasible"].to_numpy(bool)),
                           "per_path": {}}
    for path in paths:
        tp = t[t["path"] == path].rename(columns={"ocp_torque_effort_Nm2s": "effort", mcol: "margin"})
        tp = tp.assign(feasible=tp["feasible_path"])
        res["per_path"][path] = optimum_of(tp, tp["feasible"].to_numpy(bool))
    return res


def _read_csv(path: Path, what: str, columns: Sequence[str]):
    import pandas as pd

    if not path.is_file():
        raise UserError(f"grasp-task summary: {path} does not exist (run `rich-ocp {what}`)")
    df = pd.read_csv(path)
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise UserError(f"grasp-task summary: {path} lacks the column(s) {', '.join(missing)}")
    return df


def table_from(selection, metrics: Mapping[str, Any]):
    """``table.csv`` from the selection and each available point's ``metrics.csv`` (by point)."""
    import pandas as pd

    parts = []
    for r in selection.itertuples(index=False):
        if not int(r.available):
            continue
        m = metrics[r.point].copy()
        for c in ("role", "rank", "sample_id", "q_g", "hold_margin"):
            m[c] = getattr(r, c)
        parts.append(m)
    if not parts:
        return pd.DataFrame(columns=list(TABLE_COLUMNS))
    return pd.concat(parts, ignore_index=True)[list(TABLE_COLUMNS)]


def run_summary(cfg, out_dir: Path, *, study_dir: Path) -> dict[str, Any]:
    """``rich-ocp grasp-task-summary``: ``table.csv``, ``spearman.csv`` and ``summary.json``
    from ``<study_dir>/selection.csv`` and ``<study_dir>/points/<point>/metrics.csv``."""
    from rich_ocp.core.io import write_json

    gt = cfg.grasp_task
    study_dir = Path(study_dir)
    sel = _read_csv(study_dir / "selection.csv", "grasp-task-select", SELECTION_COLUMNS)
    want = point_ids(gt.k_top, gt.k_random)
    if list(sel["point"]) != want:
        raise UserError(f"grasp-task summary: {study_dir / 'selection.csv'} has the points {', '.join(sel['point'])}, "
                        f"the config {', '.join(want)}: rerun `rich-ocp grasp-task-select` with this config")
    metrics = {}
    for r in sel.itertuples(index=False):
        if int(r.available):
            m = _read_csv(study_dir / "points" / r.point / "metrics.csv", "grasp-task", METRIC_COLUMNS)
            m = m.astype({"ocp_status": str, "lp_status": str, "ocp_guess": str})
            if sorted(m["path"]) != sorted(gt.paths):
                raise UserError(f"grasp-task summary: point {r.point} wrote the paths {', '.join(m['path'])}, the "
                                f"config asks for {', '.join(gt.paths)}: rerun its `rich-ocp grasp-task` job")
            metrics[r.point] = m
    table = table_from(sel, metrics)
    sp = spearman_table(table)
    opt = task_optimum(table, list(gt.paths), gt.min_margin_N, gt.margin_from)
    table.to_csv(out_dir / "table.csv", index=False, float_format="%.10g")
    sp.to_csv(out_dir / "spearman.csv", index=False, float_format="%.6g")
    counts = {
        "points": int(len(sel)), "available": int(sel["available"].sum()),
        "runs": int(len(table)), "ocp_failed": int((table["ocp_success"] != 1).sum()),
        "lp_failed": int((table["lp_status"] != "ok").sum()),
    }
    summary = {
        "counts": counts, "k_top": gt.k_top, "k_random": gt.k_random, "paths": list(gt.paths),
        "ocp_overrides": dict(gt.ocp), "seed": cfg.seed,
        "ocp_n_intervals": _intervals_text(dict(gt.ocp).get("n_intervals", cfg.ocp.n_intervals), cfg.ocp),
        "main_ocp_n_intervals": _intervals_text(cfg.ocp.n_intervals, cfg.ocp),
        "spearman": {p: {r.metric: {"rho": r.rho, "p_value": r.p_value, "n": int(r.n)}
                         for r in sp[sp["path"] == p].itertuples(index=False)} for p in dict.fromkeys(sp["path"])},
        **opt,
    }
    write_json(out_dir / "summary.json", summary)
    ov = opt["overall"]
    to = ov.get("task_optimum")
    log.info("grasp-task: %d grasps x %d paths, %d OCP and %d LP runs failed; task optimum %s",
             counts["available"], len(gt.paths), counts["ocp_failed"], counts["lp_failed"],
             "none feasible" if to is None else f"{to['point']} (sample {to['sample_id']}), saves "
             f"{to['saving_percent']:.1f} % over the Q_g optimum")
    return {"counts": counts, "task_optimum": to, "spearman_effort": {
        p: summary["spearman"][p].get("ocp_torque_effort_Nm2s", {}).get("rho") for p in summary["spearman"]}}
