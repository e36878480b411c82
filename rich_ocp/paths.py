"""Writing paths and their time parametrisation.

Data, from the config to the trajectory the controller tracks:

* `PathSpec` (one item of the config's ``paths:`` list) names a path and says what to draw:
  ``triangle`` (equilateral, ``side_mm``), ``logo`` (the letters "RI" in a Hershey
  single-stroke font, standing in for the Robotics Institute logo of the paper,
  ``height_mm``, ``font``), ``text`` (``text``, ``font``, ``height_mm``) or ``svg``
  (``file``, ``width_mm``). Every kind takes ``duration_s`` or ``speed_mm_s`` (not both).
  `parse_path_spec` / `parse_path_specs` build specs from plain dicts and fill in the
  per-kind defaults, raising `PathError` with a one-line message naming the path.
* `WritingConfig` (the config's ``writing:`` block): speed, acceleration and lift limits.
* `strokes_for(spec, base_dir)` -> list of ``(k, 2)`` float arrays, polylines in **paper
  millimetres** (x to the right, y up, centred on the origin):

  - triangle: centroid at the origin, one vertex straight up (+y), counter-clockwise, one
    closed stroke (last point = first point);
  - logo / text: ``height_mm`` is the **cap height** of the font (the height of its "H"),
    so letters of different fonts and texts of different content have comparable sizes;
    descenders and ascenders may extend beyond it. The bounding box of the text is centred
    on the origin. Only printable ASCII is accepted (the Hershey fonts have nothing else).
  - svg: read with ``vpype.read_svg`` (curves chopped into segments of at most
    `SVG_QUANTIZATION_MM` after scaling, no cropping), the SVG's downward y axis flipped
    to point up, scaled so that the bounding box of the stroke centre lines is
    ``width_mm`` wide (aspect ratio kept; stroke widths and fills are ignored), centred.

  Then consecutive points closer than `DEDUP_MM` are merged, strokes whose end points
  touch (within `MERGE_TOL_MM`) are joined into one (reversing one of them if needed) and
  strokes of zero length are dropped. An empty result is a `PathError`.
* `PaperFrame`: the paper in the world (palm) frame: origin [m] and orthonormal ``u``
  (paper x), ``v`` (paper y), ``n`` (normal towards the pen), ``u × v = n``.
* `plan(spec, writing, paper, dt, base_dir)` -> `PathPlan`: the time-parametrised tip
  trajectory at ``t = k·dt`` (world frame, SI units) plus pen-down flags and stroke ids,
  and `PathPlan.sample(t)` for any time.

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

Field metadata: every dataclass field carries ``metadata={"doc", "unit", "range"}`` where
``range`` is an interval string such as ``"(0, 200]"`` (round bracket = exclusive).
"""

from __future__ import annotations

import logging

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from rich_ocp.errors import UserError

__all__ = [
    "PathError",
    "KINDS",
    "PathSpec",
    "WritingConfig",
    "PaperFrame",
    "PathPlan",
    "parse_path_spec",
    "parse_path_specs",
    "strokes_for",
    "plan",
    "plot_plan",
    "font_names",
    "SVG_QUANTIZATION_MM",
    "MERGE_TOL_MM",
    "DEDUP_MM",
    "PASS_DS_MM",
    "COMMON_KEYS",
    "KIND_KEYS",
    "REQUIRED_KEYS",
    "NAME_RE",
]

SVG_QUANTIZATION_MM = 0.1
"""Maximum chord length [mm] used to approximate SVG curves, after scaling."""
MERGE_TOL_MM = 1e-3
"""Stroke ends closer than this [mm] are joined."""
DEDUP_MM = 1e-2
"""Consecutive points of a stroke closer than this [mm] are merged."""
PASS_DS_MM = 0.02
"""Arc-length step [mm] of the forward/backward speed pass."""
_CURVATURE_MARGIN = 0.9  # fraction of a_max given to the curvature bound before smoothing


class PathError(UserError, ValueError):
    """Invalid path specification or a path that cannot be planned (one-line message that
    names the path); a `UserError`, so the CLI prints it without a traceback."""


