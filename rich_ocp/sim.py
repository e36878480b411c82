"""Writing simulation in MuJoCo, object mode (issue 4); the stage `rich-ocp simulate`.

Object mode (the paper's assumption that the hand is fast): the pen is a free body; the
per-step LP's fingertip forces (:class:`rich_ocp.controller.Controller`) are applied to it
at the contact points fixed in the pen frame, as one wrench about its centre of mass
(``xfrc_applied``: ``Σ f_i`` and ``Σ (p_i − p_o) × f_i``). The fingers do not collide
(their geoms' contacts are switched off); the palm contact at ``p_r`` (geom
``internal_link``) and the paper are real MuJoCo contacts, so the palm's reaction arises by
itself and is measured (``mj_contactForce``, in the world frame, on the internal-link–pen
contact; ``xi_meas = −F_palm·x_o``, the mean over the physics steps of the control period
that the row's command acts on) beside the predicted ``ξ*`` (``xi_pred``).

Scene (:func:`build_object_scene`), from ``hand.build_spec``: physics step
``sim.physics_dt``, gravity ``−paper.gravity · n``, elliptic cones, ``impratio`` 10.
Contacts made consistent with the model the controller uses:

* palm: the internal link is frictionless by default (``sim.palm_friction: false``;
  condim 1), because RICH models the palm's force as a pure normal reaction ``−ξ x_o``; the
  palm *box* does not collide (the registered pen passes ~2 mm through its corner next to
  the internal link — a modelling artefact of the box; the palm's contact is the internal
  link, as in the paper);
* paper: ``sim.paper_friction: model`` (default) makes the MuJoCo paper contact frictionless
  (it supplies the normal force) and applies the tangential part of eq. (17) at the tip,
  ``−(c_0/sqrt(‖v_t‖² + ε²) + c_v) v_t`` with the actual tangential tip velocity ``v_t``,
  while the tip touches the paper: the simulated paper then is the paper model behind
  ``f_e``. The desired normal force is what the feedforward pushes with (``−f_en n`` in
  ``w_d``); the paper's normal reaction balances it. ``mujoco`` uses MuJoCo's Coulomb
  friction instead (an unmodelled disturbance for the controller);
* stiff pen contacts (``solref`` time constant ``sim.contact_timeconst``, 2 ms), so that the
  pen stays on the pose map within micrometres under the LP's squeeze.

The paper plane passes through the registered tip (the tip site), lowered by
``r_t (1 − z_0·n)`` so that the tip's small sphere (radius ``r_t``) just touches it at the
registered tilt. The pen starts at the registered pose, at rest; the contacts are the grasp
optimum (``results/grasp/summary.json`` ``optimal.contacts``) if given, else the
registration's ``nominal_contacts`` (points fixed in the pen frame at the registered
pose). The run starts with the pen on the pose map at the path's first point (the tip on
the paper), at rest. For ``sim.settle_s`` the controller holds the plan's
first point (rows not logged), then the plan runs; row ``k`` is at plan time ``t_k``.

Torques (``tau0..tau11``): with ``sim.object_torques: ik`` (default), ``τ = Jᵀ f`` at an
IK posture that follows the pen: the fingertip-sphere centres at ``p_i + r_tip e_r``
(``e_r`` the outward pen normal at the contact), one damped Gauss–Newton step every
`IK_EVERY` (50) control steps from the previous posture (joint limits clipped), Jacobians
from ``mj_jacSite`` on a separate hand-only model (between updates the last Jacobians are
used). ``zero`` logs zeros. The object-mode model itself holds only the palm, the pen and
the paper (``sim.object_hand: false``, faster); with ``true`` it also has the hand, its
non-colliding, gravity-compensated fingers set to the IK posture (for renders). Measured
fingertip forces ``fm*`` are NaN (no fingertip contacts in object mode).

Failure detection (the run stops at the first failure; ``summary['status']`` is not
``'ok'``, ``summary['status_code']`` non-zero and the CLI exits with status 3):
``dropped`` (tip error > ``drop_tip_mm``, or the axis farther than ``drop_axis_mm`` from
the pivot, or the pen surface more than ``palm_gap_mm`` from the internal link for longer
than ``palm_loss_s``), ``unstable`` (non-finite state or a MuJoCo warning: bad qacc/qpos/qvel,
contact/constraint buffer full).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from rich_ocp.errors import UserError

__all__ = [
    "STATUS_CODES",
    "csv_columns",
    "ObjectScene",
    "build_object_scene",
    "initial_contacts",
    "path_spec",
    "make_plan",
    "SimRun",
    "simulate_object",
    "summarize",
    "run",
]

STATUS_CODES = {"ok": 0, "dropped": 2, "slip": 3, "unstable": 4}


def csv_columns() -> list[str]:
    """Columns of ``results/sim/<path>/<mode>_<variant>.csv`` (see docs/data.md)."""
    cols = ["t"] + [f"tip_des_{a}" for a in "xyz"] + [f"tip_{a}" for a in "xyz"] + ["pen_down"]
    cols += [f"p{i}{a}" for i in (1, 2, 3) for a in "xyz"] + [f"com_{a}" for a in "xyz"]
    cols += [f"wd{k}" for k in range(6)] + ["xi_pred", "xi_meas"]
    cols += [f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"] + ["f1", "f2", "f3"]
    cols += [f"fm{i}{a}" for i in (1, 2, 3) for a in "xyz"] + ["fm1", "fm2", "fm3"]
    cols += ["d", "lp_status"] + [f"tau{k}" for k in range(12)]
    return cols


# --------------------------------------------------------------------------------------
# Scene
# --------------------------------------------------------------------------------------
@dataclass
class ObjectScene:
    """Compiled object-mode model and its indices."""

    model: Any
    spec: Any
    pen_body: int
    pen_qadr: int
    pen_dadr: int
    pen_geom: int
    pen_tip_geom: int
    internal_geom: int
    paper_geom: int
    paper_origin: np.ndarray
    paper_normal: np.ndarray
    tip_radius: float
    hand_qadr: np.ndarray
    hand_dadr: np.ndarray


def build_object_scene(desc, reg: dict, cfg) -> ObjectScene:
    """The object-mode MuJoCo model (see the module docstring)."""
    import mujoco

    from rich_ocp.hand import (
        FINGER_NAMES,
        PaperPlacement,
        PenPlacement,
        paper_surface_origin,
        SceneOptions,
        build_spec,
        joint_dof_adr,
        joint_qpos_adr,
    )

    s = cfg.sim
    n = np.asarray(reg.paper_normal, float)  # the workspace stage's paper plane
    n = n / np.linalg.norm(n)
    z0 = np.asarray(reg.z_o, float)
    pen = PenPlacement(tip=tuple(reg.pen_tip), axis=tuple(z0), radius=float(reg.pen_radius),
                       length=float(reg.pen_length), mass=float(reg.pen_mass))
    origin = paper_surface_origin(reg.pen_tip, z0, n, pen.tip_radius)
    opts = SceneOptions(timestep=s.physics_dt, gravity=tuple(-cfg.paper.gravity * n), cone="elliptic",
                        impratio=10.0, finger_friction=cfg.friction.mu, pen=pen,
                        paper=PaperPlacement(origin=tuple(origin), normal=tuple(n)))
    spec = build_spec(desc, opts)
    finger_geoms = set()
    for f in FINGER_NAMES:
        finger_geoms.add(f"{f}_tip")
        for k in range(1, 5):
            finger_geoms.add(f"{f}_link{k}_geom")
    solimp = [0.95, 0.99, 0.0005, 0.5, 2.0]
    for g in spec.geoms:
        if g.name in finger_geoms or g.name == "palm_box":
            g.contype, g.conaffinity = 0, 0
        if g.name in ("internal_link", "pen_body", "pen_tip_geom", "paper"):
            g.solref = [s.contact_timeconst, 1.0]
            g.solimp = solimp
    if s.object_hand:
        for b in spec.bodies:
            if b.name.split("_link")[0] in FINGER_NAMES:
                b.gravcomp = 1.0                      # the (non-colliding) fingers do not sag
    else:                                             # pen, palm and paper only (faster)
        for a in list(spec.actuators):
            spec.delete(a)
        for f in FINGER_NAMES:
            spec.delete(spec.body(f"{f}_link1"))
    if not s.palm_friction:
        spec.geom("internal_link").condim = 1
        spec.geom("pen_body").condim = 1
    if s.paper_friction == "model":
        spec.geom("paper").condim = 1
        spec.geom("pen_tip_geom").condim = 1
    m = spec.compile()
    fingers = list(reg.fingers)
    return ObjectScene(
        model=m, spec=spec, pen_body=m.body("pen").id,
        pen_qadr=int(m.jnt_qposadr[m.joint("pen_free").id]),
        pen_dadr=int(m.jnt_dofadr[m.joint("pen_free").id]),
        pen_geom=m.geom("pen_body").id, pen_tip_geom=m.geom("pen_tip_geom").id,
        internal_geom=m.geom("internal_link").id, paper_geom=m.geom("paper").id,
        paper_origin=origin, paper_normal=n, tip_radius=pen.tip_radius,
        hand_qadr=joint_qpos_adr(m, desc, fingers) if s.object_hand else np.zeros(0, int),
        hand_dadr=joint_dof_adr(m, desc, fingers) if s.object_hand else np.zeros(0, int),
    )


def initial_contacts(reg: dict, grasp: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Contacts (3, 3) and posture (3, 4): the grasp optimum if given, else the registration's
    nominal ones."""
    if grasp is not None:
        opt = grasp.get("optimal")
        if not opt or "contacts" not in opt:
            raise UserError("grasp summary: no 'optimal.contacts' (did the grasp stage find an optimum?)")
        return (np.asarray(opt["contacts"], float).reshape(3, 3),
                np.asarray(opt.get("q", reg.nominal_q), float).reshape(3, 4))
    return (np.asarray(reg.nominal_contacts, float).reshape(3, 3),
            np.asarray(reg.nominal_q, float).reshape(3, 4))


