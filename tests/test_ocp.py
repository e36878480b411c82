"""Trajectory optimisation (rich_ocp/ocp/) at quick sizes: the solve and its verification
against independent re-computations (pen Newton–Euler from rich_ocp.model.wrench / rich, friction,
sticking by numpy forward kinematics, the finger dynamics of HandKinematics' Lagrangian, a
fine re-integration in MuJoCo), the exact assembled derivatives, collocation against
multiple shooting, IPOPT against FATROP, the rest conditions, an infeasible request through
the CLI, and the figure data."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import QUICK

REF = Path(__file__).parent / "reference"
UPDATE = os.environ.get("RICH_OCP_UPDATE_REFERENCE") == "1"


@pytest.fixture(scope="module")
def cfg():
    from rich_ocp import config as C

    return C.load_config(QUICK)


def _setup(cfg, reg, grasp, N=None):
    from rich_ocp.ocp import guess as G
    from rich_ocp.ocp.problem import build_problem
    from rich_ocp.ocp.transcription import make_transcription
    from rich_ocp.sim.inputs import initial_grasp, make_plan

    plan = make_plan(cfg, reg, "triangle")
    gr = initial_grasp(reg, grasp)
    pb = build_problem(cfg, reg, plan, gr.contacts, gr.q)
    tr = make_transcription(pb, N)
    Zn, _ = G.z_guess(pb, tr.nodes, None, "no LP run in the tests")
    return pb, tr, tr.guess(Zn)


@pytest.fixture(scope="module")
def setup(cfg, quick_reg, quick_grasp):
    pb, tr, sol0 = _setup(cfg, quick_reg, quick_grasp)
    nlp = tr.build()
    return pb, tr, nlp, sol0


@pytest.fixture(scope="module")
def solved(setup):
    from rich_ocp.ocp.solver import solve

    pb, tr, nlp, sol0 = setup
    return solve(tr, nlp, sol0, solver="ipopt")


@pytest.fixture(scope="module")
def traj(setup, solved):
    from rich_ocp.ocp.dense import dense_trajectory

    return dense_trajectory(setup[1], solved.sol)          # at the control period


def test_solves_with_the_rows_satisfied(setup, solved):
    from rich_ocp.ocp.verify import residuals

    pb, tr, nlp, _ = setup
    assert solved.status == "Solve_Succeeded" and solved.success, solved.status
    assert nlp.compiled or os.environ.get("RICH_OCP_NO_COMPILE")
    v = residuals(tr, solved.w, solved.g)
    assert v["max_violation"] <= 1e-8, v
    assert v["max_abs_gap"] <= 1e-10 and v["max_abs_sticking_nodes_m"] <= 1e-10, v
    assert v["min_torque_margin_Nm"] >= -1e-9 and v["min_c_r_margin_N"] >= -1e-9, v


def test_pen_newton_euler_on_the_dense_grid(setup, traj, cfg, quick_reg):
    """Independent numpy check of eqs. 1-4 at the dense samples: G_f f + G_r(-xi x_o) +
    G_e f_e = w_obj from the numpy PoseMap, rich.grasp_matrix and wrench.paper_friction /
    object_wrench (the transcription never writes these equations: its forces satisfy them
    by construction, f = f0 + B z)."""
    from rich_ocp.core import rich as R_
    from rich_ocp.model import wrench as W
    from rich_ocp.ocp.verify import dense_checks

    pb = setup[0]
    pm = W.PoseMap(W.PenModel.from_registration(quick_reg), W.Pivot.from_registration(quick_reg, "point"))
    n = np.array(quick_reg.paper_normal, float)
    n /= np.linalg.norm(n)
    g = -cfg.paper.gravity * n
    p_r = np.array(quick_reg.p_r, float)
    Ib = np.asarray(pm.pen.inertia)
    worst = 0.0
    for k in range(0, len(traj), 25):
        mo = pm(traj.tip_p[k], traj.tip_v[k], traj.tip_a[k])
        Iw = (mo.R * Ib) @ mo.R.T
        w_obj = W.object_wrench(pm.pen.mass, Iw, mo.a_o, mo.omega, mo.alpha, g)
        contacts = mo.p_o + pb.c_body @ mo.R.T
        assert np.abs(contacts - traj.contacts[k]).max() <= 1e-12
        x_o = R_.object_frame(mo.z, mo.p_o, p_r)[0]
        f_e = W.paper_friction(traj.tip_v[k], bool(traj.pen_down[k]), n, traj.fn[k], cfg.paper.c0, cfg.paper.cv,
                               cfg.paper.eps_v)
        w = (R_.grasp_matrix(contacts, mo.p_o) @ traj.f[k] + R_.reaction_wrench(traj.xi[k], mo.p_o, p_r, x_o)
             + R_.tip_grasp_matrix(traj.tip_p[k], mo.p_o) @ f_e)
        worst = max(worst, float(np.abs(w - w_obj).max()))
    assert worst <= 1e-9, worst
    chk = dense_checks(setup[1], traj)
    assert chk["max_abs_newton_euler_force_N"] <= 1e-9 and chk["max_abs_newton_euler_moment_Nm"] <= 1e-9, chk


def test_sticking_friction_and_torques_by_numpy(setup, solved, traj, cfg, quick_reg):
    """Sticking by numpy forward kinematics (the contacts' material points on the distal links
    against the pen-fixed points) at every dense sample; the pyramid at the nodes (where the
    transcription imposes it) in the frames of rich.contact_frames with the design
    coefficient; torque limits everywhere."""
    from rich_ocp.core import rich as R_
    from rich_ocp.model import wrench as W
    from rich_ocp.model.hand import fk_point_batch
    from rich_ocp.ocp.dense import dense_trajectory

    pb, tr = setup[0], setup[1]
    for i, f in enumerate(pb.fingers):
        c = fk_point_batch(pb.desc.finger(f), traj.q[:, 4 * i:4 * i + 4], pb.p_local[i])
        assert np.linalg.norm(c - traj.contacts[:, i], axis=1).max() <= 1e-9
    assert np.abs(traj.tau).max() <= pb.tau_max + 1e-12
    nodes = dense_trajectory(tr, solved.sol, t=tr.t_nodes.reshape(-1))
    pm = W.PoseMap(W.PenModel.from_registration(quick_reg), W.Pivot.from_registration(quick_reg, "point"))
    mu = cfg.friction.mu * cfg.ocp.mu_scale
    for k in range(len(nodes)):
        R, p_o = pm.pose(nodes.tip_p[k])
        e_r, e_t, e_z = R_.contact_frames(nodes.contacts[k], p_o, R[:, 2])
        F = nodes.f[k].reshape(3, 3)
        c_r = -(e_r * F).sum(1)
        assert (c_r >= -1e-9).all() and (c_r <= cfg.friction.c_max + 1e-9).all()
        assert (np.abs((e_t * F).sum(1)) <= mu * c_r + 1e-7).all(), k
        assert (np.abs((e_z * F).sum(1)) <= mu * c_r + 1e-7).all(), k
        assert nodes.xi[k] >= -1e-9
        if nodes.pen_down[k]:
            assert cfg.paper.normal_force - 1e-9 <= nodes.fn[k] <= cfg.ocp.fn_max + 1e-9


def test_between_knot_contact_deviation(setup, solved, traj):
    """Every interval re-integrated from its knot state by a fine RK4 (10 steps per node
    interval) of the finger dynamics with the dense torques and -f at the contacts' material
    points, in MuJoCo and with the Lagrangian model: the contact point stays on its pen-fixed
    point within 0.05 mm (here to ~1e-9 m: the transcription is exact up to the RK4 error)."""
    from rich_ocp.ocp.verify import dense_checks, reintegrate

    pb, tr = setup[0], setup[1]
    ri = reintegrate(tr, solved.sol)
    for eng in ("mujoco", "lagrangian"):
        assert ri[eng]["max_contact_dev_m"] <= 5e-5, ri
        assert ri[eng]["max_contact_dev_m"] <= 1e-7, ri
        assert ri[eng]["gap_q_rad"] <= 1e-7, ri
    # the two dynamics agree (MuJoCo's CRBA/RNEA and the Lagrangian of HandKinematics)
    assert abs(ri["mujoco"]["gap_dq_rad_s"] - ri["lagrangian"]["gap_dq_rad_s"]) <= 1e-9, ri
    assert dense_checks(tr, traj)["max_contact_dev_m"] <= 1e-9


def test_dense_forces_follow_the_contact_phase_across_a_switch(setup, solved):
    """Collocation.dense_z: in an interval with a lift-off inside it, each sample takes ``z``
    of the nearest node of its own contact phase (the paper's force switches off there);
    intervals whose nodes share the sample's phase keep the Lagrange polynomial; two nodes
    equally near (the sample at the interval's start, between two intervals' symmetric nodes)
    give the later one, whatever the rounding. The quick triangle never lifts, so the switch is
    made up: the pen lifts between the 2nd and 3rd nodes of interval 4."""
    from dataclasses import replace

    from rich_ocp.ocp.transcription import NODE_TIE_BAND_S

    tr, sol = setup[1], solved.sol
    nodes = tr.nodes
    assert nodes.down.all()
    k0 = 4
    t_sw = 0.5 * (tr.t_nodes[k0, 1] + tr.t_nodes[k0, 2])
    try:
        tr.nodes = replace(nodes, down=(tr.t_nodes < t_sw).reshape(-1))
        t = np.linspace(tr.t[k0], tr.t[k0 + 2], 101)[:-1]
        k, s_ = tr.path.interval(t)
        L = tr.sch.basis(s_)
        z = tr.dense_z(sol, t, k, L, t < t_sw)
    finally:
        tr.nodes = nodes
    poly = np.einsum("nm,nmj->nj", L, sol.Z[k])
    Zf, tn = sol.Z.reshape(-1, sol.Z.shape[-1]), tr.t_nodes.reshape(-1)
    up_nodes = np.flatnonzero(tn >= t_sw)
    down_nodes = np.flatnonzero(tn < t_sw)
    for n in range(len(t)):
        if k[n] == k0:
            pool = down_nodes if t[n] < t_sw else up_nodes
            dist = np.abs(tn[pool] - t[n])
            j = pool[np.flatnonzero(dist <= dist.min() + NODE_TIE_BAND_S)[-1]]   # ties: the later node
            assert np.array_equal(z[n], Zf[j]), (t[n], j)
        else:
            assert np.array_equal(z[n], poly[n])
    assert (k == k0).sum() > 10 and (k == k0 + 1).sum() > 10


def test_rest_conditions(setup, solved, traj):
    """Starts and ends at rest in the grasp's posture carried to the start pose: q(0) is the
    start posture (its fingertip spheres on the pen at the plan's first pose, reached from the
    grasp optimum's posture by minimum-norm steps), q̇ = 0 at both ends, q̈ = 0 at both ends,
    and the pen's tip acceleration is zero there (the plan's dwells)."""
    from rich_ocp.model.hand import fk_tip_batch
    from rich_ocp.ocp.verify import rest_conditions

    pb, tr = setup[0], setup[1]
    r = rest_conditions(tr, solved.sol)
    assert r["q_start_vs_grasp_posture_rad"] <= 1e-12, r
    assert r["dq_start_rad_s"] <= 1e-12 and r["dq_end_rad_s"] <= 1e-8, r
    assert r["ddq_start_rad_s2"] <= 1e-6 and r["ddq_end_rad_s2"] <= 1e-4, r
    assert r["tip_acc_start_m_s2"] <= 1e-12 and r["tip_acc_end_m_s2"] <= 1e-12, r
    for i, f in enumerate(pb.fingers):
        s = fk_tip_batch(pb.desc, f, pb.q_start[4 * i:4 * i + 4][None])[0]
        assert np.linalg.norm(s - traj.pen_p[0] - traj.pen_R[0] @ pb.s_body[i]) <= 1e-9


def test_dense_torques_satisfy_the_lagrangian_finger_dynamics(setup, traj):
    """At every 10th dense sample, M(q) q̈ + C q̇ + g + D q̇ + J_cᵀ f = τ with HandKinematics'
    Lagrangian M, bias and point Jacobian (the OCP uses recursive Newton–Euler)."""
    pb = setup[0]
    worst = 0.0
    for k in range(0, len(traj), 10):
        for i, f in enumerate(pb.fingers):
            s = slice(4 * i, 4 * i + 4)
            q, dq, ddq = traj.q[k, s], traj.dq[k, s], traj.ddq[k, s]
            M = np.asarray(pb.kin.mass[f](q)) + (pb.armature - pb.desc.armature) * np.eye(4)
            b = np.asarray(pb.kin.bias[f](q, dq)).ravel() + pb.damping * dq
            J = np.asarray(pb.kin.jac_point[f](q, pb.p_local[i]))
            tau = M @ ddq + b + J.T @ traj.f[k, 3 * i:3 * i + 3]
            worst = max(worst, float(np.abs(tau - traj.tau[k, s]).max()))
    assert worst <= 1e-10, worst


def test_node_dynamics_match_hand_kinematics(setup):
    """The transcriptions' finger functions: finger_node (sticking-resolved inverse dynamics)
    and finger_fd (the shooting's forward dynamics) against HandKinematics at random states;
    finger_fd inverts finger_node."""
    import casadi as ca

    pb = setup[0]
    rng = np.random.default_rng(0)
    for i, f in enumerate(pb.fingers):
        q = rng.uniform(0.1, 0.8, 4)
        dqr, ddqr = 0.3, -1.1
        fi = rng.normal(size=3)
        Cd, Cdd = rng.normal(size=3) * 0.01, rng.normal(size=3) * 0.1
        qs = ca.SX.sym("q", 4)
        nd = pb.finger_node(ca, i, 3, qs, dqr, ddqr, ca.DM(fi), ca.DM(Cd), ca.DM(Cdd))
        tau, dq, ddq, J = (np.asarray(v) for v in ca.Function("n", [qs], [nd["tau"], nd["dq"], nd["ddq"], nd["J"]])(q))
        dq, ddq, tau = dq.ravel(), ddq.ravel(), tau.ravel()
        J_hk = np.asarray(pb.kin.jac_point[f](q, pb.p_local[i]))
        assert np.allclose(J, J_hk, atol=1e-12)
        assert np.allclose(J_hk @ dq, Cd, atol=1e-12) and dq[3] == pytest.approx(dqr)
        M = np.asarray(pb.kin.mass[f](q)) + (pb.armature - pb.desc.armature) * np.eye(4)
        b = np.asarray(pb.kin.bias[f](q, dq)).ravel() + pb.damping * dq
        assert np.allclose(tau, M @ ddq + b + J_hk.T @ fi, atol=1e-11)
        # the forward dynamics with the same null-space force returns the same acceleration
        # (Baumgarte terms vanish on the constraint: C = c(q), Ċ = J q̇)
        c = np.asarray(pb.kin.fk_point[f](q, pb.p_local[i])).ravel()
        n = np.array([(-1) ** k * np.linalg.det(np.delete(J_hk, k, axis=1)) for k in range(4)])
        n /= np.linalg.norm(n)                    # the null direction finger_fd uses
        assert np.abs(J_hk @ n).max() <= 1e-12
        un = float(n @ tau)
        a, t2 = pb.finger_fd(ca, i, ca.DM(q), ca.DM(dq), un, ca.DM(fi), ca.DM(c), ca.DM(J_hk @ dq),
                             ca.DM(Cdd), 10.0)
        assert np.allclose(np.asarray(ca.evalf(a)).ravel(), ddq, atol=1e-9)
        assert np.allclose(np.asarray(ca.evalf(t2)).ravel(), tau, atol=1e-10)


def test_assembled_derivatives_are_exact(cfg, quick_reg, quick_grasp):
    """The stage-assembled Jacobian, Hessians (full and upper triangle), Lagrangian gradient
    and parameter gradient equal CasADi's AD of the interpreted NLP at a random point."""
    import casadi as ca

    _, tr, sol0 = _setup(cfg, quick_reg, quick_grasp, N=3)
    nlp = tr.build(compile=False)
    F = nlp.functions
    p = tr.stage_params()
    rng = np.random.default_rng(3)
    x = tr.pack(sol0) + 1e-3 * rng.normal(size=nlp.nw)
    lg = rng.normal(size=nlp.ngt)
    w, pp, lf, lgs = ca.MX.sym("w", nlp.nw), ca.MX.sym("p", nlp.np_total), ca.MX.sym("lf"), ca.MX.sym("lg", nlp.ngt)
    f, g = F["nlp"](w, pp)
    L = lf * f + ca.dot(lgs, g)
    ad = ca.Function("ad", [w, pp, lf, lgs], [ca.jacobian(g, w), ca.hessian(L, w)[0], ca.gradient(L, w),
                                              ca.gradient(L, pp), ca.gradient(f, w)])
    J, H, gL, gp, gf = (np.asarray(v) for v in ad(x, p, 0.7, lg))
    assert np.allclose(np.asarray(F["nlp_jac_g"](x, p)[1]), J, rtol=0, atol=1e-10 * max(1, np.abs(J).max()))
    Hf = np.asarray(F["nlp_hess_l"](x, p, 0.7, lg)[1])
    assert np.allclose(Hf, H, rtol=0, atol=1e-10 * np.abs(H).max())
    assert np.allclose(np.asarray(F["ipopt_hess_l"](x, p, 0.7, lg)), np.triu(H), rtol=0, atol=1e-10 * np.abs(H).max())
    assert np.allclose(np.asarray(F["nlp_hess_l"](x, p, 0.7, lg)[0]), gL, atol=1e-10 * max(1, np.abs(gL).max()))
    assert np.allclose(np.asarray(F["nlp_grad"](x, p, 0.7, lg)[3]), gp, atol=1e-10 * max(1, np.abs(gp).max()))
    assert np.allclose(np.asarray(F["ipopt_grad_f"](x, p)[1]), gf, atol=1e-12)
    # the equality rows are linearly independent (no rest row duplicates the sticking rows)
    lbg, ubg, _ = tr.bounds_g()
    s = np.linalg.svd(J[lbg == ubg], compute_uv=False)
    assert s.min() > 1e-6 * s.max(), s.min()


@pytest.mark.xfail(strict=True, reason="FATROP 1.1.8 ends with FATROP_Failed_1 (its line search fails at the noise "
                   "floor, no restoration phase) 2.4e-6 (relative) above IPOPT's objective on the quick problem of the "
                   "5 x 4 grasp optimum, with tol 3e-9 and 1e-10 alike (0.0193545092 vs 0.0193545549); IPOPT is the "
                   "default solver")
def test_ipopt_and_fatrop_reach_the_same_objective(cfg, quick_reg, quick_grasp):
    """From the same initial guess, IPOPT and FATROP reach the same optimum to 1e-6 relative
    (quick problem, N = 10; FATROP's tol 3e-9: at 1e-8 it stops ~1e-6 above the optimum on
    these small problems). FATROP 1.1.8 needs inertia regularisation near this optimum and
    ends with return status 1 (a line search that fails at the noise floor; it has no
    restoration phase) while its primal infeasibility is at round-off: its objective and
    constraints are checked, its status is recorded."""
    from dataclasses import replace

    from rich_ocp.ocp.solver import solve
    from rich_ocp.ocp.verify import residuals

    pb, tr, sol0 = _setup(cfg, quick_reg, quick_grasp)
    nlp = tr.build()
    rI = solve(tr, nlp, sol0, solver="ipopt")
    pb.oc = replace(cfg.ocp, tol=3e-9)
    rF = solve(tr, nlp, sol0, solver="fatrop")
    pb.oc = cfg.ocp
    assert rI.success, rI.status
    rel = abs(rF.objective - rI.objective) / abs(rI.objective)
    assert rel <= 1e-6, (rI.objective, rF.objective, rF.status)
    assert residuals(tr, rF.w, rF.g)["max_g_violation"] <= 1e-8
    assert rF.progress and rF.progress[-1][2] <= 1e-9          # FATROP's final primal infeasibility


@pytest.mark.parametrize("kind", ["multiple_shooting"])
def test_collocation_and_shooting_agree(kind, cfg, quick_reg, quick_grasp, setup, solved):
    """The same problem by multiple shooting (forward dynamics, RK4 with ocp.rk4_steps = 3 substeps, Baumgarte
    sticking) and by collocation (inverse dynamics, Legendre 3) at N = 10: objectives within
    5 % (measured 2.5 %; 1.0 % at N = 20: the two discretisations converge to each other),
    joint trajectories at the knots within 5 mrad; shooting passes the same checks."""
    from rich_ocp import config as C
    from rich_ocp.ocp.dense import dense_trajectory
    from rich_ocp.ocp.solver import solve
    from rich_ocp.ocp.verify import dense_checks, reintegrate, rest_conditions

    cs = C.load_config(QUICK, [f"ocp.transcription={kind}"])
    pb, tr, sol0 = _setup(cs, quick_reg, quick_grasp)
    nlp = tr.build(compile=False)
    r = solve(tr, nlp, sol0, solver="ipopt")
    assert r.success, r.status
    rel = (r.objective - solved.objective) / solved.objective
    assert abs(rel) <= 0.05, rel
    tc = setup[1]
    a = dense_trajectory(tc, solved.sol, t=tc.t)
    b = dense_trajectory(tr, r.sol, t=tr.t)
    assert np.abs(a.q - b.q).max() <= 5e-3
    ri = reintegrate(tr, r.sol, engines=("lagrangian",))
    assert ri["max_contact_dev_m"] <= 5e-5, ri
    d = dense_trajectory(tr, r.sol)
    chk = dense_checks(tr, d)
    assert chk["max_abs_newton_euler_force_N"] <= 1e-9 and chk["max_contact_dev_m"] <= 5e-5, chk
    rest = rest_conditions(tr, r.sol)
    # shooting's end rows fix the free coordinate's velocity; the constrained part follows
    # the Baumgarte-stabilised RK4, so |q̇(T)| is its discretisation error: measured 2.9e-3
    # rad/s at rk4_steps 3 and 4.7e-4 at 6 (N = 10); collocation's is exact (test_rest_conditions)
    assert rest["dq_start_rad_s"] <= 1e-12 and rest["dq_end_rad_s"] <= 5e-3, rest


def test_radau_collocation_of_degree_2(cfg, quick_reg, quick_grasp, solved):
    from rich_ocp import config as C
    from rich_ocp.ocp.solver import solve
    from rich_ocp.ocp.verify import reintegrate

    c2 = C.load_config(QUICK, ["ocp.collocation=radau", "ocp.degree=2"])
    pb, tr, sol0 = _setup(c2, quick_reg, quick_grasp)
    assert np.allclose(tr.sch.tau, [1 / 3, 1.0])
    r = solve(tr, tr.build(), sol0, solver="ipopt")
    assert r.success, r.status
    assert abs(r.objective - solved.objective) / solved.objective <= 0.05
    assert reintegrate(tr, r.sol, engines=("lagrangian",))["max_contact_dev_m"] <= 1e-7


def test_progress_is_logged(setup, caplog):
    import logging

    from rich_ocp.ocp.solver import solve

    pb, tr, nlp, sol0 = setup
    with caplog.at_level(logging.INFO, logger="rich_ocp.ocp.solver"):
        r = solve(tr, nlp, sol0, solver="ipopt")
    msgs = [m.getMessage() for m in caplog.records]
    assert any("IPOPT iteration 0: objective" in m and "inf_pr" in m for m in msgs), msgs
    assert any("IPOPT finished: Solve_Succeeded" in m for m in msgs), msgs
    assert len(r.progress) == r.iterations + 1


def test_lp_run_guess(setup, tmp_path):
    """ocp.guess: lp_run: the LP run's forces and xi_pred sampled at the node times (rows off
    the node grid: linear interpolation) and mapped to z by least squares in the internal
    forces: an LP run whose forces satisfy the pen's Newton–Euler (here built from a known z)
    gives z back; runs that stop early or lack columns fall back to ik_lp with the reason."""
    import pandas as pd

    from rich_ocp.ocp import guess as G

    pb, tr = setup[0], setup[1]
    st = tr.nodes
    z_true = np.column_stack([0.3 + 0.1 * np.sin(st.t), 0.2 + 0 * st.t, 0.1 * st.t, 0.05 + 0.01 * st.t,
                              np.where(st.down, pb.fn_min, 0.0)])
    F = st.forces(z_true)
    tt = np.unique(np.concatenate([st.t, [0.0, tr.t[-1]]]))
    k = np.searchsorted(st.t, tt).clip(0, len(st.t) - 1)
    cols = {"t": tt, **{f"f{i}{a}": F[k, 3 * (i - 1) + j] for i in (1, 2, 3) for j, a in enumerate("xyz")},
            "xi_pred": z_true[k, 3]}
    p = tmp_path / "object_rich.csv"
    pd.DataFrame(cols).to_csv(p, index=False, float_format="%.17g")
    df, why = G.load_lp_run(p)
    assert why == ""
    Z, info = G.z_guess(pb, st, df)
    assert info["source"] == "lp_run" and info["fallback_reason"] == "", info
    assert np.allclose(Z, z_true, atol=1e-9)
    _, info2 = G.z_guess(pb, st, df[df["t"] < tr.t[-1] / 2])
    assert info2["source"] == "ik_lp" and "covers" in info2["fallback_reason"], info2
    _, info3 = G.z_guess(pb, st, df.drop(columns=["xi_pred"]))
    assert info3["source"] == "ik_lp" and "lacks columns" in info3["fallback_reason"], info3
    assert G.load_lp_run(tmp_path / "missing.csv")[0] is None


def test_infeasible_request_fails_cleanly(tmp_path, quick_reg_file, quick_grasp_file):
    """friction.mu = 0.02: the fingers cannot hold the pen; exit 3, one line naming the
    solver's status, no traceback, nothing published."""
    out = tmp_path / "ocp"
    p = subprocess.run(
        [sys.executable, "-m", "rich_ocp.cli", "ocp", "--path", "triangle", "--config", str(QUICK[0]),
         "--config", str(QUICK[1]), "--registration", str(quick_reg_file), "--grasp", str(quick_grasp_file),
         "--set", "friction.mu=0.02", "--set", "ocp.guess=ik_lp", "--set", "ocp.replay=false",
         "--out", str(out), "-q"],
        capture_output=True, text=True, timeout=600)
    assert p.returncode == 3, (p.returncode, p.stderr[-2000:])
    assert "Traceback" not in p.stderr, p.stderr
    err = [ln for ln in p.stderr.splitlines() if ln.startswith("error:")]
    assert len(err) == 1 and "IPOPT returned" in err[0], p.stderr
    assert not out.exists() or not any(out.iterdir())
    assert not list(tmp_path.glob(".ocp.tmp-*"))


def test_only_the_stage_modules_use_the_simulation_package():
    from tests.test_imports import import_graph

    g = import_graph()
    users = {m for m in g if m.startswith("rich_ocp.ocp") and any(t.startswith("rich_ocp.sim") for t in g[m])}
    assert users == {"rich_ocp.ocp.stage", "rich_ocp.ocp.mpc_stage"}, users


# fig_ocp_triangle.csv's tolerances per series, as a fraction of the series' scale (max
# |reference|) or absolute, and why. IPOPT (MUMPS, exact Hessian from the compiled stage
# functions, single-threaded) is deterministic for the same problem and build; across CPUs /
# BLAS builds only the last bits differ, and the converged point (tol 1e-8, constr_viol_tol
# 1e-9) moves far less than 1e-6 of the forces' and torques' scales. 1e-6 relative catches any
# change of the model, weights, bounds or transcription (those move the optimum by percents).
FIG_OCP_REL = {("a", "ocp"): 1e-6, ("b", "ocp"): 1e-6, ("c", "ocp"): 1e-6}
# absolute, in mm: the desired path is the plan (pure geometry): exact up to rounding. The
# replay is a MuJoCo contact simulation: deterministic on one build, with the contact solver's
# floating point differing in the last bits between builds and growing over the stiff contact
# steps to ~1e-6 m (as in tests/test_fig78.py's drawn path); 5 um is well above that and well
# below the replay's tracking error, so any change of the replay or the torques shows.
FIG_OCP_ABS_MM = {"desired": 1e-6, "ocp_replay": 5e-3}
# absolute, per panel, for the replay's MuJoCo series: (e) the tip error [mm], as the replayed
# ink above (5 um); (f) the replay's measured contact forces [N]: a soft contact's force is its
# penetration times a stiffness of ~5e3 N/m here (0.5 N at ~0.1 mm), so the ~1e-6 m build-to-build
# drift of the contact states is ~5e-3 N; 0.02 N is above that and far below the 0.5 N squeeze or
# any change of the replay law, gains or torques (those move the forces by tenths of a newton).
FIG_OCP_ABS_VALUE = {"e": 5e-3, "f": 2e-2}
FIG_OCP_T = 1e-9        # time grids (the control period thinned to 10 ms): exact


def test_fig_ocp_data_matches_reference(setup, solved, traj, cfg, quick_reg_file, tmp_path):
    """fig_ocp_triangle.csv from the quick solve and its replay (no LP runs: those are the
    simulate stage's, covered by tests/test_fig78.py) against
    tests/reference/fig_ocp_triangle.csv. Regenerate with ``RICH_OCP_UPDATE_REFERENCE=1 uv run
    pytest tests/test_ocp.py -k fig_ocp``, only with a reason in tests/reference/README.md."""
    import shutil

    import pandas as pd

    from rich_ocp.figures import fig_ocp
    from rich_ocp.ocp import stage

    pb = setup[0]
    d_ocp, d_sim, d_ws = tmp_path / "ocp", tmp_path / "sim", tmp_path / "workspace"
    for d in (d_ocp, d_sim, d_ws):
        d.mkdir()
    shutil.copy(quick_reg_file, d_ws / "registration.json")
    rp = stage.replay_hook(traj, pb, cfg)
    trace, rows = rp.pop("_trace"), rp.pop("_rows")
    stage.trajectory_table(traj).to_csv(d_ocp / "trajectory.csv", index=False, float_format="%.10g")
    stage.replay_table(trace, traj, rows).to_csv(d_ocp / "replay.csv", index=False, float_format="%.9g")
    (d_ocp / "summary.json").write_text(json.dumps(
        {"path": "triangle", "status": solved.status, "transcription": "collocation", "n_intervals": setup[1].N,
         "iterations": solved.iterations, "solve_time_s": solved.solve_time_s,
         "torque_effort_Nm2s": float(np.trapezoid(np.sum(traj.tau ** 2, axis=1), traj.t)), "replay": rp}))
    out = fig_ocp.make(d_ocp, d_sim, d_ws, tmp_path, cfg)
    assert out["series"] == ["desired", "ocp", "ocp_replay", "ocp_replay_palm"], out
    for ext in ("png", "pdf"):
        assert (tmp_path / f"fig_ocp_triangle.{ext}").stat().st_size > 1000
    got = pd.read_csv(tmp_path / "fig_ocp_triangle.csv", comment="#", dtype={"finger": str},
                      keep_default_na=False, na_values=[""])
    ref_p = REF / "fig_ocp_triangle.csv"
    if UPDATE:
        shutil.copy(tmp_path / "fig_ocp_triangle.csv", ref_p)
    ref = pd.read_csv(ref_p, comment="#", dtype={"finger": str}, keep_default_na=False, na_values=[""])
    assert list(got.columns) == list(ref.columns)
    for key, g in ref.groupby(["panel", "series", "finger"], dropna=False, sort=False):
        sel = np.ones(len(got), bool)
        for c, v in zip(("panel", "series", "finger"), key):
            sel &= got[c].isna().to_numpy() if pd.isna(v) else (got[c] == v).to_numpy()
        h = got[sel]
        assert len(h) == len(g), f"fig_ocp {key}: {len(h)} rows, reference {len(g)}"
        assert np.abs(h["t"].to_numpy() - g["t"].to_numpy()).max() <= FIG_OCP_T, key
        panel, series = key[0], key[1]
        if panel in FIG_OCP_ABS_VALUE:
            tol = FIG_OCP_ABS_VALUE[panel]
            err = np.abs(h["value"].to_numpy() - g["value"].to_numpy()).max()
            assert err <= tol, f"fig_ocp {key}.value: max deviation {err:.3g} > {tol}"
        elif panel == "d":
            tol = FIG_OCP_ABS_MM[series]
            for c in ("x_mm", "y_mm"):
                err = np.abs(h[c].to_numpy() - g[c].to_numpy()).max()
                assert err <= tol, f"fig_ocp {key}.{c}: max deviation {err:.3g} mm > {tol} mm"
        else:
            ref_v = g["value"].to_numpy()
            tol = FIG_OCP_REL[(panel, series)] * max(np.abs(ref_v).max(), 1e-12)
            err = np.abs(h["value"].to_numpy() - ref_v).max()
            assert err <= tol, f"fig_ocp {key}.value: max deviation {err:.3g} > {tol:.3g}"
    assert len(got) == len(ref)


def test_the_knots_follow_the_path_s_duration():
    """``ocp.n_intervals: null`` gives ``round(knots_per_s · T)`` knot intervals: the default
    triangle (3.85 s) keeps its 200, a path twice as long gets twice as many, an explicit
    ``n_intervals`` wins, and a path too long for a full-horizon OCP is refused in one line that
    names the key and points to the MPC."""
    from rich_ocp import config as C
    from rich_ocp.ocp.problem import OCPError
    from rich_ocp.ocp.transcription import MAX_INTERVALS, n_intervals

    oc = C.load_config([Path("configs/config.yaml")]).ocp
    assert oc.n_intervals is None
    assert n_intervals(oc, 3.8500004742883487) == 200
    assert n_intervals(oc, 2 * 3.85) == 400
    assert n_intervals(C.load_config(QUICK).ocp, 60.0) == 10
    with pytest.raises(OCPError) as e:
        n_intervals(oc, (MAX_INTERVALS + 10) / oc.knots_per_s)
    msg = str(e.value)
    assert "\n" not in msg and "ocp.knots_per_s" in msg and "rich-ocp mpc" in msg