KINDS = ("triangle", "logo", "text", "svg")
log = logging.getLogger(__name__)
COMMON_KEYS = ("name", "kind", "duration_s", "speed_mm_s", "fit")
"""Keys every path entry may have."""
KIND_KEYS = {
    "triangle": ("side_mm",),
    "logo": ("height_mm", "font"),
    "text": ("text", "font", "height_mm"),
    "svg": ("file", "width_mm"),
}
"""The further keys of each kind."""
_DEFAULTS = {
    "triangle": {"side_mm": 20.0},
    "logo": {"height_mm": 15.0, "font": "futural"},
    "text": {"font": "futural", "height_mm": 8.0},
    "svg": {"width_mm": 20.0},
}
REQUIRED_KEYS = {"triangle": (), "logo": (), "text": ("text",), "svg": ("file",)}
"""The keys each kind must have."""
NAME_RE = re.compile(r"^[A-Za-z0-9_-]+$")
"""A valid path name."""
LOGO_TEXT = "RI"


def font_names() -> tuple[str, ...]:
    """The Hershey fonts vpype provides (``vpype.FONT_NAMES``)."""
    import vpype

    return tuple(vpype.FONT_NAMES)


def _meta(doc: str, unit: str = "", range: str | None = None, **extra) -> dict:  # noqa: A002
    d = {"doc": doc, "unit": unit}
    if range is not None:
        d["range"] = range
    d.update(extra)
    return d


# --------------------------------------------------------------------------------------
# Specs
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PathSpec:
    """One writing path. `parse_path_spec` fills the per-kind defaults; fields that do not
    belong to the kind are None."""

    name: str = field(metadata=_meta("identifier of the path: letters, digits, '_' and '-'"))
    kind: str = field(metadata=_meta("what to draw", choices=KINDS))
    side_mm: Optional[float] = field(
        default=None, metadata=_meta("triangle: side length", "mm", "(0, 1000]", kinds=("triangle",))
    )
    height_mm: Optional[float] = field(
        default=None,
        metadata=_meta("logo/text: cap height of the font (height of 'H')", "mm", "(0, 1000]",
                       kinds=("logo", "text")),
    )
    text: Optional[str] = field(
        default=None, metadata=_meta("text: the text to write (printable ASCII)", kinds=("text",))
    )
    font: Optional[str] = field(
        default=None, metadata=_meta("logo/text: vpype Hershey font name", kinds=("logo", "text"))
    )
    file: Optional[str] = field(
        default=None,
        metadata=_meta("svg: SVG file, relative to the config's base directory", kinds=("svg",)),
    )
    width_mm: Optional[float] = field(
        default=None,
        metadata=_meta("svg: width of the drawing's bounding box (aspect ratio kept)", "mm",
                       "(0, 1000]", kinds=("svg",)),
    )
    duration_s: Optional[float] = field(
        default=None,
        metadata=_meta("total duration of the plan, stretched uniformly in time (not with "
                       "speed_mm_s)", "s", "(0, 3600]"),
    )
    speed_mm_s: Optional[float] = field(
        default=None,
        metadata=_meta("writing speed cap, at most writing.max_speed_mm_s (not with "
                       "duration_s)", "mm/s", "(0, 1000]"),
    )
    fit: Optional[bool] = field(
        default=None,
        metadata=_meta("scale the path down uniformly (about the paper origin) until it fits the writing "
                       "area writing.area_mm, and log the factor; false or omitted: a path that does not fit is an error"),
    )

    def __post_init__(self) -> None:
        name = self.name
        if not isinstance(name, str) or not NAME_RE.match(name):
            raise PathError(
                f"path {name!r}: invalid name (use letters, digits, '_' and '-' only)"
            )
        if self.kind not in KINDS:
            raise PathError(
                f"path {name!r}: unknown kind {self.kind!r}; allowed kinds: {', '.join(KINDS)}"
            )
        allowed = set(COMMON_KEYS) | set(KIND_KEYS[self.kind])
        for key in ("side_mm", "height_mm", "text", "font", "file", "width_mm"):
            val = getattr(self, key)
            if key not in allowed and val is not None:
                raise PathError(
                    f"path {name!r}: key {key!r} does not apply to kind {self.kind!r}; "
                    f"allowed keys: {', '.join(sorted(allowed))}"
                )
            if key in allowed and key != "file" and key != "text" and val is None:
                raise PathError(f"path {name!r}: missing {key!r} for kind {self.kind!r}")
        for key in REQUIRED_KEYS[self.kind]:
            if getattr(self, key) is None:
                raise PathError(f"path {name!r}: missing required key {key!r} for kind {self.kind!r}")
        for key in ("side_mm", "height_mm", "width_mm", "duration_s", "speed_mm_s"):
            val = getattr(self, key)
            if val is None:
                continue
            if isinstance(val, bool) or not isinstance(val, (int, float)):
                raise PathError(f"path {name!r}: {key} must be a number, got {val!r}")
            if not math.isfinite(val) or val <= 0:
                raise PathError(f"path {name!r}: {key} must be a positive finite number, got {val!r}")
            if not isinstance(val, float):
                object.__setattr__(self, key, float(val))
        if self.duration_s is not None and self.speed_mm_s is not None:
            raise PathError(f"path {name!r}: give duration_s or speed_mm_s, not both")
        if self.font is not None:
            fonts = font_names()
            if self.font not in fonts:
                raise PathError(
                    f"path {name!r}: unknown font {self.font!r}; available fonts: {', '.join(fonts)}"
                )
        if self.text is not None:
            if not isinstance(self.text, str) or not self.text.strip():
                raise PathError(f"path {name!r}: text must be a non-empty string")
            bad = sorted({c for c in self.text if not (32 <= ord(c) < 127)})
            if bad:
                raise PathError(
                    f"path {name!r}: text has characters the Hershey fonts cannot draw: "
                    f"{''.join(bad)!r} (printable ASCII only)"
                )
        if self.file is not None and (not isinstance(self.file, str) or not self.file):
            raise PathError(f"path {name!r}: file must be a non-empty string")
        if self.fit is not None and not isinstance(self.fit, bool):
            raise PathError(f"path {name!r}: fit must be true or false, got {self.fit!r}")


