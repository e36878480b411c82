"""Replay of an optimised trajectory in hand mode: the third actuation of the stepping loop.

The scene is hand mode's (:func:`rich_ocp.sim.scene.build_scene`): the pen is a free body held
only by real MuJoCo contacts, with the same armature, damping, contact parameters and time
steps as ``rich-ocp simulate --mode hand``. The trajectory comes as plain arrays
(:class:`Trajectory`; the OCP stage builds it from its solution, this package imports nothing
from the OCP): joint angles and velocities and the feed-forward torques on a time grid, the
fingertip forces the optimum expects (logged as the commanded forces).

Laws: ``law="pd"``: the feed-forward torques plus a joint PD (``kp``, ``kd``) towards the
trajectory's joints, clipped to the actuator range. ``law="object_fb"``: in addition, the LP
controller's object-level PD wrench (``wrench.pos_hz``, ``rot_hz``) on the pen's pose error
from the pose map at the plan's tip, as least-norm fingertip forces ``G_f^# w_fb`` at the sensed
contacts through the contact Jacobians (``J_cᵀ``), plus the internal squeeze of the
:class:`Grip` (inward contact normals projected onto the null space of ``G_f``, as large as
the commanded and measured forces' friction margins need). Both: the ring finger is curled by
hand mode's PD; eq. (17)'s tangential friction at the tip while it touches the paper (hand
mode's frictionless paper). No force controller: the pen is driven only by what the torques do
through the contacts (with ``pd`` there is no feedback on the pen at all). Measured on the
default triangle and logo: ``pd`` 2.7 mm RMS with fingertips lost; ``object_fb`` 0.13 and
0.07 mm RMS, all three fingertips in contact. :func:`law_options` gives the law, gains and grip
of a config's ``ocp`` block. Initial state: the trajectory's first joint state,
the pen on the pose map at the plan's first point; for ``settle_s`` the first sample's torques
and the PD towards its posture hold the pen while the contacts establish (rows with ``t < 0``),
then the trajectory runs.

Failures: ``dropped`` (tip error above ``sim.hand.drop_mm``, or fewer than two fingertips on
the pen for more than ten control steps of the trajectory), ``unstable``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rich_ocp.model import kinematics
from rich_ocp.sim import env
from rich_ocp.sim.actuation import Actuation, Symbols, row_vector
from rich_ocp.sim.loop import ThresholdRunMonitor, TipDropMonitor, UnstableMonitor
from rich_ocp.sim.schema import TIP_REF, WRENCH, Layout, finger_force, finger_joints

__all__ = ["Grip", "Trajectory", "Prepared", "law_options", "prepare", "replay", "PAR", "REF", "STATE"]

REF = TIP_REF.extend("replay reference", [("q_ref", 12), ("dq_ref", 12), ("tau_ff", 12), ("f_ref", 9)])
"""A reference row: the tip's (:data:`rich_ocp.sim.schema.TIP_REF`), the trajectory's joint angles and
velocities, its feed-forward torques and the fingertip forces it expects (logged)."""
STATE = Layout("replay state", [("last_pen", (3, 3)), ("grip", 1)])
"""The replay's internal state: per finger (rows) its last contact point in the pen frame, and
the previous step's squeeze [N] (the :class:`Grip`'s slip reflex)."""
PAR = Layout("replay parameters", [])
"""The replay has no parameters."""


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A trajectory to replay: ``t`` (K,) [s] from 0; ``q``, ``dq`` (K, 12) the writing joints
    (registration finger order, chain order), linearly interpolated between samples; ``tau``
    (K, 12) feed-forward torques, held from a sample to the next (zero-order hold); ``f`` (K, 9)
    the fingertip forces on the pen it expects (optional, logged)."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    f: np.ndarray | None = None


def reference(traj: Trajectory, plan, n_settle: int, dt: float) -> np.ndarray:
    """The reference table (:data:`REF`), rows ``k = −n_settle .. K−1`` at the control period over
    the trajectory's span."""
    T = float(traj.t[-1])
    n = int(np.floor(T / dt + 1e-9)) + 1
    t = np.arange(n) * dt
    table = REF.zeros(n_settle + n)
    settle, run = REF.view(table[:n_settle]), REF.view(table[n_settle:])
    settle["p"] = plan.pos[0]
    settle["pen_down"] = float(plan.pen_down[0])
    settle["t"] = (np.arange(n_settle) - n_settle) * dt
    settle["q_ref"] = traj.q[0]
    settle["tau_ff"] = traj.tau[0]
    run["p"] = np.column_stack([np.interp(t, plan.t, plan.pos[:, i]) for i in range(3)])
    run["v"] = np.column_stack([np.interp(t, plan.t, plan.vel[:, i]) for i in range(3)])
    run["a"] = np.column_stack([np.interp(t, plan.t, plan.acc[:, i]) for i in range(3)])
    run["pen_down"] = plan.pen_down[np.minimum(np.round(t / plan.dt).astype(int), len(plan.t) - 1)].astype(float)
    run["t"] = t
    run["writing"] = 1.0
    run["q_ref"] = np.column_stack([np.interp(t, traj.t, traj.q[:, j]) for j in range(traj.q.shape[1])])
    run["dq_ref"] = np.column_stack([np.interp(t, traj.t, traj.dq[:, j]) for j in range(traj.dq.shape[1])])
    k = np.clip(np.searchsorted(traj.t, t + 1e-9, side="right") - 1, 0, len(traj.t) - 1)
    run["tau_ff"] = traj.tau[k]
    if traj.f is not None:
        settle["f_ref"] = traj.f[0]
        run["f_ref"] = traj.f[k]
    return table


