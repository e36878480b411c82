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

from rich_ocp.core.errors import UserError

THIN_S = 0.01
COLOURS = ["C0", "C1", "C2"]
LP_STYLES = {"rich_lp": ("--", "RICH-LP"), "norich_lp": (":", "LP without RICH")}
SOURCE_ORDER = {"ocp": 0, "desired": 0, "ocp_replay": 1, "ocp_replay_palm": 1, "rich_lp": 2, "norich_lp": 3}
"""The CSV's row order: the time-series panels (a)-(c) first, then (d)-(f); within each, by source
(the OCP or the plan, the replay, the RICH-LP, the LP without RICH), then by panel."""


def _thin(df):
    step = max(1, int(round(THIN_S / float(np.median(np.diff(df["t"]))))))
    return df.iloc[::step]


def _rows(panel, series, t, value=None, finger="", x=None, y=None) -> list[dict]:
    """One CSV row per sample of a plotted series (module docstring)."""
    return [{"panel": panel, "series": series, "finger": finger, "t": float(t[k]),
             "value": float(value[k]) if value is not None else np.nan,
             "x_mm": float(x[k]) if x is not None else np.nan,
             "y_mm": float(y[k]) if y is not None else np.nan} for k in range(len(t))]


def _ink(ax, xy, down, **kw) -> None:
    """Plot ``xy`` only where ``down`` (one line per pen-down run)."""
    edges = np.flatnonzero(np.diff(down.astype(int))) + 1
    first = True
    for i0, i1 in zip(np.r_[0, edges], np.r_[edges, len(down)]):
        if down[i0]:
            ax.plot(xy[i0:i1, 0], xy[i0:i1, 1], label=kw.pop("label") if first and "label" in kw else None, **kw)
            first = False


def _tip_error_mm(df) -> np.ndarray:
    return np.linalg.norm(df[["tip_x", "tip_y", "tip_z"]].to_numpy()
                          - df[["tip_des_x", "tip_des_y", "tip_des_z"]].to_numpy(), axis=1) * 1e3


def _finish(ax, loc: str = "best", **labels) -> None:
    ax.set(**labels)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc=loc)


def _force_panel(ax, ocp: dict, lp: dict) -> list[dict]:
    """(a) fingertip-force magnitudes over time: the OCP's per finger, the LP runs' per finger."""
    rows: list[dict] = []
    for i in range(3):
        ax.plot(ocp["t"], ocp["fo"][:, i], color=COLOURS[i], lw=2, label=f"OCP finger {i + 1}")
        rows += _rows("a", "ocp", ocp["t"], ocp["fo"][:, i], str(i + 1))
    for nm, df in lp.items():
        ls, lab = LP_STYLES[nm]
        for i in range(3):
            ax.plot(df["t"], df[f"f{i + 1}"], ls, color=COLOURS[i], lw=1, label=f"{lab} finger {i + 1}")
            rows += _rows("a", nm, df["t"].to_numpy(), df[f"f{i + 1}"].to_numpy(), str(i + 1))
    _finish(ax, "center right", title="(a) fingertip-force magnitudes", xlabel="t [s]", ylabel="|f_i| [N]")
    return rows


def _torque_panel(ax, ocp: dict, lp: dict) -> list[dict]:
    """(b) joint-torque norms of the 12 writing joints: the OCP's and the LP runs'."""
    tn = np.linalg.norm(ocp["tau"], axis=1)
    ax.plot(ocp["t"], tn, color="k", lw=2, label="OCP")
    rows = _rows("b", "ocp", ocp["t"], tn)
    for nm, df in lp.items():
        ls, lab = LP_STYLES[nm]
        tn = np.linalg.norm(df[[f"tau{j}" for j in range(12)]].to_numpy(), axis=1)
        ax.plot(df["t"], tn, ls, color="C3", lw=1, label=lab)
        rows += _rows("b", nm, df["t"].to_numpy(), tn)
    _finish(ax, title="(b) joint-torque norm (12 writing joints)", xlabel="t [s]", ylabel="‖τ‖ [N m]")
    return rows


