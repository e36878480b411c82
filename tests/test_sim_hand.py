"""Hand mode (rich_ocp.sim_hand): the torque-controlled hand holds the pen through real
contacts only, the slip measure is a real relative velocity, the contact model's creep is
what the config's impratio claims, and failures are reported, not hidden. Quick sizes
(a short path, a 1 s hold) on the session's quick registration (tests/conftest.py) with the
quick grasp stage's optimum computed here (never results/)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from rich_ocp import config as C
from rich_ocp import paths as P
from rich_ocp.hand import ik_tip, load_hand_description
from rich_ocp.sim_hand import (
    STATUS_CODES,
    HandScene,
    _ContactReader,
    _sphere_centres,
    config_from,
    csv_columns,
    initial_grasp,
    simulate_hand,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def setup(quick_reg, quick_reg_file, tmp_path_factory):
    """Default config, the session's quick registration, the quick grasp stage's optimum
    (about 1 s; the grasp the workflow gives hand mode), a 6 mm triangle."""
    from rich_ocp import grasp as G

    cfg = C.from_dict(C.merged_dict([ROOT / "configs" / "config.yaml"]))
    desc = load_hand_description(ROOT / cfg.hand.description)
    reg = quick_reg
    out = tmp_path_factory.mktemp("quick_grasp")
    G.run(C.load_config([ROOT / "configs" / "config.yaml", ROOT / "configs" / "quick.yaml"]), out,
          workspace_dir=quick_reg_file.parent)
    grasp = json.loads((out / "summary.json").read_text())
    assert "optimal" in grasp
    paper = P.PaperFrame.from_normal(reg.pen_tip, reg.paper_normal, cfg.sim.paper_x_hint)
    spec = P.parse_path_spec({"name": "short", "kind": "triangle", "side_mm": 6.0})
    plan = P.plan(spec, P.WritingConfig(), paper, 0.001)
    return cfg, desc, reg, plan, grasp


def _hold(plan, seconds):
    """The plan's first point held still for ``seconds`` (pen down)."""
    n = int(round(seconds / plan.dt))
    z = np.zeros((n, 3))
    return dataclasses.replace(
        plan, name="hold", t=plan.t[:n] if len(plan.t) >= n else np.arange(n) * plan.dt,
        pos=np.repeat(plan.pos[:1], n, 0), vel=z, acc=z.copy(), pen_down=np.ones(n, bool),
        stroke=np.zeros(n, int), paper_xy=np.repeat(plan.paper_xy[:1], n, 0), height_mm=np.zeros(n))


def test_config_block_reaches_the_simulation(setup):
    cfg, *_ = setup
    hc = config_from(cfg)
    assert hc.impratio == cfg.sim.hand.impratio and hc.slip_mm == cfg.sim.hand.slip_mm
    assert hc.physics_dt == cfg.sim.physics_dt and hc.control_dt == pytest.approx(1.0 / cfg.sim.control_hz)
    cfg2 = C.load_config([ROOT / "configs" / "config.yaml"], ["sim.hand.kp=3.5", "sim.hand.cone=pyramidal"])
    hc2 = config_from(cfg2)
    assert hc2.kp == 3.5 and hc2.cone == "pyramidal"
    with pytest.raises(C.ConfigError, match=r"sim\.hand\.contact_timeconst"):
        C.load_config([ROOT / "configs" / "config.yaml"], ["sim.hand.contact_timeconst=0.0006"])


