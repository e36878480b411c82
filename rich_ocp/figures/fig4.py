"""Fig. 4: the common-workspace search (paper Sec. III-A).

(a) the hand at its home configuration (all joints 0), (b) the uniform workspace samples of
the writing fingers, (c) the registered pen in the common workspace (cells, centroid, p_r),
(d) the nominal finger configuration on the pen. Geometry is drawn from the compiled MuJoCo
model (``rich_ocp.hand.build_spec``). Writes ``fig4.png``, ``fig4.pdf`` and ``fig4.csv``
(long format: ``panel, kind, finger, x_mm, y_mm, z_mm``: every point the figure plots,
with the samples thinned exactly as drawn).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rich_ocp.registration import Registration

from pathlib import Path

import numpy as np

from rich_ocp.figures import save

from rich_ocp.figures.draw3d import MM, draw_geoms, set_equal

FINGER_COLOURS = {"thumb": "tab:red", "index": "tab:green", "middle": "tab:blue", "ring": "tab:gray"}
MAX_SAMPLES_DRAWN = 2500  # per finger, deterministic thinning for legibility


def scene_model(desc, reg: Registration):
    """Compile hand + registered pen + paper, exactly as results/hand/scene.xml."""
    from rich_ocp.hand import build_spec, scene_options_from_registration

    spec = build_spec(desc, scene_options_from_registration(reg))
    return spec, spec.compile()


def _set_q(model, data, desc, fingers, Q):
    import mujoco

    from rich_ocp.hand import joint_qpos_adr

    for f, q in zip(fingers, Q):
        data.qpos[joint_qpos_adr(model, desc, [f])] = q
    mujoco.mj_kinematics(model, data)


def _points(panel: str, kind: str, finger: str, P) -> list[tuple]:
    """fig4.csv rows: one per point of ``P`` (m, drawn in mm)."""
    P = np.atleast_2d(np.asarray(P, float)) * MM
    return [(panel, kind, finger, *p) for p in P]


def _home_panel(ax, model, data, desc, reg: Registration) -> list[tuple]:
    """(a) the hand at its home configuration (all joints 0), its fingertips and ``p_r``."""
    import mujoco

    hand_geoms = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(model.ngeom)]
    hand_geoms = [n for n in hand_geoms if n and not n.startswith("pen") and n != "paper"]
    _set_q(model, data, desc, desc.finger_names, [np.zeros(4)] * 4)
    draw_geoms(ax, model, data, names=hand_geoms, alpha=0.85)
    tips, rows = [], []
    for f in desc.finger_names:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{f}_tip")
        tips.append(data.geom_xpos[gid].copy())
        rows += _points("a", "fingertip_home", f, data.geom_xpos[gid])
    rows += _points("a", "p_r", "", reg.p_r)
    ax.scatter(*np.asarray(reg.p_r) * MM, color="orange", s=40, marker="*", label="$p_r$ (internal contact)")
    set_equal(ax, np.vstack([np.asarray(tips), [[0, 0, 0]], [[0, 0, 0.24]]]) * MM)
    ax.set_title("(a) Robot hand in home configuration")
    ax.legend(loc="upper left", fontsize=8)
    ax.view_init(elev=20, azim=-60)
    return rows


def _samples_panel(ax, model, data, desc, fingers, samples, step_deg: float) -> list[tuple]:
    """(b) the writing fingers' uniform workspace samples (thinned to ``MAX_SAMPLES_DRAWN``)."""
    allp, rows = [], []
    for f in fingers:
        P = samples.loc[samples.finger == f, ["x", "y", "z"]].to_numpy()
        stride = max(1, int(np.ceil(len(P) / MAX_SAMPLES_DRAWN)))
        Pd = P[::stride]
        allp.append(Pd)
        rows += _points("b", "sample", f, Pd)
        ax.scatter(*(Pd * MM).T, s=1.0, alpha=0.35, color=FINGER_COLOURS[f], label=f"{f} ({len(P)} samples)")
    _set_q(model, data, desc, desc.finger_names, [np.zeros(4)] * 4)
    draw_geoms(ax, model, data, names=["palm_box", "internal_link"], alpha=0.3)
    set_equal(ax, np.vstack(allp) * MM)
    ax.set_title(f"(b) Uniform workspace samples (step {step_deg:g}°)")
    ax.legend(loc="upper left", fontsize=8, markerscale=6)
    ax.view_init(elev=20, azim=-60)
    return rows


