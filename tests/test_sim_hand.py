"""Hand mode (rich_ocp/sim/hand_mode.py): the torque-controlled hand holds the pen through real
contacts only, the slip measure is a real relative velocity, the contact model's creep is what
the config's impratio claims, good grasps (the optimum and others) are held, and failures are
reported, not hidden. Quick sizes (a short path, a 1 s hold) on the session's quick
registration with the quick grasp stage's optimum (tests/conftest.py; never results/)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rich_ocp import config as C
from rich_ocp import paths as P
from rich_ocp import sim
from rich_ocp.model.hand import ik_tip
from rich_ocp.sim.schema import STATUS_CODES, csv_columns
from tests.conftest import QUICK, quick_inputs

DEFAULT = [QUICK[0]]


@pytest.fixture(scope="module")
def setup(quick_reg, quick_grasp):
    """Default config, the quick registration and grasp optimum, a 6 mm triangle."""
    cfg = C.load_config(DEFAULT)
    paper = P.PaperFrame.from_normal(quick_reg.pen_tip, quick_reg.paper_normal, cfg.sim.paper_x_hint)
    spec = P.parse_path_spec({"name": "short", "kind": "triangle", "side_mm": 6.0})
    plan = P.plan(spec, P.WritingConfig(), paper, 0.001)
    return cfg, quick_inputs(cfg, quick_reg, quick_grasp, plan=plan)


def _hold(plan, seconds):
    """The plan's first point held still for ``seconds`` (pen down)."""
    n = int(round(seconds / plan.dt))
    z = np.zeros((n, 3))
    return dataclasses.replace(
        plan, name="hold", t=np.arange(n) * plan.dt, pos=np.repeat(plan.pos[:1], n, 0), vel=z, acc=z.copy(),
        pen_down=np.ones(n, bool), stroke=np.zeros(n, int), paper_xy=np.repeat(plan.paper_xy[:1], n, 0),
        height_mm=np.zeros(n))


def _with(cfg, **hand):
    return C.from_dict(C.deep_merge(cfg.to_dict(), {"sim": {"hand": hand}}))


def test_config_block_reaches_the_scene(setup):
    from rich_ocp.sim.scene import build_scene

    cfg, inp = setup
    for c in (cfg, C.load_config(DEFAULT, ["sim.hand.impratio=30", "sim.hand.cone=pyramidal",
                                           "sim.hand.armature=0.002"])):
        m = build_scene(inp.desc, inp.reg, c, "hand").model
        assert m.opt.impratio == c.sim.hand.impratio
        assert (m.opt.cone == 0) == (c.sim.hand.cone == "pyramidal")
        j = m.joint("index_j2").id
        assert m.dof_armature[m.jnt_dofadr[j]] == c.sim.hand.armature
        assert m.dof_damping[m.jnt_dofadr[j]] == c.sim.hand.damping
    with pytest.raises(C.ConfigError, match=r"sim\.hand\.contact_timeconst|hand\.contact_timeconst"):
        C.load_config(DEFAULT, ["sim.hand.contact_timeconst=0.0006"])


