"""Hand mode (rich_ocp.sim_hand): the torque-controlled hand holds the pen through real
contacts only, and failures are reported, not hidden. Quick sizes (a short path)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rich_ocp import config as C
from rich_ocp import paths as P
from rich_ocp.hand import load_hand_description
from rich_ocp.sim_hand import HandModeConfig, STATUS_CODES, csv_columns, simulate_hand
from rich_ocp.workspace import compute

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def setup():
    cfg = C.from_dict(C.merged_dict([ROOT / "configs" / "config.yaml"]))
    desc = load_hand_description(ROOT / cfg.hand.description)
    reg_file = ROOT / "results" / "workspace" / "registration.json"
    if reg_file.exists():
        reg = json.loads(reg_file.read_text())
    else:  # pragma: no cover - fresh checkout
        pytest.skip("needs results/workspace/registration.json (rich-ocp workspace)")
    paper = P.PaperFrame.from_normal(reg["pen_tip"], reg["paper_normal"], cfg.sim.paper_x_hint)
    spec = P.parse_path_spec({"name": "short", "kind": "triangle", "side_mm": 6.0})
    plan = P.plan(spec, P.WritingConfig(), paper, 0.001)
    return cfg, desc, reg, plan


def test_short_run_holds_pen_and_reports_forces(setup):
    cfg, desc, reg, plan = setup
    run = simulate_hand(desc, reg, plan, cfg, rich=True, hc=HandModeConfig(record_hz=10))
    s = run.summary
    assert s["status"] == "ok", s["failure"]
    assert s["status_code"] == 0 and s["completed"]
    assert s["rms_tip_error_mm"] <= 2.0
    df = run.rows
    assert list(df.columns) == csv_columns()
    assert len(df) == len(plan.t)
    # all three fingertips touch the pen and the measured contact forces are reported
    assert (df["n_contacts"] == 3).mean() > 0.99
    fm = df[["fm1", "fm2", "fm3"]].to_numpy()
    assert np.all(np.isfinite(fm)) and np.all(fm.mean(axis=0) > 0.5)
    # the hand applies the commanded forces: measured total within 25 % of the LP's on average
    ratio = df[["fm1", "fm2", "fm3"]].sum(axis=1).mean() / df[["f1", "f2", "f3"]].sum(axis=1).mean()
    assert 0.75 < ratio < 1.25, ratio
    assert run.frames_qpos.shape[0] == len(run.frames_t) > 0


@pytest.mark.parametrize("how", ["zero_grip", "tiny_mu"])
def test_failure_is_reported_not_hidden(setup, how):
    cfg, desc, reg, plan = setup
    kw = {}
    if how == "zero_grip":
        kw["zero_grip"] = True
    else:
        cfg = C.from_dict(C.deep_merge(cfg.to_dict(), {"friction": {"mu": 0.02}}))
    run = simulate_hand(desc, reg, plan, cfg, rich=True, hc=HandModeConfig(record_hz=0), **kw)
    s = run.summary
    assert s["status"] in ("dropped", "slip", "unstable"), s
    assert s["status_code"] == STATUS_CODES[s["status"]] != 0
    assert not s["completed"] and s["failure"]
