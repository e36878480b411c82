"""CasADi trajectory optimisation of the writing hand with finger and pen dynamics (issue 5).

The paper's future work: compute the grasping forces with the closed-loop dynamics of the
fingers and the pen instead of the per-step quasi-static LP. Written in three layers:
**problem** (:class:`Problem`: the model, as CasADi SX functions and numpy twins) →
**transcription** (:func:`transcribe`: direct collocation, Radau IIA, or multiple shooting,
RK4, into one SX NLP) → **solver** (:func:`solve`: IPOPT, exact sparse Hessian).
Verification (:func:`verify`), the MuJoCo replay (:func:`replay`) and the stage's outputs
(:func:`run`) sit on top. World frame = palm frame, SI units, every force acts on the pen.

Model
-----
State ``x`` (37): the 12 joint angles ``q`` and velocities ``q̇`` of thumb, index, middle
(each finger's joints in chain order from the palm, fingers in ``registration.json``
order), the pen's centre-of-mass position ``p``, unit quaternion ``η = (w, x, y, z)`` of the
MuJoCo pen body frame (body z = axis, tip -> back; the same frame as ``hand.build_spec``, so
``(p, η)`` is the pen's free-joint ``qpos``), its linear velocity ``v`` and angular velocity
``ω`` (world frame). Quaternion kinematics ``η̇ = ½ (0, ω) ⊗ η``. The quaternion (not the
writing pose map) is used because the pen has two more degrees of freedom than the pose map
describes (rotation of the axis around the palm sphere, spin), which the optimiser is free
to use; its unit norm is imposed at ``t = 0`` and preserved by the kinematics (the drift at
the knots is reported, ``quat_norm_drift``).

Controls and algebraic variables: joint torques ``τ`` (12, piecewise constant per interval,
within ``±torque_limit``), fingertip forces on the pen ``f_i`` (9), the palm reaction
magnitude ``ξ ≥ 0`` and the paper's normal force ``f_n`` (``≥ 0`` while the pen is down,
``= 0`` while it is up).

Contact model (holonomic, sticking): each fingertip touches the pen at one **material point
of both bodies** — the contact point ``c_i`` on the pen surface, fixed in the pen frame, and
the same point fixed in the distal link's frame (where the fingertip sphere touched the pen
in the initial grasp). ``c_i`` is a frictional point contact (a ball joint at ``c_i``: force,
no moment). Fixing ``c_i`` in both bodies means the fingertip neither slides nor rolls; the
fingertip sphere is kept tangent to the pen only to first order in the distal link's
rotation relative to the pen (its centre stays within ``sphere_gap`` of the pen surface,
reported). The finger feels ``−f_i`` at ``c_i``: ``M q̈ + C q̇ + g + D q̇ = τ − J_c(q)ᵀ f``
with ``J_c`` the Jacobian of that material point (``HandKinematics.jac_point``), ``D`` the
joint damping; ``M`` includes the joint armature. Armature and damping are the hand-mode
simulation's (``sim_hand.HandModeConfig``), so the replay integrates the same dynamics.

Palm (eq. 4): the pen surface touches the internal-link sphere (centre ``k``, radius
``R``): the axis stays at distance ``R + r`` from ``k`` (one holonomic constraint); the
frictionless reaction is ``−ξ x_o`` at ``p_r = k − R x_o``, ``x_o`` the unit vector from the
axis towards ``k``, both from the current pen pose. The pen slides along and pivots about
the contact. Paper: while the pen is down the tip ``p_e`` stays on the plane (holonomic);
force ``f_n n + f_f`` with eq. (17) regularised, ``f_f = −(c_0/√(‖v_t‖² + ε²) + c_v) v_t``,
``v_t`` the tip velocity in the plane. Gravity ``−g n`` on pen and fingers.
Newton–Euler for the pen about its COM, inertia of a uniform cylinder.

The holonomic constraints ``c(x) = 0`` (fingertips 9, palm 1, paper 1 while down) are
imposed in index-1 form: ``c(x_0) = 0``, ``ċ(x_0) = 0`` at the start, ``c̈ = 0`` wherever the
dynamics are (collocation points / RK4 stages); the forces are their multipliers. ``c`` at
every knot is reported (``holonomic_drift``). The tip follows the path at every knot in
position and velocity (in-plane components while down; all three when the previous
interval is pen-up); between knots the tip error is reported from the fine re-integration.
Friction cones exactly: ``f_t·f_t ≤ μ² c_r²``, ``0 ≤ c_r ≤ c_max`` with ``c_r = −e_r·f``.

Cost: ``∫ (w_tau ‖τ‖² + w_force Σ‖f_i‖²) dt + w_dtau Σ_k ‖τ_{k+1} − τ_k‖²``.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from rich_ocp.errors import UserError

log = logging.getLogger(__name__)

__all__ = [
    "OCPError",
    "OCPSettings",
    "Problem",
    "Guess",
    "transcribe",
    "solve",
    "verify",
    "replay",
    "solve_path",
    "run",
    "solution_columns",
]

NX = 37
IQ, IDQ, IP, IQT, IV, IW = slice(0, 12), slice(12, 24), slice(24, 27), slice(27, 31), slice(31, 34), slice(34, 37)
NZ = 11  # f (9), xi, fn
CONE_EPS = 1e-6  # N, smoothing of the friction-cone norm (inner approximation)


class OCPError(UserError):
    """The optimal control problem cannot be set up or IPOPT did not solve it."""


@dataclass(frozen=True)
class OCPSettings:
    """Numerical settings of one solve (from the config's ``ocp`` block)."""

    transcription: str = "collocation"
    degree: int = 3
    n_intervals: int = 100
    rk4_steps: int = 2
    w_tau: float = 1.0
    w_force: float = 0.01
    w_dtau: float = 0.01
    w_reg: float = 1e-3
    max_iter: int = 1000
    tol: float = 1e-8
    constr_viol_tol: float = 1e-9
    linear_solver: str = "mumps"
    armature: float = 1e-3
    damping: float = 0.01
    print_level: int = 0


# --------------------------------------------------------------------------------------
# small numpy helpers
# --------------------------------------------------------------------------------------
def quat_to_mat_np(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quat_dot_np(q, w) -> np.ndarray:
    qw, qv = q[0], q[1:]
    return 0.5 * np.concatenate([[-w @ qv], qw * w + np.cross(w, qv)])


def mat_to_quat_np(R) -> np.ndarray:
    from rich_ocp.hand import mat_to_quat

    q = mat_to_quat(R)
    return q if q[0] >= 0 else -q


def quat_angle(q1, q2) -> float:
    """Rotation angle [rad] between two (unit) quaternions."""
    d = abs(float(np.dot(q1, q2)) / (np.linalg.norm(q1) * np.linalg.norm(q2)))
    return 2.0 * math.acos(min(1.0, d))


# --------------------------------------------------------------------------------------
# Problem
# --------------------------------------------------------------------------------------
class Problem:
    """The model of hand + pen + palm + paper and one path, as CasADi SX functions.

    ``reg``: registration dict; ``contacts`` (3, 3) and ``q0`` (3, 4): the grasp (contact
    points on the registered pen and a posture touching them); ``plan``: a
    :class:`rich_ocp.paths.PathPlan`. ``mu``, ``c_max``: fingertip friction; ``paper``: the
    config's paper block (c0, cv, eps_v, gravity, normal_force).
    """

    def __init__(self, desc, reg: dict, contacts, q0, plan, *, mu: float, c_max: float, paper,
                 settings: OCPSettings = OCPSettings()):
        import casadi as ca

        from rich_ocp.hand import HandKinematics, cylinder_inertia, fk_point_batch, rotation_from_z

        self.settings = settings
        self.desc = replace(desc, armature=float(settings.armature))
        self.reg = reg
        self.plan = plan
        self.fingers = tuple(reg["fingers"])
        self.joint_names = [n for f in self.fingers for n in self.desc.finger(f).joint_names]
        self.mu, self.c_max = float(mu), float(c_max)
        self.c0, self.cv, self.eps_v = float(paper.c0), float(paper.cv), float(paper.eps_v)
        n = np.asarray(reg["paper_normal"], float)
        self.n = n / np.linalg.norm(n)
        self.paper_origin = np.asarray(reg.get("paper_origin", reg["pen_tip"]), float)
        self.gravity = -float(paper.gravity) * self.n
        self.kin = HandKinematics(self.desc, self.gravity)
        self.mass = float(reg["pen_mass"])
        self.length = float(reg["pen_length"])
        self.radius = float(reg["pen_radius"])
        self.I_body = np.asarray(cylinder_inertia(self.mass, self.radius, self.length), float).reshape(3)
        self.k_palm = np.asarray(reg["internal_link_center"], float)
        self.R_palm = float(reg["internal_link_radius"])
        self.rho = self.R_palm + self.radius
        self.r_tip = float(self.desc.tip_radius)
        self.tau_max = float(self.desc.torque_limit)
        self.q_lo = np.concatenate([self.desc.finger(f).limits[:, 0] for f in self.fingers])
        self.q_hi = np.concatenate([self.desc.finger(f).limits[:, 1] for f in self.fingers])
        self.damping = float(settings.damping)

        # registered pen frame and the grasp in the pen frame / distal-link frames
        R0 = rotation_from_z(reg["z_o"])
        tip0 = np.asarray(reg["pen_tip"], float)
        p0 = tip0 + 0.5 * self.length * R0[:, 2]
        contacts = np.asarray(contacts, float).reshape(3, 3)
        q0 = np.asarray(q0, float).reshape(3, 4)
        self.R0, self.p0 = R0, p0
        self.s_body = (contacts - p0) @ R0  # contact points in the pen frame (3, 3)
        radial = contacts - p0 - np.outer((contacts - p0) @ R0[:, 2], R0[:, 2])
        er = radial / np.linalg.norm(radial, axis=1, keepdims=True)
        self.er_body = er @ R0
        self.p_local = np.zeros((3, 3))
        for i, f in enumerate(self.fingers):
            fd = self.desc.finger(f)
            o4 = fk_point_batch(fd, q0[i][None], (0.0, 0.0, 0.0))[0]
            R4 = np.asarray(self.kin.rot_distal[f](q0[i]))
            self.p_local[i] = R4.T @ (contacts[i] - o4)
        self.q_grasp = q0.reshape(-1)
        self.contacts0 = contacts

        self._build(ca)

    # ---------------------------------------------------------------- symbolic model
    def rnea(self, ca, finger: str, q, dq, ddq, p_local):
        """Recursive Newton–Euler inverse dynamics of one finger (world frame, SX).

        Returns ``(τ_id, c, v_c, a_c, axes, origins)``: ``τ_id = M q̈ + C q̇ + g`` (gravity as a
        base acceleration ``−g``), the material point ``p_local`` of the distal link and its
        velocity and (true) acceleration, the joint axes and origins in the world frame (for
        generalised forces ``u_k · ((c − o_k) × F)``). O(n) expressions, unlike the
        Lagrangian ``M``/``C`` of :class:`rich_ocp.hand.HandKinematics` (checked equal in
        the tests)."""
        from rich_ocp.hand import link_inertia, quat_to_mat

        fd = self.desc.finger(finger)
        R = ca.SX(quat_to_mat(fd.base_quat))
        o = ca.SX(np.asarray(fd.base_pos, float))
        w = ca.SX.zeros(3)
        al = ca.SX.zeros(3)
        ao = ca.SX(-self.gravity)
        vo = ca.SX.zeros(3)
        axes, origins, Rs, coms, F, Nm = [], [], [], [], [], []
        for k, j in enumerate(fd.joints):
            if k > 0:
                r = R[:, 2] * fd.joints[k - 1].length
                ao = ao + ca.cross(al, r) + ca.cross(w, ca.cross(w, r))
                vo = vo + ca.cross(w, r)
                o = o + r
            a = np.asarray(j.axis, float)
            u = R @ ca.SX(a)
            K = ca.SX(np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]]))
            R = R @ (ca.SX.eye(3) + ca.sin(q[k]) * K + (1 - ca.cos(q[k])) * (K @ K))
            al = al + u * ddq[k] + ca.cross(w, u * dq[k])
            w = w + u * dq[k]
            rc = R[:, 2] * (j.length / 2.0)
            ac = ao + ca.cross(al, rc) + ca.cross(w, ca.cross(w, rc))
            Iw = R @ ca.diag(ca.SX(link_inertia(j.mass, j.length, self.desc.link_radius))) @ R.T
            F.append(j.mass * ac)
            Nm.append(Iw @ al + ca.cross(w, Iw @ w))
            axes.append(u)
            origins.append(o)
            Rs.append(R)
            coms.append(o + rc)
        rl = R @ p_local
        c = o + rl
        v_c = vo + ca.cross(w, rl)
        a_c = ao + ca.cross(al, rl) + ca.cross(w, ca.cross(w, rl)) + ca.SX(self.gravity)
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
        arm = float(self.desc.armature)
        tau_id = ca.vertcat(*tau) + arm * ddq
        return tau_id, c, v_c, a_c, axes, origins

    def _build(self, ca) -> None:
        x = ca.SX.sym("x", NX)
        xd = ca.SX.sym("xd", NX)
        tau = ca.SX.sym("tau", 12)
        z = ca.SX.sym("z", NZ)
        q, dq, ddq = x[IQ], x[IDQ], xd[IDQ]
        p, qt, v, w = x[IP], x[IQT], x[IV], x[IW]
        a, al = xd[IV], xd[IW]
        R = self._quat_mat(ca, qt)
        ez = R[:, 2]
        r_te = -0.5 * self.length * ez
        tip = p + r_te
        f = [z[3 * i:3 * i + 3] for i in range(3)]
        xi, fn = z[9], z[10]
        n = ca.DM(self.n)

        # fingers: inverse dynamics with the contact force, contact point kinematics
        res_f, c_fin, v_fin, a_fin = [], [], [], []
        for i, fname in enumerate(self.fingers):
            sl = slice(4 * i, 4 * i + 4)
            tid, c, vc, ac, axes, origins = self.rnea(ca, fname, q[sl], dq[sl], ddq[sl], ca.SX(self.p_local[i]))
            # the finger feels -f_i at c: generalised force -u_k . ((c - o_k) x f_i)
            Qf = ca.vertcat(*[ca.dot(axes[k], ca.cross(c - origins[k], f[i])) for k in range(4)])
            res_f.append(tid + self.damping * dq[sl] - tau[sl] + Qf)
            c_fin.append(c)
            v_fin.append(vc)
            a_fin.append(ac)
        # pen points
        rs = [R @ ca.DM(self.s_body[i]) for i in range(3)]
        c_pen = [p + rs[i] for i in range(3)]
        v_pen = [v + ca.cross(w, rs[i]) for i in range(3)]
        a_pen = [a + ca.cross(al, rs[i]) + ca.cross(w, ca.cross(w, rs[i])) for i in range(3)]
        er = [R @ ca.DM(self.er_body[i]) for i in range(3)]
        # palm
        dk = ca.DM(self.k_palm) - p
        dperp = dk - ca.dot(dk, ez) * ez
        dn = ca.sqrt(ca.dot(dperp, dperp))
        x_o = dperp / dn
        p_r = ca.DM(self.k_palm) - self.R_palm * x_o
        c_palm = ca.dot(dperp, dperp) - self.rho ** 2
        qdot = 0.5 * ca.vertcat(-ca.dot(w, qt[1:]), qt[0] * w + ca.cross(w, qt[1:]))
        xpen = ca.vertcat(p, qt, v, w)
        xpen_d = ca.vertcat(v, qdot, a, al)
        cd_palm = ca.jtimes(c_palm, xpen, xpen_d)
        cdd_palm = ca.jtimes(cd_palm, xpen, xpen_d)
        # paper
        v_tip = v + ca.cross(w, r_te)
        a_tip = a + ca.cross(al, r_te) + ca.cross(w, ca.cross(w, r_te))
        c_paper = ca.dot(n, tip - ca.DM(self.paper_origin))
        c_all = ca.vertcat(*[c_fin[i] - c_pen[i] for i in range(3)], c_palm, c_paper)
        cdot = ca.vertcat(*[v_fin[i] - v_pen[i] for i in range(3)], cd_palm, ca.dot(n, v_tip))
        cddot = ca.vertcat(*[a_fin[i] - a_pen[i] for i in range(3)], cdd_palm, ca.dot(n, a_tip))
        vt = v_tip - ca.dot(n, v_tip) * n
        ffric = -(self.c0 / ca.sqrt(ca.dot(vt, vt) + self.eps_v ** 2) + self.cv) * vt
        I_w = R @ ca.diag(ca.DM(self.I_body)) @ R.T

        def pen_res(down: bool):
            Fp = (fn * n + ffric) if down else ca.SX.zeros(3)
            Ftot = f[0] + f[1] + f[2] - xi * x_o + Fp + self.mass * ca.DM(self.gravity)
            Mo = ca.cross(rs[0], f[0]) + ca.cross(rs[1], f[1]) + ca.cross(rs[2], f[2])
            Mo = Mo + ca.cross(p_r - p, -xi * x_o) + ca.cross(r_te, Fp)
            return ca.vertcat(self.mass * a - Ftot, I_w @ al + ca.cross(w, I_w @ w) - Mo)

        kin_res = ca.vertcat(xd[IQ] - dq, xd[IP] - v, xd[IQT] - qdot)
        for down in (True, False):
            nc = 11 if down else 10
            res = ca.vertcat(kin_res, *res_f, pen_res(down), cddot[:nc])
            setattr(self, "F_res_down" if down else "F_res_up",
                    ca.Function("res_down" if down else "res_up", [x, xd, tau, z], [res]))
        # friction cones: g <= 0 (3), c_r (3)
        cone, cr = [], []
        for i in range(3):
            c_r = -ca.dot(er[i], f[i])
            ft = f[i] + c_r * er[i]
            # convex smooth form of the exact cone: sqrt(|f_t|^2 + eps^2) <= mu c_r implies
            # |f_t| <= mu c_r (conservative by at most eps = CONE_EPS N)
            cone.append(ca.sqrt(ca.dot(ft, ft) + CONE_EPS ** 2) - self.mu * c_r)
            cr.append(c_r)
        self.F_cone = ca.Function("cone", [x, z], [ca.vertcat(*cone), ca.vertcat(*cr)])
        self.F_c = ca.Function("c", [x], [c_all, cdot])
        self.F_cdd = ca.Function("cdd", [x, xd], [cddot])
        self.F_tip = ca.Function("tip", [x], [tip, v_tip])
        self.F_fric = ca.Function("fric", [x], [ffric])
        self.F_geom = ca.Function("geom", [x], [ca.horzcat(*c_pen), x_o, p_r, ca.horzcat(*er), R])
        # sphere gap: fingertip sphere centre distance to the pen axis minus (r + r_tip)
        gaps = []
        for i, fname in enumerate(self.fingers):
            cen = self.kin.fk_tip[fname](q[4 * i:4 * i + 4])
            dd = cen - p
            dp = dd - ca.dot(dd, ez) * ez
            gaps.append(ca.sqrt(ca.dot(dp, dp)) - (self.radius + self.r_tip))
        self.F_gap = ca.Function("gap", [x], [ca.vertcat(*gaps)])
        self.sym = dict(x=x, xd=xd, tau=tau, z=z)

    @staticmethod
    def _quat_mat(ca, q):
        w_, x_, y_, z_ = q[0], q[1], q[2], q[3]
        return ca.vertcat(
            ca.horzcat(1 - 2 * (y_ * y_ + z_ * z_), 2 * (x_ * y_ - w_ * z_), 2 * (x_ * z_ + w_ * y_)),
            ca.horzcat(2 * (x_ * y_ + w_ * z_), 1 - 2 * (x_ * x_ + z_ * z_), 2 * (y_ * z_ - w_ * x_)),
            ca.horzcat(2 * (x_ * z_ - w_ * y_), 2 * (y_ * z_ + w_ * x_), 1 - 2 * (x_ * x_ + y_ * y_)),
        )

    # ---------------------------------------------------------------- numpy forward dynamics
    def forward_np(self, x: np.ndarray, tau: np.ndarray, z: np.ndarray, f_paper: np.ndarray) -> np.ndarray:
        """ẋ for given torques, forces ``z = (f (9), ξ, ·)`` and total paper force (3) —
        an independent explicit implementation (numpy linear solves), for re-integration."""
        q, dq = x[IQ], x[IDQ]
        p, qt, v, w = x[IP], x[IQT], x[IV], x[IW]
        R = quat_to_mat_np(qt)
        ez = R[:, 2]
        tip = p - 0.5 * self.length * ez
        xd = np.zeros(NX)
        xd[IQ] = dq
        for i, fn_ in enumerate(self.fingers):
            qi, dqi = q[4 * i:4 * i + 4], dq[4 * i:4 * i + 4]
            M = np.asarray(self.kin.mass[fn_](qi))
            b = np.asarray(self.kin.bias[fn_](qi, dqi)).reshape(4)
            J = np.asarray(self.kin.jac_point[fn_](qi, self.p_local[i]))
            rhs = tau[4 * i:4 * i + 4] - b - self.damping * dqi - J.T @ z[3 * i:3 * i + 3]
            xd[12 + 4 * i:16 + 4 * i] = np.linalg.solve(M, rhs)
        dk = self.k_palm - p
        dperp = dk - (dk @ ez) * ez
        x_o = dperp / np.linalg.norm(dperp)
        p_r = self.k_palm - self.R_palm * x_o
        fs = z[:9].reshape(3, 3)
        F = fs.sum(axis=0) - z[9] * x_o + f_paper + self.mass * self.gravity
        Mo = sum(np.cross(p + R @ self.s_body[i] - p, fs[i]) for i in range(3))
        Mo = Mo + np.cross(p_r - p, -z[9] * x_o) + np.cross(tip - p, f_paper)
        I_w = R @ np.diag(self.I_body) @ R.T
        xd[IP] = v
        xd[IQT] = quat_dot_np(qt, w)
        xd[IV] = F / self.mass
        xd[IW] = np.linalg.solve(I_w, Mo - np.cross(w, I_w @ w))
        return xd


