"""The plan's safety margin: friction rows and a normal-force floor on a dense grid.

``ocp.min_friction_margin_N = m`` asks every fingertip's friction rows to hold with a margin,
``μ_d c_r − |c_θ| ≥ m`` and ``μ_d c_r − |c_z| ≥ m`` (``friction.model: pyramid``; ``cone``:
``μ_d c_r − sqrt(c_θ² + c_z²) ≥ m``, written as ``μ_d c_r − m ≥ 0`` and ``(μ_d c_r − m)² −
c_θ² − c_z² ≥ 0``), with the design coefficient ``μ_d = ocp.mu_scale · friction.mu`` of the
node rows; ``ocp.min_normal_force_N = c`` asks ``c_r ≥ c`` (docs/conventions.md, "The plan's
safety margin").

Where: not only at the collocation nodes. The fingertip forces between nodes are
``f(t) = f_0(t) + B(t) z(t)`` with ``z(t)`` the transcription's own interpolation of the node
values (:meth:`rich_ocp.ocp.transcription.Collocation.dense_z`: the Lagrange polynomial of the
interval's nodes, or the nearest node of the sample's contact phase in an interval with a
touch-down or lift-off), and ``f_0``, ``B`` the pen's exact Newton–Euler solution at ``t``.
So the rows are imposed at the points ``s ∈ {0, 1/(n−1), ..., 1} ∪ {τ_1..τ_d}`` of every
interval (``n = ocp.margin_points``, interval ends included, the nodes besides), each as a
row of that interval's stage: ``z(t) = Σ_m w_m z_m`` with the weights ``w`` of ``dense_z``
(Lagrange values, or one-hot on the chosen node) and ``f_0(t)``, ``B(t)`` and the contact
frames at ``t`` as stage parameters. A point whose ``dense_z`` takes a node of another
interval (a phase switch between the interval's last node and its end) carries a zero flag
and its rows are a constant above their bounds (nothing imposed there; the neighbouring interval's own points
cover its nodes). Between the points the margin can dip by the curvature of ``f(t)``; the
measurement (:func:`measure`) samples the dense trajectory at the control period.

With both keys 0 nothing is added: the NLP, its parameters and every output are those
without this module.
"""

from __future__ import annotations

import numpy as np

from rich_ocp.ocp import declaration as D

__all__ = ["active", "friction_rows_per_contact", "n_point_params", "n_rows", "points", "stage_params",
           "stage_rows", "layout", "measure"]

OFF = 1e3       # a flagged-off row's constant value: above every bound (margin <= 10 N, floor <= 100 N)


def _margin(pb) -> float:
    return float(pb.oc.min_friction_margin_N)


def _floor(pb) -> float:
    return float(pb.oc.min_normal_force_N)


def active(pb) -> bool:
    """Whether the margin rows exist (either key above zero)."""
    return _margin(pb) > 0 or _floor(pb) > 0


def friction_rows_per_contact(pb) -> int:
    if _margin(pb) <= 0:
        return 0
    return 4 if pb.friction_model == "pyramid" else 2


def rows_per_contact(pb) -> int:
    return friction_rows_per_contact(pb) + (1 if _floor(pb) > 0 else 0)


def points(tr) -> np.ndarray:
    """The normalised times ``s`` in [0, 1] of one interval's points (sorted, distinct)."""
    n = int(tr.pb.oc.margin_points)
    s = np.concatenate([np.linspace(0.0, 1.0, n), tr.sch.tau])
    s = np.unique(np.round(s, 14))
    return s


def n_point_params(tr) -> int:
    return D.margin_point(tr.d).size


def n_params(tr) -> int:
    """Stage parameters of the margin rows (0 when inactive)."""
    return len(points(tr)) * n_point_params(tr) if active(tr.pb) else 0


def n_rows(tr) -> int:
    return len(points(tr)) * 3 * rows_per_contact(tr.pb) if active(tr.pb) else 0


def _lower(pb) -> np.ndarray:
    """Lower bounds of one contact's rows: the margin on the pyramid's rows (the cone's carry it
    in the expression), the floor on ``c_r``."""
    lo = []
    if _margin(pb) > 0:
        lo += [_margin(pb)] * 4 if pb.friction_model == "pyramid" else [0.0, 0.0]
    if _floor(pb) > 0:
        lo.append(_floor(pb))
    return np.asarray(lo, float)


def layout(tr) -> list:
    """The stage's margin rows for :meth:`Transcription.row_layout`: per point and contact the
    rows of :func:`stage_rows` with the lower bounds of :func:`_lower`. The margin's and the
    floor's values are bounds (the cone's margin a parameter), so every margin shares one
    compiled NLP."""
    if not active(tr.pb):
        return []
    lo = np.tile(_lower(tr.pb), 3 * len(points(tr)))
    return [("margin", n_rows(tr), lo, np.inf)]