def test_sliding_velocity_is_the_relative_contact_velocity(setup):
    """Fingers at the grasp optimum's posture touching the pen, the pen given a known twist: the
    measured sliding velocity of each fingertip w.r.t. the pen is minus the pen's velocity
    at the contact point, tangential part (the hand is at rest)."""
    import mujoco

    cfg, desc, reg, _, grasp = setup
    hc = config_from(cfg)
    sc = HandScene(desc, reg, [0.0, 0.0, 0.0], 1.0, hc)
    m, d = sc.model, mujoco.MjData(sc.model)
    contacts, q_guess = initial_grasp(reg, grasp)
    # fingertip spheres 0.2 mm inside the pen surface at the nominal contacts, so all touch
    centres = _sphere_centres(contacts, np.array(reg.pen_tip, float), np.array(reg.pen_axis, float),
                              sc.tip_radius - 2e-4)
    for i, f in enumerate(sc.fingers):
        q, res = ik_tip(desc, f, centres[i], q_guess[i])
        assert res < 1e-6
        d.qpos[sc.qadr[4 * i:4 * i + 4]] = q
    z = np.array(reg.pen_axis, float)       # the pen starts at its registered pose (qpos0)
    v = 0.01 * z + 0.004 * np.cross(z, [0.0, 0.0, 1.0])      # m/s, along and across the axis
    w_local = np.array([0.0, 0.0, 3.0])                        # rad/s about the pen axis (local z)
    d.qvel[sc.pen_dadr:sc.pen_dadr + 3] = v
    d.qvel[sc.pen_dadr + 3:sc.pen_dadr + 6] = w_local
    mujoco.mj_forward(m, d)
    x, Rm = d.xpos[sc.pen_body].copy(), d.xmat[sc.pen_body].reshape(3, 3).copy()
    pts, fm, have, palm, vs, link_n = _ContactReader(sc).read(d, x, Rm, np.zeros((3, 3)))
    assert have.all() and link_n == 0.0
    w = Rm @ w_local
    for i in range(3):
        v_pen = v + np.cross(w, pts[i] - x)
        # contact normal: radial direction of the pen at the contact
        r = pts[i] - x
        n = r - (r @ Rm[:, 2]) * Rm[:, 2]
        n /= np.linalg.norm(n)
        expected = -(v_pen - (v_pen @ n) * n)
        np.testing.assert_allclose(vs[i], expected, atol=2e-4 * np.linalg.norm(expected) + 1e-9)


def test_short_run_holds_pen_and_reports_forces(setup):
    cfg, desc, reg, plan, grasp = setup
    run = simulate_hand(desc, reg, plan, cfg, rich=True, grasp=grasp, hc=config_from(cfg, record_hz=10))
    s = run.summary
    assert s["status"] == "ok", s["failure_reason"]
    assert s["status_code"] == 0 and s["completed"]
    assert s["rms_tip_error_mm"] <= 2.0
    assert s["lp_fallbacks"] == 0 and s["torque_clipped_steps"] == 0
    df = run.rows
    assert list(df.columns) == csv_columns()
    assert len(df) == len(plan.t)
    # all three fingertips (and only they) touch the pen and the measured forces are reported
    assert (df["n_contacts"] == 3).mean() > 0.99
    assert s["link_contact_steps"] == 0
    fm = df[["fm1", "fm2", "fm3"]].to_numpy()
    assert np.all(np.isfinite(fm)) and np.all(fm.mean(axis=0) > 0.5)
    # the hand applies the commanded forces: measured total within 25 % of the LP's on average
    ratio = df[["fm1", "fm2", "fm3"]].sum(axis=1).mean() / df[["f1", "f2", "f3"]].sum(axis=1).mean()
    assert 0.75 < ratio < 1.25, ratio
    # no sliding to speak of on a 6 mm triangle (the slip threshold is 5 mm)
    assert s["max_slip_mm"] < 1.0 and s["max_contact_drift_mm"] < 2.0
    assert run.frames_qpos.shape[0] == len(run.frames_t) > 0


