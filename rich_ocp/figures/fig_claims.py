"""fig_claims: why RICH's force saving is small, and when it is large.

Input: the claims stage's ``force_decomposition.csv`` and ``savings.csv`` (:mod:`rich_ocp.claims`).

(a) The default runs (every path and mode): the mean fingertip force's manipulation part
    ``‖G_f^# w̃‖`` and internal part ``‖N_f λ‖`` (bars; they add in squares to ``‖f‖``), with and
    without RICH, and the total force Σ‖f_i‖ (diamonds), over the RICH-active steps.
(b) RICH's effect on the default runs in per cent, ``1 − with/without``: on ``‖w̃‖`` (against
    the same run's ``‖w_d‖``; negative: ``w̃`` is larger), on the manipulation part, on the
    internal part and on the total.
(c) The sensitivity runs: RICH's saving of the total force per setting, under the paper's
    LP and the second LP at each ε (bars), the saving of the manipulation part (black ticks:
    the same for every objective, it depends only on ``w̃`` and the contacts), and the
    "much smaller" line (``claims.much_smaller_pct``). A setting where RICH is never active is
    marked "RICH inactive".
(d) The palm force against eq. (6) (``xi_decomposition.csv``, :mod:`rich_ocp.xi_balance`):
    ``corr(xi_meas, xi*)`` per RICH run on the RICH-active steps, the quasi-static ones and after
    the zero-phase low-pass to ``wrench.pos_hz``, with the claims stage's 0.9 line.
(e) What makes ``xi_meas − xi*`` in hand mode: each term's share of its variance (fingertips,
    paper, inertia, other contacts, residual; they sum to 100 %, a negative share takes up part
    of the others), RICH-active steps and low-passed, per hand-mode run.

``fig_claims.csv`` (long format, the plotted data): ``panel`` (``a`` | ``b`` | ``c``), ``run`` (path and
mode, or setting), ``variant`` (rich | norich | saving), ``objective``, ``quantity``
(``manipulation_N``, ``internal_N``, ``total_N``; in per cent ``w_tilde_vs_w_d_pct`` (here
``1 − ‖w̃‖/‖w_d‖``), ``saving_manipulation_pct``, ``saving_internal_pct``, ``saving_total_pct``), ``value``;
panels ``d`` and ``e``: ``variant`` is the subset (``rich_active``, ``quasi_static``, ``filtered``), ``quantity``
``corr`` (d) or ``share_<term>`` (e, a fraction).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rich_ocp.figures import require, save

COLOURS = {"rich": "tab:red", "norich": "tab:blue"}
LABELS = {"rich": "with RICH", "norich": "without RICH"}
OBJ_COLOURS = ["tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink"]


SHORT = {"friction.c_max": ("c_max", "N"), "paper.normal_force": ("F_n", "N"), "pen.mass": ("mass", "kg"),
         "writing.max_speed_mm_s": ("speed", "mm/s")}


def _short(name: str) -> str:
    """A setting's tick label: ``friction.c_max=2`` -> ``c_max\\n2 N``."""
    if "=" not in name:
        return name
    key, val = name.split("=", 1)
    lab, unit = SHORT.get(key, (key.split(".")[-1], ""))
    return f"{lab}\n{val} {unit}".strip()


def _default_runs(dec) -> list[tuple[str, str]]:
    """The (path, mode) pairs of the default runs, in the decomposition's order."""
    d0 = dec[dec.setting == "default"]
    return list(dict.fromkeys(zip(d0.path, d0["mode"])))


