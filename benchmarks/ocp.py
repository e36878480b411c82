"""Trajectory optimisation: solve time and IPOPT iterations for N = 50, 100, 200 (one run).

`uv run python benchmarks/ocp.py [--path triangle] [--n 50 100 200] [--config ...]`.
Reads results/workspace/registration.json and results/grasp/summary.json (run the workflow
first). Prints one line per N: build, solve time, iterations, status, time per iteration and
the ratio of solve time to the N of the first row (the baseline measured in this run), plus the
default N of the config. One process, single-threaded IPOPT (MUMPS), on a shared 2-core machine.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--path", default="triangle")
    ap.add_argument("--n", type=int, nargs="+", default=[50, 100, 200])
    ap.add_argument("--config", type=Path, action="append", default=None)
    ap.add_argument("--no-default", action="store_true", help="skip the config's default N")
    args = ap.parse_args()
    from rich_ocp.registration import Registration
    from rich_ocp import config as C
    from rich_ocp import ocp
    from rich_ocp.sim.inputs import initial_grasp, make_plan
    from rich_ocp.io import read_json

    cfg = C.load_config(args.config or [Path("configs/config.yaml")])
    reg = Registration.load("results/workspace/registration.json")
    g = read_json("results/grasp/summary.json")
    plan = make_plan(cfg, reg, args.path)
    gr = initial_grasp(reg, g)
    contacts, q0 = gr.contacts, gr.q
    base = ocp.OCPSettings.from_config(cfg.ocp)
    Ns = ([] if args.no_default else [base.n_intervals]) + list(args.n)
    print(f"path {args.path}: {plan.duration:.2f} s, rk4_steps {base.rk4_steps}, hessian {base.hessian}")
    print(f"{'N':>5} {'h_ms':>7} {'build_s':>8} {'solve_s':>8} {'iter':>5} {'s/iter':>7} {'ratio':>6} "
          f"{'gap_dq':>9} status")
    t_ref = None
    for N in Ns:
        pb = ocp.build_problem(cfg, reg, plan, contacts, q0, replace(base, n_intervals=N))
        t0 = time.perf_counter()
        nlp = ocp.transcribe(pb)
        res = ocp.solve(nlp)
        build = time.perf_counter() - t0 - res.solve_time_s
        ri = ocp.reintegrate(res, refine=4)
        t_ref = t_ref or res.solve_time_s
        print(f"{N:>5} {nlp.h * 1e3:7.1f} {build:8.1f} {res.solve_time_s:8.1f} {res.iterations:5d} "
              f"{res.solve_time_s / max(1, res.iterations):7.2f} {res.solve_time_s / t_ref:6.2f} "
              f"{ri['gap_dq_rad_s']:9.2e} {res.status}", flush=True)


if __name__ == "__main__":
    main()
