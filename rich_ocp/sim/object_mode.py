"""Object mode (the paper's assumption that the hand is fast): the per-step LP's fingertip forces
are applied to the free pen directly.

The pen is a free body; the fingertip forces of :func:`rich_ocp.controller.fused_graph`
(desired wrench, RICH, the per-step LP) act on it at the contact points fixed in the pen frame,
as one wrench about its centre of mass (``xfrc_applied``: ``Σ f_i`` and ``Σ (p_i − p_o) × f_i``),
plus eq. (17)'s tangential paper friction while the tip touches the paper
(:func:`rich_ocp.sim.env.paper_friction_wrench`). The fingers do not collide; the palm
contact at ``p_r`` and the paper are real MuJoCo contacts (:mod:`rich_ocp.sim.scene`), so the
palm's reaction arises by itself and is measured: ``xi_meas = −F_palm·x_o``, the mean over the
physics steps of the control period that the row's command acts on (contact sensor ``palm``);
over the same steps, the pen's force balance (``paper_*``: the paper contact's mean force plus the
friction applied; ``inertial_*``: ``m (a − g)`` from the mean of MuJoCo's acceleration; ``other_*``:
0, nothing else touches the pen). The pen's state is read from ``qpos``/``qvel`` at the start of
each control step.

The pen starts on the pose map at the path's first point (the tip on the paper), at rest; the
contacts are the grasp's (:func:`rich_ocp.sim.inputs.initial_grasp`). For ``sim.settle_s`` the
controller holds the plan's first point, then the plan runs (row ``k`` at plan time ``t_k``;
settling rows have ``t < 0`` and are not written to the CSV).

Torques (``tau0..tau11``): with ``sim.object_torques: ik`` (default), ``τ = Jᵀ f`` at an IK
posture that follows the pen: the fingertip-sphere centres at ``p_i + r_tip e_r``, one damped
Gauss–Newton step every :data:`IK_EVERY` control steps from the previous posture (joint limits
clipped), inside the compiled law, fingertip Jacobians of :class:`rich_ocp.hand.HandKinematics`
(equal to MuJoCo's ``mj_jacSite`` to 1e-16; between updates the last Jacobians are used); the
start posture is :class:`IKTracker`'s (50 steps, MuJoCo). ``zero`` logs zeros. With ``sim.object_hand`` the scene also holds the
(non-colliding, gravity-compensated) hand, posed at the IK posture (for renders).

Frozen forces (constant active forces, the paper's Sec. I and Fig. 2; :mod:`rich_ocp.hypothesis`):
from the first row whose freeze flag (reference field ``freeze``) is set, the LP's
fingertip forces of that row are held, with their moment about the COM of that row: a constant
wrench whose forces translate with the pen but do not turn with it (the LP still runs but is
not applied). World-fixed forces at the contact points that turn with the pen would be a
different load: the squeeze ``f_n`` at radius ``r`` then gives the spin about the axis a
negative stiffness ``−Σ f_n r`` (about −0.09 N·m/rad against the pen's 2.5e-7 kg·m², an
e-folding time of ~2 ms), and the undisturbed pen tumbles out of the grip in 45 ms. The logged ``f1x..f3z`` and ``tau*``
are the applied forces. ``palm`` false (:func:`session`) removes the palm contact.

Failures (the run stops at the first; ``summary['status']`` not ``'ok'``): ``dropped`` (tip
error > ``sim.drop_tip_mm``, or the axis farther than ``sim.drop_axis_mm`` from the pivot, or
the pen surface more than ``sim.palm_gap_mm`` from the internal link for longer than
``sim.palm_loss_s``), ``unstable`` (non-finite state or a MuJoCo instability warning).
"""

from __future__ import annotations

import numpy as np

from rich_ocp.sim import env
from rich_ocp.sim.actuation import Actuation, Symbols, row_vector, tie_delta
from rich_ocp.sim.loop import Monitor, ThresholdRunMonitor, TipDropMonitor, UnstableMonitor
from rich_ocp.sim.schema import (
    CONTROLLER_AUX,
    LP_ROWS,
    LP_SOLUTION,
    PLAN_REF,
    WRENCH,
    Layout,
    LayoutError,
    finger_force,
    finger_joints,
    log_columns,
    xyz,
)

__all__ = ["IK_EVERY", "build", "monitors", "IKTracker", "plan_reference", "reference", "session", "simulate",
           "summarize_run", "ACC", "AUX", "PAR", "REF", "STATE"]

