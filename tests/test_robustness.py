"""Model error (rich_ocp/sim/plant.py, rich_ocp/study/robustness.py) at quick sizes: a plant
changes the MuJoCo scene and nothing of the controllers' model; the nominal plant is the
nominal scene; the torque noise is seeded and applied to the writing joints only; one
model-error case per controller (the hand-mode RICH LP, the OCP replay, the MPC) holds the pen."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import QUICK, quick_inputs


@pytest.fixture(scope="module")
def setup(quick_reg, quick_grasp):
    from rich_ocp import config as C

    cfg = C.load_config(QUICK)
    return cfg, quick_inputs(cfg, quick_reg, quick_grasp)


@pytest.fixture(scope="module")
def ocp_plan(setup):
    """The quick triangle's OCP, solved once on the nominal model (the replay's and the MPC's)."""
    from rich_ocp.study.robustness import _OcpPlan

    cfg, inp = setup
    return _OcpPlan(cfg, inp, None)


def _model_arrays(m):
    return {k: np.array(getattr(m, k)) for k in ("body_mass", "body_inertia", "geom_size", "geom_pos",
                                                  "geom_friction", "site_pos")}


def test_the_plant_differs_and_the_model_does_not(setup):
    import mujoco

    from rich_ocp.core import rich
    from rich_ocp.sim import hand_mode
    from rich_ocp.sim.plant import Plant, tip_offsets_along_axis
    from rich_ocp.sim.scene import build_scene

    cfg, inp = setup
    reg = inp.reg
    nominal = hand_mode.session(inp, cfg)
    # the nominal plant builds the nominal scene
    same = build_scene(inp.desc, reg, cfg, "hand", plant=Plant())
    for k, v in _model_arrays(nominal.scene.model).items():
        assert np.array_equal(v, _model_arrays(same.model)[k]), k
    d = mujoco.MjData(nominal.scene.model)
    d.qpos[nominal.scene.qadr] = np.asarray(inp.grasp.q, float).reshape(-1)
    mujoco.mj_kinematics(nominal.scene.model, d)
    off = tip_offsets_along_axis(nominal.scene, d, 1e-3)
    plant = Plant(pen_mass_scale=1.5, mu_scale=0.7, pen_radius_delta_m=0.5e-3, tip_offset_m=off)
    ses = hand_mode.session(inp, cfg, plant=plant)
    m, m0, sc = ses.scene.model, nominal.scene.model, ses.scene
    # the plant
    assert m.body_mass[sc.pen_body] == pytest.approx(1.5 * float(reg.pen_mass))
    assert m.geom_size[sc.pen_geom, 0] == pytest.approx(float(reg.pen_radius) + 0.5e-3)
    assert m.geom_friction[sc.pen_geom, 0] == pytest.approx(0.7 * cfg.friction.mu)
    for i, f in enumerate(sc.fingers):
        g, s = m.geom(f"{f}_tip").id, m.site(f"{f}_tip_site").id
        assert m.geom_friction[g, 0] == pytest.approx(0.7 * cfg.friction.mu)
        assert np.allclose(m.geom_pos[g] - m0.geom_pos[g], off[i], atol=1e-15)
        assert np.array_equal(m.site_pos[s], m0.site_pos[s])          # the model's sphere centre
        # the offset moves the contact 1 mm along the pen's axis at the grasp's posture
        R = d.xmat[sc.distal_body[i]].reshape(3, 3)
        moved = R @ np.asarray(off[i])
        assert np.linalg.norm(moved) == pytest.approx(1e-3)
        assert abs(moved @ d.xmat[sc.pen_body].reshape(3, 3)[:, 2]) == pytest.approx(1e-3)
    # the controller's model: the pen, the friction, the LP's weights and the reference are the nominal ones
    pen, pen0 = ses.info["pm"].pen, nominal.info["pm"].pen
    assert pen.mass == pen0.mass == float(reg.pen_mass) and pen.radius == pen0.radius == float(reg.pen_radius)
    assert ses.act.mu == nominal.act.mu == cfg.friction.mu
    assert np.array_equal(ses.act.W, rich.lp_weights(cfg.friction.mu))
    assert np.array_equal(ses.act.ref, nominal.act.ref) and np.array_equal(ses.act.par, nominal.act.par)


