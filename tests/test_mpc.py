"""Receding-horizon re-planning in MuJoCo hand mode (rich_ocp/ocp/mpc.py, mpc_stage.py) at quick
sizes: a run of a few solves holds the pen with the solves logged and each plan installed one
period after its measurement; a failed solve installs nothing (the previous plan runs on); the
window starts at the given state; the config's period check; the stage's outputs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.conftest import QUICK


def _cfg(*overrides):
    from rich_ocp import config as C

    return C.load_config(QUICK, list(overrides))


def _problem(cfg, reg, grasp, path="triangle"):
    from rich_ocp.ocp.problem import build_problem
    from rich_ocp.sim.inputs import initial_grasp, make_plan

    plan = make_plan(cfg, reg, path)
    gr = initial_grasp(reg, grasp)
    return build_problem(cfg, reg, plan, gr.contacts, gr.q)


def test_a_few_solves_hold_the_pen(quick_reg, quick_grasp):
    from rich_ocp.ocp.mpc_stage import run_mpc

    cfg = _cfg()
    pb = _problem(cfg, quick_reg, quick_grasp)
    out = run_mpc(pb, cfg, max_solves=4)
    sm, sv, rows = out["summary"], out["solves"], out["rows"]
    assert sm["held"] and sm["completed"], sm["failure_reason"]
    assert sm["min_fingertips_in_contact"] == 3
    assert sm["solves"]["count"] == 4 and len(sv) == 5          # the first window (before the run) + 4
    assert sv["used"].all() and not sv["failed"].any(), sv
    assert (sv["wall_s"] > 0).all() and (sv["iterations"] >= 1).all()
    # the solver thread's CPU time: positive, and within the call's wall time (1 ms: the two
    # clocks' resolutions)
    assert (sv["cpu_s"] > 0).all() and (sv["cpu_s"] <= sv["wall_s"] + 1e-3).all(), sv[["wall_s", "cpu_s"]]
    assert sv["warm"].iloc[1:].all() and not sv["warm"].iloc[0]
    assert not sv["fallback"].any()             # the monotone barrier converged every time
    assert np.isfinite(sv["plan_margin_N"]).all()
    # solve j (j >= 1) measures at t = (j - 1) period and its plan applies from one period later
    per = sm["period_s"]
    assert np.allclose(sv["t_sim_s"].iloc[1:], np.arange(4) * per)
    ps = rows["plan_solve"].to_numpy()
    t = rows["t"].to_numpy()
    for j in range(1, 5):
        first = t[np.flatnonzero(ps == j)[0]]
        assert first == pytest.approx(j * per, abs=1e-9)
    assert ps[-1] == 4
    w = sm["wall"]
    assert w["p95_over_period"] == pytest.approx(w["solve_p95_s"] / per)
    assert w["cpu_p95_over_period"] == pytest.approx(w["cpu_p95_s"] / per)
    # the loop's work per period: the window's move and warm start, the solve, the plan sampled
    loop = (sv["prep_wall_s"] + sv["wall_s"] + sv["dense_wall_s"]).iloc[1:]
    assert (sv["prep_wall_s"] > 0).all() and (sv["dense_wall_s"].iloc[1:] > 0).all()
    assert w["loop_p95_s"] == pytest.approx(np.percentile(loop, 95)) and w["loop_p95_s"] > w["solve_p95_s"]
    assert w["loop_p95_over_period"] == pytest.approx(w["loop_p95_s"] / per)


def test_a_failed_solve_keeps_the_previous_plan(quick_reg, quick_grasp):
    """One iteration per solve and an acceptance threshold no iterate meets: every solve in the
    loop fails, is counted and installs nothing; the first window's plan runs on."""
    from rich_ocp.ocp.mpc_stage import run_mpc

    cfg = _cfg("ocp.mpc.max_iter=1", "ocp.mpc.accept_violation=1e-15")
    pb = _problem(cfg, quick_reg, quick_grasp)
    out = run_mpc(pb, cfg, max_solves=3)
    sm, sv = out["summary"], out["solves"]
    assert sm["solves"]["failed"] == 3 and sm["solves"]["used"] == 0, sv
    assert (sv["status"].iloc[1:] == "Maximum_Iterations_Exceeded").all()
    assert (out["rows"]["plan_solve"].to_numpy() == 0).all()


