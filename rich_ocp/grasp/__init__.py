"""Grasp-quality search (paper Sec. III-B, Fig. 5): samples, IK, collision filter, Q_g, optimum.

Steps (world = palm frame, SI units; conventions of ``docs/conventions.md``):

1. **Candidates per finger.** Around finger i's nominal contact ``(θ_i, s_i)`` of the
   registration (angle about ``z_o`` from ``x_o`` towards ``y_o``; axial offset from the
   workspace centre along ``z_o``): ``grasp.n_theta`` angles evenly over the total span
   ``grasp.span_deg`` and ``grasp.n_axial`` axial positions over ``grasp.span_axial_mm``,
   both centred on the nominal value (an even count does not contain the nominal value
   itself). Candidate ``k = i_theta · n_axial + i_axial``. The contact point is
   ``c + s z_o + r e_r(θ)`` on the pen surface, the fingertip sphere centre is
   ``c + s z_o + (r + r_tip) e_r(θ)`` (the sphere touches the pen there).
2. **IK** of each candidate's fingertip centre within the joint limits (:func:`solve_ik`:
   batched Levenberg–Marquardt from the finger's nominal posture and seeded random starts;
   of the converged starts the posture with the largest link–pen clearance, ties within
   ``POSTURE_BAND`` going to the earliest start); *unreachable* when the residual is not
   below ``IK_TOL`` = 1e-6 m (+ ``IK_BAND``).
3. **Finger–object collision** per candidate: the pen is the capsule of radius ``r``
   around the segment tip → back; finger link k (k = 1..4) is the capsule of radius
   ``link_radius`` around the segment from joint k along the body's z axis (its length).
   A candidate collides when a link's clearance to the pen is below
   ``grasp.collision_margin_mm`` (− ``CLEARANCE_BAND``). The fingertip sphere is excluded: it touches the pen by
   construction (that is the contact).
4. **Finger–finger collision** per pair of fingers and pair of candidates: all primitives
   of finger a (4 link capsules + the fingertip sphere, a zero-length capsule) against all
   of finger b; collision when any clearance is below the same margin (− ``CLEARANCE_BAND``).
5. **Samples** are the ``(n_theta · n_axial)³`` combinations (64,000 by default),
   ``sample_id = (k_1 · K + k_2) · K + k_3``. Each sample falls in exactly one class,
   tested in this order: *unreachable* (some finger's candidate has no IK solution),
   *object_collision* (some finger's links hit the pen), *finger_collision* (some pair of
   fingers overlaps), *kept*. ``grasp.filter: false`` evaluates every sample (the classes
   are still counted and reported per sample as ``passes_filter``).
6. **Grasp quality** of each evaluated sample with RICH and without
   (:func:`rich_ocp.core.rich.grasp_quality_batch`: six basis wrenches of a unit tip force,
   minimum-``W_f``-norm finger forces under the friction model of ``friction.model`` and
   ``c_max``; ``R_j``, number achievable, mean force, ``Q_g``; NaN when degenerate).
   A basis wrench is achievable when its QP is feasible with every constraint relaxed by
   ``ACHIEVE_BAND``; an infeasible one is *not achievable* (a verdict, not an error); a
   solver failure (iteration cap, cvxpy error) is also not achievable and is counted
   separately. *Holdable*: non-degenerate, and the per-step LP holding the pen still keeps
   the margin ``grasp.min_hold_margin_N`` (− ``HOLD_BAND``).
7. **Optimum**: the holdable sample with the largest ``Q_g`` with RICH (``optimal``) and
   the largest without (``optimal_norich``); ties (within ``Q_G_BAND``, relative) go to the
   lowest ``sample_id``.

Every accept/reject test and choice above is decided with a stated band, the band on the
accepting side (:mod:`rich_ocp.core.decide`; ``docs/conventions.md``, "Decisions and
tolerances"), so that values that sit on a threshold by construction are decided the same
way on every machine; ``summary.json``'s ``counts["in_band_*"]`` say how many values fell
inside each band.
   ``grasp.rich`` selects which one is *the* configuration handed to later stages
   (``summary["selected"]``).

Outputs (:func:`run`; schema in ``docs/data.md``): ``samples.csv`` (one row per evaluated
sample), ``candidates.csv`` (one row per finger candidate: IK posture, residual, link–pen
clearances, verdicts) and ``summary.json``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from rich_ocp.core.decide import at_least, below, first_near_max, first_near_min
from rich_ocp.core.errors import UserError
from rich_ocp.model.hand import HandDescription, chain_frames_np, hand_description
from rich_ocp.model.registration import Registration

log = logging.getLogger(__name__)

IK_TOL = 1e-6  # m: a candidate is reachable when its IK residual is below this
# Bands of the accept/reject tests (rich_ocp.core.decide; docs/conventions.md, "Decisions and
# tolerances"). Lengths: 1 nm is 10^4 times the 1e-13 m by which a 1e-12 relative change of
# the inputs (coordinates ~0.1 m) moves a point, and 10^6 times below the 1 mm collision
# margin, so no decision that matters geometrically is changed by the band.
IK_BAND = 1e-9         # m: residual < IK_TOL + IK_BAND is reachable (converged residuals are ~1e-12 m)
POSTURE_BAND = 1e-9    # m: IK starts whose pen clearance (or, unreachable, residual) ties the best within this: the earliest
CLEARANCE_BAND = 1e-9  # m: a link-pen or finger-finger clearance >= margin - CLEARANCE_BAND is clear
# Forces: deliverable agreement between solvers is 1e-6 N (DAQP's LP is accurate to ~1e-9 N,
# the active-set QP to ~1e-10 N), and no force of interest is smaller than 1 mN.
ACHIEVE_BAND = 1e-6    # N: a basis wrench is achievable when its QP is feasible with every constraint relaxed by this
HOLD_BAND = 1e-6       # N: holdable when the hold margin d >= grasp.min_hold_margin_N - HOLD_BAND
Q_G_BAND = 1e-9        # relative: samples whose Q_g is within this fraction of the largest tie; the lowest sample_id wins
N_WRENCH = 6
CLASSES = ("unreachable", "object_collision", "finger_collision", "kept")


def decision_bands() -> dict[str, float]:
    """The bands of the stage's accept/reject tests (``summary.json`` ``params.bands``)."""
    return {"ik_residual_m": IK_BAND, "ik_posture_m": POSTURE_BAND, "clearance_m": CLEARANCE_BAND,
            "achievable_N": ACHIEVE_BAND, "hold_margin_N": HOLD_BAND, "q_g_relative": Q_G_BAND}


