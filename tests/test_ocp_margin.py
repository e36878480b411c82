"""The plan's safety margin (rich_ocp/ocp/margin.py) at quick sizes: with a friction margin
and a normal-force floor the optimum keeps both on the dense trajectory (the control period,
not only at the rows' points); with both keys 0 the NLP has no margin rows or parameters; the
assembled derivatives of the margin rows are exact (pyramid and cone)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import QUICK

MARGIN_N = 0.25
FLOOR_N = 0.6
# The rows hold at 8 evenly spaced points per interval and at the nodes; between them the
# margin of f(t) = f0(t) + B(t) z(t) dips by its curvature. Measured at the quick triangle's
# knot spacing (127 ms, points 18 ms apart): 0.0053 N below the margin at 0.25 and at 1 N.
# 0.01 N is above that and far below the margin asked for.
DENSE_TOL_N = 0.01


def _setup(cfg, reg, grasp, N=None, path="triangle"):
    from rich_ocp.ocp import guess as G
    from rich_ocp.ocp.problem import build_problem
    from rich_ocp.ocp.transcription import make_transcription
    from rich_ocp.sim.inputs import initial_grasp, make_plan

    plan = make_plan(cfg, reg, path)
    gr = initial_grasp(reg, grasp)
    pb = build_problem(cfg, reg, plan, gr.contacts, gr.q)
    tr = make_transcription(pb, N)
    Zn, _ = G.z_guess(pb, tr.nodes, None, "no LP run in the tests")
    return pb, tr, tr.guess(Zn)


def _cfg(*overrides):
    from rich_ocp import config as C

    return C.load_config(QUICK, list(overrides))


def test_margin_and_floor_hold_on_the_dense_grid(quick_reg, quick_grasp):
    from rich_ocp.ocp import margin
    from rich_ocp.ocp.dense import dense_trajectory
    from rich_ocp.ocp.solver import solve
    from rich_ocp.ocp.verify import residuals

    cfg = _cfg(f"ocp.min_friction_margin_N={MARGIN_N}", f"ocp.min_normal_force_N={FLOOR_N}")
    pb, tr, sol0 = _setup(cfg, quick_reg, quick_grasp)
    res = solve(tr, tr.build(), sol0, solver="ipopt")
    assert res.success, res.status
    v = residuals(tr, res.w, res.g)
    assert v["max_violation"] <= 1e-8 and v["min_margin_rows"] >= -1e-8, v
    traj = dense_trajectory(tr, res.sol)                  # the control period: ~75 samples per interval
    m = margin.measure(pb, traj)
    assert m["samples"] > 50 * tr.N
    assert m["min_friction_margin_design_mu_N"] >= MARGIN_N - DENSE_TOL_N, m
    assert m["min_normal_force_N"] >= FLOOR_N - DENSE_TOL_N, m
    # the margin is the design coefficient's: the physical mu's margin is larger still
    assert m["min_friction_margin_mu_N"] >= m["min_friction_margin_design_mu_N"]


def test_without_margin_the_nlp_is_unchanged(quick_reg, quick_grasp):
    """Both keys 0: no margin group, and exactly the head, node and first-stage parameters."""
    from rich_ocp.ocp import margin
    from rich_ocp.ocp.declaration import HEAD, NODE

    cfg = _cfg()
    pb, tr, _ = _setup(cfg, quick_reg, quick_grasp)
    assert not margin.active(pb) and margin.n_params(tr) == 0
    _, _, groups = tr.bounds_g()
    assert "margin" not in {g[0] for g in groups}
    assert len(tr.stage_params()) == tr.N * (HEAD.size + NODE.size * tr.d) + 3
    on = _cfg("ocp.min_normal_force_N=0.1")
    pb1, tr1, _ = _setup(on, quick_reg, quick_grasp)
    n_pts = len(margin.points(tr1))
    assert n_pts == 8 + tr1.d                               # the Legendre nodes are inside the intervals
    assert len(tr1.stage_params()) == len(tr.stage_params()) + tr1.N * n_pts * margin.n_point_params(tr1)
    lbg, _, groups1 = tr1.bounds_g()
    rows = [b - a for name, _k, a, b in groups1 if name == "margin"]
    assert rows == [n_pts * 3] * tr1.N                      # one floor row per contact and point


@pytest.mark.parametrize("model", ["pyramid", "cone"])
def test_margin_rows_derivatives_are_exact(model, quick_reg, quick_grasp):
    """The assembled Jacobian and Hessian with the margin rows equal CasADi's AD of the
    interpreted NLP (the cone's margin rows are quadratic: their Hessian is assembled)."""
    import casadi as ca

    cfg = _cfg("ocp.min_friction_margin_N=0.3", "ocp.min_normal_force_N=0.2", f"friction.model={model}")
    _, tr, sol0 = _setup(cfg, quick_reg, quick_grasp, N=3)
    nlp = tr.build(compile=False)
    F = nlp.functions
    p = tr.stage_params()
    rng = np.random.default_rng(5)
    x = tr.pack(sol0) + 1e-3 * rng.normal(size=nlp.nw)
    lg = rng.normal(size=nlp.ngt)
    w, pp, lf, lgs = ca.MX.sym("w", nlp.nw), ca.MX.sym("p", nlp.np_total), ca.MX.sym("lf"), ca.MX.sym("lg", nlp.ngt)
    f, g = F["nlp"](w, pp)
    L = lf * f + ca.dot(lgs, g)
    ad = ca.Function("ad", [w, pp, lf, lgs], [ca.jacobian(g, w), ca.hessian(L, w)[0]])
    J, H = (np.asarray(v) for v in ad(x, p, 0.7, lg))
    assert np.allclose(np.asarray(F["nlp_jac_g"](x, p)[1]), J, rtol=0, atol=1e-10 * max(1, np.abs(J).max()))
    assert np.allclose(np.asarray(F["nlp_hess_l"](x, p, 0.7, lg)[1]), H, rtol=0, atol=1e-10 * np.abs(H).max())
    _, _, groups = tr.bounds_g()
    assert any(name == "margin" for name, *_ in groups)


def test_the_margin_study_writes_its_table_and_summary(tmp_path, quick_reg_file, quick_grasp_file):
    """``rich-ocp ocp-margin`` (the rule behind fig_ocp_margin) at quick sizes, two margins on the
    triangle: both outputs the workflow declares (table.csv, summary.json), one row per margin,
    the effort rising with the margin and the dense margin reached (within DENSE_TOL_N)."""
    import json
    import subprocess
    import sys

    import pandas as pd

    out = tmp_path / "ocp_margin"
    p = subprocess.run(
        [sys.executable, "-m", "rich_ocp.cli", "ocp-margin", "--paths", "triangle", "--margins", "0", str(MARGIN_N),
         "--config", str(QUICK[0]), "--config", str(QUICK[1]), "--registration", str(quick_reg_file),
         "--grasp", str(quick_grasp_file), "--set", "ocp.guess=ik_lp", "--out", str(out), "-q"],
        capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr[-2000:]
    df = pd.read_csv(out / "table.csv")
    sm = json.loads((out / "summary.json").read_text())
    assert list(df["margin_N"]) == [0.0, MARGIN_N] and df["success"].all() and sm["n_failed"] == 0
    assert df["effort_ratio"].iloc[1] > 1.0
    assert df["min_friction_margin_design_mu_N"].iloc[1] >= MARGIN_N - DENSE_TOL_N
    assert len(sm["rows"]) == 2
