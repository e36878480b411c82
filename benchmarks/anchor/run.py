"""Anchor, side by side: our IPOPT window solve against Crocoddyl's FDDP on the same windows, one run.

`uv run python benchmarks/anchor/run.py [--anchor-python PY] [--path triangle] [--max-solves N] [--work DIR] [--json FILE] [--tiny]`

Runs in the project's environment. First the exporter (``export_window.py``, in this process):
the MPC loop of ``rich-ocp mpc`` (IPOPT, MuJoCo hand mode) along the path, its windows and solve
times written to ``DIR`` (default ``results/benchmarks/anchor``); then, on the same machine in
the same run, ``crocoddyl_window.py`` in the anchor environment (a separate interpreter with
Crocoddyl and Pinocchio: ``--anchor-python``, else the variable ``RICH_OCP_ANCHOR_PYTHON``, else
``.venv-anchor/bin/python`` in the repository; docs/anchor.md installs it) on those windows. Prints one
table: our loop solves (mean, p95) against each Crocoddyl run (mean, p95), the ratios (ours over
Crocoddyl's), iterations, time per iteration, Crocoddyl's contact tracking error, and
Pinocchio's RNEA and RNEA-derivative times per call. ``--json FILE`` writes all of it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))
import _common  # noqa: E402
import export_window  # noqa: E402

DEFAULT_PYTHON = str(HERE.parent.parent / ".venv-anchor" / "bin" / "python")
MAIN = ("feedforward", "fddp")


def anchor_python(arg: str | None) -> str:
    """The anchor interpreter; exits with one line if it is missing or has no Crocoddyl."""
    py = arg or os.environ.get("RICH_OCP_ANCHOR_PYTHON") or DEFAULT_PYTHON
    if not Path(py).exists():
        raise SystemExit(f"error: anchor interpreter {py} not found: install the anchor env (docs/anchor.md) "
                         "or pass --anchor-python / RICH_OCP_ANCHOR_PYTHON")
    r = subprocess.run([py, "-c", "import crocoddyl, pinocchio"], capture_output=True, text=True)
    if r.returncode:
        last = (r.stderr.strip().splitlines() or ["import failed"])[-1]
        raise SystemExit(f"error: {py} cannot import crocoddyl and pinocchio ({last}): see docs/anchor.md")
    return py


def stats(w) -> dict:
    w = np.asarray(w, float)
    return {"solves": int(len(w)), "mean_s": float(w.mean()), "p50_s": float(np.median(w)),
            "p95_s": float(np.percentile(w, 95)), "max_s": float(w.max())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--anchor-python", default=None,
                    help=f"the anchor env's interpreter (default: $RICH_OCP_ANCHOR_PYTHON, else {DEFAULT_PYTHON})")
    ap.add_argument("--path", default="triangle", help="path (default: triangle)")
    ap.add_argument("--max-solves", type=int, default=None,
                    help="solves in the loop after the first window (default: the whole path; --tiny: 5)")
    ap.add_argument("--work", type=Path, default=export_window.DEFAULT_OUT,
                    help="directory of the exported windows and Crocoddyl's JSON (default: %(default)s)")
    ap.add_argument("--config", type=Path, action="append", default=None)
    _common.add_arguments(ap)
    ap.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the table's data as JSON")
    args = ap.parse_args()
    if args.tiny and args.max_solves is None:
        args.max_solves = 5
    py = anchor_python(args.anchor_python)
    from rich_ocp import config as C

    cfg = C.load_config(_common.config_files(args.config, args.tiny))
    with _common.results_dir(args, cfg, ("workspace", "grasp")) as res:
        meta = export_window.export(cfg, res, args.work, args.path, args.max_solves)
    ours_w = meta["ours"]["wall_s"][1:]
    print(f"ours: {len(ours_w)} loop solves of {args.path} exported to {args.work}", flush=True)
    croc_json = args.work / "crocoddyl.json"
    cmd = [py, str(HERE / "crocoddyl_window.py"), "--dir", str(args.work), "--box", "--json", str(croc_json)]
    r = subprocess.run(cmd)
    if r.returncode:
        raise SystemExit(f"error: the anchor script failed (exit {r.returncode}): {' '.join(cmd)}")
    croc = json.loads(croc_json.read_text())

    ours = stats(ours_w)
    it = np.asarray(meta["ours"]["iterations"][1:], float)
    ours.update({"iterations_mean": float(it.mean()), "iterations_max": int(it.max()),
                 "per_iteration_s": float(np.sum(ours_w) / max(it.sum(), 1)),
                 "n_variables": meta["ours"]["n_variables"], "statuses": sorted(set(meta["ours"]["status"][1:]))})
    rows = []
    for run in croc["runs"]:
        its = np.asarray(run["iterations"], float)
        rows.append({"variant": run["variant"], "solver": run["solver"], "solves": run["solves"],
                     "mean_s": run["solve_mean_s"], "p95_s": run["solve_p95_s"],
                     "ratio_mean": ours["mean_s"] / run["solve_mean_s"],
                     "ratio_p95": ours["p95_s"] / run["solve_p95_s"],
                     "iterations_mean": run["iterations_mean"], "iterations_max": run["iterations_max"],
                     "per_iteration_s": float(np.sum(run["solve_wall_s"]) / max(its.sum(), 1)),
                     "tracking_rms_mm": run["tracking_rms_mm"], "tracking_max_mm": run["tracking_max_mm"],
                     "calc_calcdiff_per_knot_us": run["calc_calcdiff_per_knot_us"]})
    v = croc["versions"]
    mc = meta["window"]
    print(f"\nwindow {mc['horizon_s']:g} s, {mc['knots']} knots (h = {mc['h_s']:g} s), {mc['rate_hz']:g} Hz, "
          f"max {mc['max_iter']} iterations, warm-started; {os.cpu_count()} cores (shared)")
    print(f"anchor: crocoddyl {v['crocoddyl']}, pinocchio {v['pinocchio']}, numpy {v['numpy']} ({py})")
    print(f"{'solver':>30} {'solves':>6} {'mean_ms':>8} {'p95_ms':>7} {'ratio_mean':>10} {'ratio_p95':>9} "
          f"{'iter':>5} {'ms/iter':>7} {'track_rms_mm':>12} {'track_max_mm':>12}")
    print(f"{'ours: IPOPT (collocation)':>30} {ours['solves']:>6} {ours['mean_s'] * 1e3:8.2f} "
          f"{ours['p95_s'] * 1e3:7.2f} {1.0:10.2f} {1.0:9.2f} {ours['iterations_mean']:5.1f} "
          f"{ours['per_iteration_s'] * 1e3:7.2f} {'(exact)':>12} {'(exact)':>12}")
    for x in rows:
        name = f"crocoddyl {x['solver'].upper()} {x['variant']}"
        print(f"{name:>30} {x['solves']:>6} {x['mean_s'] * 1e3:8.2f} {x['p95_s'] * 1e3:7.2f} "
              f"{x['ratio_mean']:10.2f} {x['ratio_p95']:9.2f} {x['iterations_mean']:5.1f} "
              f"{x['per_iteration_s'] * 1e3:7.2f} {x['tracking_rms_mm']:12.3f} {x['tracking_max_mm']:12.3f}")
    for k, rn in croc["rnea"].items():
        print(f"pinocchio {k} model ({rn['nv']} DoF): rnea {rn['rnea_us']:.1f} µs, computeRNEADerivatives "
              f"{rn['rnea_derivatives_us']:.1f} µs per call (Python)")
    main_row = next((x for x in rows if (x["variant"], x["solver"]) == MAIN), None)
    if main_row:
        m = next(r for r in croc["runs"] if (r["variant"], r["solver"]) == MAIN)
        print(f"Crocoddyl's contact forces ({MAIN[0]}): normal c_r in [{m['normal_force_min_N']:.3f}, "
              f"{m['normal_force_max_N']:.3f}] N (mean {m['normal_force_mean_N']:.3f}), fingers' net force on the pen "
              f"{m['net_force_on_pen_mean_N']:.3f} N mean (the pen's weight {m['pen_weight_N']:.3f} N)")
        print(f"ratio (ours / Crocoddyl FDDP, feedforward): mean {main_row['ratio_mean']:.1f}x, "
              f"p95 {main_row['ratio_p95']:.1f}x")
    if args.json:
        out = {"path": args.path, "window": mc, "ours": ours, "crocoddyl": rows, "main": list(MAIN),
               "anchor": croc, "machine": meta["machine"]}
        args.json.write_text(json.dumps(out, indent=1))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
