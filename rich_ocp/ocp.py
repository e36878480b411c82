"""CasADi trajectory optimisation of the writing hand with finger and pen dynamics (issue 5).

The paper's future work: compute the grasping forces with the dynamics of the fingers and of
the pen instead of the per-step quasi-static LP. Written in three layers: **problem**
(:class:`Problem`: the model as CasADi SX functions) → **transcription**
(:func:`transcribe`: multiple shooting into one NLP) → **solver** (:func:`solve`: IPOPT with
the exact sparse Hessian). Verification (:func:`verify`, :func:`reintegrate`), the MuJoCo
replay (:func:`replay`) and the stage's outputs (:func:`run`) sit on top. World frame = palm
frame, SI units, every force ``f`` is the force applied **to the pen**.

Model (the paper's kinematic assumption made dynamic)
-----------------------------------------------------
**Pen: reduced coordinates through the pose map.** The pen's pose is the exact function of
its tip position ``p_e`` given by :class:`rich_ocp.wrench.PoseMap` with the point pivot
(NOTES.md): the axis passes through the fixed point ``a = axis_point_r``, the orientation is
the minimal rotation of the registered one (no spin about the axis); COM position and
velocity, ``a_o``, ``ω``, ``α`` are its exact derivatives in ``(p_e, ṗ_e, p̈_e)`` (CasADi AD).
The pen's states are ``p_e`` and ``ṗ_e``; its control is ``p̈_e``. (A free 6-DOF pen with a
quaternion was tried first: its axial inertia, 2.5e-7 kg m², turns force errors into huge
spin accelerations and IPOPT struggles; this reduced model is well conditioned.)

The pen's six Newton–Euler equations are **equality constraints** at every knot where
controls act (``k = 0..N-1``; eqs. 1–4):
``[M (a_o − g); I α + ω × I ω] = Σ_i G_i f_i + G_r (−ξ x_o) + G_e f_e``, with the world
inertia ``I = R I_body Rᵀ`` (uniform cylinder), gravity ``g = −paper.gravity · n``, the
palm reaction ``−ξ x_o`` at the fixed ``p_r`` (``x_o`` the unit vector from the axis towards
``p_r``, perpendicular to it), and the paper force at the tip, while the pen is down,
``f_e = f_n n − (c_0/sqrt(‖v‖² + ε²) + c_v) v`` (eq. 17 regularised), ``f_e = 0`` while up.
So the fingers must supply exactly what the pose map requires — including the moments that
keep the axis on the pivot and prevent spin — as the paper's ``w_d`` does.

Contacts ``c_i`` are points fixed in the pen frame (the grasp optimum's contacts, else the
registration's nominal ones, at the registered pose); the fingertip-sphere centres
``s_i = c_i + r_tip e_r,i`` are fixed in the pen frame too (sticking, no rolling).

**Fingers** (thumb, index, middle, 4 joints each): ``M(q) q̈ + C(q, q̇) q̇ + g(q) + D q̇ =
τ − J_c(q)ᵀ f`` per finger from :class:`rich_ocp.hand.HandKinematics` (gravity
``−paper.gravity · n``), with the hand-mode simulation's joint armature (added to ``M``) and
damping ``D`` (``sim.hand.armature``, ``sim.hand.damping``, default 1e-3 kg m² and
0.01 N m s/rad), so the MuJoCo replay integrates the same dynamics. ``J_c`` is the
translational Jacobian of the distal link's material point at the contact ``c_i`` (on the
fingertip sphere's surface, where MuJoCo applies the contact force), i.e. the fingertip-centre
Jacobian plus the moment of ``f`` about the sphere centre. Holonomic sticking at every knot:
``fk_tip(q_k) = s_i(p_e(t_k))`` (position level only).

Controls and algebraic variables per interval (piecewise constant): ``τ`` (12, within
``±torque_limit``), ``f`` (9), ``ξ ≥ 0``, ``f_n`` (in ``[paper.normal_force, ocp.fn_max]``
while the pen is down — writing needs ink pressure, and the LP uses ``paper.normal_force`` —,
0 while up), the tip acceleration at the interval's start ``p̈_e`` and its rate (jerk)
``j_e`` (3 + 3). The pen's acceleration is piecewise **linear** (not constant) because the
tip's position *and* velocity are prescribed at every knot (``p_e(t_k) = p_des(t_k)``,
``ṗ_e(t_k) = v_des(t_k)``): six conditions per interval need ``(p̈_e, j_e)``; the pen's
integration over an interval (a cubic) is exact. Joint limits on ``q``. Friction: exact
cones in each contact's cylindrical frame (``rich.contact_frames``, ``C = [c_r, c_θ, c_z] =
[−e_r; e_θ; e_z] f``): ``sqrt(c_θ² + c_z² + ε_c²) ≤ μ_d c_r`` (``ε_c`` = ``ocp.cone_eps``, an
inner approximation), ``c_r,min ≤ c_r ≤ c_max``, with the design friction coefficient
``μ_d = ocp.mu_scale · friction.mu`` (default 0.5 μ): minimising force otherwise puts every
contact exactly on its cone's boundary, and the MuJoCo replay then slips.

Cost: ``Σ_k h (w_tau ‖τ_k‖² + w_force ‖f_k‖² + w_dq ‖q̇_k‖²) + w_dtau Σ_k ‖τ_{k+1} − τ_k‖²``
(the last two small regularisations: each finger has one redundant joint).

Transcription and solver
------------------------
Multiple shooting: one SX function per interval (finger ODE by RK4 with ``rk4_steps``
substeps, ``τ``, ``f`` constant, the pen's cubic evaluated at each stage; exact pen
integration; the Newton–Euler, sticking and cone rows), ``map``-ped over the N intervals in
an MX graph, ``nlpsol('ipopt')`` with the exact Hessian (``ocp.hessian: limited-memory`` as
an option). Direct collocation is not implemented (``ocp.transcription`` allows only
``multiple_shooting``). Scaling: torques are optimised as ``τ / 0.1 N m``; the Newton–Euler
moment rows are divided by ``L_m = 0.05 m`` (N), sticking rows by ``L_s = 0.01 m``, the pen
rows by ``h²/2`` and ``h`` (accelerations); the objective by its initial-guess scale.
Initial guess: IK along the path (warm-started ``hand.ik_tip``), joint velocities by finite
differences; forces and ``ξ`` from the RICH-LP run's CSV sampled at the knot times
(``ocp.guess: lp_run``, default) or from :class:`rich_ocp.rich.ForceLP` with RICH per knot
(``ik_lp``, and the logged fallback when the run is missing or does not cover the knots;
``summary.json`` ``guess.source`` says which); ``τ = J_cᵀ f + g``.

Verification: the transcription's defects and constraint violations at the solution
(``g(x*)`` against its bounds, unscaled, and ``x*`` against its bounds), then a fine
re-integration of every interval (numpy RK4 with ``refine`` × the substeps, ``M``, bias and
``J_c`` evaluated by CasADi) from its start state with the optimal ``τ``, ``f``: the gap to
the next knot in rad, rad/s and m.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rich_ocp.errors import UserError

log = logging.getLogger(__name__)

__all__ = [
    "OCPError",
    "OCPSettings",
    "Problem",
    "NLP",
    "OCPResult",
    "build_problem",
    "transcribe",
    "solve",
    "verify",
    "reintegrate",
    "replay",
    "replay_table",
    "run",
    "solution_columns",
]

NQ = 12
NX = 30              # q (12), dq (12), p_e (3), v_e (3)
NU = 29              # tau_hat (12), f (9), xi, fn, a (3), j (3)
IQ, IDQ, IP, IV = slice(0, 12), slice(12, 24), slice(24, 27), slice(27, 30)
UT, UF, UXI, UFN, UA, UJ = slice(0, 12), slice(12, 21), 21, 22, slice(23, 26), slice(26, 29)
NUV = 23             # decision variables per interval: tau_hat, f, xi, fn
TAU_SCALE = 0.1      # N m: torques are optimised as tau / TAU_SCALE
L_MOMENT = 0.05      # m: Newton-Euler moment rows are divided by this length
L_STICK = 0.01       # m: sticking rows are divided by this length
SUCCESS = ("Solve_Succeeded",)


class OCPError(UserError):
    """The optimal control problem cannot be set up (bad input)."""


@dataclass(frozen=True)
class OCPSettings:
    """Numerical settings of one solve (the config's ``ocp`` block)."""

    transcription: str = "multiple_shooting"
    n_intervals: int = 20
    rk4_steps: int = 6
    w_tau: float = 1.0
    w_force: float = 0.01
    w_dtau: float = 1e-4
    w_dq: float = 1e-4
    hessian: str = "exact"
    max_iter: int = 500
    tol: float = 1e-8
    constr_viol_tol: float = 1e-9
    mu_scale: float = 0.5
    c_r_min: float = 0.0
    cone_eps: float = 1e-4
    fn_max: float = 5.0
    refine: int = 10
    guess: str = "lp_run"
    print_level: int = 0

    @classmethod
    def from_config(cls, oc) -> OCPSettings:
        from dataclasses import fields

        return cls(**{f.name: getattr(oc, f.name) for f in fields(cls) if hasattr(oc, f.name)})


# --------------------------------------------------------------------------------------
# Problem
# --------------------------------------------------------------------------------------
class Problem:
    """The model: pen pose map, Newton–Euler residual, finger ODE, contact geometry, as
    CasADi SX functions, plus the path sampled at the knots."""

    def __init__(self, desc, reg: dict, contacts, q_grasp, plan, *, mu: float, c_max: float,
                 gravity: float, paper_normal, c0: float, cv: float, eps_v: float, fn_min: float,
                 armature: float, damping: float, settings: OCPSettings):
        import casadi as ca

        from rich_ocp import rich as R_
        from rich_ocp import wrench as W
        from rich_ocp.hand import HandKinematics

        self.desc, self.reg, self.plan, self.s = desc, reg, plan, settings
        self.fingers = tuple(reg.fingers)
        self.joint_names = [n for f in self.fingers for n in desc.finger(f).joint_names]
        self.mu, self.c_max = float(mu), float(c_max)
        n = np.asarray(paper_normal, float)
        self.n = n / np.linalg.norm(n)
        self.g_vec = -float(gravity) * self.n
        self.c0, self.cv, self.eps_v, self.fn_min = float(c0), float(cv), float(eps_v), float(fn_min)
        self.armature, self.damping = float(armature), float(damping)
        self.tau_max = float(desc.torque_limit)
        self.r_tip = float(desc.tip_radius)
        self.kin = HandKinematics(desc, self.g_vec)
        self.pen = W.PenModel.from_registration(reg)
        self.pm = W.PoseMap(self.pen, W.Pivot.from_registration(reg, "point"), "exact")
        self.p_r = np.asarray(reg.p_r, float)
        self.q_grasp = np.asarray(q_grasp, float).reshape(3, 4)
        lim = np.vstack([desc.finger(f).limits for f in self.fingers])
        self.q_lo, self.q_hi = lim[:, 0], lim[:, 1]
        # contacts and sphere centres in the pen (body) frame, from the registered pose
        R0 = np.asarray(self.pen.R0, float)
        com = np.asarray(reg.pen_com, float)
        contacts = np.asarray(contacts, float).reshape(3, 3)
        e_r, _, _ = R_.contact_frames(contacts, com, R0[:, 2])
        self.c_body = (contacts - com) @ R0
        self.er_body = e_r @ R0
        self.s_body = self.c_body + self.r_tip * self.er_body
        self._build(ca)

    # ---- symbolic pieces
    def pose(self, ca, p):
        z3 = ca.SX.zeros(3)
        R, po, *_ = self.pm.symbolic(p, z3, z3)
        return R, po

    def _build(self, ca) -> None:
        p, v, a = ca.SX.sym("p", 3), ca.SX.sym("v", 3), ca.SX.sym("a", 3)
        f = ca.SX.sym("f", 9)
        xi, fn, down = ca.SX.sym("xi"), ca.SX.sym("fn"), ca.SX.sym("down")
        R, po, vo, ao, om, al = self.pm.symbolic(p, v, a)
        z = R[:, 2]
        Ib = ca.diag(ca.DM(np.asarray(self.pen.inertia, float)))
        Iw = R @ Ib @ R.T
        m = self.pen.mass
        w_obj = ca.vertcat(m * (ao - ca.DM(self.g_vec)), Iw @ al + ca.cross(om, Iw @ om))
        C = [po + R @ ca.DM(self.c_body[i]) for i in range(3)]
        S = [po + R @ ca.DM(self.s_body[i]) for i in range(3)]
        ER = [R @ ca.DM(self.er_body[i]) for i in range(3)]
        sv = ca.sqrt(ca.dot(v, v) + self.eps_v ** 2)
        f_e = down * (fn * ca.DM(self.n) - (self.c0 / sv + self.cv) * v)
        pr = ca.DM(self.p_r)
        d = pr - po
        dperp = d - ca.dot(d, z) * z
        x_o = dperp / ca.sqrt(ca.dot(dperp, dperp))
        f_r = -xi * x_o
        F = f_r + f_e
        Mo = ca.cross(pr - po, f_r) + ca.cross(p - po, f_e)
        for i in range(3):
            fi = f[3 * i:3 * i + 3]
            F = F + fi
            Mo = Mo + ca.cross(C[i] - po, fi)
        res = w_obj - ca.vertcat(F, Mo)
        # ne: unscaled Newton-Euler residual [N; N m]; wd: the desired wrench w_obj - G_e f_e
        self.f_ne = ca.Function("ne", [p, v, a, f, xi, fn, down], [res])
        wd = w_obj - ca.vertcat(f_e, ca.cross(p - po, f_e))
        self.f_geom = ca.Function("geom", [p, v, a, fn, down],
                                  [ca.reshape(R, 9, 1), po, ca.horzcat(*C).T, ca.horzcat(*S).T,
                                   ca.horzcat(*ER).T, x_o, wd])
        # friction cones: mu c_r - sqrt(c_th^2 + c_z^2 + eps^2) >= 0 and 0 <= c_r <= c_max
        cone, cr = [], []
        for i in range(3):
            fi = f[3 * i:3 * i + 3]
            er = ER[i]
            eth = ca.cross(z, er)
            c_r, c_t, c_z = -ca.dot(er, fi), ca.dot(eth, fi), ca.dot(z, fi)
            cone.append(self.mu * self.s.mu_scale * c_r - ca.sqrt(c_t ** 2 + c_z ** 2 + self.s.cone_eps ** 2))
            cr.append(c_r)
        self.f_cone = ca.Function("cone", [p, f], [ca.vertcat(*cone), ca.vertcat(*cr)])
        # sticking: fingertip-sphere centres at their pen-frame points
        q = ca.SX.sym("q", NQ)
        dq = ca.SX.sym("dq", NQ)
        tips = ca.vertcat(*[self.kin.fk_tip[fg](q[4 * i:4 * i + 4]) for i, fg in enumerate(self.fingers)])
        self.f_stick = ca.Function("stick", [q, p], [tips - ca.vertcat(*S)])
        # finger dynamics terms: M (block diagonal), h = C dq + g + D dq, J_c^T (12x9 block);
        # bias by recursive Newton-Euler (O(n) expressions; the Lagrangian C of HandKinematics
        # is ~10x larger), M from HandKinematics (+ the hand mode's armature), J_c^T f as the
        # moments of f about the joint axes
        Mb, hb, JTb = ca.SX.zeros(NQ, NQ), ca.SX.zeros(NQ), ca.SX.zeros(NQ, 9)
        arm = self.armature - float(self.desc.armature)   # HandKinematics.mass includes desc.armature
        for i, fg in enumerate(self.fingers):
            qi, dqi = q[4 * i:4 * i + 4], dq[4 * i:4 * i + 4]
            sl = slice(4 * i, 4 * i + 4)
            Mb[sl, sl] = ca.cse(self.kin.mass[fg](qi) + arm * ca.SX.eye(4))
            b, axes, origins = self.rnea(ca, fg, qi, dqi)
            hb[sl] = b + self.damping * dqi
            for k in range(4):
                # tau_k = u_k . ((c - o_k) x f)  =  row k of J_c^T f
                JTb[4 * i + k, 3 * i:3 * i + 3] = ca.cross(axes[k], C[i] - origins[k]).T
        self.f_terms = ca.Function("terms", [q, dq, p], [Mb, hb, JTb])
        tau = ca.SX.sym("tau", NQ)
        ddq = ca.vertcat(*[ca.solve(Mb[4 * i:4 * i + 4, 4 * i:4 * i + 4],
                                    (tau - JTb @ f - hb)[4 * i:4 * i + 4]) for i in range(3)])
        self.f_ode = ca.Function("ode", [q, dq, p, tau, f], [ca.cse(ca.vertcat(dq, ddq))])

    def rnea(self, ca, finger: str, q, dq):
        """Bias forces ``C(q, q̇) q̇ + g(q)`` of one finger by recursive Newton–Euler (world
        frame, SX; gravity as a base acceleration ``−g``), with the joint axes and origins in
        the world frame. Tested equal to HandKinematics' Lagrangian ``bias``."""
        from rich_ocp.hand import link_inertia, quat_to_mat

        fd = self.desc.finger(finger)
        R = ca.SX(quat_to_mat(fd.base_quat))
        o = ca.SX(np.asarray(fd.base_pos, float))
        w = ca.SX.zeros(3)
        al = ca.SX.zeros(3)
        ao = ca.SX(-self.g_vec)
        axes, origins, coms, F, Nm = [], [], [], [], []
        for k, j in enumerate(fd.joints):
            if k > 0:
                r = R[:, 2] * fd.joints[k - 1].length
                ao = ao + ca.cross(al, r) + ca.cross(w, ca.cross(w, r))
                o = o + r
            a = np.asarray(j.axis, float)
            u = R @ ca.SX(a)
            K = ca.SX(np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]]))
            R = R @ (ca.SX.eye(3) + ca.sin(q[k]) * K + (1 - ca.cos(q[k])) * (K @ K))
            al = al + ca.cross(w, u * dq[k])
            w = w + u * dq[k]
            rc = R[:, 2] * (j.length / 2.0)
            ac = ao + ca.cross(al, rc) + ca.cross(w, ca.cross(w, rc))
            Iw = R @ ca.diag(ca.SX(link_inertia(j.mass, j.length, self.desc.link_radius))) @ R.T
            F.append(j.mass * ac)
            Nm.append(Iw @ al + ca.cross(w, Iw @ w))
            axes.append(u)
            origins.append(o)
            coms.append(o + rc)
        tau = [None] * 4
        f_next = ca.SX.zeros(3)
        n_next = ca.SX.zeros(3)
        for k in range(3, -1, -1):
            f_k = F[k] + f_next
            n_k = Nm[k] + n_next + ca.cross(coms[k] - origins[k], F[k])
            if k < 3:
                n_k = n_k + ca.cross(origins[k + 1] - origins[k], f_next)
            tau[k] = ca.dot(axes[k], n_k)
            f_next, n_next = f_k, n_k
        return ca.vertcat(*tau), axes, origins

    # ---- knots
    def knots(self, N: int):
        """Uniform knot times over the plan and the desired tip state there (linear
        interpolation of the plan's samples), pen-down flags of the intervals (at their start)."""
        plan = self.plan
        T = float(plan.t[-1])
        t = np.linspace(0.0, T, N + 1)
        P = np.column_stack([np.interp(t, plan.t, plan.pos[:, i]) for i in range(3)])
        V = np.column_stack([np.interp(t, plan.t, plan.vel[:, i]) for i in range(3)])
        down = np.interp(t, plan.t, plan.pen_down.astype(float)) > 0.5
        return t, P, V, down


