"""The kinematics and dynamics of rich_ocp.kinematics (numpy and CasADi, and the hand model's
HandKinematics built on them) agree with the MuJoCo model built from the same description.

At 200 random states per finger (joint angles within the limits, velocities, accelerations,
a point on the distal link; gravity not axis-aligned, so every gravity term is exercised), to
1e-9 (mass matrix and torques: 1e-9 N·m):

* body frames (rotations and origins) against ``xmat``/``xpos``, joint axes against ``xaxis``;
* the fingertip centre and a point fixed on the distal link against ``geom_xpos`` and the
  distal body's frame;
* the point Jacobian against ``mj_jac``, ``J̇ q̇`` against ``mj_jacDot``;
* RNEA against ``mj_rne`` (with and without ``qacc``), its unit-acceleration columns against
  ``mj_fullM`` (less the joints' armature, which the links' RNEA leaves out); HandKinematics'
  Lagrangian ``M``, ``g``, ``C q̇ + g`` against ``mj_fullM``, ``qfrc_bias`` and ``mj_rne``.

The numpy and CasADi evaluations of the one description agree with each other to 1e-12."""

from __future__ import annotations

import casadi as ca
import mujoco
import numpy as np
import pytest

from rich_ocp import kinematics as K
from rich_ocp.hand import (
    FINGER_NAMES,
    HandKinematics,
    SceneOptions,
    build_spec,
    fk_point_batch,
    fk_tip_batch,
    jac_point_batch,
    joint_dof_adr,
    joint_qpos_adr,
    load_hand_description,
)

HAND = "configs/hand/rich_hand.yaml"
GRAVITY = (2.5, -1.0, -9.4)
N = 200
TOL = 1e-9


@pytest.fixture(scope="module")
def desc():
    return load_hand_description(HAND)


@pytest.fixture(scope="module")
def model(desc):
    return build_spec(desc, SceneOptions(gravity=GRAVITY)).compile()


@pytest.fixture(scope="module")
def kin(desc):
    return HandKinematics(desc, gravity_vec=GRAVITY)


def _states(desc, finger, seed):
    rng = np.random.default_rng(seed)
    lim = desc.finger(finger).limits
    Q = rng.uniform(lim[:, 0], lim[:, 1], size=(N, 4))
    return Q, rng.normal(scale=2.0, size=(N, 4)), rng.normal(scale=20.0, size=(N, 4)), \
        rng.normal(scale=0.02, size=(N, 3))


def _casadi_functions(chain, g):
    """The CasADi evaluation of the same recursions: frames, point, Jacobian, J̇q̇, RNEA."""
    q, dq, ddq, pl = ca.SX.sym("q", 4), ca.SX.sym("dq", 4), ca.SX.sym("ddq", 4), ca.SX.sym("pl", 3)
    fr = K.frames(K.CASADI, chain, q)
    c = K.point(K.CASADI, fr, pl)
    out = [ca.vertcat(*[ca.vec(R) for R in fr.R]), ca.vertcat(*fr.o), ca.vertcat(*fr.u), c,
           ca.vec(K.point_jacobian(K.CASADI, fr, c)), K.jdot_qdot(K.CASADI, fr, dq, c),
           K.rnea(K.CASADI, chain, fr, dq, ddq, ca.DM(-np.asarray(g))),
           K.rnea(K.CASADI, chain, fr, None, ddq, ca.SX.zeros(3))]
    return ca.Function("kin", [q, dq, ddq, pl], out).map(N)