def _palm_panel(ax, ocp: dict, lp: dict) -> list[dict]:
    """(c) the palm reaction: the OCP's ``ξ`` and the RICH-LP's ``ξ*``."""
    ax.plot(ocp["t"], ocp["xi"], color="k", lw=2, label="OCP ξ")
    rows = _rows("c", "ocp", ocp["t"], ocp["xi"])
    if "rich_lp" in lp:
        df = lp["rich_lp"]
        ax.plot(df["t"], df["xi_pred"], LP_STYLES["rich_lp"][0], color="C3", lw=1, label="RICH-LP ξ*")
        rows += _rows("c", "rich_lp", df["t"].to_numpy(), df["xi_pred"].to_numpy())
    _finish(ax, title="(c) palm reaction", xlabel="t [s]", ylabel="ξ [N]")
    return rows


def _ink_panel(ax, ocp: dict, replay: dict | None, lp: dict, paper, mode: str) -> list[dict]:
    """(d) the ink in paper coordinates: the plan (pen down), the OCP's replay where its tip is
    down, the LP runs' tips."""
    t, dn, des = ocp["t"], ocp["pen_down"], ocp["des_mm"]
    _ink(ax, des, dn, color="0.65", lw=4, solid_capstyle="round", label="desired (plan, pen down)")
    rows = _rows("d", "desired", t[dn], None, "", des[dn, 0], des[dn, 1])
    if replay is not None:
        r, rdn = replay["df"], replay["pen_down"]
        xy = paper(r[["tip_x", "tip_y", "tip_z"]].to_numpy())
        _ink(ax, xy, rdn, color="k", lw=1.2, label="OCP replay ink (MuJoCo)")
        rows += _rows("d", "ocp_replay", r["t"].to_numpy()[rdn], None, "", xy[rdn, 0], xy[rdn, 1])
    for nm, df in lp.items():
        xy = paper(df[["tip_x", "tip_y", "tip_z"]].to_numpy())
        ls, lab = LP_STYLES[nm]
        ldn = df["pen_down"].to_numpy(bool)
        _ink(ax, xy, ldn, linestyle=ls, color="C3", lw=1, label=f"{lab} ({mode} mode)")
        rows += _rows("d", nm, df["t"].to_numpy()[ldn], None, "", xy[ldn, 0], xy[ldn, 1])
    ax.set_aspect("equal", adjustable="datalim")
    _finish(ax, title="(d) ink: desired vs replayed (paper frame)", xlabel="x [mm]", ylabel="y [mm]")
    return rows


def _tip_error_panel(ax, replay: dict | None, lp: dict, mode: str) -> list[dict]:
    """(e) the pen-down tip error ``|tip − desired|`` in MuJoCo: the replay and the LP runs."""
    rows: list[dict] = []
    if replay is not None:
        r, rdn = replay["df"], replay["pen_down"]
        err, tr_ = _tip_error_mm(r), r["t"].to_numpy()
        ax.plot(tr_, np.where(rdn, err, np.nan), color="k", lw=1.2, label="OCP replay")
        rows += _rows("e", "ocp_replay", tr_[rdn], err[rdn])
    for nm, df in lp.items():
        ls, lab = LP_STYLES[nm]
        ldn = df["pen_down"].to_numpy(bool)
        el = _tip_error_mm(df)
        ax.plot(df["t"], np.where(ldn, el, np.nan), ls, color="C3", lw=1, label=f"{lab} ({mode} mode)")
        rows += _rows("e", nm, df["t"].to_numpy()[ldn], el[ldn])
    _finish(ax, title="(e) tip error in MuJoCo, pen down", xlabel="t [s]", ylabel="|tip − desired| [mm]")
    return rows


def _replay_force_panel(ax, ocp: dict, replay: dict | None) -> list[dict]:
    """(f) the replay's measured fingertip-force magnitudes and palm normal force against the
    OCP's fingertip forces (those are panel (a)'s rows)."""
    rows: list[dict] = []
    if replay is not None:
        r = replay["df"]
        tr_ = r["t"].to_numpy()
        if "fm1" in r:
            for i in range(3):
                ax.plot(tr_, r[f"fm{i + 1}"], color=COLOURS[i], lw=1, label=f"replay, measured, finger {i + 1}")
                rows += _rows("f", "ocp_replay", tr_, r[f"fm{i + 1}"].to_numpy(), str(i + 1))
            ax.plot(tr_, r["xi_meas"], color="k", lw=1, label="replay, measured palm force")
            rows += _rows("f", "ocp_replay_palm", tr_, r["xi_meas"].to_numpy())
        for i in range(3):
            ax.plot(ocp["t"], ocp["fo"][:, i], "--", color=COLOURS[i], lw=1.5, label=f"OCP finger {i + 1}")
    _finish(ax, title="(f) replay's measured forces (with its grip) vs the OCP's", xlabel="t [s]", ylabel="[N]")
    return rows


