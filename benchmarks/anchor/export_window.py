"""Export the MPC's windows along a path, and our IPOPT solve times on them, for the anchor.

`uv run python benchmarks/anchor/export_window.py [--path triangle] [--max-solves N] [--out DIR] [--tiny] [--results DIR]`

Runs in the project's environment. Builds the problem as ``benchmarks/mpc.py``'s ``one()`` does
(results/workspace/registration.json and results/grasp/summary.json; ``--tiny``: the quick
sizes, inputs computed into a temporary directory), runs the MPC loop of
:func:`rich_ocp.ocp.mpc_stage.run_mpc` (IPOPT, MuJoCo hand mode) for ``--max-solves`` solves
(default: the whole path) and writes to ``DIR`` (default ``results/benchmarks/anchor``):

``windows.npz``
    per solve ``j`` (window starting at plan time ``t0[j]``, in the loop's order, the first one
    being the cold solve from rest): the knot times ``t`` (n, N+1); at the knots the pen's
    contact points ``C`` with velocities ``Cd`` and accelerations ``Cdd`` (n, N+1, 3, 3), the
    fingertip-sphere centres' pen-fixed places ``S``, the contact frames' outward radial axes
    ``ER`` (the cone normals of the force on the finger) (n, N+1, 3, 3), the minimum-norm
    Newton–Euler forces ``f0`` (n, N+1, 9) (forces on the pen), the pen-down flags ``down``
    (n, N+1) and the window's posture reference ``Q_ref`` (n, N+1, 12).
``window.json``
    the joint names (the order of ``q``), the start posture ``q_start`` (12), the fingers, the
    material points ``p_local`` (3, 3) in the distal links' frames and those links' MJCF body
    names, the sphere centres ``tip_local`` (3, 3) in the same frames, the torque limit, the
    joint limits, gravity in the palm (= world) frame, the pen's mass, the armature and damping
    the OCP uses, the friction coefficient of the OCP's rows (``mu_d``) and force bounds, the
    cost weights, the window's horizon, knots, ``h``, collocation and rate, the path to
    ``hand.xml`` and our IPOPT solves (wall times, iterations, statuses, warm flags, plan times).

``hand.xml`` is ``results/hand/hand.xml`` (``--results``) if it exists, else written to ``DIR``
by :func:`rich_ocp.model.hand.export_models` (the same MjSpec build as ``rich-ocp hand``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import _common  # noqa: E402

DEFAULT_OUT = _common.ROOT / "results" / "benchmarks" / "anchor"


def hand_xml(cfg, results: Path, out: Path) -> Path:
    """``results/hand/hand.xml`` if it exists, else one written into ``out``."""
    p = results / "hand" / "hand.xml"
    if p.exists():
        return p.resolve()
    from rich_ocp.model import hand

    sub = out / "hand"
    hand.export_models(cfg, sub)
    return (sub / "hand.xml").resolve()


def export(cfg, results: Path, out: Path, path: str, max_solves: int | None) -> dict:
    """Run the MPC loop and write ``windows.npz`` and ``window.json`` into ``out``."""
    from rich_ocp.core.io import read_json
    from rich_ocp.model.registration import Registration
    from rich_ocp.ocp.mpc import PostureReference, Window
    from rich_ocp.ocp.mpc_stage import run_mpc
    from rich_ocp.ocp.problem import build_problem
    from rich_ocp.sim.inputs import initial_grasp, make_plan

    reg_p, gr_p = results / "workspace" / "registration.json", results / "grasp" / "summary.json"
    _common.require(reg_p, gr_p)
    reg, grasp = Registration.load(reg_p), read_json(gr_p)
    c = replace(cfg, ocp=replace(cfg.ocp, mpc=replace(cfg.ocp.mpc, solver="ipopt")))
    plan = make_plan(c, reg, path)
    gr = initial_grasp(reg, grasp)
    pb = build_problem(c, reg, plan, gr.contacts, gr.q)
    out.mkdir(parents=True, exist_ok=True)
    xml = hand_xml(c, results, out)

    oc, mc = c.ocp, c.ocp.mpc
    t_run = time.perf_counter()
    res = run_mpc(pb, c, max_solves=max_solves)
    run_s = time.perf_counter() - t_run
    sv, sm = res["solves"], res["summary"]

    # the windows the loop solved (same knots, same pen path, same posture reference)
    h = float(mc.horizon_s) / int(mc.knots)
    win = Window(pb, PostureReference(pb, h), int(mc.knots), h)
    t0s = sv["t_sim_s"].to_numpy(float)
    keys = ("t", "C", "Cd", "Cdd", "S", "ER", "f0", "down", "Q_ref")
    arr: dict[str, list] = {k: [] for k in keys}
    for t0 in t0s:
        win.set_start(float(t0))
        ks = win.knots
        for k, v in (("t", win.t), ("C", ks.C), ("Cd", ks.Cd), ("Cdd", ks.Cdd), ("S", ks.S), ("ER", ks.ER),
                     ("f0", ks.f0), ("down", ks.down), ("Q_ref", win.Q_knots)):
            arr[k].append(np.asarray(v))
    np.savez(out / "windows.npz", t0=t0s, **{k: np.stack(v) for k, v in arr.items()})

    fingers = list(pb.fingers)
    meta = {
        "path": path, "hand_xml": str(xml), "fingers": fingers, "joint_names": list(pb.joint_names),
        "distal_bodies": [f"{f}_link4" for f in fingers],
        "q_start": pb.q_start.tolist(), "p_local": np.asarray(pb.p_local).tolist(),
        "tip_local": [np.asarray(ch.tip_local, float).tolist() for ch in pb.chains],
        "q_lo": pb.q_lo.tolist(), "q_hi": pb.q_hi.tolist(), "tau_max": float(pb.tau_max),
        "gravity": pb.g_vec.tolist(), "pen_mass": float(pb.pen.mass), "armature": float(pb.armature),
        "damping": float(pb.damping),
        "mu": float(pb.mu), "mu_d": float(pb.mu_d), "c_r_min": float(pb.c_r_min), "c_max": float(pb.c_max),
        "weights": {k: float(getattr(oc, k)) for k in ("w_tau", "w_force", "w_dq", "w_ddq", "w_centre", "w_posture")},
        "window": {"horizon_s": float(mc.horizon_s), "knots": int(mc.knots), "h_s": h, "rate_hz": float(mc.rate_hz),
                   "collocation": str(oc.collocation), "degree": int(oc.degree), "max_iter": int(mc.max_iter),
                   "tol": float(mc.tol), "warm_start": bool(mc.warm_start), "redundant": win.red.tolist()},
        "ours": {"solver": "ipopt", "n_variables": int(sm["n_variables"]), "n_constraints": int(sm["n_constraints"]),
                 "t0_s": t0s.tolist(), "wall_s": sv["wall_s"].astype(float).tolist(),
                 "iterations": sv["iterations"].astype(int).tolist(), "status": sv["status"].astype(str).tolist(),
                 "warm": sv["warm"].astype(bool).tolist(), "first_solve": sm["first_solve"],
                 "build_s": float(sm["wall"]["build_s"]), "loop_run_s": run_s,
                 "rms_tip_error_mm": float(sm["rms_tip_error_mm"])},
        "machine": {"node": platform.node(), "cpus": os.cpu_count(), "load_1min": os.getloadavg()[0],
                    "python": platform.python_version()},
    }
    (out / "window.json").write_text(json.dumps(meta, indent=1))
    return meta


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--path", default="triangle", help="path (default: triangle)")
    ap.add_argument("--max-solves", type=int, default=None,
                    help="solves in the loop after the first window (default: the whole path; --tiny: 5)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output directory (default: %(default)s)")
    ap.add_argument("--config", type=Path, action="append", default=None)
    _common.add_arguments(ap)
    args = ap.parse_args()
    if args.tiny and args.max_solves is None:
        args.max_solves = 5
    from rich_ocp import config as C

    cfg = C.load_config(_common.config_files(args.config, args.tiny))
    with _common.results_dir(args, cfg, ("workspace", "grasp")) as res:
        meta = export(cfg, res, args.out, args.path, args.max_solves)
    w = np.asarray(meta["ours"]["wall_s"][1:], float)
    print(f"exported {len(meta['ours']['t0_s'])} windows of {meta['path']} to {args.out} "
          f"(ours: loop solves mean {w.mean() * 1e3:.1f} ms, p95 {np.percentile(w, 95) * 1e3:.1f} ms)", flush=True)


if __name__ == "__main__":
    main()
