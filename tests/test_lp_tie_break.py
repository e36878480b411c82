"""The per-step LP's tie-break (``sim.lp_tie_break: least_norm``, docs/conventions.md): where the
margin LP's optimum is a face, the force is the least-norm one within delta of the optimal margin.

Checked against solvers we did not write: the projection (Goldfarb–Idnani in ``native/lp.c`` and
its Python mirror) against DAQP's QP and Clarabel; the whole step (LP then tie-break) against
HiGHS (scipy) for d* and Clarabel, formulated directly in the forces (no null space); and the
point of the tie-break: rounding-level changes of the rows no longer move the force."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from rich_ocp.core import codegen, rich
from rich_ocp.sim import lp as LP
from rich_ocp.sim.actuation import NATIVE_DIR

from tests.test_sim_lp import _problems, random_contacts

MU, C_MAX, DELTA = 1.0, 10.0, 1e-6
W = rich.lp_weights(MU)
W_FB = rich.lp_weights(MU, True)


@pytest.fixture(scope="module")
def clib():
    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    so = codegen.build_shared("rich_lp_test", {n: (NATIVE_DIR / n).read_text() for n in ("lp.c", "lp.h")})
    lib = ctypes.CDLL(str(so))
    dp = ctypes.POINTER(ctypes.c_double)
    lib.rich_project3.argtypes = [ctypes.c_int, dp, dp, dp]
    lib.rich_lp4.argtypes = [ctypes.c_int, dp, dp, dp, dp]
    lib.rich_lp_tie_break.argtypes = [ctypes.c_int, dp, dp, dp, ctypes.c_double, dp, ctypes.c_double, dp]

    def arr(a):
        return np.ascontiguousarray(a, float)

    class C:
        @staticmethod
        def project3(A, c):
            A, c, z = arr(A), arr(c), np.zeros(3)
            st = lib.rich_project3(len(c), A.ctypes.data_as(dp), c.ctypes.data_as(dp), z.ctypes.data_as(dp))
            return st, z

        @staticmethod
        def step(M, Wd, b):
            """LP then tie-break, as step.c's force_lp does for the margin objective."""
            M, Wd, b, x = arr(M), arr(Wd), arr(b), np.zeros(4)
            st = lib.rich_lp4(len(b), M.ctypes.data_as(dp), Wd.ctypes.data_as(dp), b.ctypes.data_as(dp),
                              x.ctypes.data_as(dp))
            assert st == LP.OPTIMAL
            st = lib.rich_lp_tie_break(len(b), M.ctypes.data_as(dp), Wd.ctypes.data_as(dp), b.ctypes.data_as(dp),
                                       float(x[3] - DELTA), None, 0.0, x.ctypes.data_as(dp))
            return st, x

    return C


def _random_polytopes(n, seed=5):
    """Feasible polyhedra {z : A z >= c} in R³ (a known interior point), origin usually outside."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        m = int(rng.integers(4, 20))
        A = rng.normal(size=(m, 3))
        z0 = rng.normal(size=3) * rng.choice([0.1, 1.0, 5.0])
        c = A @ z0 - rng.exponential(0.5, size=m) * rng.choice([1e-6, 1e-3, 1.0])
        out.append((A, c))
    return out


def _daqp_projection(A, c):
    import daqp

    m = daqp.Model()
    m.setup(np.eye(3), np.zeros(3), np.ascontiguousarray(A, float), np.full(len(c), 1e30), np.asarray(c, float),
            np.zeros(len(c), dtype=np.int32))
    m.settings = {"primal_tol": 1e-12}        # DAQP's default (1e-6) leaves rows violated by that much
    x, _, flag, _ = m.solve()
    assert flag == 1
    return np.array(x)


def _kkt_residual(A, c, z):
    """Optimality certificate of the projection: z = Σ_active u_k a_k with u ≥ 0 (NNLS over the
    rows active at z); returns the stationarity residual."""
    from scipy.optimize import nnls

    act = np.flatnonzero(A @ z - c <= 1e-9 * max(1.0, np.abs(c).max()))
    if act.size == 0:
        return float(np.linalg.norm(z))
    _, res = nnls(A[act].T, z)
    return float(res)


def test_projection_is_the_least_norm_point_and_c_equals_python(clib):
    """On random polyhedra (thin ones too: slack 1e-6): C and Python return the same bits, the point
    is feasible, satisfies the KKT conditions, and agrees with DAQP's QP to 1e-9."""
    for A, c in _random_polytopes(150):
        st_c, z_c = clib.project3(A, c)
        st_p, z_p = LP.project3(A, c)
        assert st_c == st_p == LP.OPTIMAL
        np.testing.assert_array_equal(z_c, z_p)
        assert np.min(A @ z_p - c) >= -1e-9 * max(1.0, np.abs(c).max())
        assert _kkt_residual(A, c, z_p) < 1e-9 * max(1.0, np.linalg.norm(z_p))
        np.testing.assert_allclose(z_p, _daqp_projection(A, c), atol=1e-9 * max(1.0, np.linalg.norm(z_p)))


