"""The OCP declared once (rich_ocp/ocp/declaration.py): a cost term added in one place reaches
collocation and multiple shooting, over the full horizon and the receding window, by the
amount an independent quadrature of the dense trajectory gives; the boundary rows and the
parameter layouts are the declared ones; the shooting window solves like the collocation
window."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import QUICK

W_EXTRA = 2.0      # the added term's weight (any positive number)


def _problem(quick_reg, quick_grasp, over=()):
    from rich_ocp import config as C
    from rich_ocp.ocp.problem import build_problem
    from rich_ocp.sim.inputs import initial_grasp, make_plan

    cfg = C.load_config(QUICK, list(over))
    plan = make_plan(cfg, quick_reg, "triangle")
    gr = initial_grasp(quick_reg, quick_grasp)
    return build_problem(cfg, quick_reg, plan, gr.contacts, gr.q)


def _transcription(pb, horizon: str, t0: float = 0.4):
    from rich_ocp.ocp.mpc import PostureReference, make_window
    from rich_ocp.ocp.transcription import make_transcription

    if horizon == "full":
        return make_transcription(pb)
    mc = pb.oc.mpc
    h = float(mc.horizon_s) / int(mc.knots)
    win = make_window(pb, PostureReference(pb, h), int(mc.knots), h)
    win.set_start(t0)
    return win


def _guess(pb, tr):
    from rich_ocp.ocp import guess as G

    Zn, _ = G.z_guess(pb, tr.nodes, None, "no LP run in the tests")
    sol = tr.guess(Zn)
    if tr.kind == "collocation":
        # the guess's algebraic joints onto the sticking equations (the IK guess is within 1e-5 m)
        sol.Qa = tr.dense(sol, tr.t_nodes.reshape(-1)).q[:, tr.ja].reshape(sol.Qa.shape)
    return sol


def _objective(tr, sol) -> float:
    """``Σ_k l_k`` through the stage functions (no NLP assembly)."""
    w, p = tr.pack(sol), tr.stage_params()
    J, iw, ip = 0.0, 0, 0
    for g in tr.groups():
        for _ in range(g.count):
            x, u, pk = w[iw:iw + g.nx], w[iw + g.nx:iw + g.nx + g.nu], p[ip:ip + g.np]
            J += float(g.fun(x, u, pk)[2])
            iw, ip = iw + g.nx + g.nu, ip + g.np
    assert iw == len(w) and ip == len(p)
    return J


def _quadrature_of_dq2(tr, sol) -> float:
    """``∫ ‖q̇‖²`` by the transcription's own quadrature, from its dense trajectory (an
    independent evaluation: numpy kinematics for collocation, the RK4 states for shooting):
    collocation at the nodes with the weights ``h b_j``, shooting by the trapezoid rule on
    its RK4 substep grid."""
    if tr.kind == "collocation":
        dq = tr.dense(sol, tr.t_nodes.reshape(-1)).dq.reshape(tr.N, tr.d, -1)
        return float(np.einsum("j,kj->", tr.h * tr.sch.b, np.sum(dq * dq, axis=2)))
    M = tr.M
    s = np.arange(M + 1) / M
    wts = np.full(M + 1, tr.h / M)
    wts[[0, M]] *= 0.5
    total = 0.0
    for k in range(tr.N):
        # the substep grid of interval k: inside the interval (s = 1 is the next interval's start)
        t = tr.t[k] + tr.h * np.minimum(s, 1 - 1e-12)
        dq = tr.dense(sol, t).dq
        total += float(wts @ np.sum(dq * dq, axis=1))
    return total


@pytest.mark.parametrize("horizon", ["full", "window"])
@pytest.mark.parametrize("kind", ["collocation", "multiple_shooting"])
def test_a_new_cost_term_reaches_every_transcription(kind, horizon, quick_reg, quick_grasp):
    """One entry added to the problem's cost terms changes the objective of collocation and of
    shooting, full horizon and window, by ``W ∫ ‖q̇‖²`` of each one's quadrature (relative 1e-6:
    the dense trajectory re-solves the sticking equations to 1e-14 m, shooting's RK4 states are
    interpolated at the substep ends)."""
    from rich_ocp.ocp.declaration import COST_TERMS, Term

    pb = _problem(quick_reg, quick_grasp, [f"ocp.transcription={kind}"])
    tr = _transcription(pb, horizon)
    sol = _guess(pb, tr)
    J0 = _objective(tr, sol)
    quad = _quadrature_of_dq2(tr, sol)
    assert quad > 0
    pb.cost_terms = COST_TERMS + (Term("extra_velocity", W_EXTRA, lambda ca, v: v.dq),)
    tr1 = _transcription(pb, horizon)
    assert tr1.kind == tr.kind
    J1 = _objective(tr1, sol)
    expected = tr.cost_scale * W_EXTRA * quad
    assert J1 - J0 == pytest.approx(expected, rel=1e-6), (J0, J1, expected)


@pytest.mark.parametrize("kind", ["collocation", "multiple_shooting"])
def test_boundary_rows_are_the_declared_ones(kind, quick_reg, quick_grasp):
    """The first stage starts with the declared start rows (rest for the full horizon, the
    given state for the window), the last stage and the terminal end with the declared rest
    rows (none in the window)."""
    from rich_ocp.ocp.declaration import boundary_rows

    pb = _problem(quick_reg, quick_grasp, [f"ocp.transcription={kind}"])
    for horizon, when, end in (("full", "rest", True), ("window", "state", False)):
        tr = _transcription(pb, horizon)
        _, _, groups = tr.bounds_g()
        first = [g[0] for g in groups if g[1] == 0 and g[0] != "gap"]
        start = [b.name for b in boundary_rows("start", when)]
        assert first[:len(start)] == start, (horizon, first)
        last = [g[0] for g in groups if g[1] == tr.N - 1]
        term = [g[0] for g in groups if g[1] == tr.N]
        want_end = [b.name for b in boundary_rows("end", "rest")] if end else []
        want_term = [b.name for b in boundary_rows("terminal", "rest")] if end else []
        assert last[len(last) - len(want_end):] == want_end and term == want_term, (horizon, last, term)
        assert sum(g[3] - g[2] for g in groups) == len(tr.bounds_g()[0])


def test_parameter_layouts_read_back_the_pen_states(quick_reg, quick_grasp):
    """The node and RK4 layouts pack the pen's states and read them back by name through
    CasADi (matrices column-major): the numbers the stage functions see are the pen's."""
    import casadi as ca

    from rich_ocp.ocp import declaration as D

    pb = _problem(quick_reg, quick_grasp)
    tr = _transcription(pb, "full")
    st = tr.nodes
    n = 4
    P = tr._node_params(st, slice(0, n), qref=tr.Q_nodes.reshape(-1, 12)[:n])
    assert P.shape == (n, D.NODE.size)
    for i in range(n):
        v = D.NODE.view(ca, ca.DM(P[i]))
        for name in ("C", "Cd", "Cdd", "S", "ER", "ETH", "EZ"):
            assert np.array_equal(np.asarray(v[name]).ravel(), getattr(st, name)[i].reshape(-1)), name
        assert np.array_equal(np.asarray(v["B"]), st.B[i])
        assert np.array_equal(np.asarray(v["f0"]).ravel(), st.f0[i])
        assert float(v["up"]) == float(not st.down[i])
    lay = tr.stage_layout(first=True)
    assert lay.size == D.HEAD.size + tr.d * D.NODE.size + len(tr._first_params())
    assert len(tr.stage_params()) == tr.N * (D.HEAD.size + tr.d * D.NODE.size) + len(tr._first_params())
    R = D.RK.pack(n, C=st.C[:n], Cd=st.Cd[:n], Cdd=st.Cdd[:n], f0=st.f0[:n], B=st.B[:n])
    v = D.RK.view(ca, ca.DM(R[2]))
    assert np.array_equal(np.asarray(v["B"]), st.B[2]) and np.array_equal(np.asarray(v["Cdd"]).ravel(),
                                                                            st.Cdd[2].reshape(-1))