def _common_panel(ax, model, data, desc, reg: Registration, cells, cell_mm: float) -> list[tuple]:
    """(c) the common workspace's cells, their centroid, ``p_r`` and the pen registered through them."""
    C = cells[["x", "y", "z"]].to_numpy()
    rows = _points("c", "common_cell", "", C)
    ax.scatter(*(C * MM).T, s=18, marker="s", color="purple", alpha=0.6,
               label=f"common cells ({len(C)}, {cell_mm:g} mm)")
    c = np.asarray(reg.workspace_center)
    rows += _points("c", "workspace_center", "", c)
    ax.scatter(*(c * MM), color="k", s=60, marker="x", label="centroid")
    rows += _points("c", "p_r", "", reg.p_r)
    ax.scatter(*np.asarray(reg.p_r) * MM, color="orange", s=60, marker="*", label="$p_r$")
    tip, back = np.asarray(reg.pen_tip), np.asarray(reg.pen_back)
    rows += _points("c", "pen_axis", "", np.vstack([tip, back]))
    ax.plot(*np.vstack([tip, back]).T * MM, "k--", lw=0.8)
    _set_q(model, data, desc, reg.fingers, reg.nominal_q)
    draw_geoms(ax, model, data, names=["pen_body", "pen_tip_geom", "pen_cone", "palm_box", "internal_link"], alpha=0.35)
    set_equal(ax, np.vstack([C, tip, back, reg.p_r]) * MM)
    ax.set_title("(c) Pen registered through $p_r$ and the common-workspace centre")
    ax.legend(loc="upper left", fontsize=8)
    ax.view_init(elev=25, azim=-35)
    return rows


def _nominal_panel(ax, model, data, desc, reg: Registration) -> list[tuple]:
    """(d) the nominal finger configuration on the pen (the ring finger curled out of the way)."""
    import mujoco

    _set_q(model, data, desc, reg.fingers, reg.nominal_q)
    ring_home = np.array([0.0, 1.4, 1.4, 1.0])  # curled out of the way, only for drawing
    adr = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)]
           for j in desc.finger("ring").joint_names]
    data.qpos[adr] = ring_home
    mujoco.mj_kinematics(model, data)
    draw_geoms(ax, model, data, skip=["paper"], alpha=0.8)
    P = np.asarray(reg.nominal_contacts)
    rows = []
    for f, p in zip(reg.fingers, P):
        rows += _points("d", "nominal_contact", f, p)
        ax.scatter(*(p * MM), color=FINGER_COLOURS[f], s=50, edgecolor="k", depthshade=False, label=f"{f} contact")
    ax.scatter(*np.asarray(reg.p_r) * MM, color="orange", s=60, marker="*", label="$p_r$")
    tip, back = np.asarray(reg.pen_tip), np.asarray(reg.pen_back)
    set_equal(ax, np.vstack([P, tip, back, reg.p_r, [[0, 0.05, 0.02]]]) * MM)
    ax.set_title("(d) Nominal finger configuration for the pen")
    ax.legend(loc="upper left", fontsize=8)
    ax.view_init(elev=35, azim=-20)
    return rows


def make(workspace_dir: Path, out_dir: Path, cfg) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import mujoco
    import pandas as pd

    from rich_ocp.hand import hand_description
    from rich_ocp.registration import Registration

    workspace_dir = Path(workspace_dir)
    reg = Registration.load(workspace_dir / "registration.json")
    samples = pd.read_csv(workspace_dir / "samples.csv")
    cells = pd.read_csv(workspace_dir / "common_cells.csv")
    desc = hand_description(cfg)
    spec, model = scene_model(desc, reg)
    data = mujoco.MjData(model)
    fig = plt.figure(figsize=(13, 11))
    rows = _home_panel(fig.add_subplot(2, 2, 1, projection="3d"), model, data, desc, reg)
    rows += _samples_panel(fig.add_subplot(2, 2, 2, projection="3d"), model, data, desc, reg.fingers, samples,
                           cfg.workspace.step_deg)
    rows += _common_panel(fig.add_subplot(2, 2, 3, projection="3d"), model, data, desc, reg, cells,
                          cfg.workspace.cell_mm)
    rows += _nominal_panel(fig.add_subplot(2, 2, 4, projection="3d"), model, data, desc, reg)
    fig.suptitle(f"Fig. 4 — common workspace search ({desc.name})", fontsize=13)
    fig.tight_layout()
    df = pd.DataFrame(rows, columns=["panel", "kind", "finger", "x_mm", "y_mm", "z_mm"])
    save(fig, df, out_dir, "fig4", dpi=130, float_format="%.10g")
    return {"figure": str(Path(out_dir) / "fig4.png"), "points": len(df)}
