"""The measured palm force taken apart: what eq. (6) predicts, and the rest.

RICH (Sec. II, eq. 6) predicts the palm's reaction ``ξ* = ‖p_e − p_c‖/‖p_r − p_c‖ · x_oᵀ F_d``, and
the per-step LP (eqs. 18–22) gives fingertip forces ``f`` with ``G_f f = w_d + ξ* [x_o; (p_r − p_o) ×
x_o]`` (eqs. 7–8), whose force part along ``x_o`` reads ``ξ* = x_oᵀ (Σ_i f_i − F_d)`` exactly.

The simulation measures the palm's force ``ξ_meas = −x_oᵀ F_palm`` (the ``xi_meas`` column) and,
over the same physics step(s), every other force on the pen: the fingertips' ``fm_i`` (hand
mode; object mode applies the LP's ``f`` as it is), the paper's ``F_paper`` (its contact plus
eq. (17)'s friction), the hand's other contacts ``F_other`` (the ring finger, the writing
fingers' proximal links) and the pen's ``m (a − g)`` from MuJoCo's acceleration. Newton's law
of the pen along ``x_o``, with the measured forces,

    ξ_meas = x_oᵀ (Σ_i fm_i + F_paper + F_other − m (a − g)),

less the LP identity above, with ``F_d = m (a_cmd − g) − f_e`` (eq. 2: ``f_e`` the paper force the
controller assumed, ``a_cmd`` its commanded acceleration, object-level feedback included),
splits the difference exactly into

    ξ_meas − ξ* = x_oᵀ Σ_i (fm_i − f_i)        fingertips: measured against planned force
                + x_oᵀ (F_paper − f_e)          paper: measured against modelled force
                + x_oᵀ (F_d + f_e − m (a − g))  inertia: m x_oᵀ (a_cmd − a)
                + x_oᵀ F_other                  other contacts (ring finger, proximal links)
                + residual,

where the residual is what Newton's law with the logged forces leaves (MuJoCo's solver
tolerance; an external push in the disturbance stage), checked to be small in
``tests/test_claims.py``. Every term is computed from a CSV row alone (:func:`terms`; the
columns in ``docs/data.md``).

Summaries (:func:`table`, one row per subset of a run's rows):

* ``rich_active``: the RICH-active rows, ``x_oᵀ F_d > 0`` (eq. 6's ``ξ* > 0``; the claims stage's
  test);
* ``quasi_static``: those of them where the pen hardly accelerates: the COM acceleration
  from the logged positions (central second differences at the control period) at most
  :data:`QUASI_STATIC_ACC_M_S2`;
* ``filtered``: the RICH-active rows after a zero-phase low-pass of every series (``ξ_meas``,
  ``ξ*`` and each term, over the whole run) to the controller's bandwidth ``wrench.pos_hz``: a
  Butterworth filter of order :data:`FILTER_ORDER` applied forwards and backwards
  (``scipy.signal.filtfilt``, default padding), so its gain is that of order ``2 ×``
  :data:`FILTER_ORDER` and its phase zero; the sum of the terms stays exact.

Per subset: the Pearson correlation of ``ξ_meas`` with ``ξ*``, the RMS of ``ξ_meas − ξ*`` and of
each term, and each term's share of the variance of ``ξ_meas − ξ*``,
``cov(term, ξ_meas − ξ*) / var(ξ_meas − ξ*)``: the shares sum to 1, and a negative share is a term
that cancels part of the others (the paper's normal force taking up a fingertip force error).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "TERMS",
    "SUBSETS",
    "QUASI_STATIC_ACC_M_S2",
    "FILTER_ORDER",
    "TOP_FRACTION",
    "COLUMNS",
    "REQUIRED_COLUMNS",
    "terms",
    "control_period",
    "lowpass",
    "com_acceleration",
    "quasi_static",
    "subset_stats",
    "table",
    "describe",
]

TERMS = ("fingertips", "paper", "inertia", "other_contacts", "residual")
"""The parts of ``ξ_meas − ξ*``, in the order of the module docstring."""

SUBSETS = ("rich_active", "quasi_static", "filtered")

QUASI_STATIC_ACC_M_S2 = 0.5
"""m/s²: a step is quasi-static when the pen's COM acceleration is at most this. For the 20 g
pen that is an inertial force of at most 10 mN, about a sixth of a typical ``ξ*`` (60–80 mN on
the RICH-active steps), so eq. (6)'s statics should hold there if inertia were the cause."""

FILTER_ORDER = 2
"""Order of the Butterworth low-pass of the ``filtered`` subset (filtfilt: zero phase, the gain
of a 4th-order filter, -6 dB at the cutoff ``wrench.pos_hz``)."""

TOP_FRACTION = 0.1
"""The share of ``Σ (ξ_meas − ξ*)²`` carried by this fraction of a subset's steps (those with the
largest ``|ξ_meas − ξ*|``) measures how concentrated the mismatch is in time: 0.1 for a mismatch
spread evenly, near 1 for a few transients (a grip settling, a pen-down impact)."""

