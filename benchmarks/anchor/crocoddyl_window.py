"""The anchor: Crocoddyl's FDDP on the MPC's windows exported by ``export_window.py``.

`.venv-anchor/bin/python benchmarks/anchor/crocoddyl_window.py [--dir DIR] [--json FILE] [--variants ...] [--maxiter 10]`

Runs in the separate anchor environment (Crocoddyl 3.2.1 with Pinocchio 4.0.0 from PyPI, not the
project's uv environment; see docs/anchor.md), reading ``DIR/window.json`` and ``DIR/windows.npz``
(default ``results/benchmarks/anchor``). Crocoddyl 3.2.1 with Pinocchio 4.1.0 (what a plain
``pip install crocoddyl`` gives) is refused with one line (:data:`ABI_BREAK`); ``--rnea-only``
still times Pinocchio there. Single-threaded (``ShootingProblem.nthreads = 1``, ``--threads``).

The model
    Pinocchio loads ``hand.xml`` (``buildModelFromMJCF``, 16 DoF) and ``buildReducedModel``
    locks the joints that are not among the exported ones (the ring finger) at their rest
    values (zero), leaving the 12 writing-finger joints, whose order is checked against the
    exported joint names. The armature and gravity are the OCP's (joint damping has no place in
    Crocoddyl's contact dynamics and is left out). Frames are added at the three fingertip
    material points (``p_local`` in the distal links' frames) and at the fingertip-sphere
    centres; the material points at the start posture are checked against the pen's contacts.

The problem (per window: ``ocp.mpc.knots`` knots of ``h`` = 0.02 s, the same knot times as ours)
    ``IntegratedActionModelEuler`` of ``DifferentialActionModelContactFwdDynamics``
    (``ActuationModelFull``) with a ``ContactModel3D`` per fingertip material point
    (``LOCAL_WORLD_ALIGNED``). The contact's acceleration constraint is ``a_c = −K_p (p − x_ref)
    − K_d v_c``; ``x_ref`` is a position only. Variants:

    ``examples``     Crocoddyl's examples' gains ``(0, 50)`` (quadruped.py's 3D contacts),
                     ``x_ref = C(t_k)``: with ``K_p = 0`` the reference does not act at all.
    ``baumgarte``    ``(β², 2β)``, ``x_ref = C(t_k)`` (the moving point enters through the
                     position term only).
    ``feedforward``  ``(β², 2β)``, ``x_ref = C + (K_d Ċ + C̈) / K_p`` at ``t_k``, so that the
                     constraint becomes ``a_c = C̈ − K_p (p − C) − K_d (v_c − Ċ)``: the pen's
                     motion fed forward through the position reference (exact at the knots).

    Costs (each ``∫ w ‖r‖²``: Crocoddyl's quadratic activation is ``½‖r‖²``, so the weight is
    ``2 w``; Euler multiplies by ``h``): torques ``w_tau``, joint accelerations ``w_ddq``, state
    (posture ``w_posture`` around the window's posture reference at the knot, velocities
    ``w_dq``), contact forces ``w_force`` (the forces on the fingers, ``−f``), sphere centres
    ``w_centre`` around their pen-fixed places, and per contact a
    ``ResidualModelContactFrictionCone`` (4 facets, ``μ = mu_d`` of the OCP, axes
    ``[e_θ, e_z, e_r]``, normal force in ``[c_r,min, c_max]``) with a quadratic-barrier
    activation (weight ``--w-cone``). The terminal model has no cost.

The loop
    The windows in the exported order; the first from rest (cold: the quasi-static torques,
    ``--cold-maxiter``), each next one from the state that the previous solution's first
    controls reach (its own prediction: there is no simulator here), warm-started from the
    previous solution shifted by the period. ``SolverFDDP`` (and ``SolverBoxFDDP`` with the
    torque limits, ``--box``), at most ``--maxiter`` iterations. Each ``solve`` call is timed
    with ``time.perf_counter`` (the references' update apart); ``pinocchio.rnea`` and
    ``computeRNEADerivatives`` are timed per call, on the full and the reduced model.
    Reported per run: wall time mean/p50/p95/max, iterations, the contact-point tracking
    error of the solution's rollout (``‖p_i(q_k) − C_i(t_k)‖`` at every knot of every window),
    the contact forces' normal components ``c_r`` (along ``e_r``), the cones' largest violation
    and the fingers' net force on the pen (against the pen's weight).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

try:
    import crocoddyl
    import pinocchio as pin
except ImportError as e:  # pragma: no cover - the anchor env is separate
    sys.exit(f"error: {sys.executable} cannot import crocoddyl/pinocchio ({e}); see docs/anchor.md")

HERE = Path(__file__).resolve().parent
DEFAULT_DIR = HERE.parents[1] / "results" / "benchmarks" / "anchor"
ABI_BREAK = ("3.2.1", (4, 1))
"""libcrocoddyl 3.2.1 (PyPI) matches Pinocchio 4.0.0 (with which it runs) and requires ``libpinocchio`` unpinned;
Pinocchio 4.1.0 added members to ``pinocchio::ModelTpl`` (acceleration and jerk limits), so the
contact models of that build read the model at wrong offsets (segfaults, ``MemoryError`` or NaN
derivatives). Pinocchio's own functions are unaffected."""
VARIANTS = ("examples", "baumgarte", "feedforward")
EXAMPLE_GAINS = (0.0, 50.0)


