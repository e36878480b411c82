"""Speed of the RICH solvers, all baselines measured in the same run on the same problems.

Min-norm force QP (grasp quality): fast batched path (closed-form null space + exact
batched dual active set, incl. building every matrix) vs cvxpy-DPP/Clarabel on a subset vs
DAQP called directly per problem (9 variables, 6 equalities, 18 rows; matrices prebuilt,
so DAQP's figure excludes building). Then the full-size workload (64,000 samples × 6
wrenches × RICH on/off) on 2 processes. Per-step LP: ForceLP (DAQP, incl. building) vs
ForceLPReference (cvxpy/Clarabel).

    uv run python benchmarks/grasp_quality_solvers.py [--n 5000] [--full] [--tiny]

``--tiny``: 300 samples, 5 for cvxpy, 50 LP steps (seconds).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import _common  # noqa: E402
from _rich_cases import random_wrenches, realistic_grasps  # noqa: E402

from rich_ocp.core import rich  # noqa: E402

MU, CMAX = 1.0, 10.0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=None, help="samples for the fast path (default 5000; --tiny: 300)")
    ap.add_argument("--n-cvxpy", type=int, default=None, help="samples for cvxpy (default 50; --tiny: 5)")
    ap.add_argument("--full", action="store_true", help="also run 64,000 × 6 × 2")
    ap.add_argument("--lp-steps", type=int, default=None, help="per-step LP problems (default 300; --tiny: 50)")
    _common.add_arguments(ap, results=False)
    a = ap.parse_args()
    a.n = a.n or (300 if a.tiny else 5000)
    a.n_cvxpy = min(a.n, a.n_cvxpy or (5 if a.tiny else 50))
    a.lp_steps = a.lp_steps or (50 if a.tiny else 300)
    rng = np.random.default_rng(0)
    g = realistic_grasps(rng, a.n)
    x_o, _, z_o = rich.object_frame(g["z_o"], g["p_o"], g["p_r"])
    args = (g["contacts"], g["p_o"], g["p_e"], g["p_r"], z_o, x_o, MU, CMAX)

    # ---- fast path (single process, then 2 processes), RICH and no RICH = 12 QPs/sample
    t = time.perf_counter()
    for r in (True, False):
        rich.grasp_quality_batch(*args, rich=r, processes=1)
    t_fast1 = (time.perf_counter() - t) / (a.n * 12)
    t = time.perf_counter()
    for r in (True, False):
        rich.grasp_quality_batch(*args, rich=r, processes=2)
    t_fast2_total = time.perf_counter() - t

    # ---- DAQP directly per problem on the same problems (first 1000 samples × 6)
    import daqp
    nd = min(a.n, 1000)
    w_hat = rich.basis_wrenches(g["p_e"][:nd], g["p_o"][:nd])
    w_t, _ = rich.reduced_wrench(w_hat, g["contacts"][:nd, None], g["p_o"][:nd, None],
                                 g["p_e"][:nd, None], g["p_r"][:nd, None], x_o[:nd, None])
    G = rich.grasp_matrix(g["contacts"][:nd], g["p_o"][:nd])
    A, B, P = rich.friction_matrices(g["contacts"][:nd], g["p_o"][:nd], z_o[:nd], MU, CMAX)
    AB = A @ B
    H = 2.0 * np.eye(9)
    f = np.zeros(9)
    sense = np.zeros(24, dtype=np.int32)
    sense[:6] = 5
    Aq = np.concatenate([G, AB], axis=1)
    bu_ineq = np.full(18, 1e30)
    prob = [(Aq[n], np.concatenate([w_t[n, j], P[n]]), np.concatenate([w_t[n, j], bu_ineq]))
            for n in range(nd) for j in range(6)]
    t = time.perf_counter()
    nfeas_daqp = 0
    for Ak, bl, bu in prob:
        x, _, flag, _ = daqp.solve(H, f, Ak, bu, bl, sense)
        nfeas_daqp += flag == 1
    t_daqp = (time.perf_counter() - t) / len(prob)
    fast_sub = rich.grasp_quality_batch(*(v[:nd] if isinstance(v, np.ndarray) else v
                                          for v in args), rich=True, processes=1)
    assert fast_sub["feasible"].sum() == nfeas_daqp, "fast and DAQP verdicts differ"

    # ---- cvxpy DPP (Clarabel) on a subset
    nc = a.n_cvxpy
    t = time.perf_counter()
    rich.grasp_quality_batch(*(v[:nc] if isinstance(v, np.ndarray) else v for v in args),
                             rich=True, path="cvxpy")
    t_cvx = (time.perf_counter() - t) / (nc * 6)

    print("min-norm force QP (pyramid, 9 variables; per QP)")
    print(f"  fast path, 1 process (incl. matrix building): {t_fast1 * 1e6:8.2f} us")
    print(f"  fast path, 2 processes: {a.n * 12} QPs in {t_fast2_total:.2f} s "
          f"= {t_fast2_total / (a.n * 12) * 1e6:.2f} us wall per QP")
    print(f"  DAQP direct per problem (prebuilt):          {t_daqp * 1e6:8.2f} us")
    print(f"  cvxpy DPP / Clarabel ({nc * 6} QPs):            {t_cvx * 1e6:8.2f} us")
    print(f"  ratio fast(1 proc)/DAQP = {t_fast1 / t_daqp:.3f}   "
          f"cvxpy/fast(1 proc) = {t_cvx / t_fast1:.0f}x")

    if a.full:
        gf = realistic_grasps(np.random.default_rng(1), 64000)
        xf, _, zf = rich.object_frame(gf["z_o"], gf["p_o"], gf["p_r"])
        t = time.perf_counter()
        for r in (True, False):
            rich.grasp_quality_batch(gf["contacts"], gf["p_o"], gf["p_e"], gf["p_r"], zf, xf,
                                     MU, CMAX, rich=r, processes=2)
        print(f"  full workload 64,000 x 6 x 2 = 768,000 QPs on 2 processes: "
              f"{time.perf_counter() - t:.2f} s")

    # ---- per-step LP
    gl = realistic_grasps(np.random.default_rng(2), a.lp_steps)
    xl, _, zl = rich.object_frame(gl["z_o"], gl["p_o"], gl["p_r"])
    wd = random_wrenches(np.random.default_rng(3), gl)
    wt, _ = rich.reduced_wrench(wd, gl["contacts"], gl["p_o"], gl["p_e"], gl["p_r"], xl)
    lp, ref = rich.ForceLP(MU, CMAX), rich.ForceLPReference(MU, CMAX)
    steps = [(gl["contacts"][k], gl["p_o"][k], gl["p_o"][k], zl[k], wt[k])
             for k in range(a.lp_steps)]
    for s in steps[:20]:
        lp.solve(*s)
    t = time.perf_counter()
    for _ in range(5):
        for s in steps:
            lp.solve(*s)
    t_lp = (time.perf_counter() - t) / (5 * len(steps))
    sub = steps[:100]
    t = time.perf_counter()
    for s in sub:
        lp.build(*s)
    t_build = (time.perf_counter() - t) / len(sub)
    t = time.perf_counter()
    for s in sub:
        ref.solve(*s)
    t_ref = (time.perf_counter() - t) / len(sub)
    print("per-step force LP (per step)")
    print(f"  ForceLP direct (DAQP, incl. building):       {t_lp * 1e6:8.2f} us"
          f"   (building alone {t_build * 1e6:.2f} us)")
    print(f"  ForceLPReference (cvxpy DPP / Clarabel):     {t_ref * 1e6:8.2f} us")
    print(f"  ratio reference/direct = {t_ref / t_lp:.0f}x")


if __name__ == "__main__":
    main()