def parse_path_spec(d: dict, base_dir: str | Path | None = None) -> PathSpec:
    """Build a `PathSpec` from a plain dict, filling the per-kind defaults.

    With `base_dir`, an svg path's file is also checked to exist (relative to it).
    """
    if not isinstance(d, dict):
        raise PathError(f"path: expected a mapping with keys name, kind, ..., got {d!r}")
    name = d.get("name")
    if name is None:
        raise PathError(f"path {d!r}: missing key 'name'")
    label = repr(name)
    kind = d.get("kind")
    if kind is None:
        raise PathError(f"path {label}: missing key 'kind'; allowed kinds: {', '.join(KINDS)}")
    if kind not in KINDS:
        raise PathError(f"path {label}: unknown kind {kind!r}; allowed kinds: {', '.join(KINDS)}")
    allowed = COMMON_KEYS + KIND_KEYS[kind]
    for key in d:
        if key not in allowed:
            raise PathError(
                f"path {label}: unknown key {key!r} for kind {kind!r}; "
                f"allowed keys: {', '.join(sorted(allowed))}"
            )
    values = dict(_DEFAULTS[kind])
    values.update({k: v for k, v in d.items() if v is not None})
    spec = PathSpec(**values)
    if spec.kind == "svg" and base_dir is not None:
        _svg_file(spec, base_dir)
    return spec


def parse_path_specs(items, base_dir: str | Path | None = None) -> tuple[PathSpec, ...]:
    """Parse a list of path dicts; names must be distinct."""
    if isinstance(items, (str, bytes, dict)) or not hasattr(items, "__iter__"):
        raise PathError(f"paths: expected a list of path mappings, got {items!r}")
    specs = tuple(parse_path_spec(d, base_dir) for d in items)
    seen: set[str] = set()
    for s in specs:
        if s.name in seen:
            raise PathError(f"path {s.name!r}: duplicate name (path names must be distinct)")
        seen.add(s.name)
    return specs


