"""Figs. 7 and 8: a writing run with and without RICH (paper Sec. IV, "dynamic simulation").

One row per simulation mode (object mode first: the paper's assumption that the hand is
fast; then hand mode when asked for), four panels as in the paper:

(a) the desired path in paper coordinates [mm] (solid while the pen is down, dotted on
    pen-up moves) and the drawn path of the RICH run: the actual tip projected onto the
    paper frame, drawn only while the pen is down and the tip touches the paper (height above the paper plane
    through the registered tip at most ``TOUCH_MM``) — the ink;
(b), (c) fingertip-force magnitudes ``f1..f3`` over time without and with RICH (same y
    scale);
(d) the palm's reaction force with RICH: predicted ``ξ*`` (``xi_pred``) and measured
    (``xi_meas``, MuJoCo's internal-link contact force along ``−x_o``);
(e) the manipulation part of the fingertip forces, ``‖G_f^# w̃‖`` (the least-norm forces that
    produce the wrench the fingers owe, :func:`rich_ocp.claims.decompose`), without and with
    RICH: the part RICH changes; the rest of (b)-(c) is the internal force the LP adds for
    its margin.

Shaded: the RICH-active steps, ``xi_pred > 0`` of the RICH run (equivalently
``x_oᵀ U w_d > 0``, eq. 6). Both variants follow the same plan sampled at the same times,
so the without-RICH run is compared on the same steps ("the same motion", as the caption
of Fig. 7 says). Annotated: the mean total finger force ``f1 + f2 + f3`` over the
RICH-active steps without and with RICH and its change in per cent, the RMS tip error
while the pen is down (per variant), and the correlation of ``ξ*`` with the measured
reaction over the active steps.

Inputs: the simulate stage's ``<mode>_<variant>.csv`` of one path directory; the desired
path is the rows' ``tip_des`` projected onto the paper frame (both variants must follow the
same plan: checked). Writes ``<fig>.png``, ``<fig>.pdf`` and ``<fig>.csv``: the
plotted series, one row per control step and mode (see docs/data.md).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from rich_ocp.claims import decompose
from rich_ocp.errors import UserError

__all__ = ["TOUCH_MM", "COLUMNS", "figure_data", "stats", "make"]

TOUCH_MM = 0.3
"""The tip leaves ink when it is at most this far above the paper plane [mm]."""

COLUMNS = ["mode", "t", "des_x_mm", "des_y_mm", "pen_down", "drawn_x_mm", "drawn_y_mm",
           "f1_norich", "f2_norich", "f3_norich", "f1_rich", "f2_rich", "f3_rich",
           "xi_pred", "xi_meas", "rich_active", "manip_norich", "manip_rich"]

FINGER_COLOURS = ("tab:red", "tab:green", "tab:blue")
VARIANTS = ("norich", "rich")


def _read_run(sim_dir: Path, mode: str, variant: str):
    import pandas as pd

    p = Path(sim_dir) / f"{mode}_{variant}.csv"
    if not p.exists():
        raise UserError(f"simulation output {p} does not exist (run `rich-ocp simulate --mode {mode} "
                        f"--variant {variant}`)")
    return pd.read_csv(p)


def figure_data(sim_dir: Path, frame, modes: Sequence[str] = ("object",), touch_mm: float = TOUCH_MM):
    """The plotted series (:data:`COLUMNS`) of one path directory; ``frame`` is the path's
    :class:`rich_ocp.paths.PaperFrame` (origin at the registered tip)."""
    import pandas as pd

    sim_dir = Path(sim_dir)
    Rw = frame.rotation                                    # columns u, v, n
    parts = []
    for mode in modes:
        runs = {v: _read_run(sim_dir, mode, v) for v in VARIANTS}
        n = min(len(runs["rich"]), len(runs["norich"]))   # a failed run stops early
        rich, norich = runs["rich"].iloc[:n], runs["norich"].iloc[:n]
        t = rich["t"].to_numpy()
        des_cols = ["tip_des_x", "tip_des_y", "tip_des_z"]
        if not (np.allclose(norich["t"].to_numpy(), t, atol=1e-9)
                and np.allclose(norich[des_cols].to_numpy(), rich[des_cols].to_numpy(), atol=1e-9)):
            raise UserError(f"{sim_dir}: {mode}_rich.csv and {mode}_norich.csv do not follow the same plan "
                            "(rerun both simulations)")
        des = (rich[des_cols].to_numpy() - frame.origin) @ Rw * 1e3
        tip = rich[["tip_x", "tip_y", "tip_z"]].to_numpy()
        local = (tip - frame.origin) @ Rw * 1e3             # paper x, y, height [mm]
        ink = (local[:, 2] <= touch_mm) & rich["pen_down"].astype(bool).to_numpy()
        out = pd.DataFrame({
            "mode": mode, "t": t,
            "des_x_mm": des[:, 0], "des_y_mm": des[:, 1],
            "pen_down": rich["pen_down"].astype(bool).to_numpy().astype(int),
            "drawn_x_mm": np.where(ink, local[:, 0], np.nan), "drawn_y_mm": np.where(ink, local[:, 1], np.nan),
        })
        for v in VARIANTS:
            for i in (1, 2, 3):
                out[f"f{i}_{v}"] = runs[v][f"f{i}"].to_numpy()[:n]
        out["xi_pred"] = rich["xi_pred"].to_numpy()
        out["xi_meas"] = rich["xi_meas"].to_numpy()
        out["rich_active"] = (out["xi_pred"].to_numpy() > 0).astype(int)
        for v in VARIANTS:
            out[f"manip_{v}"] = decompose(runs[v].iloc[:n])["manipulation"]
        parts.append(out[COLUMNS])
    return pd.concat(parts, ignore_index=True)


def _rms_tip_mm(df) -> float:
    pen = df["pen_down"].astype(bool).to_numpy()
    e = np.linalg.norm(df[["tip_x", "tip_y", "tip_z"]].to_numpy() - df[["tip_des_x", "tip_des_y", "tip_des_z"]]
                       .to_numpy(), axis=1)[pen] * 1e3
    return float(np.sqrt(np.mean(e**2))) if e.size else float("nan")


def stats(data, sim_dir: Path | None = None) -> dict[str, dict[str, Any]]:
    """Per mode: the annotated numbers (see the module docstring)."""
    out: dict[str, dict[str, Any]] = {}
    for mode, g in data.groupby("mode", sort=False):
        act = g["rich_active"].to_numpy(bool)
        s: dict[str, Any] = {"steps": int(len(g)), "rich_active_steps": int(act.sum()),
                             "rich_active_fraction": float(act.mean()) if len(g) else float("nan")}
        for v in VARIANTS:
            tot = g[[f"f1_{v}", f"f2_{v}", f"f3_{v}"]].to_numpy().sum(axis=1)
            s[f"mean_total_force_active_{v}_N"] = float(tot[act].mean()) if act.any() else float("nan")
            s[f"mean_total_force_{v}_N"] = float(tot.mean())
            man = g[f"manip_{v}"].to_numpy()
            s[f"mean_manipulation_active_{v}_N"] = float(man[act].mean()) if act.any() else float("nan")
        a, b = s["mean_manipulation_active_norich_N"], s["mean_manipulation_active_rich_N"]
        s["manipulation_reduction_active_pct"] = float(100.0 * (a - b) / a) if act.any() and a > 0 else float("nan")
        a, b = s["mean_total_force_active_norich_N"], s["mean_total_force_active_rich_N"]
        s["force_reduction_active_pct"] = float(100.0 * (a - b) / a) if act.any() and a > 0 else float("nan")
        xp, xm = g["xi_pred"].to_numpy(), g["xi_meas"].to_numpy()
        sel = act & np.isfinite(xm)
        s["xi_corr"] = (float(np.corrcoef(xp[sel], xm[sel])[0, 1])
                        if sel.sum() > 2 and np.std(xp[sel]) > 0 and np.std(xm[sel]) > 0 else float("nan"))
        s["xi_pred_mean_active_N"] = float(xp[sel].mean()) if sel.any() else float("nan")
        s["xi_meas_mean_active_N"] = float(xm[sel].mean()) if sel.any() else float("nan")
        dx = g["drawn_x_mm"].to_numpy() - g["des_x_mm"].to_numpy()
        dy = g["drawn_y_mm"].to_numpy() - g["des_y_mm"].to_numpy()
        ink = np.isfinite(dx)
        pen = g["pen_down"].to_numpy(bool)
        s["ink_fraction_pen_down"] = float(ink[pen].mean()) if pen.any() else float("nan")
        s["rms_ink_error_mm"] = float(np.sqrt(np.mean(dx[ink] ** 2 + dy[ink] ** 2))) if ink.any() else float("nan")
        if sim_dir is not None:
            for v in VARIANTS:
                s[f"rms_tip_error_{v}_mm"] = _rms_tip_mm(_read_run(Path(sim_dir), str(mode), v))
        out[str(mode)] = s
    return out


def _shade(ax, t, active):
    """Shade the RICH-active intervals."""
    a = np.asarray(active, bool)
    if not a.any():
        return
    edges = np.flatnonzero(np.diff(np.r_[0, a.astype(int), 0]))
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    for s, e in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[s], t[e - 1] + dt, color="gold", alpha=0.25, lw=0, zorder=0)


def _path_panel(ax, g, s: dict[str, Any], tag: str) -> None:
    """(a) the desired path (solid pen down, dotted pen up) and the RICH run's ink, with the RMS
    tip errors."""
    dx, dy = g["des_x_mm"].to_numpy(), g["des_y_mm"].to_numpy()
    pen = g["pen_down"].to_numpy(bool)
    ax.plot(np.where(pen, dx, np.nan), np.where(pen, dy, np.nan), color="0.6", lw=3.0, label="desired")
    ax.plot(np.where(~pen, dx, np.nan), np.where(~pen, dy, np.nan), color="0.6", lw=1.0, ls=":",
            label="pen-up move")
    ax.plot(g["drawn_x_mm"], g["drawn_y_mm"], color="navy", lw=1.0, label="drawn (ink, RICH)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("paper x [mm]")
    ax.set_ylabel("paper y [mm]")
    ax.set_title(f"(a) path — {tag}", fontsize=10)
    ax.legend(fontsize=7, loc="best")
    txt = (f"RMS tip error (pen down):\n  without RICH {s.get('rms_tip_error_norich_mm', np.nan):.3f} mm\n"
           f"  with RICH {s.get('rms_tip_error_rich_mm', np.nan):.3f} mm")
    ax.text(0.02, 0.02, txt, transform=ax.transAxes, fontsize=7, va="bottom",
            bbox=dict(fc="white", ec="0.8", alpha=0.85))


def _force_panel(ax, g, s: dict[str, Any], tag: str, v: str, fingers: Sequence[str]) -> None:
    """(b) without RICH or (c) with RICH: the fingertip-force magnitudes over time (both panels on
    the same y scale), the RICH-active steps shaded; (c) also carries RICH's change of the total."""
    from matplotlib.patches import Patch

    t, act = g["t"].to_numpy(), g["rich_active"].to_numpy(bool)
    fmax = float(np.nanmax(g[[f"f{i}_{w}" for i in (1, 2, 3) for w in VARIANTS]].to_numpy()))
    _shade(ax, t, act)
    for i in (1, 2, 3):
        ax.plot(t, g[f"f{i}_{v}"], color=FINGER_COLOURS[i - 1], lw=1.0, label=f"$f_{i}$ ({fingers[i - 1]})")
    tot = g[[f"f1_{v}", f"f2_{v}", f"f3_{v}"]].to_numpy().sum(axis=1)
    ax.set_ylim(0, 1.08 * fmax)
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel("t [s]")
    ax.set_ylabel("fingertip force [N]")
    lab = "(b) without RICH" if v == "norich" else "(c) with RICH"
    ax.set_title(f"{lab} — {tag}", fontsize=10)
    m_act = s[f"mean_total_force_active_{v}_N"]
    ax.text(0.02, 0.03, f"mean $f_1+f_2+f_3$: {tot.mean():.2f} N (all), {m_act:.2f} N (RICH-active)",
            transform=ax.transAxes, fontsize=7, bbox=dict(fc="white", ec="0.8", alpha=0.85))
    handles, labels = ax.get_legend_handles_labels()
    handles.append(Patch(color="gold", alpha=0.25))
    labels.append("RICH active")
    ax.legend(handles, labels, fontsize=7, loc="upper right", ncol=2)
    if v == "rich":
        red = s["force_reduction_active_pct"]
        ax.text(0.98, 0.13, f"RICH-active steps: {100 * s['rich_active_fraction']:.0f} %\n"
                f"mean total force there: {s['mean_total_force_active_norich_N']:.2f} → "
                f"{s['mean_total_force_active_rich_N']:.2f} N ({-red:+.1f} %)",
                transform=ax.transAxes, fontsize=7, ha="right", bbox=dict(fc="lightyellow", ec="0.7", alpha=0.9))


