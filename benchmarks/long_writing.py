"""Long writing: the full-horizon OCP's solve time against the path's duration, beside the MPC's (one run).

`uv run python benchmarks/long_writing.py [--texts "the" "the quick" ...] [--height-mm 3] [--no-mpc] [--tiny]`
(``--tiny``: the quick sizes, one short word, the MPC capped at 5 solves, its inputs computed here.)

Reads results/workspace/registration.json and results/grasp/summary.json (run `uv run snakemake`
first, or ``--tiny``). Each text is written wrapped (``wrap: true``) at ``--height-mm``: the
prefixes of a sentence make paths of growing duration T. Per path: the full-horizon OCP with
``ocp.knots_per_s`` knot intervals per second (N = round(knots_per_s · T); ``ocp.guess: ik_lp``,
no LP run needed), its build and compile time apart from IPOPT's solve time and iterations; and
the MPC of ``ocp.mpc`` along the whole path in MuJoCo hand mode: the sum of its solves' wall times
(the first window's included) and the tracking it reached. ``per_s`` columns divide by T: the MPC's
is constant by construction (one window per period), the full horizon's grows with N's linear
algebra. ``ratio`` is the MPC's solve time over the full horizon's, measured in this run. A path
whose N would exceed the full-horizon limit (``rich_ocp.ocp.transcription.MAX_INTERVALS``) gets
the MPC only. Wall-clock on a shared machine: compare the columns, not the absolute times.
``--figure FILE`` (default ``results/benchmarks/long_writing.png``; with ``--tiny``, in its
temporary results) draws solve time against T.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import _common

SENTENCE = "the quick brown fox jumps over the lazy dog"


def text_path(name: str, text: str, height_mm: float) -> dict:
    return {"name": name, "kind": "text", "text": text, "height_mm": float(height_mm), "wrap": True}


def full_horizon(cfg, reg, gr, plan) -> dict:
    """The full-horizon OCP on ``plan``: N, build/compile, solve time and iterations, status."""
    from rich_ocp.ocp import guess, problem, solver, transcription
    from rich_ocp.ocp.problem import OCPError

    c = replace(cfg, ocp=replace(cfg.ocp, guess="ik_lp"))
    try:
        n = transcription.n_intervals(c.ocp, float(plan.duration))
    except OCPError as exc:
        return {"N": None, "status": "refused", "reason": str(exc)}
    t0 = time.perf_counter()
    pb = problem.build_problem(c, reg, plan, gr.contacts, gr.q)
    tr = transcription.make_transcription(pb)
    Zn, _ = guess.z_guess(pb, tr.nodes)
    t1 = time.perf_counter()
    nlp = tr.build(compile=tr.kind == "collocation")
    t2 = time.perf_counter()
    res = solver.solve(tr, nlp, tr.guess(Zn))
    return {"N": n, "status": res.status, "iterations": int(res.iterations), "transcribe_s": t1 - t0,
            "build_s": t2 - t1, "solve_s": float(res.solve_time_s)}


def mpc_run(cfg, reg, gr, plan, max_solves: int | None) -> dict:
    from rich_ocp.ocp.mpc_stage import run_mpc
    from rich_ocp.ocp.problem import build_problem

    pb = build_problem(cfg, reg, plan, gr.contacts, gr.q)
    out = run_mpc(pb, cfg, max_solves=max_solves)
    sm, sv = out["summary"], out["solves"]
    return {"solves": int(len(sv)), "solve_sum_s": float(sv["wall_s"].sum()), "build_s": sm["wall"]["build_s"],
            "failed": int(sm["solves"]["failed"]), "status": sm["status"], "rms_mm": sm["rms_tip_error_mm"],
            "tips": sm["min_fingertips_in_contact"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--texts", nargs="+", default=None,
                    help=f"texts, one path each (default: prefixes of {SENTENCE!r}: 1, 2 and 4 words)")
    ap.add_argument("--height-mm", type=float, default=3.0, help="letter height (default: %(default)s mm)")
    ap.add_argument("--no-mpc", action="store_true", help="the full-horizon OCP only")
    ap.add_argument("--mpc-solves", type=int, default=None, help="cap the MPC's solves (default: the whole path; "
                    "--tiny: 5)")
    ap.add_argument("--figure", type=Path, default=None,
                    help="the figure (default: benchmarks/long_writing.png under the results directory read)")
    ap.add_argument("--config", type=Path, action="append", default=None)
    _common.add_arguments(ap)
    args = ap.parse_args()
    words = SENTENCE.split()
    texts = args.texts or (["hi"] if args.tiny else [" ".join(words[:k]) for k in (1, 2, 4)])
    if args.tiny and args.mpc_solves is None:
        args.mpc_solves = 5
    from rich_ocp import config as C

    cfg = C.load_config(_common.config_files(args.config, args.tiny))
    with _common.results_dir(args, cfg, ("workspace", "grasp")) as res:
        run_all(args, cfg, res, texts)


def run_all(args, cfg, results: Path, texts) -> None:
    from rich_ocp import config as C
    from rich_ocp.core.io import read_json
    from rich_ocp.model.registration import Registration
    from rich_ocp.sim.inputs import initial_grasp, make_plan

    reg_p, gr_p = results / "workspace" / "registration.json", results / "grasp" / "summary.json"
    _common.require(reg_p, gr_p)
    reg, gr = Registration.load(reg_p), initial_grasp(Registration.load(reg_p), read_json(gr_p))
    paths = [text_path(f"text{i}", t, args.height_mm) for i, t in enumerate(texts)]
    cfg = C.from_dict(C.deep_merge(C.to_dict(cfg), {"paths": paths}))
    oc = cfg.ocp
    print(f"full horizon: {'N = ' + str(oc.n_intervals) if oc.n_intervals else f'{oc.knots_per_s:g} knots per s'}; "
          f"MPC: {oc.mpc.horizon_s:g} s window, {oc.mpc.knots} knots, {oc.mpc.rate_hz:g} Hz", flush=True)
    print(f"{'T_s':>6} {'N':>5} {'ocp_solve_s':>11} {'iter':>4} {'ocp_build_s':>11} {'ocp_per_s':>9} "
          f"{'mpc_solves':>10} {'mpc_solve_s':>11} {'mpc_per_s':>9} {'ratio':>6} {'mpc_rms_mm':>10} tips  text", flush=True)
    rows = []
    for p in paths:
        plan = make_plan(cfg, reg, p["name"])
        T = float(plan.duration)
        fh = full_horizon(cfg, reg, gr, plan)
        mp = None if args.no_mpc else mpc_run(cfg, reg, gr, plan, args.mpc_solves)
        rows.append({"text": p["text"], "T_s": T, "ocp": fh, "mpc": mp})
        nan = float("nan")
        o_s = fh.get("solve_s", nan)
        m_s = mp["solve_sum_s"] if mp else nan
        print(f"{T:6.1f} {fh['N'] if fh['N'] else '-':>5} {o_s:11.2f} {fh.get('iterations', 0):>4} "
              f"{fh.get('build_s', nan):11.1f} {o_s / T:9.3f} {mp['solves'] if mp else 0:>10} {m_s:11.2f} "
              f"{m_s / T:9.3f} {m_s / o_s:6.2f} {mp['rms_mm'] if mp else nan:10.3f} {mp['tips'] if mp else 0:>4}  "
              f"{p['text']!r}", flush=True)
        if fh["status"] == "refused":
            print(f"  full horizon refused: {fh['reason']}", flush=True)
    draw(rows, args.figure or results / "benchmarks" / "long_writing.png")


def draw(rows, figure: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    T = np.array([r["T_s"] for r in rows])
    o = np.array([r["ocp"].get("solve_s", np.nan) for r in rows])
    m = np.array([r["mpc"]["solve_sum_s"] if r["mpc"] else np.nan for r in rows])
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.plot(T, o, "o-", label="full-horizon OCP (IPOPT solve)")
    ax.plot(T, m, "s-", label="MPC (sum of its solves)")
    for t, r in zip(T, rows):
        if r["ocp"].get("N"):
            ax.annotate(f"N = {r['ocp']['N']}", (t, r["ocp"]["solve_s"]), textcoords="offset points", xytext=(6, 4),
                        fontsize=8)
    ax.set_xlabel("duration of the path T [s]")
    ax.set_ylabel("solve time [s] (wall clock, one run)")
    ax.set_title("Long writing: solve time against the path's duration", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=110)
    print(f"figure: {figure}", flush=True)


if __name__ == "__main__":
    main()
