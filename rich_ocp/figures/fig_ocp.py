"""fig_ocp: the trajectory optimisation vs the per-step LP on one path (issue 5).

Panels: (a) fingertip-force magnitudes over time (OCP per finger, piecewise constant over its
intervals; RICH-LP and no-RICH LP per finger), (b) joint-torque norms ``‖τ‖`` of the 12
writing joints, (c) the palm reaction (OCP ``ξ``; RICH-LP ``ξ*``), (d) the drawn paths in
paper coordinates: desired, the OCP's MuJoCo replay, the LP runs' tips. The LP runs are the
simulate stage's ``<mode>_<variant>.csv`` of one mode (``hand`` if present, else ``object``).

``fig_ocp.csv`` (long format, exactly the plotted series): ``panel`` (a–d), ``series``
(``ocp``, ``rich_lp``, ``norich_lp``, ``desired``, ``ocp_replay``), ``finger`` (1–3 or empty),
``t`` [s], ``value`` (N for a and c, N m for b; empty for d), ``x_mm``, ``y_mm`` (d only).
LP series are thinned to one sample per 10 ms. Written with 9 significant digits, so that
tests/test_ocp.py can compare it with tests/reference/fig_ocp.csv at 1e-6 of each series' scale.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rich_ocp.errors import UserError

THIN_S = 0.01


def make(ocp_dir: Path, sim_dir: Path, workspace_dir: Path, out_dir: Path, cfg) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from rich_ocp.io import read_json
    from rich_ocp.registration import Registration
    from rich_ocp.sim.inputs import paper_frame

    ocp_dir, sim_dir = Path(ocp_dir), Path(sim_dir)
    reg = Registration.load(Path(workspace_dir) / "registration.json")
    for f in (ocp_dir / "solution.csv", ocp_dir / "summary.json"):
        if not f.exists():
            raise UserError(f"fig_ocp: {f} does not exist (run `rich-ocp ocp` / the workspace stage)")
    sol = pd.read_csv(ocp_dir / "solution.csv")
    summ = read_json(ocp_dir / "summary.json")
    frame = paper_frame(reg, cfg)
    mode = "hand" if (sim_dir / "hand_rich.csv").exists() else "object"
    lp = {}
    for variant, name in (("rich", "rich_lp"), ("norich", "norich_lp")):
        p = sim_dir / f"{mode}_{variant}.csv"
        if p.exists():
            lp[name] = pd.read_csv(p)
    rows: list[dict] = []

    def add(panel, series, t, value=None, finger="", x=None, y=None):
        for k in range(len(t)):
            rows.append({"panel": panel, "series": series, "finger": finger, "t": float(t[k]),
                         "value": float(value[k]) if value is not None else np.nan,
                         "x_mm": float(x[k]) if x is not None else np.nan,
                         "y_mm": float(y[k]) if y is not None else np.nan})

    t = sol["t"].to_numpy()
    F = sol[[f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy().reshape(-1, 3, 3)
    fo = np.linalg.norm(F, axis=2)
    tau = sol[[c for c in sol.columns if c.startswith("tau_")]].to_numpy()
    fig, ax = plt.subplots(2, 2, figsize=(12, 8))
    colors = ["C0", "C1", "C2"]
    for i in range(3):
        ax[0, 0].step(t, fo[:, i], where="post", color=colors[i], lw=2, label=f"OCP finger {i + 1}")
        add("a", "ocp", t, fo[:, i], str(i + 1))
    ax[0, 1].step(t, np.linalg.norm(tau, axis=1), where="post", color="k", lw=2, label="OCP")
    add("b", "ocp", t, np.linalg.norm(tau, axis=1))
    ax[1, 0].step(t, sol["xi"], where="post", color="k", lw=2, label="OCP ξ")
    add("c", "ocp", t, sol["xi"].to_numpy())
    styles = {"rich_lp": ("--", "RICH-LP"), "norich_lp": (":", "LP without RICH")}
    for name, df in lp.items():
        step = max(1, int(round(THIN_S / float(np.median(np.diff(df["t"]))))))
        d = df.iloc[::step]
        ls, lab = styles[name]
        for i in range(3):
            ax[0, 0].plot(d["t"], d[f"f{i + 1}"], ls, color=colors[i], lw=1, label=f"{lab} finger {i + 1}")
            add("a", name, d["t"].to_numpy(), d[f"f{i + 1}"].to_numpy(), str(i + 1))
        tn = np.linalg.norm(d[[f"tau{j}" for j in range(12)]].to_numpy(), axis=1)
        ax[0, 1].plot(d["t"], tn, ls, color="C3", lw=1, label=lab)
        add("b", name, d["t"].to_numpy(), tn)
        if name == "rich_lp":
            ax[1, 0].plot(d["t"], d["xi_pred"], ls, color="C3", lw=1, label="RICH-LP ξ*")
            add("c", name, d["t"].to_numpy(), d["xi_pred"].to_numpy())
    Rw = frame.rotation

    def paper(P):
        return (np.asarray(P) - frame.origin) @ Rw * 1e3

    des = paper(sol[["tip_des_x", "tip_des_y", "tip_des_z"]].to_numpy())
    ax[1, 1].plot(des[:, 0], des[:, 1], "o-", color="0.6", ms=3, lw=3, label="desired (OCP knots)")
    add("d", "desired", t, None, "", des[:, 0], des[:, 1])
    rp = ocp_dir / "replay.csv"
    if rp.exists():
        r = pd.read_csv(rp)
        step = max(1, int(round(THIN_S / float(np.median(np.diff(r["t"]))))))
        r = r.iloc[::step]
        xy = paper(r[["tip_x", "tip_y", "tip_z"]].to_numpy())
        ax[1, 1].plot(xy[:, 0], xy[:, 1], "k-", lw=1.2, label="OCP replay (MuJoCo)")
        add("d", "ocp_replay", r["t"].to_numpy(), None, "", xy[:, 0], xy[:, 1])
    for name, df in lp.items():
        step = max(1, int(round(THIN_S / float(np.median(np.diff(df["t"]))))))
        d = df.iloc[::step]
        xy = paper(d[["tip_x", "tip_y", "tip_z"]].to_numpy())
        ls, lab = styles[name]
        ax[1, 1].plot(xy[:, 0], xy[:, 1], ls, color="C3", lw=1, label=f"{lab} ({mode} mode)")
        add("d", name, d["t"].to_numpy(), None, "", xy[:, 0], xy[:, 1])
    ax[0, 0].set(title="(a) fingertip-force magnitudes", xlabel="t [s]", ylabel="|f_i| [N]")
    ax[0, 1].set(title="(b) joint-torque norm (12 writing joints)", xlabel="t [s]", ylabel="‖τ‖ [N m]")
    ax[1, 0].set(title="(c) palm reaction", xlabel="t [s]", ylabel="ξ [N]")
    ax[1, 1].set(title="(d) drawn paths (paper frame)", xlabel="x [mm]", ylabel="y [mm]")
    ax[1, 1].set_aspect("equal", adjustable="datalim")
    for a in ax.flat:
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="center right" if a is ax[0, 0] else "best")
    rpl = summ.get("replay", {})
    fig.suptitle(f"OCP ({summ['status']}, N = {summ['n_intervals']}, {summ['iterations']} iterations, "
                 f"{summ['solve_time_s']:.0f} s) vs per-step LP ({mode} mode); "
                 f"torque effort OCP {summ['torque_effort_Nm2s']:.3g} N²m²s; replay RMS tip error "
                 f"{rpl.get('rms_tip_error_mm', float('nan')):.2f} mm", fontsize=10)
    fig.tight_layout()
    out_dir = Path(out_dir)
    fig.savefig(out_dir / "fig_ocp.png", dpi=130)
    fig.savefig(out_dir / "fig_ocp.pdf")
    plt.close(fig)
    pd.DataFrame(rows).to_csv(out_dir / "fig_ocp.csv", index=False, float_format="%.9g")
    return {"figure": str(out_dir / "fig_ocp.png"), "lp_mode": mode, "series": sorted({r["series"] for r in rows})}
