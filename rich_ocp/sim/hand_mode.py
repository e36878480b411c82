"""Hand mode: the torque-controlled hand holds the pen through real MuJoCo contacts only.

The pen is a free body held only by the three fingertips, the internal link on the palm
(``p_r``) and the paper under the tip; there is no weld, equality constraint or mocap body.
Per control step (``sim.control_hz``; physics ``sim.physics_dt``), one compiled law
(:func:`build`; its state — posture reference and filters, latched contacts, slip integrals
— is explicit):

1. **Sensing** (MuJoCo's sensors of the last physics step, :mod:`rich_ocp.sim.scene`): the
   pen's pose and twist (frame sensors); per finger the contact sensor of its distal body on
   the pen (``found``, net force on the pen ``fm_i``, the force-weighted contact point ``p_i``)
   and of its largest-force contact (the pen's velocity relative to the fingertip there, whose
   tangential part is the sliding velocity); the palm's and the paper's forces; the largest
   normal force on any finger capsule (a *link contact*). A finger that touches nothing keeps
   its last contact point, carried with the pen.
2. **Controller** (:func:`rich_ocp.sim.controller.fused_graph`, as object mode): the desired wrench
   (pose map, gravity, paper friction, object-level PD) at the sensed pose, RICH (or not), the
   per-step force LP on the sensed contact points.
3. **Joint torques** of the 12 writing joints:
   ``τ = J_c(q)ᵀ f + b(q, q̇) + M(q) q̈_ref + b_j q̇_ref + P τ_PD``,
   ``τ_PD = K_p (q_ref − q) + K_d (q̇_ref − q̇)``. ``J_cᵀ f`` at the sensed contact point on the
   distal link, ``b`` MuJoCo's bias forces, ``M`` the joint-space mass matrix with the hand
   mode's armature, ``b_j`` the joints' damping. ``q_ref`` follows the pen: the fingertip-sphere
   centres where they are on the pen (pen frame, low-passed at ``sim.hand.follow_grasp_hz``:
   rolling, penetration and creep are followed) carried with the pen's *desired* pose; one
   damped-least-squares IK step per control step from the previous ``q_ref`` plus a pull
   towards the grasp posture in each finger's null space (``null_gain``), clipped to the joint
   limits; ``q̇_ref``, ``q̈_ref`` its low-passed finite differences (``ref_filter_hz``).
   ``P`` (``palm_free``, while RICH is active and all three fingertips touch the pen) removes
   the PD's generalised force on the palm-gap motion (:func:`palm_push_torque`), so the push
   onto the palm is the LP's alone.
   Torques are clipped to the actuator range (clipped steps are counted). The ring finger is
   curled out of the way (:func:`rich_ocp.sim.env.ring_hold`).
4. **Paper friction** (eq. 17) at the tip while it touches the paper (``sim.paper_friction:
   model``).
5. **The pen's force balance** in the log row, at the physics step the sensors read: the paper's
   force (contact plus the friction applied over the last period, kept in the state), the hand's
   other contacts on the pen (everything on the pen less the palm, the paper and the three
   distal links) and ``m (a − g)`` from MuJoCo's acceleration (:mod:`rich_ocp.study.xi_balance`).

Start: the fingers at the IK posture of the grasp carried to the plan's first point, the pen
on the pose map there, tip on the paper. For ``sim.hand.settle_s`` the controller holds that
point while the LP's forces ramp up over ``grip_ramp_s``; then the plan runs.

Frozen torques (constant active forces, the paper's Sec. I and Fig. 2; :mod:`rich_ocp.study.hypothesis`):
from the first row whose freeze flag (reference field ``freeze``) is set, the writing joints' commands
of that row are held — the whole ``τ`` above, ``J_cᵀ f`` with the bias, inertia and PD terms of
that instant — so the three fingers become constant-torque sources with no feedback (the ring
finger stays curled away under its hold); the logged ``tau*`` and ``f1x..f3z`` are the held ones. ``palm`` false
(:func:`session`) removes the palm contact and ``palm_free`` with it.

Failures (the run stops at the first): ``dropped`` (tip error above ``drop_mm``, or fewer than
two fingertips on the pen for longer than ``lost_contact_s``), ``slip`` (a fingertip slid more
than ``slip_mm`` on the pen since the plan started: the sliding velocity integrated in the pen
frame, net, so creep accumulates and jitter does not; the contact point's drift on the pen —
sliding *and* rolling — is reported separately), ``unstable``.

Contact model (``sim.hand``): elliptic cones, fingertip friction ``μ`` = ``friction.mu``, stiff
contacts (``solref`` 2 ms) and ``impratio`` 100: MuJoCo's friction is a soft constraint under
which a squeezed pen *creeps* at a rate ~1/impratio (a numerical artefact, not Coulomb
sliding; measured in ``benchmarks/hand_creep.py``: worst finger 0.35 mm/s at impratio 10,
0.03 mm/s at 100). The joints get an armature (reflected motor inertia) and a little damping:
without armature the 35 g distal links against the pen's tiny axial inertia make the contact
solution ring and throw the pen.
"""