COLUMNS = (
    "path", "mode", "subset", "steps", "fraction", "corr", "mean_xi_star_N", "std_xi_star_N", "mean_xi_meas_N",
    "rms_diff_N", "top_steps_share",
    *(f"share_{t}" for t in TERMS), *(f"rms_{t}_N" for t in TERMS), "cutoff_hz", "quasi_static_acc_m_s2",
)
"""Columns of ``results/claims/xi_decomposition.csv`` (docs/data.md)."""

_XYZ = ("x", "y", "z")
REQUIRED_COLUMNS = (
    "t", "xi_pred", "xi_meas", *(f"xo_{a}" for a in _XYZ), *(f"wd{k}" for k in range(3)),
    *(f"f{i}{a}" for i in (1, 2, 3) for a in _XYZ), *(f"fm{i}{a}" for i in (1, 2, 3) for a in _XYZ),
    *(f"com_{a}" for a in _XYZ),
    *(f"{p}_{a}" for p in ("paper_model", "paper", "other", "inertial") for a in _XYZ),
)
"""The CSV columns :func:`terms` reads (the simulate stage's, ``docs/data.md``)."""


def _vec(df, prefix: str) -> np.ndarray:
    return df[[f"{prefix}{a}" for a in _XYZ]].to_numpy(float)


def _sum_fingers(df, prefix: str) -> np.ndarray:
    return sum(_vec(df, f"{prefix}{i}") for i in (1, 2, 3))


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def terms(df) -> dict[str, np.ndarray]:
    """Per row of a simulation CSV table (pandas): ``xi_star`` (``xi_pred``), ``xi_meas``, ``diff`` =
    ``xi_meas − xi_star``, ``active`` (``x_oᵀ F_d > 0``) and the :data:`TERMS` (N), which sum to
    ``diff`` exactly (the residual is defined by Newton's law, see the module docstring). Object
    mode logs no measured fingertip forces (``fm`` is NaN): its LP forces act as they are, and the
    fingertip term is 0."""
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(f"the table lacks the column(s) {', '.join(missing)} (rerun the simulate stage)")
    xo = _vec(df, "xo_")
    F_d = df[["wd0", "wd1", "wd2"]].to_numpy(float)
    f = _sum_fingers(df, "f")
    fm = _sum_fingers(df, "fm")
    if np.isnan(fm).all():
        fm = f
    f_e, F_paper = _vec(df, "paper_model_"), _vec(df, "paper_")
    F_other, inertial = _vec(df, "other_"), _vec(df, "inertial_")
    xi_star, xi_meas = df["xi_pred"].to_numpy(float), df["xi_meas"].to_numpy(float)
    out = {
        "xi_star": xi_star, "xi_meas": xi_meas, "diff": xi_meas - xi_star, "active": _dot(xo, F_d) > 0,
        "fingertips": _dot(xo, fm - f),
        "paper": _dot(xo, F_paper - f_e),
        "inertia": _dot(xo, F_d + f_e - inertial),
        "other_contacts": _dot(xo, F_other),
    }
    out["residual"] = out["diff"] - sum(out[t] for t in TERMS[:-1])
    return out


def control_period(df) -> float:
    """The rows' time step [s]; ``ValueError`` unless uniform (to 1e-9 s)."""
    t = df["t"].to_numpy(float)
    if len(t) < 2:
        raise ValueError("fewer than two rows")
    d = np.diff(t)
    dt = float(np.median(d))
    if not (dt > 0 and np.abs(d - dt).max() <= 1e-9):
        raise ValueError("the rows are not on a uniform time grid")
    return dt


def lowpass(x: np.ndarray, cutoff_hz: float, dt: float) -> np.ndarray:
    """``x`` (along axis 0) through the zero-phase Butterworth low-pass of :data:`FILTER_ORDER`
    at ``cutoff_hz`` (``scipy.signal.filtfilt`` with its default padding)."""
    from scipy.signal import butter, filtfilt

    nyquist = 0.5 / dt
    if not 0 < cutoff_hz < nyquist:
        raise ValueError(f"cutoff {cutoff_hz:g} Hz is not inside (0, {nyquist:g}) Hz")
    b, a = butter(FILTER_ORDER, cutoff_hz, fs=1.0 / dt)
    return filtfilt(b, a, np.asarray(x, float), axis=0)


def com_acceleration(df, dt: float) -> np.ndarray:
    """The pen's COM acceleration (N, 3) [m/s²] from the logged ``com_*`` by central second
    differences; NaN on the first and last rows."""
    com = _vec(df, "com_")
    a = np.full_like(com, np.nan)
    a[1:-1] = (com[2:] - 2.0 * com[1:-1] + com[:-2]) / dt**2
    return a


def quasi_static(df, dt: float) -> np.ndarray:
    """Rows whose COM acceleration is at most :data:`QUASI_STATIC_ACC_M_S2` (bool)."""
    an = np.linalg.norm(com_acceleration(df, dt), axis=1)
    return np.isfinite(an) & (an <= QUASI_STATIC_ACC_M_S2)


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) < 3 or np.std(a) == 0 or np.std(b) == 0:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def _top_share(d: np.ndarray) -> float:
    """The share of ``Σ d²`` of the ``TOP_FRACTION`` of the entries with the largest ``|d|``."""
    sq = np.sort(np.asarray(d, float) ** 2)[::-1]
    if not len(sq) or sq.sum() == 0:
        return float("nan")
    k = max(1, int(math.ceil(TOP_FRACTION * len(sq))))
    return float(sq[:k].sum() / sq.sum())


