"""MuJoCo replay of an OCP solution in the hand mode (issue 5, verification).

The scene is hand mode's (:class:`rich_ocp.sim_hand.HandScene`: the pen is a free body held
only by real MuJoCo contacts — fingertips, internal link, paper — with the same armature,
damping, contact parameters and time steps as ``rich-ocp simulate --mode hand``). Initial
state: the optimum's first sample (joint angles and velocities), the pen in the pose map's
pose at the plan's first point; for ``ocp.replay_settle_s`` the first sample's torques and a
PD towards its posture hold the pen while the contacts establish (not logged), then the plan
runs. Per control step (``sim.control_hz``): the optimum's torque at that time (the dense
trajectory of :func:`rich_ocp.ocp.dense.dense_trajectory`, sampled at the control period)
plus a light joint PD (``ocp.replay_kp``, ``replay_kd``) towards its joint angles and
velocities, clipped to the actuator range; the ring finger is curled by the hand mode's PD;
with hand mode's frictionless paper (``sim.hand.paper_friction: model``) eq. (17)'s
tangential friction is applied at the tip while it touches the paper, as hand mode does. No
object-level feedback and no force controller: the pen is driven only by what the torques
do through the contacts. (The closed-loop replay replaces this in the simulation package.)

Reported: RMS and max tip error (pen-down, 3-D, against the plan), whether the pen was held
(at least two fingertips touching it at every step and the tip error below
``sim.hand.drop_mm``), the fewest fingertips in contact, clipped steps.
"""

from __future__ import annotations

import math
import time

import numpy as np

__all__ = ["replay"]


def _paper_touching(d, sc) -> bool:
    for c in d.contact[:d.ncon]:
        if {int(c.geom1), int(c.geom2)} == {sc.pen_tip_geom, sc.paper_geom}:
            return True
    return False


def _paper_friction(d, sc, hc, n, c0, cv, eps) -> None:
    """Eq. (17)'s tangential friction at the tip while it touches the paper, applied as hand
    mode does when its paper contact is frictionless (``sim.paper_friction: model``)."""
    if hc.paper_friction != "model":
        return
    if _paper_touching(d, sc):
        x = d.xpos[sc.pen_body]
        Rm = d.xmat[sc.pen_body].reshape(3, 3)
        r_oe = d.site_xpos[sc.pen_tip_site] - x
        v_o = d.qvel[sc.pen_dadr:sc.pen_dadr + 3]
        omega = Rm @ d.qvel[sc.pen_dadr + 3:sc.pen_dadr + 6]
        vt = v_o + np.cross(omega, r_oe)
        vt = vt - float(vt @ n) * n
        ft = -(c0 / math.sqrt(float(vt @ vt) + eps * eps) + cv) * vt
        d.xfrc_applied[sc.pen_body, :3] = ft
        d.xfrc_applied[sc.pen_body, 3:] = np.cross(r_oe, ft)
    else:
        d.xfrc_applied[sc.pen_body] = 0.0


def _fingertips_touching(m, d, sc) -> int:
    pen = (sc.pen_geom, sc.pen_tip_geom)
    touching = set()
    for c in d.contact[:d.ncon]:
        g1, g2 = int(c.geom1), int(c.geom2)
        if g1 in pen and sc.geom_finger[g2] >= 0:
            touching.add(int(sc.geom_finger[g2]))
        elif g2 in pen and sc.geom_finger[g1] >= 0:
            touching.add(int(sc.geom_finger[g1]))
    return len(touching)


