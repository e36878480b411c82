"""OCP vs per-step LP comparison table (issue 5): ``results/ocp/<path>/comparison.csv``.

One row per method: the OCP (its knots' controls, piecewise constant over the intervals; tip
error from the MuJoCo replay) and every LP run found in the path's simulation directory
(``<mode>_<variant>.csv`` + ``_summary.json`` of ``rich-ocp simulate``; ``rich`` = RICH-LP,
``norich`` = the LP without RICH). Columns: ``method``, ``mode`` (``ocp``, ``object``,
``hand``), ``mean_total_force_N`` and ``peak_total_force_N`` (``‖f_1‖ + ‖f_2‖ + ‖f_3‖`` over
time), ``torque_effort_Nm2s`` (``∫ ‖τ‖² dt`` of the 12 writing joints: the OCP's exact
integral of its piecewise-constant torques; the LP runs' logged ``tau0..tau11``, rectangle rule
at the control period — object mode's ``τ = Jᵀ f`` at an IK posture has no gravity or
inertia, hand mode's includes bias, inertia and PD), ``tip_rms_error_mm`` (pen-down),
``solve_time_s`` (OCP: IPOPT; LP: median per-step controller time × steps), ``ipopt_iterations``,
``status``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["comparison"]


def _lp_row(csv: Path, summ: dict, method: str, mode: str) -> dict:
    import pandas as pd

    df = pd.read_csv(csv)
    tot = df[["f1", "f2", "f3"]].sum(axis=1).to_numpy()
    tau = df[[f"tau{i}" for i in range(12)]].to_numpy()
    dt = float(np.median(np.diff(df["t"].to_numpy()))) if len(df) > 1 else float("nan")
    return {
        "method": method, "mode": mode,
        "mean_total_force_N": float(tot.mean()), "peak_total_force_N": float(tot.max()),
        "torque_effort_Nm2s": float((tau ** 2).sum() * dt),
        "tip_rms_error_mm": float(summ.get("rms_tip_error_mm", np.nan)),
        "solve_time_s": float(summ.get("control_us_median", np.nan)) * len(df) * 1e-6,
        "ipopt_iterations": np.nan, "status": summ.get("status", ""),
    }


def comparison(summary: dict, sol, sim_dir: Path, h: float):
    """The table as a DataFrame (``sol``: the OCP's solution table)."""
    import pandas as pd

    from rich_ocp.io import read_json

    f = sol[[f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy()[:-1].reshape(-1, 3, 3)
    tot = np.linalg.norm(f, axis=2).sum(axis=1)
    rp = summary.get("replay", {})
    rows = [{
        "method": "ocp", "mode": "ocp",
        "mean_total_force_N": float(tot.mean()), "peak_total_force_N": float(tot.max()),
        "torque_effort_Nm2s": float(summary["torque_effort_Nm2s"]),
        "tip_rms_error_mm": float(rp.get("rms_tip_error_mm", np.nan)),
        "solve_time_s": float(summary["solve_time_s"]), "ipopt_iterations": summary["iterations"],
        "status": summary["status"],
    }]
    for mode in ("object", "hand"):
        for variant, name in (("rich", "rich_lp"), ("norich", "norich_lp")):
            csv = Path(sim_dir) / f"{mode}_{variant}.csv"
            js = Path(sim_dir) / f"{mode}_{variant}_summary.json"
            if csv.exists() and js.exists():
                rows.append(_lp_row(csv, read_json(js), name, mode))
    return pd.DataFrame(rows)