def abi_mismatch() -> str | None:
    """A one-line reason if this Crocoddyl/Pinocchio pair is the known broken one, else None."""
    pv = tuple(int(x) for x in pin.__version__.split(".")[:2])
    if crocoddyl.__version__ == ABI_BREAK[0] and pv >= ABI_BREAK[1]:
        return (f"crocoddyl {crocoddyl.__version__}'s wheel matches Pinocchio 4.0.0, and pinocchio "
                f"{pin.__version__} changed pinocchio::Model's layout (its contact dynamics crash or give NaN): "
                "install libpinocchio==4.0.0 pin==4.0.0 in the anchor env (docs/anchor.md), or use --rnea-only")
    return None


def load(d: Path) -> tuple[dict, dict]:
    meta = json.loads((d / "window.json").read_text())
    with np.load(d / "windows.npz") as z:
        arr = {k: z[k] for k in z.files}
    return meta, arr


# --------------------------------------------------------------------------------------
# model
# --------------------------------------------------------------------------------------
def build_model(meta: dict):
    """The full and the reduced Pinocchio model, the contact and sphere-centre frame ids."""
    full = pin.buildModelFromMJCF(meta["hand_xml"])
    names = list(meta["joint_names"])
    lock = [full.getJointId(n) for n in full.names[1:] if n not in names]
    model = pin.buildReducedModel(full, lock, pin.neutral(full))
    got = list(model.names[1:])
    if got != names:
        raise SystemExit(f"error: reduced model's joints {got} differ from the exported {names}")
    model.armature[:] = float(meta["armature"])
    model.gravity.linear = np.asarray(meta["gravity"], float)
    cids, sids = [], []
    for body, pl, tl, f in zip(meta["distal_bodies"], meta["p_local"], meta["tip_local"], meta["fingers"]):
        bid = model.getFrameId(body)
        if bid >= len(model.frames):
            raise SystemExit(f"error: no body {body!r} in {meta['hand_xml']}")
        # copies: model.frames[bid] is a reference into the vector that addFrame reallocates
        joint, placement = int(model.frames[bid].parentJoint), pin.SE3(model.frames[bid].placement)
        for name, p, ids in ((f"{f}_contact", pl, cids), (f"{f}_centre", tl, sids)):
            M = placement * pin.SE3(np.eye(3), np.asarray(p, float))
            ids.append(model.addFrame(pin.Frame(name, joint, bid, M, pin.FrameType.OP_FRAME)))
    return full, model, cids, sids


def contact_points(model, data, fids, q) -> np.ndarray:
    pin.framesForwardKinematics(model, data, q)
    return np.array([data.oMf[i].translation for i in fids])


def time_per_call(f, n: int) -> float:
    f()
    t = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t) / n


def rnea_timings(full, model, q_red, n: int) -> dict:
    """``pinocchio.rnea`` and ``computeRNEADerivatives`` per call [µs] from Python."""
    out = {}
    rng = np.random.default_rng(0)
    for key, m, q in (("full", full, pin.neutral(full)), ("reduced", model, np.asarray(q_red, float))):
        d = m.createData()
        v, a = rng.standard_normal(m.nv), rng.standard_normal(m.nv)
        out[key] = {"nv": int(m.nv),
                    "rnea_us": 1e6 * time_per_call(lambda: pin.rnea(m, d, q, v, a), n),
                    "rnea_derivatives_us": 1e6 * time_per_call(lambda: pin.computeRNEADerivatives(m, d, q, v, a), n),
                    "aba_us": 1e6 * time_per_call(lambda: pin.aba(m, d, q, v, a), n)}
    return out