from __future__ import annotations

import math

import numpy as np

from rich_ocp.model import kinematics
from rich_ocp.sim import env
from rich_ocp.sim.actuation import Actuation, Symbols, row_vector, tie_delta
from rich_ocp.sim.loop import Monitor, ThresholdRunMonitor, TipDropMonitor, UnstableMonitor
from rich_ocp.sim.schema import (
    CONTACT_FRAME,
    CONTROLLER_AUX,
    LP_ROWS,
    LP_SOLUTION,
    PLAN_REF,
    WRENCH,
    Layout,
    finger_force,
    finger_joints,
)

__all__ = ["build", "monitors", "palm_push_torque", "reference", "sensing", "session", "simulate",
           "summarize_run", "AUX", "PAR", "REF", "STATE"]

REF = PLAN_REF.extend("hand reference", [("grip_ramp", ()), ("freeze", ())])
"""A reference row: the plan's (:data:`rich_ocp.sim.schema.PLAN_REF`), the grip ramp (the LP's
forces are scaled by it while settling) and the freeze flag."""
STATE = Layout("hand state", [
    ("q_ref", 12), ("dq_ref", 12), ("ddq_ref", 12),  # the writing joints' posture reference, filtered
    ("cent_pen", (3, 3)),      # per finger (rows): its fingertip-sphere centre in the pen frame, low-passed
    ("last_pen", (3, 3)),      # per finger: its last contact point in the pen frame
    ("slide", (3, 3)),         # per finger: its sliding velocity integrated in the pen frame
    ("drift_ref", (3, 3)),     # per finger: its contact point in the pen frame when the plan started
    ("drift_on", ()),          # 1 once the plan has started
    ("frozen", ()), ("tau_frozen", 12), ("f_frozen", 9),   # the freeze flag seen, the held torques and forces
    ("paper_friction", 3),     # the paper friction applied over the last control period
])
"""Hand mode's internal state."""
PAR = Layout("hand parameters", [("q_grasp", 12), ("zero_grip", ()), ("palm", ())])
"""Hand mode's parameters: the grasp posture (the IK's null-space pull), 1 to zero the LP's
forces (tests of the failure detection), 1 when the scene has the palm contact."""
AUX = CONTROLLER_AUX.extend("hand aux", [("R_des", (3, 3), "F"), ("f_e", 3)])
"""What hand mode's ``lp_rows`` hands to its ``command``: :data:`rich_ocp.sim.schema.CONTROLLER_AUX`,
the desired pen orientation and the paper force ``f_e`` that ``w_d`` assumes."""


def palm_push_torque(ca, tau_pd, Jc, pts, x, tip, p_r, x_o):
    """The part (12,) of the joint-PD torques that pushes the pen onto or off the palm.

    The PD's fingertip forces ``f_pd,i = (J_i J_iᵀ)⁻¹ J_i τ_pd,i`` (``J_i`` the Jacobians of the
    contact points; the rest of the joints' torque rotates the distal link about its contact
    point and exerts no force there) give a wrench on the pen whose generalised force ``Q`` on
    the palm-gap motion — the rotation about the tip that moves the pen's point at ``p_r`` along
    ``x_o`` — is removed: the returned torques are ``J_iᵀ Δf_i`` with ``Δf = (Q / a) G_f⁺ w_r``
    (least-norm finger forces of ``w_r``, a unit force at ``p_r`` along ``x_o``, whose own
    generalised force is ``a``)."""
    f_pd = []
    for i in range(3):
        J = Jc[i]
        JJ = J @ J.T + 1e-9 * ca.DM.eye(3)
        f_pd.append(ca.solve(JJ, J @ tau_pd[finger_joints(i)]))
    u = p_r - tip
    om = ca.cross(u, x_o) / ca.dot(u, u)
    r = [pts[i] - x for i in range(3)]
    v_com = ca.cross(om, x - tip)
    Q = ca.dot(f_pd[0] + f_pd[1] + f_pd[2], v_com) + ca.dot(sum((ca.cross(r[i], f_pd[i]) for i in range(3)),
                                                                ca.SX.zeros(3)), om)
    m_r = ca.cross(p_r - x, x_o)
    a = ca.dot(x_o, v_com) + ca.dot(m_r, om)
    # G_f G_fᵀ = [[3 I, -S], [S, K]], S = [Σ r_i]x, K = Σ (|r_i|² I - r_i r_iᵀ): block elimination
    sv = r[0] + r[1] + r[2]
    S = ca.skew(sv)
    K = sum((ca.dot(ri, ri) * ca.DM.eye(3) - ri @ ri.T for ri in r), ca.SX.zeros(3, 3))
    y2 = ca.solve(K + S @ S / 3.0, m_r - S @ x_o / 3.0)
    y1 = (x_o + S @ y2) / 3.0
    out = []
    for i in range(3):
        df = (Q / a) * (y1 + ca.cross(y2, r[i]))
        out.append(Jc[i].T @ df)
    return ca.vertcat(*out)


