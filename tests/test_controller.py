"""Per-step controller (rich_ocp/sim/controller.py): equilibrium and friction rows of every
step, fused vs module-by-module path, cvxpy reference vs direct LP, RICH against rich.py,
infeasible demands recorded, torques = Jᵀ f."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rich_ocp import config as C
from rich_ocp.core import rich
from rich_ocp.sim.controller import Controller

from _rich_cases import optimal_face_width as _optimal_face_width

# The default paper (derived by the workspace stage) puts the palm contact on the paper
# side of the axis, so RICH is active while the tip presses on the paper.
TILTED: dict = {}


@pytest.fixture(scope="module")
def reg(quick_reg):
    return quick_reg


def _states(reg, ctrl, n, seed=0, scale=1.0):
    rng = np.random.default_rng(seed)
    tip0 = np.array(reg.pen_tip, float)
    for k in range(n):
        p_des = tip0 + rng.normal(size=3) * 0.004
        v_des = rng.normal(size=3) * 0.02
        a_des = rng.normal(size=3) * 0.3 * scale
        R, p_o = ctrl.pm.pose(tip0 + rng.normal(size=3) * 0.004)
        yield (0.001 * k, p_des, v_des, a_des, bool(k % 3), p_o, R,
               rng.normal(size=3) * 0.01, rng.normal(size=3) * 0.2)


def _check_step(res, mu, c_max):
    G = rich.grasp_matrix(res.contacts, res.com)
    np.testing.assert_allclose(G @ res.f, res.w_tilde, atol=1e-9)
    A, B, P = rich.friction_matrices(res.contacts, res.com, res.z_o, mu, c_max)
    rows = A @ B @ res.f - P
    if res.lp_status == "optimal":
        assert res.d >= 0
        np.testing.assert_array_less(rich.lp_weights(mu) * res.d - 1e-9, rows)
    elif res.lp_status == "relaxed":
        assert res.d < 0
        np.testing.assert_array_less(rich.lp_weights(mu) * res.d - 1e-9, rows)


@pytest.mark.parametrize("rich_on", [True, False])
def test_every_step_balances_and_respects_friction(reg, rich_on):
    cfg = C.from_dict(TILTED)
    ctrl = Controller.from_registration(reg, reg.nominal_contacts, cfg, rich_on=rich_on)
    n_active = 0
    for st in _states(reg, ctrl, 300):
        res = ctrl.step(*st)
        _check_step(res, cfg.friction.mu, cfg.friction.c_max)
        # RICH recomputed independently with rich.py on the step's own geometry
        w_t, xi = rich.reduced_wrench(res.w_d, res.contacts, res.com, res.tip, res.p_r, res.x_o,
                                      rich=rich_on)
        np.testing.assert_allclose(w_t, res.w_tilde, atol=1e-12)
        assert res.xi_pred == pytest.approx(float(xi), abs=1e-12)
        x_o, _, _ = rich.object_frame(res.z_o, res.com, res.p_r)
        np.testing.assert_allclose(x_o, res.x_o, atol=1e-12)
        n_active += res.rich_active
    assert n_active > 30            # the sample exercises RICH


def test_fused_path_equals_module_path(reg):
    cfg = C.from_dict(TILTED)
    ctrl = Controller.from_registration(reg, reg.nominal_contacts, cfg)
    assert ctrl.fused is not None
    for st in _states(reg, ctrl, 200, seed=3):
        a = ctrl.step(*st)
        b = ctrl.step_modules(*st)
        assert a.lp_status == b.lp_status
        for name in ("w_d", "w_fb", "w_tilde", "tip", "contacts", "p_r", "x_o", "tip_des_pose_R"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-11, err_msg=name)
        assert a.xi_pred == pytest.approx(b.xi_pred, abs=1e-12)
        assert a.d == pytest.approx(b.d, abs=1e-9)
        np.testing.assert_allclose(a.f, b.f, atol=1e-8)


def test_lp_reference_agrees_with_direct(reg):
    """cvxpy/Clarabel reference vs DAQP on 200 control steps, both with the least-norm tie-break
    (docs/conventions.md): the same status, the margin within the tie-break's delta, and the same
    forces at every step — also where the max-margin LP has a whole face of optima."""
    cfg = C.from_dict(TILTED)
    mu, cmax = cfg.friction.mu, cfg.friction.c_max
    direct = Controller.from_registration(reg, reg.nominal_contacts, cfg, lp="direct")
    ref = Controller.from_registration(reg, reg.nominal_contacts, cfg, lp="cvxpy")
    n_face = 0
    for st in _states(reg, direct, 200, seed=5):
        a = direct.step(*st)
        b = ref.step(*st)
        assert a.lp_status == b.lp_status
        # the direct path's force is the tie-break's: its margin within sim.lp_tie_break_delta_N of d*
        delta = cfg.sim.lp_tie_break_delta_N
        assert b.d - delta - 1e-6 * max(1.0, abs(b.d)) <= a.d <= b.d + 1e-6 * max(1.0, abs(b.d))
        if b.lp_status == "optimal":
            _check_step(b, mu, cmax)
        M, bb, _ = direct.lp.build(a.contacts, a.com, a.com, a.z_o, a.w_tilde)
        if _optimal_face_width(M, bb, rich.lp_weights(mu), b.d + delta) >= 1e-7:
            n_face += 1
        # both paths break ties by the least-norm rule, the reference in the forces (Clarabel):
        # the same forces on every step, on a face of optima too
        np.testing.assert_allclose(a.f, b.f, atol=1e-5)
    assert n_face >= 20     # the rule decided on these steps


def test_infeasible_demand_is_recorded_not_raised(reg):
    cfg = C.from_dict(TILTED)
    ctrl = Controller.from_registration(reg, reg.nominal_contacts, cfg)
    st = next(_states(reg, ctrl, 1))
    t, p_des, v_des, a_des, down, p_o, R, v_o, om = st
    # a demanded tip acceleration of 2000 m/s² needs ~40 N, beyond 3 fingers x c_max x mu
    res = ctrl.step(t, p_des, v_des, a_des + np.array([0.0, 2000.0, 0.0]), down, p_o, R, v_o, om)
    assert res.lp_status in ("relaxed", "fallback")
    assert res.d < 0
    G = rich.grasp_matrix(res.contacts, res.com)
    np.testing.assert_allclose(G @ res.f, res.w_tilde, atol=1e-9)     # equality still exact
    assert ctrl.counts[res.lp_status] == 1
    ref = Controller.from_registration(reg, reg.nominal_contacts, cfg, lp="cvxpy")
    rr = ref.step(t, p_des, v_des, a_des + np.array([0.0, 2000.0, 0.0]), down, p_o, R, v_o, om)
    assert rr.lp_status == res.lp_status
    assert rr.d == pytest.approx(res.d, rel=1e-5)


def test_torques_are_jacobian_transpose_forces(reg):
    from rich_ocp.model.hand import hand_description, jac_tip_np

    cfg = C.from_dict(TILTED)
    desc = hand_description(cfg)
    ctrl = Controller.from_registration(reg, reg.nominal_contacts, cfg)
    q = np.array(reg.nominal_q, float)
    J = np.stack([jac_tip_np(desc, f, q[i]) for i, f in enumerate(reg.fingers)])
    res = ctrl.step(*next(_states(reg, ctrl, 1)), jac=J)
    for i in range(3):
        np.testing.assert_allclose(res.tau[4 * i:4 * i + 4], J[i].T @ res.f[3 * i:3 * i + 3], atol=1e-14)
    # MuJoCo's Jacobians (TipJacobians) agree with hand.py's
    import mujoco

    from rich_ocp.sim.controller import TipJacobians
    from rich_ocp.model.hand import build_spec, joint_qpos_adr

    m = build_spec(desc).compile()
    d = mujoco.MjData(m)
    d.qpos[joint_qpos_adr(m, desc, reg.fingers)] = q.reshape(-1)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(TipJacobians(m, desc, reg.fingers)(d), J, atol=1e-9)
