"""The simulation's data layout by name: log columns per mode, statuses, and the summary.

Every mode logs one row per control step into a preallocated structured array whose fields
are these names (:func:`log_dtype`); the per-step laws write their rows field by field by
name (``rich_ocp/sim/actuation.py`` assembles a row from a dict of expressions keyed by
these names), so a column is never addressed by position. The CSV
(``results/sim/<path>/<mode>_<variant>.csv``, ``docs/data.md``) holds the plan's rows
(``t ≥ 0``) and the :func:`csv_columns`; the internal columns (``INTERNAL``) are kept for the
monitors and the summary only.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "STATUS_CODES",
    "LP_STATUSES",
    "BASE_COLUMNS",
    "HAND_COLUMNS",
    "REPLAY_COLUMNS",
    "INTERNAL",
    "csv_columns",
    "log_columns",
    "log_dtype",
    "to_frame",
    "summarize",
]

STATUS_CODES = {"ok": 0, "dropped": 2, "slip": 3, "unstable": 4}
"""Run status -> exit/status code (``summary['status_code']``; the CLI exits 3 when not 0)."""

LP_STATUSES = ("optimal", "relaxed", "fallback", "failed", "tie_break_failed")
"""Per-step LP status by code 0..4 (``lp_status`` column; see :mod:`rich_ocp.sim.lp`): 4 = the
tie-break (``sim.lp_tie_break``) failed and the LP's own optimum was kept."""


def _xyz(prefix: str, suffix: str = "") -> list[str]:
    return [f"{prefix}{a}{suffix}" for a in "xyz"]


