"""Kinematics and dynamics of a finger chain: one description, evaluated with numpy or CasADi.

A finger is a serial chain of revolute joints (:class:`Chain`, built from the hand
description by :meth:`rich_ocp.hand.HandDescription.chain`): body 1 sits at ``base_p`` with
orientation ``base_R`` in the palm (= world) frame; body ``k+1`` sits at ``(0, 0, length_k)``
in body ``k``; joint ``k`` is at the origin of body ``k`` and turns about ``axis_k`` (body
frame). The centre of mass of link ``k`` is at ``(0, 0, length_k / 2)``, its inertia about the
COM is diagonal in the body axes (``inertias[k]``); the fingertip sphere is centred at
``(0, 0, length_last)`` in the distal body.

Each recursion is written once, on a *backend* that supplies the few primitives in which
numpy and CasADi differ (constants, a matrix column, the Rodrigues rotation, matrix-vector
products, cross and dot products, a joint's entry of a joint vector):

* :data:`NUMPY`: batched; joint vectors ``(n, 4)``, vectors ``(n, 3)``, rotations ``(n, 3, 3)``;
* :data:`CASADI`: ``casadi.SX``; joint vectors are 4-vectors (or lists of 4 scalars), vectors
  3x1, rotations 3x3.

The functions, all with the backend as first argument:

* :func:`frames` -> :class:`Frames`: per body ``k`` its world rotation ``R[k]``, origin
  ``o[k]`` (= joint ``k``) and the joint's world axis ``u[k] = R[k] axis_k``;
* :func:`point`: the world position of a point fixed in the distal body;
* :func:`point_jacobian`: the 3x4 translational Jacobian of the distal body's material point at
  a world point ``c``, column ``k`` = ``u[k] × (c − o[k])``;
* :func:`jdot_qdot`: ``J̇ q̇`` of that point (its acceleration at ``q̈ = 0``, no gravity);
* :func:`rnea`: recursive Newton–Euler inverse dynamics ``M(q) q̈ + C(q, q̇) q̇ + g(q)`` of the
  links (gravity as a base acceleration ``−g``; no armature, no damping).

The MuJoCo model built from the same description agrees with all of them to 1e-9
(``tests/test_kinematics.py``: positions, Jacobians, ``J̇ q̇`` against ``mj_jacDot``, the RNEA
against ``mj_rne`` and ``mj_fullM``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Chain", "Frames", "NUMPY", "CASADI", "frames", "point", "point_jacobian", "jdot_qdot", "rnea",
           "link_inertia", "skew"]


def link_inertia(mass: float, length: float, radius: float) -> np.ndarray:
    """Principal inertia (about the COM, body axes) of a solid cylinder along z."""
    ixx = mass * (3 * radius**2 + length**2) / 12.0
    izz = mass * radius**2 / 2.0
    return np.array([ixx, ixx, izz])


def skew(a) -> np.ndarray:
    """The cross-product matrix ``[a]×`` of a 3-vector (numpy)."""
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]], dtype=float)


@dataclass(frozen=True, eq=False)
class Chain:
    """One finger's chain (module docstring): base pose, joint axes (body frames, unit), link
    lengths and, for the dynamics, link masses and principal inertias about the COMs."""

    name: str
    base_R: np.ndarray                    # (3, 3)
    base_p: np.ndarray                    # (3,)
    axes: np.ndarray                      # (n_joints, 3)
    lengths: np.ndarray                   # (n_joints,)
    masses: np.ndarray | None = None      # (n_joints,)
    inertias: np.ndarray | None = None    # (n_joints, 3)

    @property
    def n_joints(self) -> int:
        return len(self.lengths)

    @property
    def tip_local(self) -> np.ndarray:
        """The fingertip sphere's centre in the distal body's frame."""
        return np.array([0.0, 0.0, float(self.lengths[-1])])


@dataclass(frozen=True)
class Frames:
    """Per body ``k``: world rotation ``R[k]``, origin ``o[k]`` (joint ``k``), joint axis ``u[k]``."""

    R: list
    o: list
    u: list

    @property
    def distal(self):
        """``(R, o)`` of the distal body."""
        return self.R[-1], self.o[-1]


class _Numpy:
    """Batched numpy primitives (joint vectors (n, 4), vectors (n, 3), rotations (n, 3, 3))."""

    name = "numpy"

    @staticmethod
    def joints(q):
        return np.atleast_2d(np.asarray(q, dtype=float))

    @staticmethod
    def joint(q, k):
        return q[:, k]

    @staticmethod
    def base(chain: Chain, q):
        n = q.shape[0]
        return (np.broadcast_to(chain.base_R, (n, 3, 3)).copy(),
                np.broadcast_to(np.asarray(chain.base_p, dtype=float), (n, 3)).copy())

    @staticmethod
    def col(R, j):
        return R[..., :, j]

    @staticmethod
    def rot(axis, qk):
        """Rodrigues: rotations (n, 3, 3) about a fixed unit axis by the angles ``qk`` (n,)."""
        K = skew(axis)
        s = np.sin(qk)[:, None, None]
        c = np.cos(qk)[:, None, None]
        return np.eye(3)[None] + s * K[None] + (1 - c) * (K @ K)[None]

    @staticmethod
    def const(v):
        return np.asarray(v, dtype=float)

    @staticmethod
    def mv(A, v):
        """``A v``: a constant vector (3,) or one per configuration (n, 3)."""
        v = np.asarray(v, dtype=float)
        return A @ v if v.ndim == 1 else np.einsum("nij,nj->ni", A, v)

    @staticmethod
    def inertia_world(R, I_body):
        return np.einsum("nij,j,nkj->nik", R, np.asarray(I_body, dtype=float), R)

    @staticmethod
    def cross(a, b):
        return np.cross(a, b)

    @staticmethod
    def dot(a, b):
        return np.sum(a * b, axis=-1)

    @staticmethod
    def scale(v, s):
        return v * np.asarray(s, dtype=float)[..., None]

    @staticmethod
    def zeros3(like=None):
        return np.zeros(3)

    @staticmethod
    def columns(cols):
        return np.stack(cols, axis=-1)

    @staticmethod
    def vector(entries):
        return np.stack(entries, axis=-1)


class _Casadi:
    """CasADi SX primitives (the joint vector a 4-vector or a list of 4 scalars)."""

    name = "casadi"

    @staticmethod
    def _ca():
        import casadi as ca

        return ca

    def joints(self, q):
        return q

    @staticmethod
    def joint(q, k):
        return q[k]

    def base(self, chain: Chain, q):
        ca = self._ca()
        return ca.SX(chain.base_R), ca.SX(np.asarray(chain.base_p, dtype=float))

    @staticmethod
    def col(R, j):
        return R[:, j]

    def rot(self, axis, qk):
        ca = self._ca()
        K = ca.SX(skew(axis))
        return ca.SX.eye(3) + ca.sin(qk) * K + (1 - ca.cos(qk)) * (K @ K)

    def const(self, v):
        return self._ca().SX(np.asarray(v, dtype=float))

    def mv(self, A, v):
        ca = self._ca()
        return A @ (ca.DM(v) if isinstance(v, np.ndarray) else v)

    def inertia_world(self, R, I_body):
        ca = self._ca()
        return R @ ca.diag(ca.SX(np.asarray(I_body, dtype=float))) @ R.T

    def cross(self, a, b):
        return self._ca().cross(a, b)

    def dot(self, a, b):
        return self._ca().dot(a, b)

    @staticmethod
    def scale(v, s):
        return v * s

    def zeros3(self, like=None):
        return self._ca().SX.zeros(3)

    def columns(self, cols):
        return self._ca().horzcat(*cols)

    def vector(self, entries):
        return self._ca().vertcat(*entries)


NUMPY = _Numpy()
"""The batched numpy backend."""
CASADI = _Casadi()
"""The CasADi SX backend."""


def frames(B, chain: Chain, q) -> Frames:
    """World frames of the chain's bodies at the joint angles ``q`` (module docstring)."""
    q = B.joints(q)
    R, o = B.base(chain, q)
    Rs, os_, us = [], [], []
    for k in range(chain.n_joints):
        if k > 0:
            o = o + B.col(R, 2) * float(chain.lengths[k - 1])
        R = R @ B.rot(chain.axes[k], B.joint(q, k))
        Rs.append(R)
        os_.append(o)
        us.append(B.mv(R, np.asarray(chain.axes[k], dtype=float)))
    return Frames(Rs, os_, us)


