"""Trajectory optimisation (rich_ocp/ocp.py) at quick sizes: the solve, its verification
against independent numpy re-computations (pen Newton–Euler from rich_ocp.wrench / rich,
friction cones, sticking by numpy forward kinematics), the fine re-integration, the MuJoCo
replay, and an infeasible request through the CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import QUICK


@pytest.fixture(scope="module")
def cfg():
    from rich_ocp import config as C

    return C.load_config(QUICK)


@pytest.fixture(scope="module")
def solved(cfg, quick_reg):
    from rich_ocp import ocp, sim

    plan = sim.make_plan(cfg, quick_reg, "triangle")
    contacts, q0 = sim.initial_contacts(quick_reg, None)
    pb = ocp.build_problem(cfg, quick_reg, plan, contacts, q0)
    nlp = ocp.transcribe(pb)
    res = ocp.solve(nlp)
    return res, ocp.verify(res)


def test_solves(solved):
    res, _ = solved
    assert res.status == "Solve_Succeeded", res.status
    assert res.success and res.iterations > 0
    assert np.isfinite(res.objective)


def test_defects_and_violations(solved):
    _, v = solved
    assert v["max_defect"] <= 1e-6, v
    assert v["max_violation"] <= 1e-6, v
    assert v["max_g_violation"] <= 1e-6 and v["max_x_violation"] <= 1e-6, v


def test_pen_newton_euler_at_knots(solved, cfg, quick_reg):
    """Independent numpy check of eqs. 1-4: G_f f + G_r(-xi x_o) + G_e f_e = w_obj from the
    numpy PoseMap, rich.grasp_matrix and wrench.paper_friction / object_wrench."""
    from rich_ocp import rich as R_
    from rich_ocp import wrench as W
    from rich_ocp.ocp import IP, IV, UA, UF, UFN, UXI

    res, _ = solved
    pb = res.nlp.pb
    pm = W.PoseMap(W.PenModel.from_registration(quick_reg), W.Pivot.from_registration(quick_reg, "point"))
    n = np.asarray(quick_reg["paper_normal"], float)
    n /= np.linalg.norm(n)
    g = -cfg.paper.gravity * n
    p_r = np.asarray(quick_reg["p_r"], float)
    Ib = np.asarray(pm.pen.inertia)
    worst = 0.0
    for k in range(res.nlp.N):
        p, v, a = res.X[k, IP], res.X[k, IV], res.U[k, UA]
        mo = pm(p, v, a)
        Iw = (mo.R * Ib) @ mo.R.T
        w_obj = W.object_wrench(pm.pen.mass, Iw, mo.a_o, mo.omega, mo.alpha, g)
        contacts = mo.p_o + pb.c_body @ mo.R.T
        x_o = R_.object_frame(mo.z, mo.p_o, p_r)[0]
        f_e = W.paper_friction(v, bool(res.nlp.down[k]), n, res.U[k, UFN], cfg.paper.c0, cfg.paper.cv,
                               cfg.paper.eps_v)
        w = (R_.grasp_matrix(contacts, mo.p_o) @ res.U[k, UF]
             + R_.reaction_wrench(res.U[k, UXI], mo.p_o, p_r, x_o)
             + R_.tip_grasp_matrix(p, mo.p_o) @ f_e)
        worst = max(worst, float(np.abs(w - w_obj).max()))
        if res.nlp.down[k]:
            assert cfg.paper.normal_force - 1e-9 <= res.U[k, UFN] <= cfg.ocp.fn_max + 1e-9
    assert worst <= 1e-6, worst


def test_friction_cones_and_sticking(solved, cfg, quick_reg):
    from rich_ocp import rich as R_
    from rich_ocp import wrench as W
    from rich_ocp.hand import fk_tip_batch
    from rich_ocp.ocp import IP, IQ, UF

    res, _ = solved
    pb = res.nlp.pb
    pm = W.PoseMap(W.PenModel.from_registration(quick_reg), W.Pivot.from_registration(quick_reg, "point"))
    mu = cfg.friction.mu * cfg.ocp.mu_scale
    for k in range(res.nlp.N + 1):
        R, p_o = pm.pose(res.X[k, IP])
        contacts = p_o + pb.c_body @ R.T
        centres = contacts + pb.r_tip * (pb.er_body @ R.T)
        for i, f in enumerate(pb.fingers):
            tip = fk_tip_batch(pb.desc, f, res.X[k, IQ][4 * i:4 * i + 4][None])[0]
            assert np.linalg.norm(tip - centres[i]) <= 1e-7
        if k == res.nlp.N:
            continue
        e_r, e_t, e_z = R_.contact_frames(contacts, p_o, R[:, 2])
        f = res.U[k, UF].reshape(3, 3)
        c_r = -(e_r * f).sum(1)
        c_t = np.hypot((e_t * f).sum(1), (e_z * f).sum(1))
        assert (c_r >= -1e-9).all() and (c_r <= cfg.friction.c_max + 1e-9).all()
        assert (c_t <= mu * c_r + 1e-7).all(), (k, c_t, c_r)


def test_reintegration_gap(solved):
    from rich_ocp import ocp

    res, _ = solved
    ri = ocp.reintegrate(res)
    ri.pop("_fine")
    assert ri["gap_q_rad"] <= 1e-4 and ri["gap_dq_rad_s"] <= 1e-3, ri
    assert ri["gap_pen_p_m"] <= 1e-9 and ri["gap_pen_v_m_s"] <= 1e-9, ri


def test_rnea_bias_and_contact_jacobian_match_hand_kinematics(solved, quick_reg):
    """The OCP's RNEA bias and J_c^T equal HandKinematics' Lagrangian bias (+ damping) and
    jac_point at the contact point."""
    res, _ = solved
    pb = res.nlp.pb
    rng = np.random.default_rng(0)
    p = np.asarray(quick_reg["pen_tip"], float)
    _, _, C, *_ = pb.f_geom(p, np.zeros(3), np.zeros(3), 0.0, 0.0)
    C = np.asarray(C)
    for _ in range(3):
        q, dq = rng.uniform(-0.3, 1.0, 12), rng.normal(size=12)
        M, h, JT = (np.asarray(x) for x in pb.f_terms(q, dq, p))
        for i, f in enumerate(pb.fingers):
            s = slice(4 * i, 4 * i + 4)
            b = np.asarray(pb.kin.bias[f](q[s], dq[s])).ravel() + pb.damping * dq[s]
            p4 = np.asarray(pb.kin.fk_point[f](q[s], np.zeros(3))).ravel()
            R4 = np.asarray(pb.kin.rot_distal[f](q[s]))
            J = np.asarray(pb.kin.jac_point[f](q[s], R4.T @ (C[i] - p4)))
            assert np.allclose(h[s].ravel(), b, atol=1e-12)
            assert np.allclose(JT[s, 3 * i:3 * i + 3], J.T, atol=1e-12)
            Mk = np.asarray(pb.kin.mass[f](q[s])) - pb.desc.armature * np.eye(4) + pb.armature * np.eye(4)
            assert np.allclose(M[s, s], Mk, atol=1e-14)


def test_replay_tracks_and_detects_a_drop(solved, cfg):
    """The replay of the optimal torques keeps the tip near the path while it runs; with the
    torques and the PD switched off the pen is dropped and the replay says so. (At the quick
    size with the registration's nominal grasp the OCP leaves thumb and middle with a few
    hundredths of a newton, the replay loses their contacts within ~10 ms and stops as
    'dropped'; the default triangle with the grasp optimum is held, see the summary.)"""
    from dataclasses import replace

    from rich_ocp import ocp

    res, _ = solved
    ri = ocp.reintegrate(res)
    fine = ri.pop("_fine")
    rp = ocp.replay(res, cfg, fine)
    rp.pop("_trace")
    assert rp["held"] == (rp["status"] == "ok")
    assert rp["steps"] > 0 and rp["max_tip_error_mm"] <= 3.0, rp
    U0 = res.U.copy()
    U0[:, ocp.UT] = 0.0
    off = ocp.replay(replace(res, U=U0), cfg, fine, kp=0.0, kd=0.0)
    off.pop("_trace")
    assert not off["held"] and off["status"] == "dropped", off


def test_infeasible_request_reports_ipopt_status(tmp_path, quick_reg_file):
    """mu = 0.01: the fingers cannot hold the pen; IPOPT's status is reported (measured:
    Restoration_Failed after ~270 iterations at N = 4), non-zero exit, no traceback."""
    out = tmp_path / "ocp"
    p = subprocess.run(
        [sys.executable, "-m", "rich_ocp.cli", "ocp", "--path", "triangle", "--config", str(QUICK[0]),
         "--config", str(QUICK[1]), "--registration", str(quick_reg_file), "--set", "friction.mu=0.01",
         "--set", "ocp.n_intervals=4", "--set", "ocp.rk4_steps=1", "--set", "ocp.replay=false", "--out", str(out), "-q"],
        capture_output=True, text=True, timeout=300)
    assert p.returncode != 0, p.stderr
    assert "Traceback" not in p.stderr, p.stderr
    assert "IPOPT returned" in p.stderr, p.stderr
    summ = json.loads((out / "summary.json").read_text())
    assert summ["status"] != "Solve_Succeeded" and not summ["success"]
    assert summ["status"] in p.stderr