def subset_stats(parts: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, Any]:
    """The statistics of one subset (``mask``) of :func:`terms`' rows (the ``COLUMNS`` after
    ``subset``, without ``cutoff_hz`` and ``quasi_static_acc_m_s2``)."""
    m = np.asarray(mask, bool)
    n = int(m.sum())
    nan = float("nan")
    xs, xm, d = parts["xi_star"][m], parts["xi_meas"][m], parts["diff"][m]
    var = float(np.var(d)) if n else nan
    out: dict[str, Any] = {
        "steps": n, "fraction": n / len(m) if len(m) else nan, "corr": _corr(xm, xs),
        "mean_xi_star_N": float(np.mean(xs)) if n else nan, "std_xi_star_N": float(np.std(xs)) if n else nan,
        "mean_xi_meas_N": float(np.mean(xm)) if n else nan,
        "rms_diff_N": float(np.sqrt(np.mean(d**2))) if n else nan, "top_steps_share": _top_share(d),
    }
    for t in TERMS:
        v = parts[t][m]
        out[f"share_{t}"] = float(np.mean((v - v.mean()) * (d - d.mean())) / var) if n and var > 0 else nan
        out[f"rms_{t}_N"] = float(np.sqrt(np.mean(v**2))) if n else nan
    return out


def table(df, *, path: str, mode: str, cutoff_hz: float) -> list[dict[str, Any]]:
    """One row per :data:`SUBSETS` for one run's CSV table (``COLUMNS``). Without a bandwidth to
    filter to (``cutoff_hz`` 0: the object-level feedback off) the ``filtered`` row has no steps."""
    dt = control_period(df)
    parts = terms(df)
    act = parts["active"]
    if 0 < cutoff_hz < 0.5 / dt:
        filt = {k: lowpass(v, cutoff_hz, dt) for k, v in parts.items() if k != "active"}
        filt_mask = act
    else:
        filt, filt_mask = parts, np.zeros_like(act)
    masks = {"rich_active": (parts, act), "quasi_static": (parts, act & quasi_static(df, dt)),
             "filtered": (filt, filt_mask)}
    rows = []
    for s in SUBSETS:
        p, m = masks[s]
        rows.append({"path": path, "mode": mode, "subset": s, **subset_stats(p, m), "cutoff_hz": float(cutoff_hz),
                     "quasi_static_acc_m_s2": QUASI_STATIC_ACC_M_S2})
    return rows


def describe(rows, mode: str = "hand") -> str:
    """One sentence per run of ``mode`` (rows of :func:`table`, as dicts or a DataFrame's records):
    the correlations and the variance shares of the RICH-active subset, for the claims text."""
    by: dict[str, dict[str, dict]] = {}
    for r in rows:
        if r["mode"] == mode:
            by.setdefault(r["path"], {})[r["subset"]] = r
    out = []
    for path, s in sorted(by.items()):
        a, q, f = s.get("rich_active", {}), s.get("quasi_static", {}), s.get("filtered", {})

        def pct(r, t):
            v = r.get(f"share_{t}", float("nan"))
            return "n/a" if not math.isfinite(v) else _signed_pct(v)

        out.append(
            f"{path} {mode}: corr {_f(a.get('corr'))}, quasi-static {_f(q.get('corr'))} "
            f"({_pct_of(q.get('steps'), a.get('steps'))} of the steps), filtered to {_f(f.get('cutoff_hz'), 0)} Hz "
            f"{_f(f.get('corr'))} (xi* varies by {_mn(a.get('std_xi_star_N'))} mN RMS); xi_meas - xi* RMS "
            f"{_mn(a.get('rms_diff_N'))} mN, {100 * a.get('top_steps_share', float('nan')):.0f} % of its square on "
            f"{100 * TOP_FRACTION:.0f} % of the steps; shares of its variance: "
            + ", ".join(f"{t.replace('_', ' ')} {pct(a, t)}" for t in TERMS))
    return "; ".join(out)


def _signed_pct(v: float) -> str:
    """``v`` (a fraction) as a signed whole percentage; a share that rounds to 0 is "0 %", never
    "+0 %" or "-0 %" (the residual's share is rounding noise of either sign)."""
    r = round(100 * v)
    return "0 %" if r == 0 else f"{r:+d} %"


def _pct_of(k, n) -> str:
    return f"{100 * k / n:.0f} %" if k is not None and n else "n/a"


def _mn(x) -> str:
    return "n/a" if x is None or not math.isfinite(float(x)) else f"{1e3 * float(x):.0f}"


def _f(x, nd: int = 2) -> str:
    return "n/a" if x is None or not math.isfinite(float(x)) else f"{float(x):.{nd}f}"