def build_problem(cfg, reg: dict, plan, contacts, q_grasp, settings: OCPSettings | None = None) -> Problem:
    """:class:`Problem` from a :class:`rich_ocp.config.Config` (blocks ``hand``, ``paper``,
    ``friction``, ``sim``, ``ocp``)."""
    from rich_ocp.hand import load_hand_description

    desc_path = Path(cfg.hand.description)
    if not desc_path.exists():
        raise OCPError(f"hand.description = {desc_path} does not exist")
    desc = load_hand_description(desc_path)
    st = settings or OCPSettings.from_config(cfg.ocp)
    if st.transcription != "multiple_shooting":
        raise OCPError(f"ocp.transcription: {st.transcription!r} is not one of ['multiple_shooting']")
    return Problem(desc, reg, contacts, q_grasp, plan, mu=cfg.friction.mu, c_max=cfg.friction.c_max,
                   gravity=cfg.paper.gravity, paper_normal=reg.paper_normal, c0=cfg.paper.c0,
                   cv=cfg.paper.cv, eps_v=cfg.paper.eps_v, fn_min=cfg.paper.normal_force,
                   armature=cfg.sim.hand.armature, damping=cfg.sim.hand.damping, settings=st)


# --------------------------------------------------------------------------------------
# Transcription: multiple shooting
# --------------------------------------------------------------------------------------
@dataclass
class NLP:
    """The transcribed problem: ``nlp`` dict for ``nlpsol``, bounds, guess, and the
    helpers to unpack a solution and evaluate its unscaled residuals."""

    pb: Problem
    N: int
    t: np.ndarray
    h: float
    down: np.ndarray
    P: np.ndarray
    V: np.ndarray
    nlp: dict
    x0: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    g_groups: dict
    residuals: Any        # casadi Function w -> unscaled residual groups
    obj_scale: float
    cost_terms: Any       # casadi Function w -> (torque effort, force term, regularisation)
    guess_info: dict = field(default_factory=dict)
    A: np.ndarray | None = None       # (N, 3) tip acceleration at each interval's start
    Jk: np.ndarray | None = None      # (N, 3) tip jerk per interval

    def unpack(self, w):
        """``(X (N+1, 30), U (N, 29))`` in physical units, pen parts filled in from the path."""
        w = np.asarray(w, float).reshape(-1)
        nxs = 24 * (self.N + 1)
        X = np.zeros((self.N + 1, NX))
        X[:, :24] = w[:nxs].reshape(self.N + 1, 24)
        X[:, IP], X[:, IV] = self.P, self.V
        U = np.zeros((self.N, NU))
        U[:, :NUV] = w[nxs:].reshape(self.N, NUV)
        U[:, UT] *= TAU_SCALE
        U[:, UA], U[:, UJ] = self.A, self.Jk
        return X, U


