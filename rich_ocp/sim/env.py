"""The environment of the writing hand, shared by every mode: the pen's pose at the start,
the paper's friction on the tip (eq. 17), the palm, the curled ring finger.

The paper model (eq. 17 of the paper; ``docs/conventions.md``, "Simulation modes"): the
paper pushes the tip with its normal force (MuJoCo's frictionless contact,
``sim.paper_friction: model``) and rubs it with
``−(c_0/sqrt(‖v_t‖² + ε²) + c_v) v_t`` (``v_t`` the tangential tip velocity), applied at the
tip while it touches the paper — the same law the desired wrench ``w_d`` assumes. The palm's
internal link is a frictionless contact (RICH's reaction is a pure normal force). The ring
finger, not a writing finger, is held curled (``sim.hand.ring_q``) by a PD with bias
compensation. CasADi expression builders here are used by the per-step laws of
:mod:`rich_ocp.sim.object_mode`, :mod:`rich_ocp.sim.hand_mode` and :mod:`rich_ocp.sim.replay`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["quat_to_mat", "paper_friction_wrench", "ring_hold", "start_pose", "sphere_centres",
           "grasp_posture"]


def quat_to_mat(ca, q):
    """Rotation matrix (3x3 SX) of a unit quaternion ``(w, x, y, z)``: ``mju_quat2Mat``'s formula."""
    q00, q01, q02, q03 = q[0] * q[0], q[0] * q[1], q[0] * q[2], q[0] * q[3]
    q11, q12, q13 = q[1] * q[1], q[1] * q[2], q[1] * q[3]
    q22, q23, q33 = q[2] * q[2], q[2] * q[3], q[3] * q[3]
    return ca.vertcat(
        ca.horzcat(q00 + q11 - q22 - q33, 2 * (q12 - q03), 2 * (q13 + q02)),
        ca.horzcat(2 * (q12 + q03), q00 - q11 + q22 - q33, 2 * (q23 - q01)),
        ca.horzcat(2 * (q13 - q02), 2 * (q23 + q01), q00 - q11 - q22 + q33))


def paper_friction_wrench(ca, p_o, v_o, omega, tip, n, c0: float, cv: float, eps: float, touching):
    """Eq. (17)'s tangential paper friction at the tip as a wrench about the COM ``[f; r × f]``,
    times ``touching`` (1 while the tip touches the paper, else 0)."""
    r_oe = tip - p_o
    v = v_o + ca.cross(omega, r_oe)
    nn = ca.DM(n)
    vt = v - ca.dot(v, nn) * nn
    ft = -(c0 / ca.sqrt(ca.dot(vt, vt) + eps * eps) + cv) * vt
    return touching * ca.vertcat(ft, ca.cross(r_oe, ft))


def ring_hold(bias, q, dq, ring_q, kp: float, kd: float):
    """The ring finger's torques: bias compensation and a PD to its curled posture."""
    return bias + kp * (ring_q - q) - kd * dq


def start_pose(pm, p_start) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(R, com, quat)`` of the pen on the pose map with its tip at ``p_start`` (at rest)."""
    import mujoco

    R, com = pm.pose(p_start)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.asarray(R, float).reshape(-1))
    return np.asarray(R, float), np.asarray(com, float), quat


def sphere_centres(contacts, p_axis, z, r_tip: float) -> np.ndarray:
    """Fingertip-sphere centres touching the pen at ``contacts``: ``p_i + r_tip e_r``
    (``e_r`` the outward pen normal at the contact)."""
    v = np.asarray(contacts, float) - np.asarray(p_axis, float)
    z = np.asarray(z, float)
    v = v - np.outer(v @ z, z)
    return np.asarray(contacts, float) + r_tip * v / np.linalg.norm(v, axis=1, keepdims=True)


def grasp_posture(desc, fingers, contacts, p_axis, z, q_guess, tol: float = 1e-5,
                  depth: float = 0.0) -> tuple[np.ndarray, float]:
    """Joint angles (12,) whose fingertip spheres touch the pen at ``contacts`` (IK from
    ``q_guess`` (3, 4)), ``depth`` [m] inside its surface, and the largest IK residual [m];
    ``ValueError`` above ``tol``."""
    from rich_ocp.model.hand import ik_tip

    centres = sphere_centres(contacts, p_axis, z, float(desc.tip_radius) - float(depth))
    q = np.zeros(12)
    worst = 0.0
    for i, f in enumerate(fingers):
        qi, res = ik_tip(desc, f, centres[i], np.asarray(q_guess, float)[i])
        if res > tol:
            raise ValueError(f"the grasp's {f} contact is out of reach (IK residual {res * 1e3:.2f} mm)")
        q[4 * i:4 * i + 4] = qi
        worst = max(worst, float(res))
    return q, worst
