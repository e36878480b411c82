"""Trajectory optimisation: build, compile and solve times of IPOPT and FATROP (one run).

`uv run python benchmarks/ocp.py [--paths triangle logo] [--n 50 200 400] [--json FILE] [--plot PNG] [--tiny]`
(``--from-json FILE --plot PNG`` re-plots an earlier run; ``--tiny``: the quick sizes, the
triangle at N = 10, its inputs computed here: seconds.)

Reads results/workspace/registration.json, results/grasp/summary.json and (for the initial
guess, as the stage does with ``ocp.guess: lp_run``) results/sim/<path>/object_rich.csv: run
`uv run snakemake` first. For every path and N (the config's OCP otherwise): the transcription
and guess, the NLP built and compiled on a **cold** cache (an empty ``RICH_OCP_CACHE`` in a
temporary directory) and again from that cache, then IPOPT (the reference) and FATROP from
the same guess on the same compiled NLP. Prints one line per solve and writes the JSON:

``{"machine": ..., "config": ..., "targets": ..., "runs": [{"path", "N", "h_ms", "n_variables",
"n_constraints", "transcribe_s", "build_cold_s", "compile_cold_s", "build_cached_s",
"compile_cached_s", "solvers": {"ipopt": {"status", "success", "iterations", "solve_s",
"s_per_iteration", "objective"}, "fatrop": {...}}, "objective_rel_diff"}], "checks": {...}}``

``checks`` compares with the OCP's speed targets on a 2-core machine (``TARGETS``): triangle
N = 200 solve ≤ 10 s, logo N = 400 ≤ 30 s, building and compiling ≤ 60 s cold and ≤ 2 s
cached. Times are
wall-clock on a shared machine; ``ratio_to_first`` is each solve's time over the first row's
IPOPT solve (the baseline measured in this run). Single-threaded solvers (MUMPS / FATROP's
Riccati), one process.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import _common

TARGETS = {"triangle_N200_solve_s": 10.0, "logo_N400_solve_s": 30.0, "build_cold_s": 60.0, "build_cached_s": 2.0}


def one(cfg, reg, grasp_summary, path: str, N: int, solvers, root: Path, fatrop_tol: float | None = None) -> dict:
    from rich_ocp.ocp import guess as G
    from rich_ocp.ocp.problem import build_problem
    from rich_ocp.ocp.solver import solve
    from rich_ocp.ocp.transcription import make_transcription
    from rich_ocp.sim.inputs import initial_grasp, make_plan

    plan = make_plan(cfg, reg, path)
    gr = initial_grasp(reg, grasp_summary)
    t0 = time.perf_counter()
    pb = build_problem(cfg, reg, plan, gr.contacts, gr.q)
    tr = make_transcription(pb, N)
    lp, why = G.load_lp_run(root / "sim" / path / "object_rich.csv")
    Zn, ginfo = G.z_guess(pb, tr.nodes, lp, why)
    sol0 = tr.guess(Zn)
    t_tr = time.perf_counter() - t0
    with tempfile.TemporaryDirectory(prefix="rich_ocp_bench_cache-") as cache:
        old = os.environ.get("RICH_OCP_CACHE")
        os.environ["RICH_OCP_CACHE"] = cache
        try:
            cold = tr.build(compile=True)
            warm = tr.build(compile=True)
        finally:
            if old is None:
                os.environ.pop("RICH_OCP_CACHE", None)
            else:
                os.environ["RICH_OCP_CACHE"] = old
        row = {"path": path, "N": N, "h_ms": tr.h * 1e3, "plan_s": float(plan.duration),
               "transcription": tr.kind, "n_variables": int(warm.nw), "n_constraints": int(warm.ngt),
               "guess": ginfo["source"], "transcribe_s": t_tr,
               "build_cold_s": cold.build_time_s, "compile_cold_s": cold.compile_time_s,
               "build_cached_s": warm.build_time_s, "compile_cached_s": warm.compile_time_s,
               "compiled": bool(warm.compiled), "solvers": {}}
        for s in solvers:
            if s == "fatrop" and fatrop_tol is not None:
                pb.oc = replace(pb.oc, tol=fatrop_tol)
            r = solve(tr, warm, sol0, solver=s)
            pb.oc = cfg.ocp
            row["solvers"][s] = {"status": r.status, "success": bool(r.success), "iterations": int(r.iterations),
                                 "solve_s": r.solve_time_s,
                                 "s_per_iteration": r.solve_time_s / max(1, r.iterations),
                                 "objective": float(r.objective)}
    if len(row["solvers"]) == 2:
        a, b = (row["solvers"][s]["objective"] for s in solvers)
        row["objective_rel_diff"] = abs(a - b) / abs(a)
    return row


def plot(data: dict, png: Path) -> None:
    """Solve time against N per path and solver (the targets marked), and the build time on a
    cold and a cached compile."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = data["runs"]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for path, mk in (("triangle", "o"), ("logo", "s")):
        rs = sorted((r for r in runs if r["path"] == path), key=lambda r: r["N"])
        if not rs:
            continue
        N = [r["N"] for r in rs]
        for s, ls in (("ipopt", "-"), ("fatrop", "--")):
            if all(s in r["solvers"] for r in rs):
                ax[0].plot(N, [r["solvers"][s]["solve_s"] for r in rs], ls, marker=mk, label=f"{path}, {s.upper()}")
        ax[1].plot(N, [r["build_cold_s"] + r["compile_cold_s"] for r in rs], "-", marker=mk, label=f"{path}, cold cache")
        ax[1].plot(N, [r["build_cached_s"] + r["compile_cached_s"] for r in rs], ":", marker=mk,
                   label=f"{path}, from the cache")
    t = data["targets"]
    ax[0].plot([200], [t["triangle_N200_solve_s"]], "rv", ms=9, label="target: triangle N = 200")
    ax[0].plot([400], [t["logo_N400_solve_s"]], "r^", ms=9, label="target: logo N = 400")
    ax[1].axhline(t["build_cold_s"], color="r", lw=0.8, label="targets: 60 s cold, 2 s cached")
    ax[1].axhline(t["build_cached_s"], color="r", lw=0.8)
    ax[0].set(title="solve time (single-threaded, 2-core machine)", xlabel="N (intervals)", ylabel="s",
              xscale="log", yscale="log")
    ax[1].set(title="NLP build and compile", xlabel="N (intervals)", ylabel="s", xscale="log", yscale="log")
    for a in ax:
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    print(f"wrote {png}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", nargs="+", default=None, help="paths (default: triangle logo; --tiny: triangle)")
    ap.add_argument("--n", type=int, nargs="+", default=None, help="intervals N (default: 50 200 400; --tiny: 10)")
    ap.add_argument("--solvers", nargs="+", default=["ipopt", "fatrop"], choices=["ipopt", "fatrop"])
    ap.add_argument("--config", type=Path, action="append", default=None)
    _common.add_arguments(ap)
    ap.add_argument("--json", type=Path, default=None, help="write the runs and checks to FILE")
    ap.add_argument("--fatrop-tol", type=float, default=None,
                    help="FATROP's tolerance (default: ocp.tol, as IPOPT's); tests/test_ocp.py uses 3e-9 to meet "
                         "IPOPT's objective to 1e-6")
    ap.add_argument("--plot", type=Path, default=None, help="write the figure of speed to PNG")
    ap.add_argument("--from-json", type=Path, default=None, help="only plot an earlier --json FILE")
    args = ap.parse_args()
    if args.from_json:
        plot(json.loads(args.from_json.read_text()), args.plot or args.from_json.with_suffix(".png"))
        return
    args.paths = args.paths or (["triangle"] if args.tiny else ["triangle", "logo"])
    args.n = args.n or ([10] if args.tiny else [50, 200, 400])
    from rich_ocp import config as C

    cfg = C.load_config(_common.config_files(args.config, args.tiny))
    if args.tiny and args.results is None:
        with _common.results_dir(args, cfg, ("workspace", "grasp", "sim"), args.paths[0]) as res:
            for path in args.paths[1:]:     # the guess's LP run of every further path
                _common.compute_stages(cfg, res, ("sim",), path)
            run_all(args, cfg, res)
    else:
        run_all(args, cfg, args.results or _common.ROOT / "results")