def sensing(ca, scene, sens, last_pen):
    """What hand mode reads from the sensors of the last physics step (CasADi expressions of
    ``sensordata``; ``last_pen`` (3x3, rows) the fingers' last contact points in the pen frame):
    the pen's pose ``x``, ``R`` and twist ``v``, ``omega``; per finger ``have`` (touching),
    ``pts`` (the force-weighted contact point, else the last one carried with the pen), ``fm``
    (the measured force on the pen), ``c_local`` (``pts`` in the pen frame) and ``v_slide``
    (the fingertip's material point relative to the pen's at its largest-force contact,
    tangential: the sliding velocity); the palm's force ``palm``, the paper's normal force
    ``paper_fn`` and the largest finger-capsule normal force ``link_n``; for the pen's force
    balance the paper contact's force ``paper_F``, the net force ``pen_all`` of every contact on
    the pen and the pen's acceleration minus gravity ``acc`` (``a − g``)."""
    def read(name, field=None):
        return scene.read(sens, name, field)

    x = read("pen_pos")
    R = env.quat_to_mat(ca, read("pen_quat"))
    out = {"x": x, "R": R, "v": read("pen_linvel"), "omega": read("pen_angvel"),
           "have": [], "pts": [], "fm": [], "c_local": [], "v_slide": []}
    for i in range(3):
        tip, slip = f"tip{i}", f"slip{i}"
        found = read(tip, "found") > 0
        F = read(tip, "force")
        # the force-weighted centroid, or (no force yet: MuJoCo then reports the origin) the
        # position of the touching contact itself; a finger that touches nothing keeps its point
        p_touch = ca.if_else(ca.dot(F, F) > 1e-18, read(tip, "pos"), read(slip, "pos"))
        p_i = ca.if_else(found, p_touch, x + R @ last_pen[i, :].T)
        out["have"].append(found)
        out["pts"].append(p_i)
        out["fm"].append(ca.if_else(found, F, ca.SX.zeros(3)))
        out["c_local"].append(R.T @ (p_i - x))
        nrm, tng = read(slip, "normal"), read(slip, "tangent")
        lv = CONTACT_FRAME.view(read(slip, "linvel"))
        t2 = ca.cross(nrm, tng)
        # linvel: the pen (second body) relative to the finger (first), contact frame [n, t1, t2]
        out["v_slide"].append(ca.if_else(read(slip, "found") > 0, -(lv["tangent1"] * tng + lv["tangent2"] * t2),
                                         ca.SX.zeros(3)))
    out["palm"] = read("palm", "force")
    out["paper_F"] = read("paper", "force")
    out["paper_fn"] = ca.dot(out["paper_F"], ca.DM(scene.paper_normal))
    out["pen_all"] = read("pen_all", "force")
    out["acc"] = read("pen_acc")
    link_n = ca.SX(0)
    for name in scene.link_sensors:
        normal = CONTACT_FRAME.view(read(name, "force"))["normal"]   # maxforce: in the contact frame
        link_n = ca.fmax(link_n, ca.if_else(read(name, "found") > 0, normal, 0))
    out["link_n"] = link_n
    return out


def reference(plan, n_settle: int, n_ramp: int, w_extra=None, f_ext=None) -> np.ndarray:
    """The reference table (:data:`REF`, rows ``k = −n_settle .. N−1``): the plan's
    (:func:`rich_ocp.sim.object_mode.plan_reference`; the pen-down flag while settling is the
    plan's first), the grip ramp and the freeze flag (0 here)."""
    from rich_ocp.sim.object_mode import plan_reference

    table = plan_reference(REF, plan, n_settle, w_extra, f_ext)
    REF.view(table[:n_settle])["pen_down"] = float(plan.pen_down[0])
    REF.view(table)["grip_ramp"] = np.minimum(1.0, (np.arange(len(table)) + 1) / max(1, n_ramp))
    return table