BASE_COLUMNS: tuple[str, ...] = tuple(
    ["t"] + _xyz("tip_des_") + _xyz("tip_") + ["pen_down"]
    + [f"p{i}{a}" for i in (1, 2, 3) for a in "xyz"] + _xyz("com_")
    + [f"wd{k}" for k in range(6)] + ["xi_pred", "xi_meas"]
    + [f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"] + ["f1", "f2", "f3"]
    + [f"fm{i}{a}" for i in (1, 2, 3) for a in "xyz"] + ["fm1", "fm2", "fm3"]
    + ["d", "lp_status"] + [f"tau{k}" for k in range(12)]
    + _xyz("pr_") + _xyz("xo_")
    + _xyz("paper_model_") + _xyz("paper_") + _xyz("other_") + _xyz("inertial_")
)
"""Columns of every mode (object mode's CSV): the controller's geometry of the row included
(``pr_*``: the palm contact point ``p_r``, ``xo_*``: the object frame's ``x_o``), so that a row's
``xi_pred`` and ``G_f f = w̃`` can be recomputed from the row alone; then the pen's force
balance over the physics step(s) of ``xi_meas`` (``paper_model_*``: the paper force ``f_e`` that
``w_d`` assumes; ``paper_*``, ``other_*``: the measured forces of the paper and of the hand's
other contacts; ``inertial_*``: ``m (a − g)`` from the pen's measured acceleration), so that
``xi_meas − xi_pred`` can be taken apart from the row alone (:mod:`rich_ocp.xi_balance`)."""

HAND_COLUMNS: tuple[str, ...] = ("slip1", "slip2", "slip3", "drift1", "drift2", "drift3", "n_contacts",
                                 "link_force")
"""Hand mode's extra columns (after :data:`BASE_COLUMNS`)."""

REPLAY_COLUMNS: tuple[str, ...] = ("n_contacts", "link_force", "tau_ff_norm", "tau_fb_norm")
"""The OCP replay's extra columns."""

INTERNAL: tuple[str, ...] = ("writing", "rich_active", "clipped", "flags", "axis_err", "palm_gap",
                             "ik_residual", "ctrl_us", "cmd_us", "phys_us")
"""Columns for the monitors and the summary, not written to the CSV: ``writing`` (1 from the
plan's first step, 0 while settling; settling rows have ``t < 0``), ``rich_active`` (``x_oᵀ F_d > 0``),
``clipped`` (a torque hit the actuator range), ``flags`` (the physics step's instability bits),
``axis_err`` and ``palm_gap`` [m] (object mode's drop criteria), ``ik_residual`` [m] (object
mode's IK posture on its update steps), and the step's timing [µs, wall]:
``ctrl_us`` the controller (desired wrench, RICH, LP), ``cmd_us`` the whole command (controller,
IK, torques, log row), ``phys_us`` the physics steps."""


def csv_columns(mode: str) -> list[str]:
    """Columns of ``<mode>_<variant>.csv`` (docs/data.md)."""
    if mode == "object":
        return list(BASE_COLUMNS)
    if mode == "hand":
        return list(BASE_COLUMNS + HAND_COLUMNS)
    if mode == "replay":
        return list(BASE_COLUMNS + REPLAY_COLUMNS)
    raise ValueError(f"mode {mode!r} is not one of: object, hand, replay")


def log_columns(mode: str) -> list[str]:
    return csv_columns(mode) + list(INTERNAL)


def log_dtype(mode: str) -> np.dtype:
    """Structured dtype of the log: one float64 field per :func:`log_columns` name."""
    return np.dtype([(c, np.float64) for c in log_columns(mode)])


def to_frame(log: np.ndarray, mode: str, rows: slice | np.ndarray | None = None):
    """The CSV table (pandas) of a structured log: ``lp_status`` as names, ``pen_down`` bool."""
    import pandas as pd

    sel = log if rows is None else log[rows]
    cols = csv_columns(mode)
    flat = sel.view(np.float64).reshape(len(sel), -1)[:, :len(cols)] if len(sel) else np.zeros((0, len(cols)))
    df = pd.DataFrame(flat, columns=cols)
    codes = df["lp_status"].to_numpy()
    df["lp_status"] = np.array([LP_STATUSES[int(c)] if np.isfinite(c) else "failed" for c in codes], dtype=object)
    df["pen_down"] = df["pen_down"].to_numpy() > 0.5
    return df


def summarize(df, rich_active=None, ctrl_us=None) -> dict[str, Any]:
    """Run statistics of a CSV table (docs/data.md ``<mode>_<variant>_summary.json``)."""
    out: dict[str, Any] = {}
    pen = df["pen_down"].to_numpy(bool)
    des = df[["tip_des_x", "tip_des_y", "tip_des_z"]].to_numpy()
    act = df[["tip_x", "tip_y", "tip_z"]].to_numpy()
    err = np.linalg.norm(act - des, axis=1) * 1e3
    e = err[pen]
    out["rms_tip_error_mm"] = float(np.sqrt(np.mean(e**2))) if e.size else float("nan")
    out["max_tip_error_mm"] = float(np.max(e)) if e.size else float("nan")
    out["rms_tip_error_all_mm"] = float(np.sqrt(np.mean(err**2))) if err.size else float("nan")
    ftot = df[["f1", "f2", "f3"]].to_numpy().sum(axis=1)
    out["mean_total_force_N"] = float(np.mean(ftot)) if ftot.size else float("nan")
    out["peak_total_force_N"] = float(np.max(ftot)) if ftot.size else float("nan")
    if rich_active is None:
        rich_active = df["xi_pred"].to_numpy() > 0
    ra = np.asarray(rich_active, bool)
    out["rich_active_fraction"] = float(np.mean(ra)) if ra.size else float("nan")
    out["mean_total_force_rich_active_N"] = float(np.mean(ftot[ra])) if ra.any() else float("nan")
    st = df["lp_status"].astype(str).to_numpy()
    counts = {k: int(np.sum(st == k)) for k in LP_STATUSES}
    out["lp_status_counts"] = counts
    out["lp_fallbacks"] = int(len(st) - counts["optimal"])
    xp, xm = df["xi_pred"].to_numpy(), df["xi_meas"].to_numpy()
    sel = ra & np.isfinite(xm)
    out["xi_pred_mean_N"] = float(np.mean(xp[sel])) if sel.any() else float("nan")
    out["xi_meas_mean_N"] = float(np.mean(xm[sel])) if sel.any() else float("nan")
    out["xi_meas_mean_all_N"] = float(np.nanmean(xm)) if xm.size else float("nan")
    if sel.sum() > 2 and np.std(xp[sel]) > 0 and np.std(xm[sel]) > 0:
        out["xi_corr"] = float(np.corrcoef(xp[sel], xm[sel])[0, 1])
        out["xi_rms_diff_N"] = float(np.sqrt(np.mean((xp[sel] - xm[sel]) ** 2)))
    else:
        out["xi_corr"] = float("nan")
        out["xi_rms_diff_N"] = float("nan")
    dd = df["d"].to_numpy()
    out["d_min"] = float(np.nanmin(dd)) if np.isfinite(dd).any() else float("nan")
    if ctrl_us is not None and len(ctrl_us):
        out["control_us_median"] = float(np.median(ctrl_us))
        out["control_us_p95"] = float(np.percentile(ctrl_us, 95))
    out["steps"] = int(len(df))
    return out
