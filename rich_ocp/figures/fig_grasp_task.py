"""fig_grasp_task: does the static grasp quality Q_g predict the cost of writing?

Input: the grasp-task study's ``table.csv`` and ``summary.json`` (:mod:`rich_ocp.grasp_task`).
One column per path of ``grasp_task.paths``. Top row (a, b, ...): ``Q_g`` (eq. 14) of each
studied grasp against the OCP's torque effort ``∫‖τ‖²dt``; bottom row: against the hand-mode
RICH LP's. Circles: the grasps of largest ``Q_g``; triangles: the random holdable ones; open markers:
grasps that miss the task optimum's constraint (a run failed, or the smallest friction margin
is below ``grasp_task.min_margin_N``). The star is the ``Q_g`` optimum (the grasp stage's), the
red ring the task optimum (least OCP effort summed over the paths among the feasible grasps),
the dashed ring the task optimum of that path alone when it is another grasp. Each panel's
title gives Spearman's ρ of ``Q_g`` with its effort (``spearman.csv``). Runs that failed have no
effort and are not drawn (counted in the title).

``fig_grasp_task.csv`` (the plotted data): ``panel`` (``a``, ``b``, ...: row-major), ``path``, ``quantity``
(``ocp_torque_effort_Nm2s`` | ``lp_torque_effort_Nm2s``), ``point``, ``role``, ``sample_id``,
``rank``, ``q_g``, ``value`` [N² m² s], ``feasible``, ``q_g_optimum``, ``task_optimum``,
``task_optimum_path`` (0/1).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from rich_ocp.figures import require, save

__all__ = ["make", "plot_data"]

ROWS = (("ocp_torque_effort_Nm2s", "OCP (planned)"), ("lp_torque_effort_Nm2s", "hand-mode RICH LP"))
ROLE_STYLE = {"top": ("o", "tab:blue", "largest Q_g"), "random": ("^", "tab:orange", "random holdable")}


def plot_data(table, summary: dict[str, Any]):
    """The long table the figure draws (module docstring), from ``table.csv`` and ``summary.json``."""
    import pandas as pd

    mcol = summary["margin_column"]
    thr = float(summary["min_margin_N"])
    feas_pt = {}
    for pid, g in table.groupby("point", sort=False):
        feas_pt[pid] = bool(((g["ocp_success"] == 1) & (g["lp_status"] == "ok") & (g[mcol] >= thr)).all()
                            and len(g) == len(summary["paths"]))
    to = (summary.get("overall") or {}).get("task_optimum") or {}
    rows = []
    paths = list(summary["paths"])
    for i, (col, _) in enumerate(ROWS):
        for j, path in enumerate(paths):
            panel = _letter(i, j, len(paths))
            tp = (summary["per_path"].get(path) or {}).get("task_optimum") or {}
            t = table[table["path"] == path]
            ok = (t["ocp_success"] == 1) if col.startswith("ocp") else (t["lp_status"] == "ok")
            for r, good in zip(t.itertuples(index=False), ok.to_numpy(bool)):
                v = float(getattr(r, col))
                if not (good and math.isfinite(v)):
                    continue
                rows.append({"panel": panel, "path": path, "quantity": col, "point": r.point, "role": r.role,
                             "sample_id": int(r.sample_id), "rank": int(r.rank), "q_g": float(r.q_g), "value": v,
                             "feasible": int(feas_pt[r.point]), "q_g_optimum": int(r.rank == 1),
                             "task_optimum": int(r.point == to.get("point")),
                             "task_optimum_path": int(r.point == tp.get("point"))})
    return pd.DataFrame(rows, columns=["panel", "path", "quantity", "point", "role", "sample_id", "rank", "q_g",
                                       "value", "feasible", "q_g_optimum", "task_optimum", "task_optimum_path"])


def _letter(i: int, j: int, n_cols: int) -> str:
    """Panel letter, row-major: (a), (b), ... along the first row, then the second."""
    return "abcdefghijklmnopqrstuvwxyz"[i * n_cols + j]


def _rho_text(summary, path, col) -> str:
    s = summary.get("spearman", {}).get(path, {}).get(col, {})
    rho, p, n = s.get("rho"), s.get("p_value"), s.get("n", 0)
    if rho is None or not math.isfinite(float(rho)):
        return f"Spearman ρ n/a (n = {n})"
    return f"Spearman ρ = {float(rho):+.2f} (p = {float(p):.2g}, n = {n})"


def _effort_panel(ax, d, summary: dict[str, Any], path: str, col: str, label: str, panel: str, n_all: int) -> None:
    """One path's Q_g against one torque effort (``col``): the studied grasps by role and
    feasibility, the Q_g optimum, the task optimum (all paths, this path alone), Spearman's ρ."""
    for role, (marker, colour, lab) in ROLE_STYLE.items():
        for feas in (1, 0):
            s = d[(d["role"] == role) & (d["feasible"] == feas)]
            if s.empty:
                continue
            ax.scatter(s["q_g"], s["value"], marker=marker, s=46, zorder=3, facecolors=colour if feas else "none",
                       edgecolors=colour, label=f"{lab}" + ("" if feas else " (infeasible)"))
    opt = d[d["q_g_optimum"] == 1]
    if len(opt):
        ax.scatter(opt["q_g"], opt["value"], marker="*", s=260, facecolors="none", edgecolors="black",
                   linewidths=1.3, zorder=4, label="Q_g optimum")
    tk = d[d["task_optimum"] == 1]
    if len(tk):
        ax.scatter(tk["q_g"], tk["value"], marker="o", s=300, facecolors="none", edgecolors="tab:red",
                   linewidths=2.0, zorder=4, label="task optimum (all paths)")
    tkp = d[(d["task_optimum_path"] == 1) & (d["task_optimum"] == 0)]
    if len(tkp):
        ax.scatter(tkp["q_g"], tkp["value"], marker="o", s=300, facecolors="none", edgecolors="tab:red",
                   linewidths=1.3, linestyles="--", zorder=4, label="task optimum (this path alone)")
    missing = "" if len(d) == n_all else f"; {n_all - len(d)} failed run(s) not drawn"
    ax.set_title(f"({panel}) {path}: {label}\n{_rho_text(summary, path, col)}{missing}", fontsize=9)
    ax.set_xlabel("grasp quality $Q_g$ (eq. 14)")
    ax.set_ylabel("torque effort $\\int\\|\\tau\\|^2 dt$ [N$^2$ m$^2$ s]")
    ax.grid(alpha=0.3)


