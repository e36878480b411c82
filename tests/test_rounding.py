"""Decisions away from the edge (docs/conventions.md, "Decisions and tolerances"): the
workspace and grasp stages' accept/reject tests do not change when the inputs move at
rounding level.

The joint grid of the workspace search and the registration handed to the grasp stage are
perturbed by 1e-12 (relative, seeded random signs, two draws); the common cells, the nominal
contacts, every count of the grasp stage, every sample's class, achievability and
holdability and both optima must be identical, and the continuous results equal to the
perturbation's order. No BLAS or CPU environment variable is set: a perturbation of the
inputs stands in for another machine's rounding, which moves values by the same amounts.
Quick sizes (configs/quick.yaml)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rich_ocp import grasp as G
from rich_ocp import workspace as W
from rich_ocp.config import load_config
from rich_ocp.model.hand import hand_description
from rich_ocp.model.registration import Registration
from tests.conftest import QUICK

REL = 1e-12
SEEDS = (1, 2)


def _perturb(x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return x * (1.0 + REL * rng.choice([-1.0, 1.0], size=x.shape))


def _workspace(cfg, desc, seed: int | None):
    pen = W.PenGeometry(cfg.pen.length, cfg.pen.radius, cfg.pen.mass, cfg.pen.tip_offset)
    grid = W.joint_grid
    if seed is not None:
        rng = np.random.default_rng(seed)

        def perturbed(limits, step):
            return _perturb(grid(limits, step), rng)

        W.joint_grid = perturbed
    try:
        return W.compute(desc, tuple(cfg.hand.writing_fingers), np.deg2rad(cfg.workspace.step_deg),
                         cfg.workspace.cell_mm / 1000.0, pen, cfg.hand.internal_normal_hint,
                         paper_normal=cfg.paper.normal, paper_tilt=np.deg2rad(cfg.paper.tilt_deg))
    finally:
        W.joint_grid = grid


def _perturbed_registration(reg: Registration, seed: int) -> Registration:
    rng = np.random.default_rng(seed)
    data = reg.to_dict()
    for k, v in data.items():
        if isinstance(v, list) and np.asarray(v).dtype.kind == "f":
            data[k] = _perturb(np.asarray(v), rng).tolist()
        elif isinstance(v, float):
            data[k] = float(_perturb(np.asarray(v), rng))
    return Registration.from_dict(data)


def _grasp(cfg, desc, reg: Registration):
    s = dataclasses.replace(G.settings(cfg), hold_wrench=tuple(float(v) for v in G.hold_wrench(reg, cfg)),
                            processes=1)
    return G.compute(desc, reg, s)


@pytest.fixture(scope="module")
def setup():
    cfg = load_config(QUICK)
    desc = hand_description(cfg)
    base = _workspace(cfg, desc, None)
    return cfg, desc, base, _grasp(cfg, desc, base["registration"])


@pytest.mark.parametrize("seed", SEEDS)
def test_workspace_decisions_survive_a_perturbed_joint_grid(setup, seed):
    cfg, desc, base, _ = setup
    pert = _workspace(cfg, desc, seed)
    # the perturbation reached the samples
    moved = [np.abs(pert["samples"][f][0] - base["samples"][f][0]).max() for f in base["samples"]]
    assert all(0 < m <= 10 * REL for m in moved), moved
    # decisions: identical cells, counts, nominal contacts on the same grid points
    np.testing.assert_array_equal(pert["cells"], base["cells"])
    np.testing.assert_array_equal(pert["cell_counts"], base["cell_counts"])
    a, b = base["registration"], pert["registration"]
    assert b.decisions == a.decisions
    np.testing.assert_array_equal(b.nominal_theta, a.nominal_theta)
    np.testing.assert_array_equal(b.nominal_axial, a.nominal_axial)
    # continuous results at the perturbation's order
    for key in ("workspace_center", "p_r", "x_o", "z_o", "pen_tip", "nominal_contacts", "nominal_fingertip_centres"):
        np.testing.assert_allclose(getattr(b, key), getattr(a, key), rtol=0, atol=1e-9, err_msg=key)


def _assert_same_grasp(r, base):
    assert r["counts"] == base["counts"]
    np.testing.assert_array_equal(r["classes"], base["classes"])
    np.testing.assert_array_equal(r["sample_id"], base["sample_id"])
    assert r["best"] == base["best"]
    for name in ("rich", "norich"):
        a, b = base["results"][name], r["results"][name]
        np.testing.assert_array_equal(b["feasible"], a["feasible"])
        np.testing.assert_array_equal(r["holdable"][name], base["holdable"][name])
        np.testing.assert_allclose(b["q_g"], a["q_g"], rtol=1e-6, equal_nan=True)
        np.testing.assert_allclose(b["hold_margin"], a["hold_margin"], rtol=0, atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(r["Q"], base["Q"], rtol=0, atol=1e-6)


@pytest.mark.parametrize("seed", SEEDS)
def test_grasp_decisions_survive_a_perturbed_registration(setup, seed):
    cfg, desc, base, g0 = setup
    reg = _perturbed_registration(base["registration"], seed)
    assert 0 < np.abs(reg.pen_tip - base["registration"].pen_tip).max() <= 1e-12
    # the quick run has ties that the rules decide (else this test could not fail)
    assert g0["counts"]["in_band_ik_posture"] > 0 and g0["counts"]["kept"] > 0
    _assert_same_grasp(_grasp(cfg, desc, reg), g0)


def test_grasp_decisions_survive_the_chain_from_a_perturbed_grid(setup):
    cfg, desc, _, g0 = setup
    pert = _workspace(cfg, desc, SEEDS[0])
    _assert_same_grasp(_grasp(cfg, desc, pert["registration"]), g0)


# --------------------------------------------------------------------------------------
# the rules themselves (rich_ocp.core.decide, workspace helpers)
# --------------------------------------------------------------------------------------
def test_threshold_rules_put_the_band_on_the_accepting_side():
    from rich_ocp.core.decide import at_least, below

    t, b = 1e-3, 1e-9
    off = np.array([-2 * b, -b / 2, -1e-16, 0.0, 1e-16, b / 2, 2 * b, np.nan])
    acc, band = at_least(t + off, t, b)
    assert acc.tolist() == [False, True, True, True, True, True, True, False]
    assert band.tolist() == [False, True, True, True, True, True, False, False]
    acc, band = below(t + off, t, b)
    assert acc.tolist() == [True, True, True, True, True, True, False, False]
    assert band.tolist() == [False, True, True, True, True, True, False, False]


def test_choices_within_the_band_go_to_the_first():
    from rich_ocp.core.decide import first_near_max, first_near_min

    for tie in ([2.2e-3, 2.2e-3 + 6e-17, -np.inf], [2.2e-3 + 6e-17, 2.2e-3, -np.inf]):
        i, tied = first_near_max(np.array([tie]), 1e-9)
        assert i.tolist() == [0] and tied.tolist() == [True]
    i, tied = first_near_max(np.array([[1.0, 1.0 + 1e-6, 0.0], [-np.inf, -np.inf, -np.inf]]), 1e-9)
    assert i.tolist() == [1, 0] and tied.tolist() == [False, False]
    i, tied = first_near_min(np.array([[3.0, 1.0, 1.0 - 1e-15]]), 1e-9)
    assert i.tolist() == [1] and tied.tolist() == [True]


def test_cost_order_does_not_depend_on_the_last_bits():
    for near in (1e-15, -1e-15):
        order, n_tied = W.order_by_cost(np.array([0.3, 0.1 + near, 0.1, 0.2]), W.COST_BAND)
        assert order.tolist() == [1, 2, 3, 0] and n_tied == 2


def test_voxels_of_points_on_a_boundary():
    cell = 0.005
    P = np.array([[0.01 - 1e-15, -1e-18, 0.0], [0.01, 0.0, 0.0], [0.01 + 1e-15, 1e-18, 0.0],
                  [0.01 - 2 * W.VOXEL_BAND, 0.0025, -0.0025]])
    np.testing.assert_array_equal(W.voxel_keys(P, cell), [[2, 0, 0], [2, 0, 0], [2, 0, 0], [1, 0, -1]])
    assert W.voxel_band(P, cell).tolist() == [True, True, True, False]


def test_joint_grid_ends_exactly_on_the_limit():
    step = np.deg2rad(10.0)
    for scale in (1 - 1e-13, 1.0, 1 + 1e-13):
        lim = np.array([[-np.deg2rad(10.0), np.deg2rad(80.0) * scale]] * 4)
        Q = W.joint_grid(lim, step)
        assert Q.shape == (10 ** 4, 4)
        assert Q[:, 0].max() == lim[0, 1] and Q[:, 0].min() == lim[0, 0]
    # a range not a whole number of steps stops below its limit
    Q = W.joint_grid(np.array([[0.0, 0.95]] * 4), 0.1)
    assert Q.shape == (10 ** 4, 4) and np.isclose(Q[:, 0].max(), 0.9)


def test_the_rounding_comparison_of_texts():
    """The rounding test's rule for texts (tests/_stability.py): a printed number may be one unit
    of its last digit off, nothing else may change."""
    from tests._stability import texts_agree

    assert texts_agree("corr 0.53 (12 %)", "corr 0.54 (12 %)")
    assert texts_agree("residual +0 %", "residual -0 %")
    assert texts_agree("RMS 8.8e-12 mN", "RMS 8.9e-12 mN")
    assert not texts_agree("corr 0.53", "corr 0.55")
    assert not texts_agree("RMS 8.8e-12 mN", "RMS 6.2e-12 mN")
    assert not texts_agree("share +3 %", "share -3 %")
    assert not texts_agree("partly", "reproduced")
    assert not texts_agree("held 3 of 4", "held 3 of 4 (1 failed)")


def test_the_xi_reading_prints_no_rounding_noise():
    """The claims' ξ paragraph gives the negligible residual as a bound and a zero share unsigned:
    both are the arithmetic's noise, of either sign and size on another machine."""
    from rich_ocp.study import claims, xi_balance

    assert claims._residual_text(8.8e-15) == claims._residual_text(6.2e-15)
    assert "mN" in claims._residual_text(2e-6) and "2e-06" not in claims._residual_text(1e-15)
    assert xi_balance._signed_pct(-1e-18) == xi_balance._signed_pct(1e-18) == "0 %"
    assert xi_balance._signed_pct(0.26) == "+26 %"
    assert xi_balance._signed_pct(-1.55) == "-155 %"


