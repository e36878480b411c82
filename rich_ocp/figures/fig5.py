"""Fig. 5: the grasp-quality search (paper Sec. III-B).

(a) average finger-force magnitude per sample, (b) number of achievable basis wrenches per
sample, (c) ``Q_g`` of the non-degenerate samples, (d) the optimal finger configuration on
the pen (the grasp stage's collision primitives at the optimal IK posture: link capsules,
fingertip spheres, the pen cylinder, the palm's internal link; and the contacts on the
unrolled pen surface among each finger's candidates), plus (e) ``Q_g`` with vs
without RICH over the samples and (f) the six ``R_j`` of the optimal configuration with and
without RICH. Samples are the grasp stage's evaluated (kept) samples in ``sample_id`` order;
the x axis of (a)–(c) is their rank in that order. The optimum (with RICH) is the red star.

Writes ``fig5.png``, ``fig5.pdf``, ``fig5.csv`` (one row per sample: ``rank, sample_id,
mean_force, n_achievable, q_g`` and the same three with ``_norich`` [N, count, 1], and
``optimal``/``optimal_norich`` flags) and ``fig5_optimum.csv`` (panels d and f, long format:
``kind, label, value, x_mm, y_mm, z_mm``: contacts, fingertip centres, the pen's tip/back and
``p_r`` as points; ``R_rich``/``R_norich`` per basis wrench as values).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rich_ocp.figures.draw3d import MM, cylinder, sphere, set_equal

FINGER_COLOURS = {"thumb": "tab:red", "index": "tab:green", "middle": "tab:blue", "ring": "tab:gray"}
RICH_C = "tab:blue"
NORICH_C = "0.55"
VIEW = (55.0, 20.0)  # (elev, azim) of panel (d): from above the fingers, the pen running diagonally
OPT_KW = dict(marker="*", s=260, color="red", edgecolor="k", linewidth=0.8, zorder=10)
WRENCHES = ["+x", "-x", "+y", "-y", "+z", "-z"]


def _legend(ax, **kw):
    """A legend whose markers all have one legible size (the data markers are tiny, the star big)."""
    leg = ax.legend(**kw)
    for h in getattr(leg, "legend_handles", getattr(leg, "legendHandles", [])):
        if hasattr(h, "set_sizes"):
            h.set_sizes([40.0])
    return leg


def figure_data(samples, summary: dict):
    """The per-sample table of fig5.csv from the grasp stage's samples.csv and summary.json."""
    import pandas as pd

    df = samples.sort_values("sample_id").reset_index(drop=True)
    out = pd.DataFrame({"rank": np.arange(len(df)), "sample_id": df["sample_id"].to_numpy()})
    for c in ("mean_force", "n_achievable", "q_g", "mean_force_norich", "n_achievable_norich", "q_g_norich"):
        out[c] = df[c].to_numpy()
    for key in ("optimal", "optimal_norich"):
        opt = summary.get(key)
        out[key] = (out["sample_id"] == (opt["sample_id"] if opt else -1)).astype(int)
    return out


def _optimum_rows(summary: dict, reg) -> list[tuple]:
    rows: list[tuple] = []
    nan = float("nan")
    opt = summary["optimal"]
    if opt is None:
        return rows
    for f, p, c in zip(opt["fingers"], opt["contacts"], opt["fingertip_centres"]):
        rows.append(("contact", f, nan, *(np.asarray(p) * MM)))
        rows.append(("fingertip_centre", f, nan, *(np.asarray(c) * MM)))
    for k in ("pen_tip", "pen_back", "p_r"):
        rows.append((k, "", nan, *(np.asarray(getattr(reg, k)) * MM)))
    for j, w in enumerate(WRENCHES):
        for kind, key in (("R_rich", "R"), ("R_norich", "R_norich")):
            v = opt[key][j]
            rows.append((kind, w, nan if v is None else v, nan, nan, nan))
    return rows


def _opt_mask(data) -> np.ndarray:
    return data["optimal"].to_numpy() == 1


def _force_panel(ax, data, ms: float) -> None:
    """(a) average finger-force magnitude per sample, with and without RICH."""
    x, is_opt = data["rank"].to_numpy(), _opt_mask(data)
    ax.scatter(x, data["mean_force_norich"], s=ms, color=NORICH_C, alpha=0.6, lw=0, label="without RICH")
    ax.scatter(x, data["mean_force"], s=ms, color=RICH_C, alpha=0.7, lw=0, label="with RICH")
    if is_opt.any():
        ax.scatter(x[is_opt], data["mean_force"][is_opt], label="optimum (RICH)", **OPT_KW)
    ax.set_xlabel("sample (kept samples in sample_id order)")
    ax.set_ylabel(r"mean $\|f_f^*\|_2$ over achievable $\hat w_j$ [N]")
    ax.set_title("(a) Average finger-force magnitude")
    _legend(ax, fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)