LAWS = ("object_fb", "pd")


@dataclass(frozen=True)
class Grip:
    """The internal squeeze of the law ``object_fb`` [N]: the inward contact normals projected
    onto the null space of ``G_f`` (it moves no wrench), scaled by ``s``, the largest of

    * ``squeeze_N``, a floor (the squeeze of a fixed grip);
    * the *commanded margin*: the least ``s`` for which the commanded forces (the plan's
      ``f_ref``, the object-level feedback ``G_f^# w_fb`` and the squeeze) keep at least
      ``margin_N`` on every row of each touching fingertip's inner friction pyramid
      ``μ f_n ± f_θ ± f_z`` (``μ`` = ``mu``, inside the cone ``|f_t| ≤ μ f_n``); 0: off;
    * the *slip reflex*: the previous step's squeeze plus ``gain`` times the squeeze the
      measured forces lack for ``slip_margin_N`` on the same rows (a push shows in the
      measured forces before it shows in the pose), held with the decay ``exp(−dt/decay_s)``
      once the margin is back; 0: off,

    capped at ``max_N``. Each row ``a·f ≥ m`` with ``a·v > 0`` (``v`` the squeeze direction)
    gives ``s ≥ (m − a·f)/(a·v)``: the squeeze is the smallest that closes every row, a
    one-dimensional version of the per-step LP's internal forces (eqs. 18–22), which maximise
    the margin up to ``c_max`` instead. Rows whose ``a·v ≤ 10⁻⁶`` (the squeeze cannot open
    them) and fingertips off the pen are left out."""

    squeeze_N: float = 0.0
    margin_N: float = 0.0
    slip_margin_N: float = 0.0
    decay_s: float = 0.1
    gain: float = 0.5
    mu: float = 1.0
    max_N: float = 10.0

    @classmethod
    def from_config(cls, cfg) -> "Grip":
        """The grip of the ``ocp`` block (``replay_squeeze_N``, ``replay_grip_margin_N``,
        ``replay_slip_margin_N``, ``replay_grip_decay_s``) with ``friction.mu`` and
        ``friction.c_max``; a fixed zero squeeze for ``replay_law: pd``."""
        oc = cfg.ocp
        if oc.replay_law != "object_fb":
            return cls(mu=float(cfg.friction.mu), max_N=float(cfg.friction.c_max))
        return cls(squeeze_N=float(oc.replay_squeeze_N), margin_N=float(oc.replay_grip_margin_N),
                   slip_margin_N=float(oc.replay_slip_margin_N), decay_s=float(oc.replay_grip_decay_s),
                   mu=float(cfg.friction.mu), max_N=float(cfg.friction.c_max))

    def lacking(self, ca, frames, v, have, forces, margin: float):
        """The largest ``(m − a·f)/(a·v)`` over the pyramid rows of the touching fingertips
        (``frames``: per fingertip ``(e_r, e_θ, e_z)``, ``e_r`` outward; ``forces``, ``v``: (9,)
        on the pen); −10⁹ when no row counts."""
        out = ca.SX(-1e9)
        for i in range(3):
            e_r, e_t, e_z = frames[i]
            fi, vi = forces[finger_force(i)], v[finger_force(i)]
            for s1 in (1, -1):
                for s2 in (1, -1):
                    a = -self.mu * e_r + s1 * e_t + s2 * e_z
                    den = ca.dot(a, vi)
                    need = (margin - ca.dot(a, fi)) / ca.fmax(den, 1e-6)
                    out = ca.fmax(out, ca.if_else(ca.logic_and(have[i] > 0, den > 1e-6), need, -1e9))
        return out

    def squeeze(self, ca, frames, v, have, f_cmd, f_meas, s_prev, dt: float):
        """This step's squeeze ``s`` (see the class docstring) from the commanded forces without
        squeeze ``f_cmd``, the measured ones ``f_meas`` and the previous step's ``s_prev``."""
        s = ca.SX(self.squeeze_N)
        if self.margin_N > 0:
            s = ca.fmax(s, self.lacking(ca, frames, v, have, f_cmd, self.margin_N))
        if self.slip_margin_N > 0:
            held = s_prev * math.exp(-dt / self.decay_s)
            s = ca.fmax(s, ca.fmax(held, s_prev + self.gain * self.lacking(ca, frames, v, have, f_meas,
                                                                           self.slip_margin_N)))
        return ca.fmin(s, self.max_N)


