"""The summary figure of a parameter sweep (rich_ocp/sweep.py).

One swept key: four line panels over its values: (a) the optimal ``Q_g`` with and without
RICH, (b) the mean ``Q_g`` over the samples non-degenerate both ways, with and without
RICH, (c) the RICH gain in percent (of the mean and of the optimum), (d) the counts: kept
samples and samples non-degenerate with and without RICH.

Two or more swept keys: heatmaps over the first two keys (rows: the first key's values,
columns: the second's), one column of panels per quantity (the optimal ``Q_g`` with RICH,
without RICH, the RICH gain of the mean ``Q_g`` in percent, the kept samples) and one row of
panels per combination of the other keys' values; each cell is annotated with its value and
each quantity has one colour scale over all its panels. Degenerate points (no
non-degenerate sample) are grey and marked n/a.

Writes ``summary.png``, ``summary.pdf`` and ``summary_plot.csv`` (long format: ``panel,
quantity, facet, point``, the swept keys, ``value``: every value the figure plots).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

RICH_C = "tab:blue"
NORICH_C = "0.45"

HEATMAPS = (  # (column of summary.csv, title, colour map)
    ("q_g_opt", "optimal $Q_g$, RICH", "viridis"),
    ("q_g_opt_norich", "optimal $Q_g$, no RICH", "viridis"),
    ("rich_gain_percent", "RICH gain of mean $Q_g$ [%]", "RdBu"),
    ("kept", "kept samples", "cividis"),
)
LINES = (  # panel -> [(column, label, colour, style)]
    ("a", "optimal $Q_g$", [("q_g_opt", "RICH", RICH_C, "-"), ("q_g_opt_norich", "no RICH", NORICH_C, "--")]),
    ("b", "mean $Q_g$ (non-degenerate both ways)",
     [("mean_q_g_both", "RICH", RICH_C, "-"), ("mean_q_g_norich_both", "no RICH", NORICH_C, "--")]),
    ("c", "RICH gain [%]", [("rich_gain_percent", "of the mean $Q_g$", RICH_C, "-"),
                            ("q_g_opt_gain_percent", "of the optimal $Q_g$", "tab:orange", "--")]),
    ("d", "samples", [("kept", "kept", "k", "-"), ("n_nondegenerate", "non-degenerate, RICH", RICH_C, "-"),
                      ("n_nondegenerate_norich", "non-degenerate, no RICH", NORICH_C, "--")]),
)


def _label(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _fmt(x: float) -> str:
    if not math.isfinite(x):
        return "n/a"
    if abs(x) >= 1000 or float(x).is_integer():
        return f"{x:.0f}"
    return f"{x:.3g}"


def _ordered(values) -> list:
    """The distinct values in first-seen order (the grid's order)."""
    out: list = []
    for v in values:
        if v not in out:
            out.append(v)
    return out


def plot_data(df, keys: list[str]):
    """The long table of summary_plot.csv: one row per plotted value."""
    import pandas as pd

    rows = []
    if len(keys) == 1:
        for panel, _, series in LINES:
            for col, _, _, _ in series:
                for _, r in df.iterrows():
                    rows.append({"panel": panel, "quantity": col, "facet": "", "point": r["point"],
                                 keys[0]: r[keys[0]], "value": float(r[col])})
    else:
        for (col, _, _), panel in zip(HEATMAPS, "abcd"):
            for _, r in df.iterrows():
                facet = ", ".join(f"{k} = {_label(r[k])}" for k in keys[2:])
                rows.append({"panel": panel, "quantity": col, "facet": facet, "point": r["point"],
                             **{k: r[k] for k in keys}, "value": float(r[col])})
    return pd.DataFrame(rows, columns=["panel", "quantity", "facet", "point", *keys, "value"])


def _line_panel(ax, df, key: str, panel: str, title: str, series) -> None:
    """One line panel of a one-key sweep: each series of ``LINES`` over the key's values."""
    xs = df[key].tolist()
    numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)
    pos = np.asarray(xs, float) if numeric else np.arange(len(xs))
    for col, lab, colour, style in series:
        ax.plot(pos, df[col].to_numpy(float), style, marker="o", color=colour, label=lab)
    ax.set_title(f"({panel}) {title}", fontsize=10)
    ax.set_xlabel(key)
    if not numeric or len(xs) <= 8:
        ax.set_xticks(pos, [_label(x) for x in xs])
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def _lines(plt, df, key: str):
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), constrained_layout=True)
    for ax, (panel, title, series) in zip(axes.flat, LINES):
        _line_panel(ax, df, key, panel, title, series)
    axes[1, 0].axhline(0.0, color="k", lw=0.6)
    return fig


