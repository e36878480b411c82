"""Real-time factor of the writing simulation's object and hand modes, from one run, on one core.

The process is pinned to one CPU (``os.sched_setaffinity``) and BLAS/OpenMP threads are
limited to one before numpy is imported. Both modes simulate the same path (RICH variant,
the grasp optimum of ``results/grasp/summary.json`` when present), alternately, ``--repeat``
times each; the medians are printed. The machines are shared and noisy, so every figure is
given per wall second and per CPU second of this process (``time.process_time``), and
against baselines measured in the same run (the physics alone).

Printed:
* object mode and hand mode: real-time factor (wall, CPU), status;
* hand mode: CPU µs per control step by phase (contact reading, controller = wrench + RICH
  + LP, IK + torques, physics, logging + failure checks);
* baselines: the real-time factor of hand mode's own physics phase (its mj_step calls, the
  floor no controller can beat) and of the idle hand scene's mj_step; object / hand ratio.

Targets (issue 4): object mode >= 5x, hand mode >= 1x real time on one core.

    uv run python benchmarks/sim_modes.py [--path triangle] [--repeat 3] [--config FILE ...]
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _pin_one_core() -> str:
    try:
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[-1]})
        return f"pinned to CPU {cpus[-1]} (of {len(cpus)})"
    except (AttributeError, OSError) as exc:  # pragma: no cover - non-Linux
        return f"not pinned ({exc})"


def _bare_physics(desc, reg, cfg, hc, seconds: float = 1.0) -> float:
    """CPU real-time factor of the hand scene's physics alone (grasp posture, zero controls)."""
    import mujoco
    import numpy as np

    from rich_ocp.registration import Registration
    from rich_ocp import sim_hand

    sc = sim_hand.HandScene(desc, reg, -cfg.paper.gravity * np.asarray(reg.paper_normal, float),
                            cfg.friction.mu, hc)
    d = mujoco.MjData(sc.model)
    d.qpos[sc.qadr] = np.asarray(reg.nominal_q, float).ravel()
    mujoco.mj_forward(sc.model, d)
    n = int(round(seconds / hc.physics_dt))
    c0 = time.process_time()
    for _ in range(n):
        mujoco.mj_step(sc.model, d)
    return seconds / (time.process_time() - c0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", action="append", default=None, help="config file(s) (default: configs/config.yaml)")
    ap.add_argument("--set", action="append", default=[], help="override key=value (YAML value), repeatable")
    ap.add_argument("--path", default="triangle", help="name of a paths: entry (default: triangle)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per mode (default: 3)")
    args = ap.parse_args(argv)
    pin = _pin_one_core()

    from rich_ocp import config as C
    from rich_ocp import sim, sim_hand
    from rich_ocp.hand import load_hand_description

    files = [Path(f) for f in (args.config or [ROOT / "configs" / "config.yaml"])]
    cfg = C.load_config(files, args.set) if hasattr(C, "load_config") else C.from_dict(C.merged_dict(files))
    os.chdir(ROOT)
    reg = Registration.load(ROOT / "results" / "workspace" / "registration.json")
    gfile = ROOT / "results" / "grasp" / "summary.json"
    grasp = json.loads(gfile.read_text()) if gfile.exists() else None
    desc = load_hand_description(ROOT / cfg.hand.description)
    plan = sim.make_plan(cfg, reg, args.path, ROOT)
    hc = sim_hand.config_from(cfg, record_hz=0.0)
    print(f"sim_modes: path {args.path} ({plan.t[-1]:.2f} s), {pin}, grasp "
          f"{'optimum' if grasp else 'nominal (no results/grasp/summary.json)'}, {args.repeat} runs per mode")

    res = {"object": [], "hand": []}
    split = []
    for _ in range(args.repeat):
        so = sim.simulate_object(desc, reg, plan, cfg, rich=True, grasp=grasp).summary
        res["object"].append((so["real_time_factor"], so["real_time_factor_cpu"], so["status"]))
        sh = sim_hand.simulate_hand(desc, reg, plan, cfg, rich=True, grasp=grasp, hc=hc).summary
        res["hand"].append((sh["real_time_factor"], sh["real_time_factor_cpu"], sh["status"]))
        split.append(sh["time_split_us"])
    bare = _bare_physics(desc, reg, cfg, hc)
    med = {}
    for mode, rows in res.items():
        wall = statistics.median(r[0] for r in rows)
        cpu = statistics.median(r[1] for r in rows)
        med[mode] = cpu
        target = 5.0 if mode == "object" else 1.0
        print(f"{mode:6s} mode: real-time factor {wall:6.2f} (wall)  {cpu:6.2f} (CPU)  target >= {target:g}x "
              f"{'met' if cpu >= target else 'NOT met'} (CPU); status {', '.join(sorted({r[2] for r in rows}))}")
    keys = split[0].keys()
    parts = {k: statistics.median(s[k] for s in split) for k in keys}
    total = sum(parts.values())
    print("hand mode, CPU µs per control step: " + ", ".join(f"{k} {v:.0f}" for k, v in parts.items())
          + f", total {total:.0f}")
    phys = 1e6 * hc.control_dt / parts["physics"]
    print(f"baselines (same run, CPU): hand mode's own physics phase alone {phys:.2f}x real time (hand mode "
          f"reaches {med['hand'] / phys:.2f} of it); the idle hand scene's mj_step {bare:.2f}x; "
          f"object / hand = {med['object'] / med['hand']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