def _reaction_panel(ax, g, s: dict[str, Any], tag: str) -> None:
    """(d) the palm's reaction force with RICH: predicted ``ξ*`` and measured."""
    t = g["t"].to_numpy()
    _shade(ax, t, g["rich_active"].to_numpy(bool))
    ax.plot(t, g["xi_meas"], color="tab:orange", lw=0.8, label=r"measured (MuJoCo palm contact)")
    ax.plot(t, g["xi_pred"], color="k", lw=1.2, ls="--", label=r"predicted $\xi^*$ (eq. 6)")
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel("t [s]")
    ax.set_ylabel("reaction force [N]")
    ax.set_title(f"(d) reaction force, with RICH — {tag}", fontsize=10)
    ax.legend(fontsize=7, loc="upper right", title_fontsize=7, title=f"corr over RICH-active steps: {s['xi_corr']:.3f}")


def _manipulation_panel(ax, g, s: dict[str, Any], tag: str) -> None:
    """(e) the manipulation part ``‖G_f^# w̃‖`` without and with RICH."""
    t = g["t"].to_numpy()
    _shade(ax, t, g["rich_active"].to_numpy(bool))
    for v, col, lab in (("norich", "tab:blue", "without RICH"), ("rich", "tab:red", "with RICH")):
        ax.plot(t, g[f"manip_{v}"], color=col, lw=1.0, label=lab)
    ax.set_xlim(t[0], t[-1])
    ax.set_ylim(0, None)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"manipulation part $\|G_f^\# \tilde w\|$ [N]")
    ax.set_title(f"(e) manipulation part of the force — {tag}", fontsize=10)
    ax.legend(fontsize=7, loc="upper right")
    ax.text(0.02, 0.03, f"mean over RICH-active steps: {s['mean_manipulation_active_norich_N']:.2f} → "
            f"{s['mean_manipulation_active_rich_N']:.2f} N ({-s['manipulation_reduction_active_pct']:+.1f} %)",
            transform=ax.transAxes, fontsize=7, bbox=dict(fc="lightyellow", ec="0.7", alpha=0.9))


