"""fig_robustness: every controller under pushes and under model error, on one page.

Input: the robustness stage's ``pulses.csv`` and ``model_error.csv``
(:mod:`rich_ocp.study.robustness`): the hand-mode RICH LP, the OCP's plan replayed with the
object-level feedback, and the MPC re-planning from the measured state.

Left: the largest survivable pulse [N] per direction and controller (bars; hatched: a lower
bound, the search stopped there: the LP's value for the others, ``max_N`` for the LP). Right:
the model-error table, one row per case and one column per controller, each cell green when
the pen was held with all three fingertips in contact, amber when held with fewer at some
step, and red when it was lost, with the RMS tip error [mm], the fewest fingertips
in contact and the torque effort relative to the LP's on the same case.

``fig_robustness.csv`` (long format, the plotted data): ``panel`` (``pulse`` | ``model_error``),
``controller``, ``row`` (direction or case), ``value`` (largest pulse [N] or RMS tip error
[mm]), ``lower_bound`` (0/1, pulses), ``held`` (0/1, model error), ``min_fingertips``,
``effort_ratio_to_lp``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rich_ocp.figures import require, save

COLOURS = {"lp_rich": "tab:red", "ocp_replay": "tab:green", "mpc": "tab:purple"}
LABELS = {"lp_rich": "per-step RICH LP", "ocp_replay": "OCP replay", "mpc": "MPC"}


def _pulse_panel(ax, pulses, rows: list[tuple]) -> None:
    ctrls = list(dict.fromkeys(pulses["controller"]))
    dirs = list(dict.fromkeys(pulses["direction"]))
    x = np.arange(len(dirs))
    w = 0.8 / max(len(ctrls), 1)
    for j, c in enumerate(ctrls):
        t = pulses[pulses["controller"] == c].set_index("direction").reindex(dirs)
        vals = t["max_pulse_N"].to_numpy(float)
        low = (t["bound"] == "lower").to_numpy()
        bars = ax.bar(x + (j - (len(ctrls) - 1) / 2) * w, vals, w, color=COLOURS.get(c, "grey"), alpha=0.85)
        for b, lb in zip(bars, low):
            if lb:
                b.set_hatch("//")
        for d, v, lb, r in zip(dirs, vals, low, t["ratio_to_lp"].to_numpy(float)):
            rows.append(("pulse", c, d, v, int(lb), np.nan, np.nan, r))
    ax.set_xticks(x)
    ax.set_xticklabels([d.replace("_", "\n") for d in dirs], fontsize=8)
    ax.set_ylabel("largest survivable pulse [N]")
    ax.set_title("pushes: largest pulse survived (hatched: at least this, the search stopped)", fontsize=10)
    from matplotlib.patches import Patch

    handles = [Patch(color=COLOURS.get(c, "grey"), alpha=0.85, label=LABELS.get(c, c)) for c in ctrls]
    handles.append(Patch(facecolor="white", edgecolor="black", hatch="//", label="lower bound"))
    ax.legend(handles=handles, fontsize=8)
    ax.grid(axis="y", alpha=0.3)


def _model_error_panel(ax, table, rows: list[tuple]) -> None:
    from matplotlib.patches import Rectangle

    ctrls = list(dict.fromkeys(table["controller"]))
    cases = list(dict.fromkeys(table["case"]))
    lp = table[table["controller"] == "lp_rich"].set_index("case")["torque_effort_Nm2s"]
    ax.set_xlim(-0.5, len(ctrls) - 0.5)
    ax.set_ylim(len(cases) - 0.5, -0.5)
    for j, c in enumerate(ctrls):
        t = table[table["controller"] == c].set_index("case").reindex(cases)
        for i, case in enumerate(cases):
            r = t.loc[case]
            held = bool(r["held"]) if r["held"] == r["held"] else False
            e_lp = float(lp.get(case, np.nan))
            ratio = float(r["torque_effort_Nm2s"]) / e_lp if e_lp and e_lp > 0 else np.nan
            tips = int(r["min_fingertips_in_contact"])
            colour = "#f4b6b0" if not held else ("#b7e4b0" if tips >= 3 else "#f6e3a3")
            ax.add_patch(Rectangle((j - 0.48, i - 0.46), 0.96, 0.92, color=colour))
            ax.text(j, i, f"{'held' if held else str(r['status'])}\nRMS {float(r['rms_tip_error_mm']):.2f} mm, "
                    f"{int(r['min_fingertips_in_contact'])} tips\neffort {ratio:.3g} x LP",
                    ha="center", va="center", fontsize=7)
            rows.append(("model_error", c, case, float(r["rms_tip_error_mm"]), np.nan, int(held),
                         int(r["min_fingertips_in_contact"]), ratio))
    ax.set_xticks(range(len(ctrls)))
    ax.set_xticklabels([LABELS.get(c, c) for c in ctrls], fontsize=9)
    ax.set_yticks(range(len(cases)))
    ax.set_yticklabels(cases, fontsize=8)
    ax.set_title("model error, one case per row\ngreen: held, 3 fingertips; amber: held with fewer; red: lost",
                 fontsize=10)


def make(study_dir: Path, out_dir: Path, cfg) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    study_dir = require(study_dir, ("pulses.csv", "model_error.csv"), "fig_robustness", "robustness")
    pulses = pd.read_csv(study_dir / "pulses.csv")
    table = pd.read_csv(study_dir / "model_error.csv")
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(14.5, 6.2), gridspec_kw={"width_ratios": [1.1, 1.0]})
    rows: list[tuple] = []
    if len(pulses):
        _pulse_panel(a0, pulses, rows)
    else:
        a0.text(0.5, 0.5, "no pulses (rich-ocp robustness --pulses none)", ha="center", va="center")
        a0.set_axis_off()
    _model_error_panel(a1, table, rows)
    dc = cfg.disturbance
    fig.suptitle(f"Robustness in hand mode: a {float(dc.duration_s) * 1e3:g} ms pulse at the pen's {dc.point} at "
                 f"t = {float(dc.t_pulse_s):g} s (left) and a plant that differs from the model (right)", fontsize=11)
    fig.tight_layout()
    df = pd.DataFrame(rows, columns=["panel", "controller", "row", "value", "lower_bound", "held", "min_fingertips",
                                     "effort_ratio_to_lp"])
    save(fig, df, out_dir, "fig_robustness", dpi=110, float_format="%.6g")
    held = table.groupby("controller")["held"].apply(lambda s: int(s.astype(bool).sum()))
    return {"held": {str(k): int(v) for k, v in held.items()}, "cases": int(table["case"].nunique()),
            "pulses_N": {f"{r.controller}/{r.direction}": float(r.max_pulse_N) for r in pulses.itertuples()}}