def test_projection_detects_an_empty_set():
    A = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0]])
    c = np.array([1.0, -0.5, 0.0])      # x >= 1 and x <= 0.5
    assert LP.project3(A, c)[0] == LP.INFEASIBLE


def test_tie_break_matches_daqp_and_keeps_the_margin(clib):
    """The force LP's rows of random contact geometries and loads: the simulation's tie-break (C
    and Python, bit for bit) and DAQP's LP + QP (``sim.lp: direct``) give the same λ to 1e-7; the
    margin stays within delta of the optimum."""
    F = rich.ForceLP(MU, C_MAX, tie_delta=DELTA)
    n_moved = n_daqp_empty = 0
    for M, b in _problems(400):
        for Wd in (W, W_FB):
            st_lp, x_lp = LP.lp4(M, Wd, b)
            if st_lp != LP.OPTIMAL:
                continue
            st_c, x_c = clib.step(M, Wd, b)
            st_p, x_p = LP.tie_break(M, Wd, b, float(x_lp[3]) - DELTA, x_lp)
            assert st_c == st_p == LP.OPTIMAL
            np.testing.assert_array_equal(x_c, x_p)
            tol = 1e-9 * max(1.0, np.abs(b).max())        # the rows are checked to this (rich_lp_tie_break)
            assert x_lp[3] - DELTA - tol <= x_p[3] <= x_lp[3] + 1e-12
            x_lp_daqp = F._lp(M, b, Wd)                  # DAQP's LP: the same optimal margin
            assert abs(x_lp_daqp[3] - x_lp[3]) <= 1e-9 * max(1.0, abs(x_lp[3]))
            x_d = F.tie_break(M, b, Wd, float(x_lp[3]) - DELTA)   # DAQP's QP on the same rows
            if x_d is None:
                # DAQP (primal_tol 1e-12) calls a few thin sets empty, all on loads far outside
                # the friction cones (d* < -10 N, three nearly dependent rows active); the point
                # found here holds every row (checked above)
                assert x_lp[3] < -10.0
                n_daqp_empty += 1
                continue
            np.testing.assert_allclose(x_p[:3], x_d[:3], atol=1e-7)
            n_moved += np.linalg.norm(x_p[:3] - x_lp[:3]) > 1e-3
    assert n_moved > 0          # some of these LPs have a face of optima: the rule decided there
    assert n_daqp_empty <= 5


