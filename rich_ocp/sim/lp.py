"""The per-step force LP (eqs. 21-22) of the simulation: ``max d  s.t.  M λ − W d ≥ b``.

The simulation solves it inside its compiled control step (``native/lp.c``: the simplex
method on the dual, Bland's rule, the primal from the optimal basis' active rows). This is
the same algorithm in Python — the path used when no C compiler is available, and the mirror
the tests compare the C code with. Statuses follow :mod:`rich_ocp.sim.controller`: ``optimal``
(the LP with the paper's weights ``W_d`` has ``d ≥ 0``), ``relaxed`` (its optimum has
``d < 0``: the least-violating solution of ``docs/conventions.md``, "Statuses"),
``fallback`` (that LP is infeasible because a weight-0 row ``c_r ≥ 0`` cannot hold: all rows
weighted), ``failed``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["OPTIMAL", "INFEASIBLE", "FAILED", "TIE_FAILED", "lp", "lp4", "min_force", "project3", "margin", "tie_break",
           "break_ties", "solve_with_fallback", "STATUS_NAMES"]

OPTIMAL, INFEASIBLE, FAILED = 1, 0, -1
STATUS_NAMES = ("optimal", "relaxed", "fallback", "failed", "tie_break_failed")     # codes 0..4 in the logs


NR = 4
TOL_R = 1e-10       # reduced cost
TOL_H = 1e-9        # primal feasibility relaxation of the Harris ratio test
PASS_TOL = (1e-9, 1e-7, 1e-7)   # pivot tolerance (relative to the pivot column) per pass
PASS_HARRIS = (False, False, True)
MAXIT = 200


def _lu_factor(a):
    """In-place LU with partial pivoting of a 4x4 list of lists -> permutation, or None."""
    p = list(range(NR))
    for c in range(NR):
        q = c
        for i in range(c + 1, NR):
            if abs(a[i][c]) > abs(a[q][c]):
                q = i
        if abs(a[q][c]) < 1e-13:
            return None
        if q != c:
            a[c], a[q] = a[q], a[c]
            p[c], p[q] = p[q], p[c]
        for i in range(c + 1, NR):
            a[i][c] /= a[c][c]
            for j in range(c + 1, NR):
                a[i][j] -= a[i][c] * a[c][j]
    return p


def _back_substitute(a, y, n):
    """``x`` with ``U x = y`` for the upper triangle ``U`` of ``a``'s leading ``n x n`` block,
    solved from the last row up (the C kernel's order of operations)."""
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        s = y[i]
        for j in range(i + 1, n):
            s -= a[i][j] * x[j]
        x[i] = s / a[i][i]
    return x


def _lu_solve(a, p, r):
    y = [0.0] * NR
    for i in range(NR):
        s = r[p[i]]
        for j in range(i):
            s -= a[i][j] * y[j]
        y[i] = s
    return _back_substitute(a, y, NR)


def _lu_solve_t(a, p, r):
    y = [0.0] * NR
    for i in range(NR):
        s = r[i]
        for j in range(i):
            s -= a[j][i] * y[j]
        y[i] = s / a[i][i]
    z = [0.0] * NR
    for i in range(NR - 1, -1, -1):
        s = y[i]
        for j in range(i + 1, NR):
            s -= a[j][i] * z[j]
        z[i] = s
    x = [0.0] * NR
    for i in range(NR):
        x[p[i]] = z[i]
    return x


class _Dual:
    """The dual of ``max gᵀx s.t. A x ≥ b``: ``max bᵀy s.t. Aᵀy = −g, y ≥ 0``, its rows signed
    so that the right-hand side ``rhs = sgn (−g) ≥ 0``."""

    def __init__(self, A, g):
        self.m = len(A)
        self.sgn = [1.0 if -float(gi) >= 0.0 else -1.0 for gi in g]
        self.rhs = [sg * -float(gi) for sg, gi in zip(self.sgn, g)]
        self.cols = [[self.sgn[i] * float(A[j][i]) for i in range(NR)] for j in range(self.m)]

    def column(self, j):
        if j < self.m:
            return self.cols[j]
        c = [0.0] * NR
        c[j - self.m] = 1.0
        return c

    def factor(self, B):
        a = [[self.column(B[k])[i] for k in range(NR)] for i in range(NR)]
        p = _lu_factor(a)
        return None if p is None else (a, p)


def _simplex(D, B, obj, ncol, npass) -> int:
    harris = PASS_HARRIS[npass]
    for _ in range(MAXIT):
        f = D.factor(B)
        if f is None:
            return -1
        a, p = f
        xb = _lu_solve(a, p, D.rhs)
        pi = _lu_solve_t(a, p, [obj[B[k]] for k in range(NR)])
        e = -1
        for j in range(ncol):
            if j in B:
                continue
            c = D.column(j)
            if obj[j] - (pi[0] * c[0] + pi[1] * c[1] + pi[2] * c[2] + pi[3] * c[3]) > TOL_R:
                e = j
                break
        if e < 0:
            return 1
        dcol = _lu_solve(a, p, D.column(e))
        dmax = max(abs(v) for v in dcol)
        tp = PASS_TOL[npass] * (dmax if dmax > 1.0 else 1.0)
        rows = [k for k in range(NR) if dcol[k] > tp]
        lrow = -1
        if rows and harris:   # Harris: relaxed bound, then the largest pivot within it
            theta = min(((xb[k] if xb[k] > 0.0 else 0.0) + TOL_H) / dcol[k] for k in rows)
            for k in rows:
                if (xb[k] if xb[k] > 0.0 else 0.0) / dcol[k] > theta:
                    continue
                if lrow < 0 or dcol[k] > dcol[lrow] or (dcol[k] == dcol[lrow] and B[k] < B[lrow]):
                    lrow = k
        elif rows:            # Bland: the smallest ratio, ties to the smallest basis index
            best = 0.0
            for k in rows:
                ratio = (xb[k] if xb[k] > 0.0 else 0.0) / dcol[k]
                if lrow < 0 or ratio < best or (ratio == best and B[k] < B[lrow]):
                    best, lrow = ratio, k
        if lrow < 0:
            return 0
        B[lrow] = e
    return -1


def lp4(M, W, b):
    """``(status, x = [λ, d])`` of ``max d s.t. M λ − W d ≥ b`` (``M`` (m, 3)): status
    :data:`OPTIMAL`, :data:`INFEASIBLE` or :data:`FAILED` (x is None then)."""
    M = np.asarray(M, float)
    A = np.column_stack([M, -np.asarray(W, float)])
    return lp(A, b, (0.0, 0.0, 0.0, 1.0))


def lp(A, b, g):
    """``(status, x)`` of ``max gᵀx s.t. A x ≥ b`` (``A`` (m, 4), x free). Strict Bland (no
    cycling); a numerical failure (singular basis, a final basis that is not primal and dual
    feasible) retries with a larger pivot tolerance, then Harris' ratio test."""
    st, x = FAILED, None
    for npass in range(3):
        st, x = _lp_pass(A, b, g, npass)
        if st != FAILED:
            break
    return st, x


def min_force(M, W, b, x, eps: float):
    """Second stage (``sim.force_objective: margin_then_min_force``): from the first stage's
    optimum ``x``, the least total normal force ``Σ_i c_r,i`` (rows 0, 6, 12 of ``M``: ``M_6i λ −
    b_6i``) keeping ``d ≥ d* − ε |d*|``. Returns ``(status, x2)``."""
    M = np.asarray(M, float)
    m = M.shape[0]
    A = np.vstack([np.column_stack([M, -np.asarray(W, float)]), [0.0, 0.0, 0.0, 1.0]])
    b2 = np.concatenate([np.asarray(b, float), [x[3] - eps * abs(x[3])]])
    c = M[0:m:6].sum(axis=0)
    return lp(A, b2, (-c[0], -c[1], -c[2], 0.0))


def _lp_pass(A, b, g, npass):
    A = np.asarray(A, float)
    b = [float(v) for v in np.asarray(b, float)]
    m = A.shape[0]
    D = _Dual(A, g)
    B = [m, m + 1, m + 2, m + 3]
    obj = [0.0] * m + [-1.0] * NR
    if _simplex(D, B, obj, m + NR, npass) != 1:
        return FAILED, None
    f = D.factor(B)
    if f is None:
        return FAILED, None
    xb = _lu_solve(*f, D.rhs)
    if sum(abs(xb[k]) for k in range(NR) if B[k] >= m) > 1e-9:
        return INFEASIBLE, None
    for k in range(NR):
        if B[k] < m:
            continue
        e, best = -1, 1e-9
        for j in range(m):
            if j in B:
                continue
            d = _lu_solve(*f, D.column(j))[k]
            if abs(d) > best:
                best, e = abs(d), j
        if e < 0:
            return FAILED, None
        B[k] = e
        f = D.factor(B)
        if f is None:
            return FAILED, None
    st = _simplex(D, B, b + [0.0] * NR, m, npass)
    if st == 0:
        return INFEASIBLE, None
    if st != 1:
        return FAILED, None
    f = D.factor(B)
    if f is None:
        return FAILED, None
    xb = _lu_solve(*f, D.rhs)                  # dual feasibility of the final basis
    ymax = max([1.0] + [abs(v) for v in xb])
    if any(v < -1e-9 * ymax for v in xb):
        return FAILED, None
    a = [[float(A[j, i]) for i in range(NR)] for j in B]
    p = _lu_factor(a)
    if p is None:
        return FAILED, None
    x = _lu_solve(a, p, [b[j] for j in B])
    bmax, viol = 1.0, 0.0      # check the primal solution: every row holds (round-off aside)
    for j in range(m):
        bmax = max(bmax, abs(b[j]))
        v = b[j]
        for i in range(NR):
            v -= float(A[j, i]) * x[i]
        viol = max(viol, v)
    if not viol <= 1e-9 * bmax:
        return FAILED, None
    return OPTIMAL, np.array(x)


QP_TOL = 1e-12      # a row holds when its (unit-normal) residual is >= -QP_TOL
QP_TINY = 1e-14     # a step direction or a dual direction entry below this is zero
QP_MAXIT = 200


def project3(A, c):
    """``(status, z)``: the least-norm point of ``{z ∈ R³ : A z ≥ c}`` (``A`` (m, 3)) by the dual
    active-set method of Goldfarb and Idnani with the Hessian I (rows scaled to unit norm) — the
    C code's ``rich_project3`` (``native/lp.h``) line by line."""
    m = len(A)
    n, h, skip = [], [], []
    for k in range(m):
        a0, a1, a2 = (float(v) for v in A[k])
        nr = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        sk = False
        if not nr > QP_TINY:
            if float(c[k]) > QP_TOL:
                return INFEASIBLE, None
            sk, nr = True, 1.0
        skip.append(sk)
        n.append((a0 / nr, a1 / nr, a2 / nr))
        h.append(float(c[k]) / nr)
    if not all(math.isfinite(v) for row in n for v in row) or not all(math.isfinite(v) for v in h):
        return FAILED, None                          # non-finite rows: no projection
    z = [0.0, 0.0, 0.0]
    act: list[int] = []
    u: list[float] = []
    for _ in range(QP_MAXIT):
        p, sp = -1, -QP_TOL
        for k in range(m):
            if skip[k] or k in act:
                continue
            s = n[k][0] * z[0] + n[k][1] * z[1] + n[k][2] * z[2] - h[k]
            if s < sp:
                sp, p = s, k
        if p < 0:
            return OPTIMAL, np.array(z)
        up = 0.0
        inner = 0
        while True:
            if inner > QP_MAXIT:
                return FAILED, None
            inner += 1
            q = len(act)
            Q, R, w = [], [[0.0] * 3 for _ in range(3)], []
            d = list(n[p])
            for j in range(q):
                v = list(n[act[j]])
                for i in range(j):
                    R[i][j] = Q[i][0] * v[0] + Q[i][1] * v[1] + Q[i][2] * v[2]
                    v = [v[0] - R[i][j] * Q[i][0], v[1] - R[i][j] * Q[i][1], v[2] - R[i][j] * Q[i][2]]
                nv = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
                if not nv > QP_TINY:
                    return FAILED, None
                R[j][j] = nv
                Q.append((v[0] / nv, v[1] / nv, v[2] / nv))
                wj = Q[j][0] * n[p][0] + Q[j][1] * n[p][1] + Q[j][2] * n[p][2]
                w.append(wj)
                d = [d[0] - wj * Q[j][0], d[1] - wj * Q[j][1], d[2] - wj * Q[j][2]]
            r = _back_substitute(R, w, q)
            dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
            s = n[p][0] * z[0] + n[p][1] * z[1] + n[p][2] * z[2] - h[p]
            full = q < 3 and dd > QP_TINY * QP_TINY      # three active rows span R³: d = 0
            t2 = -s / dd if full else float("inf")
            t1, l = float("inf"), -1
            for j in range(q):
                if r[j] > QP_TINY and u[j] / r[j] < t1:
                    t1, l = u[j] / r[j], j
            if not full and l < 0:
                return INFEASIBLE, None
            t = t2 if t2 <= t1 else t1
            if full:
                z = [z[0] + t * d[0], z[1] + t * d[1], z[2] + t * d[2]]
            for j in range(q):
                u[j] -= t * r[j]
            up += t
            if full and t2 <= t1:
                act.append(p)
                u.append(up)
                break
            del act[l]
            del u[l]
    return FAILED, None


def margin(M, W, b, x) -> float:
    """The margin of ``λ = x[:3]`` over the weighted rows: ``min_j (M_j λ − b_j) / W_j`` (``W_j > 0``)."""
    dmin = float("inf")
    for j in range(len(b)):
        if not float(W[j]) > 0.0:
            continue
        v = (float(M[j][0]) * x[0] + float(M[j][1]) * x[1] + float(M[j][2]) * x[2] - float(b[j])) / float(W[j])
        if v < dmin:
            dmin = v
    return dmin


def tie_break(M, W, b, d_floor: float, x, extra=None):
    """``(status, x2)``: the unique solution the simulation logs when the LP's optimum is a face —
    the least-norm ``λ`` with margin at least ``d_floor`` (``M λ ≥ b + W d_floor``; with
    ``extra = (g, h)`` also ``g·λ ≤ h``), and its margin as ``x2[3]``. ``f = f0 + N λ`` with ``N``
    orthonormal and ``f0 ⊥ N``, so it is the least-norm force too (``docs/conventions.md``,
    "The per-step LP's tie-break"). The C code's ``rich_lp_tie_break``."""
    M = np.asarray(M, float)
    b = np.asarray(b, float)
    W = np.asarray(W, float)
    A = M.tolist()
    c = [float(b[j]) + float(W[j]) * d_floor for j in range(len(b))]
    if extra is not None:
        g, h = extra
        A.append([-float(g[0]), -float(g[1]), -float(g[2])])
        c.append(-float(h))
    st, z = project3(A, c)
    if st != OPTIMAL:
        return st, None
    cmax, viol = 1.0, 0.0
    for j in range(len(c)):
        cmax = max(cmax, abs(c[j]))
        viol = max(viol, c[j] - (A[j][0] * z[0] + A[j][1] * z[1] + A[j][2] * z[2]))
    if not viol <= 1e-9 * cmax:
        return FAILED, None
    zl = [float(v) for v in z]
    return OPTIMAL, np.array(zl + [margin(M, W, b, zl)])


TIE_FAILED = 4
"""Status code of a step whose tie-break failed: the LP's own optimum (a vertex) is kept."""


def normal_force_gradient(M) -> np.ndarray:
    """``g`` with ``Σ_i c_r,i = g·λ − const``: the sum of rows 0, 6, 12 of ``M``."""
    M = np.asarray(M, float)
    g = [0.0, 0.0, 0.0]
    for j in range(0, len(M), 6):
        g = [g[0] + float(M[j][0]), g[1] + float(M[j][1]), g[2] + float(M[j][2])]
    return np.array(g)


def break_ties(M, b, W, x, code: int, delta: float, d_star: float | None = None,
               min_force_eps: float | None = None, solve=None):
    """Apply the tie-break to an LP solution ``x`` with status ``code`` (0, 1, 2; ``W`` the weights
    it was solved with): without a second stage the rows within ``delta`` of the margin ``x[3]``;
    after the least-force stage (``min_force_eps``, first-stage optimum ``d_star``) the rows at its
    floor and the total normal force within ``delta`` of ``x``'s. ``solve(M, W, b, d_floor, x,
    extra)`` defaults to :func:`tie_break`. Returns ``(x2, code)``, code :data:`TIE_FAILED` when it
    fails (``x`` kept)."""
    solve = solve or tie_break
    if min_force_eps is not None and d_star is not None:
        g = normal_force_gradient(M)
        extra = (g, float(g @ np.asarray(x[:3], float)) + delta)
        st, x2 = solve(M, W, b, d_star - min_force_eps * abs(d_star), x, extra)
    else:
        st, x2 = solve(M, W, b, float(x[3]) - delta, x, None)
    if st != OPTIMAL:
        return x, TIE_FAILED
    return x2, code


def solve_with_fallback(M, b, W, W_fallback, min_force_eps: float | None = None, tie_delta: float | None = None):
    """``(x, code)``: the LP with ``W`` (code 0 optimal if d ≥ 0, 1 relaxed; with
    ``min_force_eps`` followed by :func:`min_force`), else with ``W_fallback`` (code 2), else code
    3 (failed, x None). With ``tie_delta`` (``sim.lp_tie_break: least_norm``) the solution is made
    unique by :func:`break_ties` (code 4 when that fails)."""
    st, x = lp4(M, W, b)
    if st == OPTIMAL:
        code = 0 if x[3] >= 0.0 else 1
        d_star = float(x[3])
        second = False
        if min_force_eps is not None:
            st2, x2 = min_force(M, W, b, x, min_force_eps)
            if st2 == OPTIMAL:
                x, second = x2, True
        if tie_delta is not None:
            x, code = break_ties(M, b, W, x, code, tie_delta, d_star if second else None,
                                 min_force_eps if second else None)
        return x, code
    st, x = lp4(M, W_fallback, b)
    if st == OPTIMAL:
        if tie_delta is not None:
            return break_ties(M, b, W_fallback, x, 2, tie_delta)
        return x, 2
    return None, 3
