"""fig_ocp_<path>: the trajectory optimisation vs the per-step LP on one path.

Panels: (a) fingertip-force magnitudes over time (the OCP's dense trajectory per finger;
RICH-LP and no-RICH LP per finger), (b) joint-torque norms ``‖τ‖`` of the 12 writing joints,
(c) the palm reaction (OCP ``ξ``; RICH-LP ``ξ*``), (d) the ink in paper coordinates: the
desired path (the plan, pen down), the OCP's MuJoCo replay where its tip is down (the replayed
ink), the LP runs' tips, (e) the pen-down tip error ``|tip − desired|`` in MuJoCo over time
(the replay and the LP runs), (f) the replay's measured fingertip-force magnitudes and palm
normal force against the OCP's fingertip forces. The LP runs are the simulate stage's ``<mode>_<variant>.csv`` of one
mode (``hand`` if present, else ``object``). Written as ``fig_ocp_<path>.png``/``.pdf`` with
``<path>`` from the OCP directory's ``summary.json``.

``fig_ocp_<path>.csv`` (long format, exactly the plotted series): ``panel`` (a–f), ``series``
(``ocp``, ``rich_lp``, ``norich_lp``, ``desired``, ``ocp_replay``, ``ocp_replay_palm``),
``finger`` (1–3 or empty), ``t`` [s], ``value`` (N for a, c and f, N m for b, mm for e; empty
for d), ``x_mm``, ``y_mm`` (d only). Panel (f)'s OCP series are panel (a)'s.
Every series thinned to one sample per 10 ms; 9 significant digits, so that tests/test_ocp.py
can compare it with tests/reference/fig_ocp_triangle.csv at 1e-6 of each series' scale.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rich_ocp.errors import UserError

THIN_S = 0.01


def _thin(df):
    step = max(1, int(round(THIN_S / float(np.median(np.diff(df["t"]))))))
    return df.iloc[::step]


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
    for f in (ocp_dir / "trajectory.csv", ocp_dir / "summary.json"):
        if not f.exists():
            raise UserError(f"fig_ocp: {f} does not exist (run `rich-ocp ocp`)")
    trj = pd.read_csv(ocp_dir / "trajectory.csv")
    summ = read_json(ocp_dir / "summary.json")
    name = f"fig_ocp_{summ['path']}"
    frame = paper_frame(reg, cfg)
    mode = "hand" if (sim_dir / "hand_rich.csv").exists() else "object"
    lp = {}
    for variant, nm in (("rich", "rich_lp"), ("norich", "norich_lp")):
        p = sim_dir / f"{mode}_{variant}.csv"
        if p.exists():
            lp[nm] = _thin(pd.read_csv(p))
    rows: list[dict] = []

    def add(panel, series, t, value=None, finger="", x=None, y=None):
        for k in range(len(t)):
            rows.append({"panel": panel, "series": series, "finger": finger, "t": float(t[k]),
                         "value": float(value[k]) if value is not None else np.nan,
                         "x_mm": float(x[k]) if x is not None else np.nan,
                         "y_mm": float(y[k]) if y is not None else np.nan})

    d = _thin(trj)
    t = d["t"].to_numpy()
    F = d[[f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy().reshape(-1, 3, 3)
    fo = np.linalg.norm(F, axis=2)
    tau = d[[c for c in d.columns if c.startswith("tau_")]].to_numpy()
    fig, ax = plt.subplots(2, 3, figsize=(17, 8))
    colors = ["C0", "C1", "C2"]
    for i in range(3):
        ax[0, 0].plot(t, fo[:, i], color=colors[i], lw=2, label=f"OCP finger {i + 1}")
        add("a", "ocp", t, fo[:, i], str(i + 1))
    ax[0, 1].plot(t, np.linalg.norm(tau, axis=1), color="k", lw=2, label="OCP")
    add("b", "ocp", t, np.linalg.norm(tau, axis=1))
    ax[1, 0].plot(t, d["xi"], color="k", lw=2, label="OCP ξ")
    add("c", "ocp", t, d["xi"].to_numpy())
    styles = {"rich_lp": ("--", "RICH-LP"), "norich_lp": (":", "LP without RICH")}
    for nm, df in lp.items():
        ls, lab = styles[nm]
        for i in range(3):
            ax[0, 0].plot(df["t"], df[f"f{i + 1}"], ls, color=colors[i], lw=1, label=f"{lab} finger {i + 1}")
            add("a", nm, df["t"].to_numpy(), df[f"f{i + 1}"].to_numpy(), str(i + 1))
        tn = np.linalg.norm(df[[f"tau{j}" for j in range(12)]].to_numpy(), axis=1)
        ax[0, 1].plot(df["t"], tn, ls, color="C3", lw=1, label=lab)
        add("b", nm, df["t"].to_numpy(), tn)
        if nm == "rich_lp":
            ax[1, 0].plot(df["t"], df["xi_pred"], ls, color="C3", lw=1, label="RICH-LP ξ*")
            add("c", nm, df["t"].to_numpy(), df["xi_pred"].to_numpy())
    Rw = frame.rotation

    def paper(P):
        return (np.asarray(P) - frame.origin) @ Rw * 1e3

    def ink(a, xy, down, **kw):
        """Plot ``xy`` only where ``down`` (one line per pen-down run)."""
        edges = np.flatnonzero(np.diff(down.astype(int))) + 1
        first = True
        for i0, i1 in zip(np.r_[0, edges], np.r_[edges, len(down)]):
            if down[i0]:
                a.plot(xy[i0:i1, 0], xy[i0:i1, 1], label=kw.pop("label") if first and "label" in kw else None, **kw)
                first = False

    dn = d["pen_down"].to_numpy(bool)
    des = paper(d[["tip_des_x", "tip_des_y", "tip_des_z"]].to_numpy())
    ink(ax[0, 2], des, dn, color="0.65", lw=4, solid_capstyle="round", label="desired (plan, pen down)")
    add("d", "desired", t[dn], None, "", des[dn, 0], des[dn, 1])
    rp = ocp_dir / "replay.csv"
    if rp.exists():
        r = _thin(pd.read_csv(rp))
        xy = paper(r[["tip_x", "tip_y", "tip_z"]].to_numpy())
        rdn = (r["pen_down"].to_numpy(bool) if "pen_down" in r
               else np.interp(r["t"], trj["t"], trj["pen_down"]) > 0.5)
        ink(ax[0, 2], xy, rdn, color="k", lw=1.2, label="OCP replay ink (MuJoCo)")
        add("d", "ocp_replay", r["t"].to_numpy()[rdn], None, "", xy[rdn, 0], xy[rdn, 1])
        err = np.linalg.norm(r[["tip_x", "tip_y", "tip_z"]].to_numpy() - r[["tip_des_x", "tip_des_y", "tip_des_z"]]
                             .to_numpy(), axis=1) * 1e3
        tr_ = r["t"].to_numpy()
        ax[1, 1].plot(tr_, np.where(rdn, err, np.nan), color="k", lw=1.2, label="OCP replay")
        add("e", "ocp_replay", tr_[rdn], err[rdn])
        if "fm1" in r:
            for i in range(3):
                ax[1, 2].plot(tr_, r[f"fm{i + 1}"], color=colors[i], lw=1, label=f"replay, measured, finger {i + 1}")
                add("f", "ocp_replay", tr_, r[f"fm{i + 1}"].to_numpy(), str(i + 1))
            ax[1, 2].plot(tr_, r["xi_meas"], color="k", lw=1, label="replay, measured palm force")
            add("f", "ocp_replay_palm", tr_, r["xi_meas"].to_numpy())
        for i in range(3):
            ax[1, 2].plot(t, fo[:, i], "--", color=colors[i], lw=1.5, label=f"OCP finger {i + 1}")
    for nm, df in lp.items():
        xy = paper(df[["tip_x", "tip_y", "tip_z"]].to_numpy())
        ls, lab = styles[nm]
        ldn = df["pen_down"].to_numpy(bool)
        ink(ax[0, 2], xy, ldn, linestyle=ls, color="C3", lw=1, label=f"{lab} ({mode} mode)")
        add("d", nm, df["t"].to_numpy()[ldn], None, "", xy[ldn, 0], xy[ldn, 1])
        el = np.linalg.norm(df[["tip_x", "tip_y", "tip_z"]].to_numpy()
                            - df[["tip_des_x", "tip_des_y", "tip_des_z"]].to_numpy(), axis=1) * 1e3
        ax[1, 1].plot(df["t"], np.where(ldn, el, np.nan), ls, color="C3", lw=1, label=f"{lab} ({mode} mode)")
        add("e", nm, df["t"].to_numpy()[ldn], el[ldn])
    ax[0, 0].set(title="(a) fingertip-force magnitudes", xlabel="t [s]", ylabel="|f_i| [N]")
    ax[0, 1].set(title="(b) joint-torque norm (12 writing joints)", xlabel="t [s]", ylabel="‖τ‖ [N m]")
    ax[1, 0].set(title="(c) palm reaction", xlabel="t [s]", ylabel="ξ [N]")
    ax[0, 2].set(title="(d) ink: desired vs replayed (paper frame)", xlabel="x [mm]", ylabel="y [mm]")
    ax[0, 2].set_aspect("equal", adjustable="datalim")
    ax[1, 1].set(title="(e) tip error in MuJoCo, pen down", xlabel="t [s]", ylabel="|tip − desired| [mm]")
    ax[1, 2].set(title="(f) replay: measured forces vs the OCP's", xlabel="t [s]", ylabel="[N]")
    for a in ax.flat:
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="center right" if a is ax[0, 0] else "best")
    rpl = summ.get("replay", {})
    fig.suptitle(f"{summ['path']}: OCP ({summ['status']}, {summ.get('transcription', '')}, N = {summ['n_intervals']}, "
                 f"{summ['iterations']} iterations, {summ['solve_time_s']:.1f} s) vs per-step LP ({mode} mode); "
                 f"torque effort OCP {summ['torque_effort_Nm2s']:.3g} N²m²s\nreplay ({rpl.get('law', '')}): tip error RMS "
                 f"{rpl.get('rms_tip_error_mm', float('nan')):.2f} mm, max {rpl.get('max_tip_error_mm', float('nan')):.2f}"
                 f" mm, fingertips in contact ≥ {rpl.get('min_fingertips_in_contact', '?')}", fontsize=10)
    fig.tight_layout()
    out_dir = Path(out_dir)
    fig.savefig(out_dir / f"{name}.png", dpi=130)
    fig.savefig(out_dir / f"{name}.pdf")
    plt.close(fig)
    pd.DataFrame(rows).to_csv(out_dir / f"{name}.csv", index=False, float_format="%.9g")
    return {"figure": str(out_dir / f"{name}.png"), "lp_mode": mode, "series": sorted({r["series"] for r in rows})}
