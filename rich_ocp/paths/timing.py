"""Time parametrisation: a path's strokes -> the tip trajectory `PathPlan` on the paper.

`plan(spec, writing, paper, dt, base_dir)` -> `PathPlan`: the time-parametrised tip
trajectory at ``t = k·dt`` (world frame, SI units) plus pen-down flags and stroke ids, and
`PathPlan.sample(t)` for any time.

Time parametrisation (all lengths in mm inside this module, converted to m at the end):

1. Each stroke is cut at *stop points*: its two ends and every vertex where the direction
   turns by more than ``writing.corner_deg``. Each piece between stops is made a C2 curve
   by an interpolating cubic spline through its vertices (chord-length parameter; segments
   much longer than their neighbours are subdivided first, so straight runs stay straight),
   then re-parametrised by arc length ``s``.
2. Along each piece, a speed limit ``v_lim(s) = min(v_cap, sqrt(0.9·a_max/κ(s)))`` on a grid
   of `PASS_DS_MM` is cut down by a forward and a backward pass so that
   ``|d(v²)/ds| ≤ 2·a_max`` and ``v = 0`` at both ends (a time-optimal, "trapezoidal"
   profile ``s0(t)`` with piecewise constant tangential acceleration).
3. ``s0(t)`` is smoothed in time with a triangular kernel of half-width
   ``writing.smooth_s`` (two box filters, computed exactly from antiderivatives of the
   piecewise-quadratic ``s0``): the acceleration becomes C1 (continuous jerk), rests stay
   rests (the piece lasts ``2·smooth_s`` longer), speed and tangential acceleration stay
   within their bounds (averages of bounded functions). Because the smoothed motion is at
   a slightly different place at a given time, the curvature bound is re-checked on a fine
   grid and, where needed, the piece is slowed by a uniform time scaling (never sped up).
4. Strokes are joined by three rest-to-rest straight moves with the same 1-D profile at
   ``travel_speed_mm_s``: lift along ``n`` by ``lift_mm``, travel parallel to the paper,
   lower. The plan starts and ends with a dwell of ``dwell_s`` at rest, pen down.
5. ``duration_s`` stretches the whole plan uniformly in time (it must not be shorter than
   the plan at the limits); ``speed_mm_s`` replaces ``max_speed_mm_s`` as the writing
   speed cap (it must not exceed it).

Velocities and accelerations are the exact derivatives of the positions (chain rule through
the arc-length spline and the smoothed profile), at the sample times and in `sample`.
``pen_down`` is False exactly while the tip is above the paper (height > 0); ``stroke`` is
the index into ``PathPlan.strokes`` while the pen is down and -1 otherwise.

Limits enforced: speed ≤ cap, tangential acceleration ≤ ``max_acc_mm_s2``, normal
(centripetal) acceleration ≤ ``max_acc_mm_s2`` while writing, so the total acceleration is
at most √2·``max_acc_mm_s2``. The path (its smoothed curve) must stay in the writing area
``|x| ≤ area_mm[0]``, ``|y| ≤ area_mm[1]``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rich_ocp.paths.frame import PaperFrame
from rich_ocp.paths.spec import PathError, PathSpec, WritingConfig
from rich_ocp.paths.strokes import strokes_for

PASS_DS_MM = 0.02
"""Arc-length step [mm] of the forward/backward speed pass."""
_CURVATURE_MARGIN = 0.9  # fraction of a_max given to the curvature bound before smoothing

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------
# Smooth curves between stop points
# --------------------------------------------------------------------------------------
def _turn_cosines(s: np.ndarray) -> np.ndarray:
    """Cosine of the direction change at each inner vertex of a polyline."""
    d = np.diff(s, axis=0)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    return np.clip(np.sum(d[:-1] * d[1:], axis=1), -1.0, 1.0)


def _stop_indices(s: np.ndarray, corner_deg: float) -> list[int]:
    corners = np.nonzero(_turn_cosines(s) < math.cos(math.radians(corner_deg)))[0] + 1
    return [0, *corners.tolist(), len(s) - 1]


def _min_rest_to_rest_time(L, v: float, a: float):
    """Shortest time [s] to move L [mm] from rest to rest at speed <= v and |acceleration| <= a."""
    L = np.asarray(L, dtype=float)
    return np.where(L >= v * v / a, L / v + v / a, 2.0 * np.sqrt(L / a))


def _duration_floor(strokes, writing: "WritingConfig", v_cap: float, scalable: bool) -> float:
    """A lower bound [s] of the plan's duration from its strokes alone, before any curve is
    built: every piece between stop points is a rest-to-rest move at most as fast as the
    time-optimal one over its polyline's length (the curve through the points is at least that
    long), plus the ``2 smooth_s`` the smoothing adds; likewise the pen-up moves; and the
    dwells. If `scalable` (``fit: true``: the strokes may still be scaled down), only what
    does not shrink with them counts: the rests, the dwells and the lifts, and only the corners
    clear of ``corner_deg`` by far more than rounding."""
    b2 = 2.0 * writing.smooth_s
    a, v_tr = writing.max_acc_mm_s2, writing.travel_speed_mm_s
    total = 2.0 * writing.dwell_s
    gaps = len(strokes) - 1
    total += gaps * (2.0 * (float(_min_rest_to_rest_time(writing.lift_mm, v_tr, a)) + b2) + b2)
    cos_c = math.cos(math.radians(writing.corner_deg))
    for s in strokes:
        if scalable:
            total += (int(np.count_nonzero(_turn_cosines(s) < cos_c - 1e-7)) + 1) * b2
            continue
        stops = np.asarray(_stop_indices(s, writing.corner_deg))
        run = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(s, axis=0), axis=1))])
        total += float(np.sum(_min_rest_to_rest_time(run[stops[1:]] - run[stops[:-1]], v_cap, a))) + b2 * (len(stops) - 1)
    if not scalable and gaps:
        hops = np.array([np.linalg.norm(s1[0] - s0[-1]) for s0, s1 in zip(strokes[:-1], strokes[1:])])
        total += float(np.sum(_min_rest_to_rest_time(hops, v_tr, a)))
    return total * (1.0 - 1e-6)  # clear of rounding


def _densify(pts: np.ndarray) -> np.ndarray:
    """Subdivide segments much longer than their neighbours, so that the interpolating
    spline follows straight runs instead of bulging between sparse vertices."""
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    if len(seg) < 2:
        return pts
    out = [pts[:1]]
    for i, L in enumerate(seg):
        nb = [seg[j] for j in (i - 1, i + 1) if 0 <= j < len(seg)]
        ref = max(min(nb), 0.1)
        k = int(math.ceil(L / ref)) if L > 2.0 * ref else 1
        f = np.arange(1, k + 1)[:, None] / k
        out.append(pts[i] + f * (pts[i + 1] - pts[i]))
    return np.vstack(out)


def _cubic_spline(x: np.ndarray, y: np.ndarray, natural: bool = False):
    """``scipy.interpolate.CubicSpline(x, y, bc_type="natural" if natural else "not-a-knot")``
    of ``(n, d)`` data as a `PPoly`, without CubicSpline's per-call checks and conversions (a
    few hundred µs, most of the time of a short curve). For n = 2 (natural) and n >= 4
    (not-a-knot) it does the same floating-point operations as CubicSpline, the same tridiagonal
    solve (LAPACK ``gtsv``, as ``scipy.linalg.solve_banded``) and the same Hermite coefficients,
    so the coefficients are the same bit for bit (tests/test_paths.py checks it); any other case
    is CubicSpline's."""
    from scipy.interpolate import CubicSpline, PPoly  # lazy: config.py imports this module

    n = len(x)
    if n != 2 if natural else n < 4:
        return CubicSpline(x, y, bc_type="natural" if natural else "not-a-knot")
    from scipy.linalg import get_lapack_funcs

    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    dx = np.diff(x)
    dxr = dx.reshape(-1, 1)
    slope = np.diff(y, axis=0) / dxr
    A = np.zeros((3, n))  # banded: upper diagonal, diagonal, lower diagonal
    b = np.empty((n, y.shape[1]))
    A[1, 1:-1] = 2 * (dx[:-1] + dx[1:])
    A[0, 2:] = dx[:-1]
    A[-1, :-2] = dx[1:]
    b[1:-1] = 3 * (dxr[1:] * slope[:-1] + dxr[:-1] * slope[1:])
    if natural:  # zero second derivative at both ends
        zero = np.zeros(y.shape[1])
        A[1, 0] = 2 * dx[0]
        A[0, 1] = dx[0]
        b[0] = -0.5 * zero * dx[0] ** 2 + 3 * (y[1] - y[0])
        A[1, -1] = 2 * dx[-1]
        A[-1, -2] = dx[-1]
        b[-1] = 0.5 * zero * dx[-1] ** 2 + 3 * (y[-1] - y[-2])
    else:  # not-a-knot: the third derivative continuous at the second and last-but-one points
        A[1, 0] = dx[1]
        A[0, 1] = x[2] - x[0]
        d = x[2] - x[0]
        b[0] = ((dxr[0] + 2 * d) * dxr[1] * slope[0] + dxr[0] ** 2 * slope[1]) / d
        A[1, -1] = dx[-2]
        A[-1, -2] = x[-1] - x[-3]
        d = x[-1] - x[-3]
        b[-1] = (dxr[-1] ** 2 * slope[-2] + (2 * d + dxr[-1]) * dxr[-2] * slope[-1]) / d
    gtsv, = get_lapack_funcs(("gtsv",), (A, b))
    *_, deriv, info = gtsv(A[2, :-1], A[1, :], A[0, 1:], b, True, True, True, True)
    if info != 0:  # pragma: no cover - the knots are strictly increasing
        raise np.linalg.LinAlgError("singular spline system")
    # cubic Hermite coefficients from the values and the first derivatives
    t = (deriv[:-1] + deriv[1:] - 2 * slope) / dxr
    c = np.stack((t / dxr, (slope - deriv[:-1]) / dxr - t, deriv[:-1], y[:-1]))
    return PPoly.construct_fast(c, x)