def _norm(col: str, vals: np.ndarray):
    """One quantity's colour scale over all its panels (the RICH gain centred on 0)."""
    from matplotlib import colors

    fin = vals[np.isfinite(vals)]
    if col == "rich_gain_percent":
        m = float(np.max(np.abs(fin))) if fin.size else 1.0
        return colors.TwoSlopeNorm(0.0, -max(m, 1e-9), max(m, 1e-9))
    lo, hi = (float(fin.min()), float(fin.max())) if fin.size else (0.0, 1.0)
    return colors.Normalize(lo, hi if hi > lo else lo + 1e-12)


def _heatmap_panel(ax, df, keys: list[str], facet: tuple, j: int, cm, norm):
    """Panel ``j`` of ``HEATMAPS`` for one facet (the other keys' values): the quantity over the
    first two keys, each cell annotated; returns the image (for the column's colour bar)."""
    (col, title, cmap), (k0, k1, rest) = HEATMAPS[j], (keys[0], keys[1], keys[2:])
    v0, v1 = _ordered(df[k0].tolist()), _ordered(df[k1].tolist())
    grid = np.full((len(v0), len(v1)), np.nan)
    for _, r in df.iterrows():
        if tuple(r[k] for k in rest) == facet:
            grid[v0.index(r[k0]), v1.index(r[k1])] = float(r[col])
    im = ax.imshow(np.ma.masked_invalid(grid), cmap=cm, norm=norm, aspect="auto", origin="lower")
    for a in range(len(v0)):
        for b in range(len(v1)):
            x = grid[a, b]
            if not math.isfinite(x):
                txt_c = "k"
            elif cmap == "RdBu":
                txt_c = "w" if abs(float(norm(x)) - 0.5) > 0.35 else "k"
            else:
                txt_c = "w" if float(norm(x)) < 0.45 else "k"
            ax.text(b, a, _fmt(x), ha="center", va="center", fontsize=8, color=txt_c)
    ax.set_xticks(range(len(v1)), [_label(v) for v in v1], fontsize=8)
    ax.set_yticks(range(len(v0)), [_label(v) for v in v0], fontsize=8)
    ax.set_xlabel(k1, fontsize=8)
    ax.set_ylabel(k0, fontsize=8)
    head = f"({'abcd'[j]}) {title}"
    if rest:
        head += "\n" + ", ".join(f"{k} = {_label(v)}" for k, v in zip(rest, facet))
    ax.set_title(head, fontsize=9)
    return im


def _heatmaps(plt, df, keys: list[str]):
    rest = keys[2:]
    nv0, nv1 = len(_ordered(df[keys[0]].tolist())), len(_ordered(df[keys[1]].tolist()))
    facets = _ordered([tuple(r[k] for k in rest) for _, r in df.iterrows()]) if rest else [()]
    nrow, ncol = len(facets), len(HEATMAPS)
    cw = max(2.6, 0.75 * nv1 + 1.6)
    rh = max(2.2, 0.45 * nv0 + 1.3)
    fig, axes = plt.subplots(nrow, ncol, figsize=(cw * ncol, rh * nrow + 0.6), squeeze=False,
                             constrained_layout=True)
    for j, (col, _, cmap) in enumerate(HEATMAPS):
        norm = _norm(col, df[col].to_numpy(float))
        cm = plt.get_cmap(cmap).copy()
        cm.set_bad("0.85")
        im = None
        for i, facet in enumerate(facets):
            im = _heatmap_panel(axes[i, j], df, keys, facet, j, cm, norm)
        fig.colorbar(im, ax=axes[:, j].tolist(), shrink=0.9, pad=0.02)
    return fig


def make(df, keys: list[str], out_dir: Path) -> dict:
    """Draw the summary of a sweep (`df` = summary.csv, `keys` the swept keys in grid order)
    into ``out_dir``: summary.png, summary.pdf, summary_plot.csv."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    fig = _lines(plt, df, keys[0]) if len(keys) == 1 else _heatmaps(plt, df, keys)
    n = len(df)
    fig.suptitle(f"grasp quality over the sweep of {', '.join(keys)} ({n} point{'s' if n != 1 else ''})", fontsize=11)
    fig.savefig(out_dir / "summary.png", dpi=120)
    fig.savefig(out_dir / "summary.pdf")
    plt.close(fig)
    data = plot_data(df, keys)
    data.to_csv(out_dir / "summary_plot.csv", index=False, float_format="%.10g", na_rep="nan")
    return {"png": out_dir / "summary.png", "rows": len(data)}