def test_a_stalled_monotone_solve_is_solved_again_with_the_adaptive_update(quick_reg, quick_grasp):
    """The monotone barrier from mu_init = 1 does not always reach the tolerance within the
    10-iteration cap, and no capped iterate is accepted: such a solve is solved again from the
    same start with IPOPT's adaptive update, which converges; both calls are counted and the
    plan is used. A solve the monotone barrier finishes has no second call."""
    from rich_ocp.ocp.mpc_stage import run_mpc

    cfg = _cfg("ocp.mpc.mu_init=1.0", "ocp.mpc.accept_violation=1e-15")
    pb = _problem(cfg, quick_reg, quick_grasp)
    out = run_mpc(pb, cfg, max_solves=4)
    sm, sv = out["summary"], out["solves"].iloc[1:]
    fb = sv[sv["fallback"]]
    assert len(fb) >= 1 and sm["solves"]["fallback"] == len(fb), sv
    assert sv["used"].all() and not sv["failed"].any()
    assert (sv["status"] == "Solve_Succeeded").all()
    assert (fb["iterations"] > cfg.ocp.mpc.max_iter).all()      # both calls counted
    assert (sv[~sv["fallback"]]["iterations"] <= cfg.ocp.mpc.max_iter).all()
    assert not out["solves"]["fallback"].iloc[0]                # the first window: the cold solver


def test_the_window_starts_at_the_given_state(quick_reg, quick_grasp):
    from rich_ocp.ocp.mpc import MPC, cold_z_guess

    cfg = _cfg()
    pb = _problem(cfg, quick_reg, quick_grasp)
    M = MPC.build(pb)
    x0 = np.concatenate([pb.q_start[M.win.jr] + 0.01, [0.05, -0.02, 0.01]])
    out, rec = M.solve(0.1, x0, cold_z_guess(pb))
    assert out["ok"], rec.status
    assert np.abs(out["sol"].X[0] - x0).max() <= 1e-9
    assert M.win.t[0] == pytest.approx(0.1) and M.win.t[-1] == pytest.approx(0.1 + cfg.ocp.mpc.horizon_s)


def test_the_window_degree_and_either_barrier_update_reach_the_same_plan(quick_reg, quick_grasp):
    """``ocp.mpc.degree`` sets the window's nodes per interval (null: ``ocp.degree``); the warm
    solve's barrier update (monotone from ``mu_init``, or IPOPT's adaptive one) changes the path
    to the window's optimum, not the optimum: the same objective and plan within the tolerance."""
    from rich_ocp.ocp.mpc import MPC, cold_z_guess

    res = {}
    for deg, mu in (("2", "monotone"), ("2", "adaptive"), ("null", "monotone")):
        cfg = _cfg(f"ocp.mpc.degree={deg}", f"ocp.mpc.mu_strategy={mu}")
        pb = _problem(cfg, quick_reg, quick_grasp)
        M = MPC.build(pb)
        assert M.win.d == (cfg.ocp.degree if deg == "null" else 2)
        zg = cold_z_guess(pb)
        out0, _ = M.solve(0.0, M.win.state_of(pb.q_start, np.zeros(12)), zg)
        M.accept(out0)
        x1 = out0["sol"].X[M.shift]                 # the plan's own state one period on
        out, rec = M.solve(M.shift * M.win.h, x1, zg)
        assert out["ok"] and rec.warm and rec.status == "Solve_Succeeded", rec
        res[(deg, mu)] = (rec.objective, out["sol"].X)
    (j_m, X_m), (j_a, X_a) = res[("2", "monotone")], res[("2", "adaptive")]
    assert j_m == pytest.approx(j_a, rel=1e-5)
    assert np.abs(X_m - X_a).max() <= 1e-5
    assert res[("null", "monotone")][1].shape == X_m.shape      # the same knots, more nodes


def test_the_period_must_be_whole_knot_intervals():
    from rich_ocp.core.errors import ConfigError

    with pytest.raises(ConfigError, match="rate_hz"):
        _cfg("ocp.mpc.rate_hz=30")


def test_mpc_stage_writes_its_outputs(tmp_path, quick_reg_file, quick_grasp_file):
    import subprocess
    import sys

    out = tmp_path / "mpc"
    r = subprocess.run([sys.executable, "-m", "rich_ocp.cli", "mpc", "--path", "triangle", "--registration",
                        str(quick_reg_file), "--grasp", str(quick_grasp_file), "--max-solves", "2",
                        *sum((["--config", str(c)] for c in QUICK), []), "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert {p.name for p in out.iterdir()} >= {"log.csv", "solves.csv", "summary.json"}
    sm = json.loads((out / "summary.json").read_text())
    assert sm["solves"]["count"] == 2 and sm["held"]
