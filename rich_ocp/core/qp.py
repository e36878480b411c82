"""Exact batched solver for small projection QPs: ``min ½‖z‖²  s.t.  M z ≥ b``.

Why this exists
---------------
The grasp-quality stage (paper Sec. III-B, eqs. 9–14) solves ~10⁶ tiny min-norm force
QPs. After eliminating the equality ``G_f f = w̃`` with the closed-form null space of three
point contacts (``f = f_0 + N λ``, N W-orthonormal, f_0 W-orthogonal to N, see
``rich_ocp.core.rich``), every problem is the Euclidean projection of the origin onto a
polyhedron in R³ with 18 half-spaces (the pyramid rows A.8 of the three fingers):

    min_λ ‖λ‖²   s.t.   M λ ≥ b,      M = A B N  (18×3),   b = P − A B f_0.

Calling a solver once per problem costs 5–20 µs of Python overhead each, so the batch is
solved here in lock-step with numpy: the **dual active-set method of Goldfarb & Idnani**
(Math. Programming 27, 1983) specialised to the Hessian ``I`` in dimension ≤ 3, with all
problems of a chunk advanced one iteration at a time by vectorised array operations and
finished problems compacted away.

Algorithm (per problem; H = I so the unconstrained minimum is z = 0)
-------------------------------------------------------------------
State: primal z, active set A (≤ 3 linearly independent unit normals n_k), multipliers
u_A ≥ 0 with z = Σ_A u_k n_k (the KKT stationarity of ½‖z‖² − Σ u_k (n_kᵀz − b_k)).

1. pick the most violated row p: s_p = n_pᵀz − b_p = min_i s_i. If s_p ≥ −tol: optimal.
2. step directions: r = (N_Aᵀ N_A)⁻¹ N_Aᵀ n_p (computed by Gram–Schmidt/QR of N_A),
   d = n_p − N_A r (the part of n_p orthogonal to the active normals).
3. full step t₂ = −s_p / ‖d‖² (∞ if d = 0); partial step t₁ = min_{r_k>0} u_k / r_k
   (∞ if no r_k > 0). If both are ∞ the problem is **infeasible** (the violated row is a
   non-negative combination of the active rows with the wrong sign: a Farkas certificate).
4. t = min(t₁, t₂); z ← z + t d; u_A ← u_A − t r; u_p ← u_p + t.
   If t = t₂ add p to A and go to 1; otherwise drop the row that reached u_k = 0 and
   repeat from 2 with the same p.

The method terminates finitely (each full step strictly increases the dual objective);
an iteration cap turns a numerical stall into the status ``MAXITER`` (recorded, counted,
never raised). Rows are scaled to unit norm, so ``tol`` is a distance in z-units.
A returned ``OPTIMAL`` point is re-checked against all rows (``max violation ≤ 10·tol``).
"""

from __future__ import annotations

import numpy as np

OPTIMAL = 0
INFEASIBLE = 1
MAXITER = 2

STATUS_NAMES = {OPTIMAL: "optimal", INFEASIBLE: "infeasible", MAXITER: "maxiter"}


def _gram_schmidt_slots(nact: np.ndarray, q: np.ndarray):
    """Orthonormalise the active normals stored in slots 0..q-1 of ``nact`` (n,3,3).

    Returns Q (n,3,3) (rows = orthonormal vectors, zero for empty slots) and the upper
    triangular R (n,3,3) with N_A = Rᵀ Q in row form (n_k = Σ_{j≤k} R[j,k] Q_j).
    Empty slots get R[k,k] = 1 and Q_k = 0, so triangular solves leave them at zero.
    """
    n = nact.shape[0]
    Q = np.zeros_like(nact)
    R = np.zeros((n, 3, 3))
    for k in range(3):
        valid = q > k
        v = nact[:, k, :].copy()
        for j in range(k):
            c = np.einsum("ij,ij->i", Q[:, j, :], nact[:, k, :])
            R[:, j, k] = c
            v -= c[:, None] * Q[:, j, :]
        nv = np.sqrt(np.einsum("ij,ij->i", v, v))
        good = valid & (nv > 0.0)
        safe = np.where(good, nv, 1.0)
        Q[:, k, :] = np.where(good[:, None], v / safe[:, None], 0.0)
        R[:, k, k] = np.where(good, nv, 1.0)
        R[:, :k, k] = np.where(valid[:, None], R[:, :k, k], 0.0)
    return Q, R