def _parts_panel(ax, dec) -> list[tuple]:
    """(a) the default runs: the manipulation and internal parts (bars) and the total force
    (diamonds), with and without RICH, over the RICH-active steps."""
    d0 = dec[dec.setting == "default"]
    runs = _default_runs(dec)
    x = np.arange(len(runs))
    w = 0.2
    rows: list[tuple] = []
    for j, v in enumerate(("rich", "norich")):
        sub = d0[d0.variant == v].set_index(["path", "mode"]).reindex(runs)
        man, inn, tot = (sub[c].to_numpy(float) for c in ("mean_manipulation_N", "mean_internal_N",
                                                           "mean_total_force_N"))
        ax.bar(x + (j - 1.5) * w, man, w, color=COLOURS[v], label=f"manipulation part ‖G_f^# w̃‖, {LABELS[v]}")
        ax.bar(x + (j + 0.5) * w, inn, w, color=COLOURS[v], alpha=0.35, hatch="..",
               label=f"internal part ‖N_f λ‖, {LABELS[v]}")
        ax.scatter(x + (j - 0.5) * 2 * w, tot, marker="D", color=COLOURS[v], edgecolors="k", zorder=3, s=30,
                   label=f"total Σ‖f_i‖, {LABELS[v]}")
        for (p, m), a, b, c in zip(runs, man, inn, tot):
            for q, val in (("manipulation_N", a), ("internal_N", b), ("total_N", c)):
                rows.append(("a", f"{p} {m}", v, "margin", q, val))
    ax.set_xticks(x)
    ax.set_xticklabels([f"{p}\n{m}" for p, m in runs])
    ax.set_ylabel("mean over RICH-active steps [N]")
    ax.set_ylim(0, 1.45 * float(np.nanmax(d0.mean_total_force_N))) if len(d0) else None
    ax.set_title("(a) the LP's fingertip forces, split: ‖f‖² = ‖f_m‖² + ‖f_i‖²", fontsize=10)
    ax.legend(fontsize=6.5, loc="upper center", ncol=2)
    ax.grid(axis="y", alpha=0.3)
    return rows


EFFECTS = [("w_tilde_vs_w_d_pct", "‖w̃‖ vs ‖w_d‖\n(−: ‖w̃‖ larger)", -1.0),
           ("saving_manipulation_pct", "manipulation\npart", 1.0), ("saving_internal_pct", "internal\npart", 1.0),
           ("saving_total_pct", "total\nΣ‖f_i‖", 1.0)]
"""Panel (b)'s quantities: ``savings.csv`` column, tick label, sign (``w̃`` against ``w_d`` is drawn as a saving)."""