def build(scene, inputs, cfg, *, rich: bool, dw, q0) -> tuple[Actuation, dict]:
    """The hand mode's :class:`Actuation` for ``scene`` (see the module docstring)."""
    import casadi as ca

    from rich_ocp.sim.controller import fused_graph
    from rich_ocp.model.hand import HandKinematics
    from rich_ocp.core.rich import lp_weights

    m = scene.model
    s, hc = cfg.sim, cfg.sim.hand
    dt = 1.0 / s.control_hz
    desc = inputs.desc
    pm = dw.pm
    l_c = pm.pen.l_c
    n_paper = scene.paper_normal
    kin = HandKinematics(desc, -cfg.paper.gravity * n_paper)
    fingers = scene.fingers
    fdesc = [desc.finger(f) for f in fingers]
    lo = np.concatenate([fd.limits[:, 0] for fd in fdesc])
    hi = np.concatenate([fd.limits[:, 1] for fd in fdesc])
    d_arm = float(hc.armature) - float(desc.armature)       # HandKinematics.mass includes desc.armature
    alpha_g = 1.0 - math.exp(-2 * math.pi * hc.follow_grasp_hz * dt) if hc.follow_grasp_hz > 0 else 0.0
    alpha_f = 1.0 - math.exp(-2 * math.pi * hc.ref_filter_hz * dt)
    tau_lim = float(scene.tau_limit)
    sym = Symbols(m, state=STATE, ref=REF, par=PAR)
    state, ref, par = STATE.view(sym.state), REF.view(sym.ref), PAR.view(sym.par)
    q_ref, dq_ref, ddq_ref = state["q_ref"], state["dq_ref"], state["ddq_ref"]
    cent_pen, last_pen, slide, drift_ref = state["cent_pen"], state["last_pen"], state["slide"], state["drift_ref"]
    drift_on = state["drift_on"]
    sn = sensing(ca, scene, sym.sens, last_pen)
    x, R, v_s, om_s = sn["x"], sn["R"], sn["v"], sn["omega"]
    have, pts, f_meas, c_loc, v_slide = sn["have"], sn["pts"], sn["fm"], sn["c_local"], sn["v_slide"]
    have_v = ca.vertcat(*have)
    c_local = ca.vertcat(*[c.T for c in c_loc])      # (3, 3) rows
    palm, paper_fn, link_n = sn["palm"], sn["paper_fn"], sn["link_n"]

    # ---- controller
    g = fused_graph(dw, c_local, cfg.friction.mu, cfg.friction.c_max, rich, ref["p"], ref["v"], ref["a"],
                    ref["pen_down"], x, R, v_s, om_s, ref["w_add"])
    rows = LP_ROWS.pack({"M": g["M"], "b": g["b"]})
    aux_out = AUX.pack({"f0": g["f0"], "Nf": g["Nf"], "w_d": g["w_d"], "xi": g["xi"], "tip": g["tip"], "C": g["C"],
                        "p_r": g["p_r"], "x_o": g["x_o"], "rich_sign": g["s"], "R_des": g["Rd"], "f_e": g["f_e"]})
    lp_rows = ca.Function("rich_lp_rows", sym.lp_rows_inputs(), [rows, aux_out])
    aux = AUX.view(sym.set_aux(AUX))
    f0, Nf = aux["f0"], aux["Nf"]
    w_d, xi, tip = aux["w_d"], aux["xi"], aux["tip"]
    C = aux.rows("C")
    p_r, x_o, rich_sign = aux["p_r"], aux["x_o"], aux["rich_sign"]
    R_des = aux["R_des"]
    f_e = aux["f_e"]
    lp = LP_SOLUTION.view(sym.lp)
    failed = ca.logic_and(sym.code >= 2.5, sym.code <= 3.5)   # code 3 (code 4 keeps a solution)
    f_lp = ca.if_else(failed, f0, f0 + Nf @ lp["lam"])
    f = f_lp * ref["grip_ramp"] * (1 - par["zero_grip"])
    F = [f[finger_force(i)] for i in range(3)]
    writing = ref["writing"]
    # ---- posture reference: the sphere centres, where they are on the pen, carried with the desired pose
    c_des = ref["p"] + l_c * R_des[:, 2]
    cent_new = []
    for i, fg in enumerate(fingers):
        cent_act = R.T @ (scene.read(sym.sens, f"site_{fg}") - x)
        upd = writing * alpha_g * have[i]
        cent_new.append(cent_pen[i, :].T + upd * (cent_act - cent_pen[i, :].T))
    q = sym.qpos[scene.qadr.tolist()]
    dq = sym.qvel[scene.dadr.tolist()]
    q_grasp = par["q_grasp"]
    dq_ik = []
    for i, fg in enumerate(fingers):
        qi = q_ref[finger_joints(i)]
        target = c_des + R_des @ cent_new[i]
        e = target - kin.fk_tip[fg](qi)
        J = kin.jac_tip[fg](qi)
        X = ca.solve(J @ J.T + 1e-6 * ca.DM.eye(3), ca.horzcat(e, J))
        JtX = J.T @ X
        u = hc.null_gain * (q_grasp[finger_joints(i)] - qi)
        dq_ik.append(JtX[:, 0] + (u - JtX[:, 1:] @ u) if hc.null_gain > 0 else JtX[:, 0])
    q_new = ca.fmin(ca.fmax(q_ref + ca.vertcat(*dq_ik), ca.DM(lo)), ca.DM(hi))
    dq_new = (q_new - q_ref) / dt
    dq_f = dq_ref + alpha_f * (dq_new - dq_ref)
    ddq_new = ddq_ref + alpha_f * ((dq_f - dq_ref) / dt - ddq_ref)
    # ---- torques
    bias = sym.bias[scene.dadr.tolist()]
    Macc, JcTf, Jc = [], [], []
    for i, fg in enumerate(fingers):
        qi = q[finger_joints(i)]
        Mi = kin.mass[fg](qi) + d_arm * ca.DM.eye(4)
        Macc.append(Mi @ ddq_new[finger_joints(i)])
        Ji = kinematics.point_jacobian(kinematics.CASADI, kinematics.frames(kinematics.CASADI, kin.chain[fg], qi),
                                       pts[i])
        Jc.append(Ji)
        JcTf.append(Ji.T @ F[i])
    tau_pd = hc.kp * (q_new - q) + hc.kd * (dq_f - dq)
    tip_now = x - l_c * R[:, 2]
    if hc.palm_free:
        # the PD's forces act at the contact points only where the fingertips touch: the
        # projection applies while RICH is active and all three do (and the scene has a palm)
        push = palm_push_torque(ca, tau_pd, Jc, pts, x, tip_now, p_r, x_o)
        all_touch = have[0] * have[1] * have[2]
        tau_pd = tau_pd - ca.if_else((rich_sign > 0) * all_touch * (par["palm"] > 0.5), push, ca.SX.zeros(12))
    tau = bias + ca.vertcat(*Macc) + ca.vertcat(*JcTf) + tau_pd + float(hc.damping) * dq_f
    tau_c = ca.fmin(ca.fmax(tau, -tau_lim), tau_lim)
    clipped = ca.mmax(ca.fabs(tau_c - tau)) > 0
    ring = env.ring_hold(sym.bias[scene.ring_dadr.tolist()], sym.qpos[scene.ring_qadr.tolist()],
                         sym.qvel[scene.ring_dadr.tolist()], ca.DM(np.asarray(hc.ring_q, float)), hc.kp, hc.kd)
    ring = ca.fmin(ca.fmax(ring, -tau_lim), tau_lim)
    # frozen torques (constant active forces, Sec. I, Fig. 2): from the first row whose freeze
    # flag is set, the writing joints' commands of that row (tau = J_c^T f + bias + inertia + PD)
    # are held, and so is the logged f; the ring finger stays curled away under its PD
    frozen = state["frozen"] > 0.5
    tau_used = ca.if_else(frozen, state["tau_frozen"], tau_c)
    f_log = ca.if_else(frozen, state["f_frozen"], f)
    frozen_next = ca.fmax(state["frozen"], ref["freeze"] > 0.5)
    # ---- paper friction at the tip (the pen's latest velocity)
    pen_vel = scene.pen_qvel(sym.qvel)
    v_o = pen_vel["linvel"]
    om_q = R @ pen_vel["angvel"]
    if s.paper_friction == "model":
        paper_wrench = env.paper_friction_wrench(ca, x, v_o, om_q, tip_now, n_paper, cfg.paper.c0, cfg.paper.cv,
                                                 cfg.paper.eps_v, paper_fn > 0)
    else:
        paper_wrench = ca.SX.zeros(WRENCH.size)
    xfrc = paper_wrench + ref["f_ext"]
    # ---- slip (net sliding in the pen frame) and drift since the plan started
    start = writing * (1 - drift_on)
    slide_new, slip, drift, drift_new = [], [], [], []
    for i in range(3):
        dr = drift_ref[i, :].T + start * (c_loc[i] - drift_ref[i, :].T)
        drift_new.append(dr)
        sl = slide[i, :].T + writing * dt * have[i] * (R.T @ v_slide[i])
        slide_new.append(sl)
        slip.append(ca.norm_2(sl) * 1e3)
        drift.append(ca.norm_2(c_loc[i] - dr) * 1e3)
    state_new = STATE.pack({
        "q_ref": q_new, "dq_ref": dq_f, "ddq_ref": ddq_new, "cent_pen": cent_new, "last_pen": c_loc,
        "slide": slide_new, "drift_ref": drift_new, "drift_on": ca.fmax(drift_on, writing), "frozen": frozen_next,
        "tau_frozen": tau_used, "f_frozen": f_log, "paper_friction": WRENCH.get(paper_wrench, "force"),
    })
    # the pen's force balance at the physics step the sensors read: the paper (its contact and the
    # friction applied over the last period), the hand's other contacts (every contact on the pen
    # less the palm, the paper and the writing fingers' distal links), m (a − g)
    tip_F = [scene.read(sym.sens, f"tip{i}", "force") for i in range(3)]
    other = sn["pen_all"] - palm - sn["paper_F"] - (tip_F[0] + tip_F[1] + tip_F[2])
    mass = float(m.body_mass[scene.pen_body])
    fn = ca.vertcat(*[ca.norm_2(f_log[finger_force(i)]) for i in range(3)])
    fmn = ca.vertcat(*[ca.norm_2(v) for v in f_meas])
    row = row_vector("hand", {
        "t": ref["t"], "tip_des_x": ref["p"], "tip_x": tip, "pen_down": ref["pen_down"], "p1x": ca.vertcat(*C),
        "com_x": x, "wd0": w_d, "xi_pred": xi, "xi_meas": -ca.dot(x_o, palm), "f1x": f_log, "f1": fn,
        "fm1x": ca.vertcat(*f_meas), "fm1": fmn, "d": ca.if_else(failed, np.nan, lp["d"]), "lp_status": sym.code,
        "tau0": tau_used, "pr_x": p_r, "xo_x": x_o, "slip1": ca.vertcat(*slip), "drift1": ca.vertcat(*drift),
        "n_contacts": ca.sum1(have_v), "link_force": link_n, "writing": writing, "rich_active": rich_sign > 0,
        "clipped": clipped, "flags": ca.SX(0), "paper_model_x": f_e, "paper_x": sn["paper_F"] + state["paper_friction"],
        "other_x": other, "inertial_x": mass * sn["acc"],
    })
    command = ca.Function("rich_command", sym.command_inputs(), [ca.vertcat(tau_used, ring), xfrc, state_new, row])
    act = Actuation(name=f"hand_{'rich' if rich else 'norich'}", mode="hand", lp_rows=lp_rows, command=command,
                    state_layout=STATE, ref_layout=REF, par_layout=PAR, aux_layout=AUX,
                    state0=STATE.zeros(), par=PAR.pack({"q_grasp": q0, "zero_grip": 0.0, "palm": 1.0}),
                    ref=REF.zeros(0), k0=0,
                    act=np.concatenate([scene.act, scene.ring_act]).astype(np.int32), pen_body=scene.pen_body,
                    W=lp_weights(cfg.friction.mu), W_fb=lp_weights(cfg.friction.mu, fallback=True),
                    min_force_eps=cfg.sim.min_force_eps if cfg.sim.force_objective == "margin_then_min_force" else None,
                    tie_delta=tie_delta(cfg.sim), mu=float(cfg.friction.mu))
    return act, {"n_sub": int(round(dt / s.physics_dt))}