def replay(traj, pb, cfg, kp: float | None = None, kd: float | None = None,
           settle_s: float | None = None) -> dict:
    """Replay the optimum in MuJoCo: ``traj`` a :class:`rich_ocp.ocp.dense.DenseTrajectory`
    sampled at the control period from ``t = 0``, ``pb`` its
    :class:`rich_ocp.ocp.problem.Problem`. Returns a summary dict; its ``_trace`` entry holds
    ``t, tip, tip_des, n_touch`` arrays."""
    import mujoco

    from rich_ocp import sim_hand

    plan = pb.plan
    hc = sim_hand.config_from(cfg)
    kp = float(cfg.ocp.replay_kp if kp is None else kp)
    kd = float(cfg.ocp.replay_kd if kd is None else kd)
    settle_s = float(cfg.ocp.replay_settle_s if settle_s is None else settle_s)
    sc = sim_hand.HandScene(pb.desc, pb.reg, pb.g_vec, pb.mu, hc)
    m = sc.model
    d = mujoco.MjData(m)
    d.qpos[sc.qadr] = traj.q[0]
    d.qvel[sc.dadr] = traj.dq[0]
    d.qpos[sc.ring_qadr] = np.asarray(hc.ring_q, float)
    R0, com0 = pb.pm.pose(plan.pos[0])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, R0.reshape(-1))
    d.qpos[sc.pen_qadr:sc.pen_qadr + 3] = com0
    d.qpos[sc.pen_qadr + 3:sc.pen_qadr + 7] = quat
    mujoco.mj_forward(m, d)
    dt = hc.control_dt
    n_sub = int(round(dt / hc.physics_dt))
    if len(traj.t) > 1 and abs(float(traj.t[1] - traj.t[0]) - dt) > 1e-9 * dt:
        raise ValueError(f"replay: the trajectory's step {traj.t[1] - traj.t[0]:g} s is not the control period {dt:g} s")
    n_steps = len(traj.t)
    ring_q = np.asarray(hc.ring_q, float)
    lim = sc.tau_limit
    tips = np.full((n_steps, 3), np.nan)
    des = np.full((n_steps, 3), np.nan)
    down = np.zeros(n_steps, bool)
    touch = np.zeros(n_steps, int)
    ts = np.arange(n_steps) * dt
    n_clipped = 0
    status, reason = "ok", ""
    k_done = 0
    wall0 = time.perf_counter()
    # settle: hold the first knot (its torques, PD towards its posture) so that the contacts
    # establish before the plan starts (the plan starts with a pen-down dwell)
    n_settle = int(round(settle_s / dt))
    for _ in range(n_settle):
        tau = traj.tau[0] + kp * (traj.q[0] - d.qpos[sc.qadr]) - kd * d.qvel[sc.dadr]
        d.ctrl[sc.act] = np.clip(tau, -lim, lim)
        d.ctrl[sc.ring_act] = (d.qfrc_bias[sc.ring_dadr] + hc.kp * (ring_q - d.qpos[sc.ring_qadr])
                               - hc.kd * d.qvel[sc.ring_dadr])
        _paper_friction(d, sc, hc, pb.n, pb.c0, pb.cv, pb.eps_v)
        for _ in range(n_sub):
            mujoco.mj_step(m, d)
    for s in range(n_steps):
        t = ts[s]
        tau = traj.tau[s] + kp * (traj.q[s] - d.qpos[sc.qadr]) + kd * (traj.dq[s] - d.qvel[sc.dadr])
        tau_c = np.clip(tau, -lim, lim)
        n_clipped += bool((tau_c != tau).any())
        d.ctrl[sc.act] = tau_c
        d.ctrl[sc.ring_act] = (d.qfrc_bias[sc.ring_dadr] + hc.kp * (ring_q - d.qpos[sc.ring_qadr])
                               - hc.kd * d.qvel[sc.ring_dadr])
        tip = d.site_xpos[sc.pen_tip_site].copy()
        p_des = np.array([np.interp(t, plan.t, plan.pos[:, i]) for i in range(3)])
        tips[s], des[s] = tip, p_des
        down[s] = bool(plan.pen_down[min(int(round(t / plan.dt)), len(plan.t) - 1)])
        touch[s] = _fingertips_touching(m, d, sc)
        k_done = s + 1
        err_mm = float(np.linalg.norm(tip - p_des)) * 1e3
        if not np.isfinite(d.qpos).all():
            status, reason = "unstable", f"non-finite state at t = {t:.3f} s"
            break
        if err_mm > hc.drop_mm:
            status, reason = "dropped", f"tip error {err_mm:.1f} mm > drop_mm {hc.drop_mm:g} at t = {t:.3f} s"
            break
        if s > 10 and touch[s] < 2 and touch[s - 10:s].max() < 2:
            status, reason = "dropped", f"fewer than 2 fingertips on the pen at t = {t:.3f} s"
            break
        _paper_friction(d, sc, hc, pb.n, pb.c0, pb.cv, pb.eps_v)
        for _ in range(n_sub):
            mujoco.mj_step(m, d)
    e = np.linalg.norm(tips[:k_done] - des[:k_done], axis=1) * 1e3
    dn = down[:k_done]
    out = {
        "status": status, "failure_reason": reason, "held": bool(status == "ok"),
        "completed": bool(status == "ok" and k_done == n_steps),
        "steps": int(k_done), "steps_planned": int(n_steps), "control_dt_s": dt,
        "rms_tip_error_mm": float(np.sqrt(np.mean(e[dn] ** 2))) if dn.any() else float("nan"),
        "max_tip_error_mm": float(e[dn].max()) if dn.any() else float("nan"),
        "rms_tip_error_all_mm": float(np.sqrt(np.mean(e ** 2))) if len(e) else float("nan"),
        "min_fingertips_in_contact": int(touch[:k_done].min()) if k_done else 0,
        "torque_clipped_steps": int(n_clipped), "kp": kp, "kd": kd, "settle_s": n_settle * dt,
        "wall_time_s": time.perf_counter() - wall0,
        "_trace": {"t": ts[:k_done], "tip": tips[:k_done], "tip_des": des[:k_done], "n_touch": touch[:k_done]},
    }
    return out
