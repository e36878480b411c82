"""Hand mode of the writing simulation: the torque-controlled hand holds the pen (issue 4).

The pen is a free body held **only** by real MuJoCo contacts: the three fingertips, the
internal link on the palm (``p_r``) and the paper under the tip. There is no weld, equality
constraint or mocap body on the pen. Per control step (``control_dt``, default 1 kHz;
physics ``physics_dt``, default 0.5 ms):

1. Read the pen's actual pose and twist and the actual fingertip contacts: for finger ``i``
   every contact between a geom of its distal body (fingertip sphere, distal capsule) and
   the pen; the contact point ``p_i`` is the force-weighted mean of their positions, the
   measured force ``fm_i`` (on the pen) is the sum of ``mj_contactForce`` over them. A
   finger that touches nothing is given its last contact point (carried with the pen).
2. Desired wrench (:class:`rich_ocp.wrench.DesiredWrench`: pose map, gravity, paper
   friction, object-level PD) at the actual pose, RICH reduction (or not) and the per-step
   force LP (:class:`rich_ocp.rich.ForceLP`) on the actual contact points — the controller
   of object mode, through :func:`_make_controller`.
3. Joint torques of the 12 writing joints (thumb, index, middle):
   ``τ = J_c(q)ᵀ f + b(q, q̇) + M(q) q̈_ref + K_p (q_ref − q) + K_d (q̇_ref − q̇)``:
   ``J_c`` the translational Jacobian of the actual contact point on the distal body
   (``mj_jac``), ``b`` the finger's bias forces (MuJoCo ``qfrc_bias``: gravity, Coriolis),
   ``M`` its joint-space inertia. ``q_ref`` is the IK posture that follows the pen: the
   fingertip-sphere centres that touch the pen at the grasp's contact points, carried
   rigidly with the pen's *desired* pose (the pose map at the desired tip) (one warm-started Gauss–Newton step per control
   step on a scratch ``MjData``; joint limits respected), ``q̇_ref``, ``q̈_ref`` its filtered
   finite differences. The ring finger is curled out of the way (``ring_q``) by a PD with
   bias compensation. Torques are clipped to the actuator range; clipped steps are counted.

Contact model (tuned here, all in :class:`HandModeConfig`): elliptic cones with
``impratio`` 10 (NOTES.md, "Practical notes": pyramidal cones let a squeezed pen creep out),
fingertip friction ``μ`` = config ``friction.mu``, stiff fingertip/pen contacts
(``solref`` time constant 2 ms = 4 physics steps; with the default 20 ms a 6 N squeeze sinks
a fingertip 2–3 mm into the pen and the distal capsule touches too). The finger joints get
an armature (reflected motor inertia, ``armature``) and a little damping: without armature
the 35 g distal links against the pen's tiny axial inertia (2.5e-7 kg m²) make the contact
solution ring — the pen spins up to > 50 rad/s within 10 ms and is thrown out. The palm box
does not collide with the pen: the registered pen passes 1.9 mm through the box's corner
next to the internal link (a modelling artefact of the box; the palm's contact with the
pen is the internal link, as in the paper).

Initial state: fingers at the IK posture of the grasp (``results/grasp/summary.json``
``optimal`` if given, else the registration's nominal contacts), the pen at the registered
pose with the tip on the paper. For ``settle_s`` the controller holds the plan's first tip
position while the LP's finger forces ramp up over ``grip_ramp_s``; then the plan runs.

Failure detection (the run stops at the first failure; ``summary['status']`` is not
``'ok'`` and ``summary['status_code']`` is non-zero, never a silent success):

* ``dropped`` (code 2): tip error above ``drop_mm``, or fewer than two fingertips in
  contact for longer than ``lost_contact_s``;
* ``slip`` (code 3): a fingertip contact point drifted more than ``slip_mm`` on the pen
  surface (in the pen frame) from where it was at the end of settling;
* ``unstable`` (code 4): non-finite state, or a MuJoCo instability warning.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Callable, Sequence

import numpy as np

from rich_ocp.hand import (
    HandDescription,
    PaperPlacement,
    PenPlacement,
    SceneOptions,
    build_spec,
    ik_tip,
    joint_dof_adr,
    joint_qpos_adr,
)

__all__ = [
    "HandModeConfig",
    "HandScene",
    "HandRun",
    "STATUS_CODES",
    "csv_columns",
    "initial_grasp",
    "run_hand",
    "simulate_hand",
]

STATUS_CODES = {"ok": 0, "dropped": 2, "slip": 3, "unstable": 4}


@dataclass(frozen=True)
class HandModeConfig:
    """Parameters of the hand-mode simulation (SI units)."""

    physics_dt: float = 0.0005        # s, MuJoCo timestep
    control_dt: float = 0.001         # s, control period (a multiple of physics_dt)
    impratio: float = 10.0            # friction-to-normal impedance ratio (elliptic cones)
    cone: str = "elliptic"            # elliptic | pyramidal
    contact_timeconst: float = 0.002  # s, solref[0] of hand/pen/paper contacts (>= 2 physics steps)
    contact_dampratio: float = 1.0    # solref[1]
    solimp: tuple = (0.95, 0.99, 0.0005, 0.5, 2.0)
    armature: float = 1e-3            # kg m^2, finger-joint armature (reflected motor inertia)
    damping: float = 0.01             # N m s/rad, finger-joint damping
    kp: float = 2.0                   # N m/rad, joint PD towards the IK posture
    kd: float = 0.05                  # N m s/rad
    ring_q: tuple = (0.0, 1.3, 1.3, 1.2)  # rad, the curled ring finger
    settle_s: float = 0.3             # s, hold the start point before writing
    grip_ramp_s: float = 0.2          # s, ramp of the LP forces from 0 at the start
    drop_mm: float = 10.0             # tip error [mm] that counts as a dropped pen
    lost_contact_s: float = 0.05      # s, < 2 fingertips in contact this long = dropped
    slip_mm: float = 5.0              # contact-point drift on the pen [mm] that counts as slip
    ref_filter_hz: float = 30.0       # low-pass of the IK posture's finite differences
    record_hz: float = 50.0           # qpos snapshots per second for rendering (0: none)

    def __post_init__(self) -> None:
        ratio = self.control_dt / self.physics_dt
        if self.physics_dt <= 0 or self.control_dt <= 0 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"sim_hand: control_dt {self.control_dt} must be a positive multiple of "
                f"physics_dt {self.physics_dt}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise ValueError(f"sim_hand.cone: {self.cone!r} is not one of ['elliptic', 'pyramidal']")
        if self.contact_timeconst < 2 * self.physics_dt:
            raise ValueError("sim_hand.contact_timeconst: must be >= 2 physics steps")


# --------------------------------------------------------------------------------------
# Scene
# --------------------------------------------------------------------------------------
def _scene_options(reg: dict, gravity_vec, hc: HandModeConfig, mu: float) -> SceneOptions:
    n = np.asarray(reg["paper_normal"], float)
    return SceneOptions(
        timestep=hc.physics_dt,
        gravity=tuple(float(x) for x in gravity_vec),
        cone=hc.cone,
        impratio=hc.impratio,
        finger_friction=mu,
        pen=PenPlacement(tip=tuple(reg["pen_tip"]), axis=tuple(reg["pen_axis"]),
                         radius=float(reg["pen_radius"]), length=float(reg["pen_length"]),
                         mass=float(reg["pen_mass"])),
        paper=PaperPlacement(origin=tuple(reg.get("paper_origin", reg["pen_tip"])),
                             normal=tuple(n / np.linalg.norm(n))),
    )


class HandScene:
    """The compiled hand + pen + paper model of hand mode and its index bookkeeping."""

    def __init__(self, desc: HandDescription, reg: dict, gravity_vec, mu: float,
                 hc: HandModeConfig = HandModeConfig()):
        import mujoco

        self.desc, self.reg, self.hc = desc, reg, hc
        self.fingers = tuple(reg["fingers"])
        spec = build_spec(desc, _scene_options(reg, gravity_vec, hc, mu))
        for j in spec.joints:
            if j.name != "pen_free":
                j.armature = hc.armature
                j.damping = [hc.damping, 0.0, 0.0]
        contact_geoms = {"internal_link", "pen_body", "pen_tip_geom", "paper"}
        for g in spec.geoms:
            if g.name in contact_geoms or g.name.endswith("_tip") or g.name.endswith("_geom"):
                g.solref = [hc.contact_timeconst, hc.contact_dampratio]
                g.solimp = list(hc.solimp)
        palm_box = spec.geom("palm_box")
        palm_box.contype, palm_box.conaffinity = 0, 0
        self.spec = spec
        self.model = m = spec.compile()
        self.mj = mujoco
        self.qadr = joint_qpos_adr(m, desc, self.fingers)
        self.dadr = joint_dof_adr(m, desc, self.fingers)
        self.ring_qadr = joint_qpos_adr(m, desc, ["ring"])
        self.ring_dadr = joint_dof_adr(m, desc, ["ring"])
        self.act = np.array([m.actuator(n).id for f in self.fingers for n in desc.finger(f).joint_names])
        self.ring_act = np.array([m.actuator(n).id for n in desc.finger("ring").joint_names])
        self.tau_limit = float(m.actuator_ctrlrange[0, 1])
        self.pen_body = m.body("pen").id
        self.pen_geom = m.geom("pen_body").id
        self.pen_tip_geom = m.geom("pen_tip_geom").id
        self.paper_geom = m.geom("paper").id
        self.internal_geom = m.geom("internal_link").id
        self.pen_tip_site = m.site("pen_tip").id
        self.pen_qadr = int(m.jnt_qposadr[m.joint("pen_free").id])
        self.pen_dadr = int(m.jnt_dofadr[m.joint("pen_free").id])
        self.distal_body = np.array([m.body(f"{f}_link4").id for f in self.fingers])
        self.tip_site = np.array([m.site(f"{f}_tip_site").id for f in self.fingers])
        # geom -> finger index (-1: not a fingertip-distal geom)
        self.geom_finger = np.full(m.ngeom, -1, dtype=int)
        for i, b in enumerate(self.distal_body):
            self.geom_finger[m.geom_bodyid == b] = i
        self.tip_radius = float(desc.tip_radius)
        self.pen_radius = float(reg["pen_radius"])


def initial_grasp(reg: dict, grasp: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Contact points (3, 3) and a joint-posture guess (3, 4) of the grasp: the grasp stage's
    optimum (``grasp['optimal']['contacts' | 'q']``) if given, else the registration's
    nominal contacts and posture."""
    if grasp is not None and "optimal" in grasp:
        opt = grasp["optimal"]
        return np.asarray(opt["contacts"], float).reshape(3, 3), np.asarray(opt["q"], float).reshape(3, 4)
    return (np.asarray(reg["nominal_contacts"], float).reshape(3, 3),
            np.asarray(reg["nominal_q"], float).reshape(3, 4))