IK_EVERY = 50
"""The IK posture (for the logged torques) is updated every this many control steps."""

REF = PLAN_REF.extend("object reference", [("ik_update", ()), ("freeze", ())])
"""A reference row: the plan's (:data:`rich_ocp.sim.schema.PLAN_REF`), the IK posture's update flag
and the freeze flag."""
STATE = Layout("object state", [
    ("paper_touching", ()),                                  # the tip touched the paper over the last period
    ("q_ik", 12), ("jac1", (3, 4)), ("jac2", (3, 4)), ("jac3", (3, 4)),   # the IK posture, its fingertip Jacobians
    ("frozen", ()), ("f_frozen", 9), ("moment_frozen", 3),  # the freeze flag seen, the held forces and moment
])
"""Object mode's internal state."""
PAR = Layout("object parameters", [("c_local", (3, 3))])
"""Object mode's parameters: the contact points in the pen frame (rows)."""
AUX = CONTROLLER_AUX.extend("object aux", [("p_o", 3), ("f_e", 3)])
"""What object mode's ``lp_rows`` hands to its ``command``: :data:`rich_ocp.sim.schema.CONTROLLER_AUX`,
the pen's COM and the paper force ``f_e`` that ``w_d`` assumes."""
ACC = Layout("object physics sums", [("palm", 3), ("paper", 3), ("pen_acc", 3)])
"""``post``'s ``acc``: the sums over the physics steps of the sensors of these names (their force
or value)."""


class IKTracker:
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
        self.residual_max = 0.0

    def _fk(self):
        self.d.qpos[self.qadr] = self.q
        self.mj.mj_kinematics(self.m, self.d)
        self.mj.mj_comPos(self.m, self.d)

    def __call__(self, contacts, p_axis, z, iters: int = 1):
        targets = env.sphere_centres(contacts, p_axis, z, self.r_tip)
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


def plan_reference(layout: Layout, plan, n_settle: int, w_extra=None, f_ext=None) -> np.ndarray:
    """A reference table of ``layout`` (an extension of :data:`rich_ocp.sim.schema.PLAN_REF`; its
    other fields 0), rows ``k = −n_settle .. N−1``: the desired tip position, velocity,
    acceleration and pen-down flag (held at the plan's first point, pen down, while settling),
    plan time, the writing flag, an extra demand added to ``w_d`` (``w_extra(t)``, tests) and
    an external wrench on the pen (``f_ext(t)``, disturbances)."""
    N = len(plan.t)
    dt = float(plan.dt)
    table = layout.zeros(n_settle + N)
    settle, run = layout.view(table[:n_settle]), layout.view(table[n_settle:])
    settle["p"] = plan.pos[0]
    settle["pen_down"] = 1.0
    settle["t"] = (np.arange(n_settle) - n_settle) * dt
    run["p"], run["v"], run["a"] = plan.pos, plan.vel, plan.acc
    run["pen_down"] = plan.pen_down.astype(float)
    run["t"] = plan.t
    run["writing"] = 1.0
    for name, fn in (("w_add", w_extra), ("f_ext", f_ext)):
        if fn is not None:
            run[name] = np.array([fn(t) for t in plan.t]).reshape(N, layout.width(name))
    return table


def reference(plan, n_settle: int, w_extra=None, f_ext=None) -> np.ndarray:
    """The reference table (:data:`REF`): :func:`plan_reference`, the IK posture's update flag
    (every :data:`IK_EVERY` steps from the first) and the freeze flag (0 here; see :func:`build`)."""
    table = plan_reference(REF, plan, n_settle, w_extra, f_ext)
    REF.view(table[::IK_EVERY])["ik_update"] = 1.0        # the IK posture is updated on these steps
    return table


