"""fig2: the paper's Fig. 2 measured — one constant active force and a reaction against two
constant active forces — in a minimal MuJoCo model and in the writing hand.

Input: the hypothesis stage's directory (:mod:`rich_ocp.hypothesis`, :mod:`rich_ocp.minimal_fig2`).
Top row, the minimal model (the prediction dashed over the measurement):

* (a) the slow ramp: the body's displacement against ``|f_e| / |f_f|``, per case (reaction:
  unloading, loading, across; two active forces: along, across);
* (b) pulses: the peak displacement within the window against the pulse's ``|f_e| / |f_f|``
  (log scale, displacements below 1e-4 mm drawn at 1e-4);
* (c) the wall's force on the body during the ramp while it touches (normal for unload/load,
  tangential across), against the rigid-body prediction ``|f_f| ∓ f_e`` and ``min(f_e, μ|f_f|)``.

Bottom row, the writing hand with frozen fingertip forces (the sweep):

* (d) object mode, (e) hand mode: the tip's displacement from the undisturbed frozen run after
  ``sweep_window_s`` against a constant disturbance on the palm reaction's line, into and off
  the palm, with and without the palm contact; the predicted unloading limit (the palm's force
  at the freeze, ``ξ0 / |f_f|``) and the held threshold drawn over it;
* (f) the largest pulse survived at the tip per direction (``table.csv``), every mode and
  variant.

``fig2.csv`` (long format, the plotted data): ``panel`` (a–f), ``series``, ``x`` (the abscissa:
``|f_e| / |f_f|``, or the direction's index in (f)), ``measured``, ``predicted`` (NaN where none)
and ``unit`` of the ordinate.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from rich_ocp.figures import require, save

FILES = ("minimal_ramp.csv", "minimal_pulses.csv", "minimal_table.csv", "sweep.csv", "table.csv", "summary.json")
CASE_STYLE = {
    "reaction/unload": ("tab:red", "reaction, unloading (+n)"),
    "reaction/load": ("tab:green", "reaction, loading (−n)"),
    "reaction/across": ("tab:orange", "reaction, across the line"),
    "two_active/along": ("tab:blue", "two active forces, along"),
    "two_active/across": ("tab:purple", "two active forces, across"),
}
SWEEP_STYLE = {
    ("frozen_palm", "into_palm"): ("tab:green", "-", "palm, into the palm"),
    ("frozen_palm", "off_palm"): ("tab:red", "-", "palm, off the palm"),
    ("frozen_nopalm", "into_palm"): ("tab:green", ":", "no palm, into_palm"),
    ("frozen_nopalm", "off_palm"): ("tab:red", ":", "no palm, off_palm"),
}
FLOOR_MM = 1e-4


def _ramp_panel(ax, ramp, mc) -> list[tuple]:
    """(a) the slow ramp: the body's displacement against |f_e| / |f_f|, measured and predicted."""
    hold, ymax = float(mc.hold_mm), 1.0
    rows: list[tuple] = []
    for case, (col, lab) in CASE_STYLE.items():
        r = ramp[ramp["case"] == case]
        ax.plot(r["ratio"], r["disp_mm"], color=col, lw=2.2, alpha=0.75, label=lab)
        ax.plot(r["ratio"], r["pred_disp_mm"], color="k", lw=0.9, ls="--")
        rows += [("a", case, x, m, p, "mm") for x, m, p in zip(r["ratio"], r["disp_mm"], r["pred_disp_mm"])]
    ax.plot([], [], color="k", lw=0.9, ls="--", label="prediction (rigid body, Coulomb)")
    ax.axhline(hold, color="0.5", lw=0.8, ls=":")
    ax.text(float(mc.ramp_to), hold, f" held ≤ {hold:g} mm", va="bottom", ha="right", fontsize=7, color="0.4")
    for x, lab in ((1.0, "|f_f|"), (float(mc.mu), "μ|f_f|")):
        ax.axvline(x, color="0.6", lw=0.8, ls="-.")
        ax.text(x, ymax * 0.97, lab, rotation=90, va="top", ha="right", fontsize=8, color="0.3")
    ax.set_ylim(-0.02 * ymax, ymax)
    ax.set_xlim(0, float(mc.ramp_to))
    ax.set_xlabel("|f_e| / |f_f| (slow ramp)")
    ax.set_ylabel("displacement of the body [mm]")
    ax.set_title(f"(a) slow ramp over {mc.ramp_s:g} s: measured (solid), predicted (dashed)", fontsize=10)
    ax.legend(fontsize=7, loc="center right")
    ax.grid(alpha=0.3)
    return rows


