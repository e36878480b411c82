"""The stage ``rich-ocp simulate``: plan, simulate one mode and variant, write the outputs.

Outputs in ``out_dir`` (docs/data.md): ``<mode>_<variant>.csv`` (one row per control step of
the plan), ``<mode>_<variant>_summary.json``, ``<mode>_<variant>_frames.npz`` (qpos snapshots
for rendering) and ``plan.csv``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rich_ocp.core.errors import UserError

__all__ = ["run", "write_plan"]


def write_plan(plan, path: Path) -> None:
    import pandas as pd

    pd.DataFrame({
        "t": plan.t, **{f"x{a}": plan.pos[:, i] for i, a in enumerate("xyz")},
        **{f"v{a}": plan.vel[:, i] for i, a in enumerate("xyz")},
        **{f"a{a}": plan.acc[:, i] for i, a in enumerate("xyz")},
        "paper_x_mm": plan.paper_xy[:, 0], "paper_y_mm": plan.paper_xy[:, 1],
        "height_mm": plan.height_mm, "pen_down": plan.pen_down, "stroke": plan.stroke,
    }).to_csv(path, index=False, float_format="%.9g")


def run(cfg, out_dir: Path, *, path: str, mode: str, variant: str, registration: Path,
        grasp: Path | None = None, base_dir: Path = Path(".")) -> dict:
    """``rich-ocp simulate``: simulate path ``path`` in ``mode`` (object | hand) with
    ``variant`` (rich | norich); returns the summary."""
    from rich_ocp import sim
    from rich_ocp.core.io import write_json
    from rich_ocp.core.progress import Progress
    from rich_ocp.sim.inputs import load_inputs

    if mode not in ("object", "hand"):
        raise UserError(f"--mode {mode!r} is not allowed; must be one of: object, hand")
    if variant not in ("rich", "norich"):
        raise UserError(f"--variant {variant!r} is not allowed; must be one of: rich, norich")
    inputs = load_inputs(cfg, registration, grasp, path, base_dir)       # bad input fails here
    with Progress(len(inputs.plan.t), f"simulate {path} {mode} {variant}") as prog:
        try:
            sr = sim.simulate(inputs, cfg, mode=mode, rich=variant == "rich", progress=prog.update)
        except ValueError as exc:
            raise UserError(f"simulate {path} {mode}: {exc}") from None
    stem = f"{mode}_{variant}"
    # full precision: a row's xi_pred and G_f f = w̃ can be recomputed from the CSV to round-off
    sr.rows.to_csv(out_dir / f"{stem}.csv", index=False, float_format="%.17g")
    write_json(out_dir / f"{stem}_summary.json", sr.summary)
    if len(sr.frames_t):
        np.savez_compressed(out_dir / f"{stem}_frames.npz", t=sr.frames_t, qpos=sr.frames_qpos)
    write_plan(inputs.plan, out_dir / "plan.csv")
    return sr.summary
