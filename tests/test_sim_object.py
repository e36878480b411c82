"""Object-mode simulation (rich_ocp/sim.py) at quick sizes: tracking, measured palm
reaction vs ξ*, RICH lowers the finger forces, rows self-consistent, infeasible steps
recorded, failures reported, bad paths rejected before simulation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rich_ocp import config as C
from rich_ocp import rich, sim
from rich_ocp.cli import main
from rich_ocp.errors import UserError
from rich_ocp.hand import load_hand_description

QUICK = [Path("configs/config.yaml"), Path("configs/quick.yaml")]
# The default paper (derived by the workspace stage) puts the palm contact on the paper
# side of the axis, so RICH is active while the tip presses on the paper.
TILTED: dict = {}


@pytest.fixture(scope="module")
def reg_file(quick_reg_file):
    return quick_reg_file


@pytest.fixture(scope="module")
def reg(quick_reg):
    return quick_reg


def _cfg(extra=None):
    data = C.merged_dict(QUICK)
    data = C.deep_merge(data, TILTED)
    if extra:
        data = C.deep_merge(data, extra)
    return C.from_dict(data)


@pytest.fixture(scope="module")
def runs(reg):
    cfg = _cfg()
    desc = load_hand_description(cfg.hand.description)
    plan = sim.make_plan(cfg, reg, "triangle")
    return {v: sim.simulate_object(desc, reg, plan, cfg, rich=(v == "rich")) for v in ("rich", "norich")}, cfg


def test_object_mode_tracks_and_measures_the_reaction(runs):
    r, _ = runs
    for v, run in r.items():
        s = run.summary
        assert s["status"] == "ok" and s["status_code"] == 0, s["failure_reason"]
        assert s["rms_tip_error_mm"] <= 0.5
        assert s["lp_fallbacks"] == 0
        assert list(run.rows.columns) == sim.csv_columns()
        assert np.isnan(run.rows[["fm1x", "fm1", "fm3"]].to_numpy()).all()   # no fingertip contacts
    s = r["rich"].summary
    assert s["rich_active_fraction"] > 0.5
    assert s["xi_corr"] >= 0.9                           # measured palm reaction follows ξ*
    assert abs(s["xi_meas_mean_N"] - s["xi_pred_mean_N"]) < 0.2 * s["xi_pred_mean_N"]
    # without RICH nothing pushes the pen into the palm: (almost) no reaction
    assert r["norich"].summary["xi_meas_mean_all_N"] < 0.1 * s["xi_meas_mean_N"]
    assert s["mean_total_force_rich_active_N"] < r["norich"].summary["mean_total_force_rich_active_N"]


def test_rows_use_their_own_geometry(runs, reg):
    """ξ*, w̃ and G_f f = w̃ recomputed from a row's logged geometry alone."""
    r, cfg = runs
    df = r["rich"].rows
    p_r = np.array(reg.p_r, float)
    for k in np.linspace(0, len(df) - 1, 25).astype(int):
        row = df.iloc[k]
        P = row[[f"p{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy(float).reshape(3, 3)
        com = row[["com_x", "com_y", "com_z"]].to_numpy(float)
        tip = row[["tip_x", "tip_y", "tip_z"]].to_numpy(float)
        wd = row[[f"wd{i}" for i in range(6)]].to_numpy(float)
        f = row[[f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy(float)
        z = (com - tip) / np.linalg.norm(com - tip)
        x_o = rich.object_frame(z, com, p_r)[0]
        w_t, xi = rich.reduced_wrench(wd, P, com, tip, p_r, x_o)
        assert row["xi_pred"] == pytest.approx(float(xi), rel=1e-6, abs=1e-9)
        G = rich.grasp_matrix(P, com)
        np.testing.assert_allclose(G @ f, w_t, atol=1e-6 * max(1.0, np.abs(w_t).max()))
        np.testing.assert_allclose(row[["f1", "f2", "f3"]].to_numpy(float),
                                   np.linalg.norm(f.reshape(3, 3), axis=1), rtol=1e-7)


def test_infeasible_steps_are_recorded_and_reported(reg):
    """With c_max far below what the paper's normal force needs, every LP is infeasible:
    the run does not crash, records the steps' statuses and counts them, and the pen that
    cannot be held ends the run with a non-zero status."""
    cfg = _cfg({"friction": {"c_max": 0.02}})
    desc = load_hand_description(cfg.hand.description)
    plan = sim.make_plan(cfg, reg, "triangle")
    run = sim.simulate_object(desc, reg, plan, cfg, rich=True)
    s = run.summary
    st = run.rows["lp_status"].astype(str)
    assert (st != "optimal").all() and len(st) == s["steps_done"] > 0
    assert s["lp_fallbacks"] == s["steps_done"]
    assert (run.rows["d"] < 0).all()
    if s["steps_done"] < s["steps_planned"]:
        assert s["status"] != "ok" and s["status_code"] != 0 and s["failure_reason"]


def test_dropped_pen_is_a_failure(reg):
    """A disturbance the controller does not know about (3 N lifting the pen off the paper
    from t = 0.2 s, added to the LP's demand) tears the pen off its pose map: the run must
    end as 'dropped', not as a silent success."""
    cfg = _cfg()
    desc = load_hand_description(cfg.hand.description)
    plan = sim.make_plan(cfg, reg, "triangle")
    n = np.array(reg.paper_normal, float)
    push = np.concatenate([3.0 * n, np.zeros(3)])
    run = sim.simulate_object(desc, reg, plan, cfg, rich=False,
                              w_extra=lambda t: push if t >= 0.2 else np.zeros(6))
    s = run.summary
    assert s["status"] == "dropped" and s["status_code"] == sim.STATUS_CODES["dropped"]
    assert s["steps_done"] < s["steps_planned"] and "t = 0.2" in s["failure_reason"]
    assert s["drop_events"] == 1


@pytest.mark.parametrize(
    "entry, words",
    [
        ({"name": "bad_font", "kind": "text", "text": "hi", "font": "nosuchfont"}, ["bad_font", "font"]),
        ({"name": "no_svg", "kind": "svg", "file": "does/not/exist.svg"}, ["no_svg", "exist"]),
        ({"name": "too_big", "kind": "triangle", "side_mm": 80.0}, ["too_big", "writing area"]),
        ({"name": "blank", "kind": "text", "text": "   "}, ["blank"]),
    ],
)
def test_bad_paths_rejected_before_simulation(reg_file, tmp_path, entry, words, capsys):
    out = tmp_path / "out"
    rc = main(["simulate", "--config", str(QUICK[0]), "--config", str(QUICK[1]),
               "--config-json", json.dumps({"paths": [entry]}), "--path", entry["name"],
               "--registration", str(reg_file), "--out", str(out), "-q"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("error:") and len(err.strip().splitlines()) == 1
    for w in words:
        assert w in err
    assert not out.exists() or not any(out.iterdir())            # nothing half-written


def test_unknown_path_name_is_rejected(reg_file, tmp_path, capsys):
    rc = main(["simulate", "--config", str(QUICK[0]), "--config", str(QUICK[1]), "--path", "nope",
               "--registration", str(reg_file), "--out", str(tmp_path / "o"), "-q"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "nope" in err and "triangle" in err


def test_cli_writes_outputs(reg_file, tmp_path):
    out = tmp_path / "sim"
    rc = main(["simulate", "--config", str(QUICK[0]), "--config", str(QUICK[1]),
               "--config-json", json.dumps(TILTED), "--path", "triangle", "--mode", "object",
               "--variant", "norich", "--registration", str(reg_file), "--out", str(out), "-q"])
    assert rc == 0
    assert {"object_norich.csv", "object_norich_summary.json", "plan.csv"} <= {p.name for p in out.iterdir()}
    s = json.loads((out / "object_norich_summary.json").read_text())
    assert s["status"] == "ok" and s["variant"] == "norich"