def _back_substitute(R: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Solve R x = y for upper triangular R (n,3,3), y (n,3)."""
    x = np.empty_like(y)
    x[:, 2] = y[:, 2] / R[:, 2, 2]
    x[:, 1] = (y[:, 1] - R[:, 1, 2] * x[:, 2]) / R[:, 1, 1]
    x[:, 0] = (y[:, 0] - R[:, 0, 1] * x[:, 1] - R[:, 0, 2] * x[:, 2]) / R[:, 0, 0]
    return x


def solve_projection_batch(M: np.ndarray, b: np.ndarray, *, tol: float = 1e-10,
                           dep_tol: float = 1e-9, max_iter: int = 200):
    """Solve ``min ½‖z‖² s.t. M z ≥ b`` for a batch, exactly (dual active set).

    Parameters
    ----------
    M : (N, m, 3) constraint matrices (dimension 3; use zero columns for fewer variables).
    b : (N, m) right-hand sides.
    tol : feasibility tolerance, relative to ``1 + max|b|`` of each problem after row
        normalisation (a distance in z units).
    dep_tol : a new row whose component orthogonal to the active rows is shorter than
        this (rows have unit norm) is treated as linearly dependent on them.
    max_iter : iteration cap; problems still running get status ``MAXITER``.

    Returns
    -------
    z : (N, 3) minimiser (NaN where not optimal).
    status : (N,) int8, ``OPTIMAL`` / ``INFEASIBLE`` / ``MAXITER``.
    iters : (N,) int number of iterations used.
    """
    M = np.asarray(M, dtype=float)
    b = np.asarray(b, dtype=float)
    if M.ndim != 3 or M.shape[2] != 3 or b.shape != M.shape[:2]:
        raise ValueError(f"solve_projection_batch: need M (N,m,3) and b (N,m), got "
                         f"{M.shape} and {b.shape}")
    N, m, _ = M.shape
    # --- row normalisation; zero rows become constant constraints 0 >= b
    nrm = np.sqrt(np.einsum("nij,nij->ni", M, M))
    zero_row = nrm <= 1e-12 * np.maximum(1.0, nrm.max(axis=1, keepdims=True))
    scale = np.where(zero_row, 1.0, nrm)
    Mn = np.where(zero_row[..., None], 0.0, M / scale[..., None])
    bn = b / scale
    tol_n = tol * (1.0 + np.abs(bn).max(axis=1))
    const_violated = (zero_row & (bn > tol_n[:, None])).any(axis=1)
    bn = np.where(zero_row, -1.0, bn)   # satisfied constant rows are dropped

    z_out = np.full((N, 3), np.nan)
    status = np.full(N, MAXITER, dtype=np.int8)
    iters = np.zeros(N, dtype=np.int64)
    status[const_violated] = INFEASIBLE

    idx = np.flatnonzero(~const_violated)
    Mc, bc, tolc = Mn[idx], bn[idx], tol_n[idx]
    n = idx.size
    z = np.zeros((n, 3))
    act = np.zeros((n, 3), dtype=np.int64)     # active row indices, slots 0..q-1
    q = np.zeros(n, dtype=np.int64)
    u = np.zeros((n, 3))                       # multipliers of the active rows
    p = np.full(n, -1, dtype=np.int64)         # row being added (-1: pick a new one)
    up = np.zeros(n)                           # its multiplier so far
    slots = np.arange(3)

    it = 0
    while n > 0 and it < max_iter:
        it += 1
        ar = np.arange(n)
        finished = np.zeros(n, dtype=bool)
        fin_status = np.zeros(n, dtype=np.int8)
        # 1. pick the most violated row where needed
        pick = p < 0
        if pick.any():
            s = np.einsum("nij,nj->ni", Mc[pick], z[pick]) - bc[pick]
            pm = np.argmin(s, axis=1)
            sm = s[np.arange(pm.size), pm]
            ok = sm >= -tolc[pick]
            pidx = np.flatnonzero(pick)
            finished[pidx[ok]] = True
            fin_status[pidx[ok]] = OPTIMAL
            p[pidx[~ok]] = pm[~ok]
            up[pidx[~ok]] = 0.0
        run = ~finished
        # 2. directions from the QR of the active normals
        np_ = Mc[ar, np.maximum(p, 0)]                          # (n,3) row being added
        valid = slots[None, :] < q[:, None]
        nact = Mc[ar[:, None], act] * valid[..., None]          # (n,3,3) rows
        Q, R = _gram_schmidt_slots(nact, q)
        qtn = np.einsum("nkj,nj->nk", Q, np_)                   # Qᵀ n_p coefficients
        d = np_ - np.einsum("nk,nkj->nj", qtn, Q)
        r = _back_substitute(R, qtn) * valid
        dn = np.sqrt(np.einsum("nj,nj->n", d, d))
        indep = (dn > dep_tol) & (q < 3)
        sp = np.einsum("nj,nj->n", np_, z) - bc[ar, np.maximum(p, 0)]
        with np.errstate(divide="ignore", invalid="ignore"):
            t2 = np.where(indep, -sp / np.where(indep, dn * dn, 1.0), np.inf)
            pos = valid & (r > 1e-14)
            ratio = np.where(pos, u / np.where(pos, r, 1.0), np.inf)
        kmin = np.argmin(ratio, axis=1)
        t1 = ratio[ar, kmin]
        infeas = run & ~np.isfinite(t1) & ~np.isfinite(t2)
        finished |= infeas
        fin_status[infeas] = INFEASIBLE
        run &= ~infeas
        full = run & (t2 <= t1)
        part = run & ~full
        t = np.where(full, t2, np.where(part, t1, 0.0))
        # 4. step
        z += np.where((run & indep)[:, None], t[:, None] * d, 0.0)
        u -= np.where(run[:, None], t[:, None] * r, 0.0)
        up += np.where(run, t, 0.0)
        # add p (full step)
        fi = np.flatnonzero(full)
        act[fi, q[fi]] = p[fi]
        u[fi, q[fi]] = up[fi]
        q[fi] += 1
        p[fi] = -1
        # drop the blocking row (partial step): shift later slots down
        pi = np.flatnonzero(part)
        if pi.size:
            k = kmin[pi]
            for s_ in range(2):
                shift = k <= s_
                act[pi, s_] = np.where(shift, act[pi, s_ + 1], act[pi, s_])
                u[pi, s_] = np.where(shift, u[pi, s_ + 1], u[pi, s_])
            q[pi] -= 1
            u[pi, 2] = np.where(q[pi] < 3, 0.0, u[pi, 2])
            u[pi] = np.where(slots[None, :] < q[pi][:, None], u[pi], 0.0)
        u = np.maximum(u, 0.0)
        # compaction of finished problems
        if finished.any():
            fidx = idx[finished]
            status[fidx] = fin_status[finished]
            iters[fidx] = it
            okf = finished & (fin_status == OPTIMAL)
            z_out[idx[okf]] = z[okf]
            keep = ~finished
            idx, Mc, bc, tolc = idx[keep], Mc[keep], bc[keep], tolc[keep]
            z, act, q, u, p, up = z[keep], act[keep], q[keep], u[keep], p[keep], up[keep]
            n = idx.size
    iters[idx] = it
    # certificate: an optimal point must satisfy every row
    okm = status == OPTIMAL
    if okm.any():
        viol = (bn[okm] - np.einsum("nij,nj->ni", Mn[okm], z_out[okm])).max(axis=1)
        bad = viol > 10.0 * tol_n[okm]
        if bad.any():
            w = np.flatnonzero(okm)[bad]
            status[w] = MAXITER
            z_out[w] = np.nan
    return z_out, status, iters