def _weights(tr, k: int, t, s, down) -> tuple[np.ndarray, np.ndarray]:
    """Weights (n, d) of the interval's node values giving ``dense_z`` at the times ``t``, and
    the flags (n,) (0 where ``dense_z`` takes a node of another interval)."""
    from types import SimpleNamespace

    N, d = tr.N, tr.d
    L = tr.sch.basis(s)
    W = L.copy()
    flag = np.ones(len(t))
    nd = tr.nodes.down.reshape(N, d)
    mixed = ~np.all(nd[k][None, :] == down[:, None], axis=1)
    if mixed.any():
        Zi = np.zeros((N, d, 5))
        Zi[:, :, 0] = np.arange(N * d).reshape(N, d)
        kk = np.full(len(t), k)
        j = np.rint(tr.dense_z(SimpleNamespace(Z=Zi), t, kk, L, down)[:, 0]).astype(int)   # node indices
        for i in np.flatnonzero(mixed):
            W[i] = 0.0
            if j[i] // d == k:
                W[i, j[i] % d] = 1.0
            else:
                flag[i] = 0.0
    return W, flag


def stage_params(tr, k: int) -> np.ndarray:
    """The margin rows' parameters of interval ``k`` (empty when inactive)."""
    if not active(tr.pb):
        return np.zeros(0)
    s = points(tr)
    t = tr.t[k] + tr.h * s
    st = tr.pb.pen_states(t, tr.path)
    W, flag = _weights(tr, k, t, s, np.asarray(st.down, bool))
    n = len(s)
    P = D.margin_point(tr.d).pack(n, f0=st.f0, B=st.B, ER=st.ER, ETH=st.ETH, EZ=st.EZ, w=W, flag=flag,
                                  margin=np.full(n, _margin(tr.pb)))
    return P.reshape(-1)


def stage_rows(ca, tr, Z, pm):
    """SX rows of one stage: ``Z`` the ``d`` node values of ``z`` (each 5), ``pm`` the stage's
    margin parameters (:func:`stage_params`)."""
    pb, d = tr.pb, tr.d
    mu = pb.mu_d
    lay = D.margin_point(d)
    rows = []
    for i_pt in range(len(points(tr))):
        P = lay.view(ca, pm, base=lay.size * i_pt)
        f0, B, ER, ETH, EZ = P["f0"], P["B"], P["ER"], P["ETH"], P["EZ"]
        w, flag, m = P["w"], P["flag"], P["margin"]
        z = sum(w[j] * Z[j] for j in range(d))
        f = f0 + ca.mtimes(B, z)
        for i in range(3):
            s3 = slice(3 * i, 3 * i + 3)
            v = D.Vars(f=f[s3], ER=ER[s3], ETH=ETH[s3], EZ=EZ[s3])
            c_r, c_t, c_z = D.contact_components(ca, v)
            ex = []
            if _margin(pb) > 0:
                if pb.friction_model == "pyramid":
                    # the node rows' pyramid (declaration.cone_expr), its margin in the bounds
                    cone = D.cone_expr(ca, pb, c_r, c_t, c_z)
                    ex += [cone[k] for k in range(4)]
                else:
                    a = mu * c_r - m
                    ex += [a, a * a - c_t * c_t - c_z * c_z]
            if _floor(pb) > 0:
                ex.append(c_r)
            rows += [flag * e + (1 - flag) * OFF for e in ex]
    return ca.vertcat(*rows)


def measure(pb, traj) -> dict:
    """The plan's margins on a dense trajectory (:class:`rich_ocp.ocp.dense.DenseTrajectory`):
    the smallest friction margin with the design ``μ_d`` (the rows' coefficient) and with the
    physical ``μ``, and the smallest normal force ``c_r`` [N]."""
    from rich_ocp.core import rich

    F = np.asarray(traj.f, float).reshape(-1, 3, 3)
    z = np.asarray(traj.pen_R, float)[:, :, 2]
    e_r, e_t, e_z = rich.contact_frames(np.asarray(traj.contacts, float), np.asarray(traj.pen_p, float), z)
    c_r = -(e_r * F).sum(-1)
    c_t, c_z = (e_t * F).sum(-1), (e_z * F).sum(-1)

    def marg(mu):
        if pb.friction_model == "pyramid":
            return np.minimum(mu * c_r - np.abs(c_t), mu * c_r - np.abs(c_z))
        return mu * c_r - np.hypot(c_t, c_z)

    md = marg(pb.mu_d)
    return {"min_friction_margin_design_mu_N": float(md.min()) if md.size else float("nan"),
            "min_friction_margin_mu_N": float(marg(pb.mu).min()) if md.size else float("nan"),
            "min_normal_force_N": float(c_r.min()) if c_r.size else float("nan"),
            "samples": int(len(F))}