def _achievable_panel(ax, data, ms: float) -> None:
    """(b) number of achievable basis wrenches per sample, with the counts per number."""
    x, is_opt = data["rank"].to_numpy(), _opt_mask(data)
    ax.scatter(x, data["n_achievable_norich"] - 0.15, s=ms, color=NORICH_C, alpha=0.6, lw=0, label="without RICH")
    ax.scatter(x, data["n_achievable"] + 0.15, s=ms, color=RICH_C, alpha=0.7, lw=0, label="with RICH")
    if is_opt.any():
        ax.scatter(x[is_opt], data["n_achievable"][is_opt] + 0.15, label="optimum (RICH)", **OPT_KW)
    for n in range(7):
        a = int((data["n_achievable"] == n).sum())
        b = int((data["n_achievable_norich"] == n).sum())
        ax.text(1.01, n, f"{a} / {b}", transform=ax.get_yaxis_transform(), va="center", fontsize=7)
    ax.text(1.01, 6.75, "RICH / no", transform=ax.get_yaxis_transform(), fontsize=7, va="center")
    ax.set_ylim(-0.6, 7.0)
    ax.set_yticks(range(7))
    ax.set_xlabel("sample (kept samples in sample_id order)")
    ax.set_ylabel("achievable basis wrenches (of 6)")
    ax.set_title("(b) Achievable basis wrenches")
    _legend(ax, fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)


def _q_g_panel(ax, data, ms: float, opt: dict | None) -> None:
    """(c) Q_g of the non-degenerate samples, with and without RICH."""
    x, is_opt = data["rank"].to_numpy(), _opt_mask(data)
    nd = np.isfinite(data["q_g"].to_numpy())
    ndn = np.isfinite(data["q_g_norich"].to_numpy())
    ax.scatter(x[ndn], data["q_g_norich"][ndn], s=4 * ms, color=NORICH_C, alpha=0.7, lw=0,
               label=f"without RICH ({ndn.sum()} non-degenerate)")
    ax.scatter(x[nd], data["q_g"][nd], s=4 * ms, color=RICH_C, alpha=0.8, lw=0,
               label=f"with RICH ({nd.sum()} non-degenerate)")
    if is_opt.any():
        ax.scatter(x[is_opt], data["q_g"][is_opt], label=f"optimum $Q_g$ = {opt['q_g']:.3g}", **OPT_KW)
    ax.set_xlim(-0.02 * len(x), 1.02 * len(x))
    ax.set_xlabel("sample (kept samples in sample_id order)")
    ax.set_ylabel(r"$Q_g$ (eq. 14)")
    ax.set_title(f"(c) Grasp quality of non-degenerate samples (of {len(x)})")
    _legend(ax, fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)


def _optimum_panel(ax, opt: dict | None, reg, desc) -> None:
    """(d) the optimal configuration on the pen: the collision primitives the filter checked
    (link capsules, fingertip spheres, the pen cylinder, the palm's internal link) and the contacts."""
    from rich_ocp.grasp import finger_primitives

    if opt is None:
        ax.set_title("(d) no non-degenerate sample: no optimum")
        return
    fingers = reg.fingers
    tip, back = np.asarray(reg.pen_tip), np.asarray(reg.pen_back)
    pts = [tip, np.asarray(reg.p_r)]
    for f, q in zip(fingers, opt["q"]):
        pr = finger_primitives(desc, f, np.asarray(q)[None])
        col = FINGER_COLOURS.get(f, "k")
        for k in range(4):
            a, b = pr.start[0, k], pr.end[0, k]
            cylinder(ax, a, b, pr.radius[k], col, 0.30)
            sphere(ax, a, pr.radius[k], col, 0.30, n=10)
            pts += [a, b]
        sphere(ax, pr.start[0, 4], pr.radius[4], col, 0.45, n=16)
    cylinder(ax, tip, back, float(reg.pen_radius), "goldenrod", 0.8, n=24)
    sphere(ax, np.asarray(reg.internal_link_center), float(reg.internal_link_radius), "orange", 0.35, n=16)
    P = np.asarray(opt["contacts"])
    for f, p, ctr in zip(fingers, P, opt["fingertip_centres"]):
        col = FINGER_COLOURS.get(f, "k")
        ax.plot(*np.vstack([p, ctr]).T * MM, color=col, lw=2.0, zorder=19)
        ax.scatter(*(p * MM), color=col, s=90, edgecolor="k", depthshade=False, zorder=20, label=f"{f} contact")
    ax.scatter(*np.asarray(reg.p_r) * MM, color="orange", s=90, marker="*", edgecolor="k", depthshade=False,
               label="$p_r$ (palm contact)")
    set_equal(ax, np.vstack(pts) * MM, pad=5.0)
    ax.set_box_aspect((1, 1, 1), zoom=1.2)
    ax.set_title(f"(d) Optimal configuration (sample {opt['sample_id']}, $Q_g$ = {opt['q_g']:.3g}): "
                 "finger links, fingertip spheres, pen, palm contact", fontsize=10)
    _legend(ax, loc="upper left", fontsize=7)
    ax.view_init(elev=VIEW[0], azim=VIEW[1])