def pen_cubic(p, v, a, j, t):
    """Tip position and velocity after ``t`` with piecewise-linear acceleration ``a + j t``."""
    return (p + v * t + a * t ** 2 / 2 + j * t ** 3 / 6, v + a * t + j * t ** 2 / 2)


def _pen_controls(P, V, h):
    """``(a, j)`` per interval making the cubic meet the next knot's position and velocity."""
    dp = P[1:] - P[:-1] - h * V[:-1]
    dv = V[1:] - V[:-1]
    # dp = h²/2 a + h³/6 j ; dv = h a + h²/2 j
    j = (dv * h / 2 - dp) * 12 / h ** 3
    a = (dv - h ** 2 / 2 * j) / h
    return a, j


LP_RUN_COLUMNS = ["t"] + [f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"] + ["xi_pred"]


def load_lp_run(path) -> tuple[Any, str]:
    """The RICH-LP run's table (``results/sim/<path>/object_rich.csv``) for the ``lp_run``
    guess, or ``(None, reason)`` when there is none."""
    import pandas as pd

    if path is None:
        return None, "no LP run CSV given (--sim DIR or --guess-csv FILE)"
    path = Path(path)
    if not path.exists():
        return None, f"{path} does not exist"
    return pd.read_csv(path), ""


def lp_run_samples(df, t) -> tuple[np.ndarray, np.ndarray]:
    """Fingertip forces ``(len(t), 9)`` and palm reaction ``ξ*`` ``(len(t),)`` of an LP run's
    table (columns ``t, f1x..f3z, xi_pred``; row ``k`` at plan time ``t_k``) linearly
    interpolated at the times ``t``. ``ValueError`` naming the reason when the table cannot
    give them (missing columns, a run that ends before ``t[-1]``, non-finite values)."""
    miss = [c for c in LP_RUN_COLUMNS if c not in df.columns]
    if miss:
        raise ValueError(f"LP run CSV lacks columns {miss}")
    tt = df["t"].to_numpy(float)
    if len(tt) < 2 or tt[0] > t[0] + 1e-9 or tt[-1] < t[-1] - 1e-9:
        span = f"[{tt[0]:.4g}, {tt[-1]:.4g}] s" if len(tt) else "no rows"
        raise ValueError(f"LP run covers {span}, the knots [{t[0]:.4g}, {t[-1]:.4g}] s (did the run stop early?)")
    F = np.column_stack([np.interp(t, tt, df[c].to_numpy(float)) for c in LP_RUN_COLUMNS[1:10]])
    xi = np.interp(t, tt, df["xi_pred"].to_numpy(float))
    if not (np.isfinite(F).all() and np.isfinite(xi).all()):
        raise ValueError("LP run has non-finite forces or xi_pred at the knots")
    return F, xi


def initial_guess(pb: Problem, t, P, V, down, h, lp_run=None,
                  lp_run_reason: str = "") -> tuple[np.ndarray, np.ndarray, dict]:
    """IK along the path (warm-started), finite-difference joint velocities; forces and palm
    reaction per interval from the RICH-LP run (``ocp.guess: lp_run``: ``lp_run`` the table
    of :func:`load_lp_run`, sampled at the intervals' start times by :func:`lp_run_samples`)
    or from :class:`rich_ocp.rich.ForceLP` with RICH per knot (``ik_lp``, also the fallback,
    logged, when the LP run is missing or unusable: ``lp_run_reason`` / the sampling's
    reason); ``τ = J_cᵀ f + g`` at the IK posture either way (the LP run's ``tau0..tau11`` are
    object mode's ``Jᵀ f`` without gravity). Returns ``(X (N+1, 30), U (N, 29) unscaled,
    info)``; ``info['source']`` is the guess actually used."""
    from rich_ocp import rich as R_
    from rich_ocp.hand import ik_tip

    N = len(t) - 1
    X = np.zeros((N + 1, NX))
    X[:, IP], X[:, IV] = P, V
    qprev = pb.q_grasp.copy()
    max_res = 0.0
    for k in range(N + 1):
        _, _, _, S, _, _, _ = pb.f_geom(P[k], V[k], np.zeros(3), 0.0, 0.0)
        S = np.asarray(S)
        for i, fg in enumerate(pb.fingers):
            qi, res = ik_tip(pb.desc, fg, S[i], q0=qprev[i], restarts=2)
            qprev[i] = qi
            max_res = max(max_res, res)
        X[k, IQ] = qprev.reshape(-1)
    if max_res > 1e-5:
        raise OCPError(f"the path is out of reach of the grasp: IK residual {max_res * 1e3:.2f} mm "
                       "at a knot (path outside the fingers' workspace)")
    if N >= 2:
        X[:, IDQ] = np.gradient(X[:, IQ], t, axis=0)
    a, j = _pen_controls(P, V, h)
    U = np.zeros((N, NU))
    U[:, UA], U[:, UJ] = a, j
    info: dict[str, Any] = {"requested": pb.s.guess, "source": "ik_lp", "fallback_reason": ""}
    F_run = xi_run = None
    if pb.s.guess == "lp_run":
        reason = lp_run_reason or ("no LP run given" if lp_run is None else "")
        if lp_run is not None:
            try:
                F_run, xi_run = lp_run_samples(lp_run, t[:N])
            except ValueError as e:
                reason = str(e)
        if F_run is None:
            info["fallback_reason"] = reason
            log.warning("ocp.guess: lp_run not possible (%s); falling back to ik_lp", reason)
        else:
            info["source"] = "lp_run"
    lp = R_.ForceLP(pb.mu, pb.c_max)
    n_lp_bad = 0
    for k in range(N):
        fn = pb.fn_min if down[k] else 0.0
        if F_run is not None:
            U[k, UF], U[k, UXI], U[k, UFN] = F_run[k], max(0.0, float(xi_run[k])), fn
            M, hb, JT = (np.asarray(x) for x in pb.f_terms(X[k, IQ], np.zeros(12), P[k]))
            U[k, UT] = np.clip(hb.reshape(-1) + JT @ F_run[k], -pb.tau_max, pb.tau_max)
            continue
        Rv, po, C, S, ER, x_o, wd = pb.f_geom(P[k], V[k], a[k], fn, float(down[k]))
        Rm = np.asarray(Rv).reshape(3, 3, order="F")
        po, C, x_o, wd = (np.asarray(x).reshape(-1) for x in (po, C, x_o, wd))
        C = C.reshape(3, 3)
        w_t, xi = R_.reduced_wrench(wd, C, po, P[k], pb.p_r, x_o, rich=True)
        res = lp.solve(C, po, po, Rm[:, 2], w_t)
        n_lp_bad += res.status != "optimal"
        U[k, UF], U[k, UXI], U[k, UFN] = res.f, float(xi), fn
        M, hb, JT = (np.asarray(x) for x in pb.f_terms(X[k, IQ], np.zeros(12), P[k]))
        U[k, UT] = np.clip(hb.reshape(-1) + JT @ res.f, -pb.tau_max, pb.tau_max)
    return X, U, {**info, "ik_max_residual_m": float(max_res), "lp_non_optimal_knots": int(n_lp_bad)}


def transcribe(pb: Problem, N: int | None = None, lp_run=None, lp_run_reason: str = "") -> NLP:
    """Multiple shooting with ``N`` intervals (default ``ocp.n_intervals``).

    The tip's position and velocity are prescribed at every knot and the pen's integration
    over an interval is exact (a cubic), so its acceleration ``p̈_e`` and jerk ``j_e`` per
    interval are determined by the path; the NLP eliminates the pen's states and controls
    (they enter as parameters, exactly satisfying their equalities) and keeps its
    Newton–Euler equations as constraints. Decision variables: ``q, q̇`` at the knots,
    ``τ/0.1 N m, f, ξ, f_n`` per interval. ``lp_run``, ``lp_run_reason``: the LP run for the
    initial guess, see :func:`initial_guess`."""
    import casadi as ca

    st = pb.s
    N = int(N or st.n_intervals)
    t, P, V, down = pb.knots(N)
    h = float(t[1] - t[0])
    ns = int(st.rk4_steps)
    hs = h / ns
    A, Jk = _pen_controls(P, V, h)
    # ---- shooting function of one interval, SX: fingers (q, dq) by RK4 with tau, f constant
    x = ca.SX.sym("x", 24)
    ut, uf = ca.SX.sym("tau_hat", NQ), ca.SX.sym("f", 9)
    pen = ca.SX.sym("pen", 12)            # p, v, a, j of the interval
    p, v, a, j = pen[0:3], pen[3:6], pen[6:9], pen[9:12]
    tau = ut * TAU_SCALE
    xf = x
    tt = 0.0

    def ode(xx, s):
        pp, _ = pen_cubic(p, v, a, j, s)
        return pb.f_ode(xx[:12], xx[12:], pp, tau, uf)

    for _ in range(ns):
        k1 = ode(xf, tt)
        k2 = ode(xf + hs / 2 * k1, tt + hs / 2)
        k3 = ode(xf + hs / 2 * k2, tt + hs / 2)
        k4 = ode(xf + hs * k3, tt + hs)
        xf = xf + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        tt += hs
    F_rk = ca.Function("shoot", [x, ut, uf, pen], [xf]).expand()
    # ---- algebraic rows of one knot: Newton-Euler, sticking, cones
    q = ca.SX.sym("q", NQ)
    xi, fn, dn = ca.SX.sym("xi"), ca.SX.sym("fn"), ca.SX.sym("down")
    cone, cr = pb.f_cone(p, uf)
    F_alg = ca.Function("knot", [q, uf, xi, fn, pen, dn],
                        [pb.f_ne(p, v, a, uf, xi, fn, dn), pb.f_stick(q, p), cone, cr]).expand()
    # ---- NLP, MX
    nxs = 24 * (N + 1)
    nus = NUV * N
    w = ca.MX.sym("w", nxs + nus)
    Xm = ca.reshape(w[:nxs], 24, N + 1)
    Um = ca.reshape(w[nxs:], NUV, N)
    PEN = np.hstack([P[:N], V[:N], A, Jk])                      # (N, 12)
    PENm = ca.DM(PEN.T)
    D = ca.DM(down[:N].astype(float)).T
    Ut, Uf, Uxi, Ufn = Um[0:12, :], Um[12:21, :], Um[21, :], Um[22, :]
    xend = F_rk.map(N)(Xm[:, :N], Ut, Uf, PENm)
    ne, stick, cone, cr = F_alg.map(N)(Xm[:12, :N], Uf, Uxi, Ufn, PENm, D)
    penN = ca.DM(np.concatenate([P[N], V[N], np.zeros(6)]))
    stickN = pb.f_stick(Xm[:12, N], penN[0:3])
    d_x = xend - Xm[:, 1:]
    sc_ne = ca.DM([1, 1, 1, 1 / L_MOMENT, 1 / L_MOMENT, 1 / L_MOMENT])
    groups = [("defect_q", d_x[:12, :], 1.0), ("defect_dq", d_x[12:, :], 1.0),
              ("newton_euler", ne, sc_ne), ("sticking", ca.horzcat(stick, stickN), 1 / L_STICK),
              ("cone", cone, 1.0), ("c_r", cr, 1.0)]
    g_parts, lbg, ubg, g_groups = [], [], [], {}
    off = 0
    for name, e, s in groups:
        es = ca.repmat(s, 1, e.shape[1]) * e if isinstance(s, ca.DM) else e * s
        es = ca.vec(es)
        nrow = es.shape[0]
        g_parts.append(es)
        lo = np.zeros(nrow)
        hi = np.full(nrow, np.inf) if name == "cone" else (np.full(nrow, pb.c_max) if name == "c_r"
                                                              else np.zeros(nrow))
        if name == "c_r":
            lo = np.full(nrow, st.c_r_min)
        lbg.append(lo)
        ubg.append(hi)
        g_groups[name] = (off, off + nrow)
        off += nrow
    g = ca.vertcat(*g_parts)
    # ---- objective (directly in w: cheap exact derivatives)
    Tk = h * ca.sumsqr(Ut * TAU_SCALE)
    Fk = h * ca.sumsqr(Uf)
    J_phys = (st.w_tau * Tk + st.w_force * Fk + st.w_dq * h * ca.sumsqr(Xm[12:, :N])
              + st.w_dtau * TAU_SCALE ** 2 * ca.sumsqr(Ut[:, 1:] - Ut[:, :-1]))
    # ---- bounds
    lbX = np.full((N + 1, 24), -np.inf)
    ubX = np.full((N + 1, 24), np.inf)
    lbX[:, :12], ubX[:, :12] = pb.q_lo, pb.q_hi
    lbU = np.full((N, NUV), -np.inf)
    ubU = np.full((N, NUV), np.inf)
    lbU[:, 0:12], ubU[:, 0:12] = -pb.tau_max / TAU_SCALE, pb.tau_max / TAU_SCALE
    lbU[:, 21] = 0.0
    dnk = down[:N]
    lbU[:, 22] = np.where(dnk, pb.fn_min, 0.0)
    ubU[:, 22] = np.where(dnk, st.fn_max, 0.0)
    lbx = np.concatenate([lbX.reshape(-1), lbU.reshape(-1)])
    ubx = np.concatenate([ubX.reshape(-1), ubU.reshape(-1)])
    # ---- guess
    X0, U0, info = initial_guess(pb, t, P, V, down, h, lp_run, lp_run_reason)
    U0s = U0[:, :NUV].copy()
    U0s[:, 0:12] /= TAU_SCALE
    x0 = np.clip(np.concatenate([X0[:, :24].reshape(-1), U0s.reshape(-1)]), lbx, ubx)
    J0 = float(ca.Function("J", [w], [J_phys])(x0))
    obj_scale = 1.0 / max(J0, 1e-12)
    res_fun = ca.Function("residuals", [w], [e for _, e, _ in groups])
    cost_terms = ca.Function("cost_terms", [w], [Tk, Fk, J_phys])
    nlp = {"x": w, "f": J_phys * obj_scale, "g": g}
    return NLP(pb, N, t, h, down, P, V, nlp, x0, lbx, ubx, np.concatenate(lbg), np.concatenate(ubg),
               g_groups, res_fun, obj_scale, cost_terms, {**info, "objective_guess": J0}, A, Jk)


# --------------------------------------------------------------------------------------
# Solver
# --------------------------------------------------------------------------------------
@dataclass
class OCPResult:
    """A solve: IPOPT's status, statistics and the unpacked solution."""

    status: str
    success: bool
    objective: float
    iterations: int
    solve_time_s: float
    build_time_s: float
    w: np.ndarray
    X: np.ndarray
    U: np.ndarray
    nlp: NLP
    g: np.ndarray
    stats: dict = field(default_factory=dict)


def solve(nlp: NLP) -> OCPResult:
    """IPOPT on the transcribed NLP (exact Hessian unless ``ocp.hessian: limited-memory``)."""
    import casadi as ca

    st = nlp.pb.s
    opts = {
        "ipopt.tol": st.tol,
        "ipopt.constr_viol_tol": st.constr_viol_tol,
        "ipopt.max_iter": int(st.max_iter),
        "ipopt.print_level": int(st.print_level),
        "ipopt.mu_strategy": "adaptive",
        "ipopt.linear_solver": "mumps",
        "ipopt.hessian_approximation": "exact" if st.hessian == "exact" else "limited-memory",
        "ipopt.sb": "yes",
        "print_time": False,
    }
    t0 = time.perf_counter()
    S = ca.nlpsol("ocp", "ipopt", nlp.nlp, opts)
    t1 = time.perf_counter()
    sol = S(x0=nlp.x0, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    t2 = time.perf_counter()
    stats = S.stats()
    status = str(stats.get("return_status", "unknown"))
    w = np.asarray(sol["x"]).reshape(-1)
    X, U = nlp.unpack(w)
    return OCPResult(status, status in SUCCESS, float(sol["f"]) / nlp.obj_scale,
                     int(stats.get("iter_count", -1)), t2 - t1, t1 - t0, w, X, U, nlp,
                     np.asarray(sol["g"]).reshape(-1),
                     {k: float(v) for k, v in stats.items()
                      if (k.startswith("t_wall_") or k.startswith("n_call_")) and isinstance(v, (int, float))})


# --------------------------------------------------------------------------------------
# Verification
# --------------------------------------------------------------------------------------
def verify(res: OCPResult) -> dict:
    """Defects and constraint violations at the solution, unscaled, in the same process right
    after the solve: max |defect| per group, the pen's (exact-cubic) defects, max violation of
    ``g(x*)`` against its bounds (scaled rows, as IPOPT sees them) and of ``x*`` against its
    bounds."""
    nlp = res.nlp
    names = ["defect_q", "defect_dq", "newton_euler", "sticking", "cone", "c_r"]
    G = dict(zip(names, (np.asarray(e) for e in nlp.residuals(res.w))))
    out = {f"max_abs_{k}": float(np.abs(G[k]).max()) for k in names[:4]}
    X, U = res.X, res.U
    pe, ve = pen_cubic(X[:-1, IP], X[:-1, IV], U[:, UA], U[:, UJ], nlp.h)
    out["max_abs_defect_pen_p"] = float(np.abs(pe - X[1:, IP]).max())
    out["max_abs_defect_pen_v"] = float(np.abs(ve - X[1:, IV]).max())
    out["max_abs_newton_euler_force_N"] = float(np.abs(G["newton_euler"][:3]).max())
    out["max_abs_newton_euler_moment_Nm"] = float(np.abs(G["newton_euler"][3:]).max())
    out["min_cone_margin_N"] = float(G["cone"].min())
    out["cone_violation_N"] = float(max(0.0, -G["cone"].min()))
    cr = G["c_r"]
    out["c_r_violation_N"] = float(max(0.0, nlp.pb.s.c_r_min - cr.min(), cr.max() - nlp.pb.c_max))
    g = res.g
    out["max_g_violation"] = float(np.max(np.maximum(nlp.lbg - g, 0) + np.maximum(g - nlp.ubg, 0)))
    out["max_x_violation"] = float(np.max(np.maximum(nlp.lbx - res.w, 0) + np.maximum(res.w - nlp.ubx, 0)))
    out["max_defect"] = max(out["max_abs_defect_q"], out["max_abs_defect_dq"],
                            out["max_abs_defect_pen_p"], out["max_abs_defect_pen_v"])
    out["max_violation"] = max(out["max_abs_newton_euler"], out["max_abs_sticking"], out["cone_violation_N"],
                               out["c_r_violation_N"], out["max_x_violation"], out["max_g_violation"])
    return out


def reintegrate(res: OCPResult, refine: int | None = None) -> dict:
    """Re-integrate every interval from its start state with the optimal ``τ``, ``f`` on a
    ``refine`` × finer RK4 grid in numpy (``M``, bias and ``J_c`` from CasADi) and report the
    gap to the next knot; also the tip's deviation from the plan between knots (the cubic)."""
    nlp, pb = res.nlp, res.nlp.pb
    refine = int(refine or pb.s.refine)
    ns = pb.s.rk4_steps * refine
    h = nlp.h
    hs = h / ns
    X, U = res.X, res.U
    terms = pb.f_terms

    def ode(x, p, tau, f):
        M, hb, JT = terms(x[:12], x[12:], p)
        M, hb, JT = np.asarray(M), np.asarray(hb).reshape(-1), np.asarray(JT)
        return np.concatenate([x[12:], np.linalg.solve(M, tau - JT @ f - hb)])

    gq = gdq = gp = gv = 0.0
    tip_err = 0.0
    plan = pb.plan
    fine_t, fine_q, fine_dq = [], [], []
    for k in range(nlp.N):
        x = np.concatenate([X[k, IQ], X[k, IDQ]])
        p0, v0 = X[k, IP], X[k, IV]
        a, j = U[k, UA], U[k, UJ]
        tau, f = U[k, UT], U[k, UF]
        s = 0.0
        for _ in range(ns):
            fine_t.append(nlp.t[k] + s)
            fine_q.append(x[:12].copy())
            fine_dq.append(x[12:].copy())
            pp = lambda s_: pen_cubic(p0, v0, a, j, s_)[0]   # noqa: E731
            k1 = ode(x, pp(s), tau, f)
            k2 = ode(x + hs / 2 * k1, pp(s + hs / 2), tau, f)
            k3 = ode(x + hs / 2 * k2, pp(s + hs / 2), tau, f)
            k4 = ode(x + hs * k3, pp(s + hs), tau, f)
            x = x + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            s += hs
            pt = pp(s)
            pd = np.array([np.interp(nlp.t[k] + s, plan.t, plan.pos[:, i]) for i in range(3)])
            tip_err = max(tip_err, float(np.linalg.norm(pt - pd)))
        pe, ve = pen_cubic(p0, v0, a, j, h)
        gq = max(gq, float(np.abs(x[:12] - X[k + 1, IQ]).max()))
        gdq = max(gdq, float(np.abs(x[12:] - X[k + 1, IDQ]).max()))
        gp = max(gp, float(np.abs(pe - X[k + 1, IP]).max()))
        gv = max(gv, float(np.abs(ve - X[k + 1, IV]).max()))
    fine_t.append(nlp.t[-1])
    fine_q.append(X[-1, IQ])
    fine_dq.append(X[-1, IDQ])
    return {"refine": refine, "substeps_per_interval": ns, "gap_q_rad": gq, "gap_dq_rad_s": gdq,
            "gap_pen_p_m": gp, "gap_pen_v_m_s": gv, "max_tip_dev_between_knots_m": tip_err,
            "_fine": (np.asarray(fine_t), np.asarray(fine_q), np.asarray(fine_dq))}


# --------------------------------------------------------------------------------------
# Outputs
# --------------------------------------------------------------------------------------
def solution_columns(joint_names) -> list[str]:
    cols = ["t"] + [f"q_{n}" for n in joint_names] + [f"dq_{n}" for n in joint_names]
    cols += [f"tau_{n}" for n in joint_names]
    cols += [f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"] + [f"c{i}{a}" for i in (1, 2, 3) for a in "xyz"]
    cols += ["xi", "fn_paper", "pen_px", "pen_py", "pen_pz", "pen_qw", "pen_qx", "pen_qy", "pen_qz"]
    cols += [f"tip_des_{a}" for a in "xyz"] + [f"tip_{a}" for a in "xyz"]
    return cols


def solution_table(res: OCPResult):
    """One row per knot (controls of the interval starting there; the last knot repeats the
    last interval's)."""
    import pandas as pd

    from rich_ocp.hand import mat_to_quat

    nlp, pb = res.nlp, res.nlp.pb
    X, U = res.X, res.U
    rows = []
    for k in range(nlp.N + 1):
        u = U[min(k, nlp.N - 1)]
        Rv, po, C, *_ = pb.f_geom(X[k, IP], X[k, IV], u[UA], 0.0, 0.0)
        Rm = np.asarray(Rv).reshape(3, 3, order="F")
        quat = mat_to_quat(Rm)
        rows.append(np.concatenate([[nlp.t[k]], X[k, IQ], X[k, IDQ], u[UT], u[UF],
                                    np.asarray(C).reshape(-1), [u[UXI], u[UFN]],
                                    np.asarray(po).reshape(-1), quat, nlp.P[k], X[k, IP]]))
    return pd.DataFrame(np.array(rows), columns=solution_columns(pb.joint_names))


def replay_table(trace: dict):
    """``replay.csv`` from a replay's ``_trace``: ``t``, ``tip_des_x..z``, ``tip_x..z``, ``n_fingertips``."""
    import pandas as pd

    return pd.DataFrame({"t": trace["t"], **{f"tip_des_{a}": trace["tip_des"][:, i] for i, a in enumerate("xyz")},
                         **{f"tip_{a}": trace["tip"][:, i] for i, a in enumerate("xyz")},
                         "n_fingertips": trace["n_touch"]})


def replay(res: OCPResult, cfg, fine=None, kp: float | None = None, kd: float | None = None) -> dict:
    """MuJoCo replay in hand mode (:mod:`rich_ocp.sim.replay`): the optimal torques held over
    each interval plus a joint PD towards the fine re-integration's joints (``fine`` = ``(t, q,
    dq)``; default: the knots)."""
    from rich_ocp.sim.replay import Trajectory, replay as sim_replay

    nlp, pb = res.nlp, res.nlp.pb
    X, U = res.X, res.U
    ft, fq, fdq = (nlp.t, X[:, IQ], X[:, IDQ]) if fine is None else fine
    k = np.minimum((np.asarray(ft) / nlp.h + 1e-9).astype(int), nlp.N - 1)
    traj = Trajectory(np.asarray(ft, float), np.asarray(fq, float), np.asarray(fdq, float), U[k][:, UT], U[k][:, UF])
    out = sim_replay(traj, pb.desc, pb.reg, pb.plan, cfg, kp=float(cfg.ocp.replay_kp if kp is None else kp),
                     kd=float(cfg.ocp.replay_kd if kd is None else kd), settle_s=float(cfg.ocp.replay_settle_s))
    out.pop("_rows", None)
    return out


def run(cfg, out_dir: Path, *, path: str, registration: Path, grasp: Path | None = None,
        sim_dir: Path | None = None, base_dir: Path = Path("."), guess_csv: Path | None = None) -> dict:
    """``rich-ocp ocp``: plan, transcribe, solve, verify, replay; write ``solution.csv``,
    ``summary.json`` (and ``comparison.csv`` when the LP runs are in ``sim_dir``). With
    ``ocp.guess: lp_run`` the initial guess comes from ``guess_csv`` (default
    ``sim_dir/object_rich.csv``)."""
    from rich_ocp.io import write_json
    from rich_ocp.registration import Registration
    from rich_ocp.sim.inputs import initial_grasp, load_grasp_summary, make_plan

    reg = Registration.load(registration)
    g = load_grasp_summary(grasp) if grasp is not None else None
    gr = initial_grasp(reg, g)
    plan = make_plan(cfg, reg, path, base_dir)
    pb = build_problem(cfg, reg, plan, gr.contacts, gr.q)
    lp_run, why = None, ""
    if pb.s.guess == "lp_run":
        if guess_csv is None and sim_dir is not None:
            guess_csv = Path(sim_dir) / "object_rich.csv"
        lp_run, why = load_lp_run(guess_csv)
    t0 = time.perf_counter()
    nlp = transcribe(pb, lp_run=lp_run, lp_run_reason=why)
    if lp_run is not None:
        nlp.guess_info["lp_run_csv"] = str(guess_csv)
    t_tr = time.perf_counter() - t0
    res = solve(nlp)
    summary: dict[str, Any] = {
        "path": path, "status": res.status, "success": res.success,
        "status_code": 0 if res.success else 3,
        "failure_reason": "" if res.success else f"IPOPT returned {res.status}",
        "objective": res.objective, "iterations": res.iterations, "solve_time_s": res.solve_time_s,
        "transcribe_time_s": t_tr, "nlpsol_build_time_s": res.build_time_s,
        "n_intervals": nlp.N, "h_s": nlp.h, "n_variables": int(len(res.w)),
        "n_constraints": int(len(res.g)), "guess": nlp.guess_info, "ipopt_timing": res.stats,
        "contacts_source": gr.source,
        "settings": {k: getattr(pb.s, k) for k in pb.s.__dataclass_fields__},
        "armature": pb.armature, "damping": pb.damping,
    }
    summary["verification"] = verify(res)
    T, Fc, _ = (float(x) for x in nlp.cost_terms(res.w))
    summary["torque_effort_Nm2s"] = T
    summary["force_term_N2s"] = Fc
    tab = solution_table(res)
    fmag = np.linalg.norm(res.U[:, UF].reshape(-1, 3, 3), axis=2)
    summary["mean_total_force_N"] = float(fmag.sum(axis=1).mean())
    summary["peak_total_force_N"] = float(fmag.sum(axis=1).max())
    summary["tip_error_at_knots_m"] = float(np.abs(res.X[:, IP] - nlp.P).max())
    if res.success:
        ri = reintegrate(res)
        fine = ri.pop("_fine")
        summary["reintegration"] = ri
        if cfg.ocp.replay:
            rp = replay(res, cfg, fine)
            tr = rp.pop("_trace")
            summary["replay"] = rp
            replay_table(tr).to_csv(out_dir / "replay.csv", index=False, float_format="%.9g")
    tab.to_csv(out_dir / "solution.csv", index=False, float_format="%.10g")
    if sim_dir is not None:
        from rich_ocp import ocp_compare

        cmp = ocp_compare.comparison(summary, tab, Path(sim_dir), nlp.h)
        cmp.to_csv(out_dir / "comparison.csv", index=False, float_format="%.6g")
    write_json(out_dir / "summary.json", summary)
    return summary
