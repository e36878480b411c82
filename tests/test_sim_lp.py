"""The simulation's per-step LP (rich_ocp/sim/lp.py and native/lp.c): the compiled simplex and
its Python mirror agree exactly, and both agree with HiGHS (scipy) — an LP solver we did not
write — on the optimal margin, on random contact geometries and loads of the project's sizes."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from rich_ocp.core import codegen, rich
from rich_ocp.sim import lp as LP
from rich_ocp.sim.actuation import NATIVE_DIR

MU, C_MAX = 1.0, 10.0


def random_contacts(rng):
    """A random pen axis ``z``, COM ``p_o`` and three contact points ``C`` on a 5 mm pen."""
    z = rng.normal(size=3)
    z /= np.linalg.norm(z)
    p_o = rng.normal(size=3) * 0.01
    e1 = np.cross(z, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(z, e1)
    th, s = rng.uniform(0, 2 * np.pi, 3), rng.uniform(-0.02, 0.02, 3)
    C = p_o + s[:, None] * z + 0.005 * (np.cos(th)[:, None] * e1 + np.sin(th)[:, None] * e2)
    return z, p_o, C


def _problems(n, seed=3, scales=(0.1, 1.0, 5.0)):
    rng = np.random.default_rng(seed)
    F = rich.ForceLP(MU, C_MAX)
    out = []
    while len(out) < n:
        z, p_o, C = random_contacts(rng)
        w = rng.normal(size=6) * np.array([1, 1, 1, 0.05, 0.05, 0.05]) * rng.choice(scales)
        try:
            M, b, _ = F.build(C, p_o, p_o, z, w)
        except ValueError:
            continue
        out.append((M, b))
    return out


@pytest.fixture(scope="module")
def clib():
    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    so = codegen.build_shared("rich_lp_test", {n: (NATIVE_DIR / n).read_text() for n in ("lp.c", "lp.h")})
    lib = ctypes.CDLL(str(so))
    dp = ctypes.POINTER(ctypes.c_double)
    lib.rich_lp4.argtypes = [ctypes.c_int, dp, dp, dp, dp]

    def solve(M, W, b):
        M, W, b = (np.ascontiguousarray(a, float) for a in (M, W, b))
        x = np.zeros(4)
        st = lib.rich_lp4(len(b), M.ctypes.data_as(dp), W.ctypes.data_as(dp), b.ctypes.data_as(dp),
                          x.ctypes.data_as(dp))
        return st, x

    return solve


def _highs(M, W, b):
    from scipy.optimize import linprog

    A = np.hstack([M, -W[:, None]])
    r = linprog(np.array([0, 0, 0, -1.0]), A_ub=-A, b_ub=-b, bounds=[(None, None)] * 4, method="highs")
    return r


def test_compiled_and_python_simplex_agree_exactly(clib):
    W, Wfb = rich.lp_weights(MU), rich.lp_weights(MU, True)
    for M, b in _problems(400):
        for w in (W, Wfb):
            st_c, x_c = clib(M, w, b)
            st_p, x_p = LP.lp4(M, w, b)
            assert st_c == st_p
            if st_c == LP.OPTIMAL:
                np.testing.assert_array_equal(x_c, x_p)


def test_simplex_matches_highs_and_is_feasible():
    """Optimal margin equal to HiGHS's (its tolerance, 1e-7) on 1,500 LPs; the simplex's point
    satisfies every row to round-off and fails on none of them."""
    W, Wfb = rich.lp_weights(MU), rich.lp_weights(MU, True)
    n_fallback = 0
    for M, b in _problems(1500, seed=7):
        x, code = LP.solve_with_fallback(M, b, W, Wfb)
        assert code in (0, 1, 2), code
        w = Wfb if code == 2 else W
        n_fallback += code == 2
        A = np.hstack([M, -w[:, None]])
        assert np.max(b - A @ x) <= 1e-9 * max(1.0, np.abs(b).max())
        r = _highs(M, w, b)
        assert r.status == 0
        assert x[3] == pytest.approx(r.x[3], abs=1e-7 * max(1.0, abs(r.x[3])))
        if code == 2:            # the weighted LP is really infeasible
            assert _highs(M, W, b).status == 2
        assert (code == 0) == (x[3] >= 0)
    assert n_fallback < 1500


def test_infeasible_weighted_lp_takes_the_fallback():
    """The rows ``c_r,i >= 0`` have weight 0: when they cannot hold together the weighted LP is
    infeasible (reported, not crashed on), and the fallback LP (every row weighted) is solved."""
    M, b = _problems(1, seed=11)[0]
    M, b = M.copy(), b.copy()
    M[0::6] = 0.0
    b[0::6] = 1.0                       # 0 >= 1 on the weight-0 rows: impossible
    W, Wfb = rich.lp_weights(MU), rich.lp_weights(MU, True)
    assert LP.lp4(M, W, b)[0] == LP.INFEASIBLE
    assert _highs(M, W, b).status == 2
    x, code = LP.solve_with_fallback(M, b, W, Wfb)
    assert code == 2 and x[3] <= -1.0 + 1e-12
    assert x[3] == pytest.approx(_highs(M, Wfb, b).x[3], abs=1e-7)
