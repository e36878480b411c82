"""The hypothesis as the paper states it (Sec. I, Fig. 2): the minimal MuJoCo model against its
rigid-body prediction, the writing hand's frozen grip (constant forces, logged), the grip without
the palm contact (no palm force, measured in MuJoCo), and the stage and figure at quick size.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rich_ocp import config as C
from rich_ocp.study import minimal_fig2 as M

QUICK = [Path("configs/config.yaml"), Path("configs/quick.yaml")]
FORCE_COLS = [f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"]
TAU_COLS = [f"tau{k}" for k in range(12)]
ROOT = Path(__file__).resolve().parent.parent


def _case(name: str) -> M.Case:
    return next(c for c in M.CASES if c.name == name)


@pytest.fixture(scope="module")
def mc():
    return C.load_config(QUICK).hypothesis.minimal


# --------------------------------------------------------------------------------------
# The minimal Fig. 2
# --------------------------------------------------------------------------------------
# Margins: "held" = the body moves at most hold_mm (0.1 mm) in 0.5 s under the constant f_e
# (measured: the contact's compliance, ~0.01 mm per |f_f|, and the elliptic cone's creep at
# impratio 100, ~0.013 mm/s at 0.99 mu|f_f|); "moves" = its displacement after 0.5 s is that of
# the rigid body under the excess force, (f_e - L|f_f|) t^2 / 2m, within 5 % (measured <= 1 %).
T = 0.5


def _moved_as_predicted(mc, case, ratio, limit):
    res = M.constant(mc, case, [ratio], T)
    excess = (ratio - limit) * mc.force_N
    want = excess / mc.mass * res["t"][-1] ** 2 / 2
    got = res["disp"][0, -1]
    assert got == pytest.approx(want, rel=0.05), f"{case.name} at {ratio}: {got:.4g} m, rigid body {want:.4g} m"


def _held(mc, case, ratio):
    d = M.constant(mc, case, [ratio], T)["disp"][0]
    assert d.max() <= mc.hold_mm * 1e-3, f"{case.name} at {ratio} |f_f|: moved {d.max() * 1e3:.4f} mm"


def test_reaction_holds_until_the_active_force_when_unloading(mc):
    c = _case("reaction/unload")
    _held(mc, c, 0.9)
    _moved_as_predicted(mc, c, 1.1, 1.0)


def test_reaction_holds_any_load(mc):
    _held(mc, _case("reaction/load"), 3.0)
    res = M.constant(mc, _case("reaction/load"), [3.0], T)
    # the wall's reaction is the active force plus the load (Fig. 2's f_r = -(f_f + f_e))
    assert res["reaction"][0, -1, 0] == pytest.approx(4.0 * mc.force_N, rel=1e-3)


def test_reaction_holds_across_the_line_up_to_friction(mc):
    c = _case("reaction/across")
    _held(mc, c, 0.9 * mc.mu)
    _moved_as_predicted(mc, c, 1.1 * mc.mu, mc.mu)


@pytest.mark.parametrize("name", ["two_active/along", "two_active/across"])
def test_two_active_forces_hold_against_no_disturbance(mc, name):
    _moved_as_predicted(mc, _case(name), 0.05, 0.0)


def test_minimal_table_matches_the_prediction(mc):
    """The ramp's break point and the largest held pulse, measured against predicted with the
    same threshold: ramp within 0.01 |f_f| (measured 0.0005), pulses on the same grid."""
    out = M.run(mc)
    t = pd.DataFrame(out["table"]).set_index("case")
    fin = t["ramp_break_predicted"].notna()
    assert (t.loc[fin, "ramp_break_measured"] - t.loc[fin, "ramp_break_predicted"]).abs().max() <= 0.01, t
    assert t.loc["reaction/load", "ramp_break_measured"] != t.loc["reaction/load", "ramp_break_measured"]  # never
    assert (t["pulse_held_measured"] == t["pulse_held_predicted"]).all(), t
    assert t.loc["two_active/along", "pulse_held_measured"] == 0.0
    cones = pd.DataFrame(out["cones"])
    held = cones[cones["ratio_of_mu_f"] < 1.0]
    # the creep below the friction limit falls ~1/impratio with elliptic cones
    e = held[held["cone"] == "elliptic"].groupby("impratio")["creep_mm_s"].max()
    assert e.loc[100.0] < 0.2 * e.loc[10.0] < 0.2 * 0.2 * e.loc[1.0], e


# --------------------------------------------------------------------------------------
# The writing hand
# --------------------------------------------------------------------------------------
def _exe() -> str:
    return str(Path(sys.executable).parent / "rich-ocp")


def _env() -> dict:
    return dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))


SETS = ["hypothesis.modes=[object,hand]", "hypothesis.variants=[frozen_palm,frozen_nopalm,closed_nopalm]",
        "hypothesis.directions=[off_palm]", "hypothesis.sweep_to=0.5", "hypothesis.sweep_points=5",
        "hypothesis.window_s=0.15", "hypothesis.minimal.pulse_points=4", "hypothesis.minimal.ramp_s=0.5"]


@pytest.fixture(scope="module")
def hand(quick_reg_file, quick_grasp_file, tmp_path_factory):
    """The stage through its CLI at quick size: both modes, the frozen grips and the
    fingers-only closed loop, one direction; the sweep on the palm reaction's line with a
    magnitude below and above the palm's force."""
    out = tmp_path_factory.mktemp("hypothesis")
    args = [_exe(), "hypothesis", "-q", "--config", "configs/config.yaml", "--config", "configs/quick.yaml",
            "--registration", str(quick_reg_file), "--grasp", str(quick_grasp_file), "--out", str(out)]
    for s in SETS:
        args += ["--set", s]
    r = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=600, env=_env())
    assert r.returncode == 0, r.stderr
    tables = {name: pd.read_csv(out / f"{name}.csv") for name in ("table", "sweep", "undisturbed", "trials")}
    return C.load_config(QUICK, SETS), tables, out


