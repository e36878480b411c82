"""The OCP against the per-step LP with and without RICH on the same path and grasp:
``results/ocp/<path>/comparison.csv``.

One row per method: the OCP (``mode`` ``ocp``: its dense trajectory at the control period, as
planned; tracking error from its MuJoCo replay), its replay (``ocp_replay``, ``mode`` ``hand``:
the torques applied in MuJoCo after the replay's feedback, the measured fingertip and palm
forces) and every LP run found in the path's simulation
directory (``<mode>_<variant>.csv`` + ``_summary.json`` of ``rich-ocp simulate``; ``rich_lp`` =
RICH-LP, ``norich_lp`` = the LP without RICH; ``mode`` ``object`` or ``hand``). Columns:

* ``torque_effort_Nm2s``: ``∫ ‖τ‖² dt`` of the 12 writing joints (the OCP's torques include
  inertia, gravity and damping; object mode's logged ``τ = Jᵀ f`` at an IK posture has no
  gravity or inertia; hand mode's includes bias, inertia and PD);
* ``mean_total_force_N``, ``peak_total_force_N``: ``‖f_1‖ + ‖f_2‖ + ‖f_3‖`` over time;
* ``min_friction_margin_N``: the smallest ``μ c_r − |c_θ|``, ``μ c_r − |c_z|`` (pyramid, the
  LP's model) over contacts and time, with the physical ``friction.mu`` for every method
  (the OCP designs with ``ocp.mu_scale · μ``), contact frames from the logged contact points
  and the pen axis (tip → COM);
* ``tip_rms_error_mm``, ``tip_max_error_mm``: pen-down tracking error in MuJoCo (OCP: its
  replay);
* ``mean_palm_reaction_N``, ``peak_palm_reaction_N``: the palm reaction used (OCP ``ξ``, LP
  ``ξ*``), ``mean_palm_reaction_measured_N`` (hand mode's measured palm force);
* ``solve_time_s`` (OCP: the solver; LP: median per-step controller time × steps),
  ``iterations``, ``status``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["comparison", "friction_margin", "lp_row", "ocp_row"]


def friction_margin(F, C, com, tip, mu: float) -> float:
    """Smallest pyramid margin ``min(μ c_r − |c_θ|, μ c_r − |c_z|)`` [N] of forces ``F``
    (n, 3, 3) on the pen at contacts ``C`` (n, 3, 3), pen axis from ``tip`` to ``com`` (n, 3)."""
    from rich_ocp.core import rich as R_

    z = com - tip
    z = z / np.linalg.norm(z, axis=1, keepdims=True)
    e_r, e_t, e_z = R_.contact_frames(C, com, z)
    c_r = -(e_r * F).sum(-1)
    m = np.minimum(mu * c_r - np.abs((e_t * F).sum(-1)), mu * c_r - np.abs((e_z * F).sum(-1)))
    return float(m.min())


def lp_row(df, summ: dict, method: str, mode: str, mu: float) -> dict:
    """The row of an LP run: its log ``df`` (``rich-ocp simulate``'s CSV table as a DataFrame)
    and its summary ``summ``. A run with no row (stopped before the plan started, e.g. the
    pen dropped while the grip settled) has its status and NaN quantities."""
    if len(df) == 0:
        nan = float("nan")
        return {"method": method, "mode": mode, **{c: nan for c in (
            "torque_effort_Nm2s", "mean_total_force_N", "peak_total_force_N", "min_friction_margin_N",
            "tip_rms_error_mm", "tip_max_error_mm", "mean_palm_reaction_N", "peak_palm_reaction_N",
            "mean_palm_reaction_measured_N", "solve_time_s", "iterations")}, "status": summ.get("status", "")}
    tot = df[["f1", "f2", "f3"]].sum(axis=1).to_numpy()
    tau = df[[f"tau{i}" for i in range(12)]].to_numpy()
    dt = float(np.median(np.diff(df["t"].to_numpy()))) if len(df) > 1 else float("nan")
    F = df[[f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy().reshape(-1, 3, 3)
    C = df[[f"p{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy().reshape(-1, 3, 3)
    com = df[["com_x", "com_y", "com_z"]].to_numpy()
    tip = df[["tip_x", "tip_y", "tip_z"]].to_numpy()
    xi = df["xi_pred"].to_numpy()
    xm = df["xi_meas"].to_numpy() if "xi_meas" in df else np.full(len(df), np.nan)
    return {
        "method": method, "mode": mode,
        "torque_effort_Nm2s": float((tau ** 2).sum() * dt),
        "mean_total_force_N": float(tot.mean()), "peak_total_force_N": float(tot.max()),
        "min_friction_margin_N": friction_margin(F, C, com, tip, mu),
        "tip_rms_error_mm": float(summ.get("rms_tip_error_mm", np.nan)),
        "tip_max_error_mm": float(summ.get("max_tip_error_mm", np.nan)),
        "mean_palm_reaction_N": float(xi.mean()), "peak_palm_reaction_N": float(xi.max()),
        "mean_palm_reaction_measured_N": float(np.nanmean(xm)) if np.isfinite(xm).any() else np.nan,
        "solve_time_s": float(summ.get("control_us_median", np.nan)) * len(df) * 1e-6,
        "iterations": np.nan, "status": summ.get("status", ""),
    }


def _replay_row(df, rp: dict, mu: float) -> dict:
    """The OCP's replay in MuJoCo (hand mode's scene) as applied: the torques after the
    feedback (``tau0..11``), the measured fingertip forces (``fm*``) at the sensed contacts and
    the measured palm force (``xi_meas``)."""
    ok = np.isfinite(df[[f"p{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy()).all(axis=1)
    dt = float(rp.get("control_dt_s", np.nan))
    F = df[[f"fm{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy().reshape(-1, 3, 3)
    C = df[[f"p{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy().reshape(-1, 3, 3)
    tau = df[[f"tau{i}" for i in range(12)]].to_numpy()
    tot = np.linalg.norm(F, axis=2).sum(axis=1)
    xm = df["xi_meas"].to_numpy()
    return {
        "method": "ocp_replay", "mode": "hand",
        "torque_effort_Nm2s": float((tau ** 2).sum() * dt),
        "mean_total_force_N": float(tot.mean()), "peak_total_force_N": float(tot.max()),
        # the measured forces on their sensed contacts (rows where all three touch)
        "min_friction_margin_N": (friction_margin(F[ok], C[ok], df[["com_x", "com_y", "com_z"]].to_numpy()[ok],
                                                  df[["tip_x", "tip_y", "tip_z"]].to_numpy()[ok], mu)
                                  if ok.any() else np.nan),
        "tip_rms_error_mm": float(rp.get("rms_tip_error_mm", np.nan)),
        "tip_max_error_mm": float(rp.get("max_tip_error_mm", np.nan)),
        "mean_palm_reaction_N": np.nan, "peak_palm_reaction_N": np.nan,
        "mean_palm_reaction_measured_N": float(np.nanmean(xm)) if np.isfinite(xm).any() else np.nan,
        "solve_time_s": np.nan, "iterations": np.nan, "status": rp.get("status", ""),
    }


def comparison(summary: dict, traj, sim_dir: Path, mu: float, replay_rows=None):
    """The table as a DataFrame; ``traj`` the OCP's dense trajectory at the control period,
    ``replay_rows`` the replay's log (adds the ``ocp_replay`` row)."""
    import pandas as pd

    from rich_ocp.core.io import read_json

    rows = [ocp_row(summary, traj, mu)]
    if replay_rows is not None and len(replay_rows):
        rows.append(_replay_row(replay_rows, summary.get("replay", {}), mu))
    for mode in ("object", "hand"):
        for variant, name in (("rich", "rich_lp"), ("norich", "norich_lp")):
            csv = Path(sim_dir) / f"{mode}_{variant}.csv"
            js = Path(sim_dir) / f"{mode}_{variant}_summary.json"
            if csv.exists() and js.exists():
                rows.append(lp_row(pd.read_csv(csv), read_json(js), name, mode, mu))
    return pd.DataFrame(rows)