# --------------------------------------------------------------------------------------
# Paths
# --------------------------------------------------------------------------------------
def path_spec(cfg, name: str, base_dir: str | Path = "."):
    """The `paths:` entry `name` as a checked `rich_ocp.paths.PathSpec` (UserError otherwise)."""
    from rich_ocp import config as C
    from rich_ocp import paths as P

    names = [p.name for p in cfg.paths]
    if name not in names:
        raise UserError(f"path {name!r} is not in the config's paths; configured: {', '.join(names)}")
    entry = cfg.paths[names.index(name)]
    d = {k: v for k, v in C.to_dict(entry).items() if v is not None}
    return P.parse_path_spec(d, base_dir=base_dir)


def paper_frame(reg: dict, cfg):
    from rich_ocp.paths import PaperFrame

    return PaperFrame.from_normal(np.asarray(reg.pen_tip, float), np.asarray(reg.paper_normal, float),
                                  np.asarray(cfg.sim.paper_x_hint, float))


def make_plan(cfg, reg: dict, name: str, base_dir: str | Path = "."):
    """Plan path `name` on the paper through the registered tip, sampled at the control rate.
    Bad entries (unknown font, missing SVG, empty path, outside the writing area) raise a
    one-line `UserError` naming the path, before any simulation."""
    from rich_ocp import config as C
    from rich_ocp import paths as P

    spec = path_spec(cfg, name, base_dir)
    writing = P.WritingConfig(**C.to_dict(cfg.writing))
    return P.plan(spec, writing, paper_frame(reg, cfg), 1.0 / cfg.sim.control_hz, base_dir=base_dir)


