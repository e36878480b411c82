"""Speed of the per-step RICH controller and of the writing simulation, from one run.

1. One object-mode run (RICH) of a path records the actual pen states of every control
   step; those states are replayed through the Python controller (wrench + RICH + LP + torques
   τ = Jᵀ f with Jacobians from MuJoCo) on three paths, all timed here on the same steps:
   * direct, fused (one CasADi buffer call + DAQP),
   * direct, module by module (DesiredWrench, RICH closed form, ForceLP.solve; the reference
     of the fused path),
   * cvxpy-DPP (ForceLPReference / Clarabel) on a subset of the steps;
   and the simulation's own compiled controller (the same graph generated as C and the
   simplex, ``rich_ocp/sim/native``): its time inside the run and called from Python.
   Median µs per control step and the ratios.
2. Real-time factors of object and hand mode (simulated time / wall time of the loop, and
   per CPU second, since the machines are shared).

    uv run python benchmarks/controller.py [--config FILE ...] [--path triangle] [--cvxpy-steps 200] [--tiny]

The paper orientation can be set with ``--set paper.normal=[...]`` like the CLI. Reads
``results/workspace/registration.json`` (``--registration``, ``--results``); ``--tiny``: the
quick sizes with the registration computed here, 50 cvxpy steps (seconds).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import _common  # noqa: E402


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

    from rich_ocp import config as C
    from rich_ocp import sim
    from rich_ocp.sim.controller import Controller, TipJacobians
    from rich_ocp.model.hand import build_spec, joint_qpos_adr
    from rich_ocp.sim.inputs import load_inputs

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", action="append", type=Path, default=None)
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    ap.add_argument("--path", default="triangle")
    ap.add_argument("--registration", type=Path, default=None,
                    help="registration.json (default: <results>/workspace/registration.json)")
    ap.add_argument("--cvxpy-steps", type=int, default=None, help="steps of the cvxpy reference (default 200; "
                    "--tiny: 50)")
    _common.add_arguments(ap)
    args = ap.parse_args(argv)
    args.cvxpy_steps = args.cvxpy_steps or (50 if args.tiny else 200)
    cfg = C.load_config(_common.config_files(args.config, args.tiny), args.overrides)
    with _common.results_dir(args, cfg, () if args.registration else ("workspace",)) as res:
        reg_file = args.registration or res / "workspace" / "registration.json"
        _common.require(reg_file)
        inputs = load_inputs(cfg, reg_file, None, args.path, ROOT)
    reg, desc, plan = inputs.reg, inputs.desc, inputs.plan
    print(f"path {args.path}: {plan.duration:.2f} s, {len(plan.t)} control steps at {cfg.sim.control_hz:g} Hz")

    # ---- 2. object mode (also records the states replayed below)
    run = sim.simulate(inputs, cfg, mode="object", rich=True)
    s = run.summary
    print(f"object mode (rich): status {s['status']}, RMS tip error {s['rms_tip_error_mm']:.3f} mm, "
          f"RICH active {100 * s['rich_active_fraction']:.0f} %")
    rows = run.rows
    n = len(rows)
    # the orientation of each step is not in the CSV: rebuild the states on the pose map at the
    # logged tips (same cost per step as any actual state)
    ctrl = Controller.from_registration(reg, inputs.grasp.contacts, cfg, rich_on=True)
    tips = rows[["tip_x", "tip_y", "tip_z"]].to_numpy()
    rng = np.random.default_rng(0)
    states = []
    for k in range(n):
        R, p_o = ctrl.pm.pose(tips[k])
        states.append((plan.t[k], plan.pos[k], plan.vel[k], plan.acc[k], bool(plan.pen_down[k]),
                       p_o, R, rng.normal(size=3) * 1e-3, rng.normal(size=3) * 1e-2))
    m = build_spec(desc).compile()
    d = mujoco.MjData(m)
    d.qpos[joint_qpos_adr(m, desc, reg.fingers)] = np.asarray(reg.nominal_q).reshape(-1)
    mujoco.mj_forward(m, d)
    tj = TipJacobians(m, desc, reg.fingers)

    def fused(st):
        ctrl.step(*st, jac=tj(d))

    def modules(st):
        ctrl.step_modules(*st, jac=tj(d))

    ref = Controller.from_registration(reg, inputs.grasp.contacts, cfg, rich_on=True, lp="cvxpy")

    def cvx(st):
        ref.step(*st, jac=tj(d))

    for fn in (fused, modules):
        _time_steps(fn, states[:200])                       # warm-up
    t_f = _time_steps(fused, states)
    t_m = _time_steps(modules, states)
    sub = states[:: max(1, n // max(1, args.cvxpy_steps))][: args.cvxpy_steps]
    t_c = _time_steps(cvx, sub)
    mf, mm, mc = statistics.median(t_f), statistics.median(t_m), statistics.median(t_c)
    native_in_run = float(np.median(run.log["ctrl_us"]))
    stp = run.stepper
    t_n = []
    for i in range(min(n, 4000)):
        t0 = time.perf_counter()
        stp.controller(stp.act.k0 + i)
        t_n.append((time.perf_counter() - t0) * 1e6)
    mn = statistics.median(t_n)
    print("\nper control step (wrench + RICH + LP), median over the run's steps:")
    print(f"  compiled (the simulation's)    {native_in_run:9.1f} µs inside the run, {mn:.1f} µs called from Python "
          f"({'native' if stp.native else 'python stepper'})")
    print(f"  Python, fused (+ torques)      {mf:9.1f} µs   ({len(t_f)} steps)  ratio to compiled {mf / native_in_run:6.1f}")
    print(f"  Python, module by module       {mm:9.1f} µs   ratio to fused {mm / mf:5.2f}")
    print(f"  cvxpy-DPP reference            {mc:9.1f} µs   ({len(t_c)} steps)  ratio to fused {mc / mf:6.1f}")
    print(f"\nobject mode: real-time factor {s['real_time_factor']:.2f} (wall), "
          f"{s['real_time_factor_cpu']:.2f} (per CPU second)")
    hs = sim.simulate(inputs, cfg, mode="hand", rich=True).summary
    print(f"hand mode: status {hs.get('status')}, real-time factor {hs['real_time_factor']:.2f} (wall), "
          f"{hs['real_time_factor_cpu']:.2f} (per CPU second)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