def test_creep_falls_with_impratio(setup):
    """MuJoCo's soft friction lets a squeezed pen creep along the fingertips at a rate that
    falls with impratio (NOTES, "Practical notes"); the default keeps a 1 s hold's sliding far
    below the slip threshold. Measured: net sliding of the worst fingertip over the last 0.6 s."""
    cfg, desc, reg, plan, grasp = setup
    hold = _hold(plan, 1.0)
    rates = {}
    for ir in (10.0, cfg.sim.hand.impratio):
        df = simulate_hand(desc, reg, hold, cfg, grasp=grasp, hc=config_from(cfg, impratio=ir, record_hz=0)).rows
        sel = df["t"].to_numpy() > 0.4
        t = df["t"].to_numpy()[sel]
        rates[ir] = max(np.polyfit(t, df[f"slip{i}"].to_numpy()[sel], 1)[0] for i in (1, 2, 3))
    assert cfg.sim.hand.impratio >= 30
    assert rates[cfg.sim.hand.impratio] < 0.15, rates          # mm/s
    assert rates[10.0] > 2.0 * rates[cfg.sim.hand.impratio], rates


@pytest.mark.parametrize("how", ["zero_grip", "tiny_mu", "creep_past_threshold"])
def test_failure_is_reported_not_hidden(setup, how):
    """No grip drops the pen; mu = 0.02 lets it slide out; with impratio 10 the fingertips
    creep (~0.5 mm/s) past a 0.1 mm slip threshold: each ends the run with a non-zero status."""
    cfg, desc, reg, plan, grasp = setup
    kw, hk = {}, {"record_hz": 0}
    if how == "zero_grip":
        kw["zero_grip"] = True
    elif how == "tiny_mu":
        cfg = C.from_dict(C.deep_merge(cfg.to_dict(), {"friction": {"mu": 0.02}}))
    else:
        hk.update(impratio=10.0, slip_mm=0.1)
    run = simulate_hand(desc, reg, plan, cfg, rich=True, grasp=grasp, hc=config_from(cfg, **hk), **kw)
    s = run.summary
    expected = {"zero_grip": ("dropped",), "tiny_mu": ("dropped", "slip"), "creep_past_threshold": ("slip",)}[how]
    assert s["status"] in expected, s
    assert s["status_code"] == STATUS_CODES[s["status"]] != 0
    assert not s["completed"] and s["failure_reason"]
    assert s["slip_events"] + s["drop_events"] == 1
    assert len(run.rows) == s["steps"] < len(plan.t)


def test_quick_run_keeps_paper_and_palm_contacts(setup):
    """RICH's physics in hand mode: while the pen is down its tip stays on the writing plane
    (±0.15 mm; the tip sphere's contact time constant gives ~0.03 mm) and, while RICH is
    active, the palm carries force (the reaction RICH counts on) that follows the predicted ξ*.
    Heights are measured against the registration's paper plane independently of the summary."""
    cfg, desc, reg, plan, grasp = setup
    run = simulate_hand(desc, reg, plan, cfg, rich=True, grasp=grasp, hc=config_from(cfg, record_hz=0))
    s, df = run.summary, run.rows
    assert s["status"] == "ok", s["failure_reason"]
    n = np.array(reg.paper_normal, float)
    n /= np.linalg.norm(n)
    h = (df[["tip_x", "tip_y", "tip_z"]].to_numpy() - np.array(reg.paper_origin, float)) @ n * 1e3
    down = df["pen_down"].to_numpy() > 0.5
    assert down.all()
    assert s["paper_contact_fraction"] == pytest.approx(np.mean(np.abs(h[down]) <= 0.15))
    assert s["paper_contact_fraction"] >= 0.95, s
    assert s["tip_height_max_abs_mm"] < 0.3, s
    xi_m, xi_p = df["xi_meas"].to_numpy(), df["xi_pred"].to_numpy()
    active = xi_p > 0
    assert active.mean() > 0.9 and s["rich_active_fraction"] > 0.9
    assert s["palm_contact_fraction"] == pytest.approx(np.mean(xi_m[active] > 1e-3), abs=0.02)
    assert s["palm_contact_fraction"] >= 0.9, s
    # the measured reaction is RICH's: on average within 30 % of the predicted ξ*
    assert abs(np.mean(xi_m[active]) / np.mean(xi_p[active]) - 1.0) < 0.3, s
    assert np.isfinite(s["xi_corr"])