def test_the_byte_identity_comparison_finds_a_changed_output(tmp_path):
    """tests/_stability.py identical_results: the provenance line and run keys aside, a changed
    digit, key, pixel or byte is found; a change declared with its reason is left out."""
    import json

    import matplotlib.pyplot as plt

    from tests._stability import Changed, identical_results

    def tree(root, digit, key, pixel, text):
        (root / "s").mkdir(parents=True)
        (root / "s" / "a.csv").write_text(f"# rich_ocp provenance: {{\"x\": {digit}}}\nt,f1x,wall_time_s\n0,0.12{digit},{digit}\n")
        (root / "s" / "b.json").write_text(json.dumps({"run": {"t": digit}, "d": key, "p_value": digit}))
        plt.imsave(root / "s" / "c.png", [[0.0, pixel]], vmin=0.0, vmax=1.0)
        (root / "s" / "d.rst").write_text(text)

    tree(tmp_path / "a", 1, 0.5, 1.0, "see rich_ocp/claims.py")
    tree(tmp_path / "b", 1, 0.5, 1.0, "see rich_ocp/claims.py")
    assert identical_results(tmp_path / "a", tmp_path / "b") == ([], 4)
    tree(tmp_path / "c", 2, 0.25, 0.5, "see rich_ocp/study/claims.py")
    problems, n = identical_results(tmp_path / "a", tmp_path / "c")
    assert n == 4 and [p.split(":")[0] for p in problems] == ["s/a.csv", "s/b.json", "s/c.png", "s/d.rst"]
    declared = {"s/b.json": Changed("why", columns={"p_value", "d"}), "s/c.png": Changed("why", drawn=True),
                "s/d.rst": Changed("why", replace=[("rich_ocp/claims.py", "rich_ocp/study/claims.py")])}
    problems, _ = identical_results(tmp_path / "a", tmp_path / "c", declared)
    assert [p.split(":")[0] for p in problems] == ["s/a.csv"]
