"""Strokes: the polylines of a path in paper millimetres (triangle, Hershey text, SVG).

`strokes_for(spec, base_dir)` -> list of ``(k, 2)`` float arrays, x to the right, y up,
centred on the origin: the Hershey single-stroke fonts through vpype, SVG files through
``vpype.read_svg``; then consecutive points closer than `DEDUP_MM` are merged and strokes
whose ends touch (within `MERGE_TOL_MM`) are joined (the package docstring has the details).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from rich_ocp.paths.spec import PathError, PathSpec, svg_file

SVG_QUANTIZATION_MM = 0.1
"""Maximum chord length [mm] used to approximate SVG curves, after scaling."""
MERGE_TOL_MM = 1e-3
"""Stroke ends closer than this [mm] are joined."""
DEDUP_MM = 1e-2
"""Consecutive points of a stroke closer than this [mm] are merged."""
LOGO_TEXT = "RI"


# --------------------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------------------
def _lc_to_arrays(lc) -> list[np.ndarray]:
    return [np.column_stack([line.real, line.imag]).astype(float) for line in lc]


def _text_strokes(text: str, font: str, height_mm: float) -> list[np.ndarray]:
    import vpype

    cap = vpype.text_line("H", font, size=1.0).bounds()
    cap_h = cap[3] - cap[1]
    scale = height_mm / cap_h
    strokes = _lc_to_arrays(vpype.text_line(text, font, size=scale))
    # vpype (like SVG) has y pointing down: flip it.
    return [s * np.array([1.0, -1.0]) for s in strokes]


WRAP_WIDTH_FRACTION = 0.98
"""A wrapped line is at most this fraction of the writing area's width (the smoothed corners
may reach a little beyond the strokes' extent)."""


def _line_width(text: str, font: str, scale: float) -> float:
    import vpype

    b = vpype.text_line(text, font, size=scale).bounds()
    return 0.0 if b is None else float(b[2] - b[0])


def wrap_lines(spec: PathSpec, area_mm) -> list[str]:
    """``spec.text`` laid out in lines (greedy, words kept whole, on spaces) no wider than the
    writing area (``2 · area_mm[0]``, :data:`WRAP_WIDTH_FRACTION` of it) at ``spec.height_mm``;
    a clear error when a word is wider than the area or the lines are taller than it."""
    import vpype

    cap = vpype.text_line("H", spec.font, size=1.0).bounds()
    scale = spec.height_mm / (cap[3] - cap[1])
    width = 2.0 * float(area_mm[0]) * WRAP_WIDTH_FRACTION
    height = 2.0 * float(area_mm[1])
    lines: list[str] = []
    for word in spec.text.split():
        w = _line_width(word, spec.font, scale)
        if w > width:
            raise PathError(
                f"path {spec.name!r}: the word {word!r} is {w:.3g} mm wide at height_mm {spec.height_mm:g}, wider "
                f"than the writing area ({width:.3g} mm of writing.area_mm {2 * area_mm[0]:g} mm): make height_mm "
                f"smaller (at most {spec.height_mm * width / w:.3g} mm) or writing.area_mm larger")
        if lines and _line_width(lines[-1] + " " + word, spec.font, scale) <= width:
            lines[-1] += " " + word
        else:
            lines.append(word)
    need = spec.height_mm * (1.0 + spec.line_spacing * (len(lines) - 1))
    if need > height:
        fit_h = height / (1.0 + spec.line_spacing * (len(lines) - 1))
        raise PathError(
            f"path {spec.name!r}: the text needs {len(lines)} lines, {need:.3g} mm tall at height_mm "
            f"{spec.height_mm:g} and line_spacing {spec.line_spacing:g}, taller than the writing area "
            f"({height:g} mm): make height_mm smaller (about {fit_h:.2g} mm or less), shorten the text, or make "
            f"writing.area_mm larger")
    return lines


def _wrapped_strokes(spec: PathSpec, area_mm) -> list[np.ndarray]:
    """The lines of :func:`wrap_lines`, each left-aligned, baselines ``line_spacing · height_mm`` apart."""
    out: list[np.ndarray] = []
    for i, line in enumerate(wrap_lines(spec, area_mm)):
        dy = -i * spec.line_spacing * spec.height_mm
        ss = _text_strokes(line, spec.font, spec.height_mm)
        if not ss:
            continue
        x0 = min(float(s[:, 0].min()) for s in ss)
        out += [s + np.array([-x0, dy]) for s in ss]
    return out


def _svg_strokes(spec: PathSpec, base_dir) -> list[np.ndarray]:
    import vpype

    path = svg_file(spec, base_dir)
    try:
        lc, _, _ = vpype.read_svg(str(path), quantization=1.0, crop=False)
        b = lc.bounds()
        if b is None:
            return []
        width = b[2] - b[0]
        if not width > 0:
            raise PathError(f"path {spec.name!r}: SVG drawing has zero width, cannot scale it to width_mm")
        scale = spec.width_mm / width
        lc, _, _ = vpype.read_svg(str(path), quantization=0.9 * SVG_QUANTIZATION_MM / scale, crop=False)
        b = lc.bounds()  # the finely chopped curves may reach slightly further out
        scale = spec.width_mm / (b[2] - b[0])
    except PathError:
        raise
    except Exception as exc:  # malformed SVG: report it as the path's error, on one line
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise PathError(f"path {spec.name!r}: cannot read SVG file {path}: {msg}") from exc
    return [s * np.array([scale, -scale]) for s in _lc_to_arrays(lc)]