# --------------------------------------------------------------------------------------
# Simulation
# --------------------------------------------------------------------------------------
@dataclass
class SimRun:
    """Result of a simulation: the per-step table (pandas DataFrame, :func:`csv_columns`),
    the summary dict, and qpos snapshots for rendering."""

    rows: Any
    summary: dict
    frames_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    frames_qpos: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))


IK_EVERY = 50
"""Object mode: the IK posture (for the logged torques) is updated every this many steps."""

_WARN_FATAL = ("mjWARN_BADQACC", "mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_CONTACTFULL",
               "mjWARN_CNSTRFULL")


class _IKTracker:
    """Posture whose fingertip-sphere centres follow the contacts (one damped Gauss–Newton
    step per call), with the Jacobians at that posture."""

    def __init__(self, desc, fingers, q0, lam: float = 1e-3):
        import mujoco

        from rich_ocp.controller import TipJacobians
        from rich_ocp.hand import build_spec, joint_qpos_adr

        self.mj = mujoco
        self.m = build_spec(desc).compile()                    # the hand alone
        self.d = mujoco.MjData(self.m)
        self.qadr = joint_qpos_adr(self.m, desc, fingers)
        self.q = np.asarray(q0, float).reshape(12).copy()
        self.jac = TipJacobians(self.m, desc, fingers)
        self.sites = self.jac.sites
        self.lo = np.array([desc.finger(f).limits[:, 0] for f in fingers]).ravel()
        self.hi = np.array([desc.finger(f).limits[:, 1] for f in fingers]).ravel()
        self.r_tip = float(desc.tip_radius)
        self.lam2 = lam * lam
        self.residual = 0.0

    def _fk(self):
        self.d.qpos[self.qadr] = self.q
        self.mj.mj_kinematics(self.m, self.d)
        self.mj.mj_comPos(self.m, self.d)

    def __call__(self, contacts, p_axis, z, iters: int = 1):
        v = contacts - p_axis
        v = v - np.outer(v @ z, z)
        targets = contacts + self.r_tip * v / np.sqrt((v * v).sum(axis=1))[:, None]
        for _ in range(iters):
            self._fk()
            J = self.jac(self.d)
            for i in range(3):
                e = targets[i] - self.d.site_xpos[self.sites[i]]
                Ji = J[i]
                dq = Ji.T @ np.linalg.solve(Ji @ Ji.T + self.lam2 * np.eye(3), e)
                sl = slice(4 * i, 4 * i + 4)
                self.q[sl] = np.clip(self.q[sl] + dq, self.lo[sl], self.hi[sl])
        self._fk()
        J = self.jac(self.d).copy()
        self.residual = float(np.max(np.linalg.norm(targets - self.d.site_xpos[self.sites], axis=1)))
        return J