def test_the_shooting_window_solves_like_the_collocation_window(quick_reg, quick_grasp):
    """The receding window in both transcriptions from the rest start (the same state for
    both): both solve, objectives within 5 % (the full horizons agree within 5 % at N = 10,
    tests/test_ocp.py), joints at the window's knots within 5 mrad."""
    from rich_ocp.ocp.dense import dense_trajectory
    from rich_ocp.ocp.mpc import cold_z_guess
    from rich_ocp.ocp.solver import solve

    out = {}
    for kind in ("collocation", "multiple_shooting"):
        pb = _problem(quick_reg, quick_grasp, [f"ocp.transcription={kind}"])
        win = _transcription(pb, "window", t0=0.0)
        win.x0 = win.state_of(pb.q_start, np.zeros(12))
        sol0 = win.guess(cold_z_guess(pb)(win))
        r = solve(win, win.build(compile=False), sol0, solver="ipopt")
        assert r.success, (kind, r.status)
        out[kind] = (r.objective, dense_trajectory(win, r.sol, t=win.t).q)
    (Jc, qc), (Js, qs) = out["collocation"], out["multiple_shooting"]
    assert abs(Js - Jc) / Jc <= 0.05, (Jc, Js)
    assert np.abs(qc - qs).max() <= 5e-3