def test_sliding_velocity_is_the_relative_contact_velocity(setup):
    """Fingers at the grasp's posture touching the pen, the pen given a known twist: the sensed
    sliding velocity of each fingertip w.r.t. the pen is minus the pen's velocity at the
    contact point, tangential part (the hand is at rest); the sensed contacts, forces and pose
    are MuJoCo's own (mj_contactForce summed by hand)."""
    import casadi as ca
    import mujoco

    from rich_ocp.sim import env
    from rich_ocp.sim.hand_mode import sensing
    from rich_ocp.sim.scene import build_scene

    cfg, inp = setup
    sc = build_scene(inp.desc, inp.reg, cfg, "hand")
    m, d = sc.model, mujoco.MjData(sc.model)
    g = inp.grasp
    centres = env.sphere_centres(g.contacts, inp.reg.pen_tip, inp.reg.pen_axis, float(inp.desc.tip_radius) - 2e-4)
    for i, f in enumerate(sc.fingers):
        q, res = ik_tip(inp.desc, f, centres[i], g.q[i])
        assert res < 1e-6
        d.qpos[sc.qadr[4 * i:4 * i + 4]] = q
    z = np.asarray(inp.reg.pen_axis, float)            # the pen starts at its registered pose (qpos0)
    v = 0.01 * z + 0.004 * np.cross(z, [0.0, 0.0, 1.0])
    w_local = np.array([0.0, 0.0, 3.0])
    d.qvel[sc.pen_dadr:sc.pen_dadr + 3] = v
    d.qvel[sc.pen_dadr + 3:sc.pen_dadr + 6] = w_local
    mujoco.mj_forward(m, d)
    sens = ca.SX.sym("s", m.nsensordata)
    out = sensing(ca, sc, sens, ca.SX.zeros(3, 3))
    fn = ca.Function("sense", [sens], [ca.vertcat(*out["have"]), ca.vertcat(*out["pts"]), ca.vertcat(*out["fm"]),
                                       ca.vertcat(*out["v_slide"]), out["x"], ca.reshape(out["R"], 9, 1)])
    have, pts, fm, vs, x, Rv = (np.asarray(a).reshape(-1) for a in fn(d.sensordata))
    assert have.all()
    np.testing.assert_allclose(x, d.xpos[sc.pen_body], atol=1e-15)
    np.testing.assert_allclose(Rv.reshape(3, 3, order="F"), d.xmat[sc.pen_body].reshape(3, 3), atol=1e-12)
    Rm = d.xmat[sc.pen_body].reshape(3, 3)
    w = Rm @ w_local
    pts, fm, vs = pts.reshape(3, 3), fm.reshape(3, 3), vs.reshape(3, 3)
    c6 = np.zeros(6)
    for i in range(3):
        r = pts[i] - x
        nrm = r - (r @ Rm[:, 2]) * Rm[:, 2]
        nrm /= np.linalg.norm(nrm)
        v_pen = v + np.cross(w, pts[i] - x)
        np.testing.assert_allclose(vs[i], -(v_pen - (v_pen @ nrm) * nrm), atol=2e-4 * np.linalg.norm(v_pen) + 1e-9)
        # the force on the pen from MuJoCo's contacts of this finger's distal body, by hand
        F = np.zeros(3)
        for c in range(d.ncon):
            g1, g2 = int(d.contact.geom1[c]), int(d.contact.geom2[c])
            if sc.pen_geom not in (g1, g2):
                continue
            other = g2 if g1 == sc.pen_geom else g1
            if m.geom_bodyid[other] != sc.distal_body[i]:
                continue
            mujoco.mj_contactForce(m, d, c, c6)
            fw = d.contact.frame[c].reshape(3, 3).T @ c6[:3]
            F += -fw if g1 == sc.pen_geom else fw
        np.testing.assert_allclose(fm[i], F, atol=1e-12)


def test_short_run_holds_pen_and_reports_forces(setup):
    cfg, inp = setup
    run = sim.simulate(inp, _with(cfg, record_hz=10), mode="hand", rich=True)
    s = run.summary
    assert s["status"] == "ok", s["failure_reason"]
    assert s["status_code"] == 0 and s["completed"]
    assert s["rms_tip_error_mm"] <= 0.3
    assert s["lp_fallbacks"] == 0 and s["torque_clipped_steps"] == 0
    df = run.rows
    assert list(df.columns) == csv_columns("hand")
    assert len(df) == len(inp.plan.t)
    assert (df["n_contacts"] == 3).mean() > 0.99
    assert s["link_contact_steps"] == 0
    fm = df[["fm1", "fm2", "fm3"]].to_numpy()
    assert np.all(np.isfinite(fm)) and np.all(fm.mean(axis=0) > 0.5)
    # the hand applies the commanded forces: measured total within 25 % of the LP's on average
    ratio = df[["fm1", "fm2", "fm3"]].sum(axis=1).mean() / df[["f1", "f2", "f3"]].sum(axis=1).mean()
    assert 0.75 < ratio < 1.25, ratio
    assert s["max_slip_mm"] < 1.0 and s["max_contact_drift_mm"] < 2.0
    assert run.frames_qpos.shape[0] == len(run.frames_t) > 0