def build(scene, inputs, cfg, *, rich: bool, dw) -> tuple[Actuation, dict]:
    """The object mode's :class:`Actuation` (and facts for the summary) for ``scene``."""
    import casadi as ca

    from rich_ocp.controller import fused_graph
    from rich_ocp.rich import lp_weights

    m = scene.model
    s = cfg.sim
    n_sub = int(round(1.0 / (s.control_hz * s.physics_dt)))
    pm = dw.pm
    sym = Symbols(m, state=STATE, ref=REF, par=PAR)
    from rich_ocp.hand import HandKinematics

    kin = HandKinematics(inputs.desc)
    kin_r_tip = float(inputs.desc.tip_radius)
    fdesc = [inputs.desc.finger(f) for f in inputs.reg.fingers]
    lim_lo = np.concatenate([fd.limits[:, 0] for fd in fdesc])
    lim_hi = np.concatenate([fd.limits[:, 1] for fd in fdesc])
    pen_pos, pen_vel = scene.pen_qpos(sym.qpos), scene.pen_qvel(sym.qvel)
    p_o = pen_pos["pos"]
    R = env.quat_to_mat(ca, pen_pos["quat"])
    v_o = pen_vel["linvel"]
    om = R @ pen_vel["angvel"]                         # free joint: local angular velocity
    state, ref, par = STATE.view(sym.state), REF.view(sym.ref), PAR.view(sym.par)
    c_local = par["c_local"]                           # rows: contacts in the pen frame
    g = fused_graph(dw, c_local, cfg.friction.mu, cfg.friction.c_max, rich, ref["p"], ref["v"], ref["a"],
                    ref["pen_down"], p_o, R, v_o, om, ref["w_add"])
    rows = LP_ROWS.pack({"M": g["M"], "b": g["b"]})
    aux_out = AUX.pack({"f0": g["f0"], "Nf": g["Nf"], "w_d": g["w_d"], "xi": g["xi"], "tip": g["tip"], "C": g["C"],
                        "p_r": g["p_r"], "x_o": g["x_o"], "rich_sign": g["s"], "p_o": p_o, "f_e": g["f_e"]})
    lp_rows = ca.Function("rich_lp_rows", sym.lp_rows_inputs(), [rows, aux_out])
    # the command, from the controller's aux
    aux = AUX.view(sym.set_aux(AUX))
    f0, Nf = aux["f0"], aux["Nf"]
    w_d, xi, tip = aux["w_d"], aux["xi"], aux["tip"]
    C = aux.rows("C")
    p_r, x_o, rich_sign, po, f_e = aux["p_r"], aux["x_o"], aux["rich_sign"], aux["p_o"], aux["f_e"]
    lp = LP_SOLUTION.view(sym.lp)
    failed = ca.logic_and(sym.code >= 2.5, sym.code <= 3.5)   # code 3 (code 4 keeps a solution)
    f_lp = ca.if_else(failed, f0, f0 + Nf @ lp["lam"])
    # frozen forces (constant active forces, Sec. I, Fig. 2): from the first row whose freeze
    # flag is set, the LP's forces of that row and their moment about the COM at that row
    frozen = state["frozen"] > 0.5
    f = ca.if_else(frozen, state["f_frozen"], f_lp)
    frozen_next = ca.fmax(state["frozen"], ref["freeze"] > 0.5)
    dmargin = ca.if_else(failed, np.nan, lp["d"])
    F = [f[finger_force(i)] for i in range(3)]
    Ftot = F[0] + F[1] + F[2]
    Mtot = ca.if_else(frozen, state["moment_frozen"],
                      sum((ca.cross(C[i] - po, F[i]) for i in range(3)), ca.SX.zeros(3)))
    touching = state["paper_touching"]
    if s.paper_friction == "model":
        paper_wrench = env.paper_friction_wrench(ca, po, v_o, om, tip, scene.paper_normal, cfg.paper.c0, cfg.paper.cv,
                                                 cfg.paper.eps_v, touching)
    else:
        paper_wrench = ca.SX.zeros(WRENCH.size)
    xfrc = WRENCH.pack({"force": Ftot, "torque": Mtot}) + paper_wrench + ref["f_ext"]
    # the IK posture for the logged torques: one damped Gauss-Newton step on the update steps
    # (the fingertip-sphere centres at p_i + r_tip e_r), Jacobians at that posture
    q_ik = state["q_ik"]
    J_old = [state[f"jac{i + 1}"] for i in range(3)]     # (3, 4)
    upd = ref["ik_update"]
    q_new, J_new, res = [], [], ca.SX(0)
    zax = R[:, 2]
    for i, fg in enumerate(inputs.reg.fingers):
        v = C[i] - po
        v = v - ca.dot(v, zax) * zax
        target = C[i] + kin_r_tip * v / ca.norm_2(v)
        qi = q_ik[finger_joints(i)]
        Ji = kin.jac_tip[fg](qi)
        e = target - kin.fk_tip[fg](qi)
        dq = Ji.T @ ca.solve(Ji @ Ji.T + 1e-6 * ca.DM.eye(3), e)
        qn = ca.fmin(ca.fmax(qi + dq, ca.DM(lim_lo[finger_joints(i)])), ca.DM(lim_hi[finger_joints(i)]))
        q_new.append(qn)
        J_new.append(kin.jac_tip[fg](qn))
        res = ca.fmax(res, ca.norm_2(target - kin.fk_tip[fg](qn)))
    if s.object_torques == "ik":
        J = [ca.if_else(upd > 0.5, J_new[i], J_old[i]) for i in range(3)]
        q_ik_next = ca.if_else(upd > 0.5, ca.vertcat(*q_new), q_ik)
        ik_res = ca.if_else(upd > 0.5, res, np.nan)
    else:
        J, q_ik_next, ik_res = J_old, q_ik, ca.SX(np.nan)
    tau = ca.vertcat(*[J[i].T @ F[i] for i in range(3)])
    state_next = STATE.pack({"paper_touching": touching, "q_ik": q_ik_next, "jac1": J[0], "jac2": J[1], "jac3": J[2],
                             "frozen": frozen_next, "f_frozen": f, "moment_frozen": Mtot})
    z = R[:, 2]
    link_c = np.asarray(inputs.reg.internal_link_center, float)
    lc = ca.DM(link_c) - po
    lc_perp = lc - ca.dot(lc, z) * z
    dist_c = ca.norm_2(lc_perp)
    piv = pm.pivot
    if piv.radius == 0.0:
        ax = ca.DM(piv.center) - po
        ax = ax - ca.dot(ax, z) * z
        axis_err = ca.norm_2(ax)
    else:
        axis_err = ca.fabs(dist_c - piv.radius)
    gap = dist_c - float(inputs.reg.internal_link_radius) - float(inputs.reg.pen_radius)
    fn = ca.vertcat(*[ca.norm_2(Fi) for Fi in F])
    row = row_vector("object", {
        "t": ref["t"], "tip_des_x": ref["p"], "tip_x": tip, "pen_down": ref["pen_down"],
        "p1x": ca.vertcat(*C), "com_x": po, "wd0": w_d, "xi_pred": xi, "f1x": f, "f1": fn,
        "d": dmargin, "lp_status": sym.code, "tau0": tau, "pr_x": p_r, "xo_x": x_o,
        "writing": ref["writing"], "rich_active": rich_sign > 0, "clipped": ca.SX(0), "flags": ca.SX(0),
        "axis_err": axis_err, "palm_gap": gap, "ik_residual": ik_res,
        # the pen's force balance over the period (post adds the paper contact and the acceleration)
        "paper_model_x": f_e, "paper_x": WRENCH.get(paper_wrench, "force"), "other_x": ca.SX.zeros(3),
        "inertial_x": ca.SX.zeros(3),
    })
    command = ca.Function("rich_command", sym.command_inputs(), [ca.SX.zeros(1), xfrc, state_next, row])
    # post: the palm's reaction over the control period, the paper contact for the next step, and
    # the pen's force balance over the period (means over its physics steps: the paper contact,
    # m (a − g) from MuJoCo's acceleration)
    st, acc, r = ca.SX.sym("state", STATE.size), ca.SX.sym("acc", ACC.size), ca.SX.sym("row", row.numel())
    sums = ACC.view(acc)
    col = {c: i for i, c in enumerate(log_columns("object"))}
    xo = ca.vertcat(*[r[col[c]] for c in xyz("xo_")])
    mass = float(m.body_mass[scene.pen_body])
    r2 = ca.vertsplit(r)
    r2[col["xi_meas"]] = -ca.dot(sums["palm"] / n_sub, xo)
    for k, (cp, ci) in enumerate(zip(xyz("paper_"), xyz("inertial_"))):
        r2[col[cp]] = r[col[cp]] + sums["paper"][k] / n_sub
        r2[col[ci]] = mass * sums["pen_acc"][k] / n_sub
    r2 = ca.vertcat(*r2)
    touch = ca.dot(sums["paper"], ca.DM(scene.paper_normal)) > 0
    post = ca.Function("rich_post", [st, acc, r], [STATE.replace(st, {"paper_touching": touch}), r2])
    acc_idx = []
    for name in ACC.names:
        adr, dim = scene.sensor(name)
        if dim != ACC.width(name):
            raise LayoutError(f"sensor {name!r} has {dim} entries, layout {ACC.name!r} sums {ACC.width(name)}")
        acc_idx.append(adr + np.arange(dim))
    state0 = STATE.zeros()
    STATE.view(state0)["paper_touching"] = 1.0          # the tip starts on the paper
    act = Actuation(name=f"object_{'rich' if rich else 'norich'}", mode="object", lp_rows=lp_rows, command=command,
                    post=post, state_layout=STATE, ref_layout=REF, par_layout=PAR, aux_layout=AUX,
                    state0=state0, par=PAR.zeros(), ref=REF.zeros(0), k0=0, act=np.zeros(0, np.int32),
                    pen_body=scene.pen_body, acc_idx=np.concatenate(acc_idx).astype(np.int32),
                    W=lp_weights(cfg.friction.mu), W_fb=lp_weights(cfg.friction.mu, fallback=True),
                    min_force_eps=cfg.sim.min_force_eps if cfg.sim.force_objective == "margin_then_min_force" else None,
                    tie_delta=tie_delta(cfg.sim), mu=float(cfg.friction.mu))
    return act, {"n_sub": n_sub}


