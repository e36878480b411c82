"""Verification of a solved OCP, each check independent of the transcription that produced it.

:func:`residuals`
    The NLP's own rows at the solution against their bounds, unscaled per group: gap rows
    (rad, rad/s), sticking at the nodes [m], torque, ``c_r`` and friction margins [N m, N],
    rest rows; variables against their bounds.

:func:`dense_checks` (on the dense trajectory, numpy only)
    The pen's pose recomputed by :class:`rich_ocp.model.wrench.PoseMap` at every sample; its
    Newton–Euler equations (eqs. 1–4) from :func:`rich_ocp.core.rich.grasp_matrix`,
    :func:`rich_ocp.core.rich.reaction_wrench`, :func:`rich_ocp.model.wrench.paper_friction` and
    :func:`rich_ocp.model.wrench.object_wrench`; sticking by numpy forward kinematics
    (:func:`rich_ocp.model.hand.fk_point_batch`) of the contacts' material points against the
    pen-fixed points; friction margins in the frames of :func:`rich_ocp.core.rich.contact_frames`;
    torque limits; the fingertip spheres' centre shift from their pen-fixed places and
    their penetration of the pen surface (the sticking model's second-order error: the
    sphere pivots about its contact); the tip against the plan.

:func:`rest_conditions`
    ``|q̇|``, ``|q̈|`` and the tip's acceleration at ``t = 0`` and ``t = T``; the start
    posture against the grasp-derived one.

:func:`reintegrate`
    Every knot interval re-integrated from the optimum's knot state by a fine RK4
    (``ocp.refine`` steps per node interval) of the finger dynamics with the dense
    trajectory's torques ``τ(t)`` and forces ``−f(t)`` applied at the contacts' material points
    of the distal links, by two independent dynamics: ``mujoco`` (the MuJoCo hand model
    built by :func:`rich_ocp.model.hand.build_spec`, the OCP's armature, damping and gravity,
    contacts and joint limits off; ``τ`` as ``qfrc_applied``, ``−f`` by ``mj_applyFT``,
    ``qacc`` from ``mj_forward``) and ``lagrangian`` (:class:`rich_ocp.model.hand.HandKinematics`'
    Lagrangian ``M(q)``, ``C q̇ + g`` and point Jacobian). Reported: the largest distance
    between a contact's material point on the finger and its pen-fixed point at any
    integration step (``max_contact_dev_m``, the between-knot sticking deviation), and the
    gap to the next knot.
"""

from __future__ import annotations

import numpy as np

from rich_ocp.ocp.dense import DenseTrajectory, dense_trajectory
from rich_ocp.ocp.problem import NQ
from rich_ocp.ocp.transcription import L_STICK, TAU_SCALE, Transcription

__all__ = ["residuals", "dense_checks", "rest_conditions", "reintegrate"]


def residuals(tr: Transcription, w, g, p=None) -> dict:
    """The transcription's rows at the solution, unscaled, per group (see the module doc)."""
    lbg, ubg, groups = tr.bounds_g()
    lbx, ubx = tr.bounds_x()
    g = np.asarray(g, float).reshape(-1)
    w = np.asarray(w, float).reshape(-1)
    sel = {}
    for name, _k, a, b in groups:
        sel.setdefault(name, []).append(np.arange(a, b))
    sel = {k: np.concatenate(v) for k, v in sel.items()}
    out: dict = {}
    viol = np.maximum(lbg - g, 0) + np.maximum(g - ubg, 0)
    out["max_g_violation"] = float(viol.max()) if len(viol) else 0.0
    out["max_x_violation"] = float(np.max(np.maximum(lbx - w, 0) + np.maximum(w - ubx, 0)))
    for name, idx in sel.items():
        v = g[idx]
        if name == "gap":
            out["max_abs_gap"] = float(np.abs(v).max())
        elif name == "sticking":
            out["max_abs_sticking_nodes_m"] = float(np.abs(v).max() * L_STICK)
        elif name == "torque":
            out["min_torque_margin_Nm"] = float(np.min(np.minimum(v - lbg[idx], ubg[idx] - v)) * TAU_SCALE)
        elif name == "c_r":
            out["min_c_r_margin_N"] = float(np.min(np.minimum(v - lbg[idx], ubg[idx] - v)))
        elif name == "cone":
            out["min_friction_margin_rows"] = float(np.min(v))
        elif name == "margin":
            out["min_margin_rows"] = float(np.min(v - lbg[idx]))
        else:
            out[f"max_abs_{name}"] = float(np.abs(v).max())
    out["max_violation"] = max(out["max_g_violation"], out["max_x_violation"])
    return out


