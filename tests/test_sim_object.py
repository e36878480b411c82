"""Object-mode simulation (rich_ocp/sim/object_mode.py) at quick sizes: tracking, measured palm
reaction vs ξ*, RICH lowers the finger forces, infeasible steps recorded, failures reported,
bad paths rejected before simulation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rich_ocp import config as C
from rich_ocp import sim
from rich_ocp.cli import main
from rich_ocp.sim.schema import STATUS_CODES, csv_columns
from tests.conftest import QUICK, quick_inputs


def _cfg(extra=None):
    data = C.merged_dict(QUICK)
    if extra:
        data = C.deep_merge(data, extra)
    return C.from_dict(data)


@pytest.fixture(scope="module")
def runs(quick_reg):
    cfg = _cfg()
    inp = quick_inputs(cfg, quick_reg)
    return {v: sim.simulate(inp, cfg, mode="object", rich=(v == "rich")) for v in ("rich", "norich")}, cfg


def test_object_mode_tracks_and_measures_the_reaction(runs):
    r, _ = runs
    for v, run in r.items():
        s = run.summary
        assert s["status"] == "ok" and s["status_code"] == 0, s["failure_reason"]
        assert s["rms_tip_error_mm"] <= 0.5
        assert s["lp_fallbacks"] == 0
        assert list(run.rows.columns) == csv_columns("object")
        assert np.isnan(run.rows[["fm1x", "fm1", "fm3"]].to_numpy()).all()   # no fingertip contacts
    s = r["rich"].summary
    assert s["rich_active_fraction"] > 0.5
    assert s["xi_corr"] >= 0.9                           # measured palm reaction follows ξ*
    assert abs(s["xi_meas_mean_N"] - s["xi_pred_mean_N"]) < 0.2 * s["xi_pred_mean_N"]
    # without RICH nothing pushes the pen into the palm: (almost) no reaction
    assert r["norich"].summary["xi_meas_mean_all_N"] < 0.1 * s["xi_meas_mean_N"]
    assert s["mean_total_force_rich_active_N"] < r["norich"].summary["mean_total_force_rich_active_N"]


def test_infeasible_steps_are_recorded_and_reported(quick_reg):
    """With c_max far below what the paper's normal force needs, every LP is infeasible:
    the run does not crash, records the steps' statuses and counts them, and the pen that
    cannot be held ends the run with a non-zero status."""
    cfg = _cfg({"friction": {"c_max": 0.02}})
    run = sim.simulate(quick_inputs(cfg, quick_reg), cfg, mode="object", rich=True)
    s = run.summary
    st = run.rows["lp_status"].astype(str)
    assert (st != "optimal").all() and len(st) == s["steps_done"]
    assert s["lp_fallbacks"] == s["steps_done"]
    assert (run.rows["d"] < 0).all()
    if s["steps_done"] < s["steps_planned"]:
        assert s["status"] != "ok" and s["status_code"] != 0 and s["failure_reason"]


def test_dropped_pen_is_a_failure(quick_reg):
    """A demand the controller does not know about (3 N lifting the pen off the paper from
    t = 0.2 s, added to the LP's demand) tears the pen off its pose map: the run must end as
    'dropped', at the step the tip error first exceeds the limit, not as a silent success."""
    cfg = _cfg()
    n = np.array(quick_reg.paper_normal, float)
    push = np.concatenate([3.0 * n, np.zeros(3)])
    run = sim.simulate(quick_inputs(cfg, quick_reg), cfg, mode="object", rich=False,
                       w_extra=lambda t: push if t >= 0.2 else np.zeros(6))
    s = run.summary
    assert s["status"] == "dropped" and s["status_code"] == STATUS_CODES["dropped"]
    assert s["steps_done"] < s["steps_planned"] and "t = 0.2" in s["failure_reason"]
    assert s["drop_events"] == 1
    # the log ends at the failing step: the last row is the first one over a limit (the monitors
    # run every few steps, the failure is dated to its row)
    log = run.log
    e = np.sqrt(sum((log[f"tip_{a}"] - log[f"tip_des_{a}"]) ** 2 for a in "xyz")) * 1e3
    over = (e > cfg.sim.drop_tip_mm) | (log["axis_err"] * 1e3 > cfg.sim.drop_axis_mm)
    assert over[-1] and not over[:-1].any()
    assert len(log) == len(run.rows) + int(round(cfg.sim.settle_s * cfg.sim.control_hz))


@pytest.mark.parametrize(
    "entry, words",
    [
        ({"name": "bad_font", "kind": "text", "text": "hi", "font": "nosuchfont"}, ["bad_font", "font"]),
        ({"name": "no_svg", "kind": "svg", "file": "does/not/exist.svg"}, ["no_svg", "exist"]),
        ({"name": "too_big", "kind": "triangle", "side_mm": 80.0}, ["too_big", "writing area"]),
        ({"name": "blank", "kind": "text", "text": "   "}, ["blank"]),
    ],
)
def test_bad_paths_rejected_before_simulation(quick_reg_file, tmp_path, entry, words, capsys):
    out = tmp_path / "out"
    rc = main(["simulate", "--config", str(QUICK[0]), "--config", str(QUICK[1]),
               "--config-json", json.dumps({"paths": [entry]}), "--path", entry["name"],
               "--registration", str(quick_reg_file), "--out", str(out), "-q"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("error:") and len(err.strip().splitlines()) == 1
    for w in words:
        assert w in err
    assert not out.exists() or not any(out.iterdir())            # nothing half-written


def test_unknown_path_name_is_rejected(quick_reg_file, tmp_path, capsys):
    rc = main(["simulate", "--config", str(QUICK[0]), "--config", str(QUICK[1]), "--path", "nope",
               "--registration", str(quick_reg_file), "--out", str(tmp_path / "o"), "-q"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "nope" in err and "triangle" in err


def test_cli_writes_outputs(quick_reg_file, tmp_path):
    out = tmp_path / "sim"
    rc = main(["simulate", "--config", str(QUICK[0]), "--config", str(QUICK[1]), "--path", "triangle",
               "--mode", "object", "--variant", "norich", "--registration", str(quick_reg_file),
               "--out", str(out), "-q"])
    assert rc == 0
    assert {"object_norich.csv", "object_norich_summary.json", "plan.csv"} <= {p.name for p in out.iterdir()}
    s = json.loads((out / "object_norich_summary.json").read_text())
    assert s["status"] == "ok" and s["variant"] == "norich"