def _ocp_series(trj, paper) -> dict:
    """The OCP's dense trajectory thinned: times, fingertip-force magnitudes (N, 3), torques,
    ``ξ``, pen-down flags and the desired tip in paper coordinates [mm]."""
    d = _thin(trj)
    F = d[[f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy().reshape(-1, 3, 3)
    return {"t": d["t"].to_numpy(), "fo": np.linalg.norm(F, axis=2),
            "tau": d[[c for c in d.columns if c.startswith("tau_")]].to_numpy(), "xi": d["xi"].to_numpy(),
            "pen_down": d["pen_down"].to_numpy(bool),
            "des_mm": paper(d[["tip_des_x", "tip_des_y", "tip_des_z"]].to_numpy())}


def _replay_series(ocp_dir: Path, trj) -> dict | None:
    """The OCP's MuJoCo replay (``replay.csv``) thinned, with its pen-down flags (the plan's
    where the table has none); None without a replay."""
    import pandas as pd

    rp = ocp_dir / "replay.csv"
    if not rp.exists():
        return None
    r = _thin(pd.read_csv(rp))
    rdn = (r["pen_down"].to_numpy(bool) if "pen_down" in r
           else np.interp(r["t"], trj["t"], trj["pen_down"]) > 0.5)
    return {"df": r, "pen_down": rdn}


def _title(summ: dict, mode: str) -> str:
    rpl = summ.get("replay", {})
    return (f"{summ['path']}: OCP ({summ['status']}, {summ.get('transcription', '')}, N = {summ['n_intervals']}, "
            f"{summ['iterations']} iterations, {summ['solve_time_s']:.1f} s) vs per-step LP ({mode} mode); "
            f"torque effort OCP {summ['torque_effort_Nm2s']:.3g} N²m²s\nreplay ({rpl.get('law', '')}): tip error RMS "
            f"{rpl.get('rms_tip_error_mm', float('nan')):.2f} mm, max {rpl.get('max_tip_error_mm', float('nan')):.2f}"
            f" mm, fingertips in contact ≥ {rpl.get('min_fingertips_in_contact', '?')}")


def make(ocp_dir: Path, sim_dir: Path, workspace_dir: Path, out_dir: Path, cfg) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from rich_ocp.core.io import read_json
    from rich_ocp.model.registration import Registration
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

    def paper(P):
        return (np.asarray(P) - frame.origin) @ frame.rotation * 1e3

    mode = "hand" if (sim_dir / "hand_rich.csv").exists() else "object"
    lp = {nm: _thin(pd.read_csv(sim_dir / f"{mode}_{v}.csv"))
          for v, nm in (("rich", "rich_lp"), ("norich", "norich_lp")) if (sim_dir / f"{mode}_{v}.csv").exists()}
    ocp, replay = _ocp_series(trj, paper), _replay_series(ocp_dir, trj)
    fig, ax = plt.subplots(2, 3, figsize=(17, 8))
    rows = (_force_panel(ax[0, 0], ocp, lp) + _torque_panel(ax[0, 1], ocp, lp) + _palm_panel(ax[1, 0], ocp, lp)
            + _ink_panel(ax[0, 2], ocp, replay, lp, paper, mode) + _tip_error_panel(ax[1, 1], replay, lp, mode)
            + _replay_force_panel(ax[1, 2], ocp, replay))
    rows.sort(key=lambda r: (r["panel"] in "def", SOURCE_ORDER[r["series"]], r["panel"]))  # stable
    fig.suptitle(_title(summ, mode), fontsize=10)
    fig.tight_layout()
    out_dir = Path(out_dir)
    fig.savefig(out_dir / f"{name}.png", dpi=130)
    fig.savefig(out_dir / f"{name}.pdf")
    plt.close(fig)
    pd.DataFrame(rows, columns=["panel", "series", "finger", "t", "value", "x_mm", "y_mm"]).to_csv(
        out_dir / f"{name}.csv", index=False, float_format="%.9g")
    return {"figure": str(out_dir / f"{name}.png"), "lp_mode": mode, "series": sorted({r["series"] for r in rows})}
