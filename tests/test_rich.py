"""RICH core: geometry, eqs. (3)–(8), friction matrices (A.7–A.9), closed-form G_f^# and
null space. Hand-derived cases plus hypothesis properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from rich_ocp.core import rich
from _rich_cases import RADIUS, realistic_grasps

vec = arrays(np.float64, 3, elements=st.floats(-1, 1))
SET = settings(max_examples=60, deadline=None)


def _unit(v):
    return v / np.linalg.norm(v)


@SET
@given(vec, vec)
def test_skew_is_cross(v, u):
    np.testing.assert_allclose(rich.skew(v) @ u, np.cross(v, u), atol=1e-15)


def test_grasp_matrix_hand_case():
    p = np.array([[1.0, 0, 0], [0, 2.0, 0]])
    G = rich.grasp_matrix(p, np.zeros(3))
    f = np.array([0, 1.0, 0, 0, 0, 3.0])          # f1 = +y at x=1, f2 = +z at y=2
    # force sum (0,1,3); moments: x×y = z (1), (2y)×(3z) = 6x
    np.testing.assert_allclose(G @ f, [0, 1, 3, 6, 0, 1])
    assert G.shape == (6, 6)


def test_grasp_matrix_batched_equals_loop():
    rng = np.random.default_rng(0)
    P = rng.normal(size=(7, 4, 3))
    po = rng.normal(size=(7, 3))
    Gb = rich.grasp_matrix(P, po)
    for k in range(7):
        G = np.hstack([np.vstack([np.eye(3), rich.skew(p - po[k])]) for p in P[k]])
        np.testing.assert_array_equal(Gb[k], G)


def test_object_frame_hand_case_and_right_handed():
    x, y, z = rich.object_frame([0, 0, 2.0], [0, 0, 5.0], [0.3, 0, 7.0])
    np.testing.assert_allclose(x, [1, 0, 0])
    np.testing.assert_allclose(y, [0, 1, 0])
    np.testing.assert_allclose(z, [0, 0, 1])
    with pytest.raises(ValueError, match="axis"):
        rich.object_frame([0, 0, 1.0], [0, 0, 0], [0, 0, 3.0])


def test_contact_frames_hand_case():
    c = np.array([[RADIUS, 0, 0.01], [0, RADIUS, -0.01], [-RADIUS, 0, 0.0]])
    e_r, e_t, e_z = rich.contact_frames(c, np.zeros(3), np.array([0, 0, 1.0]))
    np.testing.assert_allclose(e_r, [[1, 0, 0], [0, 1, 0], [-1, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(e_t, [[0, 1, 0], [-1, 0, 0], [0, -1, 0]], atol=1e-15)
    np.testing.assert_allclose(e_z, np.tile([0, 0, 1.0], (3, 1)))


@SET
@given(vec, st.floats(0.01, 0.2), st.floats(0, 5), st.floats(0, 2 * np.pi))
def test_eq4_reaction_wrench_form(zdir, L, xi, phi):
    """G_r f̃_r = [−ξ x_o; −ξ L y_o] when p_r lies on the surface at axial distance L."""
    if np.linalg.norm(zdir) < 0.1:
        return
    z = _unit(zdir)
    helper = np.array([0.3, 0.5, 0.7]) if abs(z @ _unit([0.3, 0.5, 0.7])) < 0.9 else \
        np.array([1.0, 0, 0])
    a = _unit(np.cross(z, helper))
    b = np.cross(z, a)
    p_o = np.array([0.1, -0.2, 0.05])
    p_r = p_o + L * z + RADIUS * (np.cos(phi) * a + np.sin(phi) * b)
    x_o, y_o, _ = rich.object_frame(z, p_o, p_r)
    w = rich.reaction_wrench(xi, p_o, p_r, x_o)
    np.testing.assert_allclose(w, np.concatenate([-xi * x_o, -xi * L * y_o]), atol=1e-13)


def test_xi_star_hand_case():
    """Tip 40 mm below, palm 60 mm above the centroid on the axis: ξ* = 2/3 · x_oᵀ f."""
    x_o = np.array([1.0, 0, 0])
    contacts = np.array([[RADIUS * np.cos(t), RADIUS * np.sin(t), 0.0]
                         for t in (0, 2 * np.pi / 3, 4 * np.pi / 3)])
    p_e, p_r, p_o = np.array([0, 0, -0.04]), np.array([0, 0, 0.06]), np.zeros(3)
    w_d = rich.basis_wrenches(p_e, p_o)[0]               # unit tip force +x
    w_t, xi = rich.reduced_wrench(w_d, contacts, p_o, p_e, p_r, x_o)
    assert xi == pytest.approx(2.0 / 3.0)
    # the palm takes -2/3 x at z=0.06: fingers carry F = 1 + 2/3 and moment
    np.testing.assert_allclose(w_t[:3], [1 + 2 / 3, 0, 0])
    # axial force: RICH inactive
    w_ax = rich.basis_wrenches(p_e, p_o)[4]
    w_t2, xi2 = rich.reduced_wrench(w_ax, contacts, p_o, p_e, p_r, x_o)
    assert xi2 == 0.0
    np.testing.assert_array_equal(w_t2, w_ax)
    w_t3, xi3 = rich.reduced_wrench(w_d, contacts, p_o, p_e, p_r, x_o, rich=False)
    assert xi3 == 0.0 and np.array_equal(w_t3, w_d)


@SET
@given(arrays(np.float64, 6, elements=st.floats(-5, 5)), st.integers(0, 10_000))
def test_rich_inactive_when_xo_force_nonpositive(w, seed):
    g = realistic_grasps(np.random.default_rng(seed), 1)
    x_o, _, _ = rich.object_frame(g["z_o"][0], g["p_o"][0], g["p_r"][0])
    w = w.copy()
    w[:3] -= max(0.0, float(x_o @ w[:3]) + 1e-3) * x_o      # make x_oᵀ U w ≤ 0
    w_t, xi = rich.reduced_wrench(w, g["contacts"][0], g["p_o"][0], g["p_e"][0],
                                  g["p_r"][0], x_o)
    assert xi == 0.0
    np.testing.assert_array_equal(w_t, w)


@SET
@given(vec, st.floats(0.03, 0.05), st.floats(0.05, 0.07), st.floats(-0.01, 0.01),
       st.floats(0, 2 * np.pi))
def test_eq5_moment_about_centroid_vanishes(fdir, a, bdist, zc, th0):
    """Pure tip force, RICH active, p_e, p_c, p_r on the axis: the fingers' moment about
    p_c along y_o is zero (eq. 5)."""
    z = np.array([0, 0, 1.0])
    x_o = np.array([1.0, 0, 0])
    y_o = np.cross(z, x_o)
    th = th0 + np.array([0, 2 * np.pi / 3, 4 * np.pi / 3])
    heights = zc + np.array([0.004, -0.002, -0.002])
    contacts = np.stack([RADIUS * np.cos(th), RADIUS * np.sin(th), heights], axis=1)
    p_c = contacts.mean(axis=0)
    assert np.allclose(p_c[:2], 0.0, atol=1e-15)
    p_o = np.array([0, 0, zc + 0.01])
    p_e, p_r = p_c - a * z, p_c + bdist * z
    f_d = fdir + np.array([abs(fdir[0]) + 0.05, 0, 0])     # x_oᵀ f > 0: RICH active
    w_d = np.concatenate([f_d, np.cross(p_e - p_o, f_d)])
    w_t, xi = rich.reduced_wrench(w_d, contacts, p_o, p_e, p_r, x_o)
    assert xi > 0
    m_c = w_t[3:] - np.cross(p_c - p_o, w_t[:3])            # fingers' moment about p_c
    assert abs(m_c @ y_o) < 1e-12 * (1 + np.abs(w_d).max())


def test_batched_reduced_wrench_equals_loop():
    rng = np.random.default_rng(1)
    g = realistic_grasps(rng, 20)
    x_o, _, _ = rich.object_frame(g["z_o"], g["p_o"], g["p_r"])
    w = rng.normal(size=(20, 6))
    wt, xi = rich.reduced_wrench(w, g["contacts"], g["p_o"], g["p_e"], g["p_r"], x_o)
    for k in range(20):
        wk, xk = rich.reduced_wrench(w[k], g["contacts"][k], g["p_o"][k], g["p_e"][k],
                                     g["p_r"][k], x_o[k])
        np.testing.assert_allclose(wt[k], wk, rtol=0, atol=1e-15)
        assert xi[k] == pytest.approx(xk, abs=1e-15)


def test_basis_wrenches_are_unit_tip_forces():
    p_e, p_o = np.array([0.01, 0.02, -0.04]), np.array([0.0, 0.0, 0.01])
    W = rich.basis_wrenches(p_e, p_o)
    Ge = rich.tip_grasp_matrix(p_e, p_o)
    F = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
    for j, fd in enumerate(F):
        np.testing.assert_allclose(W[j], Ge @ np.array(fd, float), atol=1e-16)


@pytest.mark.parametrize("n", [2, 3, 4])
def test_friction_matrices_rows(n):
    """A B f ≥ P row by row = [c_r, c_max−c_r, μc_r ± c_θ, μc_r ± c_z] − P (A.8)."""
    rng = np.random.default_rng(n)
    mu, cmax = 0.7, 10.0
    th = rng.uniform(0, 2 * np.pi, n)
    c = np.stack([RADIUS * np.cos(th), RADIUS * np.sin(th), rng.uniform(-0.01, 0.01, n)], 1)
    z = np.array([0, 0, 1.0])
    A, B, P = rich.friction_matrices(c, np.zeros(3), z, mu, cmax)
    assert A.shape == (6 * n, 3 * n) and B.shape == (3 * n, 3 * n) and P.shape == (6 * n,)
    f = rng.normal(size=3 * n)
    lhs = A @ B @ f - P
    for i in range(n):
        e_r = np.array([np.cos(th[i]), np.sin(th[i]), 0])
        e_t = np.array([-np.sin(th[i]), np.cos(th[i]), 0])
        fi = f[3 * i:3 * i + 3]
        cr, ct, cz = -e_r @ fi, e_t @ fi, z @ fi
        np.testing.assert_allclose(lhs[6 * i:6 * i + 6],
                                   [cr, cmax - cr, mu * cr + ct, mu * cr - ct,
                                    mu * cr + cz, mu * cr - cz], atol=1e-14)
    # batched over a leading axis equals the unbatched result
    Ab, Bb, Pb = rich.friction_matrices(c[None].repeat(3, 0), np.zeros((3, 3)),
                                        np.tile(z, (3, 1)), mu, cmax)
    np.testing.assert_array_equal(Bb[2], B)
    np.testing.assert_array_equal(Ab[1], A)
    np.testing.assert_array_equal(Pb[0], P)
    AB = rich.friction_rows(c, np.zeros(3), z, mu)
    for i in range(n):
        np.testing.assert_allclose(AB[i], (A @ B)[6 * i:6 * i + 6, 3 * i:3 * i + 3])


def test_closed_form_pinv_and_null_space():
    rng = np.random.default_rng(2)
    g = realistic_grasps(rng, 50)
    G = rich.grasp_matrix(g["contacts"], g["p_o"])
    Gp = rich.pinv_grasp(g["contacts"], g["p_o"])
    Wf = np.diag([1.0, 2.0, 0.5])
    N = rich.null_space(g["contacts"])
    Nw = rich.null_space(g["contacts"], Wf)
    Wfull = np.kron(np.eye(3), Wf)
    for k in range(50):
        ref = np.linalg.pinv(G[k])
        np.testing.assert_allclose(Gp[k], ref, atol=1e-9 * np.abs(ref).max())
        np.testing.assert_allclose(G[k] @ N[k], 0, atol=1e-12)
        np.testing.assert_allclose(N[k].T @ N[k], np.eye(3), atol=1e-12)
        np.testing.assert_allclose(G[k] @ Nw[k], 0, atol=1e-12)
        np.testing.assert_allclose(Nw[k].T @ Wfull @ Nw[k], np.eye(3), atol=1e-12)
    w = rng.normal(size=(50, 6))
    f0 = rich.min_norm_solution(g["contacts"], g["p_o"], w)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", G, f0), w, atol=1e-9)


def test_joint_torques_hand_case():
    J = [np.array([[1.0, 0, 0, 0], [0, 2, 0, 0], [0, 0, 3, 1]])] * 3
    f = np.arange(9.0)
    tau = rich.joint_torques(J, f)
    np.testing.assert_allclose(tau[:4], [0, 2, 6, 2])
    np.testing.assert_allclose(tau[8:], [6, 14, 24, 8])


def test_bad_model_and_path_are_clear_errors():
    with pytest.raises(ValueError, match=r"friction_model.*'pyramid', 'cone'"):
        rich.min_norm_forces(np.zeros((1, 3, 3)), np.zeros(3), [0, 0, 1], np.zeros((1, 1, 6)),
                             1.0, 10.0, model="elliptic")
    with pytest.raises(ValueError, match=r"cone.*cvxpy"):
        rich.min_norm_forces(np.zeros((1, 3, 3)), np.zeros(3), [0, 0, 1], np.zeros((1, 1, 6)),
                             1.0, 10.0, model="cone", path="fast")