def _straight_splines(P0: np.ndarray, P1: np.ndarray) -> tuple[np.ndarray, list]:
    """Lengths and splines of the straight pieces ``P0[k] -> P1[k]`` (``(n, 2)``): the same
    floats as ``_Curve`` of each two-point piece (``_cubic_spline(np.array([0.0, L]), [p0,
    p1], natural=True)``), the arithmetic done for all of them at once."""
    from scipy.interpolate import PPoly  # lazy: config.py imports this module
    from scipy.linalg import get_lapack_funcs

    n = len(P0)
    d = P1 - P0
    L = np.linalg.norm(d, axis=1)
    Lr = L[:, None]
    slope = d / Lr
    zero = np.zeros((n, 2))
    b = np.empty((n, 2, 2))
    b[:, 0] = -0.5 * zero * (L**2)[:, None] + 3 * d
    b[:, 1] = 0.5 * zero * (L**2)[:, None] + 3 * d
    diag = np.column_stack([2 * L, 2 * L])
    gtsv, = get_lapack_funcs(("gtsv",), (diag, b[0]))
    deriv = np.empty((n, 2, 2))
    for k in range(n):
        *_, deriv[k], info = gtsv(L[k:k + 1], diag[k], L[k:k + 1], b[k], True, True, True, True)
        if info != 0:  # pragma: no cover - L > 0
            raise np.linalg.LinAlgError("singular spline system")
    t = (deriv[:, 0] + deriv[:, 1] - 2 * slope) / Lr
    c = np.stack((t / Lr, (slope - deriv[:, 0]) / Lr - t, deriv[:, 0], P0), axis=1)[:, :, None, :]
    Lf = L.tolist()
    return L, [PPoly.construct_fast(c[k], np.array([0.0, Lf[k]])) for k in range(n)]


