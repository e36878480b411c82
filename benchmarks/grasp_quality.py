"""Speed of the grasp-quality stage (Sec. III-B) on its own problems, baselines from the same run.

1. The whole stage as the CLI runs it (`rich_ocp.grasp.compute`: candidates, IK, collision
   filter, Q_g of every kept sample with and without RICH), on `--processes` workers;
   median of `--repeat` runs, per phase. Target: < 5 s on 2 cores.
2. Per QP, on the kept samples' real problems (the six basis wrenches reduced with RICH):
   the fast path (1 process, including building every matrix), DAQP called directly per
   problem (matrices prebuilt, so only the solver call is timed), and cvxpy-DPP/Clarabel on a
   subset; their ratios. Targets: fast within 2x of DAQP, >= 50x faster than cvxpy-DPP.
   The three paths' feasibility verdicts are compared on the same problems.
3. The filter switched off (`grasp.filter: false`): every one of the 64,000 samples, with
   and without RICH. Target: < 30 s on 2 cores.

    uv run python benchmarks/grasp_quality.py [--config FILE ...] [--processes 2] [--repeat 3] [--tiny]

The registration is computed here from the config (or read with ``--registration``), and the
hold wrench of the holdability filter is the one the stage derives from it. ``--tiny``: the
quick sizes (5 x 4 candidates per finger, 8,000 samples), one run, small subsets (seconds).

For the solvers on synthetic grasps (and the per-step LP) see grasp_quality_solvers.py.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rich_ocp import grasp as G  # noqa: E402
from rich_ocp.core import rich  # noqa: E402
from rich_ocp.config import load_config  # noqa: E402
from rich_ocp.model.hand import hand_description  # noqa: E402
from rich_ocp.model.registration import Registration  # noqa: E402

import _common  # noqa: E402


def registration(cfg, path: Path | None) -> Registration:
    """``path`` read, or the workspace stage's registration computed from ``cfg`` (no I/O)."""
    from rich_ocp import workspace

    if path is not None:
        return Registration.load(path)
    desc = hand_description(cfg)
    pen = workspace.PenGeometry(cfg.pen.length, cfg.pen.radius, cfg.pen.mass, cfg.pen.tip_offset)
    res = workspace.compute(desc, tuple(cfg.hand.writing_fingers), np.deg2rad(cfg.workspace.step_deg),
                            cfg.workspace.cell_mm / 1000.0, pen, cfg.hand.internal_normal_hint,
                            paper_normal=cfg.paper.normal, paper_tilt=np.deg2rad(cfg.paper.tilt_deg))
    return res["registration"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", action="append", type=Path, default=None, help="config file(s) (default: configs/config.yaml)")
    ap.add_argument("--registration", type=Path, default=None,
                    help="registration.json to use (default: computed here from the config)")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=None, help="runs of the stage (default 3; --tiny: 1)")
    ap.add_argument("--n-cvxpy", type=int, default=None, help="samples for the cvxpy-DPP subset (x6 QPs; default 30, "
                    "--tiny: 2)")
    ap.add_argument("--n-daqp", type=int, default=None, help="samples for DAQP (x6 QPs; default 1000, --tiny: 100)")
    ap.add_argument("--no-full", action="store_true", help="skip the run of every sample (filter off)")
    _common.add_arguments(ap, results=False)
    a = ap.parse_args()
    a.repeat = a.repeat or (1 if a.tiny else 3)
    a.n_cvxpy = a.n_cvxpy or (2 if a.tiny else 30)
    a.n_daqp = a.n_daqp or (100 if a.tiny else 1000)
    cfg = load_config(_common.config_files(a.config, a.tiny), [f"grasp.processes={a.processes}"])
    desc = hand_description(cfg)
    reg = registration(cfg, a.registration)
    s = dataclasses.replace(G.settings(cfg), hold_wrench=tuple(float(v) for v in G.hold_wrench(reg, cfg)))
    print(f"grasp-quality benchmark: {s.n_theta}x{s.n_axial} candidates per finger, mu={s.mu:g}, "
          f"c_max={s.c_max:g} N, {s.friction_model}, {a.processes} processes")

    # ---- 1. the whole stage
    G.compute(desc, reg, s)  # warm-up (imports, caches)
    runs = []
    for _ in range(a.repeat):
        t = time.perf_counter()
        res = G.compute(desc, reg, s)
        wall = time.perf_counter() - t
        runs.append((wall, res["timing"]))
    walls = [r[0] for r in runs]
    med = runs[int(np.argsort(walls)[len(walls) // 2])]
    c = res["counts"]
    print(f"\n1. stage (kept samples, RICH and no RICH): {c['total']} samples, {c['kept']} kept, "
          f"{12 * c['kept']} QPs")
    print(f"   wall: median {statistics.median(walls):.3f} s (min {min(walls):.3f}, max {max(walls):.3f}) "
          f"over {a.repeat} runs   target < 5 s: {'OK' if statistics.median(walls) < 5 else 'MISSED'}")
    print("   phases (median run): " + ", ".join(f"{k} {v:.3f} s" for k, v in med[1].items()))

    # ---- 2. per QP on the stage's own problems
    geo = res["geometry"]
    C = res["contacts"]
    N = len(C)
    nd = min(N, a.n_daqp)
    w_hat = rich.basis_wrenches(geo["p_e"], geo["p_o"])
    w_hat = np.broadcast_to(w_hat, (N, 6, 6))
    w_t, _ = rich.reduced_wrench(w_hat, C[:, None], geo["p_o"], geo["p_e"], geo["p_r"], geo["x_o"], rich=True)
    W_f = np.array(s.W_f)
    # fast path, one process, including building all matrices (repeat for a stable figure)
    reps = max(1, int(np.ceil(20000 / (6 * N))))
    t = time.perf_counter()
    for _ in range(reps):
        fast = rich.min_norm_forces(C, geo["p_o"], geo["z_o"], w_t, s.mu, s.c_max, W_f, path="fast", processes=1)
    t_fast = (time.perf_counter() - t) / (reps * 6 * N)
    # DAQP directly, prebuilt matrices, only the solver calls timed
    import daqp

    Gm = rich.grasp_matrix(C[:nd], geo["p_o"])
    A, B, P = rich.friction_matrices(C[:nd], geo["p_o"], geo["z_o"], s.mu, s.c_max)
    AB = A @ B
    H = 2.0 * np.kron(np.eye(3), W_f)
    f0 = np.zeros(9)
    sense = np.zeros(24, dtype=np.int32)
    sense[:6] = 5
    Aq = np.concatenate([Gm, AB], axis=1)
    probs = [(np.ascontiguousarray(Aq[n]), np.concatenate([w_t[n, j], P[n]]),
              np.concatenate([w_t[n, j], np.full(18, 1e30)])) for n in range(nd) for j in range(6)]
    feas_daqp = np.empty(len(probs), dtype=bool)
    t = time.perf_counter()
    for k, (Ak, bl, bu) in enumerate(probs):
        _, _, flag, _ = daqp.solve(H, f0, Ak, bu, bl, sense)
        feas_daqp[k] = flag == 1
    t_daqp = (time.perf_counter() - t) / len(probs)
    agree_daqp = int((feas_daqp == fast.feasible[:nd].ravel()).sum())
    # cvxpy DPP on a subset
    nc = min(N, a.n_cvxpy)
    t = time.perf_counter()
    cvx = rich.min_norm_forces(C[:nc], geo["p_o"], geo["z_o"], w_t[:nc], s.mu, s.c_max, W_f, path="cvxpy")
    t_cvx = (time.perf_counter() - t) / (6 * nc)
    agree_cvx = int((cvx.feasible == fast.feasible[:nc]).sum())
    f_ok = cvx.feasible & fast.feasible[:nc]
    rel = np.abs(cvx.objective[f_ok] - fast.objective[:nc][f_ok]) / np.abs(cvx.objective[f_ok])
    print(f"\n2. per QP (9 variables, 6 equalities, 18 pyramid rows; the kept samples' RICH problems)")
    print(f"   fast path, 1 process, incl. building ({6 * N} QPs x {reps}): {t_fast * 1e6:8.2f} us")
    print(f"   DAQP direct, prebuilt matrices ({len(probs)} QPs):        {t_daqp * 1e6:8.2f} us"
          f"   verdicts agree with fast: {agree_daqp}/{len(probs)}")
    print(f"   cvxpy DPP / Clarabel ({6 * nc} QPs):                       {t_cvx * 1e6:8.2f} us"
          f"   verdicts agree: {agree_cvx}/{6 * nc}, max rel. objective diff {rel.max() if rel.size else 0:.1e}")
    print(f"   ratio fast/DAQP = {t_fast / t_daqp:.2f} (target <= 2: {'OK' if t_fast / t_daqp <= 2 else 'MISSED'})"
          f"   cvxpy/fast = {t_cvx / t_fast:.0f}x (target >= 50: {'OK' if t_cvx / t_fast >= 50 else 'MISSED'})"
          f"   cvxpy/DAQP = {t_cvx / t_daqp:.0f}x")

    # ---- 3. every sample, no filter
    if not a.no_full:
        sf = dataclasses.replace(s, filter=False)
        t = time.perf_counter()
        full = G.compute(desc, reg, sf)
        wall = time.perf_counter() - t
        cf = full["counts"]
        print(f"\n3. filter off: {cf['evaluated']} samples x 6 wrenches x (RICH, no RICH) = {12 * cf['evaluated']} QPs")
        print(f"   wall {wall:.2f} s ({wall / (12 * cf['evaluated']) * 1e6:.2f} us per QP on {a.processes} processes)"
              f"   target < 30 s: {'OK' if wall < 30 else 'MISSED'}")
        print("   phases: " + ", ".join(f"{k} {v:.2f} s" for k, v in full["timing"].items()))
        nd_r = int(np.isfinite(full["results"]["rich"]["q_g"]).sum())
        nd_n = int(np.isfinite(full["results"]["norich"]["q_g"]).sum())
        print(f"   non-degenerate: {nd_r} with RICH, {nd_n} without")
    return 0


if __name__ == "__main__":
    sys.exit(main())
