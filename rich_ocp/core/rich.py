"""Pure-numpy core of the Reactional Internal Contact Hypothesis (RICH); no I/O.

Equation numbers are those of the paper ("Robotic Handwriting: Multi-contact Manipulation
based on Reactional Internal Contact Hypothesis"); conventions follow ``docs/conventions.md``.
Every force is the force applied **to the pen**. All geometry functions accept leading batch
axes (``(..., 3)`` points etc.) and are vectorised with numpy broadcasting (no Python loop
over the batch).

Frames
------
Object frame (Fig. 3): origin ``p_o`` = pen centre of mass on the axis; ``z_o`` = axis unit
vector from the tip ``p_e`` towards the palm contact ``p_r``; ``x_o`` = unit vector
perpendicular to ``z_o`` from the axis towards ``p_r``; ``y_o = z_o × x_o``
(:func:`object_frame`). Contact frame of finger i (Appendix): ``e_r`` the outward surface
normal (component of ``p_i − p_axis`` perpendicular to ``z_o``, normalised),
``e_θ = z_o × e_r``, ``e_z = z_o`` (:func:`contact_frames`).

Grasp matrices (eq. 3)
----------------------
``G_i = [I3; [p_i − p_o]×]`` (6×3), ``G_f = [G_1 … G_n]`` (6×3n), a unit tip force
``G_e = [I3; [p_e − p_o]×]`` and the palm contact ``G_r = [I3; [p_r − p_o]×]``.

RICH (eqs. 4–8)
---------------
The palm pushes the pen with ``f̃_r = −ξ x_o`` at ``p_r``. Because ``p_r − p_o = L z_o + ρ x_o``
(``ρ`` the pen radius) and ``x_o × x_o = 0``, ``G_r f̃_r = [−ξ x_o; −ξ L y_o]`` (eq. 4).
The reaction magnitude that cancels the fingers' moment about their centroid ``p_c`` along
``y_o`` (eq. 5) is ``ξ* = max(0, ‖p_e − p_c‖/‖p_r − p_c‖ · x_oᵀ U w_d)``, ``U = [I3 0]`` (eq. 6),
exact when ``p_e, p_c, p_r`` lie on the axis. The fingers must then produce the reduced
wrench ``w̃ = w_d − G_r f̃_r`` (eqs. 7–8); RICH is active only when ``x_oᵀ U w_d > 0``.

Friction (A.1–A.9)
------------------
``C_i = [c_r, c_θ, c_z] = B_i f_i`` with ``B_i = [−e_rᵀ; e_θᵀ; e_zᵀ]`` (A.7) and
``A_i C_i ≥ P_i`` (A.8): ``c_r ≥ 0``, ``c_r ≤ c_max``, ``|c_θ| ≤ μ c_r``, ``|c_z| ≤ μ c_r``;
stacked block-diagonally, ``A B f ≥ P`` (A.9). The exact cone ``‖(c_θ, c_z)‖ ≤ μ c_r`` is
the option ``model='cone'`` (cvxpy/Clarabel only).

Closed-form pseudo-inverse and null space of ``G_f``
----------------------------------------------------
With ``r_i = p_i − p_c``, the minimum-norm solution of ``G_f f = w = [F; M_o]`` is
``f_i = F/n + β × r_i`` with ``J β = M_c``, ``M_c = M_o − (p_c − p_o) × F`` and
``J = Σ_i (‖r_i‖² I − r_i r_iᵀ)`` (Lagrange conditions ``f_i = α + β × r_i``; ``Σ r_i = 0``).
That is ``G_f^# w`` (eq. 19) without an SVD. For three non-collinear contacts the null space
of ``G_f`` (internal forces) is spanned by equal and opposite forces along the lines joining
contact pairs, ``[d_12; −d_12; 0]``, ``[d_13; 0; −d_13]``, ``[0; d_23; −d_23]``
(``d_ij = p_j − p_i``), orthonormalised here by Gram–Schmidt (in the ``W_f`` inner product
for the QP, so that its Hessian becomes the identity).

Min-norm force QP (eqs. 9–14, grasp quality)
--------------------------------------------
``f* = argmin Σ f_iᵀ W_f f_i`` s.t. ``G_f f = w̃`` and the friction rows. With
``f = f_0 + N λ`` (N W-orthonormal, f_0 the W-orthogonal particular solution) this is
``min ‖λ‖² s.t. A B N λ ≥ P − A B f_0``: 3 variables, 18 rows, solved for whole batches by
the exact dual active-set kernel :func:`rich_ocp.core.qp.solve_projection_batch` ("fast" path),
or per problem by cvxpy/Clarabel (DPP-compiled once; the only path for the cone) or by DAQP.
Quality ratio ``R_j = ŵ_jᵀ W_w ŵ_j / Σ f*_iᵀ W_f f*_i`` with the **unreduced** basis wrench
``ŵ_j = G_e f_d``, ``f_d ∈ {±e_x, ±e_y, ±e_z}`` of the world frame (eqs. 10–13), and
``Q_g`` = mean of the six ``R_j`` (eq. 14), NaN when a sample is degenerate (< 6 achievable).

Per-step force LP (eqs. 18–22)
------------------------------
``f = G_f^# w̃ + N_f λ`` (N_f orthonormal); maximise ``d`` s.t.
``A B N_f λ − W_d d ≥ P − A B G_f^# w̃`` and ``d ≥ 0``, ``W_d = [w_1; w_2; w_3]``,
``w_i = [0, 1/μ, 1, 1, 1, 1]ᵀ`` (:class:`ForceLP`, DAQP; :class:`ForceLPReference`,
cvxpy). Status, never an exception:

* ``'optimal'``  – the LP (22) is feasible (``d ≥ 0``);
* ``'relaxed'``  – (22) is infeasible; ``d ≥ 0`` is dropped and the least-violating
  solution (``d < 0``: every weighted row violated by at most ``−d``) is returned;
* ``'fallback'`` – even that is infeasible, i.e. no internal force keeps every
  ``c_r ≥ 0`` (that row has weight 0, so ``d`` cannot relax it). The row ``c_r ≥ 0`` then
  also gets weight 1 (``w_i = [1, 1/μ, 1, 1, 1, 1]``) and ``d`` is free: this LP is always
  feasible and bounded and minimises the largest weighted violation of all rows.
  For three non-collinear contacts *on the pen surface* this case cannot occur: by Farkas'
  lemma it needs a rigid twist under which every contact moves purely radially outwards;
  a rigid twist keeps ``‖p_i − p_j‖`` constant, i.e. ``ρ (s_i + s_j)(1 − e_r,iᵀe_r,j) = 0``
  for outward speeds ``s ≥ 0``, which forces all contacts to the same angle (collinear).
  The branch is kept for rows given directly (:meth:`ForceLP.solve_rows`) and round-off.

In every case ``G_f f = w̃`` holds to round-off (the equality is built into ``f``).
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from rich_ocp.core import qp as _qp

FRICTION_MODELS = ("pyramid", "cone")
QP_PATHS = ("fast", "cvxpy", "daqp")

# A_i of (A.8): rows act on C_i = [c_r, c_θ, c_z]
_A_ROWS = np.array([[1.0, 0, 0], [-1, 0, 0], [1, 1, 0], [1, -1, 0], [1, 0, 1], [1, 0, -1]])


def _a_block(mu: float) -> np.ndarray:
    A = _A_ROWS.copy()
    A[2:, 0] = mu
    return A


# --------------------------------------------------------------------------- geometry
def skew(v) -> np.ndarray:
    """``[v]×`` with ``[v]× u = v × u``; ``v`` (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    S = np.zeros(v.shape + (3,))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def _cross(a, b):
    """Broadcasting cross product of (..., 3) arrays (cheaper than ``np.cross``)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _unit(v, what: str):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n <= 1e-12):
        raise ValueError(f"{what}: zero-length vector cannot be normalised")
    return v / n


def grasp_matrix(points, p_o) -> np.ndarray:
    """Eq. (3): ``[G_1 … G_n]`` with ``G_i = [I3; [p_i − p_o]×]``.

    points (..., n, 3), p_o (..., 3) (broadcast) -> (..., 6, 3n).
    """
    points = np.asarray(points, dtype=float)
    p_o = np.asarray(p_o, dtype=float)
    rel = points - p_o[..., None, :]
    n = points.shape[-2]
    shape = rel.shape[:-2]
    G = np.zeros(shape + (6, n, 3))
    G[..., :3, :, :] = np.eye(3)[:, None, :]
    G[..., 3:, :, :] = np.moveaxis(skew(rel), -3, -2)       # (...,3,n,3)
    return G.reshape(shape + (6, 3 * n))


def tip_grasp_matrix(p_e, p_o) -> np.ndarray:
    """``G_e = [I3; [p_e − p_o]×]`` (..., 6, 3)."""
    return grasp_matrix(np.asarray(p_e, float)[..., None, :], p_o)


def object_frame(z_o, p_axis, p_r):
    """Object frame axes ``(x_o, y_o, z_o)`` (each (..., 3)).

    ``z_o`` (tip -> palm direction, normalised here), ``p_axis`` any point of the axis,
    ``p_r`` the palm contact (must not lie on the axis).
    """
    z = _unit(np.asarray(z_o, dtype=float), "object_frame z_o")
    v = np.asarray(p_r, dtype=float) - np.asarray(p_axis, dtype=float)
    v = v - np.sum(v * z, axis=-1, keepdims=True) * z
    x = _unit(v, "object_frame (p_r lies on the pen axis, x_o undefined)")
    return x, _cross(z, x), np.broadcast_to(z, x.shape).copy()


def contact_frames(contacts, p_axis, z_o):
    """Cylindrical contact frames ``(e_r, e_θ, e_z)``, each (..., n, 3).

    ``e_r`` = outward pen-surface normal (component of ``p_i − p_axis`` ⊥ ``z_o``),
    ``e_θ = z_o × e_r``, ``e_z = z_o``. ``z_o`` must be a unit vector.
    """
    c = np.asarray(contacts, dtype=float)
    z = np.asarray(z_o, dtype=float)[..., None, :]
    v = c - np.asarray(p_axis, dtype=float)[..., None, :]
    v = v - np.sum(v * z, axis=-1, keepdims=True) * z
    e_r = _unit(v, "contact_frames (contact on the pen axis)")
    z_b = np.broadcast_to(z, e_r.shape)
    return e_r, _cross(z_b, e_r), z_b.copy()


# --------------------------------------------------------------------------- RICH
def xi_star(w_d, p_e, p_c, p_r, x_o) -> np.ndarray:
    """Eq. (6): ``ξ* = max(0, ‖p_e − p_c‖/‖p_r − p_c‖ · x_oᵀ U w_d)``; shape (...)."""
    w_d = np.asarray(w_d, dtype=float)
    ratio = (np.linalg.norm(np.asarray(p_e, float) - p_c, axis=-1)
             / np.linalg.norm(np.asarray(p_r, float) - p_c, axis=-1))
    return np.maximum(0.0, ratio * np.sum(np.asarray(x_o, float) * w_d[..., :3], axis=-1))


def reaction_wrench(xi, p_o, p_r, x_o) -> np.ndarray:
    """``G_r f̃_r`` for ``f̃_r = −ξ x_o`` applied at ``p_r`` (eq. 4); (..., 6)."""
    xi = np.asarray(xi, dtype=float)[..., None]
    f_r = -xi * np.asarray(x_o, dtype=float)
    m_r = _cross(np.asarray(p_r, float) - p_o, f_r)
    return np.concatenate([f_r, m_r], axis=-1)


def reduced_wrench(w_d, contacts, p_o, p_e, p_r, x_o, rich: bool = True):
    """Eqs. (7–8): ``(w̃, ξ*)`` with ``w̃ = w_d − G_r f̃_r``, ``f̃_r = −ξ* x_o`` at ``p_r``.

    w_d (..., 6), contacts (..., n, 3) (only their centroid ``p_c`` is used), points
    (..., 3). ``rich=False`` returns ``(w_d, 0)``.
    """
    w_d = np.asarray(w_d, dtype=float)
    if not rich:
        return w_d.copy(), np.zeros(w_d.shape[:-1])
    p_c = np.asarray(contacts, dtype=float).mean(axis=-2)
    xi = xi_star(w_d, p_e, p_c, p_r, x_o)
    return w_d - reaction_wrench(xi, p_o, p_r, x_o), xi


def basis_wrenches(p_e, p_o) -> np.ndarray:
    """Eqs. (12–13): rows ``ŵ_j = G_e f_d``, ``f_d = +e_x, −e_x, +e_y, −e_y, +e_z, −e_z``.

    Returns (..., 6, 6) with the wrench index on axis −2.
    """
    F = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    rel = np.asarray(p_e, dtype=float) - np.asarray(p_o, dtype=float)
    rel = np.broadcast_to(rel[..., None, :], rel.shape[:-1] + (6, 3))
    return np.concatenate([np.broadcast_to(F, rel.shape), _cross(rel, F)], axis=-1)


# --------------------------------------------------------------------------- friction
def friction_rows(contacts, p_axis, z_o, mu: float) -> np.ndarray:
    """Per-finger ``A_i B_i`` (A.8 times A.7): (..., n, 6, 3)."""
    e_r, e_t, e_z = contact_frames(contacts, p_axis, z_o)
    B = np.stack([-e_r, e_t, e_z], axis=-2)                  # (..., n, 3, 3)
    return _a_block(mu) @ B


def friction_matrices(contacts, p_axis, z_o, mu: float, c_max: float):
    """A.8–A.9 for n contacts: ``A`` (..., 6n, 3n) and ``B`` (..., 3n, 3n) block diagonal,
    ``P`` (..., 6n) with ``P_i = [0, −c_max, 0, 0, 0, 0]``; ``A B f ≥ P``."""
    e_r, e_t, e_z = contact_frames(contacts, p_axis, z_o)
    n = e_r.shape[-2]
    batch = e_r.shape[:-2]
    Bi = np.stack([-e_r, e_t, e_z], axis=-2)                 # (..., n, 3, 3)
    A = np.zeros(batch + (6 * n, 3 * n))
    B = np.zeros(batch + (3 * n, 3 * n))
    Ai = _a_block(mu)
    for i in range(n):                                       # loop over fingers only
        A[..., 6 * i:6 * i + 6, 3 * i:3 * i + 3] = Ai
        B[..., 3 * i:3 * i + 3, 3 * i:3 * i + 3] = Bi[..., i, :, :]
    P = np.zeros(batch + (6 * n,))
    P[..., 1::6] = -c_max
    return A, B, P


def _check_model(model: str, path: str | None = None):
    if model not in FRICTION_MODELS:
        raise ValueError(f"friction_model: {model!r} is not one of {list(FRICTION_MODELS)}")
    if path is not None:
        if path not in QP_PATHS:
            raise ValueError(f"qp path: {path!r} is not one of {list(QP_PATHS)}")
        if model == "cone" and path != "cvxpy":
            raise ValueError("friction_model 'cone' is solved only by path 'cvxpy' "
                             f"(got path {path!r}); allowed paths for 'cone': ['cvxpy']")


# --------------------------------------------------------------------------- G_f^#, null space
def _inv3(J):
    """Closed-form inverse of (..., 3, 3) matrices (adjugate / determinant)."""
    c0 = _cross(J[..., 1, :], J[..., 2, :])
    c1 = _cross(J[..., 2, :], J[..., 0, :])
    c2 = _cross(J[..., 0, :], J[..., 1, :])
    det = np.sum(J[..., 0, :] * c0, axis=-1)
    return np.stack([c0, c1, c2], axis=-1) / det[..., None, None]


def min_norm_solution(contacts, p_o, w) -> np.ndarray:
    """``G_f^# w`` in closed form (see module docstring): contacts (..., n, 3), w (..., 6)
    -> (..., 3n). Needs non-collinear contacts (n ≥ 3)."""
    c = np.asarray(contacts, dtype=float)
    w = np.asarray(w, dtype=float)
    n = c.shape[-2]
    p_c = c.mean(axis=-2)
    r = c - p_c[..., None, :]
    F, Mo = w[..., :3], w[..., 3:]
    Mc = Mo - _cross(p_c - np.asarray(p_o, float), F)
    J = (np.sum(r * r, axis=(-1, -2))[..., None, None] * np.eye(3)
         - np.einsum("...ki,...kj->...ij", r, r))
    beta = np.einsum("...ij,...j->...i", _inv3(J), Mc)
    f = F[..., None, :] / n + _cross(beta[..., None, :], r)
    return f.reshape(f.shape[:-2] + (3 * n,))


def pinv_grasp(contacts, p_o) -> np.ndarray:
    """``G_f^#`` (..., 3n, 6) in closed form (columns = min-norm solutions of unit wrenches)."""
    c = np.asarray(contacts, dtype=float)
    E = np.eye(6)
    cols = min_norm_solution(c[..., None, :, :], np.asarray(p_o, float)[..., None, :], E)
    return np.swapaxes(cols, -1, -2)


def _raw_null(contacts):
    c = np.asarray(contacts, dtype=float)
    if c.shape[-2] != 3:
        raise ValueError("closed-form null space needs exactly 3 contacts "
                         f"(got {c.shape[-2]})")
    d12, d13, d23 = c[..., 1, :] - c[..., 0, :], c[..., 2, :] - c[..., 0, :], \
        c[..., 2, :] - c[..., 1, :]
    Nr = np.zeros(c.shape[:-2] + (3, 3, 3))                   # (..., col, finger, xyz)
    Nr[..., 0, 0, :], Nr[..., 0, 1, :] = d12, -d12
    Nr[..., 1, 0, :], Nr[..., 1, 2, :] = d13, -d13
    Nr[..., 2, 1, :], Nr[..., 2, 2, :] = d23, -d23
    return Nr.reshape(c.shape[:-2] + (3, 9))


def null_space(contacts, W_f=None) -> np.ndarray:
    """Closed-form basis of the null space of ``G_f`` for 3 contacts: (..., 9, 3).

    Orthonormal (``NᵀN = I``), or W-orthonormal (``Nᵀ (I3⊗W_f) N = I``) if ``W_f`` given.
    """
    Nr = _raw_null(contacts)                                   # (..., 3, 9) rows = vectors
    W = np.eye(3) if W_f is None else np.asarray(W_f, dtype=float)
    Wfull = np.kron(np.eye(3), W)
    out = np.empty_like(Nr)
    for k in range(3):                                         # Gram–Schmidt, 3 columns
        v = Nr[..., k, :].copy()
        for j in range(k):
            v -= np.einsum("...i,ij,...j->...", out[..., j, :], Wfull, v)[..., None] \
                * out[..., j, :]
        nv = np.sqrt(np.einsum("...i,ij,...j->...", v, Wfull, v))
        out[..., k, :] = v / nv[..., None]
    return np.swapaxes(out, -1, -2)


# --------------------------------------------------------------------------- min-norm QP
@dataclass(frozen=True)
class QPBatchResult:
    """Min-norm force QPs for a batch ``(N, J)``: forces (N,J,9), objective Σ fᵀW_f f,
    feasible (N,J) bool, status (N,J) int8 (``rich_ocp.core.qp`` codes; cvxpy path: 0 optimal,
    1 infeasible, 2 other solver failure)."""

    forces: np.ndarray
    objective: np.ndarray
    feasible: np.ndarray
    status: np.ndarray


def _row_norms(mu: float) -> np.ndarray:
    """Norms (18,) of the rows of ``A B`` (B orthonormal, so those of ``A``): a relaxation
    ``relax`` [N] of every half-space ``(A B f)_k ≥ P_k`` is ``P_k − relax ‖(A B)_k‖``."""
    return np.tile(np.linalg.norm(_a_block(mu), axis=1), 3)


def _fast_chunk(contacts, p_axis, z_o, w_tilde, mu, c_max, W_f, relax=0.0):
    """Fast pyramid path for one chunk: contacts (N,3,3), w_tilde (N,J,6); every row
    relaxed by ``relax`` [N] (see :func:`min_norm_forces`)."""
    N, J = w_tilde.shape[:2]
    Nw = null_space(contacts, W_f)                              # (N,9,3)
    Wfull = np.kron(np.eye(3), W_f)
    f0 = min_norm_solution(contacts[:, None], p_axis[:, None], w_tilde)   # (N,J,9)
    # W-orthogonal particular solution: f0 <- f0 - N (Nᵀ W f0)
    coef = np.einsum("nik,ij,nqj->nqk", Nw, Wfull, f0)
    f0 = f0 - np.einsum("nik,nqk->nqi", Nw, coef)
    AB = friction_rows(contacts, p_axis, z_o, mu)               # (N,3,6,3)
    Nb = Nw.reshape(N, 3, 3, 3)                                 # (N,finger,xyz,col)
    M = (AB @ Nb).reshape(N, 18, 3)
    P = np.zeros(18)
    P[1::6] = -c_max
    P = P - np.asarray(relax, float)[..., None] * _row_norms(mu)       # (18,) or (N,J,18)
    b = P - np.einsum("nfrx,nqfx->nqfr", AB, f0.reshape(N, J, 3, 3)).reshape(N, J, 18)
    Mrep = np.broadcast_to(M[:, None], (N, J, 18, 3)).reshape(N * J, 18, 3)
    lam, status, _ = _qp.solve_projection_batch(Mrep, b.reshape(N * J, 18))
    lam = lam.reshape(N, J, 3)
    f = f0 + np.einsum("nik,nqk->nqi", Nw, lam)
    obj = np.einsum("nqi,ij,nqj->nq", f, Wfull, f)
    return f, obj, status.reshape(N, J)


def _fast_chunk_star(args):
    return _fast_chunk(*args)


def _as_batch(x, N, what):
    x = np.asarray(x, dtype=float)
    if x.shape == (3,):
        return np.broadcast_to(x, (N, 3)).copy()
    if x.shape != (N, 3):
        raise ValueError(f"{what}: expected shape (3,) or ({N}, 3), got {x.shape}")
    return x


def _solver_opts(solver: str) -> dict:
    """Tight tolerances for the references (Clarabel defaults are ~1e-8)."""
    if solver == "CLARABEL":
        return {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10,
                "tol_ktratio": 1e-8}
    return {}


class MinNormQPReference:
    """cvxpy reference of the min-norm force QP, formulated once with Parameters (DPP).

    ``min Σ f_iᵀ W_f f_i`` s.t. ``G_f f = w̃`` and, for ``model='pyramid'``, ``A B f ≥ P``;
    for ``model='cone'``, ``‖(c_θ, c_z)‖ ≤ μ c_r`` and ``0 ≤ c_r ≤ c_max`` per finger
    (written with ``μ``-scaled rows so that the problem stays DPP). Solved by Clarabel.
    """

    def __init__(self, n_contacts: int = 3, W_f=None, model: str = "pyramid",
                 solver: str = "CLARABEL"):
        import cvxpy as cp
        _check_model(model)
        self.n, self.model, self.solver = n_contacts, model, solver
        n3 = 3 * n_contacts
        W = np.eye(3) if W_f is None else np.asarray(W_f, dtype=float)
        Lw = np.linalg.cholesky(W)                      # fᵀWf = ‖Lwᵀ f_i‖²
        self.f = cp.Variable(n3)
        self.G = cp.Parameter((6, n3))
        self.w = cp.Parameter(6)
        Lfull = np.kron(np.eye(n_contacts), Lw.T)
        cons = [self.G @ self.f == self.w]
        if model == "pyramid":
            self.AB = cp.Parameter((6 * n_contacts, n3))
            self.P = cp.Parameter(6 * n_contacts)
            cons.append(self.AB @ self.f >= self.P)
        else:
            self.Bs = cp.Parameter((n3, n3))            # rows: μ(−e_r), e_θ, e_z per finger
            self.cmu = cp.Parameter(nonneg=True)        # μ c_max
            self.rel = cp.Parameter()                   # relaxation of the cone [N · μ-scaled]
            C = self.Bs @ self.f
            for i in range(n_contacts):
                cons += [cp.SOC(C[3 * i] + self.rel, C[3 * i + 1:3 * i + 3]),
                         C[3 * i] <= self.cmu + self.rel]
        self.problem = cp.Problem(cp.Minimize(cp.sum_squares(Lfull @ self.f)), cons)
        if not self.problem.is_dpp():
            raise RuntimeError("MinNormQPReference is not DPP")   # a bug, not user input

    def solve(self, contacts, p_o, p_axis, z_o, w_tilde, mu, c_max, relax: float = 0.0):
        """One problem -> (f (3n,) or NaN, objective, feasible, status code); constraints
        relaxed by ``relax`` [N] (see :func:`min_norm_forces`)."""
        import cvxpy as cp
        self.G.value = grasp_matrix(contacts, p_o)
        self.w.value = np.asarray(w_tilde, float)
        if self.model == "pyramid":
            A, B, P = friction_matrices(contacts, p_axis, z_o, mu, c_max)
            self.AB.value = A @ B
            self.P.value = P - relax * np.linalg.norm(A, axis=1)
        else:
            _, B, _ = friction_matrices(contacts, p_axis, z_o, mu, c_max)
            B = B.copy()
            B[0::3] *= mu
            self.Bs.value = B
            self.cmu.value = mu * c_max
            self.rel.value = mu * relax
        try:
            self.problem.solve(solver=self.solver, **_solver_opts(self.solver))
        except cp.SolverError:
            return np.full(3 * self.n, np.nan), np.nan, False, 2
        st = self.problem.status
        if st in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            f = np.array(self.f.value)
            return f, float(self.problem.value), True, 0
        if st in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            return np.full(3 * self.n, np.nan), np.nan, False, 1
        return np.full(3 * self.n, np.nan), np.nan, False, 2


def daqp_min_norm_qp(G, AB, P, w_tilde, W_f=None):
    """One min-norm force QP (9 variables, 6 equalities, 18 rows) by DAQP directly.

    Returns (f, objective, feasible, exitflag). Used as the per-problem baseline."""
    import daqp
    n3 = G.shape[1]
    W = np.eye(3) if W_f is None else np.asarray(W_f, dtype=float)
    H = 2.0 * np.kron(np.eye(n3 // 3), W)
    A = np.vstack([G, AB])
    bl = np.concatenate([w_tilde, P])
    bu = np.concatenate([w_tilde, np.full(P.shape, 1e30)])
    sense = np.zeros(A.shape[0], dtype=np.int32)
    sense[:6] = 5
    x, fval, flag, _ = daqp.solve(H, np.zeros(n3), A, bu, bl, sense)
    if flag == 1:
        return np.asarray(x), float(x @ (H @ x) / 2), True, flag
    return np.full(n3, np.nan), np.nan, False, flag


def min_norm_forces(contacts, p_axis, z_o, w_tilde, mu: float, c_max: float, W_f=None,
                    model: str = "pyramid", path: str = "fast", processes: int | None = None,
                    chunk: int = 4096, relax: float = 0.0) -> QPBatchResult:
    """Min-norm force QPs for N grasps × J wrenches.

    contacts (N,3,3); p_axis, z_o (3,) or (N,3) (``p_axis`` = a point of the pen axis,
    e.g. ``p_o``; moments are taken about it); w_tilde (N,J,6) the wrenches the fingers
    must produce. ``path='fast'`` (pyramid only) = closed-form null space + exact batched
    dual active-set kernel, spread over ``processes`` workers (default: ``os.cpu_count()``
    when N·J > 20,000) in chunks of ``chunk`` grasps; ``'cvxpy'`` = :class:`MinNormQPReference`;
    ``'daqp'`` = :func:`daqp_min_norm_qp` per problem.

    ``relax`` [N] (a number or an (N, J) array; default 0: the exact problem) moves every
    friction and force-limit constraint outwards by that distance in force space: pyramid rows
    ``(A B f)_k ≥ P_k − relax ‖(A B)_k‖``; cone ``‖(c_θ, c_z)‖ ≤ μ (c_r + relax)``,
    ``c_r ≤ c_max + relax``. A negative ``relax`` tightens them. :func:`grasp_quality_batch`
    uses it to decide achievability with a band (docs/conventions.md, "Decisions and
    tolerances").
    """
    _check_model(model, path)
    contacts = np.asarray(contacts, dtype=float)
    if contacts.ndim != 3 or contacts.shape[1:] != (3, 3):
        raise ValueError(f"contacts: expected shape (N, 3, 3), got {contacts.shape}")
    N = contacts.shape[0]
    w_tilde = np.asarray(w_tilde, dtype=float)
    if w_tilde.ndim != 3 or w_tilde.shape[0] != N or w_tilde.shape[2] != 6:
        raise ValueError(f"w_tilde: expected shape ({N}, J, 6), got {w_tilde.shape}")
    J = w_tilde.shape[1]
    relax = np.broadcast_to(np.asarray(relax, dtype=float), (N, J))
    p_axis = _as_batch(p_axis, N, "p_axis")
    z_o = _as_batch(z_o, N, "z_o")
    z_o = z_o / np.linalg.norm(z_o, axis=1, keepdims=True)
    W = np.eye(3) if W_f is None else np.asarray(W_f, dtype=float)
    if path == "fast":
        if processes is None:
            processes = (os.cpu_count() or 1) if N * J > 20000 else 1
        starts = range(0, N, chunk)
        args = [(contacts[s:s + chunk], p_axis[s:s + chunk], z_o[s:s + chunk],
                 w_tilde[s:s + chunk], mu, c_max, W, relax[s:s + chunk]) for s in starts]
        if processes > 1 and len(args) > 1:
            with ProcessPoolExecutor(max_workers=processes) as ex:
                parts = list(ex.map(_fast_chunk_star, args))
        else:
            parts = [_fast_chunk(*a) for a in args]
        f = np.concatenate([p[0] for p in parts]) if parts else np.zeros((0, J, 9))
        obj = np.concatenate([p[1] for p in parts]) if parts else np.zeros((0, J))
        st = np.concatenate([p[2] for p in parts]) if parts else np.zeros((0, J), np.int8)
        feas = st == _qp.OPTIMAL
        return QPBatchResult(f, np.where(feas, obj, np.nan), feas, st)
    f = np.full((N, J, 9), np.nan)
    obj = np.full((N, J), np.nan)
    st = np.zeros((N, J), dtype=np.int8)
    if path == "cvxpy":
        ref = MinNormQPReference(3, W, model)
        for n in range(N):
            for j in range(J):
                f[n, j], obj[n, j], _, st[n, j] = ref.solve(
                    contacts[n], p_axis[n], p_axis[n], z_o[n], w_tilde[n, j], mu, c_max, relax[n, j])
    else:  # daqp
        for n in range(N):
            G = grasp_matrix(contacts[n], p_axis[n])
            A, B, P = friction_matrices(contacts[n], p_axis[n], z_o[n], mu, c_max)
            AB = A @ B
            rn = np.linalg.norm(A, axis=1)
            for j in range(J):
                f[n, j], obj[n, j], ok, flag = daqp_min_norm_qp(G, AB, P - relax[n, j] * rn, w_tilde[n, j], W)
                st[n, j] = 0 if ok else (1 if flag == -1 else 2)
    return QPBatchResult(f, obj, st == 0, st)


def grasp_quality_batch(contacts, p_o, p_e, p_r, z_o, x_o, mu: float, c_max: float,
                        W_w=None, W_f=None, rich: bool = True, model: str = "pyramid",
                        path: str = "fast", processes: int | None = None,
                        band: float = 0.0) -> dict:
    """Grasp quality of N three-finger grasps (eqs. 9–14; docs/conventions.md "Grasp quality").

    contacts (N,3,3); p_o, p_e, p_r, z_o, x_o (3,) or (N,3). For each of the six basis
    wrenches ``ŵ_j`` (:func:`basis_wrenches`, order +x, −x, +y, −y, +z, −z) the wrench is
    reduced with RICH (eq. 8) if ``rich``, then the min-norm force QP is solved.

    Achievability with a band (docs/conventions.md, "Decisions and tolerances"): with
    ``band`` > 0 [N], a basis wrench is achievable when its QP is feasible with every
    friction and force-limit constraint relaxed by ``band`` (:func:`min_norm_forces`,
    ``relax``), the band on the accepting side. The QP is solved exactly first; a wrench
    infeasible exactly is solved again relaxed (its forces, if then achievable, are those
    of the relaxed QP: no constraint violated by more than ``band``), a wrench feasible
    exactly is solved again tightened by ``band`` to tell whether it lies in the band.
    ``band = 0`` is the plain verdict (one solve).

    Returns a dict of arrays: ``forces`` (N,6,9) (NaN where not achievable), ``feasible``
    (N,6), ``status`` (N,6), ``xi`` (N,6) reaction magnitudes, ``R`` (N,6)
    ``= ŵ_jᵀW_wŵ_j / Σ f*ᵀW_f f*`` (NaN where not achievable), ``n_achievable`` (N,),
    ``mean_force`` (N,) mean of ``‖f*_j‖₂`` over achievable j (NaN if none), ``q_g`` (N,)
    mean of the six ``R_j`` (NaN when degenerate, i.e. fewer than 6 achievable),
    ``in_band`` (N,6) the wrenches feasible relaxed but not proven feasible tightened by
    ``band`` (all False when ``band = 0``).
    """
    contacts = np.asarray(contacts, dtype=float)
    N = contacts.shape[0]
    p_o, p_e, p_r = (_as_batch(v, N, k) for v, k in ((p_o, "p_o"), (p_e, "p_e"), (p_r, "p_r")))
    z_o, x_o = _as_batch(z_o, N, "z_o"), _as_batch(x_o, N, "x_o")
    W_w = np.eye(6) if W_w is None else np.asarray(W_w, dtype=float)
    W_f = np.eye(3) if W_f is None else np.asarray(W_f, dtype=float)
    w_hat = basis_wrenches(p_e, p_o)                                   # (N,6,6)
    w_t, xi = reduced_wrench(w_hat, contacts[:, None], p_o[:, None], p_e[:, None],
                             p_r[:, None], x_o[:, None], rich=rich)
    res = min_norm_forces(contacts, p_o, z_o, w_t, mu, c_max, W_f, model, path, processes)
    in_band = np.zeros(res.status.shape, dtype=bool)
    if band > 0 and N:
        # second solve: relaxed where infeasible exactly, tightened where feasible exactly
        exact_ok = res.status == _qp.OPTIMAL
        exact_no = res.status == _qp.INFEASIBLE
        relax = np.where(exact_no, band, -band)
        res2 = min_norm_forces(contacts, p_o, z_o, w_t, mu, c_max, W_f, model, path, processes, relax=relax)
        gained = exact_no & (res2.status == _qp.OPTIMAL)
        # tightened: not proven feasible (infeasible, or the solver gave up: Clarabel can hit
        # its iteration cap on a problem infeasible by a hair) puts it in the band
        in_band = gained | (exact_ok & (res2.status != _qp.OPTIMAL))
        forces = np.where(gained[..., None], res2.forces, res.forces)
        objective = np.where(gained, res2.objective, res.objective)
        status = np.where(gained, res2.status, res.status).astype(res.status.dtype)
        res = QPBatchResult(forces, objective, status == _qp.OPTIMAL, status)
    num = np.einsum("nji,ik,njk->nj", w_hat, W_w, w_hat)
    with np.errstate(divide="ignore", invalid="ignore"):
        R = np.where(res.feasible, num / res.objective, np.nan)
        nf = np.linalg.norm(res.forces, axis=-1)
        n_ach = res.feasible.sum(axis=1)
        mean_force = np.where(n_ach > 0,
                              np.where(res.feasible, nf, 0.0).sum(axis=1) / n_ach, np.nan)
    q_g = np.where(n_ach == 6, np.nanmean(np.where(res.feasible, R, 0.0), axis=1)
                   if N else np.zeros(0), np.nan)
    return {"forces": res.forces, "feasible": res.feasible, "status": res.status,
            "xi": xi, "R": R, "n_achievable": n_ach, "mean_force": mean_force, "q_g": q_g,
            "in_band": in_band}


# --------------------------------------------------------------------------- per-step LP
@dataclass(frozen=True)
class LPResult:
    """One per-step force LP: finger forces ``f`` (9,) (to the pen), null-space
    coordinates ``lam`` (3,), margin ``d``, ``status`` ('optimal'|'relaxed'|'fallback')."""

    f: np.ndarray
    lam: np.ndarray
    d: float
    status: str

    @property
    def ok(self) -> bool:
        return self.status == "optimal"


LP_STATUSES = ("optimal", "relaxed", "fallback")


def lp_weights(mu: float, fallback: bool = False) -> np.ndarray:
    """``W_d`` (18,) of eq. (21): ``w_i = [0, 1/μ, 1, 1, 1, 1]`` (fallback: first entry 1)."""
    w = np.array([1.0 if fallback else 0.0, 1.0 / mu, 1, 1, 1, 1])
    return np.tile(w, 3)


class ForceLP:
    """Per-step RICH force LP (eqs. 18–22) solved directly by DAQP (LP mode).

    Built once for ``mu``, ``c_max`` (a ``daqp.Model`` workspace is set up once and updated
    in place). :meth:`solve` builds ``A B N_f`` and ``P − A B G_f^# w̃`` in closed form — the
    3×3 algebra (centroid, ``J β = M_c``, Cholesky of the 3×3 Gram matrix of the pairwise
    null vectors, contact frames) in scalar Python, the per-finger products with two small
    numpy matmuls — and solves ``max d`` with ``d`` free: if the optimum has ``d ≥ 0`` it is
    the optimum of (22); if ``d < 0``, (22) is infeasible and this is the 'relaxed'
    least-violating solution. If that LP is infeasible, the 'fallback' weights are used.
    """

    def __init__(self, mu: float, c_max: float, tie_delta: float | None = None):
        import daqp
        if not mu > 0:
            raise ValueError(f"friction mu: must be > 0, got {mu}")
        if not c_max > 0:
            raise ValueError(f"c_max: must be > 0, got {c_max}")
        self.mu, self.c_max = float(mu), float(c_max)
        self._A6 = _a_block(mu)
        self._P = np.zeros(18)
        self._P[1::6] = -c_max
        self._Wd = lp_weights(mu)
        self._Wd_fb = lp_weights(mu, fallback=True)
        self._Alp = np.zeros((18, 4))
        self._Alp[:, 3] = -self._Wd
        self._c = np.array([0.0, 0.0, 0.0, -1.0])
        self._bu = np.full(18, 1e30)
        self._sense = np.zeros(18, dtype=np.int32)
        self._X = np.empty((3, 3, 4))                  # per finger [N_i | f0_i]
        self._model = daqp.Model()
        self._model.setup(np.zeros((4, 4)), self._c, self._Alp, self._bu,
                          np.full(18, -1e30), self._sense)
        self._model.settings = {"eta_prox": 1e-12}     # DAQP's LP (proximal) stops 3e-6 short of d* otherwise
        # the tie-break (sim.lp_tie_break: least_norm; None: the LP's vertex): the least-norm
        # λ of the rows relaxed by tie_delta from the optimum, by DAQP's QP (H = I)
        self.tie_delta = None if tie_delta is None else float(tie_delta)
        self._qp = daqp.Model()
        self._qp.setup(np.eye(3), np.zeros(3), np.zeros((18, 3)), np.full(18, 1e30), np.full(18, -1e30),
                       np.zeros(18, dtype=np.int32))
        self._qp.settings = {"primal_tol": 1e-12}      # DAQP's default 1e-6 leaves rows violated by that much

    def build(self, contacts, p_o, p_axis, z_o, w_tilde):
        """Return ``(M, b, X)``: ``M = A B N_f`` (18,3), ``b = P − A B G_f^# w̃`` (18,),
        ``X`` (3,3,4) per finger ``[N_f,i | (G_f^# w̃)_i]`` (``N_f`` (9,3) orthonormal)."""
        (a0, a1, a2), (b0, b1, b2), (e0, e1, e2) = np.asarray(contacts, float).tolist()
        o0, o1, o2 = np.asarray(p_o, float).tolist()
        x0, x1, x2 = np.asarray(p_axis, float).tolist()
        z0, z1, z2 = np.asarray(z_o, float).tolist()
        F0, F1, F2, M0, M1, M2 = np.asarray(w_tilde, float).tolist()
        # centroid, r_i, moment about p_c
        c0, c1, c2 = (a0 + b0 + e0) / 3.0, (a1 + b1 + e1) / 3.0, (a2 + b2 + e2) / 3.0
        r = ((a0 - c0, a1 - c1, a2 - c2), (b0 - c0, b1 - c1, b2 - c2),
             (e0 - c0, e1 - c1, e2 - c2))
        q0, q1, q2 = c0 - o0, c1 - o1, c2 - o2
        m0 = M0 - (q1 * F2 - q2 * F1)
        m1 = M1 - (q2 * F0 - q0 * F2)
        m2 = M2 - (q0 * F1 - q1 * F0)
        # J = Σ (|r|² I − r rᵀ), solve J β = m_c (adjugate of the symmetric 3×3)
        s00 = s11 = s22 = s01 = s02 = s12 = 0.0
        for (u0, u1, u2) in r:
            s00 += u0 * u0; s11 += u1 * u1; s22 += u2 * u2
            s01 += u0 * u1; s02 += u0 * u2; s12 += u1 * u2
        j00, j11, j22 = s11 + s22, s00 + s22, s00 + s11
        j01, j02, j12 = -s01, -s02, -s12
        k00 = j11 * j22 - j12 * j12
        k01 = j02 * j12 - j01 * j22
        k02 = j01 * j12 - j02 * j11
        k11 = j00 * j22 - j02 * j02
        k12 = j01 * j02 - j00 * j12
        k22 = j00 * j11 - j01 * j01
        det = j00 * k00 + j01 * k01 + j02 * k02
        if not det > 1e-12 * (j00 + j11 + j22) ** 3:
            raise ValueError("ForceLP: fingertip contacts are collinear (G_f has rank < 6)")
        be0 = (k00 * m0 + k01 * m1 + k02 * m2) / det
        be1 = (k01 * m0 + k11 * m1 + k12 * m2) / det
        be2 = (k02 * m0 + k12 * m1 + k22 * m2) / det
        X = self._X
        for i, (u0, u1, u2) in enumerate(r):           # f0_i = F/3 + β × r_i
            X[i, 0, 3] = F0 / 3.0 + be1 * u2 - be2 * u1
            X[i, 1, 3] = F1 / 3.0 + be2 * u0 - be0 * u2
            X[i, 2, 3] = F2 / 3.0 + be0 * u1 - be1 * u0
        # pairwise null vectors n1=[d12;-d12;0], n2=[d13;0;-d13], n3=[0;d23;-d23]
        d12 = (b0 - a0, b1 - a1, b2 - a2)
        d13 = (e0 - a0, e1 - a1, e2 - a2)
        d23 = (e0 - b0, e1 - b1, e2 - b2)
        g11 = 2.0 * (d12[0] ** 2 + d12[1] ** 2 + d12[2] ** 2)
        g22 = 2.0 * (d13[0] ** 2 + d13[1] ** 2 + d13[2] ** 2)
        g33 = 2.0 * (d23[0] ** 2 + d23[1] ** 2 + d23[2] ** 2)
        g12 = d12[0] * d13[0] + d12[1] * d13[1] + d12[2] * d13[2]
        g13 = -(d12[0] * d23[0] + d12[1] * d23[1] + d12[2] * d23[2])
        g23 = d13[0] * d23[0] + d13[1] * d23[1] + d13[2] * d23[2]
        l11 = g11 ** 0.5
        l21, l31 = g12 / l11, g13 / l11
        l22 = (g22 - l21 * l21) ** 0.5
        l32 = (g23 - l31 * l21) / l22
        l33 = (g33 - l31 * l31 - l32 * l32) ** 0.5
        # N = Raw L^-T, U = L^-T upper triangular
        u11, u22, u33 = 1.0 / l11, 1.0 / l22, 1.0 / l33
        u12 = -l21 * u11 * u22
        u23 = -l32 * u22 * u33
        u13 = (l21 * l32 - l22 * l31) * u11 * u22 * u33
        for k in range(3):
            p12, p13, p23 = d12[k], d13[k], d23[k]
            X[0, k, 0] = p12 * u11
            X[0, k, 1] = p12 * u12 + p13 * u22
            X[0, k, 2] = p12 * u13 + p13 * u23
            X[1, k, 0] = -p12 * u11
            X[1, k, 1] = -p12 * u12
            X[1, k, 2] = -p12 * u13 + p23 * u33
            X[2, k, 0] = 0.0
            X[2, k, 1] = -p13 * u22
            X[2, k, 2] = -p13 * u23 - p23 * u33
        # contact frames: B_i = [-e_r; e_θ; e_z]
        Bl = []
        for (p0, p1, p2) in ((a0, a1, a2), (b0, b1, b2), (e0, e1, e2)):
            v0, v1, v2 = p0 - x0, p1 - x1, p2 - x2
            t = v0 * z0 + v1 * z1 + v2 * z2
            v0, v1, v2 = v0 - t * z0, v1 - t * z1, v2 - t * z2
            nv = (v0 * v0 + v1 * v1 + v2 * v2) ** 0.5
            if not nv > 1e-12:
                raise ValueError("ForceLP: a contact lies on the pen axis (e_r undefined)")
            v0, v1, v2 = v0 / nv, v1 / nv, v2 / nv
            Bl.append(((-v0, -v1, -v2),
                       (z1 * v2 - z2 * v1, z2 * v0 - z0 * v2, z0 * v1 - z1 * v0),
                       (z0, z1, z2)))
        Y = self._A6 @ (np.array(Bl) @ X)                  # (3,6,4)
        M = Y[:, :, :3].reshape(18, 3)
        b = self._P - Y[:, :, 3].reshape(18)
        return M, b, X

    def _lp(self, M, b, Wd):
        A = self._Alp
        A[:, :3] = M
        A[:, 3] = -Wd
        self._model.update(A=A, blower=b)
        x, _, flag, _ = self._model.solve()
        return np.array(x) if flag == 1 else None

    def tie_break(self, M, b, Wd, d_floor: float):
        """The least-norm ``λ`` with ``M λ ≥ b + W_d d_floor`` and its margin (``x = [λ, d]``), by
        DAQP's QP; None when DAQP fails. The same problem as :func:`rich_ocp.sim.lp.tie_break`
        (the simulation's own solver), solved by another method."""
        bl = np.asarray(b, float) + np.asarray(Wd, float) * d_floor
        self._qp.update(A=np.ascontiguousarray(M, dtype=float), blower=bl)
        lam, _, flag, _ = self._qp.solve()
        if flag != 1:
            return None
        lam = np.array(lam, float)
        r = (np.asarray(M, float) @ lam - np.asarray(b, float))
        w = np.asarray(Wd, float)
        return np.concatenate([lam, [float(np.min(r[w > 0] / w[w > 0]))]])

    def solve_rows(self, M, b):
        """LP (21–22) on given rows ``M λ − W_d d ≥ b`` -> ``(x = [λ, d], status)``; with
        ``tie_delta`` the least-norm solution within ``tie_delta`` of the optimal margin
        (status ``tie_break_failed`` with the LP's vertex when DAQP fails on it)."""
        x = self._lp(M, b, self._Wd)
        status, W = "optimal", self._Wd
        if x is None:
            x = self._lp(M, b, self._Wd_fb)
            status, W = "fallback", self._Wd_fb
            if x is None:   # bounded and always feasible: only a solver failure gets here
                raise RuntimeError("ForceLP: DAQP failed on the always-feasible fallback LP")
        elif x[3] < 0.0:
            status = "relaxed"
        if self.tie_delta is not None:
            x2 = self.tie_break(M, b, W, float(x[3]) - self.tie_delta)
            if x2 is None:
                return x, "tie_break_failed"
            x = x2
        return x, status

    def solve(self, contacts, p_o, p_axis, z_o, w_tilde) -> LPResult:
        """One control step -> :class:`LPResult` (``G_f f = w̃`` to round-off).

        Raises ``ValueError`` only for degenerate input (collinear contacts: ``G_f`` has
        rank < 6, or a contact on the pen axis)."""
        M, b, X = self.build(contacts, p_o, p_axis, z_o, w_tilde)
        x, status = self.solve_rows(M, b)
        lam = x[:3]
        f = (X[:, :, :3] @ lam + X[:, :, 3]).reshape(9)
        return LPResult(f, lam, float(x[3]), status)


def P_rows(c_max: float) -> np.ndarray:
    """``P`` (18,) of (A.8) for three contacts: ``[0, −c_max, 0, 0, 0, 0]`` per finger."""
    P = np.zeros(18)
    P[1::6] = -c_max
    return P


class ForceLPReference:
    """cvxpy reference of the per-step LP, formulated once with Parameters (DPP) directly
    in the forces (no null space): ``max d`` s.t. ``G_f f = w̃``, ``A B f − W_d d ≥ P``,
    ``d ≥ 0``; if infeasible, without ``d ≥ 0`` ('relaxed'); if still infeasible, with the
    fallback weights ('fallback'). Solved by Clarabel."""

    def __init__(self, mu: float, c_max: float, solver: str = "CLARABEL", tie_delta: float | None = None):
        import cvxpy as cp
        self.mu, self.c_max, self.solver = float(mu), float(c_max), solver
        self.tie_delta = None if tie_delta is None else float(tie_delta)
        self.f = cp.Variable(9)
        self.d = cp.Variable()
        self.G = cp.Parameter((6, 9))
        self.w = cp.Parameter(6)
        self.AB = cp.Parameter((18, 9))
        self.Wd = cp.Parameter(18)
        P = np.zeros(18)
        P[1::6] = -c_max
        base = [self.G @ self.f == self.w, self.AB @ self.f - self.Wd * self.d >= P]
        self.prob_opt = cp.Problem(cp.Maximize(self.d), base + [self.d >= 0])
        self.prob_free = cp.Problem(cp.Maximize(self.d), base)
        # the tie-break in the forces: the least-norm f with margin d_floor = d* - tie_delta
        self.tie_rhs = cp.Parameter(18)                 # P + W_d d_floor
        self.prob_tie = cp.Problem(cp.Minimize(cp.sum_squares(self.f)),
                                   [self.G @ self.f == self.w, self.AB @ self.f >= self.tie_rhs])
        for pr in (self.prob_opt, self.prob_free, self.prob_tie):
            if not pr.is_dpp():
                raise RuntimeError("ForceLPReference is not DPP")

    def solve(self, contacts, p_o, p_axis, z_o, w_tilde) -> LPResult:
        import cvxpy as cp
        self.G.value = grasp_matrix(contacts, p_o)
        self.w.value = np.asarray(w_tilde, float)
        A, B, _ = friction_matrices(contacts, p_axis, z_o, self.mu, self.c_max)
        self.AB.value = A @ B
        for prob, wd, status in ((self.prob_opt, lp_weights(self.mu), "optimal"),
                                 (self.prob_free, lp_weights(self.mu), "relaxed"),
                                 (self.prob_free, lp_weights(self.mu, True), "fallback")):
            self.Wd.value = wd
            prob.solve(solver=self.solver, **_solver_opts(self.solver))
            if prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                f, d = np.array(self.f.value), float(self.d.value)
                if self.tie_delta is not None:
                    self.tie_rhs.value = P_rows(self.c_max) + wd * (d - self.tie_delta)
                    self.prob_tie.solve(solver=self.solver, **_solver_opts(self.solver))
                    if self.prob_tie.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                        return LPResult(f, np.full(3, np.nan), d, "tie_break_failed")
                    f = np.array(self.f.value)
                    r = (self.AB.value @ f - P_rows(self.c_max)) / np.where(wd > 0, wd, 1.0)
                    d = float(np.min(r[wd > 0]))
                return LPResult(f, np.full(3, np.nan), d, status)
        raise RuntimeError(f"ForceLPReference: solver status {prob.status}")


def joint_torques(J_list, f) -> np.ndarray:
    """``τ_i = J_iᵀ f_i`` for each finger (the finger pushes the pen with ``f_i``).

    J_list: sequence of (3, k_i) translational fingertip Jacobians; f (3·len,) -> τ
    concatenated (Σ k_i,)."""
    f = np.asarray(f, dtype=float).reshape(len(J_list), 3)
    return np.concatenate([np.asarray(Ji, float).T @ fi for Ji, fi in zip(J_list, f)])
