"""The optimal control problem's physics, independent of any transcription.

World frame = palm frame, SI units, every force ``f`` is the force applied **to the pen**
(docs/conventions.md, "Frames" and "Forces and signs"). The pen's motion is prescribed: its tip follows the plan and its pose is the
exact point-pivot pose map of :class:`rich_ocp.model.wrench.PoseMap`. The fingers (thumb, index,
middle; 4 joints each) carry it through three sticking contacts.

Pen path
    :class:`PenPath`: per knot interval the quintic Hermite polynomial through the plan's
    tip position, velocity and acceleration at the two knots (C² across knots, exact rest
    at the ends of the plan's dwells). Between knots it differs from the plan by the
    interpolation error, reported as ``max_tip_dev_from_plan_m``.

Contacts (sticking)
    The contacts ``c_i`` are points fixed in the pen frame (the grasp optimum's, else the
    registration's nominal contacts, at the registered pose). The fingertip's **material
    point** at ``c_i`` — a point fixed on the distal link, found from the start posture —
    stays on it: ``p_link,i(q_i) = c_i(t)`` (no relative motion of the two bodies' material
    points at the contact, MuJoCo's sticking contact; the fingertip sphere may pivot about
    the contact, a second-order rolling that the summary reports as the sphere centre's
    shift and the sphere's penetration of the pen surface).

Start posture
    The fingertip-sphere centres on the pen at the plan's first pose, the redundancy of each
    finger (4 joints, 3 task coordinates) resolved by minimum-norm Newton steps from the
    grasp stage's optimal posture (or the registration's nominal one), so the start is the
    grasp optimum's posture carried to the start pose. A joint that the steps carry past its
    limit is held at the limit and the other three solve the three equations (the quick
    config's logo starts 7 mrad past the thumb's third joint's limit otherwise).

Pen Newton–Euler (eqs. 1–4), at any time ``t``
    ``G_f f + G_r (−ξ x_o) + G_e f_e = w_obj``, ``w_obj = [M (a_o − g); I α + ω × I ω]``,
    ``f_e = down · (f_n n − (c_0/sqrt(‖v‖² + ε²) + c_v) v)`` (eq. 17). The pen's motion is
    known, so the equations are linear in ``(f, ξ, f_n)`` and are solved in closed form:
    ``f = f_0(t) + B(t) z``, ``z = (λ_1, λ_2, λ_3, ξ, f_n)``, ``f_0 = G_f^# b_0``,
    ``B = [N_f, G_f^# G_r x_o, −down G_f^# G_e n]`` (``N_f`` the closed-form internal-force
    basis of :func:`rich_ocp.core.rich.null_space`: smooth in ``t`` because it moves with the
    pen). The transcriptions optimise ``z``; Newton–Euler then holds at every time exactly
    (checked independently in :mod:`rich_ocp.ocp.verify`).

Fingers
    ``M(q) q̈ + C(q, q̇) q̇ + g(q) + D q̇ = τ − J_c(q)ᵀ f`` per finger, ``M`` with the hand
    mode's joint armature ``sim.hand.armature`` and damping ``D = sim.hand.damping``, gravity
    ``−paper.gravity · n``. Inverse dynamics by recursive Newton–Euler (:meth:`Problem.rnea`,
    tested against :class:`rich_ocp.model.hand.HandKinematics`' Lagrangian), ``J_cᵀ f`` as the
    moments of ``f``, applied at the material contact point, about the joint axes.

Friction
    In each contact's cylindrical frame (``rich.contact_frames``, ``C = [c_r, c_θ, c_z] =
    [−e_r; e_θ; e_z] f``), ``c_r,min ≤ c_r ≤ c_max`` (``c_r ≥ 0``) and, per
    ``friction.model``, the linearised pyramid ``|c_θ|, |c_z| ≤ μ_d c_r`` (default, as the
    LP's A.8) or the exact cone ``c_θ² + c_z² ≤ μ_d² c_r²``, with the design coefficient
    ``μ_d = ocp.mu_scale · friction.mu``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rich_ocp.model import kinematics
from rich_ocp.core.errors import UserError

__all__ = ["OCPError", "PenPath", "PenStates", "Problem", "build_problem", "quintic_hermite"]

NQ = 12


class OCPError(UserError):
    """The optimal control problem cannot be set up (bad input)."""


# --------------------------------------------------------------------------------------
# Pen path: quintic Hermite through the plan at the knots
# --------------------------------------------------------------------------------------
def quintic_hermite(s, h, p0, v0, a0, p1, v1, a1):
    """Position, velocity, acceleration of the quintic with the given end values on an
    interval of length ``h`` at the normalised times ``s`` in [0, 1] (arrays broadcast on a
    leading axis: ``s`` (n,), end values (n, 3))."""
    s = np.asarray(s, float)[:, None]
    s2, s3, s4, s5 = s * s, s ** 3, s ** 4, s ** 5
    hp = [1 - 10 * s3 + 15 * s4 - 6 * s5, s - 6 * s3 + 8 * s4 - 3 * s5,
          0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5, 10 * s3 - 15 * s4 + 6 * s5,
          -4 * s3 + 7 * s4 - 3 * s5, 0.5 * s3 - s4 + 0.5 * s5]
    dh = [-30 * s2 + 60 * s3 - 30 * s4, 1 - 18 * s2 + 32 * s3 - 15 * s4,
          s - 4.5 * s2 + 6 * s3 - 2.5 * s4, 30 * s2 - 60 * s3 + 30 * s4,
          -12 * s2 + 28 * s3 - 15 * s4, 1.5 * s2 - 4 * s3 + 2.5 * s4]
    ddh = [-60 * s + 180 * s2 - 120 * s3, -36 * s + 96 * s2 - 60 * s3,
           1 - 9 * s + 18 * s2 - 10 * s3, 60 * s - 180 * s2 + 120 * s3,
           -24 * s + 84 * s2 - 60 * s3, 3 * s - 12 * s2 + 10 * s3]
    coef = [p0, v0 * h, a0 * h * h, p1, v1 * h, a1 * h * h]
    p = sum(b * c for b, c in zip(hp, coef))
    v = sum(b * c for b, c in zip(dh, coef)) / h
    a = sum(b * c for b, c in zip(ddh, coef)) / (h * h)
    return p, v, a


class PenPath:
    """The pen tip's trajectory of the OCP: the plan's tip state at the knots ``t_k``
    (``plan.sample``), quintic Hermite in between; pen-down flags from the plan."""

    def __init__(self, plan, t_knots):
        self.plan = plan
        self.t = np.asarray(t_knots, float)
        self.P, self.V, self.A, _ = plan.sample(self.t)

    def interval(self, t):
        """Interval index and normalised time ``s`` in [0, 1] of the times ``t``."""
        t = np.clip(np.atleast_1d(np.asarray(t, float)), self.t[0], self.t[-1])
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2)
        h = self.t[k + 1] - self.t[k]
        return k, (t - self.t[k]) / h

    def eval(self, t):
        """``(p, v, a)`` (n, 3) at the times ``t``."""
        k, s = self.interval(t)
        h = (self.t[k + 1] - self.t[k])[:, None]
        return quintic_hermite(s, h, self.P[k], self.V[k], self.A[k], self.P[k + 1], self.V[k + 1], self.A[k + 1])

    def down(self, t):
        return np.asarray(self.plan.sample(np.atleast_1d(np.asarray(t, float)))[3], bool)


@dataclass
class PenStates:
    """The pen and the contact geometry at the times ``t`` (numpy, world frame): tip state,
    pose, COM motion, the contacts ``C`` with their velocities ``Cd`` and accelerations
    ``Cdd`` (the pen's material points) and the sphere centres ``S`` (n, 3, 3), contact frames
    ``ER, ETH, EZ`` (n, 3, 3), the palm direction ``x_o``, the object wrench ``w_obj`` (n, 6)
    and the closed-form Newton–Euler solution ``f = f0 + B z`` (``f0`` (n, 9), ``B`` (n, 9, 5))."""

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    down: np.ndarray
    R: np.ndarray
    p_o: np.ndarray
    v_o: np.ndarray
    a_o: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray
    x_o: np.ndarray
    C: np.ndarray
    Cd: np.ndarray
    Cdd: np.ndarray
    S: np.ndarray
    ER: np.ndarray
    ETH: np.ndarray
    EZ: np.ndarray
    w_obj: np.ndarray
    f0: np.ndarray
    B: np.ndarray

    def forces(self, z):
        """Fingertip forces (n, 9) for ``z`` (n, 5)."""
        return self.f0 + np.einsum("nij,nj->ni", self.B, np.asarray(z, float))


# --------------------------------------------------------------------------------------
# Problem
# --------------------------------------------------------------------------------------
class Problem:
    """The model: hand, pen, contacts, start posture, and CasADi SX functions of the finger
    dynamics and the contact geometry. ``oc`` is the config's ``ocp`` block."""

    def __init__(self, cfg, desc, reg, plan, contacts, q_grasp):
        from rich_ocp.core import rich
        from rich_ocp.model import wrench
        from rich_ocp.model.hand import HandKinematics

        from rich_ocp.ocp.declaration import COST_TERMS

        self.cfg, self.oc = cfg, cfg.ocp
        self.cost_terms = COST_TERMS       # the cost integrand's terms (rich_ocp.ocp.declaration)
        self.desc, self.reg, self.plan = desc, reg, plan
        self.fingers = tuple(reg.fingers)
        self.joint_names = [n for f in self.fingers for n in desc.finger(f).joint_names]
        self.mu, self.c_max = float(cfg.friction.mu), float(cfg.friction.c_max)
        self.mu_d = self.mu * float(self.oc.mu_scale)
        self.c_r_min = float(self.oc.c_r_min)
        self.friction_model = cfg.friction.model
        n = np.array(reg.paper_normal, float)
        self.n = n / np.linalg.norm(n)
        self.g_vec = -float(cfg.paper.gravity) * self.n
        self.c0, self.cv, self.eps_v = float(cfg.paper.c0), float(cfg.paper.cv), float(cfg.paper.eps_v)
        self.fn_min, self.fn_max = float(cfg.paper.normal_force), float(self.oc.fn_max)
        if self.fn_max < self.fn_min:
            raise OCPError(f"ocp.fn_max = {self.fn_max:g} N is below paper.normal_force = {self.fn_min:g} N")
        self.armature, self.damping = float(cfg.sim.hand.armature), float(cfg.sim.hand.damping)
        self.tau_max = float(desc.torque_limit)
        self.r_tip = float(desc.tip_radius)
        self.kin = HandKinematics(desc, self.g_vec)
        self.chains = [self.kin.chain[f] for f in self.fingers]
        self.pen = wrench.PenModel.from_registration(reg)
        self.pm = wrench.PoseMap(self.pen, wrench.Pivot.from_registration(reg, "point"), "exact")
        self.p_r = np.array(reg.p_r, float)
        self.q_grasp = np.asarray(q_grasp, float).reshape(3, 4)
        lim = np.vstack([desc.finger(f).limits for f in self.fingers])
        self.q_lo, self.q_hi = lim[:, 0], lim[:, 1]
        R0 = np.asarray(self.pen.R0, float)
        com = np.array(reg.pen_com, float)
        contacts = np.asarray(contacts, float).reshape(3, 3)
        e_r, _, _ = rich.contact_frames(contacts, com, R0[:, 2])
        self.c_body = (contacts - com) @ R0           # contacts in the pen (body) frame
        self.er_body = e_r @ R0
        self.s_body = self.c_body + self.r_tip * self.er_body   # sphere centres, pen frame
        self._build_pose_fun()
        self.q_start = self._start_posture()
        self.p_local = self._weld_points(self.q_start)
        self._build_dynamics()

    # ---- pen
    def _build_pose_fun(self) -> None:
        import casadi as ca

        p, v, a = ca.SX.sym("p", 3), ca.SX.sym("v", 3), ca.SX.sym("a", 3)
        R, po, vo, ao, om, al = self.pm.symbolic(p, v, a)
        self._f_pose = ca.Function("pen_motion", [p, v, a], [ca.vertcat(ca.reshape(R, 9, 1), po, vo, ao, om, al)])

    def pen_states(self, t, path: PenPath) -> PenStates:
        """:class:`PenStates` at the times ``t`` on ``path``."""
        from rich_ocp.core import rich

        t = np.atleast_1d(np.asarray(t, float))
        p, v, a = path.eval(t)
        down = path.down(t)
        dn = down.astype(float)
        n_t = len(t)
        out = np.asarray(self._f_pose.map(n_t)(p.T, v.T, a.T)).T           # (n, 24)
        R = out[:, :9].reshape(n_t, 3, 3).transpose(0, 2, 1)                # column-major vec(R)
        p_o, v_o, a_o, om, al = (out[:, 9 + 3 * i:12 + 3 * i] for i in range(5))
        z = R[:, :, 2]
        x_o = rich.object_frame(z, p_o, self.p_r)[0]
        C = p_o[:, None, :] + np.einsum("nij,kj->nki", R, self.c_body)
        S = p_o[:, None, :] + np.einsum("nij,kj->nki", R, self.s_body)
        r = C - p_o[:, None, :]
        Cd = v_o[:, None, :] + np.cross(om[:, None, :], r)
        Cdd = (a_o[:, None, :] + np.cross(al[:, None, :], r)
               + np.cross(om[:, None, :], np.cross(om[:, None, :], r)))
        ER, ETH, EZ = rich.contact_frames(C, p_o, z)
        Ib = np.asarray(self.pen.inertia, float)
        Iw = np.einsum("nij,j,nkj->nik", R, Ib, R)
        Iom = np.einsum("nij,nj->ni", Iw, om)
        w_obj = np.concatenate([self.pen.mass * (a_o - self.g_vec),
                                np.einsum("nij,nj->ni", Iw, al) + np.cross(om, Iom)], axis=1)
        gam = dn * (self.c0 / np.sqrt(np.sum(v * v, axis=1) + self.eps_v ** 2) + self.cv)
        Ge_v = np.concatenate([v, np.cross(p - p_o, v)], axis=1)
        b0 = w_obj + gam[:, None] * Ge_v
        b_xi = np.concatenate([x_o, np.cross(self.p_r - p_o, x_o)], axis=1)
        Ge_n = np.concatenate([np.broadcast_to(self.n, p.shape), np.cross(p - p_o, self.n)], axis=1)
        b_fn = -dn[:, None] * Ge_n
        Gp = rich.pinv_grasp(C, p_o)                                          # (n, 9, 6)
        Nf = rich.null_space(C)                                               # (n, 9, 3)
        f0 = np.einsum("nij,nj->ni", Gp, b0)
        B = np.concatenate([Nf, np.einsum("nij,nj->ni", Gp, b_xi)[:, :, None],
                            np.einsum("nij,nj->ni", Gp, b_fn)[:, :, None]], axis=2)
        return PenStates(t, p, v, a, down, R, p_o, v_o, a_o, om, al, x_o, C, Cd, Cdd, S, ER, ETH, EZ, w_obj, f0, B)

    def pose0(self, path: PenPath):
        """Pen states at the plan's first point (for the start posture)."""
        return self.pen_states(np.array([path.t[0]]), path)

    # ---- start posture and weld points
    def _start_posture(self) -> np.ndarray:
        from rich_ocp.model.hand import fk_tip_batch, jac_tip_np

        p0, v0, a0, _ = self.plan.sample(np.array([self.plan.t[0]]))
        out = np.asarray(self._f_pose(p0[0], np.zeros(3), np.zeros(3))).ravel()
        R = out[:9].reshape(3, 3, order="F")
        S = out[9:12] + self.s_body @ R.T
        q = self.q_grasp.copy()
        lo, hi = self.q_lo.reshape(3, 4), self.q_hi.reshape(3, 4)
        worst = 0.0
        for i, f in enumerate(self.fingers):
            qi = q[i].copy()
            free = np.ones(4, bool)
            for _ in range(100):
                e = S[i] - fk_tip_batch(self.desc, f, qi[None])[0]
                if np.linalg.norm(e) < 1e-13:
                    break
                J = jac_tip_np(self.desc, f, qi)[:, free]
                dq = np.zeros(4)
                dq[free] = J.T @ np.linalg.solve(J @ J.T, e)     # minimum-norm Newton step
                qi = qi + dq
                # a joint past its limit stays at the limit; the others (3 for 3 equations) carry on
                out = (qi < lo[i]) | (qi > hi[i])
                if out.any() and free.sum() - out.sum() >= 3:
                    qi = np.clip(qi, lo[i], hi[i])
                    free &= ~out
            worst = max(worst, float(np.linalg.norm(S[i] - fk_tip_batch(self.desc, f, qi[None])[0])))
            q[i] = qi
        q = q.reshape(-1)
        if worst > 1e-9:
            raise OCPError(f"the path's start pose is out of reach of the grasp: fingertip residual "
                           f"{worst * 1e3:.3g} mm")
        bad = np.flatnonzero((q < self.q_lo - 1e-9) | (q > self.q_hi + 1e-9))
        if len(bad):
            j = bad[0]
            raise OCPError(f"the start posture violates the joint limits ({self.joint_names[j]} = {q[j]:.3f} rad, "
                           f"limits [{self.q_lo[j]:.3f}, {self.q_hi[j]:.3f}]): the path starts too far from the grasp")
        return q

    def _weld_points(self, q) -> np.ndarray:
        """The contacts at the start, in each distal link's frame (3, 3)."""
        p0, _, _, _ = self.plan.sample(np.array([self.plan.t[0]]))
        out = np.asarray(self._f_pose(p0[0], np.zeros(3), np.zeros(3))).ravel()
        R = out[:9].reshape(3, 3, order="F")
        C = out[9:12] + self.c_body @ R.T
        pl = np.zeros((3, 3))
        for i in range(len(self.fingers)):
            R4, o4 = kinematics.frames(kinematics.NUMPY, self.chains[i], q.reshape(3, 4)[i]).distal
            pl[i] = R4[0].T @ (C[i] - o4[0])
        return pl

    # ---- finger dynamics (SX, rich_ocp.model.kinematics)
    def _frames(self, i: int, q) -> kinematics.Frames:
        """Body frames of finger ``i`` at ``q`` (SX)."""
        return kinematics.frames(kinematics.CASADI, self.chains[i], q)

    def rnea(self, ca, i: int, q, dq, ddq):
        """``M(q) q̈ + C(q, q̇) q̇ + g(q)`` of finger ``i`` by recursive Newton–Euler
        (:func:`rich_ocp.model.kinematics.rnea`, world frame, SX; gravity as a base acceleration
        ``−g``). ``M`` here is the links' own (no armature)."""
        return kinematics.rnea(kinematics.CASADI, self.chains[i], self._frames(i, q), dq, ddq, ca.SX(-self.g_vec))

    def finger_node(self, ca, i: int, r: int, q, dqr, ddqr, f, Cd, Cdd):
        """Finger ``i`` at one node with sticking resolved through its redundant joint ``r``:
        from ``q`` (4), the redundant joint's velocity and acceleration and the contact's
        velocity ``Cd`` and acceleration ``Cdd`` (the pen's material point), one kinematic
        pass gives the material contact point ``c``, its Jacobian ``J`` (3x4), the other
        joints' velocities and accelerations (``J_a q̇_a = Ċ − J_r q̇_r``, ``J_a q̈_a = C̈ − J̇q̇
        − J_r q̈_r``), the inverse-dynamics torque ``τ`` (RNEA, armature, damping, ``+ Jᵀ f``)
        and the fingertip-sphere centre. Returns a dict of SX."""
        K = kinematics
        a_idx = [m for m in range(4) if m != r]
        fr = self._frames(i, q)
        c = K.point(K.CASADI, fr, self.p_local[i])
        tip = K.point(K.CASADI, fr, self.chains[i].tip_local)
        J = K.point_jacobian(K.CASADI, fr, c)
        Ja, Jr = J[:, a_idx], J[:, r]
        dqa = ca.solve(Ja, Cd - Jr * dqr)
        dq = [None] * 4
        dq[r] = dqr
        for m, jj in enumerate(a_idx):
            dq[jj] = dqa[m]

        a0 = K.jdot_qdot(K.CASADI, fr, dq, c)
        ddqa = ca.solve(Ja, Cdd - a0 - Jr * ddqr)
        ddq = [None] * 4
        ddq[r] = ddqr
        for m, jj in enumerate(a_idx):
            ddq[jj] = ddqa[m]
        rnea = K.rnea(K.CASADI, self.chains[i], fr, dq, ddq, ca.SX(-self.g_vec))
        dq, ddq = ca.vertcat(*dq), ca.vertcat(*ddq)
        tau = rnea + self.armature * ddq + self.damping * dq + J.T @ f
        return {"c": c, "J": J, "dq": dq, "ddq": ddq, "tau": tau, "tip": tip}

    def finger_fd(self, ca, i: int, q, dq, un, f, C, Cd, Cdd, beta: float):
        """Forward dynamics of finger ``i`` keeping its material contact on the pen (full
        coordinates, for multiple shooting): ``q̈ = q̈_p + α n`` with the minimum-norm
        ``q̈_p = J⁺ (C̈ − J̇q̇ − 2β (J q̇ − Ċ) − β² (c − C))`` (Baumgarte) and ``α`` from the
        dynamics along the null direction ``n`` of ``J``, ``nᵀ (M q̈ + b + J_cᵀ f) = u_n``; the
        torque ``τ = M q̈ + b + J_cᵀ f`` (``b`` = Coriolis, gravity, damping). ``M v`` by
        inertia-only RNEA passes (plus the armature); returns ``(q̈, τ)``."""
        K = kinematics
        chain = self.chains[i]
        fr = self._frames(i, q)
        c = K.point(K.CASADI, fr, self.p_local[i])
        J = K.point_jacobian(K.CASADI, fr, c)
        a0 = K.jdot_qdot(K.CASADI, fr, dq, c)
        a_des = Cdd - 2 * beta * (J @ dq - Cd) - beta ** 2 * (c - C)
        qp = J.T @ ca.solve(J @ J.T, a_des - a0)
        mins = []
        for k in range(4):
            cols = [m for m in range(4) if m != k]
            mins.append((-1) ** k * ca.det(J[:, cols]))
        nv = ca.vertcat(*mins)
        nv = nv / ca.norm_2(nv)
        zero = ca.SX.zeros(3)
        Mqp = K.rnea(K.CASADI, chain, fr, None, qp, zero) + self.armature * qp
        Mn = K.rnea(K.CASADI, chain, fr, None, nv, zero) + self.armature * nv
        b = K.rnea(K.CASADI, chain, fr, dq, ca.SX.zeros(4), ca.SX(-self.g_vec)) + self.damping * dq
        JTf = J.T @ f
        alpha = (un - ca.dot(nv, Mqp + b + JTf)) / ca.dot(nv, Mn)
        ddq = qp + alpha * nv
        tau = Mqp + alpha * Mn + b + JTf
        return ddq, tau

    def _finger_terms(self, ca, i: int, q, dq, ddq, f):
        """Finger ``i``: inverse-dynamics torque (with armature, damping and ``J_cᵀ f``), the
        material contact point, and ``J_cᵀ`` (4x3) there."""
        K = kinematics
        fr = self._frames(i, q)
        tau = K.rnea(K.CASADI, self.chains[i], fr, dq, ddq, ca.SX(-self.g_vec))
        c = K.point(K.CASADI, fr, self.p_local[i])
        JT = K.point_jacobian(K.CASADI, fr, c).T
        tau = tau + self.armature * ddq + self.damping * dq + JT @ f
        return tau, c, JT, fr.R[-1]

    def _build_dynamics(self) -> None:
        import casadi as ca

        q, dq, ddq = (ca.SX.sym(n, NQ) for n in ("q", "dq", "ddq"))
        f = ca.SX.sym("f", 9)
        taus, cs, nulls, rots, bias, JTs, Ms = [], [], [], [], [], [], []
        for i, fg in enumerate(self.fingers):
            sl = slice(4 * i, 4 * i + 4)
            tau, c, JT, R4 = self._finger_terms(ca, i, q[sl], dq[sl], ddq[sl], f[3 * i:3 * i + 3])
            taus.append(tau)
            cs.append(c)
            rots.append(ca.reshape(R4, 9, 1))
            J = JT.T
            # null vector of the 3x4 contact Jacobian: signed 3x3 minors, normalised
            mins = []
            for k in range(4):
                cols = [m for m in range(4) if m != k]
                mins.append((-1) ** k * ca.det(J[:, cols]))
            nv = ca.vertcat(*mins)
            nulls.append(nv / ca.norm_2(nv))
            b0 = self.rnea(ca, i, q[sl], dq[sl], ca.SX.zeros(4))
            bias.append(b0 + self.damping * dq[sl])
            JTs.append(JT)
            Ms.append(self.kin.mass[fg](q[sl]) + (self.armature - float(self.desc.armature)) * ca.SX.eye(4))
        self.f_id = ca.Function("inv_dyn", [q, dq, ddq, f], [ca.vertcat(*taus)], ["q", "dq", "ddq", "f"], ["tau"])
        self.f_contacts = ca.Function("contacts", [q], [ca.vertcat(*cs)], ["q"], ["c"])
        self.f_null = ca.Function("null_dirs", [q], [ca.vertcat(*nulls)], ["q"], ["n"])
        self.f_rot4 = ca.Function("rot_distal", [q], [ca.vertcat(*rots)], ["q"], ["R4"])
        tau = ca.SX.sym("tau", NQ)
        ddq_fd = []
        for i in range(3):
            sl = slice(4 * i, 4 * i + 4)
            rhs = tau[sl] - JTs[i] @ f[3 * i:3 * i + 3] - bias[i]
            ddq_fd.append(ca.solve(Ms[i], rhs))
        self.f_fd = ca.Function("fwd_dyn", [q, dq, tau, f], [ca.cse(ca.vertcat(*ddq_fd))],
                                ["q", "dq", "tau", "f"], ["ddq"])
        self.f_mass = ca.Function("mass", [q], [ca.diagcat(*Ms)], ["q"], ["M"])
        # per finger: the material contact point, its Jacobian and J̇ q̇, bias (C q̇ + g + D q̇)
        # and mass matrix (with the armature)
        self.f_point, self.f_bias, self.f_M = [], [], []
        for i, fg in enumerate(self.fingers):
            qi, dqi = ca.SX.sym("q", 4), ca.SX.sym("dq", 4)
            c = kinematics.point(kinematics.CASADI, self._frames(i, qi), self.p_local[i])
            J = ca.jacobian(c, qi)
            a0 = ca.jtimes(J @ dqi, qi, dqi)
            self.f_point.append(ca.Function(f"point_{fg}", [qi, dqi], [c, J, a0], ["q", "dq"], ["c", "J", "Jd_dq"]))
            b0 = self.rnea(ca, i, qi, dqi, ca.SX.zeros(4))
            self.f_bias.append(ca.Function(f"bias_{fg}", [qi, dqi], [b0 + self.damping * dqi]))
            self.f_M.append(ca.Function(f"M_{fg}", [qi], [self.kin.mass[fg](qi)
                                                          + (self.armature - float(self.desc.armature)) * ca.SX.eye(4)]))

    # ---- numpy helpers on the symbolic functions
    def track(self, C_traj, q0=None, iters: int = 4) -> np.ndarray:
        """Joint angles (n, 12) whose material contact points follow ``C_traj`` (n, 3, 3),
        minimum-norm Newton steps from the previous sample (from ``q0``, default the start
        posture): the IK part of the initial guess."""
        K = kinematics
        C_traj = np.asarray(C_traj, float)
        q = (self.q_start if q0 is None else np.asarray(q0, float)).reshape(3, 4).copy()
        out = np.zeros((len(C_traj), NQ))
        worst = 0.0
        for k in range(len(C_traj)):
            for i, chain in enumerate(self.chains):
                for _ in range(iters):
                    fr = K.frames(K.NUMPY, chain, q[i])
                    c = K.point(K.NUMPY, fr, self.p_local[i])[0]
                    e = C_traj[k, i] - c
                    if np.linalg.norm(e) < 1e-12:
                        break
                    J = K.point_jacobian(K.NUMPY, fr, c)[0]
                    q[i] = q[i] + J.T @ np.linalg.solve(J @ J.T, e)
                c = K.point(K.NUMPY, K.frames(K.NUMPY, chain, q[i]), self.p_local[i])[0]
                worst = max(worst, float(np.linalg.norm(C_traj[k, i] - c)))
            out[k] = q.reshape(-1)
        if worst > 1e-5:
            raise OCPError(f"the path is out of reach of the grasp: contact-tracking residual {worst * 1e3:.2f} mm "
                           "(path outside the fingers' workspace)")
        return out


def redundant_joints(pb: Problem, Q) -> tuple[np.ndarray, np.ndarray]:
    """Per finger the joint (0..3) used as the redundant coordinate: the one whose removal
    leaves the best-conditioned 3x3 contact Jacobian of the other three joints along the
    joint trajectory ``Q`` (n, 12) (worst case over the samples). Returns the indices and
    those worst smallest singular values [m/rad]."""
    K = kinematics
    Q = np.atleast_2d(np.asarray(Q, float))
    red = np.zeros(3, int)
    smin = np.zeros(3)
    for i, chain in enumerate(pb.chains):
        fr = K.frames(K.NUMPY, chain, Q[:, 4 * i:4 * i + 4])
        J = K.point_jacobian(K.NUMPY, fr, K.point(K.NUMPY, fr, pb.p_local[i]))      # (n, 3, 4)
        best = (-1.0, 0)
        for r in range(4):
            cols = [m for m in range(4) if m != r]
            s = np.linalg.svd(J[:, :, cols], compute_uv=False)[:, -1].min()
            if s > best[0]:
                best = (float(s), r)
        smin[i], red[i] = best
    return red, smin


def build_problem(cfg, reg, plan, contacts, q_grasp, desc=None) -> Problem:
    """:class:`Problem` from a :class:`rich_ocp.config.Config` (blocks ``hand``, ``paper``,
    ``friction``, ``sim``, ``ocp``), a :class:`rich_ocp.model.registration.Registration`, the
    path's plan and the grasp's contacts (3, 3) and posture (3, 4); ``desc`` default the
    config's hand description (:func:`rich_ocp.model.hand.hand_description`)."""
    from rich_ocp.model.hand import hand_description

    if desc is None:
        desc_path = Path(cfg.hand.description)
        if not desc_path.exists():
            raise OCPError(f"hand.description = {desc_path} does not exist")
        desc = hand_description(cfg)
    return Problem(cfg, desc, reg, plan, contacts, q_grasp)
