"""Trajectory optimisation (rich_ocp/ocp.py) at quick sizes: the solve, its verification
against independent numpy re-computations (pen Newton–Euler from rich_ocp.wrench / rich,
friction cones, sticking by numpy forward kinematics), the fine re-integration, the MuJoCo
replay, and an infeasible request through the CLI."""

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


@pytest.fixture(scope="module")
def solved(cfg, quick_reg):
    from rich_ocp import ocp
    from rich_ocp.sim.inputs import initial_grasp, make_plan

    plan = make_plan(cfg, quick_reg, "triangle")
    g = initial_grasp(quick_reg, None)
    pb = ocp.build_problem(cfg, quick_reg, plan, g.contacts, g.q)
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
    n = np.array(quick_reg.paper_normal, float)
    n /= np.linalg.norm(n)
    g = -cfg.paper.gravity * n
    p_r = np.array(quick_reg.p_r, float)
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
    p = np.array(quick_reg.pen_tip, float)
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


@pytest.fixture(scope="module")
def replayed(solved, cfg):
    """The fine re-integration and the MuJoCo replay of the quick solve (cheap: < 1 s)."""
    from rich_ocp import ocp

    res, _ = solved
    ri = ocp.reintegrate(res)
    fine = ri.pop("_fine")
    rp = ocp.replay(res, cfg, fine)
    trace = rp.pop("_trace")
    return ri, fine, rp, trace


def test_replay_tracks_and_detects_a_drop(solved, replayed, cfg):
    """The replay of the optimal torques keeps the tip near the path while it runs; with the
    torques and the PD switched off the pen is dropped and the replay says so. (At the quick
    size with the registration's nominal grasp the OCP leaves thumb and middle with a few
    hundredths of a newton, the replay loses their contacts within ~10 ms and stops as
    'dropped'; the default triangle with the grasp optimum is held, see the summary.)"""
    from dataclasses import replace

    from rich_ocp import ocp

    res, _ = solved
    _, fine, rp, _ = replayed
    assert rp["held"] == (rp["status"] == "ok")
    assert rp["steps"] > 0 and rp["max_tip_error_mm"] <= 3.0, rp
    U0 = res.U.copy()
    U0[:, ocp.UT] = 0.0
    off = ocp.replay(replace(res, U=U0), cfg, fine, kp=0.0, kd=0.0)
    off.pop("_trace")
    assert not off["held"] and off["status"] == "dropped", off


def test_initial_guess_from_lp_run_csv(solved, tmp_path):
    """ocp.guess: lp_run samples a (synthetic) LP run's forces and xi_pred at the intervals'
    start times (rows off the knot grid: linear interpolation, exact for these linear
    columns); tau = J_c^T f + g at the IK posture; a run that stops early falls back to
    ik_lp with the reason recorded."""
    import pandas as pd

    from rich_ocp import ocp

    res, _ = solved
    nlp = res.nlp
    pb, N, t = nlp.pb, nlp.N, nlp.t
    assert pb.s.guess == "lp_run"
    tt = np.linspace(0.0, t[-1], 7 * N + 3)          # not aligned with the knots
    slope = np.arange(1, 10) * 0.1
    cols = {"t": tt, **{c: 0.2 + slope[i] * tt for i, c in enumerate(ocp.LP_RUN_COLUMNS[1:10])},
            "xi_pred": 0.05 + 0.3 * tt, "tau0": np.full_like(tt, 9.0)}
    p = tmp_path / "object_rich.csv"
    pd.DataFrame(cols).to_csv(p, index=False, float_format="%.17g")
    df, why = ocp.load_lp_run(p)
    assert why == ""
    X, U, info = ocp.initial_guess(pb, t, nlp.P, nlp.V, nlp.down, nlp.h, df)
    assert info["source"] == "lp_run" and info["fallback_reason"] == "", info
    assert X.shape == (N + 1, ocp.NX) and U.shape == (N, ocp.NU)
    tk = t[:N]
    assert np.allclose(U[:, ocp.UF], 0.2 + tk[:, None] * slope[None, :], rtol=0, atol=1e-12)
    assert np.allclose(U[:, ocp.UXI], 0.05 + 0.3 * tk, rtol=0, atol=1e-12)
    for k in (0, N - 1):
        _, hb, JT = (np.asarray(x) for x in pb.f_terms(X[k, ocp.IQ], np.zeros(12), nlp.P[k]))
        assert np.allclose(U[k, ocp.UT], np.clip(hb.ravel() + JT @ U[k, ocp.UF], -pb.tau_max, pb.tau_max))
    # the IK part is the ik_lp guess's
    X2, U2, info2 = ocp.initial_guess(pb, t, nlp.P, nlp.V, nlp.down, nlp.h, None, "no LP run CSV given")
    assert info2["source"] == "ik_lp" and info2["fallback_reason"] == "no LP run CSV given"
    assert np.array_equal(X, X2) and not np.allclose(U[:, ocp.UF], U2[:, ocp.UF])
    # a run that stopped halfway: fallback, reason names the span
    _, U3, info3 = ocp.initial_guess(pb, t, nlp.P, nlp.V, nlp.down, nlp.h, df[df["t"] < t[-1] / 2])
    assert info3["source"] == "ik_lp" and "covers" in info3["fallback_reason"], info3
    assert np.array_equal(U3, U2)
    assert ocp.load_lp_run(tmp_path / "missing.csv")[0] is None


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