class GraspError(UserError):
    """The grasp stage cannot be carried out for this input."""


# --------------------------------------------------------------------------------------
# Geometry: vectorised distances between segments (capsule axes)
# --------------------------------------------------------------------------------------
def segment_distance(p0, p1, q0, q1) -> np.ndarray:
    """Distance between segments ``[p0, p1]`` and ``[q0, q1]`` (..., 3), broadcast -> (...).

    Closest points by the clamped-parameter method (Ericson, *Real-Time Collision
    Detection*, 5.1.9), vectorised; a zero-length segment is a point, so the same function
    gives point–segment and point–point distances.
    """
    p0, p1, q0, q1 = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (p0, p1, q0, q1)))
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    eps = 1e-18
    a_ok = a > eps
    e_ok = e > eps
    a_s = np.where(a_ok, a, 1.0)
    e_s = np.where(e_ok, e, 1.0)
    denom = a * e - b * b
    # general case: s from the unclamped line-line solution (0 if parallel), then t
    par = denom <= 1e-12 * np.maximum(a * e, eps)
    s = np.where(par, 0.0, np.clip((b * f - c * e) / np.where(par, 1.0, denom), 0.0, 1.0))
    t = (b * s + f) / e_s
    s = np.where(t < 0.0, np.clip(-c / a_s, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / a_s, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    # degenerate segments
    s = np.where(~e_ok, np.clip(-c / a_s, 0.0, 1.0), s)
    t = np.where(~e_ok, 0.0, t)
    t = np.where(~a_ok, np.clip(f / e_s, 0.0, 1.0), t)
    s = np.where(~a_ok, 0.0, s)
    t = np.where(~a_ok & ~e_ok, 0.0, t)
    diff = (p0 + s[..., None] * d1) - (q0 + t[..., None] * d2)
    return np.sqrt(np.einsum("...i,...i->...", diff, diff))


@dataclass(frozen=True)
class FingerPrimitives:
    """Collision primitives of one finger at K postures: 4 link capsules + the tip sphere.

    ``start``/``end`` (K, 5, 3) segment ends (the sphere is primitive 4, start = end),
    ``radius`` (5,)."""

    start: np.ndarray
    end: np.ndarray
    radius: np.ndarray


def finger_primitives(desc: HandDescription, finger: str, Q: np.ndarray) -> FingerPrimitives:
    """Link capsules (joint k along body k's z axis, its length) and the fingertip sphere."""
    fdesc = desc.finger(finger)
    R, p = chain_frames_np(fdesc, Q)
    lengths = np.array([j.length for j in fdesc.joints])
    ends = p + R[..., :, 2] * lengths[None, :, None]
    tip = ends[:, -1:, :]
    start = np.concatenate([p, tip], axis=1)
    end = np.concatenate([ends, tip], axis=1)
    radius = np.array([desc.link_radius] * len(fdesc.joints) + [desc.tip_radius])
    return FingerPrimitives(start, end, radius)


def link_pen_clearance(prims: FingerPrimitives, pen_a, pen_b, pen_radius: float) -> np.ndarray:
    """Clearance (K, 4) of each link capsule to the pen capsule (negative = penetration)."""
    d = segment_distance(prims.start[:, :4], prims.end[:, :4], pen_a, pen_b)
    return d - prims.radius[None, :4] - pen_radius


def finger_pair_clearance(a: FingerPrimitives, b: FingerPrimitives) -> np.ndarray:
    """Smallest clearance (K_a, K_b) between any primitive of finger a and any of finger b."""
    sa, ea = a.start[:, None, :, None, :], a.end[:, None, :, None, :]
    sb, eb = b.start[None, :, None, :, :], b.end[None, :, None, :, :]
    d = segment_distance(sa, ea, sb, eb)                           # (Ka, Kb, 5, 5)
    d = d - a.radius[None, None, :, None] - b.radius[None, None, None, :]
    return d.min(axis=(2, 3))


# --------------------------------------------------------------------------------------
# Candidates and IK
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GraspSettings:
    """Everything the stage computes from, in SI units (built from the config by `settings`)."""

    n_theta: int = 8
    n_axial: int = 5
    span_theta: float = math.radians(105.0)  # rad, total
    span_axial: float = 0.020                # m, total
    mu: float = 1.0
    c_max: float = 10.0
    friction_model: str = "pyramid"
    W_w: tuple = tuple(tuple(float(i == j) for j in range(6)) for i in range(6))
    W_f: tuple = tuple(tuple(float(i == j) for j in range(3)) for i in range(3))
    rich: bool = True
    filter: bool = True
    processes: int = 2
    margin: float = 0.001                    # m
    solver: str = "auto"
    ik_starts: int = 16
    seed: int = 0
    block: int = 2048                        # samples per QP task (fixed: results do not depend on processes)
    min_hold_margin: float = 0.0             # N, the per-step LP's margin needed at the start of writing
    hold_wrench: tuple | None = None         # (6,) w_d of the pen held still on the paper (registered pose)

    def qp_path(self) -> str:
        if self.solver == "auto":
            return "fast" if self.friction_model == "pyramid" else "cvxpy"
        return self.solver

    def validate(self) -> None:
        """Library-level checks (the config layer already checks ranges; this guards direct calls)."""
        if not (self.mu > 0 and math.isfinite(self.mu)):
            raise GraspError(f"friction.mu = {self.mu} is not allowed; must be > 0")
        if not (self.c_max > 0 and math.isfinite(self.c_max)):
            raise GraspError(f"friction.c_max = {self.c_max} is not allowed; must be > 0")
        if self.friction_model not in ("pyramid", "cone"):
            raise GraspError(f"friction.model = {self.friction_model!r} is not allowed; must be one of: pyramid, cone")
        if self.friction_model == "cone" and self.qp_path() != "cvxpy":
            raise GraspError(
                f"grasp.solver = {self.solver!r} cannot solve friction.model = 'cone'; "
                "allowed with cone: auto, cvxpy"
            )
        check_weight(self.W_w, 6, "grasp.W_w", definite=False)
        check_weight(self.W_f, 3, "grasp.W_f", definite=True)


def check_weight(W, n: int, key: str, definite: bool) -> np.ndarray:
    """A symmetric positive (semi-)definite n×n weight matrix, or a one-line error naming `key`."""
    try:
        M = np.array(W, dtype=float)
    except (TypeError, ValueError):
        raise GraspError(f"{key} must be a {n}x{n} matrix (list of {n} rows of {n} numbers)") from None
    if M.shape != (n, n):
        raise GraspError(f"{key} has shape {'x'.join(map(str, M.shape))}; must be a {n}x{n} matrix "
                         f"(list of {n} rows of {n} numbers)")
    if not np.all(np.isfinite(M)):
        raise GraspError(f"{key} has non-finite entries; must be a finite {n}x{n} matrix")
    if not np.allclose(M, M.T, rtol=0, atol=1e-12 * max(1.0, np.abs(M).max())):
        raise GraspError(f"{key} is not symmetric; must be a symmetric {n}x{n} matrix")
    ev = np.linalg.eigvalsh(M)
    tol = 1e-12 * max(1.0, np.abs(ev).max())
    if definite and ev.min() <= tol:
        raise GraspError(f"{key} is not positive definite (smallest eigenvalue {ev.min():.3g}); must be positive definite")
    if not definite and ev.min() < -tol:
        raise GraspError(f"{key} is not positive semi-definite (smallest eigenvalue {ev.min():.3g})")
    return M


def settings(cfg) -> GraspSettings:
    """`GraspSettings` from a validated :class:`rich_ocp.config.Config` (seed, friction, grasp)."""
    g = cfg.grasp
    return GraspSettings(
        n_theta=g.n_theta,
        n_axial=g.n_axial,
        span_theta=math.radians(g.span_deg),
        span_axial=g.span_axial_mm / 1000.0,
        mu=cfg.friction.mu,
        c_max=cfg.friction.c_max,
        friction_model=cfg.friction.model,
        W_w=tuple(tuple(r) for r in g.W_w),
        W_f=tuple(tuple(r) for r in g.W_f),
        rich=g.rich,
        filter=g.filter,
        processes=g.processes,
        margin=g.collision_margin_mm / 1000.0,
        solver=g.solver,
        ik_starts=g.ik_starts,
        seed=cfg.seed,
        min_hold_margin=g.min_hold_margin_N,
    )


def centred_grid(centre: float, span: float, n: int) -> np.ndarray:
    """``n`` values evenly over ``[centre − span/2, centre + span/2]`` (just ``centre`` if n = 1)."""
    if n == 1:
        return np.array([centre])
    return centre + span * (np.arange(n) / (n - 1) - 0.5)


def candidates(reg: Registration, s: GraspSettings) -> dict[str, np.ndarray]:
    """Per-finger candidate angles, axial offsets, contact points and fingertip centres.

    Returns ``theta`` (3, K), ``axial`` (3, K), ``i_theta``/``i_axial`` (K,), ``contacts``
    (3, K, 3) on the pen surface and ``centres`` (3, K, 3) of the fingertip spheres."""
    c = reg.workspace_center
    x, y, z = reg.x_o, reg.y_o, reg.z_o
    r = float(reg.pen_radius)
    r_tip = float(reg.tip_radius)
    th0, s0 = reg.nominal_theta, reg.nominal_axial
    i_t, i_a = np.meshgrid(np.arange(s.n_theta), np.arange(s.n_axial), indexing="ij")
    i_t, i_a = i_t.ravel(), i_a.ravel()
    theta = np.stack([centred_grid(th0[i], s.span_theta, s.n_theta)[i_t] for i in range(3)])
    axial = np.stack([centred_grid(s0[i], s.span_axial, s.n_axial)[i_a] for i in range(3)])
    e_r = np.cos(theta)[..., None] * x + np.sin(theta)[..., None] * y
    base = c + axial[..., None] * z
    return {
        "theta": theta,
        "axial": axial,
        "i_theta": i_t,
        "i_axial": i_a,
        "contacts": base + r * e_r,
        "centres": base + (r + r_tip) * e_r,
    }


def batch_ik(desc: HandDescription, finger: str, targets: np.ndarray, starts: np.ndarray,
             iters: int = 200, tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """Fingertip IK within joint limits for many targets and starts at once.

    Projected Levenberg–Marquardt on ``‖p_tip(q) − target‖²``, vectorised over the batch:
    joints at a bound whose descent direction points outwards are frozen for the step,
    steps are clipped to the limits and accepted only when the residual decreases
    (then the damping shrinks, otherwise it grows). ``targets`` (M, 3), ``starts``
    (M, S, 4) -> ``Q`` (M, S, 4) within the limits and ``residual`` (M, S) [m].
    """
    from rich_ocp.model.hand import fk_point_batch, jac_point_batch

    f = desc.finger(finger)
    lim = f.limits
    lo, hi = lim[:, 0], lim[:, 1]
    tip = (0.0, 0.0, f.joints[-1].length)
    M, S, _ = starts.shape
    q = np.clip(starts.reshape(M * S, 4).astype(float), lo, hi)
    tgt = np.repeat(np.asarray(targets, float), S, axis=0)
    r = fk_point_batch(f, q, tip) - tgt
    err = np.einsum("ij,ij->i", r, r)
    lam = np.full(M * S, 1e-4)
    eye = np.eye(4)
    active = err > tol * tol
    for _ in range(iters):
        if not active.any():
            break
        ia = np.flatnonzero(active)
        qa, ra = q[ia], r[ia]
        J = jac_point_batch(f, qa, tip)
        g = np.einsum("nki,nk->ni", J, ra)                     # gradient / 2
        free = ~(((qa <= lo + 1e-12) & (g > 0)) | ((qa >= hi - 1e-12) & (g < 0)))
        Jf = J * free[:, None, :]
        H = np.einsum("nki,nkj->nij", Jf, Jf)
        scale = np.maximum(np.einsum("nii->n", H) / 4.0, 1e-12)
        A = H + (lam[ia] * scale)[:, None, None] * eye + (~free)[:, :, None] * eye
        dq = -np.linalg.solve(A, (g * free)[..., None])[..., 0]
        qn = np.clip(qa + dq, lo, hi)
        rn = fk_point_batch(f, qn, tip) - tgt[ia]
        en = np.einsum("ij,ij->i", rn, rn)
        better = en < err[ia]
        q[ia[better]], r[ia[better]], err[ia[better]] = qn[better], rn[better], en[better]
        lam[ia] = np.where(better, np.maximum(lam[ia] * 0.2, 1e-12), lam[ia] * 10.0)
        step = np.sqrt(np.einsum("ij,ij->i", dq, dq))
        stalled = (~better & (lam[ia] > 1e8)) | (better & (step < 1e-15))
        active[ia[stalled | (en <= tol * tol)]] = False
    return q.reshape(M, S, 4), np.sqrt(err).reshape(M, S)


def ik_starts(desc: HandDescription, finger: str, q_nominal: np.ndarray, M: int, n_starts: int,
              seed: int) -> np.ndarray:
    """Starts (M, n_starts, 4): the nominal posture, then uniform random postures within the
    limits (the same for every target; seeded, so deterministic)."""
    lim = desc.finger(finger).limits
    rng = np.random.default_rng(seed)
    rand = rng.uniform(lim[:, 0], lim[:, 1], size=(n_starts - 1, 4))
    s = np.vstack([np.clip(q_nominal, lim[:, 0], lim[:, 1])[None], rand])
    return np.broadcast_to(s, (M, n_starts, 4)).copy()


def solve_ik(desc: HandDescription, reg: Registration, fingers: Sequence[str], centres: np.ndarray,
             q_nominal: np.ndarray, n_starts: int = 16, seed: int = 0) -> dict[str, np.ndarray]:
    """IK of every candidate fingertip centre, resolving the redundancy against the pen.

    Each finger has 4 joints for a 3-D target, so a reachable target has a one-parameter
    family of postures. :func:`batch_ik` runs from ``n_starts`` starts (the nominal
    posture first); of the starts that converge (residual < ``IK_TOL`` + ``IK_BAND``) the
    posture whose links keep the largest clearance to the pen is taken, every start within
    ``POSTURE_BAND`` of the largest clearance tying and the earliest of them winning. The
    ties are structural: the distal link ends at the fingertip sphere centre, at distance
    ``r + r_tip`` from the axis, so for many postures the smallest clearance is exactly
    ``r_tip − link_radius`` and a plain ``argmax`` would pick by rounding. A target that no
    start reaches is unreachable; its residual is the smallest over the starts (the earliest
    start within ``POSTURE_BAND`` of it; tests check these verdicts against
    :func:`rich_ocp.model.hand.ik_tip`, scipy).

    Returns ``q`` (3, K, 4), ``residual`` (3, K) [m], ``start`` (3, K) index of the start
    used, ``tied`` (3, K) whether more than one start lay within the band of the best.
    """
    tip, back = pen_segment(reg)
    r_pen = float(reg.pen_radius)
    n_f, K, _ = centres.shape
    Qout = np.empty((n_f, K, 4))
    res = np.empty((n_f, K))
    start_used = np.empty((n_f, K), dtype=np.int64)
    ties = np.zeros((n_f, K), dtype=bool)
    for i, f in enumerate(fingers):
        starts = ik_starts(desc, f, q_nominal[i], K, n_starts, seed + i)
        Q, R = batch_ik(desc, f, centres[i], starts)
        prims = finger_primitives(desc, f, Q.reshape(K * n_starts, 4))
        clear = link_pen_clearance(prims, tip, back, r_pen).min(axis=1).reshape(K, n_starts)
        ok, _ = below(R, IK_TOL, IK_BAND)
        best, tied = first_near_max(np.where(ok, clear, -np.inf), POSTURE_BAND, axis=1)
        none = ~ok.any(axis=1)
        best_r, tied_r = first_near_min(R, POSTURE_BAND, axis=1)
        best[none] = best_r[none]
        tied[none] = tied_r[none]
        Qout[i] = Q[np.arange(K), best]
        res[i] = R[np.arange(K), best]
        start_used[i] = best
        ties[i] = tied
    return {"q": Qout, "residual": res, "start": start_used, "tied": ties}


# --------------------------------------------------------------------------------------
# Filter
# --------------------------------------------------------------------------------------
def pen_segment(reg: Registration) -> tuple[np.ndarray, np.ndarray]:
    return reg.pen_tip, reg.pen_back


def filter_candidates(desc: HandDescription, reg: Registration, fingers: Sequence[str], Q: np.ndarray,
                      residual: np.ndarray, margin: float) -> dict[str, Any]:
    """Per-candidate reachability and link–pen clearance, per-pair finger clearances."""
    tip, back = pen_segment(reg)
    r = float(reg.pen_radius)
    prims = [finger_primitives(desc, f, Q[i]) for i, f in enumerate(fingers)]
    link_clear = np.stack([link_pen_clearance(p, tip, back, r) for p in prims])  # (3,K,4)
    reachable, reach_band = below(residual, IK_TOL, IK_BAND)
    object_ok, object_band = at_least(link_clear.min(axis=2), margin, CLEARANCE_BAND)
    pairs = [(0, 1), (0, 2), (1, 2)]
    pair_clear = {pr: finger_pair_clearance(prims[pr[0]], prims[pr[1]]) for pr in pairs}
    pair_dec = {pr: at_least(c, margin, CLEARANCE_BAND) for pr, c in pair_clear.items()}
    return {
        "primitives": prims,
        "reachable": reachable,
        "link_clearance": link_clear,
        "object_ok": object_ok,
        "pair_clearance": pair_clear,
        "pair_ok": {pr: d[0] for pr, d in pair_dec.items()},
        "in_band": {
            "reachable": reach_band,
            "object": object_band,
            "pair": {pr: d[1] for pr, d in pair_dec.items()},
        },
    }


def classify(filt: dict[str, Any], K: int) -> np.ndarray:
    """Class index (K³,) of every sample: 0 unreachable, 1 object, 2 finger collision, 3 kept."""
    reach = filt["reachable"]
    obj = filt["object_ok"]
    R = reach[0][:, None, None] & reach[1][None, :, None] & reach[2][None, None, :]
    O = obj[0][:, None, None] & obj[1][None, :, None] & obj[2][None, None, :]
    ok = filt["pair_ok"]
    F = ok[(0, 1)][:, :, None] & ok[(0, 2)][:, None, :] & ok[(1, 2)][None, :, :]
    cls = np.full((K, K, K), 3, dtype=np.int8)
    cls[~F] = 2
    cls[~O] = 1
    cls[~R] = 0
    return cls.ravel()


def sample_indices(sample_id: np.ndarray, K: int) -> np.ndarray:
    """Candidate index per finger (N, 3) of each sample id."""
    sample_id = np.asarray(sample_id, dtype=np.int64)
    return np.stack([sample_id // (K * K), (sample_id // K) % K, sample_id % K], axis=1)


def sample_contacts(cand_contacts: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Contacts (N, 3, 3) of samples with candidate indices ``idx`` (N, 3)."""
    return np.stack([cand_contacts[i][idx[:, i]] for i in range(3)], axis=1)


# --------------------------------------------------------------------------------------
# Grasp quality
# --------------------------------------------------------------------------------------
def _quality_block(args) -> dict[str, np.ndarray]:
    from rich_ocp.core.rich import grasp_quality_batch

    contacts, geo, s, rich = args
    return grasp_quality_batch(
        contacts, geo["p_o"], geo["p_e"], geo["p_r"], geo["z_o"], geo["x_o"], s.mu, s.c_max,
        W_w=np.array(s.W_w), W_f=np.array(s.W_f), rich=rich, model=s.friction_model,
        path=s.qp_path(), processes=1, band=ACHIEVE_BAND,
    )


def _merge(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    keys = ("forces", "feasible", "status", "xi", "R", "n_achievable", "mean_force", "q_g", "in_band")
    return {k: np.concatenate([p[k] for p in parts]) for k in keys}


def grasp_quality(contacts: np.ndarray, geo: dict[str, np.ndarray], s: GraspSettings, rich: bool,
                  pool: ProcessPoolExecutor | None = None, progress=None, block: int | None = None) -> dict[str, np.ndarray]:
    """Grasp quality of samples ``contacts`` (N,3,3) in deterministic blocks, optionally on a pool.

    The blocks depend only on N (not on the number of processes), so the numbers are the
    same whatever ``processes`` is."""
    N = contacts.shape[0]
    if block is None:
        block = s.block
    starts = list(range(0, N, block)) or [0]
    args = [(contacts[a:a + block], geo, s, rich) for a in starts]
    parts = []
    it = pool.map(_quality_block, args) if pool is not None and len(args) > 1 else map(_quality_block, args)
    for a, part in zip(starts, it):
        parts.append(part)
        if progress is not None:
            progress.update(part["q_g"].shape[0])
    return _merge(parts)


def pen_geometry(reg: Registration) -> dict[str, np.ndarray]:
    return {
        "p_o": reg.pen_com,
        "p_e": reg.pen_tip,
        "p_r": reg.p_r,
        "z_o": reg.z_o,
        "x_o": reg.x_o,
    }


def hold_wrench(reg: Registration, cfg) -> np.ndarray:
    """``w_d`` (6,) of the pen held still on the paper at its registered pose: gravity and the
    paper's normal force (eq. 17 at rest), the desired wrench the writing simulation's
    controller starts from (:func:`rich_ocp.model.wrench.build_desired_wrench`)."""
    from rich_ocp.model.wrench import build_desired_wrench

    dw = build_desired_wrench(reg, cfg)
    R, p_o = dw.pm.pose(reg.pen_tip)
    z3 = np.zeros(3)
    return np.asarray(dw(reg.pen_tip, z3, z3, True, p_o, R, z3, z3).w_d, float)


def hold_margins(contacts: np.ndarray, geo: dict[str, np.ndarray], w_d: np.ndarray, mu: float, c_max: float,
                 rich_on: bool) -> np.ndarray:
    """The per-step LP's margin ``d`` (eq. 22) of each sample (N, 3, 3) for the holding wrench
    ``w_d`` (reduced by RICH if ``rich_on``): how far inside the friction pyramids and force limits
    the forces that hold the pen still can stay (NaN where the LP fails)."""
    from rich_ocp.core.rich import ForceLP, reduced_wrench

    lp = ForceLP(mu, c_max)
    out = np.full(len(contacts), np.nan)
    for i, C in enumerate(contacts):
        w_t, _ = reduced_wrench(w_d, C, geo["p_o"], geo["p_e"], geo["p_r"], geo["x_o"], rich=rich_on)
        try:
            out[i] = lp.solve(C, geo["p_o"], geo["p_o"], geo["z_o"], w_t).d
        except ValueError:
            pass
    return out


def _best(q_g: np.ndarray, ok: np.ndarray | None = None) -> tuple[int | None, int]:
    """Row of the largest ``Q_g`` among ``ok`` (ties within ``Q_G_BAND``, relative: the lowest
    row, i.e. the lowest sample_id) and the number of other rows tied with it."""
    if ok is not None:
        q_g = np.where(ok, q_g, np.nan)
    if q_g.size == 0 or not np.any(np.isfinite(q_g)):
        return None, 0
    band = Q_G_BAND * float(np.nanmax(np.abs(q_g)))
    row, _ = first_near_max(q_g, band)
    top = float(np.nanmax(q_g))
    with np.errstate(invalid="ignore"):
        n_tied = int(np.count_nonzero(q_g >= top - band)) - 1
    return int(row), n_tied


# --------------------------------------------------------------------------------------
# The stage as data
# --------------------------------------------------------------------------------------
def compute(desc: HandDescription, reg: Registration, s: GraspSettings, progress_factory=None) -> dict[str, Any]:
    """The whole stage without I/O. Returns candidates, filter data, counts, the evaluated
    samples' table data, both quality results and the optima.

    ``progress_factory(total, desc)`` -> a progress object with ``update(n)``/``close()``
    (e.g. :class:`rich_ocp.core.progress.Progress`), or None."""
    s.validate()
    fingers = list(reg.fingers)
    if len(fingers) != 3:
        raise GraspError(f"registration.json lists {len(fingers)} fingers; the grasp stage needs 3")
    timing: dict[str, float] = {}
    t0 = time.perf_counter()
    cand = candidates(reg, s)
    K = cand["contacts"].shape[1]
    q_nom = reg.nominal_q
    timing["candidates"] = time.perf_counter() - t0

    t = time.perf_counter()
    ik = solve_ik(desc, reg, fingers, cand["centres"], q_nom, n_starts=s.ik_starts, seed=s.seed)
    Q, residual = ik["q"], ik["residual"]
    timing["ik"] = time.perf_counter() - t

    t = time.perf_counter()
    filt = filter_candidates(desc, reg, fingers, Q, residual, s.margin)
    cls = classify(filt, K)
    timing["collision"] = time.perf_counter() - t

    total = K ** 3
    counts = {name: int(np.count_nonzero(cls == i)) for i, name in enumerate(CLASSES)}
    counts["total"] = int(total)
    band = filt["in_band"]
    counts["in_band_ik_reachable"] = int(np.count_nonzero(band["reachable"]))
    counts["in_band_ik_posture"] = int(np.count_nonzero(ik["tied"]))
    counts["in_band_object_clearance"] = int(np.count_nonzero(band["object"]))
    counts["in_band_pair_clearance"] = int(sum(np.count_nonzero(b) for b in band["pair"].values()))
    ids = np.flatnonzero(cls == 3) if s.filter else np.arange(total)
    counts["evaluated"] = int(ids.size)
    idx = sample_indices(ids, K)
    contacts = sample_contacts(cand["contacts"], idx)
    geo = pen_geometry(reg)

    procs = max(1, int(s.processes))
    use_pool = procs > 1 and ids.size > s.block
    pool = ProcessPoolExecutor(max_workers=procs) if use_pool else None
    try:
        results = {}
        for rich in (True, False):
            name = "rich" if rich else "norich"
            t = time.perf_counter()
            prog = progress_factory(ids.size, f"grasp quality ({name})") if progress_factory else None
            results[name] = grasp_quality(contacts, geo, s, rich, pool, prog)
            if prog is not None:
                prog.close()
            timing[f"quality_{name}"] = time.perf_counter() - t
    finally:
        if pool is not None:
            pool.shutdown()
    for name, res in results.items():
        suffix = "" if name == "rich" else "_norich"
        counts[f"degenerate{suffix}"] = int(np.count_nonzero(res["n_achievable"] < N_WRENCH))
        counts[f"solver_failures{suffix}"] = int(np.count_nonzero(res["status"] == 2))
        counts[f"infeasible_wrenches{suffix}"] = int(np.count_nonzero(res["status"] == 1))
        counts[f"in_band_achievable{suffix}"] = int(np.count_nonzero(res["in_band"]))
    # holdability: the margin the writing controller's LP keeps when it holds the pen still,
    # for the non-degenerate samples (those the optimum can be chosen from)
    t = time.perf_counter()
    holdable = {}
    for name, res in results.items():
        suffix = "" if name == "rich" else "_norich"
        m = np.full(ids.size, np.nan)
        nd = np.isfinite(res["q_g"])
        if s.hold_wrench is not None and nd.any():
            m[nd] = hold_margins(contacts[nd], geo, np.asarray(s.hold_wrench, float), s.mu, s.c_max, name == "rich")
        res["hold_margin"] = m
        if s.hold_wrench is not None:
            enough, hold_band = at_least(m, s.min_hold_margin, HOLD_BAND)
            holdable[name] = nd & enough
        else:
            holdable[name], hold_band = nd, np.zeros(ids.size, dtype=bool)
        counts[f"low_margin{suffix}"] = int(np.count_nonzero(nd & ~holdable[name]))
        counts[f"holdable{suffix}"] = int(np.count_nonzero(holdable[name]))
        counts[f"in_band_hold_margin{suffix}"] = int(np.count_nonzero(nd & hold_band))
    timing["hold_margin"] = time.perf_counter() - t
    best = {}
    for name, res in results.items():
        suffix = "" if name == "rich" else "_norich"
        best[name], counts[f"in_band_optimum{suffix}"] = _best(res["q_g"], holdable[name])
    timing["total"] = time.perf_counter() - t0
    return {
        "fingers": fingers,
        "candidates": cand,
        "K": K,
        "Q": Q,
        "ik_residual": residual,
        "filter": filt,
        "classes": cls,
        "counts": counts,
        "sample_id": ids,
        "index": idx,
        "contacts": contacts,
        "results": results,
        "best": best,
        "holdable": holdable,
        "geometry": geo,
        "timing": timing,
        "settings": s,
    }


def _nan_to_none(x):
    a = np.asarray(x, dtype=float)
    out = a.tolist()

    def fix(v):
        if isinstance(v, list):
            return [fix(u) for u in v]
        return None if (v is None or not math.isfinite(v)) else v

    return fix(out)


def optimum_record(res: dict[str, Any], name: str) -> dict[str, Any] | None:
    """The optimal sample of quality result ``name`` ('rich' or 'norich') as plain data."""
    row = res["best"][name]
    if row is None:
        return None
    q = res["results"][name]
    other_name = "norich" if name == "rich" else "rich"
    other = res["results"][other_name]
    idx = res["index"][row]
    K = res["K"]
    cand = res["candidates"]
    fingers = res["fingers"]
    Q = np.stack([res["Q"][i, idx[i]] for i in range(3)])
    return {
        "sample_id": int(res["sample_id"][row]),
        "row": int(row),
        "candidates": idx.tolist(),
        "i_theta": [int(cand["i_theta"][k]) for k in idx],
        "i_axial": [int(cand["i_axial"][k]) for k in idx],
        "theta": [float(cand["theta"][i, idx[i]]) for i in range(3)],
        "axial": [float(cand["axial"][i, idx[i]]) for i in range(3)],
        "contacts": res["contacts"][row].tolist(),
        "fingertip_centres": [cand["centres"][i, idx[i]].tolist() for i in range(3)],
        "q": Q.tolist(),
        "ik_residual": [float(res["ik_residual"][i, idx[i]]) for i in range(3)],
        "passes_filter": bool(res["classes"][res["sample_id"][row]] == 3),
        "fingers": fingers,
        "q_g": float(q["q_g"][row]),
        "hold_margin": float(q["hold_margin"][row]),
        "mean_force": float(q["mean_force"][row]),
        "n_achievable": int(q["n_achievable"][row]),
        "R": _nan_to_none(q["R"][row]),
        "feasible": [bool(v) for v in q["feasible"][row]],
        "xi": _nan_to_none(q["xi"][row]),
        "forces": _nan_to_none(q["forces"][row]),
        "selected_by": name,
        f"q_g_{other_name}": float(other["q_g"][row]),
        f"n_achievable_{other_name}": int(other["n_achievable"][row]),
        f"R_{other_name}": _nan_to_none(other["R"][row]),
        f"forces_{other_name}": _nan_to_none(other["forces"][row]),
        "wrench_order": ["+x", "-x", "+y", "-y", "+z", "-z"],
        "grid_size": K,
    }


def samples_table(res: dict[str, Any]):
    """The rows of ``samples.csv`` (a pandas DataFrame), one per evaluated sample."""
    import pandas as pd

    cand = res["candidates"]
    idx = res["index"]
    cols: dict[str, Any] = {"sample_id": res["sample_id"].astype(np.int64)}
    for i in range(3):
        cols[f"i_theta{i + 1}"] = cand["i_theta"][idx[:, i]]
        cols[f"i_axial{i + 1}"] = cand["i_axial"][idx[:, i]]
    for i in range(3):
        for a, ax in enumerate("xyz"):
            cols[f"p{i + 1}{ax}"] = res["contacts"][:, i, a]
    cols["passes_filter"] = (res["classes"][res["sample_id"]] == 3).astype(np.int8)
    for name, suffix in (("rich", ""), ("norich", "_norich")):
        q = res["results"][name]
        cols[f"mean_force{suffix}"] = q["mean_force"]
        cols[f"n_achievable{suffix}"] = q["n_achievable"].astype(np.int64)
        cols[f"q_g{suffix}"] = q["q_g"]
        cols[f"hold_margin{suffix}"] = q["hold_margin"]
        cols[f"holdable{suffix}"] = res["holdable"][name].astype(np.int8)
    return pd.DataFrame(cols)


def candidates_table(res: dict[str, Any]):
    """The rows of ``candidates.csv``: one per finger and candidate, with its IK and filter verdicts."""
    import pandas as pd

    cand = res["candidates"]
    filt = res["filter"]
    K = res["K"]
    frames = []
    for i, f in enumerate(res["fingers"]):
        d: dict[str, Any] = {
            "finger": [f] * K,
            "k": np.arange(K),
            "i_theta": cand["i_theta"],
            "i_axial": cand["i_axial"],
            "theta": cand["theta"][i],
            "axial": cand["axial"][i],
        }
        for a, ax in enumerate("xyz"):
            d[f"c{ax}"] = cand["contacts"][i, :, a]
        for a, ax in enumerate("xyz"):
            d[f"tip_{ax}"] = cand["centres"][i, :, a]
        for j in range(4):
            d[f"q{j + 1}"] = res["Q"][i, :, j]
        d["ik_residual"] = res["ik_residual"][i]
        d["reachable"] = filt["reachable"][i].astype(np.int8)
        for j in range(4):
            d[f"clearance_link{j + 1}"] = filt["link_clearance"][i, :, j]
        d["object_ok"] = filt["object_ok"][i].astype(np.int8)
        frames.append(pd.DataFrame(d))
    return pd.concat(frames, ignore_index=True)


def comparison(res: dict[str, Any]) -> dict[str, Any]:
    """RICH vs no-RICH over the evaluated samples."""
    a = res["results"]["rich"]["q_g"]
    b = res["results"]["norich"]["q_g"]
    both = np.isfinite(a) & np.isfinite(b)
    out: dict[str, Any] = {
        "n_nondegenerate": int(np.isfinite(a).sum()),
        "n_nondegenerate_norich": int(np.isfinite(b).sum()),
        "n_both": int(both.sum()),
        "n_only_rich": int((np.isfinite(a) & ~np.isfinite(b)).sum()),
        "n_only_norich": int((~np.isfinite(a) & np.isfinite(b)).sum()),
        "mean_q_g_both": float(a[both].mean()) if both.any() else None,
        "mean_q_g_norich_both": float(b[both].mean()) if both.any() else None,
    }
    if both.any() and out["mean_q_g_norich_both"] > 0:
        out["mean_q_g_gain_percent"] = 100.0 * (out["mean_q_g_both"] / out["mean_q_g_norich_both"] - 1.0)
        out["fraction_rich_higher"] = float(np.mean(a[both] > b[both]))
    else:
        out["mean_q_g_gain_percent"] = None
        out["fraction_rich_higher"] = None
    return out


def summary(res: dict[str, Any]) -> dict[str, Any]:
    """``summary.json`` as plain data (NaN written as null)."""
    s: GraspSettings = res["settings"]
    filt = res["filter"]
    per_finger = {
        f: {
            "candidates": int(res["K"]),
            "unreachable": int((~filt["reachable"][i]).sum()),
            "object_collision": int((filt["reachable"][i] & ~filt["object_ok"][i]).sum()),
            "max_ik_residual_reachable": float(res["ik_residual"][i][filt["reachable"][i]].max())
            if filt["reachable"][i].any() else None,
        }
        for i, f in enumerate(res["fingers"])
    }
    names = res["fingers"]
    pairs = {
        f"{names[a]}-{names[b]}": int((~ok).sum()) for (a, b), ok in filt["pair_ok"].items()
    }
    opt = optimum_record(res, "rich")
    opt_n = optimum_record(res, "norich")
    return {
        "counts": res["counts"],
        "per_finger": per_finger,
        "finger_pair_collisions": pairs,
        "params": {
            "mu": s.mu,
            "c_max": s.c_max,
            "W_w": [list(r) for r in s.W_w],
            "W_f": [list(r) for r in s.W_f],
            "friction_model": s.friction_model,
            "rich": s.rich,
            "filter": s.filter,
            "n_theta": s.n_theta,
            "n_axial": s.n_axial,
            "span_theta": s.span_theta,
            "span_axial": s.span_axial,
            "collision_margin": s.margin,
            "ik_tol": IK_TOL,
            "bands": decision_bands(),
            "qp_path": s.qp_path(),
            "processes": s.processes,
            "min_hold_margin_N": s.min_hold_margin,
            "hold_wrench": list(s.hold_wrench) if s.hold_wrench is not None else None,
        },
        "fingers": names,
        "optimal": opt,
        "optimal_norich": opt_n,
        "selected": "optimal" if s.rich else "optimal_norich",
        "comparison": comparison(res),
        "timing_s": res["timing"],
    }


def run(cfg, out_dir: Path, workspace_dir: Path = Path("results/workspace")) -> dict[str, Any]:
    """Run the grasp stage for a validated config; write ``samples.csv`` and ``summary.json``
    into ``out_dir`` (the CLI passes a temporary directory that it publishes atomically)."""
    from rich_ocp.core.io import write_json
    from rich_ocp.core.progress import Progress
    from rich_ocp.model.registration import Registration

    reg_path = Path(workspace_dir) / "registration.json"
    reg = Registration.load(reg_path)
    desc = hand_description(cfg)
    fingers = list(reg.fingers)
    if fingers != list(cfg.hand.writing_fingers):
        raise GraspError(
            f"hand.writing_fingers = {list(cfg.hand.writing_fingers)} differs from the registration's "
            f"fingers {fingers} in {reg_path}; rerun the workspace stage with the same config"
        )
    if abs(float(reg.pen_radius) - cfg.pen.radius) > 1e-12:
        raise GraspError(f"pen.radius = {cfg.pen.radius} differs from {reg_path} ({reg.pen_radius}); rerun the workspace stage")
    s = dataclasses.replace(settings(cfg), hold_wrench=tuple(float(v) for v in hold_wrench(reg, cfg)))
    res = compute(desc, reg, s, progress_factory=lambda n, d: Progress(n, d))
    t = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    samples_table(res).to_csv(out_dir / "samples.csv", index=False, float_format="%.12g", na_rep="nan")
    candidates_table(res).to_csv(out_dir / "candidates.csv", index=False, float_format="%.12g", na_rep="nan")
    summ = summary(res)
    summ["timing_s"]["write"] = time.perf_counter() - t
    summ["workspace"] = str(workspace_dir)
    write_json(out_dir / "summary.json", summ)
    c = res["counts"]
    cmp_ = summ["comparison"]
    log.info(
        "grasp: %d samples: %d unreachable, %d finger-object, %d finger-finger collisions, %d kept; "
        "evaluated %d; degenerate %d (RICH) / %d (no RICH)",
        c["total"], c["unreachable"], c["object_collision"], c["finger_collision"], c["kept"],
        c["evaluated"], c["degenerate"], c["degenerate_norich"],
    )
    in_band = {k[len("in_band_"):]: v for k, v in c.items() if k.startswith("in_band_") and v}
    log.info("grasp: values inside the decision bands (docs/conventions.md): %s",
             ", ".join(f"{k} {v}" for k, v in in_band.items()) or "none")
    if summ["optimal"] is not None:
        log.info("grasp: optimal Q_g %.5g (RICH), sample %d; best without RICH %s", summ["optimal"]["q_g"],
                 summ["optimal"]["sample_id"],
                 f"{summ['optimal_norich']['q_g']:.5g}" if summ["optimal_norich"] else "none")
    else:
        log.warning("grasp: every evaluated sample is degenerate with RICH: no optimal configuration")
    if cmp_["mean_q_g_gain_percent"] is not None:
        log.info("grasp: over %d samples non-degenerate with and without RICH, mean Q_g %.5g vs %.5g (%+.1f %%); "
                 "RICH makes %d more samples non-degenerate", cmp_["n_both"], cmp_["mean_q_g_both"],
                 cmp_["mean_q_g_norich_both"], cmp_["mean_q_g_gain_percent"],
                 cmp_["n_nondegenerate"] - cmp_["n_nondegenerate_norich"])
    return {"counts": c, "optimal_q_g": summ["optimal"]["q_g"] if summ["optimal"] else None,
            "comparison": cmp_, "timing_s": summ["timing_s"]}
