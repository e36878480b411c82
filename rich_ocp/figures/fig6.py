"""Fig. 6: the simulated hand writing (a) the triangle and (b) the logo (offscreen MuJoCo).

For each path the last recorded pose of the run (``<mode>_<variant>_frames.npz``, by default
hand mode with RICH) is rendered with the whole ink trace (:mod:`rich_ocp.render`): top, an
overview from the pen's side of the paper (hand, pen and paper); bottom, a close-up of the
paper around the registered tip with the hand and pen drawn translucent so that the ink
is not hidden. Writes ``fig6.png``, ``fig6.pdf`` and ``fig6.csv`` (the ink points drawn:
``path, t, start, x, y, z`` [s, flag, m world] and ``paper_x_mm, paper_y_mm``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from rich_ocp.errors import UserError

OVERVIEW = dict(normal_w=0.8, lateral_w=-1.0, up_w=0.0, distance=0.27)
CLOSEUP = dict(normal_w=1.0, lateral_w=-0.25, up_w=0.25, distance=0.075)
PANEL = (800, 600)
LABELS = {"triangle": "(a) Drawing a simple triangle", "logo": "(b) Drawing the logo (\"RI\")"}


def overview_camera(reg):
    from rich_ocp.render import writing_camera

    mid = 0.5 * (np.asarray(reg.pen_tip, float) + np.asarray(reg.p_r, float))
    return writing_camera(reg, lookat=mid, **OVERVIEW)


def closeup_camera(reg):
    from rich_ocp.render import writing_camera

    return writing_camera(reg, **CLOSEUP)


def load_frames(sim_dir: Path, mode: str, variant: str):
    import pandas as pd

    sim_dir = Path(sim_dir)
    fp = sim_dir / f"{mode}_{variant}_frames.npz"
    cp = sim_dir / f"{mode}_{variant}.csv"
    for p in (fp, cp):
        if not p.exists():
            raise UserError(f"{p} does not exist (run `rich-ocp simulate --mode {mode} --variant {variant}`)")
    z = np.load(fp)
    if len(z["t"]) == 0:
        raise UserError(f"{fp} holds no recorded poses")
    df = pd.read_csv(cp, usecols=["t", "tip_x", "tip_y", "tip_z"])
    return z["t"], z["qpos"], df


def translucent(model, alpha: float = 0.3) -> None:
    """Make every geom except the paper translucent (for the close-up)."""
    pid = model.geom("paper").id
    for g in range(model.ngeom):
        if g != pid:
            model.geom_rgba[g, 3] = min(float(model.geom_rgba[g, 3]), alpha)


def _path_panels(ax_overview, ax_closeup, name: str, sim_dir: Path, reg, desc, frame, cfg, mode: str,
                 variant: str):
    """One path's column: (top) the overview and (bottom) the close-up of the run's last pose with
    the whole ink trace; returns the ink points drawn (fig6.csv's rows) and the column's numbers."""
    import pandas as pd

    from rich_ocp import render as R

    ft, fq, df = load_frames(sim_dir, mode, variant)
    model = R.scene_model(mode, desc, reg, cfg)
    pp, n = R.paper_plane(model)
    ink = R.ink_trace(df["t"].to_numpy(), df[["tip_x", "tip_y", "tip_z"]].to_numpy(), pp, n,
                      touch_plane=reg.paper_origin)
    with R.Renderer(model, *PANEL, shadows=cfg.render.figure_shadows, reflections=cfg.render.figure_shadows) as r:
        img_o = r.render(fq[-1], overview_camera(reg), ink)
        translucent(model)
        img_c = r.render(fq[-1], closeup_camera(reg), ink)
    ax_overview.imshow(img_o)
    ax_closeup.imshow(img_c)
    ax_overview.set_title(f"{LABELS.get(name, name)} — {mode} mode, {'with' if variant == 'rich' else 'without'} RICH",
                          fontsize=10)
    ax_closeup.set_title("close-up of the paper (hand and pen translucent), ink = pen-down tip trace", fontsize=8)
    for ax in (ax_overview, ax_closeup):
        ax.set_axis_off()
    loc = (ink.xyz - frame.origin) @ frame.rotation * 1e3
    rows = pd.DataFrame({"path": name, "t": ink.t, "start": ink.start.astype(int),
                         "x": ink.xyz[:, 0], "y": ink.xyz[:, 1], "z": ink.xyz[:, 2],
                         "paper_x_mm": loc[:, 0], "paper_y_mm": loc[:, 1]})
    info = {"ink_points": int(len(ink.t)), "ink_polylines": int(ink.start.sum()),
            "frames": int(len(ft)), "t_end_s": float(ft[-1])}
    return rows, info


def make(sim_dirs: dict[str, Path], workspace_dir: Path, out_dir: Path, cfg, mode: str = "hand",
         variant: str = "rich") -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from rich_ocp.hand import hand_description
    from rich_ocp.registration import Registration
    from rich_ocp.sim.inputs import paper_frame

    reg = Registration.load(Path(workspace_dir) / "registration.json")
    desc = hand_description(cfg)
    frame = paper_frame(reg, cfg)
    names: Sequence[str] = list(sim_dirs)
    fig, axes = plt.subplots(2, len(names), figsize=(6.2 * len(names), 9.6), squeeze=False)
    rows, info = [], {}
    for c, name in enumerate(names):
        r, info[name] = _path_panels(axes[0, c], axes[1, c], name, sim_dirs[name], reg, desc, frame, cfg, mode,
                                     variant)
        rows.append(r)
    fig.suptitle("Fig. 6 — dynamic simulation of robotic handwriting (MuJoCo)", fontsize=11)
    fig.tight_layout()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_dir / "fig6.png", dpi=120)
    fig.savefig(out_dir / "fig6.pdf", dpi=120)
    plt.close(fig)
    pd.concat(rows, ignore_index=True).to_csv(out_dir / "fig6.csv", index=False, float_format="%.9g")
    return {"figure": "fig6", "mode": mode, "variant": variant, "paths": info}


def video(sim_dir: Path, workspace_dir: Path, out_dir: Path, cfg, mode: str, variant: str) -> dict[str, Any]:
    """``<mode>_<variant>.mp4`` of one run (``rich-ocp render``): the overview camera, at the
    config's ``render`` frame rate, size and quality."""
    rc = cfg.render
    fps, size = float(rc.fps), (int(rc.width), int(rc.height))
    from rich_ocp import render as R
    from rich_ocp.hand import hand_description
    from rich_ocp.registration import Registration

    reg = Registration.load(Path(workspace_dir) / "registration.json")
    desc = hand_description(cfg)
    ft, fq, df = load_frames(sim_dir, mode, variant)
    model = R.scene_model(mode, desc, reg, cfg)
    pp, n = R.paper_plane(model)
    ink = R.ink_trace(df["t"].to_numpy(), df[["tip_x", "tip_y", "tip_z"]].to_numpy(), pp, n,
                      touch_plane=reg.paper_origin)
    out = Path(out_dir) / f"{mode}_{variant}.mp4"
    with R.Renderer(model, *size, shadows=rc.shadows, reflections=rc.reflections, geom_slices=rc.geom_slices) as r:
        nf = R.write_video(out, r, ft, fq, overview_camera(reg), ink, fps=fps)
    return {"video": str(out), "frames": nf, "fps": fps, "size": list(size), "ink_points": int(len(ink.t))}