# --------------------------------------------------------------------------------------
# Time grid and initial guess
# --------------------------------------------------------------------------------------
@dataclass
class Grid:
    """Knots ``t`` (N+1), collocation/stage times ``tc`` (N, d), interval modes ``down`` (N)."""

    t: np.ndarray
    tau_c: np.ndarray          # (d,) collocation/stage points in [0, 1]
    tc: np.ndarray
    down: np.ndarray
    h: float

    @property
    def N(self) -> int:
        return len(self.t) - 1


def collocation_tables(d: int):
    """Radau IIA: points ``τ`` (d,), derivative matrix ``C`` ((d+1), d) (row r: basis r
    incl. τ_0 = 0, column j: at τ_j), quadrature weights ``B`` (d,)."""
    import casadi as ca

    tau = np.array(ca.collocation_points(d, "radau"), float)
    tr = np.concatenate([[0.0], tau])
    C = np.zeros((d + 1, d))
    B = np.zeros(d + 1)
    for r in range(d + 1):
        p = np.poly1d([1.0])
        for s in range(d + 1):
            if s != r:
                p *= np.poly1d([1.0, -tr[s]]) / (tr[r] - tr[s])
        dp = np.polyder(p)
        for j in range(d):
            C[r, j] = dp(tau[j])
        B[r] = np.polyint(p)(1.0)
    return tau, C, B[1:]


