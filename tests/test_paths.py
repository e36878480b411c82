"""Tests of rich_ocp.paths: specs, stroke geometry, time parametrisation, paper mapping."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from rich_ocp.paths import (  # noqa: E402
    PaperFrame,
    PathError,
    PathSpec,
    WritingConfig,
    parse_path_spec,
    parse_path_specs,
    plan,
    plot_plan,
    strokes_for,
)

SVG_DIR = Path("/work/shared/data/svg")
needs_svg = pytest.mark.skipif(not SVG_DIR.is_dir(), reason="shared SVG data not available")

W = WritingConfig()
# a tilted paper: normal not aligned with any world axis, to exercise the mapping
PAPER = PaperFrame.from_normal([0.08, -0.01, 0.12], [1.0, 0.2, -0.3], [0.0, 0.3, 1.0])
DT = 1e-3

SPECS = {
    "triangle": dict(name="tri", kind="triangle"),
    "logo": dict(name="logo", kind="logo"),
    "hello": dict(name="hello", kind="text", text="hello", font="cursive"),
    "feather": dict(name="feather", kind="svg", file="feather.svg"),
    "pen-tool": dict(name="pen-tool", kind="svg", file="pen-tool.svg"),
}

_PLANS: dict[str, object] = {}


def get_plan(key):
    if key not in _PLANS:
        if SPECS[key]["kind"] == "svg" and not SVG_DIR.is_dir():
            pytest.skip("shared SVG data not available")
        spec = parse_path_spec(SPECS[key], SVG_DIR)
        _PLANS[key] = plan(spec, W, PAPER, DT, SVG_DIR)
    return _PLANS[key]


def one_line_error(excinfo, *words):
    msg = str(excinfo.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)
    return msg


# --------------------------------------------------------------------------------------
# Specs
# --------------------------------------------------------------------------------------
def test_defaults_per_kind():
    tri = parse_path_spec({"name": "t", "kind": "triangle"})
    assert tri.side_mm == 20.0 and tri.height_mm is None and tri.duration_s is None
    logo = parse_path_spec({"name": "l", "kind": "logo"})
    assert logo.height_mm == 15.0 and logo.font == "futural"
    txt = parse_path_spec({"name": "x", "kind": "text", "text": "hi", "font": "scripts", "height_mm": 4})
    assert txt.height_mm == 4.0 and isinstance(txt.height_mm, float) and txt.font == "scripts"
    svg = parse_path_spec({"name": "s", "kind": "svg", "file": "a.svg", "width_mm": 12, "speed_mm_s": 5})
    assert svg.width_mm == 12.0 and svg.speed_mm_s == 5.0 and svg.side_mm is None
    specs = parse_path_specs([SPECS["triangle"], SPECS["logo"]])
    assert [s.name for s in specs] == ["tri", "logo"]


@pytest.mark.parametrize(
    "d, words",
    [
        ({"name": "p1", "kind": "circle"}, ["'p1'", "unknown kind", "triangle", "svg"]),
        ({"name": "p2", "kind": "triangle", "height_mm": 3}, ["'p2'", "height_mm", "side_mm", "allowed keys"]),
        ({"name": "p3", "kind": "text", "text": "a", "font": "comic"}, ["'p3'", "comic", "futural", "cursive"]),
        ({"name": "p4", "kind": "logo", "duration_s": 5, "speed_mm_s": 5}, ["'p4'", "duration_s", "speed_mm_s"]),
        ({"name": "p5", "kind": "text"}, ["'p5'", "text"]),
        ({"name": "p6", "kind": "text", "text": "héllo"}, ["'p6'", "é"]),
        ({"name": "p7", "kind": "text", "text": "   "}, ["'p7'", "text"]),
        ({"name": "p8", "kind": "triangle", "side_mm": -1}, ["'p8'", "side_mm"]),
        ({"name": "p9", "kind": "triangle", "side_mm": "big"}, ["'p9'", "side_mm"]),
        ({"name": "p10", "kind": "svg"}, ["'p10'", "file"]),
        ({"name": "p11", "kind": "triangle", "duration_s": float("nan")}, ["'p11'", "duration_s"]),
        ({"name": "bad name", "kind": "triangle"}, ["'bad name'", "name"]),
        ({"name": "p13"}, ["'p13'", "kind", "triangle"]),
    ],
)
def test_bad_specs(d, words):
    with pytest.raises(PathError) as e:
        parse_path_spec(d)
    one_line_error(e, *words)


def test_missing_svg_file(tmp_path):
    d = {"name": "nosvg", "kind": "svg", "file": "missing.svg"}
    with pytest.raises(PathError) as e:
        parse_path_spec(d, tmp_path)
    one_line_error(e, "'nosvg'", "missing.svg")
    spec = parse_path_spec(d)  # without base_dir the file is checked when it is read
    with pytest.raises(PathError) as e:
        strokes_for(spec, tmp_path)
    one_line_error(e, "'nosvg'", "not found")


def test_malformed_and_empty_svg(tmp_path):
    (tmp_path / "bad.svg").write_text("<svg><path d='M0 0 L")
    with pytest.raises(PathError) as e:
        strokes_for(parse_path_spec({"name": "bad", "kind": "svg", "file": "bad.svg"}), tmp_path)
    one_line_error(e, "'bad'")
    (tmp_path / "empty.svg").write_text(
        '<svg xmlns="http://www.w3.org/2000/svg" width="10" height="10"><path d="M1 1 L1 1"/></svg>'
    )
    with pytest.raises(PathError) as e:
        strokes_for(parse_path_spec({"name": "empty", "kind": "svg", "file": "empty.svg"}), tmp_path)
    one_line_error(e, "'empty'")


def test_duplicate_names():
    with pytest.raises(PathError) as e:
        parse_path_specs([SPECS["triangle"], {"name": "tri", "kind": "logo"}])
    one_line_error(e, "'tri'", "duplicate")


def test_writing_config_validation():
    with pytest.raises(PathError) as e:
        WritingConfig(max_acc_mm_s2=0)
    one_line_error(e, "max_acc_mm_s2")
    with pytest.raises(PathError) as e:
        WritingConfig(area_mm=(10.0,))
    one_line_error(e, "area_mm")
    assert WritingConfig(area_mm=[5, 6]).area_mm == (5.0, 6.0)


def test_paper_frame():
    P = PaperFrame.from_normal([0, 0, 0], [0, 0, 2.0], [1.0, 0.0, 5.0])
    np.testing.assert_allclose(P.u, [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(P.n, [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(P.v, [0, 1, 0], atol=1e-15)
    R = PAPER.rotation
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.cross(PAPER.u, PAPER.v), PAPER.n, atol=1e-12)
    np.testing.assert_allclose(PAPER.to_world([10.0, -20.0]), PAPER.origin + 0.01 * PAPER.u - 0.02 * PAPER.v)
    with pytest.raises(PathError):
        PaperFrame.from_normal([0, 0, 0], [0, 0, 1], [0, 0, 3])
    with pytest.raises(PathError):
        PaperFrame(origin=np.zeros(3), u=np.array([1.0, 0, 0]), v=np.array([1.0, 0, 0]), n=np.array([0, 0, 1.0]))
    with pytest.raises(PathError):  # left-handed
        PaperFrame(origin=np.zeros(3), u=np.array([0, 1.0, 0]), v=np.array([1.0, 0, 0]), n=np.array([0, 0, 1.0]))


# --------------------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------------------
def test_triangle_geometry():
    (s,) = strokes_for(parse_path_spec({"name": "t", "kind": "triangle", "side_mm": 12}))
    assert s.shape == (4, 2)
    np.testing.assert_allclose(s[0], s[-1])
    np.testing.assert_allclose(np.linalg.norm(np.diff(s, axis=0), axis=1), 12.0)
    np.testing.assert_allclose(s[:3].mean(axis=0), 0.0, atol=1e-12)  # centroid at the origin
    assert s[0, 1] == pytest.approx(12 / math.sqrt(3))  # apex up


def test_logo_height_is_cap_height_and_centred():
    strokes = strokes_for(parse_path_spec({"name": "l", "kind": "logo", "height_mm": 15}))
    pts = np.vstack(strokes)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    assert hi[1] - lo[1] == pytest.approx(15.0)  # "RI" has neither ascender nor descender
    np.testing.assert_allclose(lo + hi, 0.0, atol=1e-12)
    # R: the stem and the bowl touch at the top-left and are merged into one stroke;
    # the leg is separate, the I is one stroke
    assert len(strokes) == 3
    # not mirrored: the R (left letter) has its bowl at the top, its leg at the bottom right
    r_bowl = max(strokes, key=len)
    assert r_bowl[:, 0].max() < 0.5 * hi[0] and r_bowl[:, 1].mean() > 0.0


def test_text_cursive_hello():
    strokes = strokes_for(parse_path_spec({"name": "h", "kind": "text", "text": "hello",
                                           "font": "cursive", "height_mm": 6}))
    pts = np.vstack(strokes)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    np.testing.assert_allclose(lo + hi, 0.0, atol=1e-12)
    assert hi[1] - lo[1] == pytest.approx(6.0)  # 'h' and 'l' reach the cap height in cursive
    import vpype

    assert len(strokes) < len(vpype.text_line("hello", "cursive"))  # connected letters merged
    # ends of different strokes never touch (they would have been merged)
    ends = [(s[0], s[-1]) for s in strokes]
    for i in range(len(ends)):
        for j in range(i + 1, len(ends)):
            for a in ends[i]:
                for b in ends[j]:
                    assert np.linalg.norm(a - b) > 1e-3


@needs_svg
@pytest.mark.parametrize("fname", ["feather.svg", "pen-tool.svg"])
def test_svg_size_and_aspect(fname):
    strokes = strokes_for(parse_path_spec({"name": "s", "kind": "svg", "file": fname, "width_mm": 18}), SVG_DIR)
    pts = np.vstack(strokes)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    assert hi[0] - lo[0] == pytest.approx(18.0, abs=1e-9)
    # both icons span 20 x 20 user units (feather: 20 x 20.008 with its arc)
    assert hi[1] - lo[1] == pytest.approx(18.0, abs=0.02)
    np.testing.assert_allclose(lo + hi, 0.0, atol=1e-9)
    seg = np.concatenate([np.linalg.norm(np.diff(s, axis=0), axis=1) for s in strokes])
    assert seg.min() >= 1e-2 - 1e-12


@needs_svg
def test_feather_not_mirrored():
    # width 20 mm on a 20-unit drawing: scale 1; SVG point (x, y) -> (x - 12, 12 - y)
    strokes = strokes_for(parse_path_spec({"name": "f", "kind": "svg", "file": "feather.svg"}), SVG_DIR)
    assert len(strokes) == 3
    two = sorted([s for s in strokes if len(s) == 2], key=lambda s: s[:, 1].min())
    # <line x1=16 y1=8 x2=2 y2=22/>: quill tip at the bottom left
    np.testing.assert_allclose(two[0], [[4.0, 4.0], [-10.0, -10.0]], atol=0.01)
    # <line x1=17 y1=15 x2=9 y2=15/>: below the centre
    np.testing.assert_allclose(two[1], [[5.0, -3.0], [-3.0, -3.0]], atol=0.01)
    outline = max(strokes, key=len)
    np.testing.assert_allclose(outline[0], outline[-1], atol=1e-9)  # closed by 'z'
    top = outline[np.argmax(outline[:, 1])]
    assert top[0] > 0 and top[1] == pytest.approx(10.0, abs=0.02)  # the arc bulges up-right


@needs_svg
def test_pen_tool_circle():
    strokes = strokes_for(parse_path_spec({"name": "p", "kind": "svg", "file": "pen-tool.svg"}), SVG_DIR)
    assert len(strokes) == 4
    circle = max(strokes, key=len)
    c = circle.mean(axis=0)
    # <circle cx=11 cy=11 r=2/> -> centre (-1, +1): a mirrored reading would give (-1, -1)
    np.testing.assert_allclose(c, [-1.0, 1.0], atol=0.02)
    r = np.linalg.norm(circle - [-1.0, 1.0], axis=1)
    np.testing.assert_allclose(r, 2.0, atol=0.01)
    assert np.max(np.linalg.norm(np.diff(circle, axis=0), axis=1)) <= 0.1 + 1e-9  # quantisation


# --------------------------------------------------------------------------------------
# Time parametrisation
# --------------------------------------------------------------------------------------
KEYS = list(SPECS)


def height_from_world(pl):
    return (pl.pos - PAPER.origin) @ PAPER.n * 1e3


@pytest.mark.parametrize("key", KEYS)
def test_arrays_consistent_with_sample_and_paper(key):
    pl = get_plan(key)
    N = len(pl.t)
    np.testing.assert_allclose(pl.t, np.arange(N) * DT)
    assert pl.t[-1] >= pl.duration - 1e-12 and pl.t[-2] < pl.duration
    for a in (pl.pos, pl.vel, pl.acc):
        assert a.shape == (N, 3) and np.all(np.isfinite(a))
    p, v, a, pen = pl.sample(pl.t)
    np.testing.assert_array_equal(p, pl.pos)
    np.testing.assert_array_equal(v, pl.vel)
    np.testing.assert_array_equal(a, pl.acc)
    np.testing.assert_array_equal(pen, pl.pen_down)
    np.testing.assert_allclose(pl.pos, PAPER.to_world(pl.paper_xy, pl.height_mm), atol=1e-15)
    np.testing.assert_allclose(height_from_world(pl), pl.height_mm, atol=1e-9)
    p0, v0, a0, pen0 = pl.sample(0.3)
    assert p0.shape == (3,) and isinstance(pen0, bool)


@pytest.mark.parametrize("key", KEYS)
def test_velocity_and_acceleration_are_derivatives(key):
    pl = get_plan(key)
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0.0, pl.duration, 3000))
    h = 1e-5
    pp, vp, _, _ = pl.sample(t + h)
    pm, vm, _, _ = pl.sample(t - h)
    _, v, a, _ = pl.sample(t)
    # position is C3 up to jerk jumps: central differences are O(h^2) for v, O(h) for a
    # (jerk <= ~a_max/smooth_s ~ 10 m/s^3 -> error ~ 1e-4 m/s^2 at most)
    assert np.max(np.abs((pp - pm) / (2 * h) - v)) < 1e-7  # m/s (speeds ~ 2e-2 m/s)
    assert np.max(np.abs((vp - vm) / (2 * h) - a)) < 2e-4  # m/s^2 (acc up to ~0.28 m/s^2)
    # at the sample times too (dt = 1 ms)
    fd = (pl.pos[2:] - pl.pos[:-2]) / (2 * DT)
    assert np.max(np.abs(fd - pl.vel[1:-1])) < 1e-5


@pytest.mark.parametrize("key", KEYS)
def test_limits(key):
    pl = get_plan(key)
    tt = np.linspace(0, pl.duration, 200_001)
    _, v, a, pen = pl.sample(tt)
    v, a = v * 1e3, a * 1e3  # mm
    speed = np.linalg.norm(v, axis=1)
    assert speed[pen].max() <= W.max_speed_mm_s * (1 + 1e-6)
    if (~pen).any():
        assert speed[~pen].max() <= W.travel_speed_mm_s * (1 + 1e-6)
    moving = speed > 1e-6
    that = v[moving] / speed[moving, None]
    a_t = np.sum(a[moving] * that, axis=1)
    a_n = np.linalg.norm(a[moving] - a_t[:, None] * that, axis=1)
    assert np.abs(a_t).max() <= W.max_acc_mm_s2 * 1.01
    assert a_n.max() <= W.max_acc_mm_s2 * 1.01
    assert speed.max() > 0.9 * W.max_speed_mm_s  # and the limits are actually used


@pytest.mark.parametrize("key", KEYS)
def test_pen_up_moves(key):
    pl = get_plan(key)
    h = height_from_world(pl)
    np.testing.assert_array_equal(pl.pen_down, pl.height_mm == 0.0)
    assert np.all(h[~pl.pen_down] > 0) and np.all(np.abs(h[pl.pen_down]) < 1e-9)
    np.testing.assert_array_equal(pl.stroke == -1, ~pl.pen_down)
    # stroke ids go 0, 1, ..., in order, each one pen-down run, separated by one lift each
    runs = [pl.stroke[0]]
    for s in pl.stroke[1:]:
        if s != runs[-1]:
            runs.append(s)
    ink = [s for s in runs if s >= 0]
    assert ink == list(range(len(pl.strokes)))
    assert runs.count(-1) == len(pl.strokes) - 1
    # each lift reaches the lift height, and the pen is at rest where it touches down/lifts off
    edges = np.flatnonzero(np.diff(pl.pen_down.astype(int))) + 1
    up = np.split(np.arange(len(h)), edges)
    for seg in up:
        if not pl.pen_down[seg[0]]:
            assert h[seg].max() == pytest.approx(W.lift_mm, abs=1e-9)
    speed = np.linalg.norm(pl.vel, axis=1) * 1e3
    for e in edges:
        k = e - 1 if pl.pen_down[e - 1] else e  # the pen-down sample at the transition
        assert speed[k] < 1e-3
    # the ink follows the strokes: every pen-down sample is near its stroke's polyline
    for k in range(len(pl.strokes)):
        sel = pl.stroke == k
        d = _dist_to_polyline(pl.paper_xy[sel][::7], pl.strokes[k])
        assert d.max() < 0.15, (k, d.max())


def _dist_to_polyline(P, S):
    a, b = S[:-1], S[1:]
    ab = b - a
    t = np.clip(np.einsum("pkj,kj->pk", P[:, None, :] - a[None], ab) / np.sum(ab * ab, axis=1), 0, 1)
    proj = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(P[:, None, :] - proj, axis=2), axis=1)


@pytest.mark.parametrize("key", KEYS)
def test_rest_at_start_and_end(key):
    pl = get_plan(key)
    n = int(W.dwell_s / DT)
    for sl in (slice(0, n), slice(len(pl.t) - n, None)):
        assert np.all(pl.pen_down[sl])
        assert np.all(pl.vel[sl] == 0) and np.all(pl.acc[sl] == 0)
        assert np.ptp(pl.pos[sl], axis=0).max() == 0
    np.testing.assert_allclose(pl.paper_xy[0], pl.strokes[0][0], atol=1e-12)
    np.testing.assert_allclose(pl.paper_xy[-1], pl.strokes[-1][-1], atol=1e-9)
    p_end, v_end, _, _ = pl.sample(pl.duration + 5.0)
    np.testing.assert_array_equal(p_end, pl.pos[-1])
    assert np.all(v_end == 0)


def test_triangle_corners_are_stops():
    pl = get_plan("triangle")
    (s,) = pl.strokes
    speed = np.linalg.norm(pl.vel, axis=1) * 1e3
    acc = np.linalg.norm(pl.acc, axis=1) * 1e3
    for vtx in s[:3]:
        k = np.argmin(np.linalg.norm(pl.paper_xy - vtx, axis=1))
        assert np.linalg.norm(pl.paper_xy[k] - vtx) < 1e-6
        # at rest there: the sample is within dt/2 of the stop, where v ~ a*tau^3/(6 b^2)
        assert speed[k] < 1e-3 and acc[k] < 1.0
    # and between corners it reaches the maximum speed
    mids = 0.5 * (s[:3] + s[1:4])
    for m in mids:
        k = np.argmin(np.linalg.norm(pl.paper_xy - m, axis=1))
        assert speed[k] == pytest.approx(W.max_speed_mm_s, rel=1e-6)


def test_curves_slow_down():
    # a 2 mm circle-ish letter: centripetal limit v <= sqrt(a/kappa) is below the max speed
    spec = parse_path_spec({"name": "o", "kind": "text", "text": "o", "height_mm": 3.0})
    pl = plan(spec, W, PAPER, DT)
    speed = np.linalg.norm(pl.vel, axis=1) * 1e3
    r = 0.5 * np.ptp(pl.strokes[0][:, 0])  # ~ radius of the 'o' [mm]
    assert speed.max() < 0.8 * W.max_speed_mm_s
    assert speed.max() <= math.sqrt(W.max_acc_mm_s2 * 1.3 * r) + 1e-9


def test_determinism():
    spec = parse_path_spec(SPECS["hello"])
    a = plan(spec, W, PAPER, DT)
    b = plan(spec, W, PAPER, DT)
    for k in ("t", "pos", "vel", "acc", "pen_down", "stroke"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))


def test_duration_and_speed_options():
    base = get_plan("logo")
    spec = parse_path_spec({"name": "slow", "kind": "logo", "duration_s": 2 * base.duration})
    pl = plan(spec, W, PAPER, DT)
    assert pl.duration == pytest.approx(2 * base.duration)
    ratio = np.linalg.norm(pl.vel, axis=1).max() / np.linalg.norm(base.vel, axis=1).max()
    assert ratio == pytest.approx(0.5, rel=1e-3)  # uniform time scaling
    np.testing.assert_allclose(pl.sample(0.5 * pl.duration)[0], base.sample(0.5 * base.duration)[0], atol=1e-12)
    with pytest.raises(PathError) as e:
        plan(parse_path_spec({"name": "rush", "kind": "logo", "duration_s": 1.0}), W, PAPER, DT)
    one_line_error(e, "'rush'", "duration_s")
    pl = plan(parse_path_spec({"name": "v5", "kind": "triangle", "speed_mm_s": 5}), W, PAPER, DT)
    sp = np.linalg.norm(pl.vel, axis=1) * 1e3
    assert sp.max() == pytest.approx(5.0, rel=1e-6)
    with pytest.raises(PathError) as e:
        plan(parse_path_spec({"name": "v50", "kind": "triangle", "speed_mm_s": 50}), W, PAPER, DT)
    one_line_error(e, "'v50'", "max_speed_mm_s")


def test_writing_area():
    with pytest.raises(PathError) as e:
        plan(parse_path_spec({"name": "big", "kind": "triangle", "side_mm": 40}), W, PAPER, DT)
    msg = one_line_error(e, "'big'", "writing area")
    # circumradius 40/sqrt(3) = 23.09 mm > 15 mm: out by 8.09 mm in y
    assert "8.09" in msg
    with pytest.raises(PathError) as e:
        plan(parse_path_spec({"name": "wide", "kind": "text", "text": "hello world"}), W, PAPER, DT)
    one_line_error(e, "'wide'", "writing area")
    with pytest.raises(PathError):
        plan(parse_path_spec(SPECS["triangle"]), W, PAPER, 0.0)


@settings(max_examples=12, deadline=None)
@given(
    side=st.floats(3.0, 25.0),
    vmax=st.floats(2.0, 40.0),
    amax=st.floats(50.0, 1000.0),
    smooth=st.floats(0.005, 0.1),
)
def test_triangle_limits_property(side, vmax, amax, smooth):
    w = WritingConfig(max_speed_mm_s=vmax, max_acc_mm_s2=amax, travel_speed_mm_s=vmax, smooth_s=smooth)
    pl = plan(PathSpec(name="t", kind="triangle", side_mm=side), w, PAPER, 2e-3)
    speed = np.linalg.norm(pl.vel, axis=1) * 1e3
    acc = np.linalg.norm(pl.acc, axis=1) * 1e3
    assert speed.max() <= vmax * (1 + 1e-6)
    assert acc.max() <= amax * (1 + 1e-6)  # straight sides: all acceleration is tangential
    # the drawn length equals the perimeter (integral of the speed)
    length = np.trapezoid(speed, pl.t)
    assert length == pytest.approx(3 * side, rel=2e-3)


def test_plot_plan_and_pngs(tmp_path):
    """Ink only where the pen is down; writes the sanity PNGs (look at them when changing
    the geometry: tests/test_paths.py renders the triangle, logo, 'hello', both SVGs)."""
    keys = [k for k in KEYS if SPECS[k]["kind"] != "svg" or SVG_DIR.is_dir()]
    for key in keys:
        pl = get_plan(key)
        fig, ax = plt.subplots(figsize=(4, 4))
        plot_plan(pl, ax)
        solid = [ln for ln in ax.lines if ln.get_linestyle() == "-"]
        assert len(solid) == len(pl.strokes)
        ink = np.vstack([np.column_stack(ln.get_data()) for ln in solid])
        np.testing.assert_array_equal(ink, pl.paper_xy[pl.pen_down])
        out = tmp_path / f"{key}.png"
        fig.savefig(out, dpi=60)
        plt.close(fig)
        assert out.stat().st_size > 1000


# --------------------------------------------------------------------------------------
# fit: true (a path scaled into the writing area)
# --------------------------------------------------------------------------------------
GRAM = dict(name="gram", kind="text", text="gram", font="cursive", height_mm=12.0)


def test_too_wide_text_is_rejected_and_names_fit():
    with pytest.raises(PathError) as e:
        plan(parse_path_spec(GRAM), W, PAPER, DT)
    one_line_error(e, "'gram'", "leaves the writing area", "4.78 mm in x", "fit: true")


def test_fit_scales_uniformly_into_the_area(caplog):
    """fit: true gives the same plan as the text written at the scaled height (the scaling is
    uniform about the paper origin), fits the area, and logs the factor."""
    import logging

    with caplog.at_level(logging.INFO, logger="rich_ocp.paths"):
        fitted = plan(parse_path_spec({**GRAM, "fit": True}), W, PAPER, DT)
    msgs = [r.getMessage() for r in caplog.records if "to fit the writing area" in r.getMessage()]
    assert len(msgs) == 1 and "'gram'" in msgs[0], msgs
    factor = float(msgs[0].split("scaled by ")[1].split()[0])
    # the unfitted extent is 15 + 4.78 mm in x: the factor brings it to the 15 mm half-width
    assert factor == pytest.approx(15.0 / 19.78, rel=2e-3)
    pen = fitted.pen_down
    assert np.abs(fitted.paper_xy[pen, 0]).max() <= W.area_mm[0] + 1e-3
    by_height = plan(parse_path_spec({**GRAM, "height_mm": 12.0 * factor}), W, PAPER, DT)
    assert len(by_height.t) == len(fitted.t)
    np.testing.assert_allclose(fitted.paper_xy, by_height.paper_xy, atol=2e-3)   # mm; factor printed to 4 digits


def test_fit_leaves_a_fitting_path_alone(caplog):
    import logging

    with caplog.at_level(logging.INFO, logger="rich_ocp.paths"):
        a = plan(parse_path_spec({"name": "tri", "kind": "triangle", "fit": True}), W, PAPER, DT)
    b = plan(parse_path_spec({"name": "tri", "kind": "triangle"}), W, PAPER, DT)
    assert not [r for r in caplog.records if "to fit" in r.getMessage()]
    np.testing.assert_array_equal(a.pos, b.pos)


def test_fit_must_be_a_boolean():
    with pytest.raises(PathError) as e:
        parse_path_spec({**GRAM, "fit": "yes"})
    one_line_error(e, "'gram'", "fit must be true or false")


def test_example_house_svg_in_the_repository():
    """examples/house.svg (in the repository, unlike the shared icons): size, aspect and
    orientation. Its drawing spans x 20..80 and y 6..90 user units; 20 mm wide -> 1/3 mm per
    unit, centred; the window <circle cx=50 cy=45 r=7/> lands at (0, +1) mm (a mirrored
    reading would put it at (0, -1)) with radius 7/3 mm."""
    root = Path(__file__).resolve().parent.parent
    strokes = strokes_for(parse_path_spec({"name": "house", "kind": "svg", "file": "examples/house.svg",
                                           "width_mm": 20}), root)
    assert len(strokes) == 4
    pts = np.vstack(strokes)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    assert hi[0] - lo[0] == pytest.approx(20.0, abs=1e-9)
    assert hi[1] - lo[1] == pytest.approx(84.0 / 3.0, abs=0.02)
    circle = min((s for s in strokes if np.allclose(s[0], s[-1], atol=1e-6) and len(s) > 20),
                 key=lambda s: np.ptp(s[:, 0]))
    np.testing.assert_allclose(circle.mean(axis=0), [0.0, 1.0], atol=0.03)
    np.testing.assert_allclose(np.linalg.norm(circle - [0.0, 1.0], axis=1), 7.0 / 3.0, atol=0.02)


# --------------------------------------------------------------------------------------
# Long paths: the fast pieces against their references, a long polyline, the duration limit
# --------------------------------------------------------------------------------------
def polyline_svg(path: Path, n: int, seed: int = 0, size: float = 10.0) -> Path:
    """An SVG of one polyline of `n` segments between random points of a `size` square."""
    p = np.random.default_rng(seed).uniform(0.0, size, (n + 1, 2))
    pts = " ".join(f"{x:.6f},{y:.6f}" for x, y in p)
    path.write_text(f'<svg xmlns="http://www.w3.org/2000/svg" width="{size:g}" height="{size:g}">'
                    f'<polyline fill="none" stroke="#000" points="{pts}"/></svg>')
    return path


ENTITY_BOMB_SVG = (  # "billion laughs": nine levels of tenfold entities, 3·10^10 characters if expanded
    '<?xml version="1.0"?>\n<!DOCTYPE svg [\n<!ENTITY a0 "lollollollollollollollollollol">\n'
    + "".join(f'<!ENTITY a{i} "{("&a%d;" % (i - 1)) * 10}">\n' for i in range(1, 10))
    + ']>\n<svg xmlns="http://www.w3.org/2000/svg" width="10" height="10"><title>&a9;</title>'
    '<path d="M1 1 L8 8"/></svg>\n'
)


def test_light_cubic_splines_are_scipys_bit_for_bit():
    """`_cubic_spline` and `_straight_splines` skip CubicSpline's checks, not its arithmetic:
    the same coefficients and values, bit for bit, on random knots and data of all scales."""
    from scipy.interpolate import CubicSpline

    from rich_ocp.paths.timing import _cubic_spline, _straight_splines

    rng = np.random.default_rng(3)
    for trial in range(300):
        n = (2, 3, 4, 5, 17, 60)[trial % 6]
        x = np.concatenate([[0.0], np.cumsum(rng.uniform(1e-3, 3.0, n - 1) ** rng.uniform(0.5, 2.0))])
        y = rng.normal(size=(n, 2)) * 10 ** rng.uniform(-3, 2)
        natural = n == 2
        ref = CubicSpline(x, y, bc_type="natural" if natural else "not-a-knot")
        got = _cubic_spline(x, y, natural=natural)
        q = np.concatenate([rng.uniform(-1.0, x[-1] + 1.0, 50), x])
        assert np.array_equal(got.c, ref.c) and np.array_equal(got.x, ref.x)
        for nu in (0, 1, 2):
            assert np.array_equal(got(q, nu), ref(q, nu))
    P0, P1 = rng.normal(size=(40, 2)) * 5, rng.normal(size=(40, 2)) * 5
    L, splines = _straight_splines(P0, P1)
    for k in range(40):
        ref = CubicSpline([0.0, float(np.linalg.norm(P1[k] - P0[k]))], np.vstack([P0[k], P1[k]]), bc_type="natural")
        assert L[k] == ref.x[-1] and np.array_equal(splines[k].c, ref.c) and np.array_equal(splines[k].x, ref.x)


def test_min_plus_scan_is_the_pass_loop():
    """The batched speed pass gives the floats of the loop ``w[j+1] = min(w[j+1], w[j] + c)``
    run over each profile, whatever the runs and limits (ties and plateaus included)."""
    from rich_ocp.paths.timing import _min_plus_scan

    rng = np.random.default_rng(4)
    for trial in range(200):
        lens = rng.integers(2, 80, size=rng.integers(1, 8))
        ws = [np.minimum(rng.choice([400.0, 25.0, 1e9]), rng.uniform(0, 500, k) ** rng.uniform(0.5, 2)) for k in lens]
        cs = rng.uniform(0.01, 50.0, len(lens))
        for w in ws:
            w[0] = w[-1] = 0.0
        ref = []
        for w, c in zip(ws, cs):
            w = w.copy()
            for j in range(len(w) - 1):
                w[j + 1] = min(w[j + 1], w[j] + c)
            ref.append(w)
        last = np.zeros(int(lens.sum()), dtype=bool)
        last[np.cumsum(lens) - 1] = True
        got = _min_plus_scan(np.concatenate(ws), np.repeat(cs, lens), last)
        assert np.array_equal(got, np.concatenate(ref))


def test_linspaces_are_numpys():
    from rich_ocp.paths.timing import _linspaces

    rng = np.random.default_rng(5)
    stops = rng.uniform(0.0, 50.0, 30) ** rng.uniform(0.2, 3.0, 30)
    nums = rng.integers(2, 900, 30)
    ref = np.concatenate([np.linspace(0.0, s, k) for s, k in zip(stops, nums)])
    assert np.array_equal(_linspaces(stops, nums), ref)


def _dedup_loop(s, tol):
    keep = [0]
    for i in range(1, len(s)):
        if np.linalg.norm(s[i] - s[keep[-1]]) >= tol:
            keep.append(i)
    if len(keep) > 1 and keep[-1] != len(s) - 1:
        keep[-1] = len(s) - 1
    return s[keep]


def _merge_loop(strokes, tol):
    remaining, out = list(strokes), []
    close = lambda a, b: float(np.linalg.norm(a - b)) <= tol  # noqa: E731
    while remaining:
        chain, changed = remaining.pop(0), True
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


def test_dedup_and_merge_are_the_pairwise_loops():
    """Stroke cleaning skips clear cases and finds touching ends on a grid; it keeps and joins
    exactly what the point-by-point and stroke-by-stroke loops do (distances at the tolerance
    included)."""
    from rich_ocp.paths.strokes import DEDUP_MM, MERGE_TOL_MM, _dedup, _merge_touching

    rng = np.random.default_rng(6)
    for trial in range(400):
        n = int(rng.integers(1, 60))
        s = np.cumsum(rng.normal(size=(n, 2)) * rng.choice([0.001, 0.01, 0.02, 1.0]), axis=0)
        if n > 3 and trial % 4 == 0:
            s[2] = s[1] + [DEDUP_MM, 0.0]  # exactly at the tolerance
        a, b = _dedup_loop(s, DEDUP_MM), _dedup(s, DEDUP_MM)
        assert a.shape == b.shape and np.array_equal(a, b)
    merged = 0
    for trial in range(300):
        k = int(rng.integers(1, 25))
        ends = rng.integers(0, 4, size=(2 * k, 2)) * rng.choice([1.0, 0.5 * MERGE_TOL_MM, MERGE_TOL_MM])
        strokes = [np.vstack([ends[2 * i], rng.normal(size=(int(rng.integers(0, 3)), 2)), ends[2 * i + 1]])
                   for i in range(k)]
        a, b = _merge_loop(strokes, MERGE_TOL_MM), _merge_touching(strokes, MERGE_TOL_MM)
        assert len(a) == len(b) and all(x.shape == y.shape and np.array_equal(x, y) for x, y in zip(a, b))
        merged += len(b) < k
    assert merged > 100  # the cases do join strokes


def test_long_polyline_plan_shape(tmp_path):
    """A polyline of 5,000 segments is planned (a few seconds): it starts and ends at rest at
    the polyline's ends, the time grid is uniform, the tip moves continuously within the speed
    limit, stops at every corner and passes through every other vertex, and the pen stays down
    on the one stroke."""
    from scipy.spatial import cKDTree

    svg = polyline_svg(tmp_path / "poly.svg", 5000)
    spec = parse_path_spec({"name": "poly", "kind": "svg", "file": str(svg), "width_mm": 1.0, "fit": True})
    w, dt = WritingConfig(max_duration_s=3600.0), 0.01  # segments of ~0.5 mm, ~0.15 s each
    pl = plan(spec, w, PAPER, dt)
    [stroke] = pl.strokes
    assert len(stroke) > 4990  # consecutive points closer than DEDUP_MM are merged
    N = len(pl.t)
    assert np.array_equal(pl.t, np.arange(N) * dt) and pl.t[-1] >= pl.duration > pl.t[-2]
    assert np.all(pl.pen_down) and np.all(pl.stroke == 0) and np.all(pl.height_mm == 0.0)
    np.testing.assert_array_equal(pl.paper_xy[0], stroke[0])
    np.testing.assert_allclose(pl.paper_xy[-1], stroke[-1], atol=1e-9)
    for a in (pl.vel[0], pl.vel[-1], pl.acc[0], pl.acc[-1]):
        np.testing.assert_array_equal(a, 0.0)
    step = np.linalg.norm(np.diff(pl.paper_xy, axis=0), axis=1)
    assert step.max() <= w.max_speed_mm_s * dt * (1 + 1e-6)  # continuous, within the speed cap
    from rich_ocp.paths.timing import _stop_indices

    gap, _ = cKDTree(pl.paper_xy).query(stroke)
    stops = _stop_indices(stroke, w.corner_deg)
    # the corners are stops: the tip slows to rest there (within jerk · dt³ of the vertex)
    assert len(stops) > 3000 and gap[stops].max() < 1e-4
    assert gap.max() < w.max_speed_mm_s * dt  # the others are passed through
    assert _dist_to_polyline(pl.paper_xy[::100], stroke).max() < 0.01  # the ink follows the polyline


def _too_long(excinfo, *words):
    return one_line_error(excinfo, "writing.max_duration_s", *words)


def test_max_duration_refuses_long_paths(tmp_path, monkeypatch):
    """writing.max_duration_s: a path whose writing would take longer is refused with one line
    naming the key, the duration and the limit, as early as it is known: duration_s before the
    strokes are read, a polyline's length bound before any curve is built, the profiles (fit
    paths) before the limits are checked and anything is sampled."""
    import rich_ocp.paths.timing as P  # where plan() looks the patched names up

    tri = parse_path_spec({"name": "tri", "kind": "triangle", "duration_s": 120.0})
    assert plan(tri, WritingConfig(max_duration_s=120.0), PAPER, DT).duration == 120.0
    monkeypatch.setattr(P, "strokes_for", lambda *a, **k: pytest.fail("the strokes were read"))
    with pytest.raises(PathError) as e:
        plan(tri, WritingConfig(max_duration_s=100.0), PAPER, DT)
    _too_long(e, "'tri'", "duration_s 120 s", "= 100 s")
    monkeypatch.undo()

    svg = polyline_svg(tmp_path / "poly.svg", 2000)
    pl = plan(parse_path_spec({"name": "ok", "kind": "svg", "file": str(svg), "width_mm": 10.0}),
              WritingConfig(max_duration_s=3600.0), PAPER, 0.01)
    T = pl.duration  # ~800 s: 2,000 segments of ~5 mm, each from rest to rest
    assert 700 < T < 900
    monkeypatch.setattr(P, "_Curve", lambda *a, **k: pytest.fail("a curve was built"))
    monkeypatch.setattr(P, "_straight_splines", lambda *a, **k: pytest.fail("a curve was built"))
    with pytest.raises(PathError) as e:
        plan(parse_path_spec({"name": "long", "kind": "svg", "file": str(svg), "width_mm": 10.0}),
             WritingConfig(), PAPER, DT)
    msg = _too_long(e, "'long'", "at least", "= 600 s")
    floor = float(msg.split("at least ")[1].split(" s")[0])
    assert 0.9 * T < floor <= T
    monkeypatch.undo()

    sampled = []
    monkeypatch.setattr(P, "_eval_pieces", lambda *a, **k: sampled.append(1))
    with pytest.raises(PathError) as e:  # fit: the strokes may shrink, the profiles tell
        plan(parse_path_spec({"name": "fit", "kind": "svg", "file": str(svg), "width_mm": 10.0, "fit": True}),
             WritingConfig(), PAPER, DT)
    _too_long(e, "'fit'", "at least", "= 600 s")
    with pytest.raises(PathError) as e:  # the exact duration, between the bound and the plan
        plan(parse_path_spec({"name": "ok", "kind": "svg", "file": str(svg), "width_mm": 10.0}),
             WritingConfig(max_duration_s=T - 1e-3), PAPER, 0.01)
    _too_long(e, "'ok'", f"{T:.4g} s")
    assert not sampled


def test_entity_expansion_svg_is_refused(tmp_path):
    """An SVG whose entities expand exponentially ("billion laughs") is refused by the XML
    parser's amplification limit: one line naming the path, nothing expanded."""
    (tmp_path / "lol.svg").write_text(ENTITY_BOMB_SVG)
    with pytest.raises(PathError) as e:
        strokes_for(parse_path_spec({"name": "lol", "kind": "svg", "file": "lol.svg"}), tmp_path)
    one_line_error(e, "'lol'", "lol.svg")



