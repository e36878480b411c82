"""Creep of a statically held pen in hand mode vs the contact model's parameters.

The hand holds the pen at the first point of a path (pen down, no motion) for ``--hold``
seconds with the grasp optimum (``results/grasp/summary.json``, else the registration's
nominal grasp). Printed per case: the net sliding rate of each fingertip on the pen
(slope of ``slip1..3`` after 0.5 s) [mm/s], the contact points' drift rate, the max
sliding, the RMS tip error and the CPU real-time factor. Cases: the config's defaults
(``sim.hand``), then one parameter changed at a time (impratio, cone, solref time constant,
noslip iterations, friction mu). This is what rich_ocp/sim/hand_mode.py's docstring numbers come from.

    uv run python benchmarks/hand_creep.py [--hold 3] [--config FILE ...] [--tiny]

Reads ``results/`` (``--results``); ``--tiny``: the quick sizes with the workspace and grasp
stages computed here, a 1 s hold, four of the cases (seconds).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import _common  # noqa: E402

CASES = (
    {},
    {"impratio": 1.0}, {"impratio": 3.0}, {"impratio": 10.0}, {"impratio": 30.0},
    {"cone": "pyramidal", "impratio": 10.0},
    {"impratio": 10.0, "contact_timeconst": 0.001}, {"impratio": 10.0, "contact_timeconst": 0.005},
    {"impratio": 10.0, "contact_timeconst": 0.02},
    {"impratio": 10.0, "noslip_iterations": 3}, {"impratio": 10.0, "noslip_iterations": 10},
    {"impratio": 10.0, "mu": 0.5}, {"impratio": 10.0, "mu": 1.5},
)
TINY_CASES = (CASES[0], CASES[1], CASES[5], CASES[9])   # the defaults, impratio, cone, noslip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", action="append", default=None, help="config file(s) (default: configs/config.yaml)")
    ap.add_argument("--path", default="triangle", help="path whose first point is held (default: triangle)")
    ap.add_argument("--hold", type=float, default=None, help="hold duration [s] (default: 3; --tiny: 1)")
    _common.add_arguments(ap)
    args = ap.parse_args(argv)
    args.hold = args.hold or (1.0 if args.tiny else 3.0)

    from rich_ocp import config as C
    from rich_ocp import sim
    from rich_ocp.sim.inputs import load_inputs

    files = _common.config_files(args.config, args.tiny)
    base = C.deep_merge(C.merged_dict(files), {"sim": {"hand": {"record_hz": 0.0}}})
    cfg0 = C.from_dict(base)
    with _common.results_dir(args, cfg0) as res:
        reg_file, gfile = res / "workspace" / "registration.json", res / "grasp" / "summary.json"
        _common.require(reg_file)
        inputs = load_inputs(cfg0, reg_file, gfile if gfile.exists() else None, args.path, ROOT)
    plan = inputs.plan
    n = int(round(args.hold / plan.dt))
    z = np.zeros((n, 3))
    hold = dataclasses.replace(
        plan, name="hold", t=np.arange(n) * plan.dt, pos=np.repeat(plan.pos[:1], n, 0), vel=z, acc=z.copy(),
        pen_down=np.ones(n, bool), stroke=np.zeros(n, int), paper_xy=np.repeat(plan.paper_xy[:1], n, 0),
        height_mm=np.zeros(n))
    inputs = dataclasses.replace(inputs, plan=hold)
    print(f"hand_creep: {args.hold:g} s hold at the first point of {args.path}, grasp "
          f"{inputs.grasp.source}; defaults: impratio {cfg0.sim.hand.impratio:g}, "
          f"cone {cfg0.sim.hand.cone}, solref {cfg0.sim.hand.contact_timeconst * 1e3:g} ms, "
          f"noslip {cfg0.sim.hand.noslip_iterations}, mu {cfg0.friction.mu:g}")
    for case in TINY_CASES if args.tiny else CASES:
        case = dict(case)
        mu = case.pop("mu", None)
        over = {"sim": {"hand": case}}
        if mu is not None:
            over["friction"] = {"mu": mu}
        r = sim.simulate(inputs, C.from_dict(C.deep_merge(base, over)), mode="hand", rich=True)
        df, s = r.rows, r.summary
        t = df["t"].to_numpy()
        sel = t > 0.5
        if sel.sum() > 10:
            slide = [np.polyfit(t[sel], df[f"slip{i}"].to_numpy()[sel], 1)[0] for i in (1, 2, 3)]
            drift = [np.polyfit(t[sel], df[f"drift{i}"].to_numpy()[sel], 1)[0] for i in (1, 2, 3)]
        else:
            slide = drift = [float("nan")] * 3
        label = ", ".join(f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}"
                          for k, v in {**case, **({"mu": mu} if mu is not None else {})}.items()) or "defaults"
        print(f"{label:38s} status {s['status']:7s} sliding mm/s {np.round(slide, 3)}  drift mm/s "
              f"{np.round(drift, 3)}  max sliding {s['max_slip_mm']:.2f} mm  RMS tip {s['rms_tip_error_mm']:.2f} mm"
              f"  RTF(CPU) {s['real_time_factor_cpu']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