# fig_ocp.csv's tolerances per series, as a fraction of the series' scale (max |reference|)
# or absolute, and why. IPOPT (MUMPS, exact Hessian) is deterministic for the same problem and
# build; across CPUs/BLAS builds only the last bits of the iterates differ, and the converged
# point (tol 1e-8, constr_viol_tol 1e-9) moves by far less than 1e-6 of the forces' and
# torques' scales (measured at this quick size: re-solving from a guess perturbed by 1e-6
# relative moves the torques by 1.5e-10 and the forces by 2e-13 of their scales; a really
# different guess, ocp.guess lp_run instead of ik_lp, lands on the same optimum within IPOPT's
# tol but moves the torques by 4e-6 of their scale along the redundant joints' weakly
# determined direction: the fixture passes no LP run, so its guess is ik_lp (fallback), and a
# change of the guess must regenerate the reference). 1e-6 relative catches any change of the
# model, weights, bounds or transcription (those move the optimum by percents) while the CSV's
# 9 significant digits are far below it (mutation check: +3e-6 of the scale on one torque-norm
# row of the reference fails the test).
FIG_OCP_REL = {("a", "ocp"): 1e-6,      # fingertip-force magnitudes [N]
               ("b", "ocp"): 1e-6,      # joint-torque norm [N m]
               ("c", "ocp"): 1e-6}      # palm reaction xi [N]
# absolute, in mm: the desired path is pure geometry (the plan sampled at the knots): exact up
# to rounding. The replay is a MuJoCo contact simulation with joint PD: deterministic on one
# build, but the contact solver's floating point differs in the last bits between builds and
# grows over the stiff contact steps to ~1e-6 m at most (as in tests/test_fig78.py's drawn
# path); 5 um is well above that and well below the replay's ~0.1-3 mm tracking error, so any
# change of the replay's controller, contact model or torques shows.
FIG_OCP_ABS_MM = {"desired": 1e-6, "ocp_replay": 5e-3}
FIG_OCP_T = 1e-9        # time grids (the knots; the replay's 0.5 ms steps thinned to 10 ms): exact


def test_fig_ocp_data_matches_reference(solved, replayed, cfg, quick_reg_file, tmp_path):
    """fig_ocp.csv from the quick solve and its replay (no LP runs: those are the simulate
    stage's, covered by tests/test_fig78.py) against tests/reference/fig_ocp.csv. Regenerate with
    ``RICH_OCP_UPDATE_REFERENCE=1 uv run pytest tests/test_ocp.py -k fig_ocp``."""
    import shutil

    import pandas as pd

    from rich_ocp import ocp
    from rich_ocp.figures import fig_ocp

    res, _ = solved
    _, _, rp, trace = replayed
    d_ocp, d_sim, d_ws = tmp_path / "ocp", tmp_path / "sim", tmp_path / "workspace"
    for d in (d_ocp, d_sim, d_ws):
        d.mkdir()
    shutil.copy(quick_reg_file, d_ws / "registration.json")
    # the files ocp.run writes, from the same solution
    ocp.solution_table(res).to_csv(d_ocp / "solution.csv", index=False, float_format="%.10g")
    ocp.replay_table(trace).to_csv(d_ocp / "replay.csv", index=False, float_format="%.9g")
    T, _, _ = (float(x) for x in res.nlp.cost_terms(res.w))
    (d_ocp / "summary.json").write_text(json.dumps(
        {"status": res.status, "n_intervals": res.nlp.N, "iterations": res.iterations,
         "solve_time_s": res.solve_time_s, "torque_effort_Nm2s": T, "replay": rp}))
    out = fig_ocp.make(d_ocp, d_sim, d_ws, tmp_path, cfg)
    assert out["series"] == ["desired", "ocp", "ocp_replay"], out
    for ext in ("png", "pdf"):
        assert (tmp_path / f"fig_ocp.{ext}").stat().st_size > 1000
    got = pd.read_csv(tmp_path / "fig_ocp.csv", comment="#", dtype={"finger": str}, keep_default_na=False,
                      na_values=[""])
    ref_p = REF / "fig_ocp.csv"
    if UPDATE:
        shutil.copy(tmp_path / "fig_ocp.csv", ref_p)
    ref = pd.read_csv(ref_p, dtype={"finger": str}, keep_default_na=False, na_values=[""])
    assert list(got.columns) == list(ref.columns)
    for key, g in ref.groupby(["panel", "series", "finger"], dropna=False, sort=False):
        sel = np.ones(len(got), bool)
        for c, v in zip(("panel", "series", "finger"), key):
            sel &= got[c].isna().to_numpy() if pd.isna(v) else (got[c] == v).to_numpy()
        h = got[sel]
        assert len(h) == len(g), f"fig_ocp {key}: {len(h)} rows, reference {len(g)}"
        assert np.abs(h["t"].to_numpy() - g["t"].to_numpy()).max() <= FIG_OCP_T, key
        panel, series = key[0], key[1]
        if panel == "d":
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