def make_grid(plan, settings: OCPSettings) -> Grid:
    N = int(settings.n_intervals)
    T = float(plan.duration)
    t = np.linspace(0.0, T, N + 1)
    h = T / N
    if settings.transcription == "collocation":
        tau = collocation_tables(settings.degree)[0]
    else:
        tau = np.array([0.0, 0.5, 0.5, 1.0])
    tc = t[:-1, None] + h * tau[None, :]
    probe = np.concatenate([t[:-1, None], tc, t[1:, None], (t[:-1] + 0.5 * h)[:, None]], axis=1)
    _, _, _, pen = plan.sample(probe.reshape(-1))
    down = np.all(np.asarray(pen).reshape(probe.shape), axis=1)
    return Grid(t, tau, tc, down, h)


@dataclass
class Guess:
    """Trajectory guess at arbitrary times: states (n, 37), forces (n, 11), torques (n, 12)."""

    x: np.ndarray
    z: np.ndarray
    tau: np.ndarray
    source: str


def _static_guess(pb: Problem, times: np.ndarray, lp_csv: Path | None) -> Guess:
    """IK along the path (pen pose from the writing pose map, sphere pivot; fingertip
    spheres on the grasp's contacts) and forces from the RICH LP: the run's logged
    forces (``lp_csv``, interpolated in time) if given, else the LP solved here."""
    import pandas as pd

    from rich_ocp import rich as R_
    from rich_ocp import wrench as W
    from rich_ocp.hand import ik_tip

    reg = pb.reg
    pm = W.PoseMap(W.PenModel.from_registration(reg), W.Pivot.from_registration(reg, "sphere"), "exact")
    P, V, A, pen = pb.plan.sample(times)
    n = len(times)
    X = np.zeros((n, NX))
    qprev = pb.q_grasp.reshape(3, 4).copy()
    motions = []
    for k in range(n):
        mo = pm(P[k], V[k], A[k])
        motions.append(mo)
        R = mo.R
        for i, f in enumerate(pb.fingers):
            c = mo.p_o + R @ pb.s_body[i]
            cen = c + pb.r_tip * (R @ pb.er_body[i])
            qi, _ = ik_tip(pb.desc, f, cen, q0=qprev[i])
            qprev[i] = qi
        X[k, IQ] = qprev.reshape(-1)
        X[k, IP] = mo.p_o
        X[k, IQT] = mat_to_quat_np(R)
        X[k, IV] = mo.v_o
        X[k, IW] = mo.omega
    for j in range(12):
        X[:, 12 + j] = np.gradient(X[:, j], times) if n > 2 else 0.0
    X[0, IDQ] = 0.0
    Z = np.zeros((n, NZ))
    src = "ik+lp"
    if lp_csv is not None:
        df = pd.read_csv(lp_csv)
        tt = df["t"].to_numpy()
        for j, col in enumerate([f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"] + ["xi_pred"]):
            Z[:, j] = np.interp(times, tt, df[col].to_numpy())
        src = f"ik+{Path(lp_csv).name}"
    else:
        dw = W.DesiredWrench(pm, pb.gravity, pb.n, 0.5, pb.c0, pb.cv, pb.eps_v)
        lp = R_.ForceLP(pb.mu, pb.c_max)
        for k in range(n):
            mo = motions[k]
            out = dw(P[k], V[k], A[k], bool(pen[k]), mo.p_o, mo.R, mo.v_o, mo.omega)
            contacts = mo.p_o + pb.s_body @ mo.R.T
            p_r = pm.contact_point(mo.p_o, mo.R[:, 2])
            x_o = R_.object_frame(mo.R[:, 2], mo.p_o, p_r)[0]
            w_t, xi = R_.reduced_wrench(out.w_d, contacts, mo.p_o, out.tip, p_r, x_o, rich=True)
            res = lp.solve(contacts, mo.p_o, mo.p_o, mo.R[:, 2], w_t)
            Z[k, :9] = res.f
            Z[k, 9] = xi
    Z[:, 10] = np.where(pen, 0.5, 0.0)
    Tq = np.zeros((n, 12))
    for k in range(n):
        for i, f in enumerate(pb.fingers):
            qi = X[k, 4 * i:4 * i + 4]
            g = np.asarray(pb.kin.gravity[f](qi)).reshape(4)
            J = np.asarray(pb.kin.jac_point[f](qi, pb.p_local[i]))
            Tq[k, 4 * i:4 * i + 4] = g + J.T @ Z[k, 3 * i:3 * i + 3]
    return Guess(X, Z, np.clip(Tq, -pb.tau_max, pb.tau_max), src)


def initial_guess(pb: Problem, grid: Grid, lp_csv: Path | None = None) -> tuple[Guess, Guess]:
    """The guess at the knots (IK along the path, forces from the LP) and, linearly
    interpolated in time, at the collocation points / RK4 stages."""
    gk = _static_guess(pb, grid.t, lp_csv)
    tc = grid.tc.reshape(-1)

    def interp(A):
        return np.column_stack([np.interp(tc, grid.t, A[:, j]) for j in range(A.shape[1])])

    xc = interp(gk.x)
    xc[:, IQT] /= np.linalg.norm(xc[:, IQT], axis=1, keepdims=True)
    return gk, Guess(xc, interp(gk.z), interp(gk.tau), gk.source)


# --------------------------------------------------------------------------------------
# Transcription
# --------------------------------------------------------------------------------------
class _Cons:
    def __init__(self):
        self.g: list = []
        self.lb: list[np.ndarray] = []
        self.ub: list[np.ndarray] = []
        self.kind: list[np.ndarray] = []
        self.n = 0
        self.kinds: dict[str, int] = {}

    def add(self, expr, lb, ub, kind: str) -> None:
        m = int(expr.numel())
        self.g.append(expr)
        self.lb.append(np.broadcast_to(np.asarray(lb, float), (m,)).copy())
        self.ub.append(np.broadcast_to(np.asarray(ub, float), (m,)).copy())
        code = self.kinds.setdefault(kind, len(self.kinds))
        self.kind.append(np.full(m, code))
        self.n += m


@dataclass
class NLP:
    """The transcribed problem: SX NLP dict, bounds, guess and index maps."""

    nlp: dict
    lbx: np.ndarray
    ubx: np.ndarray
    x0: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    gkind: np.ndarray
    kinds: dict
    idx: dict
    grid: Grid
    build_s: float


def transcribe(pb: Problem, grid: Grid, guess: tuple) -> NLP:
    """Transcribe ``pb`` on ``grid`` into one NLP for IPOPT.

    The model functions (:class:`Problem`'s residuals, cones, tip) are SX functions — fully
    expanded scalar graphs with their exact sparse derivatives; the NLP evaluates them at
    all collocation points (RK4 stages) at once through ``Function.map``, so each one (and
    its Jacobian and Hessian) is generated once instead of N·d times. ``guess = (Guess at
    grid.t, Guess at grid.tc)``.

    * ``collocation``: Radau IIA of degree d; states at the knots and the collocation
      points, forces at the collocation points, torques constant per interval.
    * ``multiple_shooting``: one classical RK4 step per interval; the stage accelerations
      (18) and forces (11) of the four stages are NLP variables, so the index-1 DAE
      (dynamics and ``c̈ = 0``) holds at every stage and the knot defect is the RK4 update.
    """
    import casadi as ca

    t0 = time.perf_counter()
    st = pb.settings
    ms = st.transcription == "multiple_shooting"
    N, h = grid.N, grid.h
    d = len(grid.tau_c)
    gk, gc = guess
    nd = N * d
    Xk = ca.MX.sym("X", NX, N + 1)
    U = ca.MX.sym("U", 12, N)
    Z = ca.MX.sym("Z", NZ, nd)
    S = ca.MX.sym("A" if ms else "Xc", 18 if ms else NX, nd)
    w = ca.veccat(Xk, S, Z, U)
    # bounds and guess, in the same layout
    xlb = np.full((N + 1, NX), -np.inf)
    xub = np.full((N + 1, NX), np.inf)
    xlb[:, IQ], xub[:, IQ] = pb.q_lo, pb.q_hi
    xlb[:, IQT], xub[:, IQT] = -1.0, 1.0
    for sl in (IDQ, IV, IW):
        xlb[0, sl] = xub[0, sl] = 0.0
    x0k = gk.x.copy()
    x0k[0, IDQ] = x0k[0, IV] = x0k[0, IW] = 0.0
    if ms:
        slb, sub_ = np.full((nd, 18), -np.inf), np.full((nd, 18), np.inf)
        s0 = np.zeros((nd, 18))
    else:
        slb, sub_ = np.tile(xlb[1], (nd, 1)), np.tile(xub[1], (nd, 1))
        s0 = gc.x
    down_c = np.repeat(grid.down, d)
    zlb = np.zeros((nd, NZ))
    zlb[:, :9] = -np.inf
    zub = np.full((nd, NZ), np.inf)
    zub[~down_c, 10] = 0.0
    z0 = gc.z.copy()
    z0[~down_c, 10] = 0.0
    ulb = np.full((N, 12), -pb.tau_max)
    uub = np.full((N, 12), pb.tau_max)
    u0 = 0.5 * (gk.tau[:-1] + gk.tau[1:])
    lbx = np.concatenate([xlb.ravel(), slb.ravel(), zlb.ravel(), ulb.ravel()])
    ubx = np.concatenate([xub.ravel(), sub_.ravel(), zub.ravel(), uub.ravel()])
    x0 = np.concatenate([x0k.ravel(), s0.ravel(), z0.ravel(), u0.ravel()])

    G = _Cons()
    Ur = ca.repmat(U, d, 1)
    Ur = ca.reshape(Ur, 12, nd)  # torque of each collocation point's interval
    # collocation / stage states and derivatives (37 x nd)
    if ms:
        a_rk = [[], [0.5], [0.0, 0.5], [0.0, 0.0, 1.0]]
        b_rk = np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6])
        # stage states: xs_j = x_k + h sum_r a_jr K_r, K_r = (kin(xs_r), A_r)
        Xs_list, K_list = [], []
        Xstart = Xk[:, :N]
        Sr = [S[:, j::d] for j in range(d)]
        for j in range(4):
            xs = Xstart
            for r, a in enumerate(a_rk[j]):
                if a:
                    xs = xs + h * a * K_list[r]
            qt, om = xs[IQT, :], xs[IW, :]
            qd = 0.5 * ca.vertcat(-ca.sum1(om * qt[1:, :]),
                                  ca.repmat(qt[0, :], 3, 1) * om + _cross_cols(om, qt[1:, :]))
            K = ca.vertcat(xs[IDQ, :], Sr[j][:12, :], xs[IV, :], qd, Sr[j][12:18, :])
            Xs_list.append(xs)
            K_list.append(K)
        # interleave to point order (k, j)
        Xpts = ca.reshape(ca.vertcat(*Xs_list), NX, nd)
        XDpts = ca.reshape(ca.vertcat(*K_list), NX, nd)
        xnext = Xstart + h * sum(b_rk[j] * K_list[j] for j in range(4))
        G.add(ca.vec(Xk[:, 1:] - xnext), 0.0, 0.0, "defect")
        quad = np.tile(b_rk, N) * h
        nkin = 19
    else:
        _, Cm, Bq = collocation_tables(d)
        Xpts = S
        XD = []
        for j in range(d):
            xd = Cm[0, j] * Xk[:, :N]
            for r in range(1, d + 1):
                xd = xd + Cm[r, j] * S[:, r - 1::d]
            XD.append(xd / h)
        XDpts = ca.reshape(ca.vertcat(*XD), NX, nd)
        G.add(ca.vec(Xk[:, 1:] - S[:, d - 1::d]), 0.0, 0.0, "defect")  # Radau: τ_d = 1
        quad = np.tile(Bq, N) * h
        nkin = 0
    # dynamics at the points, mapped per mode
    idown = np.flatnonzero(down_c)
    iup = np.flatnonzero(~down_c)
    for ids, F in ((idown, pb.F_res_down), (iup, pb.F_res_up)):
        if len(ids) == 0:
            continue
        sel = ca.DM(list(map(int, ids)))
        r = F.map(len(ids))(Xpts[:, ids.tolist()], XDpts[:, ids.tolist()], Ur[:, ids.tolist()], Z[:, ids.tolist()])
        G.add(ca.vec(r[nkin:, :]), 0.0, 0.0, "dynamics")
    cone, cr = pb.F_cone.map(nd)(Xpts, Z)
    G.add(ca.vec(cone), -np.inf, 0.0, "friction_cone")
    G.add(ca.vec(cr), 0.0, pb.c_max, "normal_force")
    if len(iup):
        tip_up, _ = pb.F_tip.map(len(iup))(Xpts[:, iup.tolist()])
        G.add(ca.vec(ca.mtimes(ca.DM(pb.n).T, tip_up) - float(pb.n @ pb.paper_origin)), 0.0, np.inf, "tip_above_paper")
    # initial state
    c0, _ = pb.F_c(Xk[:, 0])
    G.add(c0 if grid.down[0] else c0[:10], 0.0, 0.0, "holonomic_t0")
    G.add(ca.sumsqr(Xk[IQT, 0]) - 1.0, 0.0, 0.0, "quat_norm_t0")
    # servo: the tip follows the path at the knots (position; velocity from k = 1)
    P, Vel, _, _ = pb.plan.sample(grid.t)
    e1, e2 = _plane_basis(pb.n)
    tipk, vtipk = pb.F_tip.map(N + 1)(Xk)
    for k in range(N + 1):
        full = (k == 0 and not grid.down[0]) or (k > 0 and not grid.down[k - 1])
        T = np.vstack([e1, e2, pb.n]) if full else np.vstack([e1, e2])
        G.add(ca.mtimes(ca.DM(T), tipk[:, k] - ca.DM(P[k])), 0.0, 0.0, "tip_path")
        if k > 0:
            G.add(ca.mtimes(ca.DM(T), vtipk[:, k] - ca.DM(Vel[k])), 0.0, 0.0, "tip_path_vel")
    # cost
    qw = ca.DM(quad).T
    J = st.w_tau * ca.sum2(ca.sum1(Ur ** 2) * qw) + st.w_force * ca.sum2(ca.sum1(Z[:9, :] ** 2) * qw)
    if st.w_reg > 0:
        J = J + st.w_reg * ca.sum2((ca.sum1(Xpts[IDQ, :] ** 2) + ca.sum1(Xpts[IW, :] ** 2)) * qw)
    if st.w_dtau > 0 and N > 1:
        J = J + st.w_dtau * ca.sumsqr(U[:, 1:] - U[:, :-1])
    nlp = {"x": w, "f": J, "g": ca.vertcat(*G.g)}
    sizes = {"X": (N + 1, NX), "S": (nd, 18 if ms else NX), "Z": (nd, NZ), "U": (N, 12)}
    return NLP(nlp, lbx, ubx, x0, np.concatenate(G.lb), np.concatenate(G.ub),
               np.concatenate(G.kind), {v: k for k, v in G.kinds.items()}, sizes, grid,
               time.perf_counter() - t0)


