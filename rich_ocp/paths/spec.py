"""Path specifications: what to draw, and the timing limits of all paths.

`PathSpec` (one item of the config's ``paths:`` list) and `parse_path_spec` /
`parse_path_specs`, which fill in the per-kind defaults; the key tables (`KINDS`,
`COMMON_KEYS`, `KIND_KEYS`, `REQUIRED_KEYS`, `NAME_RE`) that the config's `paths` block
checks against; `WritingConfig` (the config's ``writing:`` block); `PathError`.

Field metadata: every dataclass field carries ``metadata={"doc", "unit", "range"}`` where
``range`` is an interval string such as ``"(0, 200]"`` (round bracket = exclusive).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from rich_ocp.core.errors import UserError


class PathError(UserError, ValueError):
    """Invalid path specification or a path that cannot be planned (one-line message that
    names the path); a `UserError`, so the CLI prints it without a traceback."""


KINDS = ("triangle", "logo", "text", "svg")
COMMON_KEYS = ("name", "kind", "duration_s", "speed_mm_s", "fit")
"""Keys every path entry may have."""
KIND_KEYS = {
    "triangle": ("side_mm",),
    "logo": ("height_mm", "font"),
    "text": ("text", "font", "height_mm", "wrap", "line_spacing"),
    "svg": ("file", "width_mm"),
}
"""The further keys of each kind."""
_DEFAULTS = {
    "triangle": {"side_mm": 20.0},
    "logo": {"height_mm": 15.0, "font": "futural"},
    "text": {"font": "futural", "height_mm": 8.0, "wrap": False, "line_spacing": 1.8},
    "svg": {"width_mm": 20.0},
}
REQUIRED_KEYS = {"triangle": (), "logo": (), "text": ("text",), "svg": ("file",)}
"""The keys each kind must have."""
NAME_RE = re.compile(r"^[A-Za-z0-9_-]+$")
"""A valid path name."""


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
    wrap: Optional[bool] = field(
        default=None,
        metadata=_meta("text: lay the words out in lines inside the writing area (writing.area_mm) at "
                       "height_mm; a text that does not fit even wrapped is an error", kinds=("text",)),
    )
    line_spacing: Optional[float] = field(
        default=None,
        metadata=_meta("text, wrap: true: baseline-to-baseline distance of the lines, in units of height_mm",
                       "", "[1, 10]", kinds=("text",)),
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
        for key in ("side_mm", "height_mm", "text", "font", "file", "width_mm", "wrap", "line_spacing"):
            val = getattr(self, key)
            if key not in allowed and val is not None:
                raise PathError(
                    f"path {name!r}: key {key!r} does not apply to kind {self.kind!r}; "
                    f"allowed keys: {', '.join(sorted(allowed))}"
                )
            if key in allowed and key not in ("file", "text", "wrap", "line_spacing") and val is None:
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
        if self.wrap is not None and not isinstance(self.wrap, bool):
            raise PathError(f"path {name!r}: wrap must be true or false, got {self.wrap!r}")
        if self.line_spacing is not None:
            ls = self.line_spacing
            if isinstance(ls, bool) or not isinstance(ls, (int, float)) or not 1.0 <= ls <= 10.0:
                raise PathError(f"path {name!r}: line_spacing must be a number in [1, 10] (units of height_mm), "
                                f"got {ls!r}")
            object.__setattr__(self, "line_spacing", float(ls))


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
        svg_file(spec, base_dir)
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
    max_duration_s: float = field(
        default=600.0,
        metadata=_meta("longest plan accepted (dwells, strokes and pen-up moves, or the path's "
                       "duration_s): a longer path is refused as soon as its duration, or a lower "
                       "bound of it, is known, before its samples are computed", "s", "(0, 86400]"),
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
        check("max_duration_s", 0, 86400)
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
# SVG files
# --------------------------------------------------------------------------------------
def svg_file(spec: PathSpec, base_dir) -> Path:
    p = Path(spec.file)
    if not p.is_absolute():
        p = Path(base_dir if base_dir is not None else ".") / p
    if not p.is_file():
        raise PathError(f"path {spec.name!r}: SVG file not found: {p}")
    return p