def ocp_row(summary: dict, traj, mu: float) -> dict:
    """The OCP's row: its dense trajectory ``traj`` at the control period as planned, the tip
    errors of its replay (``summary["replay"]``, if any), the solver's ``solve_time_s``,
    ``iterations`` and ``status`` from ``summary``."""
    F = traj.f.reshape(-1, 3, 3)
    tot = np.linalg.norm(F, axis=2).sum(axis=1)
    rp = summary.get("replay", {})
    return {
        "method": "ocp", "mode": "ocp",
        "torque_effort_Nm2s": float(np.trapezoid(np.sum(traj.tau ** 2, axis=1), traj.t)),
        "mean_total_force_N": float(tot.mean()), "peak_total_force_N": float(tot.max()),
        "min_friction_margin_N": friction_margin(F, traj.contacts, traj.pen_p, traj.tip_p, mu),
        "tip_rms_error_mm": float(rp.get("rms_tip_error_mm", np.nan)),
        "tip_max_error_mm": float(rp.get("max_tip_error_mm", np.nan)),
        "mean_palm_reaction_N": float(traj.xi.mean()), "peak_palm_reaction_N": float(traj.xi.max()),
        "mean_palm_reaction_measured_N": np.nan,
        "solve_time_s": float(summary["solve_time_s"]), "iterations": summary["iterations"],
        "status": summary["status"],
    }