def simulate_object(desc, reg: dict, plan, cfg, *, rich: bool = True, grasp: dict | None = None,
                    progress: Callable[[int], None] | None = None, lp: str | None = None,
                    w_extra: Callable[[float], np.ndarray] | None = None) -> SimRun:
    """Simulate object mode along ``plan`` (a `PathPlan` at the control period).

    ``lp`` overrides ``cfg.sim.lp``; ``w_extra(t) -> (6,)`` adds a wrench to ``w_d`` before
    RICH and the LP (tests: an infeasible demand). ``progress(n)`` is called with the number
    of control steps done since the last call.
    """
    import mujoco
    import pandas as pd

    from rich_ocp.controller import Controller
    from rich_ocp.wrench import cross3

    s = cfg.sim
    dt = 1.0 / s.control_hz
    if abs(plan.dt - dt) > 1e-12:
        raise ValueError(f"sim: plan dt {plan.dt} differs from the control period {dt}")
    n_sub = int(round(dt / s.physics_dt))
    scene = build_object_scene(desc, reg, cfg)
    m = scene.model
    d = mujoco.MjData(m)
    contacts0, q_guess = initial_contacts(reg, grasp)
    inertia = m.body_inertia[scene.pen_body].copy()
    ctrl = Controller.from_registration(reg, contacts0, cfg, rich_on=rich, lp=lp or s.lp, inertia=inertia)
    pm = ctrl.pm
    pen = pm.pen
    fingers = list(reg.fingers)

    # initial posture (IK of the grasp) for the torques and the drawn fingers
    ik = None
    if s.object_torques == "ik":
        from rich_ocp.hand import ik_tip

        z0 = np.asarray(reg.z_o, float)
        v = contacts0 - np.asarray(reg.pen_com, float)
        v = v - np.outer(v @ z0, z0)
        centres = contacts0 + desc.tip_radius * v / np.linalg.norm(v, axis=1, keepdims=True)
        q0 = np.concatenate([ik_tip(desc, f, centres[i], q_guess[i])[0] for i, f in enumerate(fingers)])
        ik = _IKTracker(desc, fingers, q0)
        if scene.hand_qadr.size:
            d.qpos[scene.hand_qadr] = q0
    mujoco.mj_forward(m, d)
    R0 = d.xmat[scene.pen_body].reshape(3, 3).copy()
    if np.abs(R0 - pen.R0).max() > 1e-9:
        raise RuntimeError("sim: MuJoCo's registered pen orientation differs from the pose map's R0")
    # start on the pose map at the path's first point (on the paper), at rest
    R_start, p_start = pm.pose(plan.pos[0])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, R_start.reshape(-1))
    d.qpos[scene.pen_qadr:scene.pen_qadr + 3] = p_start
    d.qpos[scene.pen_qadr + 3:scene.pen_qadr + 7] = quat
    if ik is not None:
        ik(p_start + ctrl.c_local @ R_start.T, p_start, R_start[:, 2], iters=50)
        if scene.hand_qadr.size:
            d.qpos[scene.hand_qadr] = ik.q
    mujoco.mj_forward(m, d)

    pq, pv = scene.pen_qadr, scene.pen_dadr
    n = scene.paper_normal
    c0, cv, eps = cfg.paper.c0, cfg.paper.cv, cfg.paper.eps_v
    model_friction = s.paper_friction == "model"
    link_c = np.asarray(reg.internal_link_center, float)
    link_R = float(reg.internal_link_radius)
    pr_radius = float(reg.pen_radius)
    pivot = pm.pivot
    warn_ids = np.array([int(getattr(mujoco.mjtWarning, w)) for w in _WARN_FATAL])
    c6 = np.zeros(6)
    pen_g, tip_g, int_g, pap_g = scene.pen_geom, scene.pen_tip_geom, scene.internal_geom, scene.paper_geom

    def state():
        p_o = d.qpos[pq:pq + 3].copy()
        R9 = np.empty(9)
        mujoco.mju_quat2Mat(R9, d.qpos[pq + 3:pq + 7])
        R = R9.reshape(3, 3)
        v_o = d.qvel[pv:pv + 3].copy()
        om = R @ d.qvel[pv + 3:pv + 6]
        return p_o, R, v_o, om

    def contact_forces():
        """(palm force on the pen (3,) world frame, paper normal force on the pen [N]) of the
        last physics step, from ``mj_contactForce`` (contact frame -> world; the force is
        the one geom1 exerts on geom2, so its sign flips when the pen is geom1)."""
        Fp = np.zeros(3)
        fn_paper = 0.0
        nc = d.ncon
        if nc == 0:
            return Fp, fn_paper
        con = d.contact
        gl = con.geom.tolist()
        for i in range(nc):
            g1, g2 = gl[i]
            if (g1 == int_g and g2 == pen_g) or (g1 == pen_g and g2 == int_g):
                mujoco.mj_contactForce(m, d, i, c6)
                fr = con.frame[i]
                fw = c6[0] * fr[0:3] + c6[1] * fr[3:6] + c6[2] * fr[6:9]
                Fp += -fw if g1 == pen_g else fw
            elif (g1 == pap_g and g2 == tip_g) or (g1 == tip_g and g2 == pap_g):
                mujoco.mj_contactForce(m, d, i, c6)
                fn_paper += float(c6[0])                       # normal force magnitude
        return Fp, fn_paper

    N = len(plan.t)
    n_settle = int(round(s.settle_s / dt))
    cols = csv_columns()
    A = np.full((N, len(cols)), np.nan)
    status_col = np.empty(N, dtype=object)
    ci = {c: i for i, c in enumerate(cols)}
    rich_active = np.zeros(N, bool)
    ctrl_us = np.zeros(N)
    failure, reason = "ok", ""
    palm_lost_t = 0.0
    ik_res_max = 0.0
    paper_touch = True
    frames_t, frames_q = [], []
    rec_every = max(1, int(round(s.control_hz / 50.0)))
    p_first, zero3 = plan.pos[0], np.zeros(3)
    t_wall0 = time.perf_counter()
    t_cpu0 = time.process_time()
    k_done = 0
    J = None
    for k in range(-n_settle, N):
        if k < 0:
            p_des, v_des, a_des, pen_down, t = p_first, zero3, zero3, True, k * dt
        else:
            p_des, v_des, a_des, pen_down, t = plan.pos[k], plan.vel[k], plan.acc[k], bool(plan.pen_down[k]), plan.t[k]
        p_o, R, v_o, om = state()
        tc = time.perf_counter()
        z = R[:, 2]
        jac_new = ik is not None and (k + n_settle) % IK_EVERY == 0
        if jac_new:
            tik = time.perf_counter()
            J = ik(p_o + ctrl.c_local @ R.T, p_o, z)
            ik_res_max = max(ik_res_max, ik.residual)
            tc += time.perf_counter() - tik                  # IK tracking is not control time
        w_add = w_extra(t) if (w_extra is not None and k >= 0) else None
        res = ctrl.step(t, p_des, v_des, a_des, pen_down, p_o, R, v_o, om, jac=J, w_add=w_add)
        if k >= 0:
            ctrl_us[k] = (time.perf_counter() - tc) * 1e6
        # apply the finger forces (and the modelled paper friction) as one wrench about the COM
        F = res.f.reshape(3, 3)
        Ftot = F.sum(axis=0)
        rel = res.contacts - p_o
        Mtot = cross3(rel[0], F[0]) + cross3(rel[1], F[1]) + cross3(rel[2], F[2])
        if model_friction and paper_touch:
            r_oe = res.tip - p_o
            vt = v_o + cross3(om, r_oe)
            vt = vt - float(vt @ n) * n
            ft = -(c0 / math.sqrt(float(vt @ vt) + eps * eps) + cv) * vt
            Ftot = Ftot + ft
            Mtot = Mtot + cross3(r_oe, ft)
        d.xfrc_applied[scene.pen_body, :3] = Ftot
        d.xfrc_applied[scene.pen_body, 3:] = Mtot
        if jac_new and scene.hand_qadr.size:
            d.qpos[scene.hand_qadr] = ik.q                    # the drawn fingers follow the IK
            d.qvel[scene.hand_dadr] = 0.0
        Fpalm = np.zeros(3)
        fpaper = 0.0
        for _ in range(n_sub):
            mujoco.mj_step(m, d)
            Fp, fnp = contact_forces()
            Fpalm += Fp
            fpaper += fnp
        Fpalm /= n_sub
        paper_touch = fpaper > 0.0
        if k >= 0:
            row = A[k]
            row[ci["t"]] = t
            row[1:4] = p_des
            row[4:7] = res.tip
            row[7] = float(pen_down)
            row[8:17] = res.contacts.reshape(9)
            row[17:20] = p_o
            row[20:26] = res.w_d
            row[26] = res.xi_pred
            row[27] = -float(Fpalm @ res.x_o)
            row[28:37] = res.f
            row[37:40] = res.f_norm
            row[52] = res.d
            row[54:66] = res.tau
            status_col[k] = res.lp_status
            rich_active[k] = res.rich_active
            k_done = k + 1
            if k % rec_every == 0:
                frames_t.append(t)
                frames_q.append(d.qpos.copy())
            if progress is not None and k % 100 == 99:
                progress(100)
        # failure detection
        if not math.isfinite(float(d.qpos.sum()) + float(d.qvel.sum())):
            failure, reason = "unstable", f"non-finite state at t = {t:.3f} s"
        elif d.warning.number[warn_ids].any():
            bad = [w for w, i in zip(_WARN_FATAL, warn_ids) if d.warning.number[i] > 0]
            failure, reason = "unstable", f"MuJoCo warning {', '.join(bad)} at t = {t:.3f} s"
        else:
            e3 = res.tip - p_des
            err = math.sqrt(float(e3 @ e3))
            lc = link_c - p_o
            lp_ = lc - float(lc @ z) * z
            dist_c = math.sqrt(float(lp_ @ lp_))
            if pivot.radius == 0.0:
                a = pivot.center - p_o
                a = a - float(a @ z) * z
                axis_err = math.sqrt(float(a @ a))
            else:
                axis_err = abs(dist_c - pivot.radius)
            gap = dist_c - link_R - pr_radius
            palm_lost_t = palm_lost_t + dt if gap > s.palm_gap_mm * 1e-3 else 0.0
            if err > s.drop_tip_mm * 1e-3:
                failure, reason = "dropped", f"tip error {err * 1e3:.2f} mm > {s.drop_tip_mm} mm at t = {t:.3f} s"
            elif axis_err > s.drop_axis_mm * 1e-3:
                failure, reason = "dropped", (f"pen axis {axis_err * 1e3:.2f} mm from the pivot "
                                              f"(> {s.drop_axis_mm} mm) at t = {t:.3f} s")
            elif palm_lost_t > s.palm_loss_s:
                failure, reason = "dropped", (f"palm contact lost for {palm_lost_t:.3f} s "
                                              f"(> {s.palm_loss_s} s) at t = {t:.3f} s")
        if failure != "ok":
            break
    wall = time.perf_counter() - t_wall0
    cpu = time.process_time() - t_cpu0
    if progress is not None:
        progress(k_done % 100)
    A = A[:k_done]
    df = pd.DataFrame(A, columns=cols)
    df["lp_status"] = status_col[:k_done]
    df["pen_down"] = df["pen_down"].astype(bool)
    summary = summarize(df, rich_active[:k_done], ctrl_us[:k_done])
    sim_time = (k_done + n_settle) * dt
    summary.update({
        "status": failure, "status_code": STATUS_CODES[failure], "failure_reason": reason,
        "mode": "object", "variant": "rich" if rich else "norich", "path": plan.name,
        "steps_planned": int(N), "steps_done": int(k_done), "plan_duration_s": float(plan.duration),
        "settle_s": float(n_settle * dt), "wall_time_s": wall,
        "real_time_factor": sim_time / wall if wall > 0 else float("nan"),
        "cpu_time_s": cpu, "real_time_factor_cpu": sim_time / cpu if cpu > 0 else float("nan"),
        "simulated_time_s": sim_time,
        "slip_events": 0, "slip_note": "object mode: no fingertip contacts, slip not applicable",
        "drop_events": int(failure == "dropped"),
        "ik_residual_max_mm": ik_res_max * 1e3 if ik is not None else None,
        "torques": s.object_torques, "lp_path": lp or s.lp,
        "paper_friction": s.paper_friction, "palm_friction": bool(s.palm_friction),
        "pivot": cfg.wrench.pivot, "wrench_model": cfg.wrench.model,
        "contacts_source": "grasp optimum" if grasp is not None else "registration nominal",
    })
    fq = np.array(frames_q) if frames_q else np.zeros((0, m.nq))
    return SimRun(df, summary, np.array(frames_t), fq)