def dense_checks(tr: Transcription, dt: DenseTrajectory) -> dict:
    """Independent numpy checks along the dense trajectory (see the module docstring)."""
    from rich_ocp.core import rich as R_
    from rich_ocp.model import wrench as W
    from rich_ocp.model.hand import fk_point_batch, fk_tip_batch

    pb = tr.pb
    n = len(dt)
    pm = W.PoseMap(W.PenModel.from_registration(pb.reg), W.Pivot.from_registration(pb.reg, "point"))
    Ib = np.asarray(pm.pen.inertia, float)
    ne_f = ne_m = 0.0
    pose_err = 0.0
    C_ind = np.zeros((n, 3, 3))
    S_ind = np.zeros((n, 3, 3))
    mu = pb.mu_d
    fr_margin = np.inf
    cr_lo = np.inf
    cr_hi = np.inf
    for k in range(n):
        mo = pm(dt.tip_p[k], dt.tip_v[k], dt.tip_a[k])
        pose_err = max(pose_err, float(np.abs(mo.R - dt.pen_R[k]).max()), float(np.abs(mo.p_o - dt.pen_p[k]).max()))
        C = mo.p_o + pb.c_body @ mo.R.T
        C_ind[k] = C
        S_ind[k] = mo.p_o + pb.s_body @ mo.R.T
        Iw = (mo.R * Ib) @ mo.R.T
        w_obj = W.object_wrench(pm.pen.mass, Iw, mo.a_o, mo.omega, mo.alpha, pb.g_vec)
        x_o = R_.object_frame(mo.z, mo.p_o, pb.p_r)[0]
        f_e = W.paper_friction(dt.tip_v[k], bool(dt.pen_down[k]), pb.n, dt.fn[k], pb.c0, pb.cv, pb.eps_v)
        wr = (R_.grasp_matrix(C, mo.p_o) @ dt.f[k] + R_.reaction_wrench(dt.xi[k], mo.p_o, pb.p_r, x_o)
              + R_.tip_grasp_matrix(dt.tip_p[k], mo.p_o) @ f_e)
        ne_f = max(ne_f, float(np.abs(wr[:3] - w_obj[:3]).max()))
        ne_m = max(ne_m, float(np.abs(wr[3:] - w_obj[3:]).max()))
        e_r, e_t, e_z = R_.contact_frames(C, mo.p_o, mo.R[:, 2])
        F = dt.f[k].reshape(3, 3)
        c_r = -(e_r * F).sum(1)
        c_t, c_z = (e_t * F).sum(1), (e_z * F).sum(1)
        if pb.friction_model == "pyramid":
            m = np.minimum(mu * c_r - np.abs(c_t), mu * c_r - np.abs(c_z))
        else:
            m = mu * c_r - np.hypot(c_t, c_z)
        fr_margin = min(fr_margin, float(m.min()))
        cr_lo = min(cr_lo, float((c_r - pb.c_r_min).min()))
        cr_hi = min(cr_hi, float((pb.c_max - c_r).min()))
    stick = 0.0
    shift = 0.0
    pen_ = -np.inf
    r_pen, r_tip = float(pb.pen.radius), pb.r_tip
    for i, fg in enumerate(pb.fingers):
        qi = dt.q[:, 4 * i:4 * i + 4]
        c = fk_point_batch(pb.desc.finger(fg), qi, pb.p_local[i])
        stick = max(stick, float(np.linalg.norm(c - C_ind[:, i], axis=1).max()))
        s = fk_tip_batch(pb.desc, fg, qi)
        shift = max(shift, float(np.linalg.norm(s - S_ind[:, i], axis=1).max()))
        # distance of the sphere centre from the pen axis (through p_o along z)
        z = dt.pen_R[:, :, 2]
        rel = s - dt.pen_p
        perp = rel - np.sum(rel * z, axis=1, keepdims=True) * z
        pen_ = max(pen_, float((r_pen + r_tip - np.linalg.norm(perp, axis=1)).max()))
    tip_des = dt.tip_des
    return {
        "samples": int(n), "dt_s": float(np.median(np.diff(dt.t))) if n > 1 else float("nan"),
        "max_pose_map_mismatch": pose_err,
        "max_abs_newton_euler_force_N": ne_f, "max_abs_newton_euler_moment_Nm": ne_m,
        "max_contact_dev_m": stick,
        "min_friction_margin_N": fr_margin, "min_c_r_margin_N": min(cr_lo, cr_hi),
        "min_torque_margin_Nm": float(pb.tau_max - np.abs(dt.tau).max()),
        "max_sphere_centre_shift_m": shift, "max_sphere_penetration_m": pen_,
        "max_tip_dev_from_plan_m": float(np.linalg.norm(dt.tip_p - tip_des, axis=1).max()),
    }