@dataclass(frozen=True)
class WritingConfig:
    """Shared timing parameters of all writing paths (config block ``writing:``)."""

    max_speed_mm_s: float = field(
        default=20.0, metadata=_meta("maximum tip speed while writing", "mm/s", "(0, 1000]")
    )
    max_acc_mm_s2: float = field(
        default=200.0,
        metadata=_meta("maximum tangential and normal (centripetal) tip acceleration", "mm/s^2",
                       "(0, 100000]"),
    )
    lift_mm: float = field(
        default=3.0, metadata=_meta("pen lift along the paper normal between strokes", "mm", "(0, 100]")
    )
    corner_deg: float = field(
        default=30.0,
        metadata=_meta("direction changes sharper than this inside a stroke are stop points",
                       "deg", "(0, 180)"),
    )
    travel_speed_mm_s: float = field(
        default=20.0, metadata=_meta("maximum tip speed of pen-up moves", "mm/s", "(0, 1000]")
    )
    dwell_s: float = field(
        default=0.2, metadata=_meta("rest, pen down, at the start and at the end", "s", "[0, 60]")
    )
    area_mm: tuple[float, float] = field(
        default=(15.0, 15.0),
        metadata=_meta("half-width and half-height of the reachable writing area around the "
                       "paper origin", "mm", "(0, 1000]", length=2),
    )
    smooth_s: float = field(
        default=0.025,
        metadata=_meta("half-width of the triangular time kernel that smooths the speed "
                       "profile (acceleration C1, jerk ≈ a_max/smooth_s)", "s", "(0, 1]"),
    )

    def __post_init__(self) -> None:
        def check(key, lo, hi, lo_open=True, hi_open=False):
            val = getattr(self, key)
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
                raise PathError(f"writing.{key}: must be a finite number, got {val!r}")
            ok = (val > lo if lo_open else val >= lo) and (val < hi if hi_open else val <= hi)
            if not ok:
                interval = f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
                raise PathError(f"writing.{key}: {val!r} is outside {interval}")
            object.__setattr__(self, key, float(val))

        check("max_speed_mm_s", 0, 1000)
        check("max_acc_mm_s2", 0, 100000)
        check("lift_mm", 0, 100)
        check("corner_deg", 0, 180, hi_open=True)
        check("travel_speed_mm_s", 0, 1000)
        check("dwell_s", 0, 60, lo_open=False)
        check("smooth_s", 0, 1)
        area = self.area_mm
        try:
            area = tuple(float(a) for a in area)
        except (TypeError, ValueError):
            raise PathError(f"writing.area_mm: expected [half_width, half_height] in mm, got {area!r}") from None
        if len(area) != 2 or not all(math.isfinite(a) and 0 < a <= 1000 for a in area):
            raise PathError(
                f"writing.area_mm: expected two numbers in (0, 1000] (half-width, half-height), "
                f"got {self.area_mm!r}"
            )
        object.__setattr__(self, "area_mm", area)