# --------------------------------------------------------------------------------------
# problem
# --------------------------------------------------------------------------------------
class Anchor:
    """One shooting problem over a window, its references moved by :meth:`set_window`."""

    def __init__(self, model, cids, sids, meta: dict, variant: str, beta: float, w_cone: float, box: bool,
                 force_costs: bool = True, threads: int = 1):
        self.model, self.cids, self.sids, self.meta, self.variant = model, cids, sids, meta, variant
        self.force_costs = force_costs
        w = meta["weights"]
        win = meta["window"]
        self.N, self.h = int(win["knots"]), float(win["h_s"])
        self.gains = np.array(EXAMPLE_GAINS if variant == "examples" else (beta * beta, 2.0 * beta), float)
        self.state = crocoddyl.StateMultibody(model)
        self.actuation = crocoddyl.ActuationModelFull(self.state)
        nu = self.actuation.nu
        self.names = [f.split("_")[0] for f in meta["fingers"]]
        self.mu, self.fmin, self.fmax = float(meta["mu_d"]), float(meta["c_r_min"]), float(meta["c_max"])
        tau = float(meta["tau_max"])
        self.running = []
        for k in range(self.N + 1):
            terminal = k == self.N
            contacts = crocoddyl.ContactModelMultiple(self.state, nu)
            for n, fid in zip(self.names, cids):
                contacts.addContact(n, crocoddyl.ContactModel3D(self.state, fid, np.zeros(3),
                                                                pin.LOCAL_WORLD_ALIGNED, nu, self.gains))
            costs = crocoddyl.CostModelSum(self.state, nu)
            if not terminal:
                def add(name, res, weight, act=None):
                    c = (crocoddyl.CostModelResidual(self.state, res) if act is None
                         else crocoddyl.CostModelResidual(self.state, act, res))
                    costs.addCost(name, c, weight)

                add("tau", crocoddyl.ResidualModelControl(self.state, nu), 2 * w["w_tau"])
                add("ddq", crocoddyl.ResidualModelJointAcceleration(self.state, nu), 2 * w["w_ddq"])
                wx = np.r_[np.full(model.nv, w["w_posture"]), np.full(model.nv, w["w_dq"])]
                add("state", crocoddyl.ResidualModelState(self.state, np.zeros(self.state.nx), nu), 2.0,
                    crocoddyl.ActivationModelWeightedQuad(wx))
                for n, fid, sid in zip(self.names, cids, sids):
                    add(f"centre_{n}", crocoddyl.ResidualModelFrameTranslation(self.state, sid, np.zeros(3), nu),
                        2 * w["w_centre"])
                    if not force_costs:
                        continue
                    add(f"force_{n}", crocoddyl.ResidualModelContactForce(self.state, fid, pin.Force.Zero(), 3, nu),
                        2 * w["w_force"])
                    cone = crocoddyl.FrictionCone(np.eye(3), self.mu, 4, False, self.fmin, self.fmax)
                    bounds = crocoddyl.ActivationBounds(cone.lb, cone.ub)
                    add(f"cone_{n}", crocoddyl.ResidualModelContactFrictionCone(self.state, fid, cone, nu), w_cone,
                        crocoddyl.ActivationModelQuadraticBarrier(bounds))
            dam = crocoddyl.DifferentialActionModelContactFwdDynamics(self.state, self.actuation, contacts, costs,
                                                                      0.0, True)
            iam = crocoddyl.IntegratedActionModelEuler(dam, 0.0 if terminal else self.h)
            if box and not terminal:
                iam.u_lb, iam.u_ub = np.full(nu, -tau), np.full(nu, tau)
            self.running.append(iam)
        x0 = np.zeros(self.state.nx)
        self.problem = crocoddyl.ShootingProblem(x0, self.running[:-1], self.running[-1])
        self.problem.nthreads = int(threads)       # Crocoddyl's OpenMP default is the core count

    def set_window(self, arr: dict, j: int, x0: np.ndarray) -> None:
        """References of window ``j`` (its knots' contact points, posture, sphere centres, cones)."""
        C, Cd, Cdd, S, ER = arr["C"][j], arr["Cd"][j], arr["Cdd"][j], arr["S"][j], arr["ER"][j]
        Qr = arr["Q_ref"][j]
        kp, kd = self.gains
        nv = self.model.nv
        for k, iam in enumerate(self.running):
            dam = iam.differential
            for i, n in enumerate(self.names):
                ref = C[k, i] + ((kd * Cd[k, i] + Cdd[k, i]) / kp if self.variant == "feedforward" else 0.0)
                dam.contacts.contacts[n].contact.reference = ref
            if k == self.N:
                continue
            costs = dam.costs.costs
            costs["state"].cost.residual.reference = np.r_[Qr[k], np.zeros(nv)]
            for i, n in enumerate(self.names):
                costs[f"centre_{n}"].cost.residual.reference = S[k, i]
                if not self.force_costs:
                    continue
                er = ER[k, i] / np.linalg.norm(ER[k, i])
                ez = np.cross(er, [0.0, 0.0, 1.0]) if abs(er[2]) < 0.9 else np.cross(er, [1.0, 0.0, 0.0])
                ez /= np.linalg.norm(ez)
                R = np.column_stack([np.cross(ez, er), ez, er])      # tangents, normal e_r (force on finger)
                costs[f"cone_{n}"].cost.residual.reference = crocoddyl.FrictionCone(R, self.mu, 4, False,
                                                                                    self.fmin, self.fmax)
        self.problem.x0 = x0