def run_all(args, cfg, results: Path) -> None:
    from rich_ocp.core.io import read_json
    from rich_ocp.model.registration import Registration

    reg_p, gr_p = results / "workspace" / "registration.json", results / "grasp" / "summary.json"
    _common.require(reg_p, gr_p)
    reg, grasp = Registration.load(reg_p), read_json(gr_p)
    runs, base = [], None
    print(f"{'path':>9} {'N':>4} {'h_ms':>6} {'nw':>6} {'cold_s':>7} {'cached_s':>8} {'solver':>7} {'solve_s':>8} "
          f"{'iter':>5} {'s/iter':>7} {'ratio':>6} {'objective':>12} status")
    for path in args.paths:
        for N in args.n:
            r = one(cfg, reg, grasp, path, N, args.solvers, results, args.fatrop_tol)
            runs.append(r)
            for s, v in r["solvers"].items():
                base = base or v["solve_s"]
                v["ratio_to_first"] = v["solve_s"] / base
                print(f"{path:>9} {N:>4} {r['h_ms']:6.1f} {r['n_variables']:>6} "
                      f"{r['build_cold_s'] + r['compile_cold_s']:7.1f} {r['build_cached_s'] + r['compile_cached_s']:8.2f} "
                      f"{s:>7} {v['solve_s']:8.2f} {v['iterations']:5d} {v['s_per_iteration']:7.3f} "
                      f"{v['ratio_to_first']:6.2f} {v['objective']:12.8g} {v['status']}", flush=True)
            if "objective_rel_diff" in r:
                print(f"{'':>9} objective IPOPT vs FATROP: {r['objective_rel_diff']:.2e} relative", flush=True)

    def find(path, N):
        return next((r for r in runs if r["path"] == path and r["N"] == N), None)

    checks = {}
    for key, (path, N) in (("triangle_N200_solve_s", ("triangle", 200)), ("logo_N400_solve_s", ("logo", 400))):
        r = find(path, N)
        if r:
            for s, v in r["solvers"].items():
                checks[f"{key}_{s}"] = {"value": v["solve_s"], "target": TARGETS[key], "success": v["success"],
                                        "met": bool(v["success"] and v["solve_s"] <= TARGETS[key])}
    cold = max(r["build_cold_s"] + r["compile_cold_s"] for r in runs)
    cached = max(r["build_cached_s"] + r["compile_cached_s"] for r in runs)
    checks["build_cold_s"] = {"value": cold, "target": TARGETS["build_cold_s"], "met": cold <= TARGETS["build_cold_s"]}
    checks["build_cached_s"] = {"value": cached, "target": TARGETS["build_cached_s"],
                                "met": cached <= TARGETS["build_cached_s"]}
    for k, v in checks.items():
        print(f"check {k}: {v['value']:.2f} s (target <= {v['target']:g} s): {'met' if v['met'] else 'NOT met'}")
    if args.json:
        out = {"machine": {"node": platform.node(), "processor": platform.processor(), "cpus": os.cpu_count()},
               "config": {"transcription": cfg.ocp.transcription, "collocation": cfg.ocp.collocation,
                          "degree": cfg.ocp.degree, "tol": cfg.ocp.tol, "hessian": cfg.ocp.hessian,
                          "fatrop_tol": args.fatrop_tol if args.fatrop_tol is not None else cfg.ocp.tol},
               "targets": TARGETS, "runs": runs, "checks": checks}
        args.json.write_text(json.dumps(out, indent=1))
        print(f"wrote {args.json}")
        if args.plot:
            plot(out, args.plot)
    elif args.plot:
        plot({"runs": runs, "targets": TARGETS}, args.plot)


if __name__ == "__main__":
    main()