# --------------------------------------------------------------------------------------
# Paper frame
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PaperFrame:
    """The paper in the world frame: ``origin`` [m], paper axes ``u`` (x), ``v`` (y) and the
    normal ``n`` pointing towards the pen; orthonormal and right-handed (``u × v = n``)."""

    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    n: np.ndarray

    def __post_init__(self) -> None:
        for key in ("origin", "u", "v", "n"):
            arr = np.asarray(getattr(self, key), dtype=float).reshape(-1)
            if arr.shape != (3,) or not np.all(np.isfinite(arr)):
                raise PathError(f"paper frame: {key} must be a finite 3-vector, got {getattr(self, key)!r}")
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
        R = self.rotation
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-9):
            raise PathError("paper frame: u, v, n must be orthonormal")
        if not np.allclose(np.cross(self.u, self.v), self.n, atol=1e-9):
            raise PathError("paper frame: u, v, n must be right-handed (u × v = n)")

    @classmethod
    def from_normal(cls, origin, n, up_hint) -> "PaperFrame":
        """``u`` = ``up_hint`` projected onto the paper plane (normalised), ``v = n × u``."""
        n = np.asarray(n, dtype=float).reshape(-1)
        h = np.asarray(up_hint, dtype=float).reshape(-1)
        if n.shape != (3,) or h.shape != (3,):
            raise PathError("paper frame: n and up_hint must be 3-vectors")
        nn = np.linalg.norm(n)
        if not nn > 1e-12:
            raise PathError("paper frame: the normal n must be non-zero")
        n = n / nn
        u = h - (h @ n) * n
        nu = np.linalg.norm(u)
        if not nu > 1e-9 * max(1.0, np.linalg.norm(h)):
            raise PathError("paper frame: up_hint must not be parallel to the normal n")
        u = u / nu
        return cls(origin=np.asarray(origin, dtype=float), u=u, v=np.cross(n, u), n=n)

    @property
    def rotation(self) -> np.ndarray:
        """3×3 matrix with columns u, v, n (paper -> world)."""
        return np.column_stack([self.u, self.v, self.n])

    def to_world(self, xy_mm, height_mm=0.0) -> np.ndarray:
        """Paper coordinates [mm] (``(..., 2)``; optional height along n [mm]) -> world [m]."""
        xy = np.asarray(xy_mm, dtype=float)
        h = np.broadcast_to(np.asarray(height_mm, dtype=float), xy.shape[:-1])
        local = np.concatenate([xy, h[..., None]], axis=-1) * 1e-3
        return self.origin + local @ self.rotation.T

    def vec_to_world(self, vec_mm) -> np.ndarray:
        """A paper-frame vector (x, y, height) in mm/... -> world vector in m/..."""
        return np.asarray(vec_mm, dtype=float) @ self.rotation.T * 1e-3


# --------------------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------------------
def _svg_file(spec: PathSpec, base_dir) -> Path:
    p = Path(spec.file)
    if not p.is_absolute():
        p = Path(base_dir if base_dir is not None else ".") / p
    if not p.is_file():
        raise PathError(f"path {spec.name!r}: SVG file not found: {p}")
    return p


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


def _svg_strokes(spec: PathSpec, base_dir) -> list[np.ndarray]:
    import vpype

    path = _svg_file(spec, base_dir)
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
    keep = [0]
    for i in range(1, len(s)):
        if np.linalg.norm(s[i] - s[keep[-1]]) >= tol:
            keep.append(i)
    if len(keep) > 1 and keep[-1] != len(s) - 1:
        keep[-1] = len(s) - 1  # keep the true end point
    return s[keep]


def _merge_touching(strokes: list[np.ndarray], tol: float) -> list[np.ndarray]:
    remaining = list(strokes)
    out = []
    close = lambda a, b: float(np.linalg.norm(a - b)) <= tol  # noqa: E731
    while remaining:
        chain = remaining.pop(0)
        changed = True
        while changed:
            changed = False
            for i, s in enumerate(remaining):
                if close(chain[-1], s[0]):
                    chain = np.vstack([chain, s[1:]])
                elif close(chain[-1], s[-1]):
                    chain = np.vstack([chain, s[::-1][1:]])
                elif close(chain[0], s[-1]):
                    chain = np.vstack([s[:-1], chain])
                elif close(chain[0], s[0]):
                    chain = np.vstack([s[::-1][:-1], chain])
                else:
                    continue
                remaining.pop(i)
                changed = True
                break
        out.append(chain)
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


def strokes_for(spec: PathSpec, base_dir: str | Path | None = None) -> list[np.ndarray]:
    """The path's strokes: polylines ``(k, 2)`` in paper mm, centred on the origin."""
    if spec.kind == "triangle":
        r = spec.side_mm / math.sqrt(3.0)
        ang = np.deg2rad([90.0, 210.0, 330.0, 90.0])
        tri = np.column_stack([r * np.cos(ang), r * np.sin(ang)])
        tri[-1] = tri[0]
        strokes = [tri]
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


# --------------------------------------------------------------------------------------
# Smooth curves between stop points
# --------------------------------------------------------------------------------------
def _stop_indices(s: np.ndarray, corner_deg: float) -> list[int]:
    d = np.diff(s, axis=0)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    cosang = np.clip(np.sum(d[:-1] * d[1:], axis=1), -1.0, 1.0)
    corners = np.nonzero(cosang < math.cos(math.radians(corner_deg)))[0] + 1
    return [0, *corners.tolist(), len(s) - 1]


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


