"""Per-step RICH force controller (Sec. IV, eqs. 2, 6–8, 15–22); no I/O, no MuJoCo stepping.

API (the simulation, ``rich_ocp/sim/``, compiles :func:`fused_graph`; the classes here evaluate it
in Python)
----------------------------------------------------------------------------------------------
::

    ctrl = Controller.from_registration(reg, contacts_world, cfg, rich=True)
    # or Controller(desired_wrench, contacts_local, mu, c_max, rich=True, lp="direct")
    res = ctrl.step(t, p_des, v_des, a_des, pen_down,    # desired tip state (world, SI)
                    p_o, R, v_o, omega,                  # ACTUAL pen state: COM, orientation
                                                         # (3x3, z = axis tip -> back), COM
                                                         # velocity, angular velocity (world)
                    jac=None)                            # (3, 3, 4) fingertip Jacobians
                                                         # (thumb, index, middle) or None
    res.f          # (9,) fingertip forces on the pen, finger order of the registration
    res.tau        # (12,) τ_i = J_iᵀ f_i (zeros when jac is None)

``contacts_world`` are the three fingertip contact points on the pen surface at the
registered pen pose (``grasp/summary.json`` ``optimal.contacts`` or the registration's
``nominal_contacts``); the controller stores them in the pen frame
(``c_i = R0ᵀ (p_i − p_o0)``) and moves them with the actual pen pose at every step:
``p_i = p_o + R c_i``. Everything of one step — the desired wrench, ``ξ*``, the reduced
wrench and the LP — uses that one geometry, which :class:`StepResult` returns (``contacts``,
``com``, ``tip``), so a logged row is self-consistent.

Per step
--------
1. ``w_d`` from :class:`rich_ocp.model.wrench.DesiredWrench` (pose map feedforward + object-level
   PD + gravity + eq. 17 paper force), about the actual COM.
2. Object frame of the actual pose: ``z_o`` = axis, ``p_r`` = palm contact point (fixed
   ``p_r``, or the tangent point for the sphere pivot), ``x_o`` ⊥ ``z_o`` towards ``p_r``.
3. RICH (eqs. 6–8), computed in closed form on 3-vectors (the same formulas as
   :func:`rich_ocp.core.rich.reduced_wrench`, which the tests compare against):
   ``ξ* = max(0, ‖p_e − p_c‖/‖p_r − p_c‖ · x_oᵀ F_d)``, ``w̃ = w_d + ξ* [x_o; (p_r − p_o) × x_o]``.
   RICH is *active* when ``x_oᵀ F_d > 0``. ``rich=False``: ``w̃ = w_d``, ``ξ* = 0`` (the
   predicted ``ξ*`` is still reported as ``xi_rich`` for comparison).
4. LP (eqs. 18–22) by :class:`rich_ocp.core.rich.ForceLP` (DAQP, ``lp="direct"``) or the cvxpy
   reference :class:`rich_ocp.core.rich.ForceLPReference` (``lp="cvxpy"``). Status, never an
   exception: ``optimal`` (d ≥ 0), ``relaxed`` (LP (22) infeasible: the least-violating
   solution of ``docs/conventions.md``, "Statuses", with ``d < 0``), ``fallback`` (even that
   infeasible: all rows weighted),
   ``failed`` (solver error: ``f = G_f^# w̃``, ``d = NaN``). ``G_f f = w̃`` holds in every case.
5. ``τ_i = J_iᵀ f_i`` (the finger pushes the pen with ``f_i``) when Jacobians are given.

:class:`TipJacobians` computes the (3, 3, 4) fingertip Jacobians from a MuJoCo model/data
(``mj_jacSite`` at ``<finger>_tip_site``), for the hand mode or an IK posture.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rich_ocp.model.registration import Registration

import math
from dataclasses import dataclass

import numpy as np

from rich_ocp.core import rich
from rich_ocp.model.wrench import (
    DesiredWrench,
    PoseMap,
    build_desired_wrench,
    cross3,
)

__all__ = ["StepResult", "Controller", "TipJacobians", "LP_PATHS", "STATUSES", "fused_graph"]

LP_PATHS = ("direct", "cvxpy")
STATUSES = ("optimal", "relaxed", "fallback", "failed", "tie_break_failed")


@dataclass
class StepResult:
    """Everything one control step computed (world frame, SI; forces on the pen)."""

    t: float
    tip_des: np.ndarray      # (3,) desired tip
    tip: np.ndarray          # (3,) actual tip (from the actual pen pose)
    pen_down: bool
    contacts: np.ndarray     # (3, 3) fingertip contact points of this step
    com: np.ndarray          # (3,) pen COM of this step
    p_r: np.ndarray          # (3,) palm contact point used by RICH
    x_o: np.ndarray          # (3,) object-frame x axis (towards p_r)
    z_o: np.ndarray          # (3,) pen axis
    w_d: np.ndarray          # (6,) desired wrench about com
    w_fb: np.ndarray         # (6,) feedback part of w_d
    w_tilde: np.ndarray      # (6,) wrench the fingers produce (reduced if rich)
    xi_pred: float           # ξ* used (0 without RICH)
    xi_rich: float           # ξ* eq. (6) regardless of the variant
    rich_active: bool        # x_oᵀ F_d > 0
    f: np.ndarray            # (9,) fingertip forces
    f_norm: np.ndarray       # (3,) magnitudes
    d: float                 # LP margin
    lp_status: str
    tau: np.ndarray          # (12,) joint torques (zeros without Jacobians)
    tip_des_pose_R: np.ndarray  # (3,3) desired pen orientation (pose map)


class Controller:
    """The per-step RICH LP controller (see the module docstring)."""

    def __init__(self, dw: DesiredWrench, contacts_local, mu: float, c_max: float,
                 rich_on: bool = True, lp: str = "direct", fused: bool = True, tie_delta: float | None = None):
        if lp not in LP_PATHS:
            raise ValueError(f"controller lp: {lp!r} is not one of {list(LP_PATHS)}")
        self.dw = dw
        self.pm: PoseMap = dw.pm
        self.c_local = np.asarray(contacts_local, float).reshape(3, 3)
        self.rich = bool(rich_on)
        self.lp_path = lp
        self.lp = (rich.ForceLP(mu, c_max, tie_delta) if lp == "direct"
                   else rich.ForceLPReference(mu, c_max, tie_delta=tie_delta))
        self.l_c = self.pm.pen.l_c
        self.counts = {s: 0 for s in STATUSES}
        self.fused = _Fused(dw, self.c_local, mu, c_max, self.rich) if (fused and lp == "direct") else None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_registration(cls, reg: Registration, contacts_world, cfg, rich_on: bool = True,
                          lp: str = "direct", inertia=None) -> Controller:
        """Build from ``registration.json`` and a :class:`rich_ocp.config.Config` (blocks
        ``paper``, ``friction``, ``wrench``). ``contacts_world`` at the registered pose."""
        dw = build_desired_wrench(reg, cfg, inertia)
        c_local = cls.to_pen_frame(contacts_world, dw.pen.R0, np.asarray(reg.pen_com, float))
        tie = None if cfg.sim.lp_tie_break == "none" else cfg.sim.lp_tie_break_delta_N
        return cls(dw, c_local, cfg.friction.mu, cfg.friction.c_max, rich_on, lp, tie_delta=tie)

    @staticmethod
    def to_pen_frame(contacts_world, R0, p_o0) -> np.ndarray:
        """Contact points in the pen frame: ``R0ᵀ (p_i − p_o0)`` (3, 3)."""
        return (np.asarray(contacts_world, float) - p_o0) @ np.asarray(R0, float)

    # ------------------------------------------------------------------ per step
    def step(self, t, p_des, v_des, a_des, pen_down, p_o, R, v_o, omega, jac=None,
             w_add=None) -> StepResult:
        """One control step (see the module docstring). ``w_add`` (6,) is added to ``w_d``
        before RICH and the LP (an extra demand, e.g. a disturbance in tests)."""
        if self.fused is not None:
            return self._step_fused(t, p_des, v_des, a_des, pen_down, p_o, R, v_o, omega, jac, w_add)
        return self.step_modules(t, p_des, v_des, a_des, pen_down, p_o, R, v_o, omega, jac, w_add)

    def _step_fused(self, t, p_des, v_des, a_des, pen_down, p_o, R, v_o, omega, jac, w_add) -> StepResult:
        o = self.fused(p_des, v_des, a_des, pen_down, p_o, R, v_o, omega, w_add)
        M = o[39:93].reshape(18, 3, order="F")
        b = o[93:111]
        try:
            x, status = self.lp.solve_rows(M, b)
            f = o[111:120] + o[120:147].reshape(9, 3, order="F") @ x[:3]
            d = float(x[3])
        except Exception:  # noqa: BLE001 - recorded as a failed step, counted
            f, d, status = o[111:120].copy(), float("nan"), "failed"
        self.counts[status] += 1
        F = f.reshape(3, 3)
        fn = np.sqrt((F * F).sum(axis=1))
        if jac is None:
            tau = np.zeros(12)
        else:
            tau = np.concatenate([jac[0].T @ F[0], jac[1].T @ F[1], jac[2].T @ F[2]])
        s = float(o[20])
        return StepResult(float(t), np.array(p_des, float), o[21:24].copy(), bool(pen_down),
                          o[24:33].reshape(3, 3).copy(), np.array(p_o, float), o[33:36].copy(),
                          o[36:39].copy(), R[:, 2].copy(), o[0:6].copy(), o[6:12].copy(),
                          o[12:18].copy(), float(o[18]), float(o[19]), s > 0.0, f, fn, d, status, tau,
                          o[147:156].reshape(3, 3, order="F").copy())

    def step_modules(self, t, p_des, v_des, a_des, pen_down, p_o, R, v_o, omega, jac=None,
                     w_add=None) -> StepResult:
        """The same step computed module by module (``DesiredWrench``, RICH closed form on
        3-vectors, ``ForceLP.solve`` or the cvxpy reference): the readable reference of the
        fused path."""
        p_o = np.asarray(p_o, float)
        R = np.asarray(R, float)
        out = self.dw(p_des, v_des, a_des, pen_down, p_o, R, v_o, omega)
        w_d = out.w_d if w_add is None else out.w_d + np.asarray(w_add, float)
        z = R[:, 2]
        contacts = p_o + self.c_local @ R.T
        p_e = out.tip
        # object frame and palm contact of this pose
        p_r = self.pm.contact_point(p_o, z)
        v = p_r - p_o
        v = v - float(v @ z) * z
        x_o = v / math.sqrt(float(v @ v))
        # RICH, eqs. (6)-(8)
        p_c = (contacts[0] + contacts[1] + contacts[2]) / 3.0
        de, dr = p_e - p_c, p_r - p_c
        ratio = math.sqrt(float(de @ de) / float(dr @ dr))
        s = float(x_o @ w_d[:3])
        xi_rich = max(0.0, ratio * s)
        xi = xi_rich if self.rich else 0.0
        if xi > 0.0:
            w_t = w_d + xi * np.concatenate([x_o, cross3(p_r - p_o, x_o)])
        else:
            w_t = w_d.copy()
        # LP, eqs. (18)-(22)
        try:
            r = self.lp.solve(contacts, p_o, p_o, z, w_t)
            f, d, status = r.f, r.d, r.status
        except Exception:  # noqa: BLE001 - recorded as a failed step, counted
            f = rich.min_norm_solution(contacts, p_o, w_t)
            d, status = float("nan"), "failed"
        self.counts[status] += 1
        fn = np.sqrt((f.reshape(3, 3) ** 2).sum(axis=1))
        if jac is None:
            tau = np.zeros(12)
        else:
            J = np.asarray(jac, float)
            F = f.reshape(3, 3)
            tau = np.concatenate([J[0].T @ F[0], J[1].T @ F[1], J[2].T @ F[2]])
        return StepResult(float(t), np.asarray(p_des, float), p_e, bool(pen_down), contacts, p_o,
                          p_r, x_o, z, w_d, out.w_fb, w_t, xi, xi_rich, s > 0.0, f, fn, float(d),
                          status, tau, out.des.R)


class TipJacobians:
    """Translational fingertip Jacobians (3, 3, 4) of the writing fingers from MuJoCo
    (``mj_jacSite`` at ``<finger>_tip_site``; needs ``mj_kinematics``/``mj_comPos`` done,
    e.g. after ``mj_forward`` or ``mj_step``)."""

    def __init__(self, model, desc, fingers):
        import mujoco

        from rich_ocp.model.hand import joint_dof_adr

        self._mj = mujoco
        self.model = model
        self.sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{f}_tip_site")
                      for f in fingers]
        self.dofs = [joint_dof_adr(model, desc, [f]) for f in fingers]
        self._jp = np.zeros((3, model.nv))
        self.J = np.zeros((3, 3, 4))

    def __call__(self, data) -> np.ndarray:
        for i, (sid, dof) in enumerate(zip(self.sites, self.dofs)):
            self._mj.mj_jacSite(self.model, data, self._jp, None, sid)
            self.J[i] = self._jp[:, dof]
        return self.J


def fused_graph(dw: DesiredWrench, c_local, mu: float, c_max: float, rich_on: bool, p_des, v_des, a_des,
                down, p_o, R, v_o, om, w_add=None) -> dict:
    """Steps 1–3 of :meth:`Controller.step` and the LP's rows as CasADi SX expressions of the
    given symbols (``R`` a 3x3 SX, ``c_local`` (3, 3) numbers or an SX with the contact points
    in the pen frame as rows): the one graph behind the fused controller and the simulation's
    compiled control steps.

    Same formulas as the module-by-module path (``DesiredWrench``, the RICH closed form,
    ``ForceLP.build``): ``f0 = G_f^# w̃`` in closed form, the null space from the contact
    differences orthonormalised by Gram–Schmidt, ``M = A B N_f``, ``b = P − A B f0``. Returns
    ``w_d, w_fb, w_t, xi, xi_rich, s, tip, C (3 points), p_r, x_o, M (18x3), b (18), f0 (9),
    Nf (9x3), Rd, f_e`` (the paper force of eq. 17 that ``w_d`` assumes, 0 while the pen is up)."""
    import casadi as ca

    pm, pen = dw.pm, dw.pen
    Rd, pod, vod, aod, omd, ald = pm.symbolic(p_des, v_des, a_des)
    kp, dp, kr, dr = dw.kp, dw.dp, dw.kr, dw.dr
    z = R[:, 2]
    r_oe = -pen.l_c * z
    tip = p_o + r_oe
    tip_v = v_o + ca.cross(om, r_oe)
    E = Rd @ R.T
    e_R = 0.5 * ca.vertcat(E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1])
    d_alpha = kr * e_R + dr * (omd - om)
    d_tip = kp * (p_des - tip) + dp * (v_des - tip_v)
    d_com = d_tip + ca.cross(d_alpha, -r_oe)
    a_c = aod + d_com
    alpha_c = ald + d_alpha
    Iw = R @ ca.diag(ca.DM(list(pen.inertia))) @ R.T
    F_obj = pen.mass * (a_c - ca.DM(dw.g))
    M_obj = Iw @ alpha_c + ca.cross(om, Iw @ om)
    sv = ca.sqrt(ca.dot(v_des, v_des) + dw.eps**2)
    f_e = down * (dw.f_en * ca.DM(dw.n) - (dw.c0 / sv + dw.cv) * v_des)
    F_d = F_obj - f_e
    M_d = M_obj - ca.cross(r_oe, f_e)
    w_d = ca.vertcat(F_d, M_d)
    if w_add is not None:
        w_d = w_d + w_add                                # an extra demand (tests)
    F_d = w_d[:3]
    w_fb = ca.vertcat(pen.mass * d_com, Iw @ d_alpha)
    # geometry of this pose
    if isinstance(c_local, ca.SX):
        C = [p_o + R @ c_local[i, :].T for i in range(3)]
    else:
        C = [p_o + R @ ca.DM(np.asarray(c_local, float)[i]) for i in range(3)]
    piv = pm.pivot
    if piv.radius == 0.0:
        p_r = ca.DM(piv.p_r)
    else:
        dd = ca.DM(piv.center) - p_o
        perp = dd - ca.dot(dd, z) * z
        p_r = ca.DM(piv.center) - (piv.radius - pen.radius) * perp / ca.norm_2(perp)
    vr = p_r - p_o
    vr = vr - ca.dot(vr, z) * z
    x_o = vr / ca.norm_2(vr)
    p_c = (C[0] + C[1] + C[2]) / 3
    ratio = ca.norm_2(tip - p_c) / ca.norm_2(p_r - p_c)
    s = ca.dot(x_o, F_d)
    xi_rich = ca.fmax(0, ratio * s)
    xi = xi_rich if rich_on else ca.SX(0)
    w_t = w_d + xi * ca.vertcat(x_o, ca.cross(p_r - p_o, x_o))
    # G_f^# w̃ (closed form) and the null space
    r = [Ci - p_c for Ci in C]
    F, Mo = w_t[:3], w_t[3:]
    Mc = Mo - ca.cross(p_c - p_o, F)
    J = ca.SX.zeros(3, 3)
    for ri in r:
        J += ca.dot(ri, ri) * ca.SX.eye(3) - ri @ ri.T
    beta = ca.solve(J, Mc)
    f0 = [F / 3 + ca.cross(beta, ri) for ri in r]
    d12, d13, d23 = C[1] - C[0], C[2] - C[0], C[2] - C[1]
    Z = ca.SX.zeros(3, 1)
    V = [ca.vertcat(d12, -d12, Z), ca.vertcat(d13, Z, -d13), ca.vertcat(Z, d23, -d23)]
    Nc = []
    for vk in V:
        for q in Nc:
            vk = vk - ca.dot(q, vk) * q
        Nc.append(vk / ca.norm_2(vk))
    Nf = ca.horzcat(*Nc)                                   # (9, 3)
    A6 = ca.DM([[1, 0, 0], [-1, 0, 0], [mu, 1, 0], [mu, -1, 0], [mu, 0, 1], [mu, 0, -1]])
    Ms, bs = [], []
    for i in range(3):
        v = C[i] - p_o
        v = v - ca.dot(v, z) * z
        e_r = v / ca.norm_2(v)
        e_t = ca.cross(z, e_r)
        B = ca.horzcat(-e_r, e_t, z).T
        AB = A6 @ B
        Ms.append(AB @ Nf[3 * i:3 * i + 3, :])
        P = ca.DM([0, -c_max, 0, 0, 0, 0])
        bs.append(P - AB @ f0[i])
    return {"w_d": w_d, "w_fb": w_fb, "w_t": w_t, "xi": xi, "xi_rich": xi_rich, "s": s, "tip": tip, "C": C,
            "p_r": p_r, "x_o": x_o, "M": ca.vertcat(*Ms), "b": ca.vertcat(*bs), "f0": ca.vertcat(*f0),
            "Nf": Nf, "Rd": Rd, "f_e": f_e}


class _Fused:
    """:func:`fused_graph` as one CasADi SX function evaluated through its buffer interface
    (one call, no per-op numpy overhead)."""

    N_IN = 3 + 3 + 3 + 1 + 3 + 9 + 3 + 3 + 6

    def __init__(self, dw: DesiredWrench, c_local, mu: float, c_max: float, rich_on: bool):
        import casadi as ca

        x = ca.SX.sym("x", self.N_IN)
        R = ca.reshape(x[13:22], 3, 3)                 # column-major: R[:, j] = Rv[3j:3j+3]
        g = fused_graph(dw, c_local, mu, c_max, rich_on, x[0:3], x[3:6], x[6:9], x[9], x[10:13], R,
                        x[22:25], x[25:28], x[28:34])
        out = ca.vertcat(g["w_d"], g["w_fb"], g["w_t"], g["xi"], g["xi_rich"], g["s"], g["tip"],
                         ca.vertcat(*g["C"]), g["p_r"], g["x_o"], ca.reshape(g["M"], 54, 1), g["b"], g["f0"],
                         ca.reshape(g["Nf"], 27, 1), ca.reshape(g["Rd"], 9, 1))
        self.n_out = out.shape[0]
        self.f = ca.Function("controller_step", [x], [out])
        self.x = np.zeros(self.N_IN)
        self.o = np.zeros(self.n_out)
        self._buf, self._trig = self.f.buffer()
        self._buf.set_arg(0, memoryview(self.x))
        self._buf.set_res(0, memoryview(self.o))

    def __call__(self, p_des, v_des, a_des, pen_down, p_o, R, v_o, omega, w_add=None) -> np.ndarray:
        x = self.x
        x[28:34] = 0.0 if w_add is None else w_add
        x[0:3] = p_des
        x[3:6] = v_des
        x[6:9] = a_des
        x[9] = 1.0 if pen_down else 0.0
        x[10:13] = p_o
        x[13:22] = R.reshape(9, order="F")
        x[22:25] = v_o
        x[25:28] = omega
        self._trig()
        return self.o
