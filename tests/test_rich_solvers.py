"""Min-norm force QP (grasp quality) and per-step force LP: hand-derived optima,
equilibrium and friction invariants, fast path vs cvxpy/Clarabel vs DAQP, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from rich_ocp.core import qp, rich
from _rich_cases import RADIUS, optimal_face_width as _optimal_face_width, random_wrenches, realistic_grasps

MU, CMAX = 1.0, 10.0


def _sym_contacts(heights=(0.0, 0.0, 0.0)):
    th = np.array([0, 2 * np.pi / 3, 4 * np.pi / 3])
    return np.stack([RADIUS * np.cos(th), RADIUS * np.sin(th), np.array(heights)], 1)


def _grasps(seed, n):
    g = realistic_grasps(np.random.default_rng(seed), n)
    x_o, _, z_o = rich.object_frame(g["z_o"], g["p_o"], g["p_r"])
    return g, x_o, z_o


# ------------------------------------------------------------------ QP kernel
def test_projection_kernel_vs_cvxpy_random_polytopes():
    """Generic polytopes in R³ (feasible and infeasible): same verdict, same minimiser."""
    import cvxpy as cp
    rng = np.random.default_rng(0)
    n = 150
    M = rng.normal(size=(n, 12, 3))
    b = rng.normal(size=(n, 12)) - 0.3
    z, status, _ = qp.solve_projection_batch(M, b)
    x = cp.Variable(3)
    Mp, bp = cp.Parameter((12, 3)), cp.Parameter(12)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(x)), [Mp @ x >= bp])
    n_inf = 0
    for k in range(n):
        Mp.value, bp.value = M[k], b[k]
        prob.solve(solver="CLARABEL")
        if prob.status == cp.OPTIMAL:
            assert status[k] == qp.OPTIMAL
            np.testing.assert_allclose(z[k], x.value, atol=1e-6)
        else:
            assert prob.status == cp.INFEASIBLE
            assert status[k] == qp.INFEASIBLE
            n_inf += 1
    assert 5 < n_inf < n - 5          # both kinds really exercised


def test_projection_kernel_hand_case():
    """Projection of 0 onto {z1 ≥ 1, z2 ≥ 2, z1 + z2 ≤ 10} is (1, 2, 0); adding z1 ≤ 0
    makes it infeasible."""
    M = np.array([[[1.0, 0, 0], [0, 1, 0], [-1, -1, 0], [0, 0, 0]],
                  [[1.0, 0, 0], [0, 1, 0], [-1, -1, 0], [-1, 0, 0]]])
    b = np.array([[1.0, 2, -10, -1], [1.0, 2, -10, 0]])
    z, status, _ = qp.solve_projection_batch(M, b)
    np.testing.assert_allclose(z[0], [1, 2, 0], atol=1e-14)
    assert list(status) == [qp.OPTIMAL, qp.INFEASIBLE]


# ------------------------------------------------------------------ min-norm QP
@pytest.mark.parametrize("path", ["fast", "cvxpy", "daqp"])
def test_qp_hand_derived_axial_squeeze(path):
    """Three symmetric contacts, axial force F through the centroid: by symmetry each
    finger carries F/3 axially and must squeeze c_r = F/(3μ): Σ‖f_i‖² = F²(1 + 1/μ²)/3.
    With F/(3μ) > c_max the wrench is not achievable."""
    c = _sym_contacts()
    mu = 0.8
    W = np.array([[[0, 0, -1.0, 0, 0, 0], [0, 0, -40.0, 0, 0, 0]]])
    res = rich.min_norm_forces(c[None], np.zeros(3), [0, 0, 1.0], W, mu, CMAX, path=path)
    assert res.feasible.tolist() == [[True, False]]
    assert res.objective[0, 0] == pytest.approx((1 + 1 / mu**2) / 3, rel=1e-7)
    f = res.forces[0, 0].reshape(3, 3)
    np.testing.assert_allclose(f[:, 2], -1 / 3, atol=1e-7)
    np.testing.assert_allclose(np.linalg.norm(f[:, :2], axis=1), 1 / (3 * mu), atol=1e-7)
    assert np.isnan(res.objective[0, 1]) and np.all(np.isnan(res.forces[0, 1]))


@pytest.mark.parametrize("path", ["fast", "cvxpy", "daqp"])
def test_achievability_band_decides_the_exact_edge(path):
    """The axial squeeze of a unit tip force at ``c_max = F/(3μ)`` exactly: each finger must
    press at its force limit and use its whole friction at once (Σ c_z = F, |c_z| ≤ μ c_r ≤
    μ c_max), a feasible set of one point, so the plain feasibility test is decided by
    rounding. With the band (docs/conventions.md, "Decisions and tolerances") the wrench is
    achievable and reported in the band whether ``c_max`` is that value or one part in 1e12
    off it; ten bands below it is not achievable, ten bands above it is achievable outside
    the band."""
    c = _sym_contacts()
    mu, band = 0.8, 1e-6
    p_o, p_e, p_r = np.array([0, 0, -0.05]), np.array([0, 0, -0.12]), np.array([RADIUS, 0, 0.05])
    c_star = 1.0 / (3 * mu)

    def axial(c_max):                      # the +z and -z basis wrenches (axis = world z)
        r = rich.grasp_quality_batch(c[None], p_o, p_e, p_r, [0, 0, 1.0], [1.0, 0, 0], mu, c_max,
                                     rich=False, path=path, band=band)
        return r["feasible"][0, 4:], r["in_band"][0, 4:], r["forces"][0, 4:]

    for c_max in (c_star * (1 - 1e-12), c_star, c_star * (1 + 1e-12)):
        feas, inside, forces = axial(c_max)
        assert feas.tolist() == [True, True] and inside.tolist() == [True, True], c_max
        for sign, f in zip((1, -1), forces):
            f = f.reshape(3, 3)
            np.testing.assert_allclose(f.sum(axis=0), [0, 0, sign], atol=1e-9)   # G_f f = ŵ (forces)
            e_r = c / np.linalg.norm(c, axis=1, keepdims=True)
            c_r = -np.einsum("ij,ij->i", e_r, f)
            assert np.all(c_r <= c_max + band * (1 + 1e-6))                     # within the band of the limit
            assert np.all(np.abs(f[:, 2]) <= mu * c_r + band * np.hypot(1, mu) * (1 + 1e-6))
    feas, inside, _ = axial(c_star - 10 * band)
    assert not feas.any() and not inside.any()
    feas, inside, _ = axial(c_star + 10 * band)
    assert feas.all() and not inside.any()


def test_fast_vs_cvxpy_and_daqp_realistic():
    g, x_o, z_o = _grasps(10, 60)
    for use_rich in (True, False):
        out = {p: rich.grasp_quality_batch(g["contacts"], g["p_o"], g["p_e"], g["p_r"], z_o,
                                           x_o, MU, CMAX, rich=use_rich, path=p)
               for p in ("fast", "cvxpy", "daqp")}
        ref = out["cvxpy"]
        assert 0 < ref["feasible"].sum() < ref["feasible"].size
        for p in ("fast", "daqp"):
            np.testing.assert_array_equal(out[p]["feasible"], ref["feasible"])
            m = ref["feasible"]
            np.testing.assert_allclose(out[p]["R"][m], ref["R"][m], rtol=1e-6)
            np.testing.assert_allclose(out[p]["forces"][m], ref["forces"][m], atol=1e-5)
        np.testing.assert_array_equal(out["fast"]["n_achievable"], ref["n_achievable"])
        np.testing.assert_allclose(out["fast"]["q_g"], ref["q_g"], rtol=1e-6)


def test_fast_vs_daqp_many():
    g, x_o, z_o = _grasps(11, 400)
    a = rich.grasp_quality_batch(g["contacts"], g["p_o"], g["p_e"], g["p_r"], z_o, x_o,
                                 MU, CMAX, rich=True, path="fast")
    b = rich.grasp_quality_batch(g["contacts"], g["p_o"], g["p_e"], g["p_r"], z_o, x_o,
                                 MU, CMAX, rich=True, path="daqp")
    np.testing.assert_array_equal(a["feasible"], b["feasible"])
    m = a["feasible"]
    np.testing.assert_allclose(a["R"][m], b["R"][m], rtol=1e-6)


def test_qp_equilibrium_friction_and_metric_definitions():
    g, x_o, z_o = _grasps(12, 300)
    W_w, W_f = np.diag([1, 1, 1, 100, 100, 100.0]), np.diag([1.0, 1.0, 2.0])
    out = rich.grasp_quality_batch(g["contacts"], g["p_o"], g["p_e"], g["p_r"], z_o, x_o,
                                   MU, CMAX, W_w=W_w, W_f=W_f, rich=True)
    feas = out["feasible"]
    assert feas.any() and (~feas).any()
    w_hat = rich.basis_wrenches(g["p_e"], g["p_o"])
    G = rich.grasp_matrix(g["contacts"], g["p_o"])
    A, B, P = rich.friction_matrices(g["contacts"], g["p_o"], z_o, MU, CMAX)
    for n in range(300):
        for j in range(6):
            if not feas[n, j]:
                assert np.isnan(out["R"][n, j])
                continue
            f = out["forces"][n, j]
            wr = rich.reaction_wrench(out["xi"][n, j], g["p_o"][n], g["p_r"][n], x_o[n])
            np.testing.assert_allclose(G[n] @ f + wr, w_hat[n, j], atol=1e-10)   # eq. 2
            assert np.all(A[n] @ B[n] @ f - P[n] >= -1e-9)                      # A.9
            obj = sum(f[3 * i:3 * i + 3] @ W_f @ f[3 * i:3 * i + 3] for i in range(3))
            assert out["R"][n, j] == pytest.approx(w_hat[n, j] @ W_w @ w_hat[n, j] / obj,
                                                   rel=1e-12)
    nach = feas.sum(axis=1)
    np.testing.assert_array_equal(out["n_achievable"], nach)
    full = nach == 6
    assert full.any()
    np.testing.assert_allclose(out["q_g"][full], out["R"][full].mean(axis=1), rtol=1e-12)
    assert np.all(np.isnan(out["q_g"][~full]))
    nf = np.linalg.norm(out["forces"], axis=-1)
    some = nach > 0
    with np.errstate(invalid="ignore"):
        expect = np.where(feas, nf, 0.0).sum(axis=1) / nach
    np.testing.assert_allclose(out["mean_force"][some], expect[some])
    assert np.all(np.isnan(out["mean_force"][~some]))


def test_rich_off_and_inactive_wrenches_identical():
    """rich=False gives ξ = 0; wherever RICH is inactive (ξ* = 0) both runs solve the
    same problem and agree exactly; where it is active the reduced wrench differs."""
    g, x_o, z_o = _grasps(13, 300)
    on = rich.grasp_quality_batch(g["contacts"], g["p_o"], g["p_e"], g["p_r"], z_o, x_o,
                                  MU, CMAX, rich=True)
    off = rich.grasp_quality_batch(g["contacts"], g["p_o"], g["p_e"], g["p_r"], z_o, x_o,
                                   MU, CMAX, rich=False)
    assert np.all(off["xi"] == 0)
    inactive = on["xi"] == 0
    assert inactive.any() and (~inactive).any()
    np.testing.assert_array_equal(on["feasible"][inactive], off["feasible"][inactive])
    np.testing.assert_array_equal(on["forces"][inactive], off["forces"][inactive])
    both = on["feasible"] & off["feasible"] & ~inactive
    assert np.all(np.abs(on["R"][both] - off["R"][both]) > 0)


def test_cone_model_vs_pyramid():
    """The pyramid A.3–A.4 is an outer approximation of the cone A.2: cone-feasible ⇒
    pyramid-feasible and the pyramid optimum is no larger; cone forces satisfy A.2."""
    g, x_o, z_o = _grasps(14, 25)
    w_hat = rich.basis_wrenches(g["p_e"], g["p_o"])
    cone = rich.min_norm_forces(g["contacts"], g["p_o"], z_o, w_hat, MU, CMAX,
                                model="cone", path="cvxpy")
    pyr = rich.min_norm_forces(g["contacts"], g["p_o"], z_o, w_hat, MU, CMAX)
    assert cone.feasible.any()
    assert np.all(pyr.feasible[cone.feasible])
    m = cone.feasible
    assert np.all(pyr.objective[m] <= cone.objective[m] * (1 + 1e-7))
    e_r, e_t, e_z = rich.contact_frames(g["contacts"], g["p_o"], z_o)
    f = cone.forces.reshape(25, 6, 3, 3)
    cr = -np.einsum("nqix,nix->nqi", f, e_r)
    ct = np.einsum("nqix,nix->nqi", f, e_t)
    cz = np.einsum("nqix,nix->nqi", f, e_z)
    assert np.all(np.hypot(ct, cz)[m] <= MU * cr[m] + 1e-6)
    assert np.all(cr[m] <= CMAX + 1e-6)


def test_reference_is_dpp():
    for model in ("pyramid", "cone"):
        assert rich.MinNormQPReference(model=model).problem.is_dpp()
    ref = rich.ForceLPReference(MU, CMAX)
    assert ref.prob_opt.is_dpp() and ref.prob_free.is_dpp()


def test_fast_path_deterministic_and_chunk_independent():
    g, x_o, z_o = _grasps(15, 700)
    args = (g["contacts"], g["p_o"], z_o, rich.basis_wrenches(g["p_e"], g["p_o"]), MU, CMAX)
    a = rich.min_norm_forces(*args, processes=1, chunk=4096)
    b = rich.min_norm_forces(*args, processes=1, chunk=4096)
    c = rich.min_norm_forces(*args, processes=2, chunk=128)
    for r in (b, c):
        np.testing.assert_array_equal(a.forces, r.forces)
        np.testing.assert_array_equal(a.status, r.status)


# ------------------------------------------------------------------ per-step LP
def _lp_steps(seed, n):
    g, x_o, z_o = _grasps(seed, n)
    w_d = random_wrenches(np.random.default_rng(seed + 1), g)
    w_t, xi = rich.reduced_wrench(w_d, g["contacts"], g["p_o"], g["p_e"], g["p_r"], x_o)
    return g, x_o, z_o, w_d, w_t, xi


def test_lp_direct_vs_reference():
    g, x_o, z_o, w_d, w_t, xi = _lp_steps(20, 250)
    lp, ref = rich.ForceLP(MU, CMAX), rich.ForceLPReference(MU, CMAX)
    A, B, P = rich.friction_matrices(g["contacts"], g["p_o"], z_o, MU, CMAX)
    G = rich.grasp_matrix(g["contacts"], g["p_o"])
    Wd = rich.lp_weights(MU)
    counts = {"optimal": 0, "relaxed": 0}
    n_unique = 0
    for k in range(250):
        a = lp.solve(g["contacts"][k], g["p_o"][k], g["p_o"][k], z_o[k], w_t[k])
        r = ref.solve(g["contacts"][k], g["p_o"][k], g["p_o"][k], z_o[k], w_t[k])
        assert a.status == r.status
        counts[a.status] += 1
        assert a.d == pytest.approx(r.d, abs=1e-7)
        assert (a.d >= 0) == (a.status == "optimal")
        np.testing.assert_allclose(G[k] @ a.f, w_t[k], atol=1e-9)           # eq. 19
        wr = rich.reaction_wrench(xi[k], g["p_o"][k], g["p_r"][k], x_o[k])
        np.testing.assert_allclose(G[k] @ a.f + wr, w_d[k], atol=1e-9)      # eq. 2
        assert np.all(A[k] @ B[k] @ a.f - Wd * a.d - P[k] >= -1e-9)        # eq. 21
        M, b, _ = lp.build(g["contacts"][k], g["p_o"][k], g["p_o"][k], z_o[k], w_t[k])
        if _optimal_face_width(M, b, Wd, a.d) < 1e-7:     # unique optimum: same forces
            n_unique += 1
            np.testing.assert_allclose(a.f, r.f, atol=1e-5)
    assert counts["optimal"] > 20 and counts["relaxed"] > 20
    assert n_unique > 20


def test_lp_null_space_and_particular_solution():
    g, x_o, z_o, w_d, w_t, xi = _lp_steps(21, 30)
    lp = rich.ForceLP(MU, CMAX)
    G = rich.grasp_matrix(g["contacts"], g["p_o"])
    for k in range(30):
        M, b, X = lp.build(g["contacts"][k], g["p_o"][k], g["p_o"][k], z_o[k], w_t[k])
        N = X[:, :, :3].reshape(9, 3)
        f0 = X[:, :, 3].reshape(9)
        np.testing.assert_allclose(G[k] @ N, 0, atol=1e-12)
        np.testing.assert_allclose(N.T @ N, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(f0, np.linalg.pinv(G[k]) @ w_t[k], atol=1e-9)
        A, B, P = rich.friction_matrices(g["contacts"][k], g["p_o"][k], z_o[k], MU, CMAX)
        np.testing.assert_allclose(M, A @ B @ N, atol=1e-12)
        np.testing.assert_allclose(b, P - A @ B @ f0, atol=1e-9)


def test_lp_fallback_rows_never_raise():
    """Rows whose weight-0 constraints (c_r ≥ 0) contradict: 'fallback', finite, and equal
    to an independent HiGHS solve of the fallback LP."""
    lp = rich.ForceLP(MU, CMAX)
    rng = np.random.default_rng(3)
    M = rng.normal(size=(18, 3))
    b = rng.normal(size=18) - 1.0
    M[0], b[0] = [1.0, 0, 0], 1.0        # λ1 ≥ 1     (row 0: weight 0)
    M[6], b[6] = [-1.0, 0, 0], 1.0       # −λ1 ≥ 1    (row 6: weight 0)
    x, status = lp.solve_rows(M, b)
    assert status == "fallback" and np.all(np.isfinite(x)) and x[3] < 0
    Wfb = rich.lp_weights(MU, fallback=True)
    r = linprog([0, 0, 0, -1], A_ub=-np.hstack([M, -Wfb[:, None]]), b_ub=-b,
                bounds=[(None, None)] * 4, method="highs")
    assert x[3] == pytest.approx(-r.fun, abs=1e-9)


def test_lp_degenerate_contacts_clear_error():
    lp = rich.ForceLP(MU, CMAX)
    c = np.array([[RADIUS, 0, -0.01], [RADIUS, 0, 0.0], [RADIUS, 0, 0.01]])   # collinear
    with pytest.raises(ValueError, match="collinear"):
        lp.solve(c, np.zeros(3), np.zeros(3), [0, 0, 1.0], np.ones(6))


def test_lp_deterministic():
    g, x_o, z_o, w_d, w_t, xi = _lp_steps(22, 40)
    runs = []
    for _ in range(2):
        lp = rich.ForceLP(MU, CMAX)
        runs.append([lp.solve(g["contacts"][k], g["p_o"][k], g["p_o"][k], z_o[k], w_t[k]).f
                     for k in range(40)])
    np.testing.assert_array_equal(np.array(runs[0]), np.array(runs[1]))


def test_joint_torques_from_lp_forces():
    g, x_o, z_o, w_d, w_t, xi = _lp_steps(23, 1)
    res = rich.ForceLP(MU, CMAX).solve(g["contacts"][0], g["p_o"][0], g["p_o"][0], z_o[0],
                                       w_t[0])
    J = [np.random.default_rng(i).normal(size=(3, 4)) for i in range(3)]
    tau = rich.joint_torques(J, res.f)
    np.testing.assert_allclose(tau, np.concatenate([J[i].T @ res.f[3 * i:3 * i + 3]
                                                    for i in range(3)]))