def monitors(cfg) -> list[Monitor]:
    hc = cfg.sim.hand
    dt = 1.0 / cfg.sim.control_hz
    lost_max = int(round(hc.lost_contact_s / dt))
    return [
        UnstableMonitor(),
        TipDropMonitor(hc.drop_mm, "drop_mm"),
        ThresholdRunMonitor(lambda log, sl: 2.0 - log["n_contacts"][sl], 0.5, lost_max, "dropped",
                            lambda v, n: f"fewer than 2 fingertips on the pen for > {hc.lost_contact_s:g} s"),
        ThresholdRunMonitor(lambda log, sl: np.fmax(np.fmax(log["slip1"][sl], log["slip2"][sl]), log["slip3"][sl]),
                            hc.slip_mm, 0, "slip",
                            lambda v, n: f"a fingertip slid {v:.1f} mm on the pen > slip_mm {hc.slip_mm:g}",
                            only_writing=True),
    ]


def _contact_fidelity(df, rich_active, reg, n_paper, hc) -> dict:
    """Whether hand mode keeps the contacts the paper's model assumes: the tip on the paper
    while the pen is down and the pen on the palm while RICH is active (docs/data.md)."""
    out: dict = {}
    down = df["pen_down"].to_numpy() > 0.5
    h = (df[["tip_x", "tip_y", "tip_z"]].to_numpy() - np.asarray(reg.paper_origin, float)) @ n_paper * 1e3
    hd = h[down]
    out["paper_contact_fraction"] = float(np.mean(np.abs(hd) <= hc.paper_height_tol_mm)) if hd.size else float("nan")
    for key, val in (("tip_height_median_mm", np.median), ("tip_height_p05_mm", lambda v: np.percentile(v, 5)),
                     ("tip_height_p95_mm", lambda v: np.percentile(v, 95)),
                     ("tip_height_max_abs_mm", lambda v: np.max(np.abs(v)))):
        out[key] = float(val(hd)) if hd.size else float("nan")
    ra = np.asarray(rich_active, bool)
    xm = df["xi_meas"].to_numpy()
    out["palm_contact_fraction"] = float(np.mean(xm[ra] > hc.palm_contact_N)) if ra.any() else float("nan")
    out["palm_contact_fraction_all"] = float(np.mean(xm > hc.palm_contact_N)) if len(xm) else float("nan")
    return out