def test_creep_falls_with_impratio(setup):
    """MuJoCo's soft friction lets a squeezed pen creep along the fingertips at a rate that
    falls with impratio (``rich_ocp/sim/hand_mode.py``'s docstring, ``benchmarks/hand_creep.py``);
    the default keeps a 1 s hold's sliding far below the slip threshold. Measured: net
    sliding of the worst fingertip over the last 0.6 s."""
    cfg, inp = setup
    hold = dataclasses.replace(inp, plan=_hold(inp.plan, 1.0))
    rates = {}
    for ir in (10.0, cfg.sim.hand.impratio):
        df = sim.simulate(hold, _with(cfg, impratio=ir, record_hz=0), mode="hand").rows
        sel = df["t"].to_numpy() > 0.4
        t = df["t"].to_numpy()[sel]
        rates[ir] = max(np.polyfit(t, df[f"slip{i}"].to_numpy()[sel], 1)[0] for i in (1, 2, 3))
    assert cfg.sim.hand.impratio >= 30
    assert rates[cfg.sim.hand.impratio] < 0.15, rates          # mm/s
    assert rates[10.0] > 2.0 * rates[cfg.sim.hand.impratio], rates


@pytest.mark.parametrize("how", ["zero_grip", "tiny_mu", "creep_past_threshold"])
def test_failure_is_reported_not_hidden(setup, how):
    """No grip drops the pen; mu = 0.02 lets it slide out; with impratio 10 the fingertips
    creep past a 0.1 mm slip threshold: each ends the run with a non-zero status."""
    cfg, inp = setup
    kw = {}
    if how == "zero_grip":
        kw["zero_grip"] = True
        c = _with(cfg, record_hz=0)
    elif how == "tiny_mu":
        c = C.from_dict(C.deep_merge(_with(cfg, record_hz=0).to_dict(), {"friction": {"mu": 0.02}}))
    else:
        c = _with(cfg, impratio=10.0, slip_mm=0.1, record_hz=0)
    run = sim.simulate(inp, c, mode="hand", rich=True, **kw)
    s = run.summary
    expected = {"zero_grip": ("dropped",), "tiny_mu": ("dropped", "slip"), "creep_past_threshold": ("slip",)}[how]
    assert s["status"] in expected, s
    assert s["status_code"] == STATUS_CODES[s["status"]] != 0
    assert not s["completed"] and s["failure_reason"]
    assert s["slip_events"] + s["drop_events"] == 1
    assert len(run.rows) == s["steps"] < len(inp.plan.t)


def test_quick_run_keeps_paper_and_palm_contacts(setup):
    """RICH's physics in hand mode: while the pen is down its tip stays on the writing plane
    (±0.15 mm) and, while RICH is active, the palm carries force (the reaction RICH counts on)
    that follows the predicted ξ*. Heights are measured against the registration's paper plane
    independently of the summary."""
    cfg, inp = setup
    run = sim.simulate(inp, _with(cfg, record_hz=0), mode="hand", rich=True)
    s, df = run.summary, run.rows
    assert s["status"] == "ok", s["failure_reason"]
    n = np.array(inp.reg.paper_normal, float)
    n /= np.linalg.norm(n)
    h = (df[["tip_x", "tip_y", "tip_z"]].to_numpy() - np.asarray(inp.reg.paper_origin, float)) @ n * 1e3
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


def test_a_non_optimal_grasp_is_held(setup, quick_grasp_file):
    """Not only the optimum: the grasp stage's next holdable sample (the stage's own statement of
    the grasps the writing controller can hold) writes the short triangle too, within 0.3 mm RMS,
    with all three fingertips on the pen."""
    import pandas as pd

    from rich_ocp.sim.inputs import grasp_sample

    cfg, inp = setup
    samples = pd.read_csv(quick_grasp_file.parent / "samples.csv").dropna(subset=["q_g"])
    samples = samples[samples["holdable"] == 1]
    sid = int(samples.sort_values(["q_g", "sample_id"], ascending=[False, True]).iloc[1]["sample_id"])
    assert sid != inp.grasp.sample_id
    g = grasp_sample(inp.reg, quick_grasp_file.parent, sid)
    run = sim.simulate(dataclasses.replace(inp, grasp=g), _with(cfg, record_hz=0), mode="hand", rich=True)
    s = run.summary
    assert s["status"] == "ok", s["failure_reason"]
    assert s["rms_tip_error_mm"] <= 0.3, s["rms_tip_error_mm"]
    assert (run.rows["n_contacts"] == 3).all()
    assert s["contacts_source"] == f"grasp sample {sid}"