def make(fig_name: str, title: str, sim_dir: Path, workspace_dir: Path, out_dir: Path, cfg,
         modes: Sequence[str] = ("object",)) -> dict[str, Any]:
    """Write ``<fig_name>.png|pdf|csv`` for the path directory ``sim_dir``; returns the numbers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rich_ocp.registration import Registration
    from rich_ocp.sim.inputs import paper_frame

    reg = Registration.load(Path(workspace_dir) / "registration.json")
    bad = [m for m in modes if m not in ("object", "hand")]
    if bad or not modes:
        raise UserError(f"--modes {','.join(modes)!r} is not allowed; must be a comma-separated list of: object, hand")
    data = figure_data(sim_dir, paper_frame(reg, cfg), modes)
    st = stats(data, sim_dir)
    rows = list(dict.fromkeys(data["mode"]))
    fig, axes = plt.subplots(len(rows), 5, figsize=(21, 3.9 * len(rows)), squeeze=False,
                             gridspec_kw={"width_ratios": [1.0, 1.25, 1.25, 1.25, 1.25]})
    for r, mode in enumerate(rows):
        g, s, tag = data[data["mode"] == mode], st[mode], f"{mode} mode"
        _path_panel(axes[r, 0], g, s, tag)
        for c, v in ((1, "norich"), (2, "rich")):
            _force_panel(axes[r, c], g, s, tag, v, list(reg.fingers))
        _reaction_panel(axes[r, 3], g, s, tag)
        _manipulation_panel(axes[r, 4], g, s, tag)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_dir / f"{fig_name}.png", dpi=130)
    fig.savefig(out_dir / f"{fig_name}.pdf")
    plt.close(fig)
    data.to_csv(out_dir / f"{fig_name}.csv", index=False, float_format="%.9g")
    return {"figure": fig_name, "png": str(out_dir / f"{fig_name}.png"), "stats": st}