def initial_state(scene, data, inputs, pm, hc):
    """Fingers at the IK posture of the grasp carried to the plan's first point, the pen on the
    pose map there (tip on the paper), the ring finger curled. Returns ``(q0, state0)``."""
    import mujoco

    reg, grasp = inputs.reg, inputs.grasp
    R_start, com_start, quat = env.start_pose(pm, inputs.plan.pos[0])
    R_reg = pm.pen.R0
    com_reg = np.asarray(reg.pen_com, float)
    contacts0 = com_start + (grasp.contacts - com_reg) @ (R_start @ R_reg.T).T
    tip0 = com_start - pm.pen.l_c * R_start[:, 2]
    centres0 = env.sphere_centres(contacts0, tip0, R_start[:, 2], float(inputs.desc.tip_radius))
    q0, _ = env.grasp_posture(inputs.desc, scene.fingers, contacts0, tip0, R_start[:, 2], grasp.q,
                              depth=-hc.initial_gap_mm * 1e-3)   # a gap: no contact decided by rounding
    data.qpos[scene.qadr] = q0
    data.qpos[scene.ring_qadr] = np.asarray(hc.ring_q, float)
    pen = scene.pen_qpos(data.qpos)
    pen["pos"], pen["quat"] = com_start, quat
    mujoco.mj_forward(scene.model, data)
    # the fingers start gravity-compensated (as the first control step holds them): the first
    # sensed contacts are the grasp's, not the fingers' weight on the pen
    data.ctrl[scene.act] = np.clip(data.qfrc_bias[scene.dadr], -scene.tau_limit, scene.tau_limit)
    data.ctrl[scene.ring_act] = np.clip(data.qfrc_bias[scene.ring_dadr], -scene.tau_limit, scene.tau_limit)
    mujoco.mj_forward(scene.model, data)
    x = data.xpos[scene.pen_body].copy()
    Rm = data.xmat[scene.pen_body].reshape(3, 3).copy()
    state0 = STATE.zeros()
    state = STATE.view(state0)
    state["q_ref"] = q0
    state["cent_pen"] = (centres0 - x) @ Rm
    state["last_pen"] = (contacts0 - x) @ Rm
    return q0, state0