class _Curve:
    """A C2 planar curve Q(s), s ≈ arc length in [0, L] (cubic spline in s)."""

    @classmethod
    def straight(cls, L: float, spline) -> "_Curve":
        self = object.__new__(cls)
        self.L, self.spline = L, spline
        return self

    def __init__(self, pts: np.ndarray):
        pts = _densify(pts)
        chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        if len(pts) == 2:
            self.L = float(chord[-1])
            self.spline = _cubic_spline(np.array([0.0, self.L]), pts, natural=True)  # a straight line
            return
        P = _cubic_spline(chord, pts)
        dP = P.derivative()
        speed = lambda u: np.linalg.norm(dP(u), axis=-1)  # noqa: E731
        xg, wg = np.polynomial.legendre.leggauss(6)

        def arc(u0, u1):  # accurate arc length of P between u0 and u1 (vectorised)
            h = 0.5 * (u1 - u0)
            nodes = 0.5 * (u0 + u1)[:, None] + h[:, None] * xg
            return h * (speed(nodes) @ wg)

        # fine table of the arc length s(u), then Newton for u(s) on a uniform s grid
        ut = np.concatenate(
            [np.linspace(chord[i], chord[i + 1], 9)[:-1] for i in range(len(chord) - 1)] + [chord[-1:]]
        )
        st = np.concatenate([[0.0], np.cumsum(arc(ut[:-1], ut[1:]))])
        L = float(st[-1])
        m = max(4, int(math.ceil(L / 0.05)))
        s_grid = np.linspace(0.0, L, m + 1)
        u = np.interp(s_grid, st, ut)
        i = np.clip(np.searchsorted(ut, u, side="right") - 1, 0, len(ut) - 2)
        for _ in range(4):
            u = u - (st[i] + arc(ut[i], u) - s_grid) / speed(u)
        knots = P(u)
        knots[0], knots[-1] = pts[0], pts[-1]
        self.L = L
        self.spline = _cubic_spline(s_grid, knots)

    def eval(self, s):
        return self.spline(s), self.spline(s, 1), self.spline(s, 2)


# --------------------------------------------------------------------------------------
# 1-D rest-to-rest profile along [0, L]
# --------------------------------------------------------------------------------------
def _min_plus_scan(w: np.ndarray, c: np.ndarray, last: np.ndarray) -> np.ndarray:
    """``f[0] = w[0]; f[j + 1] = min(w[j + 1], f[j] + c[j])`` along a concatenation of runs
    (a run ends where ``last`` is True; ``c`` is constant within a run), the same floats as
    that loop, without looping over the elements.

    Rounded addition of ``c`` is monotone, so the loop's ``f[j]`` is the smallest of the
    chains ``w[i] + c + ... + c`` (``j - i`` additions, in that order) over ``i <= j`` in the
    run. All chains advance together, one addition per round; a chain that is not below the
    current ``f`` at its position never will be (the chain that set ``f`` stays at or below
    it), so it is dropped. The rounds end when no chain is left, after at most the longest
    stretch of acceleration, a few dozen steps of `PASS_DS_MM`."""
    f = w.copy()
    j = np.flatnonzero(~last)
    val = f[j]
    while len(j):
        val = val + c[j]
        j = j + 1
        lower = val < f[j]
        j, val = j[lower], val[lower]
        f[j] = val
        going = ~last[j]
        j, val = j[going], val[going]
    return f


class _Profile:
    """Rest-to-rest motion S(τ) from 0 to L, τ in [0, duration]: forward/backward pass on
    v², triangular time smoothing, optional uniform slow-down `lam`. Made by `_profiles`, for
    all the pieces of a plan at once."""

    def __init__(self, L: float, b: float, s: np.ndarray, v: np.ndarray, dts: np.ndarray,
                 acc: np.ndarray):
        self.L = L
        self.b = b
        m = len(s) - 1
        t = np.concatenate([[0.0], np.cumsum(dts)])
        T = float(t[-1])
        self.T0 = T
        # s0(t): piecewise quadratic, padded with rests of length 2b on either side
        x = np.concatenate([[-2.0 * b], t, [T + 2.0 * b]])
        c = np.zeros((3, m + 2))
        c[0, 1:-1] = 0.5 * acc
        c[1, 1:-1] = v[:-1]
        c[2, 1:-1] = s[:-1]
        c[2, -1] = L
        from scipy.interpolate import PPoly  # lazy: config.py imports this module

        self.s0 = PPoly(c, x)
        self.I1 = self.s0.antiderivative(1)
        self.I2 = self.s0.antiderivative(2)
        # I2, I1 and s0 as the columns of one piecewise polynomial, the lower degrees padded with
        # leading zero coefficients (which add exact zeros): one interval search for the three
        k = self.I2.c.shape[0]
        cc = np.zeros((k, m + 2, 3))
        for j, f in enumerate((self.I2, self.I1, self.s0)):
            cc[k - f.c.shape[0]:, :, j] = f.c
        self._I2_I1_s0 = PPoly.construct_fast(cc, self.s0.x)
        self.lam = 1.0

    @property
    def duration(self) -> float:
        return self.lam * (self.T0 + 2.0 * self.b)

    def eval(self, tau):
        """S, dS/dτ, d²S/dτ² at local times tau (array) in [0, duration]."""
        tau = np.asarray(tau, dtype=float)
        return _eval_profiles([self], tau, [len(tau)])

    def check_grid_size(self, v_cap: float) -> int:
        """Intervals of the grid on which the smoothed motion is checked: steps of at most b/10
        in time and 0.01 mm along the curve."""
        h = min(self.b / 10.0, 0.01 / v_cap)
        return max(400, int(math.ceil((self.T0 + 2 * self.b) / h)))


