"""Receding-horizon MPC in hand mode: solve times per solver against the re-planning period (one run).

`uv run python benchmarks/mpc.py [--paths triangle] [--solvers ipopt fatrop] [--max-solves N] [--json [FILE]] [--tiny]`
(``--tiny``: the quick sizes, the triangle, 5 solves per solver, its inputs computed here: well under a minute.)

Reads results/workspace/registration.json and results/grasp/summary.json (run `uv run snakemake`
first, or ``--tiny``). For every path and solver, the MPC of ``ocp.mpc`` (:mod:`rich_ocp.ocp.mpc`,
``rich-ocp mpc``'s loop in MuJoCo hand mode) runs with ``ocp.mpc.solver`` set to it, re-planning
``--max-solves`` times (default: along the whole path). Per run: the loop's solve wall times
(mean, p50, p95, max) and their ratios to the period, iterations, statuses, late and failed
solves, the tracking RMS, the fingertips in contact and the applied torque effort; per solver, the
same statistics pooled over the paths (``solvers`` in the JSON). ``ratio_to_first`` is each run's
mean solve time over the first run's (the baseline measured in this run). The first window (from
rest, before the run) is reported apart (``first_solve``): it is not timed against the period. Times are wall-clock on a shared
machine; single-threaded solvers, one process. ``cpuT`` is the p95 of the solver thread's CPU
time over the period: wall time above it is time other processes held the cores. ``loopT`` is
the p95 of the loop's whole work per period over the period: the window moved to the measured
state with its warm start, the solve, and the new plan sampled at the control rate (``prep_wall_s
+ wall_s + dense_wall_s`` in ``solves.csv``). ``--json`` prints the runs as JSON (to FILE if given).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from dataclasses import replace
from pathlib import Path

import _common


def one(cfg, reg, grasp_summary, path: str, solver: str, max_solves: int | None) -> dict:
    from rich_ocp.ocp.mpc_stage import run_mpc
    from rich_ocp.ocp.problem import build_problem
    from rich_ocp.sim.inputs import initial_grasp, make_plan

    c = replace(cfg, ocp=replace(cfg.ocp, mpc=replace(cfg.ocp.mpc, solver=solver)))
    plan = make_plan(c, reg, path)
    gr = initial_grasp(reg, grasp_summary)
    pb = build_problem(c, reg, plan, gr.contacts, gr.q)
    out = run_mpc(pb, c, max_solves=max_solves)
    sm, sv = out["summary"], out["solves"]
    w = sm["wall"]
    return {"path": path, "solver": solver, "period_s": sm["period_s"], "knots": int(c.ocp.mpc.knots),
            "horizon_s": float(c.ocp.mpc.horizon_s), "n_variables": sm["n_variables"],
            "solves": sm["solves"], "solve_mean_s": w["solve_mean_s"], "solve_p50_s": w["solve_p50_s"],
            "solve_p95_s": w["solve_p95_s"], "solve_max_s": w["solve_max_s"],
            "p95_over_period": w["p95_over_period"], "mean_over_period": w["mean_over_period"],
            "max_over_period": w["max_over_period"], "first_solve": sm["first_solve"], "build_s": w["build_s"],
            "status": sm["status"], "rms_tip_error_mm": sm["rms_tip_error_mm"],
            "min_fingertips_in_contact": sm["min_fingertips_in_contact"],
            "torque_effort_Nm2s": sm["torque_effort_Nm2s"],
            "iterations": [int(i) for i in sv["iterations"].iloc[1:]],
            "solve_wall_s": [float(t) for t in sv["wall_s"].iloc[1:]],
            "solve_cpu_s": [float(t) for t in sv["cpu_s"].iloc[1:]], "cpu_p95_s": w["cpu_p95_s"],
            "cpu_p95_over_period": w["cpu_p95_over_period"], "loop_p95_s": w["loop_p95_s"],
            "loop_p95_over_period": w["loop_p95_over_period"],
            "loop_statuses": [str(t) for t in sv["status"].iloc[1:]]}


def per_solver(runs: list[dict]) -> dict:
    """Per solver, its runs' loop solves pooled (over the paths): the wall-time statistics and
    their ratios to the period, the solver thread's CPU time (mean, p95, p95 / period), the iterations, the statuses counted, late and failed solves."""
    import numpy as np

    out = {}
    for s in dict.fromkeys(r["solver"] for r in runs):
        rs = [r for r in runs if r["solver"] == s]
        wt = np.array([t for r in rs for t in r["solve_wall_s"]], float)
        ct = np.array([t for r in rs for t in r["solve_cpu_s"]], float)
        it = np.array([i for r in rs for i in r["iterations"]], int)
        period = rs[0]["period_s"]
        statuses: dict[str, int] = {}
        for r in rs:
            for st in r["loop_statuses"]:
                statuses[st] = statuses.get(st, 0) + 1
        n = len(wt)
        nan = float("nan")
        mean, p95, mx = ((float(np.mean(wt)), float(np.percentile(wt, 95)), float(np.max(wt))) if n
                         else (nan, nan, nan))
        cpu_mean, cpu_p95 = (float(np.mean(ct)), float(np.percentile(ct, 95))) if n else (nan, nan)
        out[s] = {"paths": [r["path"] for r in rs], "solves": n, "period_s": period,
                  "solve_mean_s": mean, "solve_p95_s": p95, "solve_max_s": mx,
                  "p95_over_period": p95 / period, "mean_over_period": mean / period, "max_over_period": mx / period,
                  "real_time": bool(n and p95 <= period),
                  "cpu_mean_s": cpu_mean, "cpu_p95_s": cpu_p95, "cpu_p95_over_period": cpu_p95 / period,
                  "iterations_mean": float(it.mean()) if n else nan, "iterations_max": int(it.max()) if n else 0,
                  "statuses": dict(sorted(statuses.items())),
                  "late": int(sum(r["solves"]["late"] for r in rs)),
                  "failed": int(sum(r["solves"]["failed"] for r in rs))}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", nargs="+", default=["triangle"], help="paths (default: triangle)")
    ap.add_argument("--solvers", nargs="+", default=["ipopt", "fatrop"], choices=["ipopt", "fatrop"])
    ap.add_argument("--max-solves", type=int, default=None,
                    help="solves per run (default: the whole path; --tiny: 5)")
    ap.add_argument("--config", type=Path, action="append", default=None)
    _common.add_arguments(ap)
    ap.add_argument("--json", nargs="?", const="-", default=None, metavar="FILE",
                    help="print the runs as JSON (to FILE if given)")
    args = ap.parse_args()
    if args.tiny and args.max_solves is None:
        args.max_solves = 5
    from rich_ocp import config as C

    cfg = C.load_config(_common.config_files(args.config, args.tiny))
    with _common.results_dir(args, cfg, ("workspace", "grasp")) as res:
        run_all(args, cfg, res)