def _force_space_reference(C, p_o, z, w_t, delta):
    """Independent re-computation in the forces: HiGHS (scipy) for max d s.t. G f = w̃,
    A B f − W d ≥ P; then Clarabel for the least-norm f with d ≥ d* − delta."""
    import cvxpy as cp
    from scipy.optimize import linprog

    G = rich.grasp_matrix(C, p_o)
    A, B, P = rich.friction_matrices(C, p_o, z, MU, C_MAX)
    AB = A @ B
    r = linprog(np.r_[np.zeros(9), -1.0], A_ub=-np.hstack([AB, -W[:, None]]), b_ub=-P,
                A_eq=np.hstack([G, np.zeros((6, 1))]), b_eq=w_t, bounds=[(None, None)] * 10, method="highs")
    assert r.status == 0
    d_star = -r.fun
    f = cp.Variable(9)
    cp.Problem(cp.Minimize(cp.sum_squares(f)), [G @ f == w_t, AB @ f - W * (d_star - delta) >= P]).solve(
        solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    return np.array(f.value), d_star


def test_forces_agree_with_an_independent_force_space_solution():
    """ForceLP (rows built in closed form, DAQP) with the tie-break against HiGHS + Clarabel in
    the forces: the same fingertip forces to 1e-6 N on problems whose LP optimum is a face."""
    rng = np.random.default_rng(11)
    F = rich.ForceLP(MU, C_MAX, tie_delta=DELTA)
    F_vertex = rich.ForceLP(MU, C_MAX)
    checked = 0
    while checked < 40:
        z, p_o, C = random_contacts(rng)
        w = rng.normal(size=6) * np.array([1, 1, 1, 0.05, 0.05, 0.05])
        try:
            res = F.solve(C, p_o, p_o, z, w)
        except ValueError:
            continue
        if res.status != "optimal":
            continue
        f_ref, d_star = _force_space_reference(C, p_o, z, w, DELTA)
        np.testing.assert_allclose(res.f, f_ref, atol=1e-6)
        assert abs(res.d - d_star) <= DELTA + 1e-9
        # the vertex the LP solver returns is optimal too, and may differ
        assert abs(F_vertex.solve(C, p_o, p_o, z, w).d - d_star) < 1e-7
        checked += 1


def test_rounding_level_changes_do_not_move_the_force():
    """The point of the rule: rows changed at 1e-12 (relative) give forces within 1e-6 N of each
    other, where the LP's own vertex jumps across its face."""
    rng = np.random.default_rng(2)
    worst_tie, worst_vertex = 0.0, 0.0
    for M, b in _problems(300):
        st, x = LP.lp4(M, W, b)
        if st != LP.OPTIMAL:
            continue
        M2 = M * (1 + 1e-12 * rng.standard_normal(M.shape))
        b2 = b * (1 + 1e-12 * rng.standard_normal(b.shape))
        st2, x2 = LP.lp4(M2, W, b2)
        assert st2 == LP.OPTIMAL
        t1 = LP.tie_break(M, W, b, x[3] - DELTA, x)[1]
        t2 = LP.tie_break(M2, W, b2, x2[3] - DELTA, x2)[1]
        worst_tie = max(worst_tie, float(np.abs(t1[:3] - t2[:3]).max()))
        worst_vertex = max(worst_vertex, float(np.abs(x[:3] - x2[:3]).max()))
    # measured: 2e-7 (on the worst-conditioned vertex of these random loads) against 3e3 for the
    # vertex the simplex returns; the bound is the force tolerance of the rounding-stability test
    assert worst_tie < 1e-6, worst_tie
    assert worst_vertex > 1e-3, worst_vertex


def test_solve_with_fallback_second_stage_and_off():
    """``margin_then_min_force``: the tie-break keeps the second LP's total normal force within delta
    and its margin floor; ``lp_tie_break: none`` (tie_delta None) returns the LP's own vertex."""
    for M, b in _problems(150):
        x0, c0 = LP.solve_with_fallback(M, b, W, W_FB)
        x1, c1 = LP.solve_with_fallback(M, b, W, W_FB, tie_delta=DELTA)
        assert c0 == c1
        if c0 in (0, 1):
            assert x0[3] - DELTA - 1e-9 * max(1.0, np.abs(b).max()) <= x1[3] <= x0[3] + 1e-12
        st, xa = LP.lp4(M, W, b)
        if st != LP.OPTIMAL:
            continue
        eps = 0.5
        x2, c2 = LP.solve_with_fallback(M, b, W, W_FB, min_force_eps=eps, tie_delta=DELTA)
        st3, x3 = LP.min_force(M, W, b, xa, eps)
        if st3 != LP.OPTIMAL:
            continue
        g = LP.normal_force_gradient(M)
        assert g @ x2[:3] <= g @ x3[:3] + DELTA + 1e-9
        assert x2[3] >= xa[3] - eps * abs(xa[3]) - 1e-9


# ----------------------------------------------------------------------------- in the simulation
@pytest.fixture(scope="module")
def norich_runs(quick_reg):
    """Quick object-mode triangles without RICH (where the LP's optimum is a face): the compiled
    simplex, DAQP (``sim.lp: direct``) and the old rule (``lp_tie_break: none``)."""
    from rich_ocp import config as Cf
    from rich_ocp import sim
    from tests.conftest import QUICK, quick_inputs

    cfg = Cf.load_config(QUICK)
    inp = quick_inputs(cfg, quick_reg)
    out = {}
    for name, over in (("simplex", {}), ("direct", {"sim.lp": "direct"}), ("none", {"sim.lp_tie_break": "none"})):
        c = Cf.load_config(QUICK, [f"{k}={v}" for k, v in over.items()])
        r = sim.simulate(inp, c, mode="object", rich=False)
        assert r.summary["status"] == "ok", r.summary["failure_reason"]
        out[name] = r.rows
    return out, cfg


FORCES = [f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"]


def test_simulation_paths_give_the_same_forces(norich_runs):
    """The compiled simplex and DAQP give the same fingertip forces to 1e-6 N on every step, and no
    step's tie-break failed; without the tie-break the same run's forces sit elsewhere on the face."""
    runs, _ = norich_runs
    a, b = runs["simplex"], runs["direct"]
    assert len(a) == len(b) > 500
    assert not (a["lp_status"] == "tie_break_failed").any() and not (b["lp_status"] == "tie_break_failed").any()
    diff = np.abs(a[FORCES].to_numpy() - b[FORCES].to_numpy()).max()
    assert diff <= 1e-6, diff
    moved = np.abs(a[FORCES].to_numpy() - runs["none"][FORCES].to_numpy()).max()
    assert moved > 1e-2, moved


def test_logged_forces_match_an_independent_solution_on_every_step(norich_runs):
    """Every logged step re-solved from its row alone (contacts, COM, tip, w_d), in the forces, by
    HiGHS (scipy, d*) and Clarabel (the least-norm force): the compiled path's forces to 1e-6 N."""
    runs, _ = norich_runs
    df = runs["simplex"]
    worst = 0.0
    for k in range(len(df)):
        row = df.iloc[k]
        if row["lp_status"] != "optimal":
            continue
        P = row[[f"p{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy(float).reshape(3, 3)
        com = row[["com_x", "com_y", "com_z"]].to_numpy(float)
        tip = row[["tip_x", "tip_y", "tip_z"]].to_numpy(float)
        wd = row[[f"wd{i}" for i in range(6)]].to_numpy(float)
        z = (com - tip) / np.linalg.norm(com - tip)
        f_ref, _ = _force_space_reference(P, com, z, wd, DELTA)
        worst = max(worst, float(np.abs(row[FORCES].to_numpy(float) - f_ref).max()))
    assert worst <= 1e-6, worst