def _pulse_panel(ax, pulses, mtab, mc) -> list[tuple]:
    """(b) pulses: the peak displacement against the pulse's |f_e| / |f_f|, with each case's
    predicted limit and largest held pulse (``minimal_table.csv``)."""
    rows: list[tuple] = []
    for case, (col, lab) in CASE_STYLE.items():
        p = pulses[pulses["case"] == case]
        ax.plot(p["ratio"], np.maximum(p["peak_disp_mm"], FLOOR_MM), "o", ms=3.5, color=col, label=lab)
        ax.plot(p["ratio"], np.maximum(p["pred_peak_mm"], FLOOR_MM), color=col, lw=0.9, ls="--")
        rows += [("b", case, x, m, q, "mm") for x, m, q in zip(p["ratio"], p["peak_disp_mm"], p["pred_peak_mm"])]
    ax.axhline(float(mc.hold_mm), color="0.5", lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_ylim(FLOOR_MM * 0.7, None)
    ax.set_xlabel(f"pulse |f_e| / |f_f| ({mc.pulse_s * 1e3:g} ms)")
    ax.set_ylabel(f"peak displacement within {mc.window_s:g} s [mm]")
    ax.set_title("(b) pulses: markers measured, dashed predicted", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    lines = []
    for r in mtab.itertuples():
        lim = "∞" if not math.isfinite(r.predicted_limit) else f"{r.predicted_limit:g}"
        lines.append(f"{r.case}: limit {lim}, held ≤ {r.pulse_held_measured:g} (pred. {r.pulse_held_predicted:g})")
    ax.text(0.98, 0.03, "\n".join(lines), transform=ax.transAxes, ha="right", va="bottom", fontsize=6.5,
            bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.9))
    return rows


def _reaction_panel(ax, ramp, mc) -> list[tuple]:
    """(c) the wall's force on the body during the ramp while it is held, against the rigid-body
    prediction ``|f_f| ∓ f_e`` (normal) and ``min(f_e, μ|f_f|)`` (friction)."""
    F, hold = float(mc.force_N), float(mc.hold_mm)
    rows: list[tuple] = []
    for case, kind in (("reaction/unload", "normal"), ("reaction/load", "normal"), ("reaction/across", "tangential")):
        col, lab = CASE_STYLE[case]
        r = ramp[(ramp["case"] == case) & (ramp["disp_mm"] <= hold)]
        x = r["ratio"].to_numpy()
        meas = r[f"{kind}_N"].to_numpy() / F
        if case == "reaction/unload":
            pred = np.maximum(0.0, 1.0 - x)
        elif case == "reaction/load":
            pred = 1.0 + x
        else:
            pred = np.minimum(x, float(mc.mu))
        ax.plot(x, meas, color=col, lw=2.2, alpha=0.75, label=f"{lab}: {'normal' if kind == 'normal' else 'friction'}")
        ax.plot(x, pred, color="k", lw=0.9, ls="--")
        rows += [("c", case, a, m, q, "1/|f_f|") for a, m, q in zip(x, meas, pred)]
    ax.plot([], [], color="k", lw=0.9, ls="--", label="|f_f| ∓ f_e, min(f_e, μ|f_f|)")
    ax.set_xlim(0, float(mc.ramp_to))
    ax.set_xlabel("|f_e| / |f_f| (slow ramp)")
    ax.set_ylabel("the wall's force on the body / |f_f|")
    ax.set_title("(c) the wall's reaction cancels f_e while the body is held", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return rows


def _sweep_panel(ax, sweep, mode: str, panel: str, hc) -> tuple[list[tuple], float | None]:
    """(d) object mode or (e) hand mode: the frozen grip's tip displacement under a constant
    disturbance on the palm's line, into and off the palm, with and without the palm contact;
    returns the rows and the predicted unloading limit ``ξ0 / |f_f|`` (None: not drawn)."""
    rows: list[tuple] = []
    s = sweep[sweep["mode"] == mode]
    if s.empty:
        ax.text(0.5, 0.5, f"{mode} mode not in hypothesis.modes", ha="center", transform=ax.transAxes)
        ax.set_axis_off()
        return rows, None
    xi_lim = None
    for (var, d), (col, ls, lab) in SWEEP_STYLE.items():
        q = s[(s["variant"] == var) & (s["direction"] == d)]
        if q.empty:
            continue
        pred = q["predicted_limit_N"].to_numpy(float) / q["f_active_N"].to_numpy(float)
        ax.plot(q["ratio"], np.maximum(q["rel_disp_mm"], FLOOR_MM), marker="o", ms=3.5, color=col, ls=ls, label=lab)
        rows += [(panel, f"{mode}/{var}/{d}", x, m, pr, "mm") for x, m, pr in zip(q["ratio"], q["rel_disp_mm"], pred)]
        if var == "frozen_palm" and d == "off_palm" and np.isfinite(pred).all():
            xi_lim = float(pred[0])
    ax.axhline(float(hc.hold_mm), color="0.5", lw=0.8, ls=":")
    ax.text(0.01, float(hc.hold_mm), f"held ≤ {hc.hold_mm:g} mm", transform=ax.get_yaxis_transform(),
            va="bottom", fontsize=7, color="0.4")
    if xi_lim is not None:
        ax.axvline(xi_lim, color="tab:red", lw=0.9, ls="--")
        ax.text(xi_lim, 0.97, f"  ξ0 = {xi_lim:.2f}|f_f|: the palm's force at the freeze\n  (predicted "
                "unloading limit)", transform=ax.get_xaxis_transform(), va="top", ha="left", fontsize=7.5,
                color="tab:red")
    fa = float(s["f_active_N"].iloc[0])
    ax.set_yscale("log")
    ax.set_ylim(FLOOR_MM * 0.7, None)
    ax.set_xlabel(f"constant f_e on the palm contact's normal / |f_f|  (|f_f| = {fa:.3f} N)")
    ax.set_ylabel(f"tip displacement vs undisturbed after {hc.sweep_window_s * 1e3:g} ms [mm]")
    ax.set_title(f"({panel}) {mode} mode, frozen fingertip forces: held into the palm, up to ξ0 off it", fontsize=10)
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3, which="both")
    return rows, xi_lim


def _pulse_table_panel(fig, ax, table, hc) -> list[tuple]:
    """(f) the largest pulse survived at the tip per direction (``table.csv``), every mode and
    variant, as a log-scaled map."""
    rows: list[tuple] = []
    dirs = list(dict.fromkeys(table["direction"]))
    keys = list(dict.fromkeys(zip(table["mode"], table["variant"])))
    M = np.full((len(keys), len(dirs)), np.nan)
    for r in table.itertuples():
        M[keys.index((r.mode, r.variant)), dirs.index(r.direction)] = r.max_pulse_N
    vmax = float(hc.max_N)
    im = ax.imshow(np.log10(np.maximum(M, 0.01)), cmap="viridis", vmin=-2, vmax=math.log10(vmax), aspect="auto")
    for i in range(len(keys)):
        for k in range(len(dirs)):
            v = M[i, k]
            ax.text(k, i, "≥10" if v >= vmax else f"{v:.2g}", ha="center", va="center", fontsize=7,
                    color="w" if v < 0.3 * vmax else "k")
            rows.append(("f", f"{keys[i][0]}/{keys[i][1]}/{dirs[k]}", float(k), float(v), float("nan"), "N"))
    ax.set_xticks(range(len(dirs)))
    ax.set_xticklabels([d.replace("_", "\n") for d in dirs], fontsize=7.5)
    ax.set_yticks(range(len(keys)))
    ax.set_yticklabels([f"{m}: {v}" for m, v in keys], fontsize=7.5)
    cb = fig.colorbar(im, ax=ax, fraction=0.04)
    cb.set_label("log10 largest pulse [N]", fontsize=8)
    ax.set_title(f"(f) largest {hc.duration_s * 1e3:g} ms pulse at the {hc.point} survived [N] "
                 f"({hc.window_s:g} s, the modes' criteria)", fontsize=9.5)
    return rows


def make(hyp_dir: Path, out_dir: Path, cfg) -> dict[str, Any]:
    import json

    hyp_dir = require(hyp_dir, FILES, "fig2", "hypothesis")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    ramp = pd.read_csv(hyp_dir / "minimal_ramp.csv")
    mtab = pd.read_csv(hyp_dir / "minimal_table.csv")
    summary = json.loads((hyp_dir / "summary.json").read_text())
    mc, hc = cfg.hypothesis.minimal, cfg.hypothesis
    fig, axes = plt.subplots(2, 3, figsize=(16.5, 9.6))
    out: dict[str, Any] = {}
    rows = _ramp_panel(axes[0, 0], ramp, mc)
    rows += _pulse_panel(axes[0, 1], pd.read_csv(hyp_dir / "minimal_pulses.csv"), mtab, mc)
    rows += _reaction_panel(axes[0, 2], ramp, mc)
    sweep = pd.read_csv(hyp_dir / "sweep.csv")
    for j, (mode, panel) in enumerate((("object", "d"), ("hand", "e"))):
        r, xi_lim = _sweep_panel(axes[1, j], sweep, mode, panel, hc)
        rows += r
        if (sweep["mode"] == mode).any():
            out[f"xi0_ratio_{mode}"] = xi_lim
    rows += _pulse_table_panel(fig, axes[1, 2], pd.read_csv(hyp_dir / "table.csv"), hc)
    fig.suptitle("Fig. 2: one constant active force and a reaction hold against a disturbance up to |f_f| "
                 "(unloading) or any (loading); two constant active forces hold against none", fontsize=11.5)
    fig.tight_layout()
    df = pd.DataFrame(rows, columns=["panel", "series", "x", "measured", "predicted", "unit"])
    save(fig, df, out_dir, "fig2", dpi=110)
    out["minimal"] = {r.case: {"pulse_held_measured": r.pulse_held_measured,
                               "pulse_held_predicted": r.pulse_held_predicted} for r in mtab.itertuples()}
    out["f_active_N"] = summary.get("f_active_N", {})
    return out