class _Curve:
    """A C2 planar curve Q(s), s ≈ arc length in [0, L] (cubic spline in s)."""

    def __init__(self, pts: np.ndarray):
        from scipy.interpolate import CubicSpline  # lazy: config.py imports this module

        pts = _densify(pts)
        chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        if len(pts) == 2:
            self.L = float(chord[-1])
            self.spline = CubicSpline([0.0, self.L], pts, bc_type="natural")  # a straight line
            return
        P = CubicSpline(chord, pts, bc_type="not-a-knot")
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
        self.spline = CubicSpline(s_grid, knots, bc_type="not-a-knot")

    def eval(self, s):
        return self.spline(s), self.spline(s, 1), self.spline(s, 2)

    def curvature(self, s):
        d1, d2 = self.spline(s, 1), self.spline(s, 2)
        cross = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
        return np.abs(cross) / np.maximum(np.linalg.norm(d1, axis=-1), 1e-12) ** 3


# --------------------------------------------------------------------------------------
# 1-D rest-to-rest profile along [0, L]
# --------------------------------------------------------------------------------------
class _Profile:
    """Rest-to-rest motion S(τ) from 0 to L, τ in [0, duration]: forward/backward pass on
    v², triangular time smoothing, optional uniform slow-down `lam`."""

    def __init__(self, L: float, v_lim_fn, v_cap: float, a_max: float, b: float):
        self.L = L
        self.b = b
        m = max(4, int(math.ceil(L / PASS_DS_MM)))
        s = np.linspace(0.0, L, m + 1)
        ds = L / m
        vl = np.full(m + 1, v_cap) if v_lim_fn is None else np.minimum(v_cap, v_lim_fn(s))
        w = vl**2
        w[0] = w[-1] = 0.0
        two_a_ds = 2.0 * a_max * ds
        for j in range(m):  # forward: accelerate at most a_max
            w[j + 1] = min(w[j + 1], w[j] + two_a_ds)
        for j in range(m, 0, -1):  # backward: decelerate at most a_max
            w[j - 1] = min(w[j - 1], w[j] + two_a_ds)
        v = np.sqrt(w)
        dts = 2.0 * ds / (v[:-1] + v[1:])
        acc = (v[1:] - v[:-1]) / dts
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
        self.lam = 1.0

    @property
    def duration(self) -> float:
        return self.lam * (self.T0 + 2.0 * self.b)

    def eval(self, tau):
        """S, dS/dτ, d²S/dτ² at local times tau (array) in [0, duration]."""
        tau = np.asarray(tau, dtype=float)
        b = self.b
        x = np.clip(tau / self.lam, 0.0, self.T0 + 2.0 * b) - b  # time of s0
        xp, xm = x + b, x - b
        S = (self.I2(xp) - 2.0 * self.I2(x) + self.I2(xm)) / b**2
        V = (self.I1(xp) - 2.0 * self.I1(x) + self.I1(xm)) / b**2
        A = (self.s0(xp) - 2.0 * self.s0(x) + self.s0(xm)) / b**2
        S = np.clip(S, 0.0, self.L)
        before, after = x <= -b, x >= self.T0 + b
        S = np.where(before, 0.0, np.where(after, self.L, S))
        V = np.where(before | after, 0.0, V)
        A = np.where(before | after, 0.0, A)
        return S, V / self.lam, A / self.lam**2

    def check_grid(self, v_cap: float) -> np.ndarray:
        # steps of at most b/10 in time and 0.01 mm along the curve
        h = min(self.b / 10.0, 0.01 / v_cap)
        n = max(400, int(math.ceil((self.T0 + 2 * self.b) / h)))
        return np.linspace(0.0, self.duration, n + 1)


# --------------------------------------------------------------------------------------
# Plan pieces (paper frame: x, y, height in mm)
# --------------------------------------------------------------------------------------
class _Hold:
    pen = True

    def __init__(self, p: np.ndarray, duration: float, stroke: int):
        self.p, self.duration, self.stroke = p, duration, stroke

    def eval(self, tau):
        n = len(tau)
        z = np.zeros((n, 3))
        return np.tile(self.p, (n, 1)), z, z.copy()


