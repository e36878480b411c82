"""Initial guess of the OCP: joint angles by contact-tracking IK along the path; the
internal-force coordinates ``z`` at the nodes from the RICH-LP run (``ocp.guess: lp_run``)
or from the per-node RICH force LP (``ik_lp``, also the logged fallback).

An LP run's forces ``f_LP`` (columns ``f1x..f3z``) and palm reaction ``xi_pred`` are sampled
at the node times (linear interpolation) and mapped to ``z`` by least squares:
``ξ = max(0, xi_pred)``, ``f_n = paper.normal_force`` (pen down) or 0, and
``λ = N_fᵀ (f_LP − f_0 − b_ξ ξ − b_fn f_n)`` (``N_f`` orthonormal), the internal forces of
the LP solution; the Newton–Euler part of the forces is then the OCP's own (the LP's
quasi-static wrench differs from the pen dynamics by the inertial terms).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from rich_ocp.ocp.problem import PenStates, Problem

log = logging.getLogger(__name__)

__all__ = ["LP_RUN_COLUMNS", "load_lp_run", "lp_run_samples", "z_from_forces", "z_guess"]

LP_RUN_COLUMNS = ["t"] + [f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"] + ["xi_pred"]


def load_lp_run(path) -> tuple[Any, str]:
    """The RICH-LP run's table (``results/sim/<path>/object_rich.csv``) for the ``lp_run``
    guess, or ``(None, reason)`` when there is none."""
    import pandas as pd

    if path is None:
        return None, "no LP run CSV given (--sim DIR or --guess-csv FILE)"
    path = Path(path)
    if not path.exists():
        return None, f"{path} does not exist"
    return pd.read_csv(path), ""


def lp_run_samples(df, t) -> tuple[np.ndarray, np.ndarray]:
    """Fingertip forces ``(len(t), 9)`` and palm reaction ``ξ*`` ``(len(t),)`` of an LP run's
    table (columns ``t, f1x..f3z, xi_pred``) linearly interpolated at the times ``t``.
    ``ValueError`` naming the reason when the table cannot give them (missing columns, a run
    that ends before ``t[-1]``, non-finite values)."""
    miss = [c for c in LP_RUN_COLUMNS if c not in df.columns]
    if miss:
        raise ValueError(f"LP run CSV lacks columns {miss}")
    tt = df["t"].to_numpy(float)
    if len(tt) < 2 or tt[0] > t[0] + 1e-9 or tt[-1] < t[-1] - 1e-9:
        span = f"[{tt[0]:.4g}, {tt[-1]:.4g}] s" if len(tt) else "no rows"
        raise ValueError(f"LP run covers {span}, the knots [{t[0]:.4g}, {t[-1]:.4g}] s (did the run stop early?)")
    F = np.column_stack([np.interp(t, tt, df[c].to_numpy(float)) for c in LP_RUN_COLUMNS[1:10]])
    xi = np.interp(t, tt, df["xi_pred"].to_numpy(float))
    if not (np.isfinite(F).all() and np.isfinite(xi).all()):
        raise ValueError("LP run has non-finite forces or xi_pred at the knots")
    return F, xi


def z_from_forces(st: PenStates, F, xi, fn) -> np.ndarray:
    """``z`` (n, 5) whose forces are nearest (least squares in the internal forces) to ``F``
    (n, 9) with the given ``ξ`` and ``f_n``."""
    n = len(st.t)
    z = np.zeros((n, 5))
    z[:, 3] = np.maximum(0.0, np.asarray(xi, float))
    z[:, 4] = np.asarray(fn, float)
    rest = np.asarray(F, float) - st.f0 - st.B[:, :, 3] * z[:, 3:4] - st.B[:, :, 4] * z[:, 4:5]
    z[:, :3] = np.einsum("nij,ni->nj", st.B[:, :, :3], rest)
    return z


def z_guess(pb: Problem, st: PenStates, lp_run=None, lp_run_reason: str = "") -> tuple[np.ndarray, dict]:
    """``z`` at the pen states ``st`` (the nodes) and ``info`` (``source``,
    ``fallback_reason``, ``lp_non_optimal_nodes``)."""
    from rich_ocp.core import rich as R_

    fn = np.where(st.down, pb.fn_min, 0.0)
    info: dict[str, Any] = {"requested": pb.oc.guess, "source": "ik_lp", "fallback_reason": "",
                            "lp_non_optimal_nodes": 0}
    if pb.oc.guess == "lp_run":
        reason = lp_run_reason or ("no LP run given" if lp_run is None else "")
        if lp_run is not None:
            try:
                F, xi = lp_run_samples(lp_run, st.t)
                info["source"] = "lp_run"
                return z_from_forces(st, F, xi, fn), info
            except ValueError as e:
                reason = str(e)
        info["fallback_reason"] = reason
        log.warning("ocp.guess: lp_run not possible (%s); falling back to ik_lp", reason)
    from rich_ocp.config import SimConfig

    lp = R_.ForceLP(pb.mu, pb.c_max, SimConfig().lp_tie_break_delta_N)   # a unique force (the sim's tie-break)
    F = np.zeros((len(st.t), 9))
    xi = np.zeros(len(st.t))
    bad = 0
    for k in range(len(st.t)):
        f_e = st.down[k] * (fn[k] * pb.n - (pb.c0 / np.sqrt(st.v[k] @ st.v[k] + pb.eps_v ** 2) + pb.cv) * st.v[k])
        wd = st.w_obj[k] - np.concatenate([f_e, np.cross(st.p[k] - st.p_o[k], f_e)])
        w_t, xi[k] = R_.reduced_wrench(wd, st.C[k], st.p_o[k], st.p[k], pb.p_r, st.x_o[k], rich=True)
        res = lp.solve(st.C[k], st.p_o[k], st.p_o[k], st.R[k][:, 2], w_t)
        bad += res.status != "optimal"
        F[k] = res.f
    info["lp_non_optimal_nodes"] = int(bad)
    return z_from_forces(st, F, xi, fn), info
