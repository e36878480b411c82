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

The time parametrisation's steps, and the limits it enforces, are described in
`rich_ocp/paths/timing.py`.

Its modules, from the bottom up: `spec` (`PathSpec`, the key tables, `WritingConfig`,
`PathError`), `frame` (`PaperFrame`), `strokes` (the fonts, SVG files and the clean-up of
strokes), `timing` (curves, speed profiles, `PathPlan`, `plan`) and `plot` (`plot_plan`).
Every public name is importable from `rich_ocp.paths`.
"""

from __future__ import annotations

from rich_ocp.paths.frame import PaperFrame
from rich_ocp.paths.plot import plot_plan
from rich_ocp.paths.spec import (
    COMMON_KEYS,
    KIND_KEYS,
    KINDS,
    NAME_RE,
    REQUIRED_KEYS,
    PathError,
    PathSpec,
    WritingConfig,
    font_names,
    parse_path_spec,
    parse_path_specs,
    svg_file,
)
from rich_ocp.paths.strokes import DEDUP_MM, LOGO_TEXT, MERGE_TOL_MM, SVG_QUANTIZATION_MM, strokes_for
from rich_ocp.paths.timing import PASS_DS_MM, PathPlan, log, plan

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
