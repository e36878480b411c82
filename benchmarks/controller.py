"""Speed of the per-step RICH controller and of the writing simulation, from one run.

1. One object-mode run (RICH) of a path records the actual pen states of every control
   step; those states are replayed through the controller (wrench + RICH + LP + torques
   τ = Jᵀ f with Jacobians from MuJoCo) on three paths, all timed here on the same steps:
   * direct, fused (the default: one CasADi buffer call + DAQP),
   * direct, module by module (DesiredWrench, RICH closed form, ForceLP.solve; the reference
     of the fused path),
   * cvxpy-DPP (ForceLPReference / Clarabel) on a subset of the steps.
   Median µs per control step and the ratios. Target: ≤ 100 µs (≥ 10× real time at 1 kHz).
2. Real-time factor of object mode (simulated time / wall time of the simulation loop, and
   per CPU second, since the machines are shared); of hand mode too when
   ``rich_ocp/sim_hand.py`` exists. Targets: object ≥ 5×, hand ≥ 1×.

    uv run python benchmarks/controller.py [--config FILE ...] [--path triangle] [--cvxpy-steps 200]

The paper orientation can be set with ``--set paper.normal=[...]`` like the CLI.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _time_steps(fn, states, repeat=1):
    out = []
    for _ in range(repeat):
        for st in states:
            t0 = time.perf_counter()
            fn(st)
            out.append((time.perf_counter() - t0) * 1e6)
    return out


def main(argv=None) -> int:
    import mujoco

    from rich_ocp.registration import Registration
    from rich_ocp import config as C
    from rich_ocp import sim
    from rich_ocp.controller import Controller, TipJacobians
    from rich_ocp.hand import build_spec, joint_qpos_adr, load_hand_description

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", action="append", type=Path, default=None)
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    ap.add_argument("--path", default="triangle")
    ap.add_argument("--registration", type=Path, default=ROOT / "results/workspace/registration.json")
    ap.add_argument("--cvxpy-steps", type=int, default=200)
    args = ap.parse_args(argv)
    files = args.config or [ROOT / "configs/config.yaml"]
    data = C.deep_merge(C.merged_dict(files), C.parse_overrides(args.overrides))
    cfg = C.from_dict(data)
    reg = Registration.load(args.registration)
    desc = load_hand_description(cfg.hand.description)
    plan = sim.make_plan(cfg, reg, args.path)
    print(f"path {args.path}: {plan.duration:.2f} s, {len(plan.t)} control steps at {cfg.sim.control_hz:g} Hz")

    # ---- 2. object mode (also records the states replayed below)
    run = sim.simulate_object(desc, reg, plan, cfg, rich=True)
    s = run.summary
    print(f"object mode (rich): status {s['status']}, RMS tip error {s['rms_tip_error_mm']:.3f} mm, "
          f"RICH active {100 * s['rich_active_fraction']:.0f} %")
    rows = run.rows
    n = len(rows)
    com = rows[["com_x", "com_y", "com_z"]].to_numpy()
    # the orientation of each step from the logged geometry is not in the CSV: rebuild the
    # states on the pose map at the logged tips (same cost per step as any actual state)
    ctrl = Controller.from_registration(reg, sim.initial_contacts(reg)[0], cfg, rich_on=True)
    tips = rows[["tip_x", "tip_y", "tip_z"]].to_numpy()
    rng = np.random.default_rng(0)
    states = []
    for k in range(n):
        R, p_o = ctrl.pm.pose(tips[k])
        states.append((plan.t[k], plan.pos[k], plan.vel[k], plan.acc[k], bool(plan.pen_down[k]),
                       p_o, R, rng.normal(size=3) * 1e-3, rng.normal(size=3) * 1e-2))
    del com
    m = build_spec(desc).compile()
    d = mujoco.MjData(m)
    d.qpos[joint_qpos_adr(m, desc, reg.fingers)] = np.asarray(reg.nominal_q).reshape(-1)
    mujoco.mj_forward(m, d)
    tj = TipJacobians(m, desc, reg.fingers)

    def fused(st):
        ctrl.step(*st, jac=tj(d))

    def modules(st):
        ctrl.step_modules(*st, jac=tj(d))

    ref = Controller.from_registration(reg, sim.initial_contacts(reg)[0], cfg, rich_on=True, lp="cvxpy")

    def cvx(st):
        ref.step(*st, jac=tj(d))

    for fn in (fused, modules):
        _time_steps(fn, states[:200])                       # warm-up
    t_f = _time_steps(fused, states)
    t_m = _time_steps(modules, states)
    sub = states[:: max(1, n // max(1, args.cvxpy_steps))][: args.cvxpy_steps]
    t_c = _time_steps(cvx, sub)
    mf, mm, mc = statistics.median(t_f), statistics.median(t_m), statistics.median(t_c)
    print("\nper control step (wrench + RICH + LP + torques), median over the run's steps:")
    print(f"  direct, fused (default)   {mf:9.1f} µs   ({len(t_f)} steps)  -> {1e6 / mf / cfg.sim.control_hz:6.1f}x real time at {cfg.sim.control_hz:g} Hz   target <= 100 µs")
    print(f"  direct, module by module  {mm:9.1f} µs   ratio to fused {mm / mf:5.2f}")
    print(f"  cvxpy-DPP reference       {mc:9.1f} µs   ({len(t_c)} steps)  ratio to fused {mc / mf:6.1f}")
    print(f"\nobject mode: real-time factor {s['real_time_factor']:.2f} (wall), "
          f"{s['real_time_factor_cpu']:.2f} (per CPU second); controller inside the run: median "
          f"{s['control_us_median']:.1f} µs/step   target >= 5x")
    try:
        from rich_ocp import sim_hand
    except ImportError:
        print("hand mode: rich_ocp/sim_hand.py not available")
        return 0
    try:
        t0 = time.perf_counter()
        c0 = time.process_time()
        hr = sim_hand.run_hand(desc, reg, plan, cfg, rich=True)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        hs = hr.summary
        simt = float(hs.get("simulated_time_s", plan.duration))
        rtf = hs.get("real_time_factor", simt / wall)
        print(f"hand mode: status {hs.get('status')}, real-time factor {rtf:.2f} (wall), "
              f"{simt / cpu:.2f} (per CPU second, incl. set-up)   target >= 1x")
    except Exception as exc:  # noqa: BLE001 - report, the object-mode figures stand
        print(f"hand mode: failed to run ({type(exc).__name__}: {exc})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