def point(B, fr: Frames, p_local):
    """World position of the point ``p_local`` fixed in the distal body's frame."""
    R, o = fr.distal
    return o + B.mv(R, p_local)


def point_jacobian(B, fr: Frames, c):
    """Translational Jacobian (3 x n_joints; numpy (n, 3, n_joints)) of the distal body's
    material point at the world point ``c``."""
    return B.columns([B.cross(u, c - o) for u, o in zip(fr.u, fr.o)])


def jdot_qdot(B, fr: Frames, dq, c):
    """``J̇ q̇`` of the distal body's material point at ``c``: its acceleration with ``q̈ = 0``
    and no gravity, for the joint velocities ``dq``."""
    w = B.zeros3()
    al = B.zeros3()
    ao = B.zeros3()
    for k in range(len(fr.u)):
        if k > 0:
            rr = fr.o[k] - fr.o[k - 1]
            ao = ao + B.cross(al, rr) + B.cross(w, B.cross(w, rr))
        al = al + B.cross(w, B.scale(fr.u[k], B.joint(dq, k)))
        w = w + B.scale(fr.u[k], B.joint(dq, k))
    rc = c - fr.o[-1]
    return ao + B.cross(al, rc) + B.cross(w, B.cross(w, rc))


def rnea(B, chain: Chain, fr: Frames, dq, ddq, a_base):
    """Recursive Newton–Euler: the joint torques of the links' inertia, ``M(q) q̈ + C(q, q̇) q̇``
    plus the base acceleration's share (``a_base = −g`` gives the gravity torques ``g(q)``),
    at the frames ``fr`` for the joint velocities ``dq`` (None: zero) and accelerations ``ddq``.
    The links' own inertia only (no armature, no damping)."""
    if chain.masses is None or chain.inertias is None:
        raise ValueError(f"chain {chain.name!r} has no link masses and inertias (kinematics only)")
    n = chain.n_joints
    w = B.zeros3()
    al = B.zeros3()
    ao = a_base
    F, Nm, coms = [], [], []
    for k in range(n):
        if k > 0:
            rr = fr.o[k] - fr.o[k - 1]
            ao = ao + B.cross(al, rr) + B.cross(w, B.cross(w, rr))
        if dq is not None:
            al = al + B.cross(w, B.scale(fr.u[k], B.joint(dq, k)))
            w = w + B.scale(fr.u[k], B.joint(dq, k))
        al = al + B.scale(fr.u[k], B.joint(ddq, k))
        rcm = B.col(fr.R[k], 2) * (float(chain.lengths[k]) / 2.0)
        ac = ao + B.cross(al, rcm) + B.cross(w, B.cross(w, rcm))
        Iw = B.inertia_world(fr.R[k], chain.inertias[k])
        F.append(float(chain.masses[k]) * ac)
        Nm.append(B.mv(Iw, al) + B.cross(w, B.mv(Iw, w)))
        coms.append(fr.o[k] + rcm)
    tau: list[Any] = [None] * n
    f_next = B.zeros3()
    n_next = B.zeros3()
    for k in range(n - 1, -1, -1):
        f_k = F[k] + f_next
        n_k = Nm[k] + n_next + B.cross(coms[k] - fr.o[k], F[k])
        if k < n - 1:
            n_k = n_k + B.cross(fr.o[k + 1] - fr.o[k], f_next)
        tau[k] = B.dot(fr.u[k], n_k)
        f_next, n_next = f_k, n_k
    return B.vector(tau)