def _dedup(s: np.ndarray, tol: float) -> np.ndarray:
    """Drop every point closer than `tol` to the last point kept (the end point is kept in
    place of the last kept one).

    The decision for point i is ``np.linalg.norm(s[i] - s[last kept]) >= tol``. Where the
    previous point was kept and the consecutive distance is clear of `tol` (by far more than
    rounding), the point is kept without that call; runs of such points are skipped at once."""
    n = len(s)
    if n < 2:
        return s[[0]]
    gap = np.linalg.norm(np.diff(s, axis=0), axis=1)  # gap[i - 1]: from point i - 1 to i
    clear = gap >= tol * (1.0 + 1e-9)
    unclear = np.flatnonzero(~clear) + 1  # points whose decision needs the exact test
    keep = [np.array([0])]
    last = 0
    i = 1
    while i < n:
        if last == i - 1 and clear[i - 1]:
            j = int(unclear[np.searchsorted(unclear, i)]) if len(unclear) and unclear[-1] >= i else n
            keep.append(np.arange(i, j))  # kept, each one after a kept neighbour
            last, i = j - 1, j
            continue
        if np.linalg.norm(s[i] - s[last]) >= tol:
            keep.append(np.array([i]))
            last = i
        i += 1
    keep = np.concatenate(keep)
    if len(keep) > 1 and keep[-1] != n - 1:
        keep[-1] = n - 1  # keep the true end point
    return s[keep]


def _merge_touching(strokes: list[np.ndarray], tol: float) -> list[np.ndarray]:
    """Join strokes whose ends touch (within `tol`): each chain starts with the first stroke
    left; the first stroke left (in order) that touches one of its ends is attached (checked in
    the order: its start at the chain's end, its end at the chain's end, its end at the chain's
    start, its start at the chain's start), until none does.

    The strokes that could touch an end are found on a grid of cells 2·tol wide (a touching end
    lies in one of the 3 × 3 cells around it), so the cost grows with the number of strokes,
    not with its square; a chain is kept as its parts and concatenated once."""
    close = lambda a, b: float(np.linalg.norm(a - b)) <= tol  # noqa: E731
    cell = 2.0 * tol
    grid: dict[tuple[int, int], set[int]] = {}

    def key(p):
        return int(math.floor(p[0] / cell)), int(math.floor(p[1] / cell))

    for i, s in enumerate(strokes):
        for p in (s[0], s[-1]):
            grid.setdefault(key(p), set()).add(i)

    def near(p):
        kx, ky = key(p)
        out = set()
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                out |= grid.get((kx + dx, ky + dy), set())
        return out

    def remove(i):
        for p in (strokes[i][0], strokes[i][-1]):
            grid[key(p)].discard(i)

    left = set(range(len(strokes)))
    order = iter(range(len(strokes)))
    out = []
    for first in order:
        if first not in left:
            continue
        left.discard(first)
        remove(first)
        parts = [strokes[first]]
        head, tail = strokes[first][0], strokes[first][-1]
        while True:
            for i in sorted(near(head) | near(tail)):
                s = strokes[i]
                if close(tail, s[0]):
                    parts.append(s[1:])
                elif close(tail, s[-1]):
                    parts.append(s[::-1][1:])
                elif close(head, s[-1]):
                    parts.insert(0, s[:-1])
                elif close(head, s[0]):
                    parts.insert(0, s[::-1][:-1])
                else:
                    continue
                left.discard(i)
                remove(i)
                head, tail = parts[0][0], parts[-1][-1]
                break
            else:
                break
        out.append(np.vstack(parts) if len(parts) > 1 else parts[0])
    return out


def _clean(strokes: list[np.ndarray]) -> list[np.ndarray]:
    strokes = [_dedup(np.asarray(s, dtype=float), DEDUP_MM) for s in strokes if len(s) >= 1]
    strokes = [s for s in strokes if len(s) >= 2]
    strokes = _merge_touching(strokes, MERGE_TOL_MM)
    strokes = [_dedup(s, DEDUP_MM) for s in strokes]
    return [s for s in strokes if len(s) >= 2 and np.sum(np.linalg.norm(np.diff(s, axis=0), axis=1)) > 0]


def _centre_bbox(strokes: list[np.ndarray]) -> list[np.ndarray]:
    allp = np.vstack(strokes)
    c = 0.5 * (allp.min(axis=0) + allp.max(axis=0))
    return [s - c for s in strokes]


def strokes_for(spec: PathSpec, base_dir: str | Path | None = None, area_mm=None) -> list[np.ndarray]:
    """The path's strokes: polylines ``(k, 2)`` in paper mm, centred on the origin. ``area_mm``
    (the writing area's half-width and half-height) lays out a text with ``wrap: true``."""
    if spec.kind == "triangle":
        r = spec.side_mm / math.sqrt(3.0)
        ang = np.deg2rad([90.0, 210.0, 330.0, 90.0])
        tri = np.column_stack([r * np.cos(ang), r * np.sin(ang)])
        tri[-1] = tri[0]
        strokes = [tri]
    elif spec.kind == "text" and spec.wrap:
        if area_mm is None:
            raise PathError(f"path {spec.name!r}: wrap: true needs the writing area (writing.area_mm)")
        strokes = _wrapped_strokes(spec, area_mm)
    elif spec.kind in ("logo", "text"):
        txt = LOGO_TEXT if spec.kind == "logo" else spec.text
        strokes = _text_strokes(txt, spec.font, spec.height_mm)
    elif spec.kind == "svg":
        strokes = _svg_strokes(spec, base_dir)
    else:  # pragma: no cover - PathSpec validates the kind
        raise PathError(f"path {spec.name!r}: unknown kind {spec.kind!r}")
    strokes = _clean(strokes)
    if not strokes:
        raise PathError(f"path {spec.name!r}: nothing to draw (no stroke of non-zero length)")
    if spec.kind != "triangle":
        strokes = _centre_bbox(strokes)
    return strokes