class _CurvePiece:
    def __init__(self, curve: _Curve, profile: _Profile, stroke: int):
        self.curve, self.profile, self.stroke = curve, profile, stroke

    @property
    def duration(self):
        return self.profile.duration

    def eval(self, tau):
        S, V, A = self.profile.eval(tau)
        q, d1, d2 = self.curve.eval(S)
        p = np.column_stack([q, np.zeros(len(S))])
        vel = np.column_stack([d1 * V[:, None], np.zeros(len(S))])
        acc = np.column_stack([d2 * (V**2)[:, None] + d1 * A[:, None], np.zeros(len(S))])
        return p, vel, acc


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

    def eval(self, tau):
        S, V, A = self.profile.eval(tau)
        p = self.p0 + S[:, None] * self.dir
        # exact end points (S is clipped to [0, L]): pen exactly on the paper at the ends
        p = np.where((S >= self.profile.L)[:, None], self.p1, p)
        return p, V[:, None] * self.dir, A[:, None] * self.dir


def _v_lim_curvature(curve: _Curve, a_max: float):
    def f(s):
        k = curve.curvature(s)
        with np.errstate(divide="ignore"):
            return np.where(k > 1e-12, np.sqrt(_CURVATURE_MARGIN * a_max / np.maximum(k, 1e-300)), np.inf)

    return f


def _fit_curve_profile(curve: _Curve, v_cap: float, a_max: float, b: float) -> _Profile:
    prof = _Profile(curve.L, _v_lim_curvature(curve, a_max), v_cap, a_max, b)
    # the smoothed motion is checked against the true limits; slow it down uniformly if needed
    tau = prof.check_grid(v_cap)
    S, V, A = prof.eval(tau)
    _, d1, d2 = curve.eval(S)
    speed = np.linalg.norm(d1, axis=1) * V
    a_vec = d2 * (V**2)[:, None] + d1 * A[:, None]
    t_hat = d1 / np.maximum(np.linalg.norm(d1, axis=1, keepdims=True), 1e-12)
    a_t = np.sum(a_vec * t_hat, axis=1)
    a_n = np.linalg.norm(a_vec - a_t[:, None] * t_hat, axis=1)
    lam = max(1.0, float(np.max(speed)) / v_cap,
              math.sqrt(float(np.max(np.abs(a_t))) / a_max), math.sqrt(float(np.max(a_n)) / a_max))
    if lam > 1.0 + 1e-9:
        prof.lam = lam * (1.0 + 1e-6)
    return prof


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

    def _eval_paper(self, t):
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        ti = t / self._time_scale
        idx = np.clip(np.searchsorted(self._starts, ti, side="right") - 1, 0, len(self._pieces) - 1)
        n = len(t)
        p, v, a = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        stroke = np.zeros(n, dtype=int)
        for k in np.unique(idx):
            sel = idx == k
            piece = self._pieces[k]
            tau = np.clip(ti[sel] - self._starts[k], 0.0, piece.duration)
            p[sel], v[sel], a[sel] = piece.eval(tau)
            stroke[sel] = piece.stroke
        v /= self._time_scale
        a /= self._time_scale**2
        pen = p[:, 2] <= 0.0
        p[pen, 2] = 0.0
        # pen-up pieces touch the paper at their ends: attribute those instants to the strokes
        for k in np.unique(idx):
            piece = self._pieces[k]
            if isinstance(piece, _LinePiece):
                sel = (idx == k) & pen
                if np.any(sel):
                    first = (ti[sel] - self._starts[k]) < 0.5 * piece.duration
                    stroke[np.nonzero(sel)[0]] = np.where(first, piece.stroke_before, piece.stroke_after)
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


def _curves_and_extent(strokes, corner_deg: float):
    """The smooth curves between stop points of each stroke, and the largest ``|x|, |y|`` of
    the curves and the strokes' points [mm]."""
    curves_per_stroke = []
    for s in strokes:
        stops = _stop_indices(s, corner_deg)
        curves_per_stroke.append([_Curve(s[i:j + 1]) for i, j in zip(stops[:-1], stops[1:])])
    ext = np.zeros(2)
    for curves in curves_per_stroke:
        for c in curves:
            q = c.spline(np.linspace(0.0, c.L, max(8, int(math.ceil(c.L / 0.05))) + 1))
            ext = np.maximum(ext, np.max(np.abs(q), axis=0))
    for s in strokes:
        ext = np.maximum(ext, np.max(np.abs(s), axis=0))
    return curves_per_stroke, ext