def test_the_ocp_replay_plans_on_the_model(setup, ocp_plan):
    from rich_ocp.sim import replay as RP
    from rich_ocp.sim.plant import Plant

    cfg, inp = setup
    pb, tj = ocp_plan.pb, ocp_plan.traj
    assert pb.pen.mass == float(inp.reg.pen_mass) and pb.mu == cfg.friction.mu
    pr = RP.prepare(RP.Trajectory(tj.t, tj.q, tj.dq, tj.tau, tj.f), inp.desc, inp.reg, inp.plan, cfg,
                    **RP.law_options(cfg), plant=Plant(pen_mass_scale=0.5))
    assert pr.scene.model.body_mass[pr.scene.pen_body] == pytest.approx(0.5 * float(inp.reg.pen_mass))


def test_torque_noise_is_seeded_on_the_writing_joints(setup):
    import mujoco

    from rich_ocp.sim import hand_mode
    from rich_ocp.sim.plant import Plant

    cfg, inp = setup
    draws = []
    for seed in (3, 3, 4):
        ses = hand_mode.session(inp, cfg, plant=Plant(torque_noise=0.02, seed=seed))
        d = mujoco.MjData(ses.scene.model)
        ses.act.hook(ses.act.k0 + 5, d, None)
        draws.append(d.qfrc_applied.copy())
    dadr = ses.scene.dadr
    assert np.array_equal(draws[0], draws[1]) and not np.array_equal(draws[0], draws[2])
    other = np.setdiff1d(np.arange(ses.scene.model.nv), dadr)
    assert not draws[0][other].any() and draws[0][dadr].all()
    assert np.abs(draws[0][dadr]).max() < 5 * 0.02 * ses.scene.tau_limit
    assert hand_mode.session(inp, cfg, plant=Plant()).act.hook is None       # no noise: no hook


def _check_held(row, rms_mm):
    assert row["held"], row["failure_reason"]
    assert row["min_fingertips_in_contact"] == 3
    assert row["rms_tip_error_mm"] < rms_mm
    assert np.isfinite(row["min_friction_margin_N"])


def test_lp_holds_a_heavier_pen(setup):
    from rich_ocp.study.robustness import run_case

    cfg, inp = setup
    _check_held(run_case("lp_rich", "pen_mass_x1.5", inp, cfg), 0.3)


def test_ocp_replay_holds_with_less_friction(setup, ocp_plan):
    from rich_ocp.study.robustness import run_case

    cfg, inp = setup
    _check_held(run_case("ocp_replay", "mu_x0.7", inp, cfg, ocp=ocp_plan), 0.3)


def test_mpc_holds_with_the_contacts_off(setup, ocp_plan):
    from rich_ocp.study.robustness import run_case

    cfg, inp = setup
    row = run_case("mpc", "contact_offset_1mm", inp, cfg, ocp=ocp_plan)      # the whole path: ~60 solves
    _check_held(row, 0.3)
    assert row["solves"] > 0 and row["solves_failed"] == 0


def test_the_cases_in_parallel_give_the_serial_rows(setup, ocp_plan, monkeypatch):
    """robustness._run_cases: the model-error cases in forked processes give the rows of the same
    cases one after another, in the pairs' order (the wall time aside)."""
    from rich_ocp.study import robustness as R

    cfg, inp = setup
    pairs = [("lp_rich", "nominal"), ("ocp_replay", "pen_mass_x0.5"), ("lp_rich", "torque_noise_2pct"),
             ("ocp_replay", "nominal")]
    monkeypatch.setattr(R, "case_jobs", lambda: 2)
    par = list(R._run_cases(pairs, inp, cfg, 0, ocp_plan))
    monkeypatch.setattr(R, "case_jobs", lambda: 1)
    ser = list(R._run_cases(pairs, inp, cfg, 0, ocp_plan))
    assert [(r["controller"], r["case"]) for r in par] == pairs
    for a, b in zip(par, ser):
        a, b = dict(a), dict(b)
        a.pop("wall_time_s"), b.pop("wall_time_s")
        assert a == b


# --------------------------------------------------------------------------------------
# Pulses: the plant's pulse, the MPC's forked trials, the search
# --------------------------------------------------------------------------------------
def _window(inp, cfg):
    import dataclasses

    from rich_ocp.study.disturbance import window_plan

    dc = cfg.disturbance
    return dataclasses.replace(inp, plan=window_plan(inp.plan, dc.t_pulse_s + dc.duration_s + dc.window_s))