def law_options(cfg) -> dict:
    """The keyword arguments of :func:`prepare` and :func:`replay` that a config's ``ocp`` block
    sets: ``kp``, ``kd``, ``settle_s``, ``law`` and ``grip`` (:meth:`Grip.from_config`)."""
    oc = cfg.ocp
    return {"kp": float(oc.replay_kp), "kd": float(oc.replay_kd), "settle_s": float(oc.replay_settle_s),
            "law": oc.replay_law, "grip": Grip.from_config(cfg)}


def build(scene, desc, cfg, dw, *, kp: float, kd: float, law: str = "pd",
          grip: Grip = Grip()) -> tuple[Actuation, int]:
    """The replay's :class:`Actuation` (see the module docstring for the laws; ``grip``: the
    squeeze of ``object_fb``, none by default)."""
    import casadi as ca

    from rich_ocp.sim.controller import fused_graph
    from rich_ocp.sim.hand_mode import sensing

    if law not in LAWS:
        raise ValueError(f"replay law {law!r} is not one of: {', '.join(LAWS)}")
    m = scene.model
    s, hc = cfg.sim, cfg.sim.hand
    dt = 1.0 / s.control_hz
    pm = dw.pm
    l_c = pm.pen.l_c
    n_paper = scene.paper_normal
    sym = Symbols(m, state=STATE, ref=REF, par=PAR)
    ref, state = REF.view(sym.ref), STATE.view(sym.state)
    sn = sensing(ca, scene, sym.sens, state["last_pen"])
    x, R, v_s, om_s = sn["x"], sn["R"], sn["v"], sn["omega"]
    have, pts, f_meas = sn["have"], sn["pts"], sn["fm"]
    tip = x - l_c * R[:, 2]
    q = sym.qpos[scene.qadr.tolist()]
    dq = sym.qvel[scene.dadr.tolist()]
    tau_ff = ref["tau_ff"]
    tau_fb = kp * (ref["q_ref"] - q) + kd * (ref["dq_ref"] - dq)
    # the palm's measured normal force (hand mode's xi_meas: along the internal link's normal)
    g0 = fused_graph(dw, ca.vertcat(*[c.T for c in sn["c_local"]]), cfg.friction.mu, cfg.friction.c_max, False,
                     ref["p"], ref["v"], ref["a"], ref["pen_down"], x, R, v_s, om_s)
    xi_meas = -ca.dot(g0["x_o"], sn["palm"])
    if law == "object_fb":
        # the object-level PD wrench of the LP controller (wrench.pos_hz, rot_hz) on the pen's
        # error from the pose map at the plan's tip, as least-norm fingertip forces G_f^# w_fb at
        # the sensed contacts, through the contact Jacobians; fingers off the pen take no part
        w_fb = g0["w_fb"]
        G = ca.vertcat(ca.horzcat(*[ca.DM.eye(3)] * 3), ca.horzcat(*[ca.skew(p - x) for p in pts]))
        f_fb = G.T @ ca.solve(G @ G.T + 1e-9 * ca.DM.eye(6), w_fb)
        # the internal squeeze (Grip): inward normals (towards the pen axis) projected onto the
        # null space of G_f, per newton of squeeze; its size from the commanded and measured forces
        zax = R[:, 2]
        nin, frames_c = [], []
        for p in pts:
            r = p - x
            r = r - ca.dot(r, zax) * zax
            e_r = r / ca.sqrt(ca.dot(r, r) + 1e-12)
            nin.append(-e_r)
            frames_c.append((e_r, ca.cross(zax, e_r), zax))
        v = ca.vertcat(*nin)
        v = v - G.T @ ca.solve(G @ G.T + 1e-9 * ca.DM.eye(6), G @ v)
        s_grip = grip.squeeze(ca, frames_c, v, have, ref["f_ref"] + f_fb, ca.vertcat(*f_meas), state["grip"], dt)
        f_sq = s_grip * v
        parts = []
        for i, fg in enumerate(scene.fingers):
            frames = kinematics.frames(kinematics.CASADI, desc.finger(fg).chain, q[finger_joints(i)])
            Jc = kinematics.point_jacobian(kinematics.CASADI, frames, pts[i])
            # a fingertip off the pen keeps its squeeze along its last contact normal: it closes
            # back onto the pen (as hand mode's LP forces do); the feedback only where it touches
            parts.append(Jc.T @ (have[i] * f_fb[finger_force(i)] + f_sq[finger_force(i)]))
        tau_obj = ca.vertcat(*parts) * ref["writing"]   # while the trajectory runs (not while settling)
        tau_fb = tau_fb + tau_obj
    tau = tau_ff + tau_fb
    lim = float(scene.tau_limit)
    tau_c = ca.fmin(ca.fmax(tau, -lim), lim)
    ring = env.ring_hold(sym.bias[scene.ring_dadr.tolist()], sym.qpos[scene.ring_qadr.tolist()],
                         sym.qvel[scene.ring_dadr.tolist()], ca.DM(np.asarray(hc.ring_q, float)), hc.kp, hc.kd)
    ring = ca.fmin(ca.fmax(ring, -lim), lim)
    pen_vel = scene.pen_qvel(sym.qvel)
    paper_fn = sn["paper_fn"]
    if s.paper_friction == "model":
        xfrc = env.paper_friction_wrench(ca, x, pen_vel["linvel"], R @ pen_vel["angvel"], tip, n_paper,
                                         cfg.paper.c0, cfg.paper.cv, cfg.paper.eps_v, paper_fn > 0)
    else:
        xfrc = ca.SX.zeros(WRENCH.size)
    f = ref["f_ref"]
    if law == "object_fb":
        # while settling the squeeze is not applied (nor remembered): the reflex starts from the floor
        s_log, s_next = s_grip, ref["writing"] * s_grip + (1 - ref["writing"]) * grip.squeeze_N
    else:
        s_log = s_next = ca.SX(0)
    state_new = STATE.pack({"last_pen": sn["c_local"], "grip": s_next})
    row = row_vector("replay", {
        "t": ref["t"], "tip_des_x": ref["p"], "tip_x": tip, "pen_down": ref["pen_down"],
        "p1x": ca.vertcat(*[ca.if_else(have[i], pts[i], ca.DM(np.full(3, np.nan))) for i in range(3)]),
        "com_x": x, "xi_meas": xi_meas, "f1x": f,
        "f1": ca.vertcat(*[ca.norm_2(f[finger_force(i)]) for i in range(3)]),
        "fm1x": ca.vertcat(*f_meas), "fm1": ca.vertcat(*[ca.norm_2(v) for v in f_meas]), "tau0": tau_c,
        "n_contacts": ca.sum1(ca.vertcat(*have)), "link_force": sn["link_n"], "tau_ff_norm": ca.norm_2(tau_ff),
        "tau_fb_norm": ca.norm_2(tau_fb), "squeeze_N": s_log, "writing": ref["writing"], "rich_active": ca.SX(0),
        "clipped": ca.mmax(ca.fabs(tau_c - tau)) > 0, "flags": ca.SX(0), "lp_status": ca.SX(0),
    })
    command = ca.Function("rich_command", sym.command_inputs(), [ca.vertcat(tau_c, ring), xfrc, state_new, row])
    act = Actuation(name=f"replay_{law}", mode="replay", command=command, state_layout=STATE, ref_layout=REF,
                    par_layout=PAR, state0=STATE.zeros(), par=PAR.zeros(), ref=REF.zeros(0), k0=0,
                    act=np.concatenate([scene.act, scene.ring_act]).astype(np.int32), pen_body=scene.pen_body)
    return act, int(round(dt / s.physics_dt))


