"""The optimum on a fine time grid: feedforward and reference for a replay.

:func:`dense_trajectory` samples a solved transcription at any times (e.g. every control
period, ``dt = 1/sim.control_hz``) exactly as the transcription defines its trajectory
between knots:

* collocation: the redundant joints from their polynomial (degree ``d + 1``), the other
  joints by solving the sticking equations at every sample, joint velocities and
  accelerations from sticking, torques by inverse dynamics (so ``M q̈ + C q̇ + g + D q̇ = τ −
  J_cᵀ f`` holds at every sample), internal-force coordinates ``z`` from their Lagrange
  polynomial;
* multiple shooting: the transcription's own RK4 on its substep grid, cubic Hermite between
  substep ends, accelerations and torques from its dynamics at the sample.

Forces on the pen at every sample from the pen's Newton–Euler solution there, ``f = f_0(t)
+ B(t) z(t)`` (so the pen's equations hold exactly), the palm reaction ``ξ`` and the paper's
normal force ``f_n`` (zero while the pen is up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rich_ocp.ocp.transcription import Solution, Transcription

__all__ = ["DenseTrajectory", "dense_trajectory"]


@dataclass
class DenseTrajectory:
    """The optimum at the times ``t`` (n,) [s], world frame, SI units, joint order of
    ``joint_names`` (the 12 writing joints), fingers in ``fingers`` order.

    ``q, dq, ddq, tau`` (n, 12); ``f`` (n, 9) fingertip forces **on the pen**, applied at
    the ``contacts`` (n, 3, 3) (the pen-fixed contact points = the material points
    ``p_local`` (3, 3) of the distal links, in their link-4 frames); ``xi`` (n,) palm
    reaction (force ``−ξ x_o`` at ``p_r``); ``fn`` (n,) paper normal force on the tip (0 while
    pen-up); ``tip_p, tip_v, tip_a`` (n, 3) the pen tip; ``pen_p`` (n, 3) pen COM (MuJoCo's pen
    body origin), ``pen_quat`` (n, 4) (w, x, y, z), ``pen_R`` (n, 3, 3), ``pen_v``,
    ``pen_omega`` (n, 3); ``pen_down`` (n,) bool; ``tip_des`` (n, 3) the plan's tip."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    f: np.ndarray
    xi: np.ndarray
    fn: np.ndarray
    z: np.ndarray
    tip_p: np.ndarray
    tip_v: np.ndarray
    tip_a: np.ndarray
    pen_p: np.ndarray
    pen_quat: np.ndarray
    pen_R: np.ndarray
    pen_v: np.ndarray
    pen_omega: np.ndarray
    contacts: np.ndarray
    pen_down: np.ndarray
    tip_des: np.ndarray
    joint_names: tuple
    fingers: tuple
    p_local: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


def dense_trajectory(tr: Transcription, sol: Solution, dt: float | None = None, t=None) -> DenseTrajectory:
    """The optimum ``sol`` of ``tr`` sampled at the times ``t`` (default: ``0, dt, 2 dt,
    ...`` up to the plan's end, ``dt`` default ``1/sim.control_hz``)."""
    from rich_ocp.model.hand import mat_to_quat

    pb = tr.pb
    if t is None:
        dt = float(dt if dt is not None else 1.0 / pb.cfg.sim.control_hz)
        T = float(tr.t[-1])
        t = np.arange(int(np.floor(T / dt + 1e-9)) + 1) * dt
    t = np.atleast_1d(np.asarray(t, float))
    d = tr.dense(sol, t)
    st = d.pen
    down = np.asarray(st.down, bool)
    quat = np.array([mat_to_quat(R) for R in st.R]) if len(t) else np.zeros((0, 4))
    tip_des, _, _, _ = pb.plan.sample(t)
    return DenseTrajectory(
        t=t, q=d.q, dq=d.dq, ddq=d.ddq, tau=d.tau, f=d.f, xi=d.z[:, 3].copy(),
        fn=np.where(down, d.z[:, 4], 0.0), z=d.z, tip_p=st.p, tip_v=st.v, tip_a=st.a,
        pen_p=st.p_o, pen_quat=quat, pen_R=st.R, pen_v=st.v_o, pen_omega=st.omega, contacts=st.C,
        pen_down=down, tip_des=np.asarray(tip_des, float).reshape(-1, 3), joint_names=tuple(pb.joint_names),
        fingers=tuple(pb.fingers), p_local=pb.p_local.copy())
