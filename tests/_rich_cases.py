"""Realistic random pen grasps for the RICH tests and benchmarks (not a test module).

Pen radius 5 mm; three contacts around the axis ~120° apart (± 0.25 rad jitter) with axial
spread ±8 mm; tip 30–50 mm beyond the contact centroid; palm contact p_r 50–70 mm on the
other side, on the pen surface; random pen orientation and position.
"""

from __future__ import annotations

import numpy as np

RADIUS = 0.005


def realistic_grasps(rng: np.random.Generator, n: int) -> dict:
    z = rng.normal(size=(n, 3))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    a = rng.normal(size=(n, 3))
    a -= np.sum(a * z, axis=1, keepdims=True) * z
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(z, a)
    p_o = rng.normal(size=(n, 3)) * 0.05
    th = (rng.uniform(0, 2 * np.pi, size=(n, 1)) + np.array([0, 2 * np.pi / 3, 4 * np.pi / 3])
          + rng.normal(size=(n, 3)) * 0.25)
    zz = rng.uniform(-0.008, 0.008, size=(n, 3))
    contacts = (p_o[:, None] + RADIUS * (np.cos(th)[..., None] * a[:, None]
                                         + np.sin(th)[..., None] * b[:, None])
                + zz[..., None] * z[:, None])
    zc = zz.mean(axis=1, keepdims=True)
    p_e = p_o + (zc - rng.uniform(0.03, 0.05, size=(n, 1))) * z
    phr = rng.uniform(0, 2 * np.pi, size=(n, 1))
    n_r = np.cos(phr) * a + np.sin(phr) * b
    p_r = p_o + (zc + rng.uniform(0.05, 0.07, size=(n, 1))) * z + RADIUS * n_r
    return {"contacts": contacts, "p_o": p_o, "p_e": p_e, "p_r": p_r, "z_o": z}


def random_wrenches(rng: np.random.Generator, g: dict) -> np.ndarray:
    """Writing-like desired wrenches: a tip force of 0.1–3 N plus small noise (N, 6)."""
    n = g["contacts"].shape[0]
    fd = rng.normal(size=(n, 3)) * rng.uniform(0.1, 3.0, size=(n, 1))
    w = np.concatenate([fd, np.cross(g["p_e"] - g["p_o"], fd)], axis=1)
    return w + rng.normal(size=(n, 6)) * np.array([0.05, 0.05, 0.05, 0.002, 0.002, 0.002])


def optimal_face_width(M, b, Wd, d):
    """Largest range of any λ_k over the optimal face {M λ ≥ b + W_d (min(d, d*) − 1e-10)} of the
    per-step LP (0: the optimum is unique), d* the largest margin by HiGHS itself. Shared by the
    LP tests. A solver's d may lie a few 1e-10 above d* (a warm-started solve, depending on the
    BLAS kernel); the face is then taken at HiGHS's own optimum, where it is not empty."""
    from scipy.optimize import linprog

    top = linprog(np.r_[np.zeros(3), -1.0], A_ub=-np.hstack([M, -np.asarray(Wd, float)[:, None]]), b_ub=-b,
                  bounds=[(None, None)] * 4, method="highs")
    assert top.status == 0
    d = min(d, -top.fun)
    width = 0.0
    for k in range(3):
        c = np.zeros(3)
        lo_hi = []
        for sgn in (1.0, -1.0):
            c[k] = sgn
            r = linprog(c, A_ub=-M, b_ub=-(b + Wd * (d - 1e-10)), bounds=[(None, None)] * 3,
                        method="highs")
            assert r.status == 0
            lo_hi.append(sgn * r.fun)
        width = max(width, lo_hi[1] - lo_hi[0])
    return width