@pytest.mark.parametrize("mode, frozen_cols", [("object", FORCE_COLS), ("hand", FORCE_COLS + TAU_COLS)])
def test_frozen_forces_are_constant(hand, mode, frozen_cols):
    """The applied quantities of a frozen run, as logged per step, do not change by a bit: the
    fingertip forces on the pen in object mode (its torques are only logged, J(q)ᵀ f at a posture
    that follows the pen), the joint torques in hand mode. The closed loop's do change."""
    _, out, _ = hand
    u = out["undisturbed"]
    u = u[u["mode"] == mode]
    for v in ("frozen_palm", "frozen_nopalm"):
        r = u[(u["variant"] == v) & ~u["lost"]]
        assert len(r) > 10
        X = r[frozen_cols].to_numpy()
        assert np.all(X == X[0]), f"{mode}/{v}: vary by {np.abs(X - X[0]).max():.3g}"
        assert np.linalg.norm(r[FORCE_COLS].to_numpy()[0]) > 1.0        # a real grip, not zeros
    c = u[u["variant"] == "closed_nopalm"][frozen_cols].to_numpy()
    assert np.abs(c - c[0]).max() > 1e-4


def test_no_palm_variant_has_no_palm_force(hand, quick_reg_file, quick_grasp_file):
    """Without the palm contact MuJoCo's palm sensor reads exactly 0 on every step, although the
    pen is where the palm would touch it; with it the palm pushes (the control)."""
    _, out, _ = hand
    u = out["undisturbed"]
    for v in ("frozen_nopalm", "closed_nopalm"):
        r = u[u["variant"] == v]
        assert (r["xi_meas_N"] == 0.0).all(), v
    r = u[(u["variant"] == "closed_nopalm")]
    assert r["palm_gap_mm"].min() < 0.1            # within 0.1 mm of the internal link
    assert u[u["variant"] == "frozen_palm"]["xi_meas_N"].iloc[0] > 0.01


def test_no_palm_scene_has_no_internal_link_contact(quick_reg_file, quick_grasp_file):
    """The palm-less scene, stepped with the pen pressed onto where the palm is: no contact in
    MuJoCo's list involves the internal link (and with the palm there is one)."""
    import mujoco

    from rich_ocp.sim import object_mode
    from rich_ocp.sim.inputs import load_inputs

    cfg = C.load_config(QUICK)
    inputs = load_inputs(cfg, quick_reg_file, quick_grasp_file, "triangle")
    found = {}
    for palm in (True, False):
        ses = object_mode.session(inputs, cfg, rich=True, palm=palm)
        m, d = ses.scene.model, ses.data
        x_o = np.asarray(inputs.reg.x_o, float)
        n = 0
        for _ in range(200):
            d.xfrc_applied[ses.scene.pen_body, :3] = 0.5 * x_o       # towards the palm contact
            mujoco.mj_step(m, d)
            n += sum(ses.scene.internal_geom in (d.contact[i].geom1, d.contact[i].geom2) for i in range(d.ncon))
        found[palm] = n
    assert found[True] > 0 and found[False] == 0, found