def _cross_cols(a, b):
    import casadi as ca

    return ca.vertcat(a[1, :] * b[2, :] - a[2, :] * b[1, :],
                      a[2, :] * b[0, :] - a[0, :] * b[2, :],
                      a[0, :] * b[1, :] - a[1, :] * b[0, :])


def _plane_basis(n):
    e1 = np.cross(n, [1.0, 0.0, 0.0])
    if np.linalg.norm(e1) < 0.5:
        e1 = np.cross(n, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


# --------------------------------------------------------------------------------------
# Solver
# --------------------------------------------------------------------------------------
@dataclass
class Solution:
    """Unpacked optimum on the grid."""

    X: np.ndarray              # (N+1, 37) knots
    Xc: np.ndarray | None      # (N, d, 37) collocation states (collocation only)
    Z: np.ndarray              # (N, d, 11) forces at the collocation points / RK4 stages
    U: np.ndarray              # (N, 12) torques
    w: np.ndarray              # raw NLP vector
    g: np.ndarray              # constraint values
    stats: dict
    objective: float
    solve_s: float
    build_s: float


def solve(pb: Problem, nlp: NLP) -> Solution:
    """IPOPT on the transcribed NLP (exact Hessian of the SX Lagrangian)."""
    import casadi as ca

    st = pb.settings
    opts = {
        "ipopt.tol": st.tol,
        "ipopt.constr_viol_tol": st.constr_viol_tol,
        "ipopt.max_iter": st.max_iter,
        "ipopt.print_level": st.print_level,
        "ipopt.linear_solver": st.linear_solver,
        "ipopt.mu_strategy": "adaptive",
        "ipopt.sb": "yes",
        "print_time": False,
        "expand": True,
    }
    t0 = time.perf_counter()
    S = ca.nlpsol("ocp", "ipopt", nlp.nlp, opts)
    tb = time.perf_counter() - t0
    t1 = time.perf_counter()
    r = S(x0=nlp.x0, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    ts = time.perf_counter() - t1
    stats = dict(S.stats())
    wv = np.asarray(r["x"]).reshape(-1)
    N = nlp.grid.N
    d = len(nlp.grid.tau_c)
    parts, off = {}, 0
    for key in ("X", "S", "Z", "U"):
        rows, cols = nlp.idx[key]
        parts[key] = wv[off:off + rows * cols].reshape(rows, cols)
        off += rows * cols
    X, U = parts["X"], parts["U"]
    Z = parts["Z"].reshape(N, d, NZ)
    Xc = parts["S"].reshape(N, d, -1) if pb.settings.transcription == "collocation" else None
    return Solution(X, Xc, Z, U, wv, np.asarray(r["g"]).reshape(-1), stats,
                    float(r["f"]), ts, nlp.build_s + tb)


# --------------------------------------------------------------------------------------
# Verification
# --------------------------------------------------------------------------------------
def _lagrange_basis(nodes: np.ndarray, s: float) -> np.ndarray:
    out = np.ones(len(nodes))
    for r in range(len(nodes)):
        for q in range(len(nodes)):
            if q != r:
                out[r] *= (s - nodes[q]) / (nodes[r] - nodes[q])
    return out


def reintegrate(pb: Problem, grid: Grid, sol: Solution, refine: int = 10) -> dict:
    """Re-integrate every interval from its knot with the optimal torques and forces on a
    ``refine``× finer grid (classical RK4 in numpy on :meth:`Problem.forward_np`, an explicit
    implementation independent of the transcription's implicit residuals).

    Forces inside an interval: collocation — the polynomial through the collocation-point
    values (degree d−1; the paper force includes the friction law evaluated at the
    collocation states); multiple shooting — the RK4 stage values (quadratic through stage
    1, the mean of stages 2–3, stage 4). Returns the per-interval end-point gaps."""
    N, h = grid.N, grid.h
    d = len(grid.tau_c)
    # paper force at the points
    Fp = np.zeros((N, d, 3))
    for k in range(N):
        if not grid.down[k]:
            continue
        for j in range(d):
            xs = sol.Xc[k, j] if sol.Xc is not None else None
            if xs is None:
                continue
            Fp[k, j] = sol.Z[k, j, 10] * pb.n + np.asarray(pb.F_fric(xs)).reshape(3)
    if sol.Xc is None:
        nodes = np.array([0.0, 0.5, 1.0])
    else:
        nodes = grid.tau_c
    gaps = np.zeros((N, 4))  # q [rad], dq [rad/s], pen position [m] (COM and tip), pen angle [rad]
    vgap = np.zeros(N)
    for k in range(N):
        x = sol.X[k].copy()
        if sol.Xc is None:
            Zk = np.stack([sol.Z[k, 0], 0.5 * (sol.Z[k, 1] + sol.Z[k, 2]), sol.Z[k, 3]])
            Fk = np.stack([Fp[k, 0], 0.5 * (Fp[k, 1] + Fp[k, 2]), Fp[k, 3]])
        else:
            Zk, Fk = sol.Z[k], Fp[k]
        hs = h / refine

        def f(x_, s):
            L = _lagrange_basis(nodes, s)
            return pb.forward_np(x_, sol.U[k], L @ Zk, L @ Fk)

        s = 0.0
        for _ in range(refine):
            ds = 1.0 / refine
            k1 = f(x, s)
            k2 = f(x + 0.5 * hs * k1, s + 0.5 * ds)
            k3 = f(x + 0.5 * hs * k2, s + 0.5 * ds)
            k4 = f(x + hs * k3, s + ds)
            x = x + hs / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            s += ds
        xn = sol.X[k + 1]
        gaps[k] = [np.abs(x[IQ] - xn[IQ]).max(), np.abs(x[IDQ] - xn[IDQ]).max(),
                   np.abs(x[IP] - xn[IP]).max(), quat_angle(x[IQT], xn[IQT])]
        vgap[k] = max(np.abs(x[IV] - xn[IV]).max(), np.abs(x[IW] - xn[IW]).max())
    return {"q_rad": float(gaps[:, 0].max()), "dq_rad_s": float(gaps[:, 1].max()),
            "pen_pos_m": float(gaps[:, 2].max()), "pen_angle_rad": float(gaps[:, 3].max()),
            "pen_twist": float(vgap.max()), "per_interval": gaps}


def reintegrate_dae(pb: Problem, grid: Grid, sol: Solution, refine: int = 10) -> dict:
    """Re-integrate every interval from its knot with the optimal torques on a ``refine``×
    finer grid, classical RK4 in numpy; at every stage the contact forces (fingertips, palm,
    paper) are the multipliers that keep ``c̈ = 0`` (an explicit index-1 solve: the
    accelerations of :meth:`Problem.forward_np` are affine in the forces), the paper
    friction is eq. (17) at the stage's tip velocity. Returns the end-point gaps per
    interval and the largest difference between these forces and the optimal ones at the
    collocation points."""
    N, h = grid.N, grid.h
    E = np.eye(NZ)

    def solve_z(x, u, down):
        nc = 11 if down else 10
        nz = 11 if down else 10
        ff = np.asarray(pb.F_fric(x)).reshape(3) if down else np.zeros(3)
        a0 = pb.forward_np(x, u, np.zeros(NZ), ff)
        B = np.column_stack([pb.forward_np(x, u, E[i], ff + (pb.n if i == 10 else 0.0)) - a0 for i in range(nz)])
        c0 = np.asarray(pb.F_cdd(x, a0)).reshape(-1)[:nc]
        Jc = np.column_stack([np.asarray(pb.F_cdd(x, a0 + B[:, i])).reshape(-1)[:nc] - c0 for i in range(nz)])
        z = np.linalg.solve(Jc, -c0)
        zz = np.zeros(NZ)
        zz[:nz] = z
        return a0 + B @ z, zz

    gaps = np.zeros((N, 5))
    zdiff = 0.0
    for k in range(N):
        x = sol.X[k].copy()
        hs = h / refine
        u = sol.U[k]
        dn = bool(grid.down[k])
        for _ in range(refine):
            k1, _ = solve_z(x, u, dn)
            k2, _ = solve_z(x + 0.5 * hs * k1, u, dn)
            k3, _ = solve_z(x + 0.5 * hs * k2, u, dn)
            k4, _ = solve_z(x + hs * k3, u, dn)
            x = x + hs / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        xn = sol.X[k + 1]
        gaps[k] = [np.abs(x[IQ] - xn[IQ]).max(), np.abs(x[IDQ] - xn[IDQ]).max(),
                   np.abs(x[IP] - xn[IP]).max(), quat_angle(x[IQT], xn[IQT]),
                   max(np.abs(x[IV] - xn[IV]).max(), np.abs(x[IW] - xn[IW]).max())]
        if sol.Xc is not None:
            for j in range(len(grid.tau_c)):
                _, zj = solve_z(sol.Xc[k, j], u, dn)
                zdiff = max(zdiff, float(np.abs(zj - sol.Z[k, j]).max()))
    return {"q_rad": float(gaps[:, 0].max()), "dq_rad_s": float(gaps[:, 1].max()),
            "pen_pos_m": float(gaps[:, 2].max()), "pen_angle_rad": float(gaps[:, 3].max()),
            "pen_twist": float(gaps[:, 4].max()), "force_diff_N": zdiff, "per_interval": gaps}