def session(inputs, cfg, *, rich: bool = True, lp: str | None = None, record: bool = False, scene=None,
            w_extra=None, f_ext=None, zero_grip: bool = False, palm: bool = True, plant=None):
    """Hand mode's :class:`rich_ocp.sim.loop.Session` for ``inputs`` (see :func:`simulate`);
    ``palm`` false removes the palm contact (:func:`rich_ocp.sim.scene.build_scene`) and with it
    ``palm_free``: the fingertips alone hold the pen. ``plant`` (a
    :class:`rich_ocp.sim.plant.Plant`) makes the simulated plant differ from the controller's
    model, which stays that of ``inputs`` and ``cfg``."""
    import mujoco

    from rich_ocp.model.wrench import build_desired_wrench
    from rich_ocp.sim import loop
    from rich_ocp.sim.scene import build_scene

    s, hc = cfg.sim, cfg.sim.hand
    plan, reg = inputs.plan, inputs.reg
    dt = 1.0 / s.control_hz
    if abs(plan.dt - dt) > 1e-12:
        raise ValueError(f"sim: plan dt {plan.dt} differs from the control period {dt}")
    sc = scene if scene is not None else build_scene(inputs.desc, reg, cfg, "hand", palm=palm, plant=plant)
    m = sc.model
    d = mujoco.MjData(m)
    dw = build_desired_wrench(reg, cfg)
    try:
        q0, state0 = initial_state(sc, d, inputs, dw.pm, hc)
    except ValueError as exc:
        raise ValueError(f"hand mode: {exc} at the plan's first point") from None
    act, info = build(sc, inputs, cfg, rich=rich, dw=dw, q0=q0)
    n_settle = int(round(hc.settle_s / dt))
    act.state0 = state0
    act.par = PAR.pack({"q_grasp": q0, "zero_grip": 1.0 if zero_grip else 0.0, "palm": 1.0 if palm else 0.0})
    act.ref = reference(plan, n_settle, int(round(hc.grip_ramp_s / dt)), w_extra, f_ext)
    act.k0 = -n_settle
    if plant is not None:
        plant.attach(act, sc, dt)
    ses = loop.Session(sc, d, act, monitors(cfg), n_sub=info["n_sub"], lp=lp or s.lp, frames_hz=hc.record_hz,
                       control_hz=s.control_hz, record=record)
    ses.info = {"n_settle": n_settle, "pm": dw.pm, "dt": dt, "rich": rich, "lp": lp or s.lp,
                "n_ramp": int(round(hc.grip_ramp_s / dt)), "palm": palm}
    return ses