def monitors(cfg, palm: bool = True) -> list[Monitor]:
    """Object mode's failure criteria, in order of priority within a step (``palm`` false: the
    scene has no palm contact, so losing it is no failure)."""
    s = cfg.sim
    dt = 1.0 / s.control_hz
    out = [
        UnstableMonitor(),
        TipDropMonitor(s.drop_tip_mm, "sim.drop_tip_mm"),
        ThresholdRunMonitor(lambda log, sl: log["axis_err"][sl] * 1e3, s.drop_axis_mm, 0, "dropped",
                            lambda v, n: f"pen axis {v:.2f} mm from the pivot (> {s.drop_axis_mm} mm)"),
    ]
    if palm:
        out.append(ThresholdRunMonitor(lambda log, sl: log["palm_gap"][sl] * 1e3, s.palm_gap_mm,
                                       int(np.floor(s.palm_loss_s / dt + 1e-9)), "dropped",
                                       lambda v, n: f"palm contact lost for {n * dt:.3f} s (> {s.palm_loss_s} s)"))
    return out


def session(inputs, cfg, *, rich: bool = True, lp: str | None = None, record: bool = False, scene=None,
            w_extra=None, f_ext=None, palm: bool = True):
    """Object mode's :class:`rich_ocp.sim.loop.Session` for ``inputs`` (its own reference
    table: ``inputs.plan`` with ``w_extra`` and ``f_ext``, see :func:`simulate`); a session runs
    any other table of the same plan length or shorter (:func:`reference`). ``palm`` false:
    the internal link does not touch the pen (:func:`rich_ocp.sim.scene.build_scene`), the
    fingertip forces alone hold it."""
    import mujoco

    from rich_ocp.controller import Controller, desired_wrench
    from rich_ocp.sim import loop
    from rich_ocp.sim.scene import build_scene

    s = cfg.sim
    plan, reg, grasp = inputs.plan, inputs.reg, inputs.grasp
    dt = 1.0 / s.control_hz
    if abs(plan.dt - dt) > 1e-12:
        raise ValueError(f"sim: plan dt {plan.dt} differs from the control period {dt}")
    sc = scene if scene is not None else build_scene(inputs.desc, reg, cfg, "object", palm=palm)
    m = sc.model
    d = mujoco.MjData(m)
    inertia = m.body_inertia[sc.pen_body].copy()
    dw = desired_wrench(reg, cfg, inertia)
    pm = dw.pm
    c_local = Controller.to_pen_frame(grasp.contacts, pm.pen.R0, np.asarray(reg.pen_com, float))
    act, info = build(sc, inputs, cfg, rich=rich, dw=dw)
    n_settle = int(round(s.settle_s / dt))
    act.par = PAR.pack({"c_local": c_local})
    act.ref = reference(plan, n_settle, w_extra, f_ext)
    act.k0 = -n_settle
    mujoco.mj_forward(m, d)
    R0 = d.xmat[sc.pen_body].reshape(3, 3).copy()
    if np.abs(R0 - pm.pen.R0).max() > 1e-9:
        raise RuntimeError("sim: MuJoCo's registered pen orientation differs from the pose map's R0")
    R_start, p_start, quat = env.start_pose(pm, plan.pos[0])
    pen = sc.pen_qpos(d.qpos)
    pen["pos"], pen["quat"] = p_start, quat
    if s.object_torques == "ik":
        q0, _ = env.grasp_posture(inputs.desc, reg.fingers, grasp.contacts, reg.pen_com, reg.z_o, grasp.q,
                                  tol=np.inf)
        ik = IKTracker(inputs.desc, reg.fingers, q0)
        ik(p_start + c_local @ R_start.T, p_start, R_start[:, 2], iters=50)
        STATE.view(act.state0)["q_ik"] = ik.q
        if sc.qadr.size:                               # renders: the drawn fingers follow the IK
            d.qpos[sc.qadr] = ik.q

            def hook(k, data, state):
                data.qpos[sc.qadr] = STATE.view(state)["q_ik"]
                data.qvel[sc.dadr] = 0.0

            act.hook, act.hook_every = hook, IK_EVERY
    mujoco.mj_forward(m, d)
    ses = loop.Session(sc, d, act, monitors(cfg, palm), n_sub=info["n_sub"], lp=lp or s.lp, frames_hz=50.0,
                       control_hz=s.control_hz, record=record)
    ses.info = {"n_settle": n_settle, "pm": pm, "dt": dt, "rich": rich, "lp": lp or s.lp, "palm": palm}
    return ses