def summarize(df, rich_active=None, ctrl_us=None) -> dict:
    """Run statistics from the per-step table (see docs/data.md)."""
    out: dict[str, Any] = {}
    pen = df["pen_down"].to_numpy(bool)
    des = df[["tip_des_x", "tip_des_y", "tip_des_z"]].to_numpy()
    act = df[["tip_x", "tip_y", "tip_z"]].to_numpy()
    err = np.linalg.norm(act - des, axis=1) * 1e3
    e = err[pen]
    out["rms_tip_error_mm"] = float(np.sqrt(np.mean(e**2))) if e.size else float("nan")
    out["max_tip_error_mm"] = float(np.max(e)) if e.size else float("nan")
    out["rms_tip_error_all_mm"] = float(np.sqrt(np.mean(err**2))) if err.size else float("nan")
    ftot = df[["f1", "f2", "f3"]].to_numpy().sum(axis=1)
    out["mean_total_force_N"] = float(np.mean(ftot)) if ftot.size else float("nan")
    out["peak_total_force_N"] = float(np.max(ftot)) if ftot.size else float("nan")
    if rich_active is None:
        rich_active = df["xi_pred"].to_numpy() > 0
    ra = np.asarray(rich_active, bool)
    out["rich_active_fraction"] = float(np.mean(ra)) if ra.size else float("nan")
    out["mean_total_force_rich_active_N"] = float(np.mean(ftot[ra])) if ra.any() else float("nan")
    st = df["lp_status"].astype(str).to_numpy()
    counts = {k: int(np.sum(st == k)) for k in ("optimal", "relaxed", "fallback", "failed")}
    out["lp_status_counts"] = counts
    out["lp_fallbacks"] = int(len(st) - counts["optimal"])
    xp, xm = df["xi_pred"].to_numpy(), df["xi_meas"].to_numpy()
    sel = ra & np.isfinite(xm)
    out["xi_pred_mean_N"] = float(np.mean(xp[sel])) if sel.any() else float("nan")
    out["xi_meas_mean_N"] = float(np.mean(xm[sel])) if sel.any() else float("nan")
    out["xi_meas_mean_all_N"] = float(np.nanmean(xm)) if xm.size else float("nan")
    if sel.sum() > 2 and np.std(xp[sel]) > 0 and np.std(xm[sel]) > 0:
        out["xi_corr"] = float(np.corrcoef(xp[sel], xm[sel])[0, 1])
        out["xi_rms_diff_N"] = float(np.sqrt(np.mean((xp[sel] - xm[sel]) ** 2)))
    else:
        out["xi_corr"] = float("nan")
        out["xi_rms_diff_N"] = float("nan")
    dd = df["d"].to_numpy()
    out["d_min"] = float(np.nanmin(dd)) if np.isfinite(dd).any() else float("nan")
    if ctrl_us is not None and len(ctrl_us):
        out["control_us_median"] = float(np.median(ctrl_us))
        out["control_us_p95"] = float(np.percentile(ctrl_us, 95))
    out["steps"] = int(len(df))
    return out


