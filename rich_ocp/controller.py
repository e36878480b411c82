"""Per-step RICH force controller (Sec. IV, eqs. 2, 6–8, 15–22); no I/O, no MuJoCo stepping.

API (used by ``sim.py`` for the object mode and by ``sim_hand.py`` for the hand mode)
-------------------------------------------------------------------------------------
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
1. ``w_d`` from :class:`rich_ocp.wrench.DesiredWrench` (pose map feedforward + object-level
   PD + gravity + eq. 17 paper force), about the actual COM.
2. Object frame of the actual pose: ``z_o`` = axis, ``p_r`` = palm contact point (fixed
   ``p_r``, or the tangent point for the sphere pivot), ``x_o`` ⊥ ``z_o`` towards ``p_r``.
3. RICH (eqs. 6–8), computed in closed form on 3-vectors (the same formulas as
   :func:`rich_ocp.rich.reduced_wrench`, which the tests compare against):
   ``ξ* = max(0, ‖p_e − p_c‖/‖p_r − p_c‖ · x_oᵀ F_d)``, ``w̃ = w_d + ξ* [x_o; (p_r − p_o) × x_o]``.
   RICH is *active* when ``x_oᵀ F_d > 0``. ``rich=False``: ``w̃ = w_d``, ``ξ* = 0`` (the
   predicted ``ξ*`` is still reported as ``xi_rich`` for comparison).
4. LP (eqs. 18–22) by :class:`rich_ocp.rich.ForceLP` (DAQP, ``lp="direct"``) or the cvxpy
   reference :class:`rich_ocp.rich.ForceLPReference` (``lp="cvxpy"``). Status, never an
   exception: ``optimal`` (d ≥ 0), ``relaxed`` (LP (22) infeasible: NOTES' least-violating
   solution with ``d < 0``), ``fallback`` (even that infeasible: all rows weighted),
   ``failed`` (solver error: ``f = G_f^# w̃``, ``d = NaN``). ``G_f f = w̃`` holds in every case.
5. ``τ_i = J_iᵀ f_i`` (the finger pushes the pen with ``f_i``) when Jacobians are given.

:class:`TipJacobians` computes the (3, 3, 4) fingertip Jacobians from a MuJoCo model/data
(``mj_jacSite`` at ``<finger>_tip_site``), for the hand mode or an IK posture.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rich_ocp import rich
from rich_ocp.wrench import (
    DesiredWrench,
    FeedbackGains,
    PenModel,
    Pivot,
    PoseMap,
    cross3,
)

__all__ = ["StepResult", "Controller", "TipJacobians", "LP_PATHS", "STATUSES"]

LP_PATHS = ("direct", "cvxpy")
STATUSES = ("optimal", "relaxed", "fallback", "failed")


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
                 rich_on: bool = True, lp: str = "direct"):
        if lp not in LP_PATHS:
            raise ValueError(f"controller lp: {lp!r} is not one of {list(LP_PATHS)}")
        self.dw = dw
        self.pm: PoseMap = dw.pm
        self.c_local = np.asarray(contacts_local, float).reshape(3, 3)
        self.rich = bool(rich_on)
        self.lp_path = lp
        self.lp = rich.ForceLP(mu, c_max) if lp == "direct" else rich.ForceLPReference(mu, c_max)
        self.l_c = self.pm.pen.l_c
        self.counts = {s: 0 for s in STATUSES}

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_registration(cls, reg: dict, contacts_world, cfg, rich_on: bool = True,
                          lp: str = "direct", inertia=None) -> Controller:
        """Build from ``registration.json`` and a :class:`rich_ocp.config.Config` (blocks
        ``paper``, ``friction``, ``wrench``). ``contacts_world`` at the registered pose."""
        pen = PenModel.from_registration(reg, inertia)
        pivot = Pivot.from_registration(reg, cfg.wrench.pivot)
        pm = PoseMap(pen, pivot, cfg.wrench.model)
        n = np.asarray(cfg.paper.normal, float)
        n = n / np.linalg.norm(n)
        g = -cfg.paper.gravity * n if cfg.wrench.gravity else np.zeros(3)
        w = cfg.wrench
        gains = FeedbackGains(w.pos_hz, w.pos_zeta, w.rot_hz, w.rot_zeta)
        dw = DesiredWrench(pm, g, n, cfg.paper.normal_force, cfg.paper.c0, cfg.paper.cv,
                           cfg.paper.eps_v, gains)
        c_local = cls.to_pen_frame(contacts_world, pen.R0, np.asarray(reg["pen_com"], float))
        return cls(dw, c_local, cfg.friction.mu, cfg.friction.c_max, rich_on, lp)

    @staticmethod
    def to_pen_frame(contacts_world, R0, p_o0) -> np.ndarray:
        """Contact points in the pen frame: ``R0ᵀ (p_i − p_o0)`` (3, 3)."""
        return (np.asarray(contacts_world, float) - p_o0) @ np.asarray(R0, float)

    # ------------------------------------------------------------------ per step
    def step(self, t, p_des, v_des, a_des, pen_down, p_o, R, v_o, omega, jac=None) -> StepResult:
        p_o = np.asarray(p_o, float)
        R = np.asarray(R, float)
        out = self.dw(p_des, v_des, a_des, pen_down, p_o, R, v_o, omega)
        w_d = out.w_d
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

        from rich_ocp.hand import joint_dof_adr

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
