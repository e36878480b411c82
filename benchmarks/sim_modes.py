"""Speed of the writing simulation's modes as ratios to their own physics, measured in one run.

For each mode (object, hand) the same path is simulated (RICH variant, the grasp optimum of
``results/grasp/summary.json`` when present) ``--repeat`` times; each run records the controls
it applied (``ctrl`` and the pen's ``xfrc_applied`` per control step). The baseline is the
same scene stepped from the same initial state through the same steps with those recorded
controls and no control law at all (``stepper.replay_physics``, one native call per control
step like the run itself): MuJoCo is deterministic, so it follows the same trajectory with
the same contacts. Reported per mode (medians over the repeats, CPU time of this process):

* ``rtf_cpu``: simulated time / CPU time of the run's loop;
* ``physics_only_rtf_cpu``: the same for the physics-only replay;
* ``ratio`` = rtf_cpu / physics_only_rtf_cpu (target >= 0.5 for both modes);
* the run's own time split per control step (controller: desired wrench + RICH + LP;
  command: the whole law; physics), wall µs timed inside the compiled step.

``controller_to_physics`` = the hand run's controller step (median, timed inside the step) /
the hand scene's physics of one control period (physics-only replay, CPU) — target <= 0.25;
``controller_to_physics_python_call`` is the same with the controller called from Python
(ctypes included). The process is pinned to one CPU and BLAS/OpenMP threads limited to one.

    uv run python benchmarks/sim_modes.py [--path triangle] [--repeat 3] [--json FILE] [--config FILE ...] [--tiny]

Reads ``results/`` (``--results``); ``--tiny``: the quick sizes with the workspace and grasp
stages computed here, one run per mode (seconds).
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

import _common  # noqa: E402


def _pin_one_core() -> str:
    try:
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[-1]})
        return f"pinned to CPU {cpus[-1]} (of {len(cpus)})"
    except (AttributeError, OSError) as exc:  # pragma: no cover - non-Linux
        return f"not pinned ({exc})"


def physics_only(run) -> float:
    """CPU real-time factor of the run's physics alone: its scene, its initial state, its
    recorded controls, the same steps."""
    import mujoco

    st = run.stepper
    m = run.scene.model
    mujoco.mj_copyData(st.data, m, st.data0)
    k0 = st.act.k0
    n = len(run.log)
    replay = st.replay_physics
    c0 = time.process_time()
    for i in range(n):
        replay(k0 + i)
    cpu = time.process_time() - c0
    dt = float(run.log["t"][1] - run.log["t"][0]) if n > 1 else 1e-3
    return n * dt / cpu


def controller_call_us(run, n: int = 3000) -> float:
    """Median µs of the controller (lp_rows + LP) called from Python on the run's final state."""
    st = run.stepper
    k0 = st.act.k0
    ks = [k0 + (i % len(run.log)) for i in range(n)]
    out = []
    for k in ks:
        t0 = time.perf_counter()
        st.controller(k)
        out.append((time.perf_counter() - t0) * 1e6)
    return statistics.median(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", action="append", default=None, help="config file(s) (default: configs/config.yaml)")
    ap.add_argument("--set", action="append", default=[], help="override key=value (YAML value), repeatable")
    ap.add_argument("--path", default="triangle", help="name of a paths: entry (default: triangle)")
    ap.add_argument("--repeat", type=int, default=None, help="runs per mode (default: 3; --tiny: 1)")
    ap.add_argument("--json", type=Path, default=None, help="write the figures to this JSON file")
    _common.add_arguments(ap)
    args = ap.parse_args(argv)
    args.repeat = args.repeat or (1 if args.tiny else 3)
    files = [f.resolve() for f in _common.config_files(args.config, args.tiny)]
    if args.results is not None:
        args.results = args.results.resolve()
    pin = _pin_one_core()

    from rich_ocp import config as C
    from rich_ocp import sim
    from rich_ocp.sim.inputs import load_inputs

    os.chdir(ROOT)
    cfg = C.load_config(files, list(args.set) + ["sim.hand.record_hz=0"])
    with _common.results_dir(args, cfg) as res:
        reg_file, gfile = res / "workspace" / "registration.json", res / "grasp" / "summary.json"
        _common.require(reg_file)
        inputs = load_inputs(cfg, reg_file, gfile if gfile.exists() else None, args.path, ROOT)
    print(f"sim_modes: path {args.path} ({inputs.plan.t[-1]:.2f} s), {pin}, grasp {inputs.grasp.source}, "
          f"{args.repeat} runs per mode")
    out: dict = {"path": args.path, "repeat": args.repeat, "pinning": pin, "grasp": inputs.grasp.source}
    for mode in ("object", "hand"):
        rows = []
        for _ in range(args.repeat):
            run = sim.simulate(inputs, cfg, mode=mode, rich=True, record=True)
            s = run.summary
            po = physics_only(run)
            log = run.log
            rows.append({"rtf_cpu": s["real_time_factor_cpu"], "rtf_wall": s["real_time_factor"],
                         "physics_only_rtf_cpu": po, "status": s["status"], "stepper": s["stepper"],
                         "controller_us": float(statistics.median(log["ctrl_us"])),
                         "command_us": float(statistics.median(log["cmd_us"])),
                         "physics_us": float(statistics.median(log["phys_us"])),
                         "controller_call_us": controller_call_us(run)})
        med = {k: statistics.median(r[k] for r in rows) for k in rows[0] if k not in ("status", "stepper")}
        med["ratio"] = med["rtf_cpu"] / med["physics_only_rtf_cpu"]
        med["status"] = sorted({r["status"] for r in rows})
        med["stepper"] = sorted({r["stepper"] for r in rows})
        med["runs"] = rows
        out[mode] = med
        print(f"{mode:6s}: rtf_cpu {med['rtf_cpu']:6.2f}, physics-only {med['physics_only_rtf_cpu']:6.2f}, "
              f"ratio {med['ratio']:.2f} (target >= 0.5); per step: controller {med['controller_us']:.1f} µs, "
              f"command {med['command_us']:.1f} µs, physics {med['physics_us']:.1f} µs; status {med['status']}")
    h = out["hand"]
    phys_step_us = 1e6 / (h["physics_only_rtf_cpu"] * cfg.sim.control_hz)
    out["hand_physics_per_control_period_us"] = phys_step_us
    out["controller_to_physics"] = h["controller_us"] / phys_step_us
    out["controller_to_physics_python_call"] = h["controller_call_us"] / phys_step_us
    print(f"controller_to_physics {out['controller_to_physics']:.3f} (target <= 0.25): controller "
          f"{h['controller_us']:.1f} µs vs the hand scene's physics {phys_step_us:.1f} µs per control period; "
          f"called from Python {h['controller_call_us']:.1f} µs ({out['controller_to_physics_python_call']:.3f})")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