def summarize_run(ses, res, log, plan, cfg, grasp) -> dict:
    """The run's summary (docs/data.md) from its log."""
    from rich_ocp.sim.schema import STATUS_CODES, summarize, to_frame

    s = cfg.sim
    n_settle, dt = ses.info["n_settle"], ses.info["dt"]
    writing = slice(n_settle, res.n_rows)
    df = to_frame(log[writing], "object")
    k_done = max(0, res.n_rows - n_settle)
    summary = summarize(df, log["rich_active"][writing] > 0.5, log["ctrl_us"][writing])
    sim_time = res.n_rows * dt
    summary.update({
        "status": res.status, "status_code": STATUS_CODES[res.status], "failure_reason": res.reason,
        "mode": "object", "variant": "rich" if ses.info["rich"] else "norich", "path": plan.name,
        "steps_planned": int(len(plan.t)), "steps_done": int(k_done), "plan_duration_s": float(plan.duration),
        "settle_s": float(n_settle * dt), "wall_time_s": res.wall_s,
        "real_time_factor": sim_time / res.wall_s if res.wall_s > 0 else float("nan"),
        "cpu_time_s": res.cpu_s, "real_time_factor_cpu": sim_time / res.cpu_s if res.cpu_s > 0 else float("nan"),
        "simulated_time_s": sim_time,
        "slip_events": 0, "slip_note": "object mode: no fingertip contacts, slip not applicable",
        "drop_events": int(res.status == "dropped"),
        "ik_residual_max_mm": (float(np.nanmax(log["ik_residual"][writing])) * 1e3
                               if s.object_torques == "ik" and k_done else None),
        "torques": s.object_torques, "lp_path": ses.info["lp"], "force_objective": s.force_objective,
        "stepper": "native" if ses.stepper.native else "python",
        "paper_friction": s.paper_friction, "palm_friction": bool(s.palm_friction),
        "pivot": cfg.wrench.pivot, "wrench_model": cfg.wrench.model, "contacts_source": grasp.source,
    })
    return df, summary


def simulate(inputs, cfg, *, rich: bool = True, lp: str | None = None, w_extra=None, f_ext=None, progress=None,
             record: bool = False, scene=None):
    """Object mode along ``inputs.plan``; returns a :class:`rich_ocp.sim.loop.SimRun`.

    ``lp`` overrides ``sim.lp``; ``w_extra(t) -> (6,)`` adds a wrench to ``w_d`` before RICH and
    the LP (a demand the controller does not know the cause of, tests); ``f_ext(t) -> (6,)``
    applies an external wrench to the pen about its COM (a disturbance). ``record`` keeps the
    applied controls for :meth:`stepper.replay_physics` (benchmarks)."""
    from rich_ocp.sim import loop

    ses = session(inputs, cfg, rich=rich, lp=lp, record=record, scene=scene, w_extra=w_extra, f_ext=f_ext)
    res, log = ses.run(progress=progress)
    df, summary = summarize_run(ses, res, log, inputs.plan, cfg, inputs.grasp)
    return loop.SimRun(df, summary, res.frames_t, res.frames_qpos, log, ses.stepper, ses.scene)