# --------------------------------------------------------------------------------------
# Wrapped text
# --------------------------------------------------------------------------------------
FOX = "the quick brown fox jumps over the lazy dog"


def test_wrapped_text_fills_lines_inside_the_area():
    """``wrap: true`` lays the words out greedily: every line fits the writing area's width, no
    line could take the next line's first word, the lines are line_spacing x height_mm apart and
    the whole text lies inside the area; the plan's letters keep their height (no fit scaling)."""
    from rich_ocp.paths.strokes import WRAP_WIDTH_FRACTION, _line_width, wrap_lines

    import vpype

    sp = parse_path_spec({"name": "fox", "kind": "text", "text": FOX, "height_mm": 3.0, "wrap": True})
    lines = wrap_lines(sp, W.area_mm)
    assert " ".join(lines) == FOX and len(lines) > 1
    cap = vpype.text_line("H", sp.font, size=1.0).bounds()
    scale = sp.height_mm / (cap[3] - cap[1])
    width = 2 * W.area_mm[0] * WRAP_WIDTH_FRACTION
    for a, b in zip(lines, lines[1:]):
        assert _line_width(a, sp.font, scale) <= width
        assert _line_width(a + " " + b.split()[0], sp.font, scale) > width
    ss = strokes_for(sp, None, area_mm=W.area_mm)
    allp = np.vstack(ss)
    assert np.all(np.abs(allp) <= np.asarray(W.area_mm))
    p = plan(sp, W, PAPER, DT)
    xy = np.asarray(p.paper_xy)[np.asarray(p.pen_down, bool)]
    assert np.ptp(xy[:, 1]) > (len(lines) - 1) * sp.line_spacing * sp.height_mm   # the lines, stacked