def test_the_plant_s_pulse_is_the_disturbance_stage_s_pulse(setup):
    """A pulse at the pen's centre of mass applied by the plant (``qfrc_applied`` through
    ``mj_applyFT``) and by the disturbance stage (``xfrc_applied`` from the reference table) is
    the same generalized force: the hand-mode LP's runs agree to rounding (1e-9 m), and both move
    the pen (the pulse is not lost: the tip leaves the no-pulse run's path by > 0.05 mm)."""
    from rich_ocp.sim import hand_mode
    from rich_ocp.sim.plant import Plant
    from rich_ocp.study.disturbance import directions

    cfg, inp = setup
    dc = cfg.disturbance
    w = _window(inp, cfg)
    F = 0.4 * directions(inp.reg)["lateral_pos"]
    t0, t1 = float(dc.t_pulse_s), float(dc.t_pulse_s + dc.duration_s)

    def f_ext(t):
        return np.r_[F, 0, 0, 0] if t0 - 1e-12 <= t < t1 - 1e-12 else np.zeros(6)

    by_plant = hand_mode.simulate(w, cfg, rich=True, plant=Plant(pulse_N=tuple(F), pulse_t0_s=t0,
                                                                 pulse_duration_s=float(dc.duration_s),
                                                                 pulse_point="com")).rows
    by_ref = hand_mode.simulate(w, cfg, rich=True, f_ext=f_ext).rows
    none = hand_mode.simulate(w, cfg, rich=True).rows
    tip = ["tip_x", "tip_y", "tip_z"]
    assert len(by_plant) == len(by_ref) == len(none)
    assert np.abs(by_plant[tip].to_numpy() - by_ref[tip].to_numpy()).max() < 1e-9
    assert np.abs(by_plant[tip].to_numpy() - none[tip].to_numpy()).max() > 5e-5


def test_the_mpc_s_forked_trial_is_its_own_run(setup, ocp_plan):
    """The MPC's pulse trials share the run up to the pulse (``run_mpc(fork_at=...)``): a forked
    trial gives the same rows as a run of its own from the start (the same state, plans and warm
    start at the fork), for a pulse survived and one that is not, in either order."""
    from rich_ocp.study.disturbance import directions
    from rich_ocp.study.robustness import pulse_runner, pulse_trial

    cfg, inp = setup
    u = directions(inp.reg)["off_palm"]
    run = pulse_runner("mpc", inp, cfg, ocp_plan)
    big, small = run(15.0 * u), run(0.5 * u)     # 8 N off the palm is survived since the inner loop's grip
    assert small["status"] == "ok" and big["status"] != "ok", (small, big)
    own = pulse_trial("mpc", 0.5 * u, inp, cfg, ocp_plan)
    assert own["status"] == small["status"]
    assert abs(own["max_tip_dev_mm"] - small["max_tip_dev_mm"]) < 1e-9, (own, small)
    assert run(15.0 * u) == big


def test_the_pulse_search_brackets_the_limit():
    """The search on a controller that survives exactly F <= 2.3 N: bisection on [0, max_N] to
    within one resolution below the limit; from the LP's value above the limit, the bisection goes
    on below it; from a value below the limit, one trial and a lower bound."""
    from types import SimpleNamespace

    from rich_ocp.study.robustness import pulse_search

    cfg = SimpleNamespace(disturbance=SimpleNamespace(max_N=10.0, resolution_N=0.05))
    runner = lambda F: {"status": "ok" if np.linalg.norm(F) <= 2.3 else "dropped", "reason": "",  # noqa: E731
                        "max_tip_dev_mm": float(np.linalg.norm(F))}
    u = np.array([0.0, 1.0, 0.0])
    full, tr = pulse_search(runner, u, cfg)
    assert full["bound"] == "exact" and 2.3 - 0.05 <= full["max_pulse_N"] <= 2.3 and not full["at_cap"]
    above, _ = pulse_search(runner, u, cfg, lp_max=4.0)
    assert above["bound"] == "exact" and 2.3 - 0.05 <= above["max_pulse_N"] <= 2.3
    below, tr = pulse_search(runner, u, cfg, lp_max=1.5)
    assert below == {"max_pulse_N": 1.5, "bound": "lower", "at_cap": False, "max_tip_dev_mm": 1.5} and len(tr) == 1
    capped, _ = pulse_search(lambda F: {"status": "ok", "reason": "", "max_tip_dev_mm": 0.0}, u, cfg)
    assert capped["at_cap"] and capped["max_pulse_N"] == 10.0


def test_the_config_names_the_cases_of_the_study():
    """``robustness.cases`` allows exactly the study's cases, in its order (one list of names)."""
    from rich_ocp.config.blocks import ROBUSTNESS_CASES
    from rich_ocp.study.robustness import CASES

    assert tuple(CASES) == ROBUSTNESS_CASES
