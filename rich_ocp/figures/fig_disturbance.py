"""fig_disturbance: the largest external pulse the writing pen survives, with and without RICH.

Input: the disturbance stage's ``table.csv`` and ``trials.csv`` (:mod:`rich_ocp.disturbance`).
Top row, one panel per mode: the largest survivable pulse [N] per direction, RICH vs no RICH
(bars; a hatched bar reached the search's upper end ``max_N``). Bottom row: each trial's peak
tip deviation after the pulse against its magnitude, survived (filled) and lost (open), per
variant, for the direction with the largest RICH/no-RICH difference of that mode.

``fig_disturbance.csv`` (long format, the plotted data): ``panel`` (``max_pulse`` |
``response``), ``mode``, ``variant``, ``direction``, ``magnitude_N``, ``value`` (max pulse [N] or
peak tip deviation [mm]), ``survived`` (0/1), ``at_cap`` (0/1).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rich_ocp.figures import require, save

COLOURS = {"rich": "tab:red", "norich": "tab:blue"}
LABELS = {"rich": "with RICH", "norich": "without RICH"}


def _max_pulse_panel(ax, table, mode: str, dirs: list[str], out: dict[str, float]) -> list[tuple]:
    """Top row: one mode's largest survivable pulse per direction, RICH vs no RICH (hatched: at
    the search's upper end); fills ``out`` (``mode/variant/direction`` -> N)."""
    x = np.arange(len(dirs))
    rows: list[tuple] = []
    for j, v in enumerate(("rich", "norich")):
        t = table[(table["mode"] == mode) & (table["variant"] == v)].set_index("direction").reindex(dirs)
        vals = t["max_pulse_N"].to_numpy(float)
        cap = t["at_cap"].astype(bool).to_numpy()
        bars = ax.bar(x + (j - 0.5) * 0.38, vals, 0.38, color=COLOURS[v], label=LABELS[v], alpha=0.85)
        for b, cp in zip(bars, cap):
            if cp:
                b.set_hatch("//")
        for d, val, cp in zip(dirs, vals, cap):
            rows.append(("max_pulse", mode, v, d, np.nan, val, 1, int(cp)))
            out[f"{mode}/{v}/{d}"] = float(val)
    ax.set_xticks(x)
    ax.set_xticklabels([d.replace("_", "\n") for d in dirs], fontsize=8)
    ax.set_ylabel("largest survivable pulse [N]")
    ax.set_title(f"{mode} mode: largest pulse survived (hatched: ≥ search limit)", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return rows


def _response_panel(ax, table, trials, mode: str, dirs: list[str]) -> list[tuple]:
    """Bottom row: each trial's peak tip deviation against its magnitude, survived (filled) and
    lost (open), along the direction where the variants' limits differ most."""
    t = table[table["mode"] == mode].pivot(index="direction", columns="variant", values="max_pulse_N")
    diff = (t.get("rich", 0) - t.get("norich", 0)).abs()
    dmax = str(diff.idxmax()) if len(diff) else dirs[0]
    rows: list[tuple] = []
    for v in ("rich", "norich"):
        tr = trials[(trials["mode"] == mode) & (trials["variant"] == v) & (trials["direction"] == dmax)]
        tr = tr.sort_values("magnitude_N")
        ok = tr["status"] == "ok"
        ax.scatter(tr["magnitude_N"][ok], tr["max_tip_dev_mm"][ok], color=COLOURS[v], label=f"{LABELS[v]}: survived")
        ax.scatter(tr["magnitude_N"][~ok], tr["max_tip_dev_mm"][~ok], facecolors="none", edgecolors=COLOURS[v],
                   label=f"{LABELS[v]}: lost")
        for r in tr.itertuples():
            rows.append(("response", mode, v, dmax, r.magnitude_N, r.max_tip_dev_mm, int(r.status == "ok"), 0))
    ax.set_xlabel(f"pulse magnitude [N] ({dmax})")
    ax.set_ylabel("peak tip deviation after the pulse [mm]")
    ax.set_title(f"{mode} mode: the search along {dmax}", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return rows


def make(dist_dir: Path, out_dir: Path, cfg) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    dist_dir = require(dist_dir, ("table.csv", "trials.csv"), "fig_disturbance", "disturbance")
    table = pd.read_csv(dist_dir / "table.csv")
    trials = pd.read_csv(dist_dir / "trials.csv")
    modes = list(dict.fromkeys(table["mode"]))
    dirs = list(dict.fromkeys(table["direction"]))
    fig, axes = plt.subplots(2, len(modes), figsize=(6.4 * len(modes), 8.2), squeeze=False)
    rows: list[tuple] = []
    out: dict[str, Any] = {"max_pulse_N": {}}
    for c, mode in enumerate(modes):
        rows += _max_pulse_panel(axes[0, c], table, mode, dirs, out["max_pulse_N"])
        rows += _response_panel(axes[1, c], table, trials, mode, dirs)
    dur = float(cfg.disturbance.duration_s) * 1e3
    fig.suptitle(f"Disturbance: a {dur:g} ms force pulse at the pen's {cfg.disturbance.point} while writing "
                 f"{cfg.disturbance.path} (t = {cfg.disturbance.t_pulse_s:g} s)", fontsize=11)
    fig.tight_layout()
    df = pd.DataFrame(rows, columns=["panel", "mode", "variant", "direction", "magnitude_N", "value", "survived",
                                     "at_cap"])
    save(fig, df, out_dir, "fig_disturbance", dpi=110, float_format="%.6g")
    return out