def rest_conditions(tr: Transcription, sol) -> dict:
    """The rest conditions at both ends, ``t = 0`` and ``t = T`` exactly (see the module
    docstring)."""
    pb = tr.pb
    dt = dense_trajectory(tr, sol, t=np.array([tr.t[0], tr.t[-1]]))
    return {
        "dq_start_rad_s": float(np.abs(dt.dq[0]).max()), "dq_end_rad_s": float(np.abs(dt.dq[-1]).max()),
        "ddq_start_rad_s2": float(np.abs(dt.ddq[0]).max()), "ddq_end_rad_s2": float(np.abs(dt.ddq[-1]).max()),
        "tip_acc_start_m_s2": float(np.linalg.norm(dt.tip_a[0])), "tip_acc_end_m_s2": float(np.linalg.norm(dt.tip_a[-1])),
        "q_start_vs_grasp_posture_rad": float(np.abs(dt.q[0] - pb.q_start).max()),
        "grasp_to_start_posture_rad": float(np.abs(pb.q_start - pb.q_grasp.reshape(-1)).max()),
    }


# --------------------------------------------------------------------------------------
# Re-integration
# --------------------------------------------------------------------------------------
class _MujocoAccel:
    """``q̈`` of the 12 writing joints from MuJoCo's hand model for given ``q, q̇, τ, f``."""

    def __init__(self, pb):
        import mujoco

        from rich_ocp.model.hand import build_spec, joint_dof_adr, joint_qpos_adr

        self.mj = mujoco
        spec = build_spec(pb.desc)
        m = spec.compile()
        m.opt.gravity[:] = pb.g_vec
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
        m.dof_armature[:] = pb.armature
        m.dof_damping[:] = pb.damping
        self.m, self.d = m, mujoco.MjData(m)
        self.qadr = joint_qpos_adr(m, pb.desc, pb.fingers)
        self.dadr = joint_dof_adr(m, pb.desc, pb.fingers)
        self.bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{fg}_link4") for fg in pb.fingers]
        self.p_local = pb.p_local
        self.qf = np.zeros(m.nv)

    def __call__(self, q, dq, tau, f):
        mj, m, d = self.mj, self.m, self.d
        d.qpos[self.qadr] = q
        d.qvel[self.dadr] = dq
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)                       # cdof, for mj_applyFT's Jacobian
        self.qf[:] = 0.0
        self.qf[self.dadr] = tau
        for i, b in enumerate(self.bodies):
            pt = d.xpos[b] + d.xmat[b].reshape(3, 3) @ self.p_local[i]
            mj.mj_applyFT(m, d, -f[3 * i:3 * i + 3], np.zeros(3), pt, b, self.qf)
        d.qfrc_applied[:] = self.qf
        mj.mj_forward(m, d)
        return d.qacc[self.dadr].copy()

    def contact_points(self, q):
        d = self.d
        d.qpos[self.qadr] = q
        self.mj.mj_kinematics(self.m, d)
        return np.stack([d.xpos[b] + d.xmat[b].reshape(3, 3) @ self.p_local[i] for i, b in enumerate(self.bodies)])


class _LagrangeAccel:
    """``q̈`` for a batch of states from HandKinematics' Lagrangian dynamics (CasADi, mapped)."""

    def __init__(self, pb):
        import casadi as ca

        self.pb = pb
        q, dq, tau, f = ca.SX.sym("q", NQ), ca.SX.sym("dq", NQ), ca.SX.sym("tau", NQ), ca.SX.sym("f", 9)
        acc, pts = [], []
        for i, fg in enumerate(pb.fingers):
            sl = slice(4 * i, 4 * i + 4)
            M = pb.kin.mass[fg](q[sl]) + (pb.armature - float(pb.desc.armature)) * ca.SX.eye(4)
            b = pb.kin.bias[fg](q[sl], dq[sl]) + pb.damping * dq[sl]
            J = pb.kin.jac_point[fg](q[sl], ca.DM(pb.p_local[i]))
            acc.append(ca.solve(M, tau[sl] - J.T @ f[3 * i:3 * i + 3] - b))
            pts.append(pb.kin.fk_point[fg](q[sl], ca.DM(pb.p_local[i])))
        from rich_ocp.core import codegen

        fns = codegen.compiled_functions([ca.Function("lagrange_acc", [q, dq, tau, f], [ca.vertcat(*acc)]),
                                          ca.Function("lagrange_pts", [q], [ca.vertcat(*pts)])], "ocp_lagrange_acc",
                                         flags=("-O0", "-fPIC", "-shared"))
        # compiled at -O0 (cached by its C text; the interpreted SX functions without a compiler):
        # the triangle's Lagrangian re-integration takes 2.6 s interpreted, 1.2 s compiled at -O0
        # (0.6 s to compile) and 0.7 s at -O2 (3.7 s to compile)
        self.f, self.fp = fns["lagrange_acc"], fns["lagrange_pts"]

    def batch(self, q, dq, tau, f):
        n = q.shape[0]
        return np.asarray(self.f.map(n)(q.T, dq.T, tau.T, f.T)).T

    def points(self, q):
        n = q.shape[0]
        return np.asarray(self.fp.map(n)(q.T)).T.reshape(n, 3, 3)


