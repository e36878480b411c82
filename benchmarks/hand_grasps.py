"""Does hand mode hold the good grasps? The best grasps by Q_g and the nominal one, one run each.

Runs hand mode with RICH on a path (default: the triangle) for the ``--top`` best samples of
the grasp stage by ``q_g`` (with RICH; ties by sample id) among those its holdability filter
keeps (``samples.csv`` ``holdable``), and for the registration's nominal grasp, from ``results/`` (run the workflow first). Writes, per grasp, ``sample_id`` (null for
the nominal grasp), ``q_g``, ``status``, ``failure_reason``, ``rms_tip_error_mm``,
``max_tip_error_mm``, ``max_slip_mm``, ``min_fingertips``, ``torque_clipped_steps``, and in
total ``held`` (runs that end ``ok``), ``n`` and ``within_0_3_mm`` (held with RMS <= 0.3 mm).
Target: all hold with RMS <= 0.3 mm (the holdability filter keeps only grasps the
controller's LP holds with a margin, docs/conventions.md "Holdability filter and the optimum").

    uv run python benchmarks/hand_grasps.py [--top 10] [--path triangle] [--json FILE] [--config FILE ...] [--tiny]

``--tiny``: the quick sizes with the workspace and grasp stages computed here, the two best
grasps (seconds).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import _common  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", action="append", default=None)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--path", default="triangle")
    ap.add_argument("--top", type=int, default=None, help="best grasps to run (default 10; --tiny: 2)")
    ap.add_argument("--json", type=Path, default=None)
    _common.add_arguments(ap)
    args = ap.parse_args(argv)
    args.top = args.top or (2 if args.tiny else 10)

    import pandas as pd

    from rich_ocp import config as C
    from rich_ocp import sim
    from rich_ocp.sim.inputs import Grasp, grasp_sample, load_inputs

    cfg = C.load_config(_common.config_files(args.config, args.tiny), list(args.set) + ["sim.hand.record_hz=0"])
    with _common.results_dir(args, cfg) as res:
        _common.require(res / "workspace" / "registration.json", res / "grasp" / "samples.csv")
        inputs = load_inputs(cfg, res / "workspace" / "registration.json", None, args.path, ROOT)
        samples = pd.read_csv(res / "grasp" / "samples.csv").dropna(subset=["q_g"])
        if "holdable" in samples.columns:               # the grasp stage's holdability filter
            samples = samples[samples["holdable"] == 1]
        best = samples.sort_values(["q_g", "sample_id"], ascending=[False, True]).head(args.top)
        reg = inputs.reg
        grasps = [(grasp_sample(reg, res / "grasp", int(r.sample_id)), float(r.q_g)) for r in best.itertuples()]
    grasps.append((Grasp(reg.nominal_contacts, reg.nominal_q, "registration nominal"), None))
    rows = []
    for g, q_g in grasps:
        t0 = time.perf_counter()
        try:
            run = sim.simulate(dataclasses.replace(inputs, grasp=g), cfg, mode="hand", rich=True)
            s = run.summary
            row = {"sample_id": g.sample_id, "q_g": q_g, "status": s["status"], "failure_reason": s["failure_reason"],
                   "rms_tip_error_mm": s["rms_tip_error_mm"], "max_tip_error_mm": s["max_tip_error_mm"],
                   "max_slip_mm": s["max_slip_mm"],
                   "min_fingertips": int(run.rows["n_contacts"].min()) if len(run.rows) else 0,
                   "torque_clipped_steps": s["torque_clipped_steps"], "link_contact_steps": s["link_contact_steps"]}
        except ValueError as exc:           # e.g. the grasp is out of reach at the path's start
            row = {"sample_id": g.sample_id, "q_g": q_g, "status": "unreachable", "failure_reason": str(exc),
                   "rms_tip_error_mm": None, "max_tip_error_mm": None, "max_slip_mm": None, "min_fingertips": 0,
                   "torque_clipped_steps": None, "link_contact_steps": None}
        row["wall_s"] = time.perf_counter() - t0
        rows.append(row)
        print(f"{str(g.sample_id):>8} q_g {q_g if q_g is None else round(q_g, 4)!s:>7}: {row['status']:8s} "
              f"rms {row['rms_tip_error_mm'] if row['rms_tip_error_mm'] is None else round(row['rms_tip_error_mm'], 3)!s:>6} mm "
              f"slip {row['max_slip_mm'] if row['max_slip_mm'] is None else round(row['max_slip_mm'], 3)!s:>6} mm "
              f"{row['failure_reason']}", flush=True)
    held = sum(r["status"] == "ok" for r in rows)
    within = sum(r["status"] == "ok" and r["rms_tip_error_mm"] <= 0.3 for r in rows)
    out = {"path": args.path, "top": args.top, "n": len(rows), "held": held, "within_0_3_mm": within, "grasps": rows}
    print(f"held {held} of {len(rows)}; {within} with RMS <= 0.3 mm (target: all)")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