@dataclass(eq=False)
class Prepared:
    """A replay ready to run: the hand-mode scene and its MuJoCo data at the trajectory's
    start, the compiled law with its reference table (:data:`REF`, ``n_settle`` settling rows
    first), the physics substeps per control step and the monitors."""

    scene: object
    data: object
    act: Actuation
    n_sub: int
    monitors: list
    n_settle: int


def prepare(traj: Trajectory, desc, reg, plan, cfg, *, kp: float, kd: float, settle_s: float,
            law: str = "pd", grip: Grip = Grip(), plant=None) -> Prepared:
    """The replay of ``traj`` up to its run (see the module docstring): :func:`replay` runs it;
    the receding-horizon loop (:mod:`rich_ocp.ocp.mpc_stage`) runs it with its own hook.
    ``plant`` (a :class:`rich_ocp.sim.plant.Plant`) changes the scene only; its torque noise is
    installed by the caller (:meth:`rich_ocp.sim.plant.Plant.attach`, after its own hook)."""
    import mujoco

    from rich_ocp.sim.scene import build_scene

    s, hc = cfg.sim, cfg.sim.hand
    dt = 1.0 / s.control_hz
    sc = build_scene(desc, reg, cfg, "hand", plant=plant)
    m = sc.model
    d = mujoco.MjData(m)
    from rich_ocp.model.wrench import build_desired_wrench

    dw = build_desired_wrench(reg, cfg)
    pm = dw.pm
    d.qpos[sc.qadr] = traj.q[0]
    d.qvel[sc.dadr] = traj.dq[0]
    d.qpos[sc.ring_qadr] = np.asarray(hc.ring_q, float)
    R_start, com0, quat = env.start_pose(pm, plan.pos[0])
    pen = sc.pen_qpos(d.qpos)
    pen["pos"], pen["quat"] = com0, quat
    mujoco.mj_forward(m, d)
    if hc.initial_gap_mm != 0:
        # the fingertips sim.hand.initial_gap_mm off the pen, as in hand mode: at exactly zero
        # distance rounding decides whether MuJoCo detects a contact
        z = R_start[:, 2]
        tip0 = com0 - pm.pen.l_c * z
        centres = d.site_xpos[sc.tip_site].copy()
        v = centres - tip0
        v = v - np.outer(v @ z, z)
        u = v / np.linalg.norm(v, axis=1, keepdims=True)
        on_pen = centres - float(desc.tip_radius) * u
        dr = float(plant.pen_radius_delta_m) if plant is not None else 0.0
        if dr:
            # a plant's thicker (thinner) barrel: the fingertips start off its surface, as a grasp
            # closes until contact, not inside it where the planned contacts are
            on_pen = on_pen + dr * u
        q_in, _ = env.grasp_posture(desc, sc.fingers, on_pen, tip0, z, np.asarray(traj.q[0], float).reshape(3, 4),
                                    depth=-hc.initial_gap_mm * 1e-3)
        d.qpos[sc.qadr] = q_in
        mujoco.mj_forward(m, d)
    act, n_sub = build(sc, desc, cfg, dw, kp=kp, kd=kd, law=law, grip=grip)
    c0 = np.array([sc.read(d.sensordata, f"tip{i}", "pos") for i in range(3)])
    R0 = d.xmat[sc.pen_body].reshape(3, 3)
    act.state0 = STATE.pack({"last_pen": (c0 - d.xpos[sc.pen_body]) @ R0,     # the contact points in the pen frame
                             "grip": grip.squeeze_N})
    n_settle = int(round(settle_s / dt))
    act.ref = reference(traj, plan, n_settle, dt)
    act.k0 = -n_settle
    mons = [UnstableMonitor(), TipDropMonitor(hc.drop_mm, "drop_mm"),
            ThresholdRunMonitor(lambda log, sl: 2.0 - log["n_contacts"][sl], 0.5, 10, "dropped",
                                lambda v, n: "fewer than 2 fingertips on the pen", only_writing=True)]
    return Prepared(sc, d, act, n_sub, mons, n_settle)


