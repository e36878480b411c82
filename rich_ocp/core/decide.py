"""Accept/reject tests and choices decided away from rounding error (docs/conventions.md,
"Decisions and tolerances").

A comparison ``x >= threshold`` whose value ``x`` lands on the threshold *by construction*
(a regular joint grid and a pen registered through fixed points give many exactly symmetric
or exactly repeated configurations) is decided by the last bit of ``x``: by the order of a
floating-point sum, the BLAS kernel the CPU picks, or a perturbation of the inputs at
rounding level. Every such test in the workspace and grasp stages is therefore decided with
a stated band of width ``band`` around the threshold:

* a value **inside the band** is decided by a fixed rule, the band on the *accepting* side:
  ``x >= threshold`` is tested as ``x >= threshold - band`` (:func:`at_least`), ``x <
  threshold`` as ``x < threshold + band`` (:func:`below`). The edge of the decision moves
  to ``threshold ∓ band``, where no value lies by construction;
* a choice of the best of several values (largest clearance, smallest residual, largest
  ``Q_g``) takes the **first** of those within ``band`` of the best (:func:`first_near_max`,
  :func:`first_near_min`): values that tie up to rounding are ordered by their index, never
  by their last bits.

Each function also returns, or lets the caller count, how many values fell inside the band,
so that the stage reports it (``counts["in_band_*"]`` of the grasp summary, the
registration's ``decisions``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["at_least", "below", "first_near_max", "first_near_min", "floor_div"]


def at_least(x, threshold: float, band: float) -> tuple[np.ndarray, np.ndarray]:
    """``x >= threshold`` with the band on the accepting side.

    Returns ``(accept, in_band)``: ``accept = x >= threshold - band`` and ``in_band =
    |x - threshold| <= band`` (NaN is rejected and not in the band)."""
    x = np.asarray(x, dtype=float)
    with np.errstate(invalid="ignore"):
        return x >= threshold - band, np.abs(x - threshold) <= band


def below(x, threshold: float, band: float) -> tuple[np.ndarray, np.ndarray]:
    """``x < threshold`` with the band on the accepting side.

    Returns ``(accept, in_band)``: ``accept = x < threshold + band`` and ``in_band =
    |x - threshold| <= band`` (NaN is rejected and not in the band)."""
    x = np.asarray(x, dtype=float)
    with np.errstate(invalid="ignore"):
        return x < threshold + band, np.abs(x - threshold) <= band


def first_near_max(score, band: float, axis: int = -1) -> tuple[np.ndarray, np.ndarray]:
    """Index along ``axis`` of the first entry within ``band`` of the largest.

    ``score`` may hold ``-inf`` (not eligible); a slice without a finite entry gives index 0.
    Returns ``(index, tied)``: ``tied`` is True where more than one entry lies within the
    band of the largest (the choice was made by the index rule)."""
    s = np.moveaxis(np.asarray(score, dtype=float), axis, -1)
    s = np.where(np.isnan(s), -np.inf, s)
    top = s.max(axis=-1, keepdims=True)
    near = np.isfinite(s) & (s >= top - band)
    return np.argmax(near, axis=-1), near.sum(axis=-1) > 1


def first_near_min(score, band: float, axis: int = -1) -> tuple[np.ndarray, np.ndarray]:
    """Index along ``axis`` of the first entry within ``band`` of the smallest (see
    :func:`first_near_max`; ``+inf``/NaN are not eligible)."""
    s = -np.asarray(score, dtype=float)
    return first_near_max(np.where(np.isnan(s), -np.inf, s), band, axis)


def floor_div(x, cell: float, band: float) -> tuple[np.ndarray, np.ndarray]:
    """Integer cell index ``floor(x / cell)`` with points within ``band`` (a length) below a
    cell boundary assigned to the cell above it.

    Returns ``(index (int64), in_band)``; ``in_band`` is True where ``x`` lies within
    ``band`` of a cell boundary (on either side)."""
    u = np.asarray(x, dtype=float) / cell
    b = band / cell
    k = np.floor(u + b)
    return k.astype(np.int64), np.abs(u - np.round(u)) <= b