def _linspaces(stops: np.ndarray, nums: np.ndarray) -> np.ndarray:
    """``np.concatenate([np.linspace(0.0, stop, num) for ...])`` (num >= 2) in one pass: the same
    floats as np.linspace (``arange(num) * (stop / (num - 1)) + 0.0``, the last point ``stop``)."""
    stops = np.asarray(stops, dtype=float)
    nums = np.asarray(nums, dtype=np.int64)
    ends = np.cumsum(nums)
    j = np.arange(ends[-1]) - np.repeat(ends - nums, nums)
    y = j.astype(float) * np.repeat(stops / (nums - 1).astype(float), nums)
    y += 0.0
    y[ends - 1] = stops
    return y


_BATCH = 1 << 16
"""Samples evaluated together (pieces are grouped into batches of about this many samples, so
that the temporaries stay small whatever the length of the path)."""


def _batches(counts) -> list[tuple[int, int, int, int]]:
    """``(k0, k1, i0, i1)``: pieces ``k0:k1`` with samples ``i0:i1`` (``counts[k]`` samples of
    piece k, one piece after the other), about `_BATCH` samples each (at least one piece)."""
    ends = np.cumsum(counts)
    out = []
    k0, i0 = 0, 0
    n = len(ends)
    while k0 < n:
        k1 = max(int(np.searchsorted(ends, i0 + _BATCH, side="right")), k0 + 1)
        i1 = int(ends[k1 - 1])
        out.append((k0, k1, i0, i1))
        k0, i0 = k1, i1
    return out