def test_frozen_grip_on_the_palm_line_is_fig2(hand):
    """Fig. 2 in the writing hand: with frozen fingertip forces and a constant force on the palm
    reaction's line, the pen is held for a load into the palm and for an unloading force below
    the palm's force at the freeze, moves above it, and without the palm moves for any force."""
    _, out, _ = hand
    s = out["sweep"]
    assert len(s) == 2 * 2 * 2 * 5
    assert (s["held"] == s["predicted_held"]).all(), s[["variant", "direction", "magnitude_N", "rel_disp_mm",
                                                         "held", "predicted_held"]]
    for mode in ("object", "hand"):
        off = s[(s["mode"] == mode) & (s["variant"] == "frozen_palm") & (s["direction"] == "off_palm")]
        xi0 = off["xi0_N"].iloc[0]
        assert off[off["magnitude_N"].between(1e-9, xi0)]["held"].any()      # a magnitude below xi0 is held
        assert not off[off["magnitude_N"] > xi0]["held"].any()
    nop = s[(s["variant"] == "frozen_nopalm") & (s["magnitude_N"] > 0)]
    assert not nop["held"].any()


def test_table_rows_and_labels(hand):
    cfg, out, _ = hand
    t = out["table"]
    assert list(t["variant"]) == ["frozen_palm", "frozen_nopalm", "closed_nopalm"] * 2
    assert list(t["loop"]) == ["frozen", "frozen", "closed"] * 2
    assert ((t["max_pulse_N"] >= 0) & (t["max_pulse_N"] <= cfg.hypothesis.max_N)).all()
    # the fingers alone in closed loop survive pulses; in object mode (constant forces on the
    # free pen) larger ones than either frozen grip
    c = t[t["variant"] == "closed_nopalm"]
    assert (c["max_pulse_N"] > 0.2).all(), c
    o = t[t["mode"] == "object"].set_index("variant")["max_pulse_N"]
    assert o["frozen_palm"] < o["closed_nopalm"] and o["frozen_nopalm"] < o["closed_nopalm"], o


# --------------------------------------------------------------------------------------
# The stage and the figure
# --------------------------------------------------------------------------------------
def test_cli_stage_outputs_and_figure(hand, tmp_path):
    _, _, out = hand
    for f in ("table.csv", "trials.csv", "sweep.csv", "undisturbed.csv", "minimal_ramp.csv", "minimal_pulses.csv",
              "minimal_table.csv", "minimal_cones.csv", "summary.json"):
        assert (out / f).exists(), f
    summ = json.loads((out / "summary.json").read_text())
    assert set(summ["f_active_N"]) == {"object", "hand"} and min(summ["f_active_N"].values()) > 0
    assert summ["palm_line"]["object"]["source"] == "mujoco"
    from rich_ocp.figures import fig2

    figs = tmp_path / "figs"
    res = fig2.make(out, figs, C.load_config(QUICK, SETS))
    assert (figs / "fig2.png").stat().st_size > 10_000 and (figs / "fig2.pdf").exists()
    assert 0 < res["xi0_ratio_object"] < 1.5
    df = pd.read_csv(figs / "fig2.csv")
    assert set(df["panel"]) == {"a", "b", "c", "d", "e", "f"}
    # a missing input is a one-line error naming the stage to run, exit 2
    r = subprocess.run([_exe(), "figure", "fig2", "-q", "--hypothesis", str(tmp_path / "nope"), "--out", str(figs)],
                       cwd=ROOT, capture_output=True, text=True, timeout=120, env=_env())
    assert r.returncode == 2 and "rich-ocp hypothesis" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_bad_t_s_is_a_one_line_error(quick_reg):
    from rich_ocp.core.errors import UserError
    from rich_ocp.study.hypothesis import hold_plan
    from rich_ocp.sim.inputs import make_plan

    cfg = C.load_config(QUICK)
    plan = make_plan(cfg, quick_reg, "triangle")
    with pytest.raises(UserError, match=r"^hypothesis\.t_s = 500\.0 is after the end of path 'triangle'") as e:
        hold_plan(plan, 500.0, 500.3)
    assert "\n" not in str(e.value)
    held, k = hold_plan(plan, 0.2, 0.2 + 5.0)          # past the path's end: the grid is extended
    assert k == 200 and np.all(held.vel[k:] == 0) and np.all(held.pos[k:] == plan.pos[k])
    assert held.t[-1] == pytest.approx(5.2) and np.allclose(np.diff(held.t), plan.dt)