def _unrolled_panel(ax, cands, fingers, opt: dict | None, opt_norich: dict | None) -> None:
    """(d, cont.) each finger's candidate contacts on the unrolled pen surface, the optimum's
    (RICH) and the best without RICH."""
    if cands is not None:
        for f in fingers:
            cf = cands[cands.finger == f]
            th = np.degrees(np.asarray(cf["theta"], float))
            sx = np.asarray(cf["axial"], float) * MM
            col = FINGER_COLOURS.get(f, "k")
            ok = (cf["reachable"] == 1).to_numpy() & (cf["object_ok"] == 1).to_numpy()
            unr = (cf["reachable"] == 0).to_numpy()
            ax.scatter(th[ok], sx[ok], s=25, color=col, alpha=0.6, lw=0, label=f"{f}: candidates")
            ax.scatter(th[~ok & ~unr], sx[~ok & ~unr], s=25, facecolor="none", edgecolor=col, lw=0.8)
            ax.scatter(th[unr], sx[unr], s=25, marker="x", color=col, lw=0.8)
    if opt is not None:
        for f, t, a in zip(fingers, opt["theta"], opt["axial"]):
            ax.scatter([np.degrees(t)], [a * MM], s=160, marker="o", color=FINGER_COLOURS.get(f, "k"),
                       edgecolor="k", lw=1.5, zorder=5)
        ax.scatter([], [], s=60, marker="o", color="w", edgecolor="k", lw=1.5, label="optimum (RICH)")
    if opt_norich is not None:
        ax.scatter(np.degrees(opt_norich["theta"]), np.asarray(opt_norich["axial"]) * MM, s=70, marker="D",
                   facecolor="none", edgecolor="k", lw=1.0, ls="--", zorder=6, label="best without RICH")
    ax.scatter([], [], s=25, facecolor="none", edgecolor="k", lw=0.8, label="links hit the pen")
    ax.scatter([], [], s=25, marker="x", color="k", lw=0.8, label="unreachable")
    ax.set_xlabel(r"contact angle $\theta$ about $z_o$ from $x_o$ [deg]")
    ax.set_ylabel("axial offset from the workspace centre along $z_o$ [mm]")
    ax.set_title("(d, cont.) Contacts on the unrolled pen surface", fontsize=10)
    _legend(ax, fontsize=7, loc="upper left", ncol=2)
    ax.grid(alpha=0.3)


def _rich_vs_norich_panel(ax, data, cmp_: dict) -> None:
    """(e) Q_g with RICH against Q_g without, per sample, with the grasp stage's comparison."""
    is_opt = _opt_mask(data)
    qa, qb = data["q_g"].to_numpy(), data["q_g_norich"].to_numpy()
    both = np.isfinite(qa) & np.isfinite(qb)
    only = np.isfinite(qa) & ~np.isfinite(qb)
    ax.scatter(qb[both], qa[both], s=14, color=RICH_C, alpha=0.8, lw=0,
               label=f"non-degenerate with and without RICH ({both.sum()})")
    ax.scatter(np.zeros(only.sum()), qa[only], s=14, marker="<", color="tab:purple", alpha=0.7, lw=0,
               label=f"non-degenerate only with RICH ({only.sum()}), at x = 0")
    if is_opt.any():
        xo = qb[is_opt][0] if np.isfinite(qb[is_opt][0]) else 0.0
        ax.scatter([xo], qa[is_opt], label="optimum (RICH)", **OPT_KW)
    hi = np.nanmax(np.concatenate([qa[np.isfinite(qa)], qb[np.isfinite(qb)], [1e-3]])) * 1.05
    ax.plot([0, hi], [0, hi], "k:", lw=1, label="equal $Q_g$")
    ax.set_xlim(-0.03 * hi, hi)
    ax.set_ylim(-0.03 * hi, hi)
    ax.set_xlabel(r"$Q_g$ without RICH")
    ax.set_ylabel(r"$Q_g$ with RICH")
    gain = cmp_.get("mean_q_g_gain_percent")
    txt = (f"mean over {cmp_['n_both']} samples non-degenerate in both:\n"
           f"{cmp_['mean_q_g_norich_both']:.4g} → {cmp_['mean_q_g_both']:.4g} ({gain:+.0f} %)"
           if gain is not None else "no sample non-degenerate in both")
    ax.text(0.97, 0.04, txt, transform=ax.transAxes, ha="right", va="bottom", fontsize=8,
            bbox=dict(boxstyle="round", fc="white", ec="0.7"))
    ax.set_title("(e) Grasp quality with vs without RICH")
    _legend(ax, fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)


