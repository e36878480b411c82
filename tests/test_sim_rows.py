"""Every logged row can be recomputed from the row alone (docs/data.md): the geometry the controller
used is in the row (contacts ``p1..p3``, ``com``, ``tip``, ``pr``, ``xo``), so ``xi_pred`` (eq. 6)
and the equilibrium of the fingertip forces with the reduced wrench, ``G_f f = w̃`` (eqs. 7-8,
19), follow from the written CSV to 1e-9 — in object and in hand mode. Also: the native and the
Python steppers give the same rows."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from rich_ocp import config as C
from rich_ocp.core import rich
from rich_ocp import sim
from tests.conftest import QUICK, quick_inputs


def _vec(row, names):
    return row[names].to_numpy(float)


def _check_rows(df, stride=1):
    worst_xi, worst_eq, n = 0.0, 0.0, 0
    for k in range(0, len(df), stride):
        row = df.iloc[k]
        P = _vec(row, [f"p{i}{a}" for i in (1, 2, 3) for a in "xyz"]).reshape(3, 3)
        com = _vec(row, ["com_x", "com_y", "com_z"])
        tip = _vec(row, ["tip_x", "tip_y", "tip_z"])
        wd = _vec(row, [f"wd{i}" for i in range(6)])
        p_r = _vec(row, ["pr_x", "pr_y", "pr_z"])
        x_o = _vec(row, ["xo_x", "xo_y", "xo_z"])
        f = _vec(row, [f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"])
        # eq. (6) from the row's geometry (rich.xi_star: the project's reference implementation)
        p_c = P.mean(axis=0)
        xi = float(rich.xi_star(wd, tip, p_c, p_r, x_o))
        xi_used = float(row["xi_pred"])
        if xi_used > 0:                               # the rich variant used xi*; norich logs 0
            worst_xi = max(worst_xi, abs(xi - xi_used))
        w_t = wd - rich.reaction_wrench(xi_used, com, p_r, x_o)          # eqs. (7-8)
        G = rich.grasp_matrix(P, com)
        worst_eq = max(worst_eq, float(np.abs(G @ f - w_t).max()))
        n += 1
    return worst_xi, worst_eq, n


@pytest.fixture(scope="module")
def runs(quick_reg, quick_grasp, tmp_path_factory):
    """Quick object (triangle) and hand (short triangle) runs with RICH, written as CSV."""
    from rich_ocp import paths as P

    out = tmp_path_factory.mktemp("rows")
    cfg = C.load_config(QUICK)
    ro = sim.simulate(quick_inputs(cfg, quick_reg), cfg, mode="object", rich=True)
    paper = P.PaperFrame.from_normal(quick_reg.pen_tip, quick_reg.paper_normal, cfg.sim.paper_x_hint)
    plan = P.plan(P.parse_path_spec({"name": "short", "kind": "triangle", "side_mm": 6.0}), P.WritingConfig(),
                  paper, 0.001)
    rh = sim.simulate(quick_inputs(cfg, quick_reg, quick_grasp, plan=plan), cfg, mode="hand", rich=True)
    for name, r in (("object", ro), ("hand", rh)):
        assert r.summary["status"] == "ok", r.summary["failure_reason"]
        r.rows.to_csv(out / f"{name}.csv", index=False, float_format="%.17g")
    return out, cfg, quick_reg


@pytest.mark.parametrize("mode", ["object", "hand"])
def test_rows_recompute_xi_and_equilibrium(runs, mode):
    out, _, _ = runs
    df = pd.read_csv(out / f"{mode}.csv")
    assert (df["xi_pred"] > 0).mean() > 0.5            # RICH is active on most rows
    worst_xi, worst_eq, n = _check_rows(df)
    assert n == len(df) > 500
    assert worst_xi <= 1e-9, worst_xi
    assert worst_eq <= 1e-9, worst_eq


def test_the_check_detects_a_wrong_row(runs):
    out, _, _ = runs
    df = pd.read_csv(out / "hand.csv").iloc[:50].copy()
    df.loc[10, "pr_x"] += 1e-4                         # a palm contact point the controller did not use
    worst_xi, worst_eq, _ = _check_rows(df)
    assert max(worst_xi, worst_eq) > 1e-7


@pytest.mark.parametrize("mode", ["object", "hand"])
def test_native_and_python_steppers_agree(quick_reg, quick_grasp, mode, monkeypatch):
    """The compiled step (C glue, compiled CasADi, C simplex) and the Python step (interpreted
    CasADi functions, the Python simplex) on the same 0.3 s: the same rows."""
    from rich_ocp.core import codegen

    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    cfg = C.load_config(QUICK)
    inp = quick_inputs(cfg, quick_reg, quick_grasp if mode == "hand" else None)
    n = 300
    pl = inp.plan
    short = dataclasses.replace(pl, t=pl.t[:n], pos=pl.pos[:n], vel=pl.vel[:n], acc=pl.acc[:n],
                                pen_down=pl.pen_down[:n], stroke=pl.stroke[:n], paper_xy=pl.paper_xy[:n],
                                height_mm=pl.height_mm[:n])
    inp = dataclasses.replace(inp, plan=short)
    native = sim.simulate(inp, cfg, mode=mode)
    assert native.summary["stepper"] == "native"
    monkeypatch.setenv("RICH_OCP_NO_COMPILE", "1")      # interpreted CasADi, the Python simplex
    py = sim.simulate(inp, cfg, mode=mode)
    assert py.summary["stepper"] == "python"
    a, b = native.rows, py.rows
    assert list(a.columns) == list(b.columns) and len(a) == len(b) == n
    assert (a["lp_status"] == b["lp_status"]).all()
    num = [c for c in a.columns if c not in ("lp_status", "pen_down")]
    A, B = a[num].to_numpy(float), b[num].to_numpy(float)
    assert np.all(np.isnan(A) == np.isnan(B))
    diff = np.where(np.isnan(A), 0.0, np.abs(A - B)).max(axis=0)
    assert diff.max() <= 1e-9, dict(zip(num, diff))