def test_one_wrapped_line_is_the_unwrapped_text():
    sp = parse_path_spec({"name": "hi", "kind": "text", "text": "hello", "height_mm": 4.0})
    wr = parse_path_spec({"name": "hi", "kind": "text", "text": "hello", "height_mm": 4.0, "wrap": True})
    a, b = strokes_for(sp), strokes_for(wr, None, area_mm=W.area_mm)
    assert len(a) == len(b) and all(np.allclose(x, y, atol=1e-12) for x, y in zip(a, b))


@pytest.mark.parametrize("text, h, words", [
    ("supercalifragilistic", 5.0, ["'w'", "supercalifragilistic", "wider than the writing area", "height_mm"]),
    (FOX + " " + FOX + " " + FOX, 3.0, ["'w'", "lines", "taller than the writing area", "height_mm"]),
])
def test_a_text_that_does_not_fit_wrapped_is_refused(text, h, words):
    sp = parse_path_spec({"name": "w", "kind": "text", "text": text, "height_mm": h, "wrap": True})
    with pytest.raises(PathError) as e:
        plan(sp, W, PAPER, DT)
    one_line_error(e, *words)


@pytest.mark.parametrize("d, words", [
    ({"name": "s1", "kind": "text", "text": "a", "wrap": "yes"}, ["'s1'", "wrap"]),
    ({"name": "s2", "kind": "text", "text": "a", "line_spacing": 0.5}, ["'s2'", "line_spacing", "[1, 10]"]),
    ({"name": "s3", "kind": "triangle", "wrap": True}, ["'s3'", "wrap", "allowed keys"]),
])
def test_bad_wrap_keys(d, words):
    with pytest.raises(PathError) as e:
        parse_path_spec(d)
    one_line_error(e, *words)
