"""The hand description, the MuJoCo model built from it, the Lagrangian model's properties and the
IK (the kinematics' and dynamics' agreement with MuJoCo: tests/test_kinematics.py)."""

import copy

import mujoco
import numpy as np
import pytest
import yaml

from rich_ocp.hand import (
    FINGER_NAMES,
    HandDescriptionError,
    HandKinematics,
    SceneOptions,
    build_spec,
    fk_tip_batch,
    ik_tip,
    load_hand_description,
    parse_hand_description,
)

HAND = "configs/hand/rich_hand.yaml"
GRAVITY = (2.5, -1.0, -9.4)  # not axis-aligned, so every gravity term is exercised


@pytest.fixture(scope="module")
def desc():
    return load_hand_description(HAND)


@pytest.fixture(scope="module")
def model(desc):
    return build_spec(desc, SceneOptions(gravity=GRAVITY)).compile()


@pytest.fixture(scope="module")
def kin(desc):
    return HandKinematics(desc, gravity_vec=GRAVITY)


def test_table_one_limits(desc, model):
    thumb = np.rad2deg(desc.finger("thumb").limits)
    np.testing.assert_allclose(thumb, [[-110, 10], [-45, 45], [-10, 80], [-10, 80]], atol=1e-12)
    for f in ("index", "middle", "ring"):
        np.testing.assert_allclose(np.rad2deg(desc.finger(f).limits), [[-30, 30], [-10, 80], [-10, 80], [-10, 80]], atol=1e-12)
    # MuJoCo carries the same limits, in the documented joint order
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    assert names == list(desc.joint_names)
    assert names[:4] == ["thumb_j1", "thumb_j2", "thumb_j3", "thumb_j4"]
    lim = np.vstack([desc.finger(f).limits for f in FINGER_NAMES])
    np.testing.assert_allclose(model.jnt_range, lim, atol=1e-12)
    assert model.nu == 16 and all(model.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT)


def test_mass_matrix_properties(desc, kin):
    """M is symmetric positive definite and dM/dt - 2C is skew (passivity), checked numerically."""
    import casadi as ca

    rng = np.random.default_rng(3)
    f = "index"
    lim = desc.finger(f).limits
    q_s = ca.SX.sym("q", 4)
    dq_s = ca.SX.sym("dq", 4)
    Mq = kin.mass[f](q_s)
    c = kin.coriolis[f](q_s, dq_s)
    C = ca.jacobian(c, dq_s) / 2  # c is quadratic in dq: c = C_sym(q, dq) dq, with jacobian = 2 C_sym
    Mdot = ca.reshape(ca.jacobian(ca.reshape(Mq, 16, 1), q_s) @ dq_s, 4, 4)
    fun = ca.Function("pas", [q_s, dq_s], [Mq, Mdot, C, c])
    for _ in range(20):
        q = rng.uniform(lim[:, 0], lim[:, 1])
        dq = rng.normal(size=4)
        M, Md, Cs, cv = (np.array(x) for x in fun(q, dq))
        np.testing.assert_allclose(M, M.T, atol=1e-15)
        assert np.all(np.linalg.eigvalsh(M) > 0)
        # energy balance: dq^T (Mdot/2 dq - c) = 0 (Coriolis forces do no work)
        assert abs(dq @ (Md @ dq / 2 - cv.ravel())) < 1e-12


def test_ik_reaches_within_limits(desc):
    rng = np.random.default_rng(5)
    for f in desc.fingers:
        q_true = rng.uniform(f.limits[:, 0], f.limits[:, 1])
        target = fk_tip_batch(desc, f.name, q_true[None])[0]
        q, res = ik_tip(desc, f.name, target)
        assert res < 1e-9
        assert np.all(q >= f.limits[:, 0]) and np.all(q <= f.limits[:, 1])
        np.testing.assert_allclose(fk_tip_batch(desc, f.name, q[None])[0], target, atol=1e-9)


def test_ik_reports_unreachable(desc):
    q, res = ik_tip(desc, "index", [0.5, 0.5, 0.5], restarts=1)
    assert res > 0.3


def test_model_has_collision_geoms_and_scene(tmp_path, desc):
    from rich_ocp.hand import PaperPlacement, PenPlacement

    opts = SceneOptions(
        pen=PenPlacement(tip=(0.15, 0.0, 0.13), axis=(-0.9, 0.3, -0.2), radius=0.005, length=0.18, mass=0.02),
        paper=PaperPlacement(origin=(0.15, 0.0, 0.13), normal=(-1, 0, 0)),
    )
    spec = build_spec(desc, opts)
    m = spec.compile()
    for name in ["thumb_tip", "index_link2_geom", "internal_link", "pen_body", "pen_tip_geom", "paper"]:
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name) >= 0, name
    xml = spec.to_xml()
    (tmp_path / "scene.xml").write_text(xml)
    m2 = mujoco.MjModel.from_xml_path(str(tmp_path / "scene.xml"))
    assert m2.nq == m.nq == 16 + 7
    for mm, tol in ((m, 1e-12), (m2, 1e-6)):  # the XML file stores ~7 significant digits
        d = mujoco.MjData(mm)
        mujoco.mj_forward(mm, d)
        sid = mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_SITE, "pen_tip")
        np.testing.assert_allclose(d.site_xpos[sid], [0.15, 0.0, 0.13], atol=tol)


def test_bad_descriptions_rejected():
    base = yaml.safe_load(open(HAND))
    bad = copy.deepcopy(base)
    bad["fingers"][1]["joints"][0]["limits_deg"] = [30, -30]
    with pytest.raises(HandDescriptionError, match="limits_deg"):
        parse_hand_description(bad)
    bad = copy.deepcopy(base)
    bad["fingers"][0]["joints"][2]["colour"] = "red"
    with pytest.raises(HandDescriptionError, match="unknown key 'colour'.*allowed keys"):
        parse_hand_description(bad)
    bad = copy.deepcopy(base)
    bad["tip_radius"] = -1
    with pytest.raises(HandDescriptionError, match="tip_radius"):
        parse_hand_description(bad)
    with pytest.raises(HandDescriptionError, match="file not found"):
        load_hand_description("configs/hand/nope.yaml")


def test_config_internal_finger_overrides_the_description():
    """hand.internal_finger (null: the YAML's internal_link.finger) moves the internal link."""
    from rich_ocp import config as C
    from rich_ocp.hand import hand_description

    base = hand_description(C.Config())
    assert base.internal_finger == load_hand_description(HAND).internal_finger == "index"
    mid = hand_description(C.from_dict({"hand": {"internal_finger": "middle"}}))
    assert mid.internal_finger == "middle"
    np.testing.assert_allclose(mid.internal_center, mid.finger("middle").base_pos)
    assert np.linalg.norm(mid.internal_center - base.internal_center) > 1e-3