# --------------------------------------------------------------------------------------
# Stage entry point
# --------------------------------------------------------------------------------------

def read_stage_inputs(registration, grasp=None, error=UserError) -> tuple[dict, dict | None]:
    """The workspace stage's ``registration.json`` and, if given, the grasp stage's
    ``summary.json``; a missing file raises ``error`` naming the stage that makes it."""
    from rich_ocp.io import read_json
    from rich_ocp.registration import Registration

    reg = Registration.load(registration)
    if grasp is None:
        return reg, None
    if not Path(grasp).exists():
        raise error(f"grasp summary {grasp} does not exist (run `rich-ocp grasp`)")
    return reg, read_json(grasp)


def run(cfg, out_dir: Path, *, path: str, mode: str, variant: str, registration: Path,
        grasp: Path | None = None, base_dir: Path = Path(".")) -> dict:
    """`rich-ocp simulate`: plan, simulate, write ``<mode>_<variant>.csv``,
    ``<mode>_<variant>_summary.json`` and ``plan.csv`` into `out_dir`."""
    from rich_ocp.hand import load_hand_description
    from rich_ocp.io import write_json
    from rich_ocp.progress import Progress

    if mode not in ("object", "hand"):
        raise UserError(f"--mode {mode!r} is not allowed; must be one of: object, hand")
    if variant not in ("rich", "norich"):
        raise UserError(f"--variant {variant!r} is not allowed; must be one of: rich, norich")
    reg, g = read_stage_inputs(registration, grasp)
    desc_path = Path(cfg.hand.description)
    if not desc_path.exists():
        raise UserError(f"hand.description = {desc_path} does not exist")
    desc = load_hand_description(desc_path)
    plan = make_plan(cfg, reg, path, base_dir)                 # bad paths fail here
    rich = variant == "rich"
    with Progress(len(plan.t), f"simulate {path} {mode} {variant}") as prog:
        if mode == "object":
            sr = simulate_object(desc, reg, plan, cfg, rich=rich, grasp=g, progress=prog.update)
            rows, summary = sr.rows, sr.summary
            frames_t, frames_q = sr.frames_t, sr.frames_qpos
        else:
            try:
                from rich_ocp import sim_hand
            except ImportError:
                raise UserError("--mode hand needs rich_ocp/sim_hand.py (not available)") from None
            hr = sim_hand.run_hand(desc, reg, plan, cfg, rich=rich, grasp=g)
            rows, summary = hr.rows, hr.summary
            frames_t, frames_q = hr.frames_t, hr.frames_qpos
    stem = f"{mode}_{variant}"
    rows.to_csv(out_dir / f"{stem}.csv", index=False, float_format="%.9g")
    write_json(out_dir / f"{stem}_summary.json", summary)
    if len(frames_t):
        np.savez_compressed(out_dir / f"{stem}_frames.npz", t=frames_t, qpos=frames_q)
    import pandas as pd

    pd.DataFrame({
        "t": plan.t, **{f"x{a}": plan.pos[:, i] for i, a in enumerate("xyz")},
        **{f"v{a}": plan.vel[:, i] for i, a in enumerate("xyz")},
        **{f"a{a}": plan.acc[:, i] for i, a in enumerate("xyz")},
        "paper_x_mm": plan.paper_xy[:, 0], "paper_y_mm": plan.paper_xy[:, 1],
        "height_mm": plan.height_mm, "pen_down": plan.pen_down, "stroke": plan.stroke,
    }).to_csv(out_dir / "plan.csv", index=False, float_format="%.9g")
    return summary
