"""Plotting a plan on the paper (matplotlib axes passed in; no figure creation, no I/O)."""

from __future__ import annotations

import numpy as np

from rich_ocp.paths.timing import PathPlan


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