def run_all(args, cfg, results: Path) -> None:
    from rich_ocp.core.io import read_json
    from rich_ocp.model.registration import Registration

    reg_p, gr_p = results / "workspace" / "registration.json", results / "grasp" / "summary.json"
    _common.require(reg_p, gr_p)
    reg, grasp = Registration.load(reg_p), read_json(gr_p)
    runs, base = [], None
    mc = cfg.ocp.mpc
    print(f"window {mc.horizon_s:g} s, {mc.knots} knots, {mc.rate_hz:g} Hz (period {1e3 / mc.rate_hz:g} ms), "
          f"max_iter {mc.max_iter}, warm start {mc.warm_start}", flush=True)
    print(f"{'path':>9} {'solver':>7} {'solves':>6} {'mean_ms':>8} {'p50_ms':>7} {'p95_ms':>7} {'max_ms':>7} "
          f"{'p95/T':>6} {'cpuT':>5} {'loopT':>5} {'iter':>5} {'late':>5} {'fail':>5} {'ratio':>6} {'rms_mm':>7} tips status", flush=True)
    for path in args.paths:
        for s in args.solvers:
            r = one(cfg, reg, grasp, path, s, args.max_solves)
            base = base or r["solve_mean_s"]
            r["ratio_to_first"] = r["solve_mean_s"] / base
            runs.append(r)
            sv = r["solves"]
            print(f"{path:>9} {s:>7} {sv['count']:>6} {r['solve_mean_s'] * 1e3:8.1f} {r['solve_p50_s'] * 1e3:7.1f} "
                  f"{r['solve_p95_s'] * 1e3:7.1f} {r['solve_max_s'] * 1e3:7.1f} {r['p95_over_period']:6.2f} "
                  f"{r['cpu_p95_over_period']:5.2f} {r['loop_p95_over_period']:5.2f} {sv['iterations_mean']:5.1f} {sv['late']:>5} {sv['failed']:>5} {r['ratio_to_first']:6.2f} "
                  f"{r['rms_tip_error_mm']:7.3f} {r['min_fingertips_in_contact']:>4} {r['status']}", flush=True)
    solvers = per_solver(runs)
    for s, a in solvers.items():
        print(f"{s}: {a['solves']} solves, mean {a['solve_mean_s'] * 1e3:.1f} ms, p95 {a['solve_p95_s'] * 1e3:.1f} ms, "
              f"max {a['solve_max_s'] * 1e3:.1f} ms, p95/period {a['p95_over_period']:.2f} "
              f"(CPU time: p95 {a['cpu_p95_s'] * 1e3:.1f} ms, {a['cpu_p95_over_period']:.2f}), "
              f"iterations {a['iterations_mean']:.1f} (max {a['iterations_max']}), "
              f"statuses {', '.join(f'{k} {v}' for k, v in a['statuses'].items())}", flush=True)
    if args.json:
        out = {"machine": {"node": platform.node(), "processor": platform.processor(), "cpus": os.cpu_count(),
                           "load_1min": os.getloadavg()[0]},
               "config": {k: getattr(mc, k) for k in mc.__dataclass_fields__}, "solvers": solvers, "runs": runs}
        text = json.dumps(out, indent=1)
        if args.json == "-":
            sys.stdout.write(text + "\n")
        else:
            Path(args.json).write_text(text)
            print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