def contact_forces(problem, names) -> np.ndarray:
    """Contact forces on the fingers at the running knots (N, 3, 3), world axes."""
    return np.array([[np.asarray(d.differential.multibody.contacts.contacts[n].f.linear) for n in names]
                     for d in problem.runningDatas])


def run(anchor: Anchor, arr: dict, meta: dict, kind: str, maxiter: int, cold_maxiter: int) -> dict:
    """The receding loop over the exported windows (see the module docstring)."""
    model = anchor.model
    data = model.createData()
    pb = anchor.problem
    N = anchor.N
    t0 = arr["t0"]
    n_w = len(t0)
    period = float(np.median(np.diff(t0))) if n_w > 1 else anchor.h
    shift = max(1, int(round(period / anchor.h)))
    x0 = np.r_[np.asarray(meta["q_start"], float), np.zeros(model.nv)]
    Solver = crocoddyl.SolverBoxFDDP if kind == "boxfddp" else crocoddyl.SolverFDDP
    xs = us = None
    walls, setups, iters, conv, costs, stops = [], [], [], [], [], []
    err_knots, err_start, cone_viol, tau_max_abs, normal, net = [], [], [], [], [], []
    ER_all = arr["ER"]
    mu = anchor.mu
    for j in range(n_w):
        ts = time.perf_counter()
        anchor.set_window(arr, j, x0)
        solver = Solver(pb)
        if xs is None:
            xs_i = [x0.copy() for _ in range(N + 1)]
            us_i = pb.quasiStatic(xs_i[:-1])
            it_cap = cold_maxiter
        else:
            xs_i = [np.asarray(x) for x in xs[shift:]] + [np.asarray(xs[-1])] * shift
            us_i = [np.asarray(u) for u in us[shift:]] + [np.asarray(us[-1])] * shift
            xs_i[0] = x0.copy()
            it_cap = maxiter
        setups.append(time.perf_counter() - ts)
        tw = time.perf_counter()
        ok = solver.solve(xs_i, us_i, it_cap, False)
        wall = time.perf_counter() - tw
        if j > 0:
            walls.append(wall)
            iters.append(int(solver.iter))
            conv.append(bool(ok))
        else:
            first = {"wall_s": wall, "iterations": int(solver.iter), "converged": bool(ok), "maxiter": it_cap}
        xs, us = list(solver.xs), list(solver.us)
        costs.append(float(solver.cost))
        stops.append(float(solver.stop))
        # the rollout of the controls from x0 (what the controls do: FDDP may leave gaps)
        roll = pb.rollout(us)
        pb.calc(roll, us)
        C = arr["C"][j]
        e = np.array([np.linalg.norm(contact_points(model, data, anchor.cids, roll[k][:model.nq]) - C[k], axis=1)
                      for k in range(N + 1)])
        err_knots.append(e)
        err_start.append(e[0])
        F = contact_forces(pb, anchor.names)                     # forces on the fingers (= −f on the pen)
        ER = ER_all[j][:N] / np.linalg.norm(ER_all[j][:N], axis=2, keepdims=True)
        cn = np.einsum("kij,kij->ki", F, ER)
        ct = np.linalg.norm(F - cn[..., None] * ER, axis=2)
        cone_viol.append(float(np.max(np.maximum(ct - mu * cn, 0.0))))
        normal.append(cn)
        net.append(np.linalg.norm(F.sum(axis=1), axis=1))        # the fingers' net force on the pen
        tau_max_abs.append(float(np.max(np.abs(np.asarray(us)))))
        # the next window starts where this solution's first `shift` controls take the state
        x = x0
        d = pb.runningDatas[0]
        for s in range(shift):
            pb.runningModels[s].calc(d, x, us[s])
            x = np.asarray(d.xnext).copy()
        x0 = x
    w = np.asarray(walls, float)
    E = np.asarray(err_knots)                                     # (n_w, N+1, 3)
    nan = float("nan")
    st = (lambda f: float(f(w)) if len(w) else nan)
    return {
        "variant": anchor.variant, "solver": kind, "gains": anchor.gains.tolist(), "windows": n_w,
        "solves": len(w), "shift_knots": shift, "maxiter": maxiter, "first_solve": first,
        "solve_mean_s": st(np.mean), "solve_p50_s": st(np.median), "solve_p95_s": st(lambda a: np.percentile(a, 95)),
        "solve_max_s": st(np.max), "setup_mean_s": float(np.mean(setups[1:])) if n_w > 1 else nan,
        "iterations_mean": float(np.mean(iters)) if iters else nan, "iterations_max": int(max(iters)) if iters else 0,
        "converged": int(sum(conv)), "solve_wall_s": w.tolist(), "iterations": iters,
        "cost_mean": float(np.mean(costs)), "stop_median": float(np.median(stops)),
        "tracking_rms_mm": float(np.sqrt(np.mean(E ** 2)) * 1e3), "tracking_max_mm": float(E.max() * 1e3),
        "tracking_window_end_max_mm": float(E[:, -1].max() * 1e3),
        "start_error_max_mm": float(np.max(err_start) * 1e3),
        "cone_violation_max_N": float(np.max(cone_viol)),
        "normal_force_min_N": float(np.min(normal)), "normal_force_mean_N": float(np.mean(normal)),
        "normal_force_max_N": float(np.max(normal)), "net_force_on_pen_mean_N": float(np.mean(net)),
        "pen_weight_N": float(meta["pen_mass"]) * float(np.linalg.norm(meta["gravity"])),
        "torque_max_abs_Nm": float(np.max(tau_max_abs)),
        "torque_limit_Nm": float(meta["tau_max"]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", type=Path, default=DEFAULT_DIR, help="exported windows (default: %(default)s)")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    ap.add_argument("--box", action="store_true", help="also SolverBoxFDDP with the torque limits (feedforward)")
    ap.add_argument("--maxiter", type=int, default=None, help="iterations per solve (default: ours, ocp.mpc.max_iter)")
    ap.add_argument("--cold-maxiter", type=int, default=100, help="iterations of the first window (default: 100)")
    ap.add_argument("--beta", type=float, default=25.0,
                    help="Baumgarte rate [1/s]: gains (β², 2β) (default 25: stable with Euler at h = 0.02 s)")
    ap.add_argument("--w-cone", type=float, default=1.0e3, help="weight of the friction-cone barriers")
    ap.add_argument("--rnea-calls", type=int, default=20000, help="calls per RNEA timing")
    ap.add_argument("--threads", type=int, default=1,
                    help="ShootingProblem.nthreads (default 1: single-threaded, as our IPOPT solve)")
    ap.add_argument("--no-force-costs", action="store_true",
                    help="leave out the force-based residuals (contact forces, friction cones): an ablation")
    ap.add_argument("--rnea-only", action="store_true",
                    help="only the Pinocchio timings (runs with any Pinocchio, e.g. 4.1.0)")
    ap.add_argument("--json", type=Path, default=None, help="write the results as JSON to FILE")
    args = ap.parse_args()
    meta, arr = load(args.dir)
    maxiter = int(meta["window"]["max_iter"]) if args.maxiter is None else args.maxiter
    full, model, cids, sids = build_model(meta)
    data = model.createData()
    q_start = np.asarray(meta["q_start"], float)
    e0 = np.linalg.norm(contact_points(model, data, cids, q_start) - arr["C"][0][0], axis=1).max()
    if e0 > 1e-6:
        raise SystemExit(f"error: the material points at the start posture are {e0 * 1e3:.3f} mm off the pen's "
                         "contacts: hand.xml and the exported problem differ")
    versions = {"crocoddyl": crocoddyl.__version__, "pinocchio": pin.__version__, "numpy": np.__version__,
                "python": platform.python_version()}
    print(f"crocoddyl {versions['crocoddyl']}, pinocchio {versions['pinocchio']}, numpy {versions['numpy']}; "
          f"{full.nv} DoF loaded, {model.nv} kept; start contact check {e0 * 1e3:.2g} mm", flush=True)
    bad = abi_mismatch()
    if bad and not args.rnea_only:
        raise SystemExit(f"error: {bad}")
    rn = rnea_timings(full, model, q_start, args.rnea_calls)
    for k, r in rn.items():
        print(f"pinocchio {k} ({r['nv']} DoF): rnea {r['rnea_us']:.1f} µs, computeRNEADerivatives "
              f"{r['rnea_derivatives_us']:.1f} µs, aba {r['aba_us']:.1f} µs per call", flush=True)
    plan = [] if args.rnea_only else [(v, "fddp") for v in args.variants]
    if args.box and not args.rnea_only:
        plan.append(("feedforward", "boxfddp"))
    runs = []
    if plan:
        print(f"{'variant':>12} {'solver':>8} {'solves':>6} {'mean_ms':>8} {'p50_ms':>7} {'p95_ms':>7} {'max_ms':>7} "
              f"{'iter':>5} {'conv':>5} {'track_rms_mm':>12} {'track_max_mm':>12} {'cone_viol_N':>11} {'|tau|max':>8} "
              f"{'c_r_min_N':>9} {'c_r_mean_N':>10} {'net_N':>6}",
              flush=True)
    for v, kind in plan:
        anchor = Anchor(model, cids, sids, meta, v, args.beta, args.w_cone, kind == "boxfddp",
                        not args.no_force_costs, args.threads)
        # calc + calcDiff of the whole problem at the start, per knot (the derivatives' cost)
        xs = [np.r_[q_start, np.zeros(model.nv)]] * (anchor.N + 1)
        anchor.set_window(arr, 0, xs[0])
        us = anchor.problem.quasiStatic(xs[:-1])
        t_cd = time_per_call(lambda: (anchor.problem.calc(xs, us), anchor.problem.calcDiff(xs, us)), 200)
        r = run(anchor, arr, meta, kind, maxiter, args.cold_maxiter)
        r["calc_calcdiff_per_knot_us"] = 1e6 * t_cd / anchor.N
        runs.append(r)
        print(f"{v:>12} {kind:>8} {r['solves']:>6} {r['solve_mean_s'] * 1e3:8.2f} {r['solve_p50_s'] * 1e3:7.2f} "
              f"{r['solve_p95_s'] * 1e3:7.2f} {r['solve_max_s'] * 1e3:7.2f} {r['iterations_mean']:5.1f} "
              f"{r['converged']:>5} {r['tracking_rms_mm']:12.3f} {r['tracking_max_mm']:12.3f} "
              f"{r['cone_violation_max_N']:11.3g} {r['torque_max_abs_Nm']:8.3f} {r['normal_force_min_N']:9.3f} "
              f"{r['normal_force_mean_N']:10.3f} {r['net_force_on_pen_mean_N']:6.3f}", flush=True)
    out = {"versions": versions, "python_executable": sys.executable,
           "machine": {"node": platform.node(), "cpus": os.cpu_count(), "load_1min": os.getloadavg()[0]},
           "settings": {"beta": args.beta, "threads": args.threads, "w_cone": args.w_cone,
                        "force_costs": not args.no_force_costs, "maxiter": maxiter, "cold_maxiter": args.cold_maxiter,
                        "integrator": "euler", "dt_s": float(meta["window"]["h_s"]),
                        "knots": int(meta["window"]["knots"]), "n_variables": int(meta["window"]["knots"]) * 36 + 24},
           "start_contact_error_m": float(e0), "rnea": rn, "runs": runs}
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