def prebuild(desc, reg, cfg, *, kp: float, kd: float, law: str = "pd", grip: Grip = Grip()):
    """Start compiling the replay law's native library in the background, before the
    trajectory exists (the law depends on the scene and the options, not on the trajectory):
    the OCP stage calls it before its solve, so that on an empty compile cache the ~1.5 s of gcc
    run beside IPOPT instead of after it. Returns the child process (``join()`` it before the
    replay) or None when the library is cached or compilation is off. Costs ~0.2 s (the scene
    and the law's graph, built again by :func:`prepare`)."""
    from rich_ocp.core import codegen
    from rich_ocp.model.wrench import build_desired_wrench
    from rich_ocp.sim.actuation import prebuild_library
    from rich_ocp.sim.scene import build_scene

    if not codegen.compilation_enabled("the replay's law"):
        return None
    sc = build_scene(desc, reg, cfg, "hand")
    act, _ = build(sc, desc, cfg, build_desired_wrench(reg, cfg), kp=kp, kd=kd, law=law, grip=grip)
    return prebuild_library(act)


def replay(traj: Trajectory, desc, reg, plan, cfg, *, kp: float, kd: float, settle_s: float,
           law: str = "pd", grip: Grip = Grip(), plant=None) -> dict:
    """Replay ``traj`` in hand mode (see the module docstring) on the nominal scene or on
    ``plant`` (:func:`prepare`). Returns a summary dict; its ``_trace`` entry holds ``t, tip,
    tip_des, n_touch`` arrays and ``_rows`` the CSV table."""
    from rich_ocp.sim import loop
    from rich_ocp.sim.schema import to_frame

    dt = 1.0 / cfg.sim.control_hz
    pr = prepare(traj, desc, reg, plan, cfg, kp=kp, kd=kd, settle_s=settle_s, law=law, grip=grip,
                 plant=plant)
    act, n_settle = pr.act, pr.n_settle
    if plant is not None:
        plant.attach(act, pr.scene, dt)
    res, log, stepper = loop.execute(pr.scene, pr.data, act, pr.monitors, n_sub=pr.n_sub, lp="simplex",
                                     frames_hz=0.0, control_hz=cfg.sim.control_hz)
    wl = log[n_settle:res.n_rows]
    df = to_frame(wl, "replay")
    tip = df[["tip_x", "tip_y", "tip_z"]].to_numpy()
    des = df[["tip_des_x", "tip_des_y", "tip_des_z"]].to_numpy()
    e = np.linalg.norm(tip - des, axis=1) * 1e3
    dn = df["pen_down"].to_numpy(bool)
    n_planned = act.n_steps - n_settle
    return {
        "status": res.status, "failure_reason": res.reason, "held": bool(res.status == "ok"),
        "completed": bool(res.status == "ok" and len(df) == n_planned),
        "steps": int(len(df)), "steps_planned": int(n_planned), "control_dt_s": dt,
        "rms_tip_error_mm": float(np.sqrt(np.mean(e[dn] ** 2))) if dn.any() else float("nan"),
        "max_tip_error_mm": float(e[dn].max()) if dn.any() else float("nan"),
        "rms_tip_error_all_mm": float(np.sqrt(np.mean(e ** 2))) if len(e) else float("nan"),
        "min_fingertips_in_contact": int(df["n_contacts"].min()) if len(df) else 0,
        "torque_clipped_steps": int(np.sum(wl["clipped"] > 0.5)), "kp": float(kp), "kd": float(kd), "law": law,
        "squeeze_N": float(grip.squeeze_N), "grip_margin_N": float(grip.margin_N),
        "slip_margin_N": float(grip.slip_margin_N),
        "squeeze_max_N": float(np.max(wl["squeeze_N"])) if len(wl) else float("nan"),
        "settle_s": n_settle * dt, "wall_time_s": res.wall_s, "stepper": "native" if stepper.native else "python",
        "_trace": {"t": df["t"].to_numpy(), "tip": tip, "tip_des": des, "n_touch": df["n_contacts"].to_numpy()},
        "_rows": df,
    }