def _eval_profiles(profs, tau: np.ndarray, counts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """S, dS/dτ, d²S/dτ² of every profile at its local times (``tau``: the profiles' times one
    after the other, ``counts[k]`` of them for ``profs[k]``): the smoothed profile as the second
    difference of the antiderivatives of ``s0`` over the kernel's half-width b."""
    counts = np.asarray(counts, dtype=np.int64)

    def each(vals):  # one value per profile -> one per time (a scalar if they are all the same)
        vals = np.asarray(vals, dtype=float)
        return float(vals[0]) if np.all(vals == vals[0]) else np.repeat(vals, counts)

    b = each([p.b for p in profs])
    lam = each([p.lam for p in profs])
    scaled = not (isinstance(lam, float) and lam == 1.0)  # x / 1.0 is x: skip it
    x = np.clip(tau / lam if scaled else tau, 0.0, each([p.T0 + 2.0 * p.b for p in profs])) - b  # time of s0
    xp, xm = x + b, x - b
    # each profile's s0 and antiderivatives at its x + b, x, x - b (one call per function)
    n = len(tau)
    vals = np.empty((3, n, 3))  # (x + b, x, x - b), time, (I2, I1, s0)
    i0 = 0
    for p, k in zip(profs, counts.tolist()):
        if k:
            sl = slice(i0, i0 + k)
            vals[:, sl] = p._I2_I1_s0(np.concatenate([xp[sl], x[sl], xm[sl]])).reshape(3, k, 3)
        i0 += k
    I2, I1, A = vals[:, :, 0], vals[:, :, 1], vals[:, :, 2]
    b2 = each([p.b**2 for p in profs])
    S = (I2[0] - 2.0 * I2[1] + I2[2]) / b2
    V = (I1[0] - 2.0 * I1[1] + I1[2]) / b2
    A = (A[0] - 2.0 * A[1] + A[2]) / b2
    L = each([p.L for p in profs])
    S = np.clip(S, 0.0, L)
    before, after = x <= -b, x >= each([p.T0 + p.b for p in profs])
    rest = before | after
    S = np.where(before, 0.0, np.where(after, L, S))
    V = np.where(rest, 0.0, V)
    A = np.where(rest, 0.0, A)
    if scaled:
        V, A = V / lam, A / each([p.lam**2 for p in profs])
    return S, V, A


# --------------------------------------------------------------------------------------
# Plan pieces (paper frame: x, y, height in mm)
# --------------------------------------------------------------------------------------
class _Hold:
    def __init__(self, p: np.ndarray, duration: float, stroke: int):
        self.p, self.duration, self.stroke = p, duration, stroke


class _CurvePiece:
    def __init__(self, curve: _Curve, profile: _Profile, stroke: int):
        self.curve, self.profile, self.stroke = curve, profile, stroke

    @property
    def duration(self):
        return self.profile.duration


class _LinePiece:
    def __init__(self, p0: np.ndarray, p1: np.ndarray, profile: _Profile, stroke_before: int,
                 stroke_after: int):
        self.p0, self.p1, self.profile = p0, p1, profile
        self.dir = (p1 - p0) / np.linalg.norm(p1 - p0)
        self.stroke_before, self.stroke_after = stroke_before, stroke_after
        self.stroke = -1

    @property
    def duration(self):
        return self.profile.duration


def _eval_pieces(pieces, tau: np.ndarray, counts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration (paper frame, ``(n, 3)``) of the pieces at their
    local times (``tau``: ``counts[k]`` times of ``pieces[k]``, one piece after the other)."""
    counts = np.asarray(counts, dtype=np.int64)
    n = len(tau)
    p, v, a = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    bounds = np.concatenate([[0], np.cumsum(counts)])
    spans = [slice(int(i0), int(i1)) for i0, i1 in zip(bounds[:-1], bounds[1:])]
    moving = [k for k, pc in enumerate(pieces) if not isinstance(pc, _Hold) and counts[k]]
    for k, pc in enumerate(pieces):
        if isinstance(pc, _Hold):
            p[spans[k]] = pc.p
    if not moving:
        return p, v, a
    sel = np.concatenate([np.arange(spans[k].start, spans[k].stop) for k in moving])
    cnt = counts[moving]
    S, V, A = _eval_profiles([pieces[k].profile for k in moving], tau[sel], cnt)
    is_curve = np.array([isinstance(pieces[k], _CurvePiece) for k in moving])
    on_curve = np.repeat(is_curve, cnt)
    # curves: the arc-length spline at S, and the chain rule through the profile
    Sc, Vc, Ac = S[on_curve], V[on_curve], A[on_curve]
    m = len(Sc)
    q, d1, d2 = np.empty((m, 2)), np.empty((m, 2)), np.empty((m, 2))
    i0 = 0
    for k, k_n in zip(moving, cnt.tolist()):
        pc = pieces[k]
        if isinstance(pc, _CurvePiece):
            sl = slice(i0, i0 + k_n)
            q[sl], d1[sl], d2[sl] = pc.curve.eval(Sc[sl])
            i0 += k_n
    rows = sel[on_curve]
    p[rows, :2] = q
    v[rows, :2] = d1 * Vc[:, None]
    a[rows, :2] = d2 * (Vc**2)[:, None] + d1 * Ac[:, None]
    # pen-up moves: straight lines
    lines = [pieces[k] for k, c in zip(moving, is_curve) if not c]
    if lines:
        on_line = ~on_curve
        cl = cnt[~is_curve]
        Sl, Vl, Al = S[on_line], V[on_line], A[on_line]
        p0 = np.repeat(np.array([pc.p0 for pc in lines]), cl, axis=0)
        p1 = np.repeat(np.array([pc.p1 for pc in lines]), cl, axis=0)
        d = np.repeat(np.array([pc.dir for pc in lines]), cl, axis=0)
        L = np.repeat(np.array([pc.profile.L for pc in lines]), cl)
        rows = sel[on_line]
        pl = p0 + Sl[:, None] * d
        # exact end points (S is clipped to [0, L]): pen exactly on the paper at the ends
        p[rows] = np.where((Sl >= L)[:, None], p1, pl)
        v[rows] = Vl[:, None] * d
        a[rows] = Al[:, None] * d
    return p, v, a


def _curvatures(curves: list[_Curve], u: np.ndarray, counts) -> np.ndarray:
    """Curvature [1/mm] of each curve at its arc lengths (``u``: ``counts[k]`` of ``curves[k]``
    one curve after the other)."""
    d1, d2 = np.empty((len(u), 2)), np.empty((len(u), 2))
    i0 = 0
    for c, k in zip(curves, np.asarray(counts).tolist()):
        d1[i0:i0 + k], d2[i0:i0 + k] = c.spline(u[i0:i0 + k], 1), c.spline(u[i0:i0 + k], 2)
        i0 += k
    cross = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
    return np.abs(cross) / np.maximum(np.linalg.norm(d1, axis=-1), 1e-12) ** 3


def _profiles(requests, a_max: float, b: float) -> list[_Profile]:
    """One `_Profile` per ``(L, curve, v_cap)`` request (``curve`` None: a straight move at
    ``v_cap``, else the speed limit of its curvature too), all at once: on an arc-length grid
    of step at most `PASS_DS_MM`, ``v_lim(s) = min(v_cap, sqrt(0.9 a_max / κ(s)))``, ``w =
    v_lim²`` (0 at both ends) cut down by the forward and the backward pass, ``v = sqrt(w)``,
    constant acceleration between grid points."""
    L = np.array([r[0] for r in requests], dtype=float)
    ms = np.array([max(4, int(math.ceil(Lk / PASS_DS_MM))) for Lk in L.tolist()])
    ds = L / ms
    nums = ms + 1
    s = _linspaces(L, nums)
    ends = np.cumsum(nums)
    first, last = ends - nums, ends - 1
    v_cap = np.repeat([r[2] for r in requests], nums)
    vl = v_cap.copy()
    on_curve = np.repeat([r[1] is not None for r in requests], nums)
    if np.any(on_curve):
        curved = [k for k, r in enumerate(requests) if r[1] is not None]
        kappa = _curvatures([requests[k][1] for k in curved], s[on_curve], nums[curved])
        with np.errstate(divide="ignore"):
            v_kappa = np.where(kappa > 1e-12, np.sqrt(_CURVATURE_MARGIN * a_max / np.maximum(kappa, 1e-300)), np.inf)
        vl[on_curve] = np.minimum(v_cap[on_curve], v_kappa)
    w = vl**2
    w[first] = 0.0
    w[last] = 0.0
    # the forward pass (accelerate at most a_max: w[j + 1] = min(w[j + 1], w[j] + 2 a_max ds)
    # for j up) and then the backward pass (decelerate at most a_max: the same for j down)
    two_a_ds = np.repeat(2.0 * a_max * ds, nums)
    is_last = np.zeros(len(w), dtype=bool)
    is_last[last] = True
    is_first = np.zeros(len(w), dtype=bool)
    is_first[first] = True
    w = _min_plus_scan(w, two_a_ds, is_last)
    w = _min_plus_scan(w[::-1].copy(), two_a_ds[::-1].copy(), is_first[::-1].copy())[::-1]
    v = np.sqrt(w)
    # intervals: from each grid point but the last of its profile to the next
    step = ~is_last[:-1]
    v0, v1 = v[:-1][step], v[1:][step]
    dts = np.repeat(2.0 * ds, ms) / (v0 + v1)
    acc = (v1 - v0) / dts
    out = []
    for k, (Lk, f, e) in enumerate(zip(L.tolist(), first.tolist(), ends.tolist())):
        i0, i1 = f - k, e - k - 1  # the profile's intervals
        out.append(_Profile(Lk, b, s[f:e], v[f:e], dts[i0:i1], acc[i0:i1]))
    return out


def _fit_curve_profiles(curves: list[_Curve], profs: list[_Profile], v_cap: float, a_max: float,
                        tick=None) -> None:
    """The smoothed motion along each curve is checked against the true limits on a fine grid
    (`_Profile.check_grid_size`); where it exceeds them, the profile is slowed down uniformly
    (its ``lam`` set). ``tick(n)`` (if given) is called as curves are checked."""
    if not curves:
        return
    nums = np.array([p.check_grid_size(v_cap) + 1 for p in profs])
    for k0, k1, _, _ in _batches(nums):
        ps, cs, ns = profs[k0:k1], curves[k0:k1], nums[k0:k1]
        tau = _linspaces([p.duration for p in ps], ns)
        S, V, A = _eval_profiles(ps, tau, ns)
        d1, d2 = np.empty((len(S), 2)), np.empty((len(S), 2))
        i0 = 0
        for c, k in zip(cs, ns.tolist()):
            sl = slice(i0, i0 + k)
            d1[sl], d2[sl] = c.spline(S[sl], 1), c.spline(S[sl], 2)
            i0 += k
        speed = np.linalg.norm(d1, axis=1) * V
        a_vec = d2 * (V**2)[:, None] + d1 * A[:, None]
        t_hat = d1 / np.maximum(np.linalg.norm(d1, axis=1, keepdims=True), 1e-12)
        a_t = np.sum(a_vec * t_hat, axis=1)
        a_n = np.linalg.norm(a_vec - a_t[:, None] * t_hat, axis=1)
        starts = np.concatenate([[0], np.cumsum(ns)[:-1]])
        top_speed = np.maximum.reduceat(speed, starts)
        top_a_t = np.maximum.reduceat(np.abs(a_t), starts)
        top_a_n = np.maximum.reduceat(a_n, starts)
        for prof, sp, at, an in zip(ps, top_speed.tolist(), top_a_t.tolist(), top_a_n.tolist()):
            lam = max(1.0, sp / v_cap, math.sqrt(at / a_max), math.sqrt(an / a_max))
            if lam > 1.0 + 1e-9:
                prof.lam = lam * (1.0 + 1e-6)
        if tick is not None:
            tick(k1 - k0)


# --------------------------------------------------------------------------------------
# The plan
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PathPlan:
    """Time-parametrised tip trajectory of one path.

    Arrays at ``t = k·dt`` (``k = 0..N-1``; the last sample is at or just after the end,
    where the tip rests): ``pos``, ``vel``, ``acc`` world frame [m, m/s, m/s²],
    ``pen_down`` (False exactly while the tip is above the paper), ``stroke`` (index into
    ``strokes`` while the pen is down, -1 on pen-up moves), and the same trajectory in paper
    coordinates ``paper_xy`` [mm] and ``height_mm`` (along the normal). ``strokes`` are the
    path's polylines in paper mm, ``duration`` [s] the time of the last motion's end.
    """

    name: str
    dt: float
    duration: float
    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    pen_down: np.ndarray
    stroke: np.ndarray
    paper_xy: np.ndarray
    height_mm: np.ndarray
    strokes: tuple
    paper: PaperFrame
    _pieces: tuple = field(repr=False, default=())
    _starts: np.ndarray = field(repr=False, default=None)
    _time_scale: float = field(repr=False, default=1.0)

    def _eval_paper(self, t, tick=None):
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        ti = t / self._time_scale
        idx = np.clip(np.searchsorted(self._starts, ti, side="right") - 1, 0, len(self._pieces) - 1)
        n = len(t)
        # the samples of each piece, in their order (a stable sort; the plan's own times are
        # sorted already, and their rows are taken as slices)
        in_order = bool(np.all(idx[1:] >= idx[:-1]))
        order = np.arange(n) if in_order else np.argsort(idx, kind="stable")
        k_of = idx if in_order else idx[order]
        ks, first = np.unique(k_of, return_index=True)
        counts = np.diff(np.append(first, n))
        pieces = [self._pieces[k] for k in ks.tolist()]
        durations = np.array([pc.duration for pc in self._pieces])
        p, v, a = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
        for k0, k1, i0, i1 in _batches(counts):
            rows, k_rows = slice(i0, i1) if in_order else order[i0:i1], k_of[i0:i1]
            tau = np.clip(ti[rows] - self._starts[k_rows], 0.0, durations[k_rows])
            p[rows], v[rows], a[rows] = _eval_pieces(pieces[k0:k1], tau, counts[k0:k1])
            if tick is not None:
                tick(k1 - k0)
        stroke = np.empty(n, dtype=int)
        stroke[order] = np.repeat([pc.stroke for pc in pieces], counts)
        v /= self._time_scale
        a /= self._time_scale**2
        pen = p[:, 2] <= 0.0
        p[pen, 2] = 0.0
        # pen-up pieces touch the paper at their ends: attribute those instants to the strokes
        is_line = np.repeat([isinstance(pc, _LinePiece) for pc in pieces], counts)
        touch = is_line & pen[order]
        if np.any(touch):
            half = np.repeat([0.5 * pc.duration for pc in pieces], counts)[touch]
            before = np.repeat([getattr(pc, "stroke_before", -1) for pc in pieces], counts)[touch]
            after = np.repeat([getattr(pc, "stroke_after", -1) for pc in pieces], counts)[touch]
            rows = order[touch]
            first_half = (ti[rows] - self._starts[k_of[touch]]) < half
            stroke[rows] = np.where(first_half, before, after)
        stroke[~pen] = -1
        return p, v, a, pen, stroke

    def sample(self, t):
        """World-frame ``(pos [m], vel [m/s], acc [m/s²], pen_down)`` at time(s) ``t`` [s].

        A scalar ``t`` gives 3-vectors and a bool; an array gives ``(n, 3)`` arrays. Times
        outside ``[0, duration]`` give the rest states at the ends.
        """
        scalar = np.ndim(t) == 0
        p, v, a, pen, _ = self._eval_paper(t)
        P = self.paper
        pw = P.origin + p @ P.rotation.T * 1e-3
        vw = P.vec_to_world(v)
        aw = P.vec_to_world(a)
        if scalar:
            return pw[0], vw[0], aw[0], bool(pen[0])
        return pw, vw, aw, pen


def _resolve_base(base_dir):
    return Path(base_dir) if base_dir is not None else Path(".")


def _curves_and_extent(strokes, corner_deg: float, tick=None):
    """The smooth curves between stop points of each stroke, and the largest ``|x|, |y|`` of
    the curves and the strokes' points [mm]. ``tick(n)`` (if given) is called as curves are
    made."""
    tick = tick or (lambda n: None)
    spans = [list(zip(stops[:-1], stops[1:])) for stops in (_stop_indices(s, corner_deg) for s in strokes)]
    # the straight pieces (two points) all at once
    ends = [(s[i], s[j]) for s, sp in zip(strokes, spans) for i, j in sp if j == i + 1]
    straight = []
    if ends:
        L, splines = _straight_splines(np.array([a for a, _ in ends]), np.array([e for _, e in ends]))
        straight = [_Curve.straight(Lk, sp) for Lk, sp in zip(L.tolist(), splines)]
    tick(len(straight))
    straight.reverse()

    def curve(s, i, j):
        if j == i + 1:
            return straight.pop()
        c = _Curve(s[i:j + 1])
        tick(1)
        return c

    curves_per_stroke = [[curve(s, i, j) for i, j in sp] for s, sp in zip(strokes, spans)]
    curves = [c for cs in curves_per_stroke for c in cs]
    nums = np.array([max(8, int(math.ceil(c.L / 0.05))) + 1 for c in curves])
    ext = np.zeros(2)
    for k0, k1, _, _ in _batches(nums):
        u = _linspaces([c.L for c in curves[k0:k1]], nums[k0:k1])
        q = np.empty((len(u), 2))
        i0 = 0
        for c, k in zip(curves[k0:k1], nums[k0:k1].tolist()):
            q[i0:i0 + k] = c.spline(u[i0:i0 + k])
            i0 += k
        ext = np.maximum(ext, np.max(np.abs(q), axis=0))
    for s in strokes:
        ext = np.maximum(ext, np.max(np.abs(s), axis=0))
    return curves_per_stroke, ext


def _too_long(spec: PathSpec, writing: WritingConfig, seconds: float, exact: bool) -> PathError:
    what = (f"duration_s {seconds:g} s is" if spec.duration_s is not None else
            f"its writing takes {seconds:.4g} s," if exact else f"its writing would take at least {seconds:.4g} s,")
    return PathError(
        f"path {spec.name!r}: {what} longer than writing.max_duration_s = {writing.max_duration_s:g} s; "
        f"raise writing.max_duration_s or shorten the path"
    )


def plan(spec: PathSpec, writing: WritingConfig, paper: PaperFrame, dt: float,
         base_dir: str | Path | None = None) -> PathPlan:
    """Time-parametrise `spec` on `paper` with the limits of `writing`, sampled every `dt` [s].

    A plan longer than ``writing.max_duration_s`` is a `PathError`, raised as soon as its
    duration or a lower bound of it exceeds the limit: ``duration_s`` before anything else,
    the strokes' bound (`_duration_floor`) before any curve is built, the unsmoothed
    profiles' total before the limits are checked, the duration before it is sampled. A
    plan that takes more than a few seconds to make reports its progress
    (`rich_ocp.core.progress.Progress`)."""
    from rich_ocp.core.progress import Progress

    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (math.isfinite(dt) and dt > 0):
        raise PathError(f"path {spec.name!r}: dt must be a positive number of seconds, got {dt!r}")
    if spec.duration_s is not None and spec.duration_s > writing.max_duration_s:
        raise _too_long(spec, writing, spec.duration_s, True)
    strokes = strokes_for(spec, _resolve_base(base_dir), area_mm=writing.area_mm)
    v_cap = writing.max_speed_mm_s
    if spec.speed_mm_s is not None:
        if spec.speed_mm_s > v_cap * (1 + 1e-12):
            raise PathError(
                f"path {spec.name!r}: speed_mm_s {spec.speed_mm_s:g} exceeds "
                f"writing.max_speed_mm_s {v_cap:g}"
            )
        v_cap = spec.speed_mm_s
    if spec.duration_s is None:
        floor = _duration_floor(strokes, writing, v_cap, scalable=bool(spec.fit))
        if floor > writing.max_duration_s:
            raise _too_long(spec, writing, floor, False)

    n_curves = sum(len(_stop_indices(s, writing.corner_deg)) - 1 for s in strokes)
    # units of progress: each curve made, each curve checked, each piece sampled
    holds = 2 if writing.dwell_s > 0 else 0
    with Progress(3 * n_curves + 3 * (len(strokes) - 1) + holds, f"plan {spec.name}", delay=2.0) as prog:
        out = _plan(spec, writing, paper, dt, strokes, v_cap, prog)
        prog.update(max(prog.total - prog.n, 0))  # pieces too short for a sample
        return out


def _plan(spec, writing, paper, dt, strokes, v_cap, prog) -> PathPlan:
    a_max = writing.max_acc_mm_s2
    b = writing.smooth_s
    # smooth curves between stop points, and the writing-area check on them
    curves_per_stroke, ext = _curves_and_extent(strokes, writing.corner_deg, prog.update)
    area = np.asarray(writing.area_mm)
    over = ext - area
    if spec.fit and np.any(over > 1e-9):
        # uniform scaling about the origin scales the smoothed curves' extent by the same factor
        factor = float(np.min(area / ext)) * (1.0 - 1e-9)
        strokes = [s * factor for s in strokes]
        prog.total += sum(len(cs) for cs in curves_per_stroke)
        curves_per_stroke, ext = _curves_and_extent(strokes, writing.corner_deg, prog.update)
        over = ext - area
        log.info("path %r: scaled by %.4g to fit the writing area (|x| <= %g, |y| <= %g mm); extent now "
                 "|x| <= %.3g, |y| <= %.3g mm", spec.name, factor, area[0], area[1], ext[0], ext[1])
    if np.any(over > 1e-9):
        axis = "x" if over[0] >= over[1] else "y"
        raise PathError(
            f"path {spec.name!r}: leaves the writing area (|x| <= {area[0]:g}, |y| <= {area[1]:g} mm) "
            f"by {max(over):.3g} mm in {axis} (extent |x| <= {ext[0]:.3g}, |y| <= {ext[1]:.3g} mm); "
            f"make it smaller, or give the path fit: true to scale it into the area"
        )

    lift = writing.lift_mm
    v_tr = writing.travel_speed_mm_s

    def p3(xy, h=0.0):
        return np.array([xy[0], xy[1], h], dtype=float)

    # the pieces in order: (kind, data, profile request); the profiles are made together
    items = []
    for k, curves in enumerate(curves_per_stroke):
        if k > 0:
            a, c = strokes[k - 1][-1], strokes[k][0]
            for p0, p1 in ((p3(a), p3(a, lift)), (p3(a, lift), p3(c, lift)), (p3(c, lift), p3(c))):
                items.append(("line", (p0, p1, k - 1, k), (float(np.linalg.norm(p1 - p0)), None, v_tr)))
        for c in curves:
            items.append(("curve", (c, k), (c.L, c, v_cap)))
    profiles = _profiles([req for _, _, req in items], a_max, b)
    dwells = 2.0 * writing.dwell_s if writing.dwell_s > 0 else 0.0
    if spec.duration_s is None:
        floor = dwells + float(np.sum([p.duration for p in profiles]))  # before any slow-down
        if floor > writing.max_duration_s * (1 + 1e-12):
            raise _too_long(spec, writing, floor, False)
    on_curves = [(data[0], prof) for (kind, data, _), prof in zip(items, profiles) if kind == "curve"]
    _fit_curve_profiles([c for c, _ in on_curves], [p for _, p in on_curves], v_cap, a_max, prog.update)
    pieces = []
    if writing.dwell_s > 0:
        pieces.append(_Hold(p3(strokes[0][0]), writing.dwell_s, 0))
    for (kind, data, _), prof in zip(items, profiles):
        if kind == "line":
            p0, p1, before, after = data
            pieces.append(_LinePiece(p0, p1, prof, before, after))
        else:
            c, k = data
            pieces.append(_CurvePiece(c, prof, k))
    if writing.dwell_s > 0:
        pieces.append(_Hold(p3(strokes[-1][-1]), writing.dwell_s, len(strokes) - 1))

    durations = np.array([p.duration for p in pieces])
    starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    T = float(np.sum(durations))
    scale = 1.0
    if spec.duration_s is not None:
        if spec.duration_s < T * (1 - 1e-9):
            raise PathError(
                f"path {spec.name!r}: duration_s {spec.duration_s:g} s is shorter than the "
                f"fastest plan within the writing limits ({T:.3g} s)"
            )
        scale = spec.duration_s / T
        T = float(spec.duration_s)
    if T > writing.max_duration_s:
        raise _too_long(spec, writing, T, True)
    n = int(math.floor(T / dt + 1e-9))
    if n * dt < T - 1e-12:
        n += 1
    t = np.arange(n + 1) * dt
    stub = PathPlan(
        name=spec.name, dt=float(dt), duration=T, t=t, pos=None, vel=None, acc=None,
        pen_down=None, stroke=None, paper_xy=None, height_mm=None,
        strokes=tuple(strokes), paper=paper, _pieces=tuple(pieces), _starts=starts,
        _time_scale=scale,
    )
    p, v, a, pen, stroke = stub._eval_paper(t, prog.update)
    R = paper.rotation
    arrays = dict(
        pos=paper.origin + p @ R.T * 1e-3,
        vel=v @ R.T * 1e-3,
        acc=a @ R.T * 1e-3,
        pen_down=pen,
        stroke=stroke,
        paper_xy=p[:, :2].copy(),
        height_mm=p[:, 2].copy(),
    )
    for arr in arrays.values():
        arr.setflags(write=False)
    for s in strokes:
        s.setflags(write=False)
    return PathPlan(
        name=spec.name, dt=float(dt), duration=T, t=t, **arrays,
        strokes=tuple(strokes), paper=paper, _pieces=tuple(pieces), _starts=starts,
        _time_scale=scale,
    )
