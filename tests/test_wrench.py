"""Pose map and desired wrench (rich_ocp/model/wrench.py): exact derivatives against finite
differences, geometry of the pivot, Newton–Euler against momentum differences, eq. (15)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rich_ocp.model import wrench as W

@pytest.fixture(scope="module")
def reg(quick_reg):
    return quick_reg


def _traj(p0, amp=0.01):
    w = np.array([3.0, 2.0, 2.5])
    ph = np.array([0.1, 0.7, 0.3])

    def p(t):
        return p0 + amp * np.sin(w * t + ph)

    def v(t):
        return amp * w * np.cos(w * t + ph)

    def a(t):
        return -amp * w**2 * np.sin(w * t + ph)

    return p, v, a


@pytest.mark.parametrize("pivot", ["point", "sphere"])
def test_pose_map_derivatives_match_finite_differences(reg, pivot):
    pen = W.PenModel.from_registration(reg)
    pm = W.PoseMap(pen, W.Pivot.from_registration(reg, pivot))
    p, v, a = _traj(np.array(reg.pen_tip, float))
    h = 1e-5
    for t in (0.0, 0.37, 1.1):
        m = pm(p(t), v(t), a(t))
        Rp, pop = pm.pose(p(t + h))
        Rm, pom = pm.pose(p(t - h))
        R0, po0 = pm.pose(p(t))
        np.testing.assert_allclose(m.R, R0, atol=1e-14)
        np.testing.assert_allclose(m.p_o, po0, atol=1e-14)
        np.testing.assert_allclose((pop - pom) / (2 * h), m.v_o, atol=1e-9)
        np.testing.assert_allclose((pop - 2 * po0 + pom) / h**2, m.a_o, atol=2e-5)
        Wd = (Rp - Rm) / (2 * h) @ m.R.T
        np.testing.assert_allclose(Wd, -Wd.T, atol=1e-8)            # Ṙ Rᵀ is skew
        np.testing.assert_allclose([Wd[2, 1], Wd[0, 2], Wd[1, 0]], m.omega, atol=1e-8)
        mp, mm = pm(p(t + h), v(t + h), a(t + h)), pm(p(t - h), v(t - h), a(t - h))
        np.testing.assert_allclose((mp.omega - mm.omega) / (2 * h), m.alpha, atol=1e-7)
        np.testing.assert_allclose(m.R.T @ m.R, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(m.p_e + pen.l_c * m.z, m.p_o, atol=1e-15)


def test_pose_map_geometry(reg):
    pen = W.PenModel.from_registration(reg)
    R0 = pen.R0
    a = np.array(reg.axis_point_r, float)
    pm = W.PoseMap(pen, W.Pivot.from_registration(reg, "point"))
    piv_s = W.Pivot.from_registration(reg, "sphere")
    ps = W.PoseMap(pen, piv_s)
    rng = np.random.default_rng(1)
    tip0 = np.array(reg.pen_tip, float)
    # at the registered tip both maps give the registered pose
    for m in (pm, ps):
        R, po = m.pose(tip0)
        np.testing.assert_allclose(R, R0, atol=1e-12)
        np.testing.assert_allclose(po, reg.pen_com, atol=1e-12)
    for _ in range(50):
        p = tip0 + rng.normal(size=3) * 0.01
        R, _ = pm.pose(p)
        z = R[:, 2]
        d = a - p
        assert np.linalg.norm(d - (d @ z) * z) < 1e-12              # axis through a
        assert d @ z > 0                                             # a beyond the tip
        # minimal rotation: R R0ᵀ turns about z0 × z, so no spin about the axis
        Q = R @ R0.T
        ax = np.array([Q[2, 1] - Q[1, 2], Q[0, 2] - Q[2, 0], Q[1, 0] - Q[0, 1]])
        k = np.cross(R0[:, 2], z)
        if np.linalg.norm(k) > 1e-9:
            np.testing.assert_allclose(ax / np.linalg.norm(ax), k / np.linalg.norm(k), atol=1e-8)
        # sphere pivot: the axis is tangent to the grown internal-link sphere
        Rs, _ = ps.pose(p)
        zs = Rs[:, 2]
        dc = piv_s.center - p
        dist = np.linalg.norm(dc - (dc @ zs) * zs)
        assert abs(dist - piv_s.radius) < 1e-12
        # and the contact point lies on the link sphere and on the pen surface
        pr = ps.contact_point(p + pen.l_c * zs, zs)
        assert abs(np.linalg.norm(pr - piv_s.center) - reg.internal_link_radius) < 1e-12
        q = pr - p
        assert abs(np.linalg.norm(q - (q @ zs) * zs) - pen.radius) < 1e-12


def test_newton_euler_matches_momentum_rate(reg):
    """w_obj = d/dt [M v_o; I_w ω] + [−M g; 0], the momentum taken by finite differences."""
    pen = W.PenModel.from_registration(reg)
    pm = W.PoseMap(pen, W.Pivot.from_registration(reg, "point"))
    p, v, a = _traj(np.array(reg.pen_tip, float), amp=0.02)
    g = np.array([9.81, 0.0, 0.0])
    Ib = np.diag(pen.inertia)
    h = 1e-5

    def momentum(t):
        m = pm(p(t), v(t), a(t))
        return np.concatenate([pen.mass * m.v_o, m.R @ Ib @ m.R.T @ m.omega])

    for t in (0.2, 0.9):
        m = pm(p(t), v(t), a(t))
        Iw = m.R @ Ib @ m.R.T
        w = W.object_wrench(pen.mass, Iw, m.a_o, m.omega, m.alpha, g)
        dm = (momentum(t + h) - momentum(t - h)) / (2 * h)
        np.testing.assert_allclose(w, dm + np.concatenate([-pen.mass * g, np.zeros(3)]), atol=1e-9)


def test_paper15_close_to_exact_for_small_motions(reg):
    """Eq. (15) = exact COM acceleration for a tip acceleration across the axis at small
    velocities (the lever); it ignores the axial sliding, so only the ⊥ part is compared."""
    pen = W.PenModel.from_registration(reg)
    piv = W.Pivot.from_registration(reg, "point")
    ex, p15 = W.PoseMap(pen, piv, "exact"), W.PoseMap(pen, piv, "paper15")
    tip = np.array(reg.pen_tip, float)
    z = pen.R0[:, 2]
    acc = np.cross(z, [0.0, 0.0, 1.0])
    acc = acc / np.linalg.norm(acc)
    for vel in (1e-4, 1e-3):
        m1 = ex(tip, vel * acc, acc)
        m2 = p15(tip, vel * acc, acc)
        rel = np.linalg.norm(m1.a_o - m2.a_o) / np.linalg.norm(m1.a_o)
        assert rel < 1e-3 * (vel / 1e-4) ** 2 + 1e-9
        np.testing.assert_allclose(m1.omega, m2.omega, atol=0)
        np.testing.assert_allclose(m1.alpha, m2.alpha, atol=0)
    # at a typical writing speed (20 mm/s) the approximation is still within a few per cent
    m1 = ex(tip, 0.02 * acc, acc)
    m2 = p15(tip, 0.02 * acc, acc)
    assert np.linalg.norm(m1.a_o - m2.a_o) / np.linalg.norm(m1.a_o) < 0.05


def test_paper_friction_and_desired_wrench(reg):
    n = np.array([-1.0, 0.0, 0.0])
    v = np.array([0.0, 0.02, 0.0])
    f = W.paper_friction(v, True, n, 0.5, 0.05, 0.5, 1e-3)
    s = np.sqrt(0.02**2 + 1e-6)
    np.testing.assert_allclose(f, 0.5 * n - (0.05 / s + 0.5) * v, atol=1e-15)
    assert np.allclose(W.paper_friction(v, False, n, 0.5, 0.05, 0.5, 1e-3), 0.0)
    np.testing.assert_allclose(W.paper_friction(np.zeros(3), True, n, 0.5, 0.05, 0.5, 1e-3), 0.5 * n)
    # at rest on the pose map, no feedback: the hand must cancel gravity and push with f_en
    pen = W.PenModel.from_registration(reg)
    pm = W.PoseMap(pen, W.Pivot.from_registration(reg, "point"))
    g = -9.81 * n
    dw = W.DesiredWrench(pm, g, n, 0.5, 0.05, 0.5, 1e-3)
    tip = np.array(reg.pen_tip, float)
    R, po = pm.pose(tip)
    z3 = np.zeros(3)
    out = dw(tip, z3, z3, True, po, R, z3, z3)
    np.testing.assert_allclose(out.w_fb, 0.0, atol=1e-12)
    np.testing.assert_allclose(out.w_d[:3], -pen.mass * g - 0.5 * n, atol=1e-12)
    np.testing.assert_allclose(out.w_d[3:], np.cross(tip - po, 0.5 * n) * -1, atol=1e-12)
    # a desired tip 1 mm away: with equal position and orientation gains the feedback
    # force pulls the COM towards the desired pose's COM, M ω_n² δp_o to first order
    p_des = tip + np.array([0.0, 1e-3, 0.0])
    out2 = dw(p_des, z3, z3, False, po, R, z3, z3)
    kp = (2 * np.pi * 15.0) ** 2
    dpo = pm.pose(p_des)[1] - po
    np.testing.assert_allclose(out2.w_fb[:3], pen.mass * kp * dpo, rtol=0.02, atol=1e-3 * np.linalg.norm(pen.mass * kp * dpo))