def _effect_panel(ax, sav, runs: list[tuple[str, str]], much: float) -> list[tuple]:
    """(b) the default runs: RICH's effect in per cent on ``‖w̃‖``, the manipulation part, the
    internal part and the total, with the "much smaller" line."""
    s0 = sav[(sav.setting == "default")]
    wq = 0.8 / max(len(runs), 1)
    rows: list[tuple] = []
    for k, (p, m) in enumerate(runs):
        r = s0[(s0.path == p) & (s0["mode"] == m)]
        if r.empty:
            continue
        r = r.iloc[0]
        vals = [sign * float(r[q]) for q, _, sign in EFFECTS]
        ax.bar(np.arange(len(EFFECTS)) + (k - (len(runs) - 1) / 2) * wq, vals, wq, color=OBJ_COLOURS[k % 5],
               label=f"{p} {m}")
        for (q, _, sign), val in zip(EFFECTS, vals):
            rows.append(("b", f"{p} {m}", "saving", "margin", q, val))
    ax.axhline(much, color="k", ls="--", lw=1)
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xticks(np.arange(len(EFFECTS)))
    ax.set_xticklabels([lab for _, lab, _ in EFFECTS], fontsize=8)
    ax.set_ylabel("RICH's saving [%]  (1 − with / without)")
    ax.set_title("(b) RICH's effect, default runs (dashed: \"much smaller\")", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(axis="y", alpha=0.3)
    return rows


def _sensitivity_panel(ax, sav, much: float) -> tuple[list[tuple], int]:
    """(c) the sensitivity runs: RICH's saving of the total force per setting and LP objective,
    the manipulation part's (any objective), "RICH inactive" marks; returns the rows and the
    number of settings drawn."""
    ss = sav[sav.setting.astype(str).str.startswith("sensitivity: ")].copy()
    rows: list[tuple] = []
    if not len(ss):
        ax.text(0.5, 0.5, "no sensitivity runs given", ha="center", transform=ax.transAxes)
        ax.set_axis_off()
        return rows, 0
    ss["name"] = ss.setting.str.replace("sensitivity: ", "", regex=False)
    names = list(dict.fromkeys(ss.name))
    objs = list(dict.fromkeys(ss.objective))
    xb = np.arange(len(names))
    wb = 0.8 / len(objs)
    for j, o in enumerate(objs):
        s = ss[ss.objective == o].set_index("name").reindex(names)
        vals = s.saving_total_pct.to_numpy(float)
        ax.bar(xb + (j - (len(objs) - 1) / 2) * wb, np.nan_to_num(vals), wb, color=OBJ_COLOURS[j % 5],
               label=f"total force, LP objective {o}")
        for n, val in zip(names, vals):
            rows.append(("c", n, "saving", o, "saving_total_pct", val))
    man = ss.groupby("name", sort=False).saving_manipulation_pct.first().reindex(names).to_numpy(float)
    ax.scatter(xb, man, marker="_", s=500, color="k", zorder=3, label="manipulation part (any objective)")
    for n, val in zip(names, man):
        rows.append(("c", n, "saving", "any", "saving_manipulation_pct", val))
    act = ss.groupby("name", sort=False).active_fraction.first().reindex(names).to_numpy(float)
    for xi_, a in zip(xb, act):
        if a == 0:
            ax.text(xi_, 2, "RICH\ninactive", ha="center", va="bottom", fontsize=7)
    ax.axhline(much, color="k", ls="--", lw=1)
    ax.text(len(names) - 0.5, much + 1, f"\"much smaller\" ≥ {much:g} %", ha="right", fontsize=8)
    ax.set_xticks(xb)
    ax.set_xticklabels([_short(n) for n in names], fontsize=7)
    ax.set_ylabel("RICH's saving [%]  (1 − with / without)")
    ax.set_title(f"(c) sensitivity: {ss.path.iloc[0]}, {', '.join(dict.fromkeys(ss['mode']))} mode, one change at a "
                 "time", fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(axis="y", alpha=0.3)
    return rows, len(names)


def make(claims_dir: Path, out_dir: Path, cfg) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    claims_dir = require(claims_dir, ("force_decomposition.csv", "savings.csv"), "fig_claims", "claims")
    dec = pd.read_csv(claims_dir / "force_decomposition.csv")
    sav = pd.read_csv(claims_dir / "savings.csv")
    xi_path = claims_dir / "xi_decomposition.csv"
    xd = pd.read_csv(xi_path) if xi_path.is_file() else None
    much = float(cfg.claims.much_smaller_pct)
    fig = plt.figure(figsize=(17, 10.5))
    grid = fig.add_gridspec(2, 3, width_ratios=[1.1, 0.9, 1.5], height_ratios=[1.0, 0.9])
    ax, cx, bx = (fig.add_subplot(grid[0, k]) for k in range(3))
    dx, ex = fig.add_subplot(grid[1, 0:2]), fig.add_subplot(grid[1, 2])
    runs = _default_runs(dec)
    rows = _parts_panel(ax, dec) + _effect_panel(cx, sav, runs, much)
    sens_rows, n_settings = _sensitivity_panel(bx, sav, much)
    rows += sens_rows + _corr_panel(dx, xd) + _share_panel(ex, xd)
    fig.suptitle("RICH's force saving: manipulation and internal parts of the fingertip forces; the palm force "
                 "against eq. (6)", fontsize=11)
    fig.tight_layout()
    df = pd.DataFrame(rows, columns=["panel", "run", "variant", "objective", "quantity", "value"])
    save(fig, df, out_dir, "fig_claims", dpi=110, float_format="%.6g")
    return {"runs": len(runs), "settings": n_settings, "xi_runs": len(_xi_runs(xd))}


SUBSET_LABELS = {"rich_active": "RICH-active steps", "quasi_static": "quasi-static steps",
                 "filtered": "low-passed to wrench.pos_hz"}
TERM_COLOURS = {"fingertips": "tab:red", "paper": "tab:blue", "inertia": "tab:green", "other_contacts": "tab:purple",
                "residual": "tab:gray"}


def _xi_runs(xd) -> list[tuple[str, str]]:
    """The (path, mode) pairs of ``xi_decomposition.csv`` (none without it)."""
    return [] if xd is None else list(dict.fromkeys(zip(xd.path, xd["mode"])))


def _no_xi(ax) -> list[tuple]:
    ax.text(0.5, 0.5, "no xi_decomposition.csv", ha="center", transform=ax.transAxes)
    ax.set_axis_off()
    return []


def _corr_panel(ax, xd) -> list[tuple]:
    """(d) ``corr(xi_meas, xi*)`` per RICH run and subset (``xi_decomposition.csv``; None: not
    given), with the claims stage's line (:data:`rich_ocp.claims.XI_CORR_MIN`)."""
    from rich_ocp import xi_balance as X
    from rich_ocp.claims import XI_CORR_MIN

    if xd is None or not len(xd):
        return _no_xi(ax)
    runs = _xi_runs(xd)
    subsets = [s for s in X.SUBSETS if s in set(xd.subset)]
    x = np.arange(len(runs))
    w = 0.8 / max(len(subsets), 1)
    cutoff = float(xd.cutoff_hz.iloc[0])
    rows: list[tuple] = []
    for j, s in enumerate(subsets):
        sub = xd[xd.subset == s].set_index(["path", "mode"]).reindex(runs)
        vals = sub["corr"].to_numpy(float)
        lab = SUBSET_LABELS[s].replace("wrench.pos_hz", f"{cutoff:g} Hz (zero phase)")
        if s == "quasi_static":
            lab += f" (|a| <= {float(xd.quasi_static_acc_m_s2.iloc[0]):g} m/s²)"
        ax.bar(x + (j - (len(subsets) - 1) / 2) * w, vals, w, color=OBJ_COLOURS[j % 5], label=lab)
        for (p, m), v in zip(runs, vals):
            rows.append(("d", f"{p} {m}", s, "", "corr", v))
    ax.axhline(XI_CORR_MIN, color="k", ls="--", lw=1)
    ax.set_xticks(x)
    ax.set_xticklabels([f"{p}\n{m}" for p, m in runs])
    ax.set_ylim(min(0.0, float(np.nanmin(xd["corr"])) - 0.05), 1.22)
    ax.set_ylabel("corr(xi_meas, xi*)")
    ax.set_title(f"(d) the measured palm force against eq. (6)'s xi*, RICH runs (dashed: the claims stage's "
                 f"{XI_CORR_MIN:g})", fontsize=10)
    ax.legend(fontsize=7, loc="upper right", ncol=3)
    ax.grid(axis="y", alpha=0.3)
    return rows


def _share_panel(ax, xd) -> list[tuple]:
    """(e) each term's share of var(xi_meas − xi*) per hand-mode run (every run without one),
    RICH-active steps and low-passed."""
    from rich_ocp import xi_balance as X

    if xd is None or not len(xd):
        return _no_xi(ax)
    runs = _xi_runs(xd)
    subsets = [s for s in X.SUBSETS if s in set(xd.subset)]
    hand = [r for r in runs if r[1] == "hand"] or runs
    show = [s for s in ("rich_active", "filtered") if s in subsets]
    groups = [(r, s) for r in hand for s in show]
    xe = np.arange(len(groups))
    we = 0.8 / len(X.TERMS)
    rows: list[tuple] = []
    for k, t in enumerate(X.TERMS):
        vals = []
        for (p, m), s in groups:
            r = xd[(xd.path == p) & (xd["mode"] == m) & (xd.subset == s)]
            vals.append(100 * float(r[f"share_{t}"].iloc[0]) if len(r) else np.nan)
            rows.append(("e", f"{p} {m}", s, "", f"share_{t}", vals[-1] / 100))
        ax.bar(xe + (k - (len(X.TERMS) - 1) / 2) * we, vals, we, color=TERM_COLOURS[t], label=t.replace("_", " "))
    ax.axhline(0, color="k", lw=0.6)
    ax.axhline(100, color="k", ls=":", lw=0.8)
    ax.set_xticks(xe)
    ax.set_xticklabels([f"{p} {m}\n{'low-passed' if s == 'filtered' else 'RICH-active'}" for (p, m), s in groups],
                       fontsize=8)
    ax.set_ylabel("share of var(xi_meas − xi*) [%]  (sum: 100 %)")
    ax.set_title("(e) what makes xi_meas − xi*: Newton's law of the pen along x_o, measured forces", fontsize=10)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(axis="y", alpha=0.3)
    return rows
