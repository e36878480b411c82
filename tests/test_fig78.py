"""Figs. 6-8 at quick sizes: the plotted data regenerated from quick object-mode runs and
compared with tests/reference/fig7.csv and fig8.csv; the figures' invariants; a render whose
ink must appear at the projected tip positions.

Setup (deterministic: same config and seed give the same numbers): the quick workspace
(configs/quick.yaml) computed here, the quick paths, and the default paper derived from the
registration (palm contact on the paper side, so RICH is active while the tip presses).
Regenerate the references with ``RICH_OCP_UPDATE_REFERENCE=1 uv run pytest tests/test_fig78.py``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rich_ocp import config as C
from rich_ocp.sim import stage
from rich_ocp.sim.inputs import paper_frame
from rich_ocp.figures import writing
from rich_ocp.model.registration import Registration

REF = Path(__file__).parent / "reference"
QUICK = [Path("configs/config.yaml"), Path("configs/quick.yaml")]
TILTED: dict = {}  # the default (derived) paper already has RICH active while writing
UPDATE = os.environ.get("RICH_OCP_UPDATE_REFERENCE") == "1"

# Per-column tolerances (absolute) and why. The simulation is deterministic for one config
# and seed, but the MuJoCo contact solver and DAQP run in floating point whose last bits can
# differ between CPUs/BLAS builds; over thousands of steps of a stiff contact simulation such
# differences grow to ~1e-6 in positions and ~1e-4 N in contact forces. The tolerances sit
# one to two orders of magnitude above that and far below any change that matters:
TOL = {
    "t": 1e-9,                      # the plan's time grid: exact
    "des_x_mm": 1e-6,               # the plan (pure numpy geometry): exact up to rounding
    "des_y_mm": 1e-6,
    "pen_down": 0,                  # flags: exact
    "rich_active": 0,               # flag; see _flag_tolerance (sign changes at the edges)
    "drawn_x_mm": 5e-3,             # tracking error is ~0.03-0.4 mm; 5 um catches any controller change
    "drawn_y_mm": 5e-3,
    "f1_norich": 5e-3, "f2_norich": 5e-3, "f3_norich": 5e-3,   # forces ~6 N; 5 mN = 0.1 %
    "f1_rich": 5e-3, "f2_rich": 5e-3, "f3_rich": 5e-3,
    "xi_pred": 2e-3,                # xi* ~ 0.01-0.1 N: 2 mN
    "xi_meas": 2e-2,                # the measured contact force is noisy (solver, 0.5 ms steps): 20 mN
    # ||G_f^# w~|| ~ 2-3 N, a function of the row's geometry and w_d (feedback of ~um errors): 5 mN
    "manip_norich": 5e-3, "manip_rich": 5e-3,
}
FLAG_MISMATCH = 0.01   # rich_active may differ on <= 1 % of steps: where x_o.F_d crosses zero


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    from rich_ocp import workspace

    cfg = C.from_dict(C.deep_merge(C.merged_dict(QUICK), TILTED))
    root = tmp_path_factory.mktemp("fig78")
    workspace.run(C.load_config(QUICK), root)
    reg_p = root / "registration.json"
    dirs = {}
    for path in ("triangle", "logo"):
        d = root / "sim" / path
        d.mkdir(parents=True)
        for v in ("rich", "norich"):
            s = stage.run(cfg, d, path=path, mode="object", variant=v, registration=reg_p)
            assert s["status"] == "ok", s
        dirs[path] = d
    return cfg, root, dirs


def _compare(got: pd.DataFrame, name: str):
    ref_p = REF / f"{name}.csv"
    if UPDATE:
        got.to_csv(ref_p, index=False, float_format="%.9g")
    ref = pd.read_csv(ref_p)
    assert list(got.columns) == list(ref.columns) == writing.COLUMNS
    assert len(got) == len(ref), f"{name}: {len(got)} rows, reference {len(ref)}"
    assert (got["mode"].to_numpy() == ref["mode"].to_numpy()).all()
    for c, tol in TOL.items():
        a, b = got[c].to_numpy(float), ref[c].to_numpy(float)
        assert (np.isnan(a) == np.isnan(b)).mean() >= 1 - FLAG_MISMATCH, f"{name}.{c}: ink/NaN pattern differs"
        ok = np.isfinite(a) & np.isfinite(b)
        if c == "rich_active":
            assert (a != b).mean() <= FLAG_MISMATCH, f"{name}.rich_active differs on {(a != b).mean():.1%}"
            continue
        err = np.abs(a[ok] - b[ok])
        if c in ("f1_rich", "f2_rich", "f3_rich", "f1_norich", "f2_norich", "f3_norich", "xi_pred", "xi_meas",
                 "manip_rich"):
            # the LP may switch vertex at a RICH on/off edge: allow those few steps
            bad = err > tol
            assert bad.mean() <= FLAG_MISMATCH, f"{name}.{c}: {bad.sum()} steps beyond {tol} (max {err.max():.3g})"
        else:
            assert err.max(initial=0.0) <= tol, f"{name}.{c}: max deviation {err.max():.3g} > {tol}"


@pytest.mark.parametrize("fig,path", [("fig7", "triangle"), ("fig8", "logo")])
def test_figure_data_matches_reference(setup, fig, path):
    cfg, root, dirs = setup
    reg = Registration.load(root / "registration.json")
    data = writing.figure_data(dirs[path], paper_frame(reg, cfg), ("object",))
    _compare(data, fig)


@pytest.mark.parametrize("fig,path", [("fig7", "triangle"), ("fig8", "logo")])
def test_figure_files_and_invariants(setup, tmp_path, fig, path):
    cfg, root, dirs = setup
    mod = __import__(f"rich_ocp.figures.{fig}", fromlist=["make"])
    res = mod.make(dirs[path], root, tmp_path, cfg, ("object",))
    for ext in ("png", "pdf", "csv"):
        assert (tmp_path / f"{fig}.{ext}").stat().st_size > 1000
    data = pd.read_csv(tmp_path / f"{fig}.csv", comment="#")
    st = res["stats"]["object"]
    # the drawn path is the ink: only where the pen is down, and it follows the desired path
    ink = np.isfinite(data["drawn_x_mm"].to_numpy())
    assert not (ink & (data["pen_down"].to_numpy() == 0)).any()
    assert ink[data["pen_down"].to_numpy() == 1].mean() > 0.95
    assert st["rms_ink_error_mm"] < 0.5 and st["rms_tip_error_rich_mm"] < 0.5
    # RICH is active, xi* > 0 exactly there, and the measured reaction follows it
    act = data["rich_active"].to_numpy(bool)
    assert act.mean() > 0.05   # (on this tilted paper RICH is active almost throughout)
    assert (data["xi_pred"].to_numpy()[act] > 0).all() and (data["xi_pred"].to_numpy()[~act] == 0).all()
    assert st["xi_corr"] > 0.5
    # the annotated reduction is recomputed independently
    f = {v: data[[f"f{i}_{v}" for i in (1, 2, 3)]].to_numpy().sum(axis=1)[act].mean() for v in ("rich", "norich")}
    assert st["force_reduction_active_pct"] == pytest.approx(100 * (f["norich"] - f["rich"]) / f["norich"], rel=1e-9)


def test_render_shows_ink_at_projected_tips(setup, tmp_path):
    os.environ.setdefault("MUJOCO_GL", "egl")
    from rich_ocp.sim import render as R
    from rich_ocp.figures import fig6
    from rich_ocp.model.hand import hand_description

    cfg, root, dirs = setup
    reg = Registration.load(root / "registration.json")
    desc = hand_description(cfg)
    ft, fq, df = fig6.load_frames(dirs["triangle"], "object", "rich")
    model = R.scene_model("object", desc, reg, cfg)
    pp, n = R.paper_plane(model)
    ink = R.ink_trace(df["t"].to_numpy(), df[["tip_x", "tip_y", "tip_z"]].to_numpy(), pp, n,
                      touch_plane=reg.paper_origin)
    assert len(ink.t) > 20
    # the ink lies just above the paper's top face
    assert np.allclose((ink.xyz - pp) @ n, 0.15e-3, atol=1e-9)
    cam = fig6.closeup_camera(reg)
    W, H = 320, 240
    with R.Renderer(model, W, H, ink_radius=0.0004) as r:
        fig6.translucent(model, 0.0)        # hide hand and pen: only paper and ink remain
        r.opt.sitegroup[:] = 0              # and the pen-tip site
        with_ink = r.render(fq[-1], cam, ink).astype(int)
        without = r.render(fq[-1], cam, None).astype(int)
    px = np.round(R.project(model, None, cam, ink.xyz, W, H)).astype(int)
    inside = (px[:, 0] >= 1) & (px[:, 0] < W - 1) & (px[:, 1] >= 1) & (px[:, 1] < H - 1)
    assert inside.mean() > 0.9
    px = px[inside]
    # at the projected ink points the image is dark ink, and it is not without the ink
    # (darkest pixel of the 3x3 neighbourhood: the projection is rounded to whole pixels)
    lw, lo = with_ink.mean(axis=2), without.mean(axis=2)
    nb = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)]
    lum_ink = np.min([lw[px[:, 1] + dr, px[:, 0] + dc] for dr, dc in nb], axis=0)
    lum_paper = lo[px[:, 1], px[:, 0]]
    assert (lum_paper - lum_ink > 0.4 * lum_paper).mean() > 0.9, np.median(lum_paper - lum_ink)
    # away from the ink both images agree (ink is drawn nowhere else)
    diff = np.abs(with_ink - without).sum(axis=2) > 30
    mask = np.zeros((H, W), bool)
    for c, rr in px:
        mask[max(0, rr - 4):rr + 5, max(0, c - 4):c + 5] = True
    assert diff[~mask].mean() < 0.002
    import imageio.v2 as imageio

    imageio.imwrite(tmp_path / "render.png", with_ink.astype(np.uint8))
    assert (tmp_path / "render.png").stat().st_size > 1000