def _r_panel(ax, opt: dict | None) -> None:
    """(f) the six R_j (eqs. 9-10) of the optimum with and without RICH (× = not achievable)."""
    if opt is None:
        return
    Rr = np.array([np.nan if v is None else v for v in opt["R"]], dtype=float)
    Rn = np.array([np.nan if v is None else v for v in opt["R_norich"]], dtype=float)
    pos = np.arange(6)
    ax.bar(pos - 0.2, np.nan_to_num(Rn), 0.4, color=NORICH_C, label="without RICH")
    ax.bar(pos + 0.2, np.nan_to_num(Rr), 0.4, color=RICH_C, label="with RICH")
    for j in range(6):
        if not np.isfinite(Rn[j]):
            ax.text(pos[j] - 0.2, 0, "×", ha="center", va="bottom", color="k")
        if not np.isfinite(Rr[j]):
            ax.text(pos[j] + 0.2, 0, "×", ha="center", va="bottom", color="k")
    ax.set_xticks(pos)
    ax.set_xticklabels([f"$f_d$ = {w}" for w in WRENCHES], fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel(r"$R_j$ (eqs. 9-10)")
    ax.set_title("(f) $R_j$ of the optimal configuration per basis wrench\n(× = not achievable)", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")


def _title(summary: dict) -> str:
    counts, par = summary["counts"], summary["params"]
    return (f"Fig. 5 — grasp-quality search: {counts['total']} samples, {counts['unreachable']} unreachable, "
            f"{counts['object_collision']} finger–pen and {counts['finger_collision']} finger–finger collisions, "
            f"{counts['kept']} kept (μ = {par['mu']:g}, c_max = {par['c_max']:g} N, {par['friction_model']})")


def make(grasp_dir: Path, workspace_dir: Path, out_dir: Path, cfg) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from rich_ocp.errors import UserError
    from rich_ocp.hand import hand_description
    from rich_ocp.io import atomic_outputs, read_json
    from rich_ocp.registration import Registration

    grasp_dir, workspace_dir = Path(grasp_dir), Path(workspace_dir)
    reg = Registration.load(workspace_dir / "registration.json")
    for p in (grasp_dir / "samples.csv", grasp_dir / "summary.json"):
        if not p.exists():
            raise UserError(f"{p} not found; run the workspace and grasp stages first")
    summary = read_json(grasp_dir / "summary.json")
    data = figure_data(pd.read_csv(grasp_dir / "samples.csv"), summary)
    opt = summary["optimal"]
    cands = pd.read_csv(grasp_dir / "candidates.csv") if (grasp_dir / "candidates.csv").exists() else None
    fig = plt.figure(figsize=(22, 10.5))
    gs = fig.add_gridspec(2, 4, hspace=0.32, wspace=0.30, left=0.04, right=0.985, top=0.90, bottom=0.07)
    ms = float(np.clip(3000.0 / max(len(data), 1), 2.0, 12.0))
    _force_panel(fig.add_subplot(gs[0, 0]), data, ms)
    _achievable_panel(fig.add_subplot(gs[0, 1]), data, ms)
    _q_g_panel(fig.add_subplot(gs[0, 2]), data, ms, opt)
    _optimum_panel(fig.add_subplot(gs[1, 0:2], projection="3d", computed_zorder=False),  # contacts drawn on top
                   opt, reg, hand_description(cfg))
    _unrolled_panel(fig.add_subplot(gs[1, 2]), cands, reg.fingers, opt, summary.get("optimal_norich"))
    _rich_vs_norich_panel(fig.add_subplot(gs[0, 3]), data, summary["comparison"])
    _r_panel(fig.add_subplot(gs[1, 3]), opt)
    fig.suptitle(_title(summary), fontsize=12)
    opt_df = pd.DataFrame(_optimum_rows(summary, reg), columns=["kind", "label", "value", "x_mm", "y_mm", "z_mm"])
    with atomic_outputs(out_dir) as tmp:
        fig.savefig(tmp / "fig5.png", dpi=120)
        fig.savefig(tmp / "fig5.pdf")
        data.to_csv(tmp / "fig5.csv", index=False, float_format="%.10g", na_rep="nan")
        opt_df.to_csv(tmp / "fig5_optimum.csv", index=False, float_format="%.10g", na_rep="nan")
    plt.close(fig)
    return {"figure": str(Path(out_dir) / "fig5.png"), "samples": int(len(data))}