def plan(spec: PathSpec, writing: WritingConfig, paper: PaperFrame, dt: float,
         base_dir: str | Path | None = None) -> PathPlan:
    """Time-parametrise `spec` on `paper` with the limits of `writing`, sampled every `dt` [s]."""
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (math.isfinite(dt) and dt > 0):
        raise PathError(f"path {spec.name!r}: dt must be a positive number of seconds, got {dt!r}")
    strokes = strokes_for(spec, _resolve_base(base_dir))
    a_max = writing.max_acc_mm_s2
    b = writing.smooth_s
    v_cap = writing.max_speed_mm_s
    if spec.speed_mm_s is not None:
        if spec.speed_mm_s > v_cap * (1 + 1e-12):
            raise PathError(
                f"path {spec.name!r}: speed_mm_s {spec.speed_mm_s:g} exceeds "
                f"writing.max_speed_mm_s {v_cap:g}"
            )
        v_cap = spec.speed_mm_s

    # smooth curves between stop points, and the writing-area check on them
    curves_per_stroke, ext = _curves_and_extent(strokes, writing.corner_deg)
    area = np.asarray(writing.area_mm)
    over = ext - area
    if spec.fit and np.any(over > 1e-9):
        # uniform scaling about the origin scales the smoothed curves' extent by the same factor
        factor = float(np.min(area / ext)) * (1.0 - 1e-9)
        strokes = [s * factor for s in strokes]
        curves_per_stroke, ext = _curves_and_extent(strokes, writing.corner_deg)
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

    pieces = []
    lift = writing.lift_mm
    v_tr = writing.travel_speed_mm_s

    def line(p0, p1, before, after):
        L = float(np.linalg.norm(p1 - p0))
        return _LinePiece(p0, p1, _Profile(L, None, v_tr, a_max, b), before, after)

    def p3(xy, h=0.0):
        return np.array([xy[0], xy[1], h], dtype=float)

    if writing.dwell_s > 0:
        pieces.append(_Hold(p3(strokes[0][0]), writing.dwell_s, 0))
    for k, curves in enumerate(curves_per_stroke):
        if k > 0:
            a, c = strokes[k - 1][-1], strokes[k][0]
            pieces.append(line(p3(a), p3(a, lift), k - 1, k))
            pieces.append(line(p3(a, lift), p3(c, lift), k - 1, k))
            pieces.append(line(p3(c, lift), p3(c), k - 1, k))
        for c in curves:
            pieces.append(_CurvePiece(c, _fit_curve_profile(c, v_cap, a_max, b), k))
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
    p, v, a, pen, stroke = stub._eval_paper(t)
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


# --------------------------------------------------------------------------------------
# Plotting helper (no figure creation, no I/O)
# --------------------------------------------------------------------------------------
def plot_plan(plan_: PathPlan, ax, *, travel: bool = True, color: str = "k", lw: float = 1.2):
    """Draw the plan in paper coordinates [mm] on a matplotlib `ax`: ink (solid) only where
    the pen is down, pen-up moves dotted grey if `travel`. Returns `ax`."""
    xy, pen = plan_.paper_xy, plan_.pen_down
    edges = np.flatnonzero(np.diff(pen.astype(int))) + 1
    bounds = np.concatenate([[0], edges, [len(pen)]])
    for i0, i1 in zip(bounds[:-1], bounds[1:]):
        if pen[i0]:
            ax.plot(xy[i0:i1, 0], xy[i0:i1, 1], "-", color=color, lw=lw, solid_capstyle="round")
        elif travel:
            j0, j1 = max(i0 - 1, 0), min(i1 + 1, len(pen))
            ax.plot(xy[j0:j1, 0], xy[j0:j1, 1], ":", color="0.6", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("paper x [mm]")
    ax.set_ylabel("paper y [mm]")
    return ax