@pytest.mark.parametrize("finger", FINGER_NAMES)
def test_agrees_with_mujoco(desc, model, kin, finger):
    data = mujoco.MjData(model)
    chain = desc.chain(finger)
    Q, dQ, ddQ, PL = _states(desc, finger, 42 + FINGER_NAMES.index(finger))
    qadr, dadr = joint_qpos_adr(model, desc, [finger]), joint_dof_adr(model, desc, [finger])
    bodies = [model.body(f"{finger}_link{k + 1}").id for k in range(4)]
    joints = [model.joint(n).id for n in desc.finger(finger).joint_names]
    gid = model.geom(f"{finger}_tip").id
    bid = bodies[-1]
    arm = model.dof_armature[dadr]

    # numpy, batched
    fr = K.frames(K.NUMPY, chain, Q)
    c_np = fr.o[-1] + np.einsum("nij,nj->ni", fr.R[-1], PL)
    J_np = K.point_jacobian(K.NUMPY, fr, c_np)
    a0_np = K.jdot_qdot(K.NUMPY, fr, dQ, c_np)
    tau_np = K.rnea(K.NUMPY, chain, fr, dQ, ddQ, -np.asarray(GRAVITY))
    M_np = np.stack([K.rnea(K.NUMPY, chain, fr, None, np.broadcast_to(e, (N, 4)), np.zeros(3))
                     for e in np.eye(4)], axis=-1)                                  # (N, 4, 4) columns
    tip_np = fk_tip_batch(desc, finger, Q)
    # CasADi, the same recursions
    cs = [np.asarray(v) for v in _casadi_functions(chain, GRAVITY)(Q.T, dQ.T, ddQ.T, PL.T)]
    R_ca = cs[0].T.reshape(N, 4, 3, 3).transpose(0, 1, 3, 2)                        # column-major vec
    o_ca, u_ca = cs[1].T.reshape(N, 4, 3), cs[2].T.reshape(N, 4, 3)
    c_ca, J_ca, a0_ca, tau_ca = cs[3].T, cs[4].T.reshape(N, 4, 3).transpose(0, 2, 1), cs[5].T, cs[6].T
    Mddq_ca = cs[7].T                                                                # M(q) ddq, links only

    # the two evaluations of the one description
    for a, b in ((np.stack(fr.R, 1), R_ca), (np.stack(fr.o, 1), o_ca), (np.stack(fr.u, 1), u_ca), (c_np, c_ca),
                 (J_np, J_ca), (a0_np, a0_ca), (tau_np, tau_ca),
                 (np.einsum("nij,nj->ni", M_np, ddQ), Mddq_ca)):
        np.testing.assert_allclose(a, b, atol=1e-12, rtol=0)

    M = np.zeros((model.nv, model.nv))
    jacp = np.zeros((3, model.nv))
    jdot = np.zeros((3, model.nv))
    rne = np.zeros(model.nv)
    hk = {name: getattr(kin, name)[finger] for name in ("fk_tip", "fk_point", "jac_tip", "jac_point", "mass",
                                                          "gravity", "bias")}
    for n in range(N):
        data.qpos[:] = 0
        data.qvel[:] = 0
        data.qacc[:] = 0
        data.qpos[qadr], data.qvel[dadr] = Q[n], dQ[n]
        mujoco.mj_forward(model, data)
        for k in range(4):
            np.testing.assert_allclose(fr.R[k][n], data.xmat[bodies[k]].reshape(3, 3), atol=TOL, rtol=0)
            np.testing.assert_allclose(fr.o[k][n], data.xpos[bodies[k]], atol=TOL, rtol=0)
            np.testing.assert_allclose(fr.u[k][n], data.xaxis[joints[k]], atol=TOL, rtol=0)
        p_mj = data.xpos[bid] + data.xmat[bid].reshape(3, 3) @ PL[n]
        for p in (c_np[n], np.asarray(hk["fk_point"](Q[n], PL[n])).ravel(),
                  fk_point_batch(desc.finger(finger), Q[n], PL[n])[0]):
            np.testing.assert_allclose(p, p_mj, atol=TOL, rtol=0)
        for p in (tip_np[n], np.asarray(hk["fk_tip"](Q[n])).ravel()):
            np.testing.assert_allclose(p, data.geom_xpos[gid], atol=TOL, rtol=0)
        mujoco.mj_jac(model, data, jacp, None, p_mj, bid)
        for J in (J_np[n], np.asarray(hk["jac_point"](Q[n], PL[n])),
                  jac_point_batch(desc.finger(finger), Q[n], PL[n])[0]):
            np.testing.assert_allclose(J, jacp[:, dadr], atol=TOL, rtol=0)
        mujoco.mj_jac(model, data, jacp, None, data.geom_xpos[gid], bid)
        np.testing.assert_allclose(np.asarray(hk["jac_tip"](Q[n])), jacp[:, dadr], atol=TOL, rtol=0)
        mujoco.mj_jacDot(model, data, jdot, None, p_mj, bid)
        np.testing.assert_allclose(a0_np[n], jdot[:, dadr] @ dQ[n], atol=TOL, rtol=0)
        # dynamics: the mass matrix, the bias forces, the full inverse dynamics
        mujoco.mj_fullM(model, data, M)
        Mf = M[np.ix_(dadr, dadr)]
        np.testing.assert_allclose(M_np[n] + np.diag(arm), Mf, atol=TOL, rtol=0)
        np.testing.assert_allclose(np.asarray(hk["mass"](Q[n])), Mf, atol=TOL, rtol=0)
        mujoco.mj_rne(model, data, 0, rne)                       # flg_acc = 0: C(q, dq) dq + g(q)
        np.testing.assert_allclose(np.asarray(hk["bias"](Q[n], dQ[n])).ravel(), rne[dadr], atol=TOL, rtol=0)
        np.testing.assert_allclose(rne[dadr], data.qfrc_bias[dadr], atol=1e-12, rtol=0)
        data.qacc[dadr] = ddQ[n]
        mujoco.mj_rne(model, data, 1, rne)                       # M(q) ddq + C dq + g (links only)
        np.testing.assert_allclose(tau_np[n], rne[dadr], atol=TOL, rtol=0)
        # gravity alone: zero velocity
        data.qvel[:] = 0
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(np.asarray(hk["gravity"](Q[n])).ravel(), data.qfrc_bias[dadr], atol=TOL, rtol=0)
        np.testing.assert_allclose(K.rnea(K.NUMPY, chain, K.frames(K.NUMPY, chain, Q[n]), None, np.zeros((1, 4)),
                                          -np.asarray(GRAVITY))[0], data.qfrc_bias[dadr], atol=TOL, rtol=0)


def test_rnea_needs_the_links_inertia(desc):
    """A kinematic chain (the finger description alone, no link radius) has no dynamics."""
    chain = desc.finger("index").chain
    with pytest.raises(ValueError, match="no link masses and inertias"):
        K.rnea(K.NUMPY, chain, K.frames(K.NUMPY, chain, np.zeros(4)), None, np.zeros((1, 4)), np.zeros(3))
    assert desc.chain("index").inertias.shape == (4, 3)
