"""The paper's claims as tests: one case per entry of rich_ocp/study/claims.py's ``CLAIMS`` (the entries
the claims table is built from), measured on quick-sized runs of the stages it reads and judged
by its rule against its named thresholds; a claim that does not hold here is an
``xfail(strict=True)`` carrying its measured numbers (it turns into a failure the day it starts
to hold, so the verdict is revisited). Beside them, tests with their own margins (Q_g, the total
force where RICH is active, the palm force in object mode).

Also: the force decomposition of rich_ocp/study/claims.py against physics (``G_f f_m = w̃``,
``G_f f_i = 0``, ``‖f‖² = ‖f_m‖² + ‖f_i‖²``, ``f_m`` against numpy's pseudo-inverse), the palm
force taken apart (rich_ocp/study/xi_balance.py: Newton's law of the pen along x_o with the logged
forces), the sensitivity stage, and the claims stage's outputs and errors.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rich_ocp.study import claims
from rich_ocp import config as C
from rich_ocp.core import rich
from rich_ocp.sim import stage
from tests.conftest import QUICK

MUCH = C.Config().claims.much_smaller_pct  # "much smaller": a saving of at least this (25 %)


def _with_claims(**claims_block):
    """The quick config with a claims block; a `sensitivity` given replaces the default map
    (config files merge into it: the default keys are dropped with empty lists)."""
    block = dict(claims_block)
    if "sensitivity" in block:
        block["sensitivity"] = {**{k: [] for k in C.Config().claims.sensitivity}, **block["sensitivity"]}
    return C.from_dict(C.deep_merge(C.merged_dict(QUICK), {"claims": block}))


@pytest.fixture(scope="module")
def cfg():
    return C.load_config(QUICK)


@pytest.fixture(scope="module")
def sim_run(cfg, quick_reg_file, quick_grasp_file, tmp_path_factory):
    """``sim_run(mode, variant)``: the quick triangle run through the stage (each run once per
    module), its directory; a run that is not ``ok`` fails the test that asks for it."""
    d = tmp_path_factory.mktemp("claims") / "sim" / "triangle"
    d.mkdir(parents=True)
    done: dict[tuple[str, str], dict] = {}

    def get(mode: str, variant: str) -> Path:
        if (mode, variant) not in done:
            done[(mode, variant)] = stage.run(cfg, d, path="triangle", mode=mode, variant=variant,
                                              registration=quick_reg_file, grasp=quick_grasp_file)
        s = done[(mode, variant)]
        assert s["status"] == "ok", (mode, variant, s["status"], s.get("failure_reason"))
        return d

    return get


@pytest.fixture(scope="module")
def runs(sim_run):
    """Quick triangle runs: object and hand mode, with and without RICH, through the stage."""
    for mode in ("object", "hand"):
        for v in ("rich", "norich"):
            d = sim_run(mode, v)
    return d


@pytest.fixture(scope="module")
def table(runs):
    rows = []
    for mode in ("object", "hand"):
        for v in ("rich", "norich"):
            df = pd.read_csv(runs / f"{mode}_{v}.csv")
            rows.append(claims.decomposition_row(df, path="triangle", mode=mode, variant=v, setting="default",
                                                 objective="margin", status="ok"))
    return claims.savings(pd.DataFrame(rows)).set_index("mode")


# --------------------------------------------------------------------------------------
# The decomposition is physics
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("mode,variant", [("object", "rich"), ("object", "norich"), ("hand", "rich")])
def test_decomposition_parts_are_the_range_and_null_space_of_G_f(runs, mode, variant):
    df = pd.read_csv(runs / f"{mode}_{variant}.csv").iloc[::7]
    d = claims.decompose(df)
    P = df[[f"p{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy().reshape(-1, 3, 3)
    com = df[["com_x", "com_y", "com_z"]].to_numpy()
    wd = df[[f"wd{k}" for k in range(6)]].to_numpy()
    wt = wd - rich.reaction_wrench(df["xi_pred"].to_numpy(), com, df[["pr_x", "pr_y", "pr_z"]].to_numpy(),
                                   df[["xo_x", "xo_y", "xo_z"]].to_numpy())
    f = df[[f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy()
    worst = {"Gfm": 0.0, "Gfi": 0.0, "pinv": 0.0, "pyth": 0.0}
    for k in range(len(df)):
        G = rich.grasp_matrix(P[k], com[k])
        worst["Gfm"] = max(worst["Gfm"], np.abs(G @ d["f_m"][k] - wt[k]).max())      # f_m produces w~
        worst["Gfi"] = max(worst["Gfi"], np.abs(G @ d["f_i"][k]).max())               # f_i is internal
        worst["pinv"] = max(worst["pinv"], np.abs(np.linalg.pinv(G) @ wt[k] - d["f_m"][k]).max())  # numpy's G^#
        worst["pyth"] = max(worst["pyth"], abs(f[k] @ f[k] - d["f_m"][k] @ d["f_m"][k] - d["f_i"][k] @ d["f_i"][k]))
    assert worst["Gfm"] <= 1e-9 and worst["Gfi"] <= 1e-9, worst
    assert worst["pinv"] <= 1e-9, worst
    assert worst["pyth"] <= 1e-9, worst
    np.testing.assert_allclose(d["total"], df[["f1", "f2", "f3"]].to_numpy().sum(axis=1), atol=1e-12)


def test_decomposition_detects_a_wrong_reaction(runs):
    """Mutation check: the same rows with xi_pred doubled no longer split consistently
    (f - G^# w~ leaves the null space), so the test above can fail."""
    df = pd.read_csv(runs / "object_rich.csv").iloc[::50].copy()
    df["xi_pred"] *= 2.0
    d = claims.decompose(df)
    P = df[[f"p{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy().reshape(-1, 3, 3)
    com = df[["com_x", "com_y", "com_z"]].to_numpy()
    res = max(np.abs(rich.grasp_matrix(P[k], com[k]) @ d["f_i"][k]).max() for k in range(len(df)))
    assert res > 1e-4


# --------------------------------------------------------------------------------------
# The palm force taken apart (rich_ocp/study/xi_balance.py): Newton's law of the pen along x_o
# --------------------------------------------------------------------------------------
def _xyz(df, prefix):
    return df[[f"{prefix}{a}" for a in "xyz"]].to_numpy()


def _terms_by_hand(df):
    """The terms of xi_meas - xi* recomputed row by row with plain dot products (docs/conventions.md,
    "The palm force taken apart"), independently of rich_ocp.study.xi_balance."""
    xo, F_d = _xyz(df, "xo_"), df[["wd0", "wd1", "wd2"]].to_numpy()
    f = sum(_xyz(df, f"f{i}") for i in (1, 2, 3))
    fm = sum(_xyz(df, f"fm{i}") for i in (1, 2, 3))
    fm = f if np.isnan(fm).all() else fm                  # object mode: the LP's forces act as they are
    fe, fp, fo, ma = _xyz(df, "paper_model_"), _xyz(df, "paper_"), _xyz(df, "other_"), _xyz(df, "inertial_")
    out = {k: np.zeros(len(df)) for k in ("fingertips", "paper", "inertia", "other_contacts", "lp", "newton")}
    for k in range(len(df)):
        x = xo[k]
        out["fingertips"][k] = np.dot(x, fm[k] - f[k])
        out["paper"][k] = np.dot(x, fp[k] - fe[k])
        out["inertia"][k] = np.dot(x, F_d[k] + fe[k] - ma[k])
        out["other_contacts"][k] = np.dot(x, fo[k])
        out["lp"][k] = np.dot(x, f[k] - F_d[k])           # the LP's force balance along x_o: = xi*
        out["newton"][k] = np.dot(x, fm[k] + fp[k] + fo[k] - ma[k])   # Newton along x_o: = xi_meas
    return out


@pytest.mark.parametrize("mode", ["object", "hand"])
def test_xi_decomposition_is_exact_and_newton_closes(sim_run, mode):
    """xi_meas - xi* = fingertips + paper + inertia + other contacts + residual on every row, each
    term equal to its row-by-row recomputation to 1e-9 N; and the residual is physics, not a
    remainder: the LP's forces give xi* = x_o (sum f - F_d) to round-off, and Newton's law with the
    logged forces gives xi_meas to MuJoCo's solver tolerance. Measured (quick triangle): residual
    RMS 2.3e-6 N, max 6e-5 N in hand mode; 1e-14 N in object mode."""
    from rich_ocp.study import xi_balance as X

    df = pd.read_csv(sim_run(mode, "rich") / f"{mode}_rich.csv")
    t = X.terms(df)
    ref = _terms_by_hand(df)
    for k in X.TERMS[:-1]:
        np.testing.assert_allclose(t[k], ref[k], rtol=0, atol=1e-9, err_msg=k)
    diff = df.xi_meas.to_numpy() - df.xi_pred.to_numpy()
    np.testing.assert_allclose(sum(t[k] for k in X.TERMS), diff, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ref["lp"], df.xi_pred.to_numpy(), rtol=0, atol=1e-9)
    closure = df.xi_meas.to_numpy() - ref["newton"]
    np.testing.assert_allclose(t["residual"], closure, rtol=0, atol=1e-9)
    worst, rms = np.abs(closure).max(), np.sqrt(np.mean(closure**2))
    if mode == "object":
        assert worst <= 1e-9, worst
        assert np.abs(t["fingertips"]).max() == 0.0
    else:
        assert rms <= 1e-5 and worst <= 1e-3, (rms, worst)
        assert np.abs(t["fingertips"]).max() > 1e-3           # hand mode: the fingertips do not apply f exactly
    # the mutation check: a fingertip's measured force left out no longer closes Newton's law
    bad = df.copy()
    for a in "xyz":
        bad[f"fm1{a}" if mode == "hand" else f"f1{a}"] *= 0.5
    res_bad = X.terms(bad)["residual"] if mode == "hand" else bad.xi_meas - _terms_by_hand(bad)["newton"]
    assert np.abs(res_bad).max() > 1e-2


def test_xi_subsets_are_computed_as_documented(cfg, sim_run):
    """The table's three subsets recomputed with scipy directly: the RICH-active rows (x_o F_d > 0),
    the quasi-static ones (|central second difference of com| <= 0.5 m/s^2) and the zero-phase
    Butterworth low-pass of order 2 (filtfilt, default padding) at wrench.pos_hz of xi_meas and
    xi_pred over the whole run, correlated on the RICH-active rows; the variance shares sum to 1."""
    from scipy.signal import butter, filtfilt

    from rich_ocp.study import xi_balance as X

    df = pd.read_csv(sim_run("hand", "rich") / "hand_rich.csv")
    hz = float(cfg.wrench.pos_hz)
    rows = {r["subset"]: r for r in X.table(df, path="triangle", mode="hand", cutoff_hz=hz)}
    assert list(rows) == list(X.SUBSETS)
    xm, xs = df.xi_meas.to_numpy(), df.xi_pred.to_numpy()
    act = np.einsum("ij,ij->i", _xyz(df, "xo_"), df[["wd0", "wd1", "wd2"]].to_numpy()) > 0
    assert rows["rich_active"]["steps"] == act.sum()
    assert abs(rows["rich_active"]["corr"] - np.corrcoef(xm[act], xs[act])[0, 1]) <= 1e-12
    dt = 1.0 / cfg.sim.control_hz
    com = _xyz(df, "com_")
    acc = np.full(len(df), np.inf)
    acc[1:-1] = np.linalg.norm(com[2:] - 2 * com[1:-1] + com[:-2], axis=1) / dt**2
    qs = act & (acc <= 0.5)
    assert rows["quasi_static"]["steps"] == qs.sum() > 0
    assert abs(rows["quasi_static"]["corr"] - np.corrcoef(xm[qs], xs[qs])[0, 1]) <= 1e-12
    b, a = butter(2, hz / (0.5 / dt))
    fm_, fs_ = filtfilt(b, a, xm), filtfilt(b, a, xs)
    assert abs(rows["filtered"]["corr"] - np.corrcoef(fm_[act], fs_[act])[0, 1]) <= 1e-9
    d = filtfilt(b, a, xm - xs)[act]
    assert abs(rows["filtered"]["rms_diff_N"] - np.sqrt(np.mean(d**2))) <= 1e-9
    for r in rows.values():
        assert abs(sum(r[f"share_{t}"] for t in X.TERMS) - 1.0) <= 1e-9, r
        assert r["cutoff_hz"] == hz and r["quasi_static_acc_m_s2"] == 0.5


def test_xi_decomposition_rejects_old_tables(sim_run):
    from rich_ocp.study import xi_balance as X

    df = pd.read_csv(sim_run("object", "rich") / "object_rich.csv").drop(columns=["inertial_x"])
    with pytest.raises(ValueError, match="inertial_x"):
        X.terms(df)


def _hypothesis_dir(path: Path, minimal_ok: bool = True, sweep_agree: int = 10) -> Path:
    """The hypothesis stage's three tables in their documented layout (docs/data.md), numbers made
    up for the rule: the minimal model on its prediction or off it, and a 10-cell sweep of which
    ``sweep_agree`` cells are held or move as predicted."""
    path.mkdir(parents=True, exist_ok=True)
    nan = float("nan")
    brk = 1.03 if minimal_ok else 0.5
    pd.DataFrame([("reaction/unload", brk, 1.03, 1.0, 1.0), ("reaction/load", nan, nan, 3.0, 3.0),
                  ("two_active/along", 0.03, 0.03, 0.0, 0.0)],
                 columns=["case", "ramp_break_measured", "ramp_break_predicted", "pulse_held_measured",
                          "pulse_held_predicted"]).to_csv(path / "minimal_table.csv", index=False)
    pd.DataFrame([("hand", "frozen_palm", "off_palm", 0.25 * k, k < 5, (k < 5) == (k < sweep_agree))
                  for k in range(10)],
                 columns=["mode", "variant", "direction", "ratio", "predicted_held", "held"]).to_csv(
        path / "sweep.csv", index=False)
    pd.DataFrame([("hand", "frozen_palm", "off_palm", 0.6), ("hand", "frozen_nopalm", "off_palm", 0.0)],
                 columns=["mode", "variant", "direction", "max_pulse_N"]).to_csv(path / "table.csv", index=False)
    return path


def test_fig2_row_rule(tmp_path):
    """reproduced: the minimal model as predicted and >= 90 % of the hand sweep's cells; partly: the
    minimal model only; not reproduced: neither."""
    assert claims.fig2_row(None) is None
    assert claims.fig2_row(_hypothesis_dir(tmp_path / "a"))["verdict"] == "reproduced"
    assert claims.fig2_row(_hypothesis_dir(tmp_path / "b", sweep_agree=8))["verdict"] == "partly"
    r = claims.fig2_row(_hypothesis_dir(tmp_path / "c", minimal_ok=False, sweep_agree=8))
    assert r["verdict"] == "not reproduced" and "reaction/unload breaks at 0.500 (predicted 1.030)" in r["reproduced"]
    assert "80% of 10 cells" in claims.fig2_row(_hypothesis_dir(tmp_path / "d", sweep_agree=8))["reproduced"]


def test_fig2_hook_and_the_closed_loop_row(cfg, sim_run, tmp_path):
    """The Fig. 2 row comes from the hypothesis stage only (fig2_row: None without it); the
    disturbance stage's comparison is its own, honestly named closed-loop row."""
    assert claims.fig2_row(None) is None
    d = sim_run("object", "rich")
    sim_run("object", "norich")
    dist = tmp_path / "dist"
    dist.mkdir()
    same = [("object", v, dr, 1.4) for v in ("rich", "norich") for dr in ("into_palm", "off_palm")]
    pd.DataFrame(same, columns=["mode", "variant", "direction", "max_pulse_N"]).to_csv(dist / "table.csv", index=False)
    out = tmp_path / "c1"
    out.mkdir()
    claims.run(cfg, out, sim_dirs=[d], modes=("object",), disturbance_dir=dist)
    v = dict(pd.read_csv(out / "claims.csv")[["claim", "verdict"]].to_numpy())
    assert v[claims.CLOSED_LOOP_CLAIM] == "not reproduced" and claims.FIG2_CLAIM not in v
    out2 = tmp_path / "c2"
    out2.mkdir()
    claims.run(cfg, out2, sim_dirs=[d], modes=("object",), disturbance_dir=dist,
               hypothesis_dir=_hypothesis_dir(tmp_path / "hyp"))
    t = pd.read_csv(out2 / "claims.csv")
    order = list(t.claim)
    assert order.index(claims.FIG2_CLAIM) == order.index(claims.CLOSED_LOOP_CLAIM) - 1
    row = t[t.claim == claims.FIG2_CLAIM].iloc[0]
    assert row.verdict == "reproduced" and "100% of 10 cells" in row.reproduced and row.figure == "fig2"
    from docutils.core import publish_parts
    import io

    err = io.StringIO()
    publish_parts((out2 / "report.rst").read_text(), writer="html",
                  settings_overrides={"warning_stream": err, "report_level": 2})
    assert err.getvalue() == "", err.getvalue()
    assert "Why the measured palm force differs" in (out2 / "report.rst").read_text()
    with pytest.raises(claims.UserError, match="does not exist"):
        claims.run(cfg, tmp_path, sim_dirs=[d], modes=("object",), hypothesis_dir=tmp_path / "nowhere")


def test_xi_row_names_the_cause(cfg, sim_run, tmp_path):
    """The claims stage writes xi_decomposition.csv (3 subsets per RICH run) and the xi row carries
    the hand-mode correlations (RICH-active, quasi-static, filtered) and the measured cause, with
    the verdict "partly" (object mode follows xi*, hand mode does not); fig_claims draws them
    (panels d, e)."""
    from rich_ocp.study import xi_balance as X
    from rich_ocp.figures import fig_claims

    d = sim_run("hand", "rich")
    sim_run("object", "rich")
    sim_run("object", "norich")
    out = tmp_path / "claims"
    out.mkdir()
    claims.run(cfg, out, sim_dirs=[d], modes=("object",))
    xd = pd.read_csv(out / "xi_decomposition.csv")
    assert list(xd.columns) == list(X.COLUMNS) and list(xd.subset) == list(X.SUBSETS)
    # the row from the hand run's decomposition (the force rows need hand mode's run without RICH)
    hand = X.table(pd.read_csv(d / "hand_rich.csv"), path="triangle", mode="hand", cutoff_hz=cfg.wrench.pos_hz)
    ctx = {"sim_summaries": {("triangle", "hand", "rich"): json.loads((d / "hand_rich_summary.json").read_text()),
                             ("triangle", "object", "rich"): json.loads((d / "object_rich_summary.json").read_text())},
           "xi_decomposition": pd.concat([xd, pd.DataFrame(hand)], ignore_index=True)}
    row = [r for r in claims.claims_table(ctx, MUCH) if r["claim"].startswith("the internal force behaves")][0]
    txt = row["reproduced"]
    for words in ("triangle hand: corr", "quasi-static", f"filtered to {cfg.wrench.pos_hz:g} Hz", "cause:",
                  "fingertips", "paper", "inertia", "other contacts"):
        assert words in txt, (words, txt)
    assert row["verdict"] == "partly", row       # measured: object 1.00, hand 0.53 (quick triangle)
    fig = tmp_path / "fig"
    fig.mkdir()
    fig_claims.make(out, fig, cfg)
    f = pd.read_csv(fig / "fig_claims.csv", comment="#")
    assert {"d", "e"} <= set(f.panel)
    np.testing.assert_allclose(f[f.panel == "d"].value.to_numpy(), xd["corr"].to_numpy(), rtol=1e-5)


# --------------------------------------------------------------------------------------
# The claims: one test per entry of claims.CLAIMS
# --------------------------------------------------------------------------------------
def test_rich_raises_grasp_quality(quick_grasp):
    """Fig. 5: Q_g with RICH above Q_g without, by more than the claim's rule asks (the q_g entry
    below). Quick grid measured: 3 samples non-degenerate both ways, all higher, mean 0.030 ->
    0.186 (x6); margins: at least 3 samples, mean x1.5 (the default grid: 72 samples, 0.030 ->
    0.159)."""
    cmp = quick_grasp["comparison"]
    assert cmp["n_both"] >= 3, cmp
    assert cmp["fraction_rich_higher"] >= claims.Q_G_HIGHER_FRACTION, cmp
    assert cmp["mean_q_g_both"] > 1.5 * cmp["mean_q_g_norich_both"], cmp
    assert cmp["n_nondegenerate"] >= cmp["n_nondegenerate_norich"], cmp


@pytest.mark.parametrize("mode", ["object", "hand"])
def test_rich_lowers_the_total_force_where_active(table, mode):
    """Figs. 7-8, read literally: RICH lowers the total fingertip force on the RICH-active
    steps. Measured on the quick triangle with the LP's unique (tie-broken) optimum: object
    3.3 %, hand 4.2 % (before the tie-break: object 3.2 %, hand 3.5 %; default triangle 4.3 %,
    4.7 %); margin: > 1 %."""
    r = table.loc[mode]
    assert r.active_fraction > 0.5, r
    assert r.saving_total_pct > 1.0, r


def test_measured_reaction_follows_xi_star_in_object_mode(sim_run):
    """Figs. 7-8 (d): the palm's measured force follows eq. (6)'s xi*. Measured corr 0.9995 and
    RMS difference 2.6 mN on a ~60 mN force (quick triangle); margins: corr >= 0.95,
    RMS <= 10 mN."""
    s = json.loads((sim_run("object", "rich") / "object_rich_summary.json").read_text())
    assert s["xi_corr"] >= 0.95, s
    assert s["xi_rms_diff_N"] <= 0.01, s


HYPOTHESIS_SETS = ["hypothesis.modes=[object,hand]", "hypothesis.variants=[frozen_palm,frozen_nopalm]",
                   "hypothesis.directions=[off_palm]", "hypothesis.sweep_to=0.5", "hypothesis.sweep_points=5",
                   "hypothesis.window_s=0.15", "hypothesis.minimal.pulse_points=4", "hypothesis.minimal.ramp_s=0.5"]
"""The hypothesis stage trimmed as tests/test_hypothesis.py trims it (the Fig. 2 row reads the
minimal model, the frozen grips' sweep and their pulse table)."""


@pytest.fixture(scope="module")
def sensitivity_dir(quick_reg_file, quick_grasp_file, tmp_path_factory):
    """claims-sensitivity at quick size: c_max 2 and 10 N (10 N is the configured value: the
    default run itself), the paper's LP and the second LP at eps 0.5, the plan's first 0.4 s."""
    out = tmp_path_factory.mktemp("sensitivity")
    c = _with_claims(sensitivity={"friction.c_max": [2.0, 10.0]}, min_force_eps=[0.5], max_plan_s=0.4)
    claims.run_sensitivity(c, out, registration=quick_reg_file, grasp=quick_grasp_file)
    return out


@pytest.fixture(scope="module")
def disturbance_dir(quick_reg_file, quick_grasp_file, tmp_path_factory):
    """The disturbance stage on the quick triangle: object mode, three directions, 0.1 N resolution."""
    from rich_ocp.study import disturbance

    c = C.from_dict(C.deep_merge(C.merged_dict(QUICK), {"disturbance": {
        "modes": ["object"], "directions": ["into_palm", "off_palm", "lateral_pos"], "t_pulse_s": 0.2,
        "window_s": 0.3, "resolution_N": 0.1}}))
    out = tmp_path_factory.mktemp("dist")
    disturbance.run(c, out, registration=quick_reg_file, grasp=quick_grasp_file)
    return out


@pytest.fixture(scope="module")
def disturbance_table(disturbance_dir):
    return pd.read_csv(disturbance_dir / "table.csv")


@pytest.fixture(scope="module")
def ocp_dir(cfg, runs, quick_reg_file, quick_grasp_file, tmp_path_factory):
    """The OCP stage on the quick triangle (N = 10), compared with the quick runs (hand mode)."""
    from rich_ocp.ocp import stage as ocp_stage

    out = tmp_path_factory.mktemp("ocp")
    s = ocp_stage.run(cfg, out, path="triangle", registration=quick_reg_file, grasp=quick_grasp_file, sim_dir=runs)
    assert s["success"], s["status"]
    return out


@pytest.fixture(scope="module")
def hypothesis_dir(quick_reg_file, quick_grasp_file, tmp_path_factory):
    from rich_ocp.cli import main

    out = tmp_path_factory.mktemp("hypothesis") / "triangle"
    args = ["hypothesis", "-q", "--config", str(QUICK[0]), "--config", str(QUICK[1]), "--registration",
            str(quick_reg_file), "--grasp", str(quick_grasp_file), "--out", str(out)]
    assert main([*args, *(a for s in HYPOTHESIS_SETS for a in ("--set", s))]) == 0
    return out


@pytest.fixture(scope="module")
def grasp_task_dir(quick_reg_file, quick_grasp_file, tmp_path_factory):
    """The grasp-task study at quick size on the triangle (2 grasps of largest Q_g, 2 random; as
    tests/test_grasp_task.py runs it)."""
    from rich_ocp.cli import main

    conf = ["--config", str(QUICK[0]), "--config", str(QUICK[1]), "--set", "grasp_task.paths=[triangle]", "-q"]
    out = tmp_path_factory.mktemp("grasp_task") / "study"
    assert main(["grasp-task-select", *conf, "--grasp", str(quick_grasp_file.parent), "--out", str(out)]) == 0
    for pid in pd.read_csv(out / "selection.csv").point:
        assert main(["grasp-task", *conf, "--point", pid, "--grasp", str(out / "grasps" / f"{pid}.json"),
                     "--registration", str(quick_reg_file), "--out", str(out / "points" / pid)]) == 0
    assert main(["grasp-task-summary", *conf, "--study", str(out), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def robustness_dir(cfg, quick_reg_file, quick_grasp_file, tmp_path_factory):
    """The robustness stage at quick size (configs/quick.yaml: pulses along off_palm), the LP and the MPC on the nominal plant and the heavier pen (the closed-loop
    optimal-control row reads those two; tests/test_robustness.py runs the others)."""
    from rich_ocp.study import robustness

    out = tmp_path_factory.mktemp("robustness") / "triangle"
    out.mkdir()
    robustness.run(cfg, out, path="triangle", registration=quick_reg_file, grasp=quick_grasp_file,
                   controllers=("lp_rich", "mpc"), cases=("nominal", "pen_mass_x1.5"))
    return out


def _gathered(request, cfg, stages) -> dict:
    """The claims stage's gathered results (claims.gather) of the quick runs of ``stages``: the
    triangle in object and hand mode, the quick grasp stage, and the fixtures above."""
    kw: dict = {}
    for s in stages:
        if s == "sim":
            kw["sim_dirs"] = [request.getfixturevalue("runs")]
        elif s == "grasp":
            kw["grasp_dir"] = request.getfixturevalue("quick_grasp_file").parent
        else:
            kw[f"{s}_dir"] = request.getfixturevalue(f"{s}_dir")
    return claims.gather(cfg, **kw)


NOT_REPRODUCED = {
    "grasp_filter": "not reproduced at quick size: the quick grid (configs/quick.yaml: 5 angles x 4 axial offsets per "
                    "finger) has 8,000 samples, not the paper's 64,000, and the collision filter keeps 69 (0.9 %), not "
                    "about 2,500",
    "total_force": "not reproduced: with the paper's margin LP (unique optimum) RICH saves 3.3 % (object) and 4.2 % "
                   "(hand) of the total force on the quick triangle (default: 4.3 %, 4.7 % before the tie-break), "
                   "< 25 %: the LP's internal force (~70 % of the force norm) hardly depends on RICH",
    "second_lp": "not reproduced: with the second LP (least force at d >= 0.5 d*) RICH saves 15.3 % of the total force "
                 "on the quick triangle's first 0.4 s (object mode; the quick workflow's 1.5 s: 13.1 %), < 25 %",
    "xi": "partly reproduced: in hand mode corr(xi_meas, xi*) is 0.53 on the quick triangle (0.53 at quasi-static "
          "steps, 0.55 low-passed to 15 Hz; quick logo 0.32, 0.42, 0.57), below 0.9 (object mode: 1.00). Measured "
          "cause (xi_decomposition.csv): the paper's measured force differs from eq. (17)'s (variance share +78 %), "
          "the fingertips' measured forces from the LP's (+37 %), the pen's acceleration takes up part (-15 %); 51 % "
          "of the squared mismatch falls in 10 % of the steps; no other hand contact touches the pen",
    "closed_loop": "not reproduced (the closed-loop row, not the paper's Fig. 2): the largest survivable pulse is the "
                   "same for the LP with and without RICH (quick triangle, object mode, unique LP optimum: into_palm "
                   "1.41 N, off_palm 0.78 N, lateral 0.55 N both ways): the palm's reaction acts in both runs, and "
                   "xi* ~ 0.06 N of pre-load changes nothing measurable",
    "grasp_task": "partly reproduced: over the 3 holdable grasps of the quick grid Spearman's rho(Q_g, OCP torque "
                  "effort) on the quick triangle is +0.50 (n = 3), above -0.5: a higher Q_g does not go with less "
                  "writing effort; the task optimum (Q_g rank 3) needs 5.7 % less OCP effort than the Q_g optimum, "
                  "< 10 %",
}
"""The claims that do not hold on the quick results, each with its measured numbers: strict xfails
(a claim that starts to hold fails its test, so that its verdict is revisited)."""


def _claim_case(c):
    marks = [pytest.mark.xfail(strict=True, reason=NOT_REPRODUCED[c.key])] if c.key in NOT_REPRODUCED else []
    return pytest.param(c, id=c.key, marks=marks)


@pytest.mark.parametrize("claim", [pytest.param(c, id=c.key) for c in claims.CLAIMS])
def test_claims_row_is_the_entry_s_verdict(claim, cfg, request):
    """On the quick results of the stages it reads, every entry measures something, its named
    thresholds have values, and the claims table's row carries the verdict its rule gives."""
    ctx = _gathered(request, cfg, claim.stages)
    m = claim.measure(ctx)
    assert m is not None, f"{claim.key}: the quick results of {claim.stages} give no measurement"
    th = claim.limits(ctx)
    assert set(th) == set(claim.thresholds) and all(np.isfinite(v) for v in th.values()), th
    rows = [r for r in claims.claims_table(ctx, ctx["much_smaller_pct"]) if r == claim.row(ctx)]
    assert len(rows) == 1 and rows[0]["verdict"] == claim.verdict(m, th), rows


@pytest.mark.parametrize("claim", [_claim_case(c) for c in claims.CLAIMS])
def test_claim(claim, cfg, request):
    """Each entry of claims.CLAIMS on the quick results of the stages it reads: the verdict its
    rule gives on its measurement against its named thresholds; the claim holds when that verdict
    is the best its rule gives (the claims that do not are :data:`NOT_REPRODUCED`). Measured where
    it holds (quick): Q_g 0.030 -> 0.186 on 3 samples, higher on all; manipulation part -36.0 %
    (object), -34.8 % (hand); a total saving >= 25 % at c_max = 2 N (30.7 % with the second LP);
    4/4 runs ok, RMS tip error <= 0.061 mm; Fig. 2: every minimal-model case within 5 % of its
    predicted break, 40/40 sweep cells as predicted; OCP effort 0.0107 (replayed 0.0148) vs the
    LP's 0.376 N^2 m^2 s."""
    ctx = _gathered(request, cfg, claim.stages)
    m, th = claim.measure(ctx), claim.limits(ctx)
    verdict = claim.verdict(m, th)
    assert verdict == claim.best, f"{claim.key}: {verdict} ({claim.report(m, th)}; thresholds {th})"


def test_claims_are_entries_with_named_thresholds():
    """One entry per claim: unique keys, the stages among the claims stage's inputs, every
    threshold a number of rich_ocp/study/claims.py (or a configured one), the best verdict a verdict."""
    keys = [c.key for c in claims.CLAIMS]
    assert len(set(keys)) == len(keys) and set(claims.CLAIMS_BY_KEY) == set(keys)
    inputs = {"sim", "grasp", "sensitivity", "hypothesis", "disturbance", "ocp", "grasp_task", "robustness"}
    for c in claims.CLAIMS:
        assert c.stages and set(c.stages) <= inputs, c.key
        assert c.best in claims.VERDICTS, c.key
        for n in c.thresholds:
            assert n in claims.CONFIGURED_THRESHOLDS or isinstance(getattr(claims, n), (int, float)), (c.key, n)
    assert set(NOT_REPRODUCED) <= set(keys)


def test_disturbance_limits_are_finite_and_ordered(disturbance_table):
    """The experiment itself: every trial found a limit inside (0, max_N], and pushing the pen
    into the palm is survived at least as well as pulling it off (the palm takes the push)."""
    t = disturbance_table.pivot(index="direction", columns="variant", values="max_pulse_N")
    assert ((t > 0) & (t <= 10.0)).all().all(), t
    assert (t.loc["into_palm"] >= t.loc["off_palm"]).all(), t


# --------------------------------------------------------------------------------------
# The stages
# --------------------------------------------------------------------------------------
def test_sensitivity_lower_c_max_raises_the_saving(sensitivity_dir):
    """With c_max 10 -> 2 N the margin LP's internal force shrinks (normal forces ~ c_max/2),
    so the same manipulation saving is a larger share: measured 4 % -> 24 % (default triangle);
    margin: at least 3x. The manipulation part's saving does not depend on c_max or on the LP
    objective (it is a function of w~ and the contacts): equal to 1e-6 relative."""
    summ = json.loads((sensitivity_dir / "sensitivity.json").read_text())
    assert summ["failed_runs"] == 0, summ
    t = pd.read_csv(sensitivity_dir / "sensitivity.csv")
    assert list(t.columns[:len(claims.DECOMPOSITION_COLUMNS)]) == list(claims.DECOMPOSITION_COLUMNS)
    assert len(t) == 3 * 2 * 2            # default, c_max=2, c_max=10 x 2 objectives x 2 variants
    sv = claims.savings(t).set_index(["setting", "objective"])
    base, low = sv.loc[("default", "margin")], sv.loc[("friction.c_max=2", "margin")]
    assert low.saving_total_pct >= 3 * base.saving_total_pct > 0, (low, base)
    man = sv.saving_manipulation_pct.to_numpy()
    assert np.allclose(man, man[0], rtol=1e-6), sv.saving_manipulation_pct
    # a value equal to the configured one is the default run itself (not simulated again)
    same = t[t.setting == "friction.c_max=10"].drop(columns="setting").reset_index(drop=True)
    dflt = t[t.setting == "default"].drop(columns="setting").reset_index(drop=True)
    pd.testing.assert_frame_equal(same, dflt)
    # the second LP with a loose eps needs less total force than the margin LP
    assert sv.loc[("default", "min_force eps=0.5")].total_rich_N < base.total_rich_N


@pytest.mark.parametrize("sens,words", [
    ({"grasp.n_theta": [4]}, ["claims.sensitivity", "grasp.n_theta", "allowed", "friction.c_max"]),
    ({"friction.c_max": [-1.0]}, ["friction.c_max", "-1.0", "(0, 1000]"]),
    ({"pen.mass": [2.0]}, ["pen.mass", "(0, 1]"]),
])
def test_sensitivity_rejects_bad_settings(sens, words):
    c = _with_claims(sensitivity=sens)
    with pytest.raises(C.ConfigError) as e:
        claims.settings(c)
    msg = str(e.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_claims_stage_writes_the_tables(cfg, runs, quick_grasp_file, tmp_path):
    out = tmp_path / "claims"
    out.mkdir()
    summ = claims.run(cfg, out, sim_dirs=[runs], grasp_dir=quick_grasp_file.parent)
    t = pd.read_csv(out / "claims.csv")
    assert list(t.columns) == list(claims.CLAIMS_COLUMNS)
    assert set(t.verdict) <= set(claims.VERDICTS)
    v = dict(zip(t.claim, t.verdict))
    assert v["RICH raises the grasp quality Q_g"] == "reproduced"
    assert v["finger force much smaller with RICH: total force (the paper's LP)"] == "not reproduced"
    assert v["finger force much smaller with RICH: manipulation part G_f^# w~"] == "reproduced"
    dec = pd.read_csv(out / "force_decomposition.csv")
    assert {"path", "mode", "variant", "setting", "mean_total_force_N", "mean_manipulation_N", "mean_internal_N",
            "mean_w_tilde", "mean_w_d"} <= set(dec.columns)
    assert len(dec) == 4 and set(dec.setting) == {"default"}
    # the decomposition's total equals the simulate stage's own summary number
    s = json.loads((runs / "object_rich_summary.json").read_text())
    got = dec[(dec["mode"] == "object") & (dec.variant == "rich")].mean_total_force_N.iloc[0]
    assert abs(got - s["mean_total_force_rich_active_N"]) <= 1e-5 * got
    head = pd.read_csv(out / "headline.csv")
    assert {"quantity", "value", "unit", "source"} == set(head.columns) and len(head) > 8
    rst = (out / "report.rst").read_text()
    assert rst.startswith("Claims\n======") and "list-table" in rst and "Why the force saving" in rst
    assert summ["counts"]["reproduced"] >= 2


def test_report_rst_is_valid_restructured_text(cfg, runs, quick_grasp_file, tmp_path):
    """The report's first page parses without docutils warnings (text with |, *, _ escaped)."""
    from docutils.core import publish_parts

    claims.run(cfg, tmp_path, sim_dirs=[runs], grasp_dir=quick_grasp_file.parent)
    import io

    err = io.StringIO()
    html = publish_parts((tmp_path / "report.rst").read_text(), writer="html",
                         settings_overrides={"warning_stream": err, "report_level": 2})["html_body"]
    assert err.getvalue() == "", err.getvalue()
    assert "||w~||" in html and "G_f^# w~" in html


def test_claims_cli_errors(runs, tmp_path, capsys):
    from rich_ocp.cli import main

    rc = main(["claims", "--sim", str(tmp_path / "nowhere"), "--modes", "object", "--out", str(tmp_path / "o"),
               "--config", str(QUICK[0]), "--config", str(QUICK[1])])
    err = capsys.readouterr().err
    assert rc != 0 and "does not exist" in err and "object_rich" in err
    assert not (tmp_path / "o" / "claims.csv").exists()
    rc = main(["claims", "--sim", str(runs), "--modes", "object,bogus", "--out", str(tmp_path / "o2"),
               "--config", str(QUICK[0]), "--config", str(QUICK[1])])
    err = capsys.readouterr().err
    assert rc != 0 and "bogus" in err and "object, hand" in err


def test_pen_mass_setting_uses_the_registration(cfg, quick_reg, quick_reg_file, quick_grasp_file, tmp_path):
    """pen.mass varies the registered pen (the simulations read the mass from the registration):
    a 5x heavier pen pulls away from the palm (x_o F_d < 0) on more steps."""
    c = _with_claims(sensitivity={"pen.mass": [float(quick_reg.pen_mass) * 5]}, min_force_eps=[], max_plan_s=0.3)
    claims.run_sensitivity(c, tmp_path, registration=quick_reg_file, grasp=quick_grasp_file)
    t = pd.read_csv(tmp_path / "sensitivity.csv")
    assert set(t.setting) == {"default", f"pen.mass={float(quick_reg.pen_mass) * 5:g}"}
    heavy = t[t.setting != "default"]
    dflt = t[t.setting == "default"]
    # measured: a 0.1 kg pen's weight outweighs the paper force along x_o, so RICH is never active
    assert (heavy.active_steps.to_numpy() < dflt.active_steps.to_numpy()).all(), t


def test_the_ocp_uses_less_torque_than_the_lp(cfg, runs, quick_grasp_file, ocp_dir, tmp_path):
    """Sec. V's future work at quick size (triangle, N = 10): the OCP's planned torque effort
    ``∫‖τ‖² dt`` and the effort the hand applies when replaying it in MuJoCo (feedforward plus
    the replay's feedback) are both far below the hand-mode RICH-LP's, and the claims table
    reads "reproduced". Measured: planned 0.036, applied 0.061 vs LP 2.07 N² m² s at the
    default size (57x, 34x); at quick size see the assertion's message."""
    out = ocp_dir
    rec = claims._ocp_record(out)
    eo, er, el = rec["torque_effort_ocp"], rec["torque_effort_replay"], rec["torque_effort_lp"]
    msg = f"OCP {eo:.4g}, replay {er:.4g}, LP ({rec['lp_mode']}) {el:.4g} N^2 m^2 s"
    assert rec["lp_mode"] == "hand", msg
    assert eo <= 0.1 * el and er <= 0.1 * el, msg
    cl = tmp_path / "claims"
    cl.mkdir()
    claims.run(cfg, cl, sim_dirs=[runs], grasp_dir=quick_grasp_file.parent, ocp_dir=out)
    t = pd.read_csv(cl / "claims.csv")
    row = t[t.claim.str.startswith("(future work) trajectory optimisation")]
    assert len(row) == 1 and row.verdict.iloc[0] == "reproduced", row.to_dict("records")
    assert "applied in the MuJoCo replay" in row.reproduced.iloc[0]