def _sphere_centres(contacts: np.ndarray, tip: np.ndarray, z: np.ndarray, r_tip: float) -> np.ndarray:
    """Fingertip-sphere centres touching the pen at ``contacts``: ``p_i + r_tip e_r``."""
    v = contacts - tip
    v = v - np.outer(v @ z, z)
    e_r = v / np.linalg.norm(v, axis=1, keepdims=True)
    return contacts + r_tip * e_r


# --------------------------------------------------------------------------------------
# Controller (the object mode's, when available)
# --------------------------------------------------------------------------------------
def _make_controller(reg: dict, cfg, contacts_reg, rich: bool):
    """The object mode's per-step controller (:class:`rich_ocp.controller.Controller`:
    desired wrench with object-level feedback, RICH reduction, per-step LP), fed with the
    actual fingertip contact points of each step (its ``c_local`` is set per step)."""
    from rich_ocp.controller import Controller

    return Controller.from_registration(reg, contacts_reg, cfg, rich_on=rich,
                                        lp=getattr(getattr(cfg, "sim", None), "lp", "direct"))


# --------------------------------------------------------------------------------------
# Run
# --------------------------------------------------------------------------------------
def csv_columns() -> list[str]:
    cols = ["t"] + [f"tip_des_{a}" for a in "xyz"] + [f"tip_{a}" for a in "xyz"] + ["pen_down"]
    cols += [f"p{i}{a}" for i in (1, 2, 3) for a in "xyz"] + [f"com_{a}" for a in "xyz"]
    cols += [f"wd{k}" for k in range(6)] + ["xi_pred", "xi_meas"]
    cols += [f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"] + ["f1", "f2", "f3"]
    cols += [f"fm{i}{a}" for i in (1, 2, 3) for a in "xyz"] + ["fm1", "fm2", "fm3"]
    cols += ["d", "lp_status"] + [f"tau{k}" for k in range(12)]
    cols += ["slip1", "slip2", "slip3", "n_contacts"]
    return cols


@dataclass
class HandRun:
    """Result of :func:`simulate_hand`: per-step table, summary and qpos snapshots."""

    rows: Any                      # pandas DataFrame with :func:`csv_columns`
    summary: dict
    frames_t: np.ndarray           # (K,) snapshot times [s] (plan time)
    frames_qpos: np.ndarray        # (K, nq)
    scene: HandScene = field(repr=False, default=None)


def simulate_hand(desc: HandDescription, reg: dict, plan, cfg, *, rich: bool = True,
                  grasp: dict | None = None, hc: HandModeConfig = HandModeConfig(),
                  gravity_vec=None, progress: Callable[[float], None] | None = None,
                  zero_grip: bool = False) -> HandRun:
    """Simulate the hand writing ``plan`` (a :class:`rich_ocp.paths.PathPlan` sampled at
    ``hc.control_dt``). ``cfg`` provides ``friction`` (mu, c_max), ``paper`` (normal force,
    friction, gravity) and optionally ``wrench``. ``zero_grip`` zeroes the LP's finger
    forces (a deliberate failure, for tests of the failure detection)."""
    import mujoco
    import pandas as pd

    if abs(plan.dt - hc.control_dt) > 1e-12:
        raise ValueError(f"sim_hand: plan dt {plan.dt} differs from control_dt {hc.control_dt}")
    n_paper = np.asarray(reg["paper_normal"], float)
    n_paper = n_paper / np.linalg.norm(n_paper)
    if gravity_vec is None:
        gravity_vec = -float(cfg.paper.gravity) * n_paper
    mu = float(cfg.friction.mu)
    sc = HandScene(desc, reg, gravity_vec, mu, hc)
    m = sc.model
    d = mujoco.MjData(m)
    d_ik = mujoco.MjData(m)

    # ---- initial state: the pen in the pose map's pose at the plan's first tip point (the
    # registered pose moved rigidly so that the tip is on the paper at the start point), the
    # fingers touching it at the grasp contacts carried along
    contacts_reg, q_guess = initial_grasp(reg, grasp)
    ctrl = _make_controller(reg, cfg, contacts_reg, rich)
    pm = ctrl.pm
    R_reg = pm.pen.R0
    com_reg = np.asarray(reg["pen_com"], float)
    R_start, com_start = pm.pose(plan.pos[0])
    contacts0 = com_start + (contacts_reg - com_reg) @ (R_start @ R_reg.T).T
    tip0 = com_start - pm.pen.l_c * R_start[:, 2]
    centres0 = _sphere_centres(contacts0, tip0, R_start[:, 2], sc.tip_radius)
    q0 = np.zeros(12)
    for i, f in enumerate(sc.fingers):
        q, res = ik_tip(desc, f, centres0[i], q_guess[i])
        if res > 1e-5:
            raise ValueError(f"sim_hand: the grasp's {f} contact is out of reach at the start "
                             f"point (IK residual {res * 1e3:.2f} mm)")
        q0[4 * i:4 * i + 4] = q
    d.qpos[sc.qadr] = q0
    d.qpos[sc.ring_qadr] = np.asarray(hc.ring_q, float)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, R_start.reshape(-1))
    d.qpos[sc.pen_qadr:sc.pen_qadr + 3] = com_start
    d.qpos[sc.pen_qadr + 3:sc.pen_qadr + 7] = quat
    mujoco.mj_forward(m, d)
    xpen, Rpen = d.xpos[sc.pen_body].copy(), d.xmat[sc.pen_body].reshape(3, 3).copy()
    # grasp points and sphere centres in the pen frame (the posture reference follows the pen)
    cont_pen = (contacts0 - xpen) @ Rpen
    cent_pen = (centres0 - xpen) @ Rpen
    last_cont_pen = cont_pen.copy()

    n_sub = int(round(hc.control_dt / hc.physics_dt))
    dt = hc.control_dt
    lo = np.array([desc.finger(f).limits[:, 0] for f in sc.fingers]).ravel()
    hi = np.array([desc.finger(f).limits[:, 1] for f in sc.fingers]).ravel()
    ring_q = np.asarray(hc.ring_q, float)
    q_ref = q0.copy()
    dq_ref = np.zeros(12)
    ddq_ref = np.zeros(12)
    alpha_f = 1.0 - math.exp(-2 * math.pi * hc.ref_filter_hz * dt)
    jacp = np.zeros((3, m.nv))
    jac_ik = np.zeros((3, m.nv))
    fc = np.zeros(6)
    Mfull = np.zeros((m.nv, m.nv))
    ix = np.ix_(sc.dadr, sc.dadr)
    n_settle = int(round(hc.settle_s / dt))
    n_ramp = max(1, int(round(hc.grip_ramp_s / dt)))
    N = len(plan.t)
    cols = csv_columns()
    out = np.full((N, len(cols)), np.nan)
    status_col = np.empty(N, dtype=object)
    rich_act = np.zeros(N, dtype=bool)
    rec_every = max(1, int(round(1.0 / (hc.record_hz * dt)))) if hc.record_hz > 0 else 0
    frames_t, frames_q = [], []
    status, reason = "ok", ""
    n_clipped = 0
    lost_steps = 0
    lost_max = int(round(hc.lost_contact_s / dt))
    drift_ref = None
    counts = {"optimal": 0, "relaxed": 0, "fallback": 0, "failed": 0}
    max_slip = 0.0
    t_wall0 = time.perf_counter()
    k_done = 0

    def contacts_now(x, Rm):
        """Actual fingertip contact points (3,3), measured forces on the pen (3,3), flags,
        palm force on the pen (3,)."""
        pts = np.zeros((3, 3))
        wsum = np.zeros(3)
        fm = np.zeros((3, 3))
        palm = np.zeros(3)
        nc = d.ncon
        if nc:
            geom = d.contact.geom
            for c in range(nc):
                g1, g2 = int(geom[c, 0]), int(geom[c, 1])
                if g1 == sc.pen_geom or g2 == sc.pen_geom:
                    other = g2 if g1 == sc.pen_geom else g1
                    fi = sc.geom_finger[other]
                    if fi < 0 and other != sc.internal_geom:
                        continue
                    mujoco.mj_contactForce(m, d, c, fc)
                    fw = d.contact.frame[c].reshape(3, 3).T @ fc[:3]   # on geom2
                    f_on_pen = fw if g2 == sc.pen_geom else -fw
                    if other == sc.internal_geom:
                        palm += f_on_pen
                        continue
                    w = max(fc[0], 1e-9)
                    pts[fi] += w * d.contact.pos[c]
                    wsum[fi] += w
                    fm[fi] += f_on_pen
        have = wsum > 0
        for i in range(3):
            if have[i]:
                pts[i] /= wsum[i]
                last_cont_pen[i] = (pts[i] - x) @ Rm
            else:
                pts[i] = x + Rm @ last_cont_pen[i]
        return pts, fm, have, palm

    k_total = n_settle + N
    for k in range(k_total):
        writing = k >= n_settle
        kp_ = k - n_settle
        if writing:
            p_des, v_des, a_des, pen_down = plan.pos[kp_], plan.vel[kp_], plan.acc[kp_], bool(plan.pen_down[kp_])
        else:
            p_des, v_des, a_des, pen_down = plan.pos[0], np.zeros(3), np.zeros(3), bool(plan.pen_down[0])
        x = d.xpos[sc.pen_body].copy()
        Rm = d.xmat[sc.pen_body].reshape(3, 3).copy()
        v_o = d.qvel[sc.pen_dadr:sc.pen_dadr + 3].copy()
        omega = Rm @ d.qvel[sc.pen_dadr + 3:sc.pen_dadr + 6]    # free joint: local angular velocity
        pts, fm, have, palm = contacts_now(x, Rm)
        ctrl.c_local = (pts - x) @ Rm
        sr = ctrl.step(plan.t[kp_] if writing else 0.0, p_des, v_des, a_des, pen_down, x, Rm, v_o, omega)
        if writing:
            counts[sr.lp_status] = counts.get(sr.lp_status, 0) + 1
        ramp = min(1.0, (k + 1) / n_ramp)
        f = sr.f.reshape(3, 3) * (0.0 if zero_grip else ramp)
        # ---- posture reference: the sphere centres carried with the *desired* pen pose (pose
        # map at the desired tip; following the actual pose instead leaves the pen-finger system
        # without stiffness and the squeeze runs away), one damped Gauss-Newton step
        R_des = sr.tip_des_pose_R
        targets = (np.asarray(p_des) + pm.pen.l_c * R_des[:, 2]) + cent_pen @ R_des.T
        d_ik.qpos[:] = d.qpos
        d_ik.qpos[sc.qadr] = q_ref
        mujoco.mj_kinematics(m, d_ik)
        mujoco.mj_comPos(m, d_ik)
        q_new = q_ref.copy()
        for i in range(3):
            e = targets[i] - d_ik.site_xpos[sc.tip_site[i]]
            mujoco.mj_jacSite(m, d_ik, jac_ik, None, int(sc.tip_site[i]))
            J = jac_ik[:, sc.dadr[4 * i:4 * i + 4]]
            JJt = J @ J.T + 1e-6 * np.eye(3)
            q_new[4 * i:4 * i + 4] += J.T @ np.linalg.solve(JJt, e)
        q_new = np.clip(q_new, lo, hi)
        dq_new = (q_new - q_ref) / dt
        dq_f = dq_ref + alpha_f * (dq_new - dq_ref)
        ddq_ref = ddq_ref + alpha_f * ((dq_f - dq_ref) / dt - ddq_ref)
        dq_ref, q_ref = dq_f, q_new
        # ---- torques
        mujoco.mj_fullM(m, d, Mfull)
        q = d.qpos[sc.qadr]
        dq = d.qvel[sc.dadr]
        tau = d.qfrc_bias[sc.dadr] + Mfull[ix] @ ddq_ref + hc.kp * (q_ref - q) + hc.kd * (dq_ref - dq)
        for i in range(3):
            mujoco.mj_jac(m, d, jacp, None, pts[i], int(sc.distal_body[i]))
            tau[4 * i:4 * i + 4] += jacp[:, sc.dadr[4 * i:4 * i + 4]].T @ f[i]
        tau_c = np.clip(tau, -sc.tau_limit, sc.tau_limit)
        if np.any(tau_c != tau) and writing:
            n_clipped += 1
        d.ctrl[sc.act] = tau_c
        d.ctrl[sc.ring_act] = (d.qfrc_bias[sc.ring_dadr] + hc.kp * (ring_q - d.qpos[sc.ring_qadr])
                               - hc.kd * d.qvel[sc.ring_dadr])
        # ---- log (state at the start of the step, commands of this step)
        tip = d.site_xpos[sc.pen_tip_site].copy()
        slip = np.linalg.norm(((pts - x) @ Rm) - drift_ref, axis=1) * 1e3 if drift_ref is not None else np.zeros(3)
        if writing:
            xi_meas = float(-(sr.x_o @ palm))
            row = np.concatenate([
                [plan.t[kp_]], p_des, tip, [float(pen_down)], pts.ravel(), x, sr.w_d,
                [sr.xi_pred, xi_meas], f.ravel(), np.linalg.norm(f, axis=1), fm.ravel(),
                np.linalg.norm(fm, axis=1), [sr.d, np.nan], tau_c, slip, [float(have.sum())]])
            out[kp_] = row
            status_col[kp_] = sr.lp_status
            rich_act[kp_] = sr.rich_active
            if rec_every and kp_ % rec_every == 0:
                frames_t.append(plan.t[kp_])
                frames_q.append(d.qpos.copy())
            max_slip = max(max_slip, float(slip.max()))
            k_done = kp_ + 1
        elif k == n_settle - 1:
            pass
        # ---- failure detection
        err_mm = float(np.linalg.norm(tip - p_des)) * 1e3
        lost_steps = lost_steps + 1 if have.sum() < 2 else 0
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(tau))):
            status, reason = "unstable", "non-finite state or torque"
        elif d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0:
            status, reason = "unstable", "MuJoCo reported an unstable acceleration (bad qacc)"
        elif err_mm > hc.drop_mm:
            status, reason = "dropped", f"tip error {err_mm:.1f} mm > drop_mm {hc.drop_mm:g}"
        elif lost_steps > lost_max:
            status, reason = "dropped", f"fewer than 2 fingertips on the pen for > {hc.lost_contact_s:g} s"
        elif writing and slip.max() > hc.slip_mm:
            status, reason = "slip", f"fingertip {int(np.argmax(slip)) + 1} slid {slip.max():.1f} mm on the pen > slip_mm {hc.slip_mm:g}"
        if status != "ok":
            t_fail = (kp_ * dt) if writing else -(n_settle - k) * dt
            reason = f"{reason} at t = {t_fail:.3f} s"
            break
        for _ in range(n_sub):
            mujoco.mj_step(m, d)
        if k == n_settle - 1 or (n_settle == 0 and k == 0 and drift_ref is None):
            xs, Rs = d.xpos[sc.pen_body].copy(), d.xmat[sc.pen_body].reshape(3, 3).copy()
            pts_s, _, have_s, _ = contacts_now(xs, Rs)
            drift_ref = (pts_s - xs) @ Rs
        if progress is not None and writing and kp_ % 200 == 0:
            progress(kp_ / max(1, N - 1))
    wall = time.perf_counter() - t_wall0
    df = pd.DataFrame(out[:k_done], columns=cols)
    df["lp_status"] = status_col[:k_done]
    sim_time = (k_done + min(k + 1, n_settle)) * dt
    summary = _summary(df, plan, status, reason, wall, sim_time, counts, n_clipped, max_slip, rich,
                       rich_act[:k_done])
    return HandRun(df, summary, np.asarray(frames_t), np.asarray(frames_q), sc)