def _title(summary: dict[str, Any]) -> str:
    """The suptitle: the study's size, the task optimum's rule and where it lies."""
    ov = summary.get("overall") or {}
    to, qo = ov.get("task_optimum"), ov.get("q_g_optimum")
    if to:
        sav = to.get("saving_percent", math.nan)
        best = (f"here sample {to['sample_id']} (Q_g rank {to['rank']}): OCP effort {to['effort_Nm2s']:.4g} N² m² s, "
                f"{sav:.1f} % below the Q_g optimum's"
                if qo and to["point"] != qo["point"] else "here the Q_g optimum is the task optimum")
    else:
        best = "no grasp meets the constraint"
    where = "the hand-mode LP's" if summary["margin_from"] == "hand_lp" else "the OCP's"
    return (f"Does Q_g predict the cost of writing? {summary['counts']['available']} holdable grasps "
            f"({summary['k_top']} of largest Q_g, {summary['k_random']} random); OCP with "
            f"N = {summary['ocp_n_intervals']} intervals (main OCP: {summary['main_ocp_n_intervals']})\n"
            f"task optimum: least OCP effort summed over the paths with {where} smallest friction margin "
            f"≥ {summary['min_margin_N']:g} N on every path\n{best}")


def make(study_dir: Path, out_dir: Path, cfg) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from rich_ocp.io import read_json

    study_dir = require(study_dir, ("table.csv", "summary.json"), "fig_grasp_task", "grasp-task-summary")
    table = pd.read_csv(study_dir / "table.csv").astype({"lp_status": str, "ocp_status": str})
    summary = read_json(study_dir / "summary.json")
    data = plot_data(table, summary)
    paths = list(summary["paths"])
    fig, axes = plt.subplots(2, len(paths), figsize=(5.6 * len(paths), 8.4), squeeze=False)
    legend: dict[str, Any] = {}
    for i, (col, label) in enumerate(ROWS):
        for j, path in enumerate(paths):
            panel = _letter(i, j, len(paths))
            d = data[(data["panel"] == panel) & (data["path"] == path)]
            _effort_panel(axes[i, j], d, summary, path, col, label, panel, int((table["path"] == path).sum()))
            for h, lab in zip(*axes[i, j].get_legend_handles_labels()):
                legend.setdefault(lab, h)
    fig.suptitle(_title(summary), fontsize=10)
    fig.legend(list(legend.values()), list(legend.keys()), loc="lower center", ncol=min(6, len(legend)), fontsize=8,
               frameon=False)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    save(fig, data, out_dir, "fig_grasp_task", dpi=110, float_format="%.8g")
    ov = summary.get("overall") or {}
    to, qo = ov.get("task_optimum"), ov.get("q_g_optimum")
    return {"points": int(data["point"].nunique()) if len(data) else 0, "rows": int(len(data)),
            "task_optimum": to and to["point"], "q_g_optimum": qo and qo["point"],
            "rho_ocp_effort": {p: summary.get("spearman", {}).get(p, {}).get("ocp_torque_effort_Nm2s", {}).get("rho")
                               for p in paths}}