def reintegrate(tr: Transcription, sol, refine: int | None = None, engines=("mujoco", "lagrangian")) -> dict:
    """Fine RK4 re-integration of every knot interval (see the module docstring)."""
    pb = tr.pb
    refine = int(refine or pb.oc.refine)
    N, h = tr.N, tr.h
    ns = max(1, refine * tr.d)
    hs = h / ns
    # the dense trajectory at every RK4 time of every interval: t_k + hs * (0, 1/2, 1, ..., ns)
    s = np.arange(2 * ns + 1) * (hs / 2)
    tt = (tr.t[:-1, None] + s[None, :]).reshape(-1)
    dtr = dense_trajectory(tr, sol, t=np.concatenate([tt, tr.t]))
    nt = len(tt)
    TAU = dtr.tau[:nt].reshape(N, 2 * ns + 1, NQ)
    F = dtr.f[:nt].reshape(N, 2 * ns + 1, 9)
    CT = dtr.contacts[:nt].reshape(N, 2 * ns + 1, 3, 3)
    Qk, DQk = dtr.q[nt:], dtr.dq[nt:]
    out = {"refine": refine, "steps_per_interval": ns, "step_s": hs}
    for eng in engines:
        if eng == "mujoco":
            acc = _MujocoAccel(pb)
            dev = gq = gdq = 0.0
            for k in range(N):
                q, dq = Qk[k].copy(), DQk[k].copy()
                for m in range(ns):
                    i0 = 2 * m
                    a1 = acc(q, dq, TAU[k, i0], F[k, i0])
                    q2, dq2 = q + hs / 2 * dq, dq + hs / 2 * a1
                    a2 = acc(q2, dq2, TAU[k, i0 + 1], F[k, i0 + 1])
                    q3, dq3 = q + hs / 2 * dq2, dq + hs / 2 * a2
                    a3 = acc(q3, dq3, TAU[k, i0 + 1], F[k, i0 + 1])
                    q4, dq4 = q + hs * dq3, dq + hs * a3
                    a4 = acc(q4, dq4, TAU[k, i0 + 2], F[k, i0 + 2])
                    q = q + hs / 6 * (dq + 2 * dq2 + 2 * dq3 + dq4)
                    dq = dq + hs / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
                    dev = max(dev, float(np.linalg.norm(acc.contact_points(q) - CT[k, i0 + 2], axis=1).max()))
                gq = max(gq, float(np.abs(q - Qk[k + 1]).max()))
                gdq = max(gdq, float(np.abs(dq - DQk[k + 1]).max()))
        elif eng == "lagrangian":
            acc = _LagrangeAccel(pb)
            q, dq = Qk[:-1].copy(), DQk[:-1].copy()
            dev = 0.0
            for m in range(ns):
                i0 = 2 * m
                a1 = acc.batch(q, dq, TAU[:, i0], F[:, i0])
                q2, dq2 = q + hs / 2 * dq, dq + hs / 2 * a1
                a2 = acc.batch(q2, dq2, TAU[:, i0 + 1], F[:, i0 + 1])
                q3, dq3 = q + hs / 2 * dq2, dq + hs / 2 * a2
                a3 = acc.batch(q3, dq3, TAU[:, i0 + 1], F[:, i0 + 1])
                q4, dq4 = q + hs * dq3, dq + hs * a3
                a4 = acc.batch(q4, dq4, TAU[:, i0 + 2], F[:, i0 + 2])
                q = q + hs / 6 * (dq + 2 * dq2 + 2 * dq3 + dq4)
                dq = dq + hs / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
                dev = max(dev, float(np.linalg.norm(acc.points(q) - CT[:, i0 + 2], axis=2).max()))
            gq = float(np.abs(q - Qk[1:]).max())
            gdq = float(np.abs(dq - DQk[1:]).max())
        else:
            raise ValueError(f"reintegrate: engine {eng!r} is not one of ['mujoco', 'lagrangian']")
        out[eng] = {"max_contact_dev_m": dev, "gap_q_rad": gq, "gap_dq_rad_s": gdq}
    out["max_contact_dev_m"] = max(out[e]["max_contact_dev_m"] for e in engines)
    return out