def _summary(df, plan, status, reason, wall, sim_time, counts, n_clipped, max_slip, rich,
             rich_active) -> dict:
    pen = df["pen_down"].to_numpy() > 0.5 if len(df) else np.zeros(0, bool)
    err = (np.linalg.norm(df[[f"tip_{a}" for a in "xyz"]].to_numpy()
                          - df[[f"tip_des_{a}" for a in "xyz"]].to_numpy(), axis=1) * 1e3
           if len(df) else np.zeros(0))
    ftot = df[["f1", "f2", "f3"]].sum(axis=1).to_numpy() if len(df) else np.zeros(0)
    fmtot = df[["fm1", "fm2", "fm3"]].sum(axis=1).to_numpy() if len(df) else np.zeros(0)
    completed = status == "ok" and len(df) == len(plan.t)
    return {
        "mode": "hand",
        "variant": "rich" if rich else "norich",
        "path": plan.name,
        "status": status,
        "status_code": STATUS_CODES[status],
        "failure": reason,
        "completed": bool(completed),
        "steps": int(len(df)),
        "steps_planned": int(len(plan.t)),
        "rms_tip_error_mm": float(np.sqrt(np.mean(err[pen] ** 2))) if pen.any() else float("nan"),
        "max_tip_error_mm": float(err[pen].max()) if pen.any() else float("nan"),
        "rms_tip_error_all_mm": float(np.sqrt(np.mean(err ** 2))) if len(err) else float("nan"),
        "mean_total_finger_force_N": float(ftot.mean()) if len(ftot) else float("nan"),
        "peak_total_finger_force_N": float(ftot.max()) if len(ftot) else float("nan"),
        "mean_total_measured_finger_force_N": float(fmtot.mean()) if len(fmtot) else float("nan"),
        "rich_active_fraction": float(rich_active.mean()) if len(df) else float("nan"),
        "lp_status_counts": {k: int(v) for k, v in counts.items()},
        "lp_fallbacks": int(counts.get("fallback", 0) + counts.get("relaxed", 0) + counts.get("failed", 0)),
        "torque_clipped_steps": int(n_clipped),
        "max_slip_mm": float(max_slip),
        "slip_events": int(status == "slip"),
        "drop_events": int(status == "dropped"),
        "wall_time_s": float(wall),
        "sim_time_s": float(sim_time),
        "real_time_factor": float(sim_time / wall) if wall > 0 else float("nan"),
    }


def config_from(cfg, **overrides) -> HandModeConfig:
    """:class:`HandModeConfig` with the physics/control steps of the config's ``sim`` block
    (``physics_dt``, ``control_hz``) when present, then ``overrides``."""
    kw: dict[str, Any] = {}
    sim = getattr(cfg, "sim", None)
    if sim is not None:
        kw["physics_dt"] = float(sim.physics_dt)
        kw["control_dt"] = 1.0 / float(sim.control_hz)
    kw.update(overrides)
    return HandModeConfig(**kw)


def run_hand(desc, reg, plan, cfg, *, rich: bool = True, grasp: dict | None = None,
             hc: HandModeConfig | None = None, **kw) -> HandRun:
    """Entry point for ``rich-ocp simulate --mode hand`` (see :func:`simulate_hand`)."""
    return simulate_hand(desc, reg, plan, cfg, rich=rich, grasp=grasp,
                         hc=hc if hc is not None else config_from(cfg), **kw)
