"""fig_ocp_margin: the price of robustness — the OCP's torque effort against the friction margin.

Input: the ``ocp-margin`` stage's ``table.csv`` (:func:`rich_ocp.ocp.stage.margin_study`): per
path the OCP solved with ``ocp.min_friction_margin_N`` at each margin. Left: the torque effort
``∫ ‖τ‖² dt`` [N² m² s] on the dense trajectory against the margin asked for, one line per path
(log scale). Right: the smallest friction margin reached on the dense trajectory (design μ, the
rows' coefficient) against the margin asked for, with the diagonal: the rows hold between the
nodes too (docs/conventions.md, "The plan's safety margin").

``fig_ocp_margin.csv`` (the plotted data): ``path``, ``margin_N``, ``torque_effort_Nm2s``,
``effort_ratio`` (to the path's smallest margin), ``min_friction_margin_design_mu_N``,
``min_friction_margin_mu_N``, ``min_normal_force_N``, ``status``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rich_ocp.figures import require, save

COLUMNS = ["path", "margin_N", "torque_effort_Nm2s", "effort_ratio", "min_friction_margin_design_mu_N",
           "min_friction_margin_mu_N", "min_normal_force_N", "status"]


def make(study_dir: Path, out_dir: Path, cfg) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    study_dir = require(study_dir, ("table.csv",), "fig_ocp_margin", "ocp-margin")
    t = pd.read_csv(study_dir / "table.csv")
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11.0, 4.2))
    out: dict[str, Any] = {"effort_Nm2s": {}}
    for path in dict.fromkeys(t["path"]):
        s = t[t["path"] == path].sort_values("margin_N")
        ok = s["success"].astype(bool).to_numpy()
        a1.plot(s["margin_N"][ok], s["torque_effort_Nm2s"][ok], "o-", label=f"{path} (N = {int(s['N'].iloc[0])})")
        a2.plot(s["margin_N"][ok], s["min_friction_margin_design_mu_N"][ok], "o-", label=path)
        for r in s.itertuples():
            out["effort_Nm2s"][f"{path}/{r.margin_N:g}"] = float(r.torque_effort_Nm2s)
    a1.set_yscale("log")
    a1.set_xlabel("friction margin asked for, ocp.min_friction_margin_N [N]")
    a1.set_ylabel("torque effort ∫‖τ‖² dt [N² m² s]")
    a1.set_title("the price of robustness", fontsize=10)
    a1.grid(alpha=0.3, which="both")
    a1.legend(fontsize=8)
    m = np.asarray(t["margin_N"], float)
    lim = [min(0.0, float(np.nanmin(t["min_friction_margin_design_mu_N"]))) - 0.05, float(m.max()) + 0.1]
    a2.plot(lim, lim, "k:", lw=1, label="reached = asked")
    a2.set_xlabel("friction margin asked for [N]")
    a2.set_ylabel("smallest margin on the dense trajectory [N]")
    a2.set_title(f"margin reached between the nodes (design μ_d = {cfg.ocp.mu_scale:g} μ)", fontsize=10)
    a2.grid(alpha=0.3)
    a2.legend(fontsize=8)
    fig.tight_layout()
    save(fig, t.reindex(columns=COLUMNS), out_dir, "fig_ocp_margin", dpi=110, float_format="%.6g")
    return out