def summarize_run(ses, res, log, plan, cfg, grasp, reg) -> tuple:
    """The run's CSV table and summary (docs/data.md) from its log."""
    from rich_ocp.sim.schema import STATUS_CODES, summarize, to_frame

    hc = cfg.sim.hand
    n_settle, dt = ses.info["n_settle"], ses.info["dt"]
    writing = slice(n_settle, res.n_rows)
    wl = log[writing]
    df = to_frame(wl, "hand")
    ra = wl["rich_active"] > 0.5
    summary = summarize(df, ra, wl["ctrl_us"])
    n_settle_done = min(res.n_rows, n_settle)
    sim_time = res.n_rows * dt
    fmtot = df[["fm1", "fm2", "fm3"]].sum(axis=1).to_numpy() if len(df) else np.zeros(0)
    sl = np.fmax(np.fmax(wl["slip1"], wl["slip2"]), wl["slip3"]) if len(wl) else np.zeros(0)
    dr = np.fmax(np.fmax(wl["drift1"], wl["drift2"]), wl["drift3"]) if len(wl) else np.zeros(0)
    counts = summary["lp_status_counts"]
    summary.update({
        "status": res.status, "status_code": STATUS_CODES[res.status], "failure_reason": res.reason,
        "mode": "hand", "variant": "rich" if ses.info["rich"] else "norich", "path": plan.name,
        "completed": bool(res.status == "ok" and len(df) == len(plan.t)),
        "steps_planned": int(len(plan.t)), "steps_done": int(len(df)),
        "plan_duration_s": float(plan.duration), "settle_s": float(n_settle_done * dt),
        "wall_time_s": float(res.wall_s), "cpu_time_s": float(res.cpu_s), "simulated_time_s": float(sim_time),
        "real_time_factor": float(sim_time / res.wall_s) if res.wall_s > 0 else float("nan"),
        "real_time_factor_cpu": float(sim_time / res.cpu_s) if res.cpu_s > 0 else float("nan"),
        "slip_events": int(res.status == "slip"), "drop_events": int(res.status == "dropped"),
        "max_slip_mm": float(np.max(sl)) if len(sl) else 0.0,
        "max_contact_drift_mm": float(np.max(dr)) if len(dr) else 0.0,
        "link_contact_steps": int(np.sum(wl["link_force"] > hc.link_contact_N)),
        "link_contact_max_N": float(np.max(wl["link_force"])) if len(wl) else 0.0,
        "mean_total_measured_force_N": float(fmtot.mean()) if len(fmtot) else float("nan"),
        "lp_status_counts_writing": counts,
        "torque_clipped_steps": int(np.sum(wl["clipped"] > 0.5)),
        "contacts_source": grasp.source, "grasp_sample_id": grasp.sample_id,
        "lp_path": ses.info["lp"], "force_objective": cfg.sim.force_objective,
        "stepper": "native" if ses.stepper.native else "python",
        "time_split_us": {"controller": float(np.median(log["ctrl_us"])) if len(log) else float("nan"),
                          "command": float(np.median(log["cmd_us"])) if len(log) else float("nan"),
                          "physics": float(np.median(log["phys_us"])) if len(log) else float("nan")},
    })
    summary.update(_contact_fidelity(df, ra, reg, ses.scene.paper_normal, hc))
    return df, summary


def simulate(inputs, cfg, *, rich: bool = True, lp: str | None = None, w_extra=None, f_ext=None, progress=None,
             record: bool = False, zero_grip: bool = False, scene=None, plant=None):
    """Hand mode along ``inputs.plan``; returns a :class:`rich_ocp.sim.loop.SimRun`.
    ``zero_grip`` zeroes the LP's finger forces (a deliberate failure, for tests of the
    failure detection); ``w_extra``, ``f_ext``, ``record`` as in object mode; ``plant`` as in
    :func:`session`."""
    from rich_ocp.sim import loop

    ses = session(inputs, cfg, rich=rich, lp=lp, record=record, scene=scene, w_extra=w_extra, f_ext=f_ext,
                  zero_grip=zero_grip, plant=plant)
    res, log = ses.run(progress=progress)
    df, summary = summarize_run(ses, res, log, inputs.plan, cfg, inputs.grasp, inputs.reg)
    return loop.SimRun(df, summary, res.frames_t, res.frames_qpos, log, ses.stepper, ses.scene)
