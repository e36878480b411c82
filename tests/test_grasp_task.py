"""The grasp chosen for the writing task (rich_ocp/study/grasp_task.py, workflow/rules/grasp_task.smk):
the selection of the grasps, the per-grasp summary the simulate and ocp stages take, the
Spearman numbers and the task optimum recomputed independently from the table, the claims
row, and a K = 2 study (2 grasps of largest Q_g, 2 random ones) run through the CLI at quick
sizes, and the workflow's jobs: one per grasp."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rich_ocp import config as C
from rich_ocp.study import grasp_task as G
from rich_ocp.core import resources as R
from rich_ocp.core.errors import UserError

ROOT = Path(__file__).resolve().parent.parent
QUICK = [ROOT / "configs" / "config.yaml", ROOT / "configs" / "quick.yaml"]

_spec = importlib.util.spec_from_file_location("_wf", Path(__file__).with_name("test_workflow.py"))
_wf = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_wf)
snakemake = _wf.snakemake
repo = _wf.repo  # the fixture: a temporary copy of the repository (one per module)


# --------------------------------------------------------------------------------------
# Selection
# --------------------------------------------------------------------------------------
def _samples(n=40, seed=1):
    """A samples.csv-like table: Q_g with ties, some samples not holdable or degenerate."""
    rng = np.random.default_rng(seed)
    q = np.round(rng.uniform(0.1, 0.3, n), 2)          # rounded: ties
    q[rng.choice(n, 4, replace=False)] = np.nan        # degenerate
    hold = (rng.uniform(size=n) > 0.3).astype(int)
    return pd.DataFrame({"sample_id": np.arange(n) * 7 + 3, "q_g": q, "holdable": hold,
                         "hold_margin": rng.uniform(2, 5, n), "q_g_norich": q * 0.9, "holdable_norich": hold,
                         "hold_margin_norich": rng.uniform(2, 5, n)})


def _best(df):
    ok = df[(df.holdable == 1) & np.isfinite(df.q_g)]
    return ok.sort_values(["q_g", "sample_id"], ascending=[False, True])


def test_point_ids():
    assert G.point_ids(3, 2) == ["top01", "top02", "top03", "rnd01", "rnd02"]
    assert G.point_ids(20, 0)[-1] == "top20" and G.point_ids(1, 120)[-1] == "rnd120"


def test_selection_top_random_and_seed():
    df = _samples()
    best = _best(df)
    summ = {"selected": "optimal", "optimal": {"sample_id": int(best.sample_id.iloc[0])}}
    sel = G.select(df, summ, 4, 5, seed=0)
    assert list(sel.columns) == list(G.SELECTION_COLUMNS)
    assert sel.point.tolist() == G.point_ids(4, 5)
    top, rnd = sel[sel.role == "top"], sel[sel.role == "random"]
    # the top ones: the holdable samples of largest Q_g, ties to the lowest sample_id, ranks 1..k
    assert top.sample_id.tolist() == best.sample_id.iloc[:4].tolist() and top["rank"].tolist() == [1, 2, 3, 4]
    # the random ones: holdable, distinct, none of the top ones, their Q_g rank among the holdable
    held = set(best.sample_id)
    assert set(rnd.sample_id) <= held - set(top.sample_id) and rnd.sample_id.nunique() == 5
    ranks = {s: i + 1 for i, s in enumerate(best.sample_id)}
    assert [ranks[s] for s in rnd.sample_id] == rnd["rank"].tolist()
    assert (sel.available == 1).all()
    # deterministic; another seed draws others; a larger k_random keeps the earlier draws
    pd.testing.assert_frame_equal(sel, G.select(df, summ, 4, 5, seed=0))
    assert G.select(df, summ, 4, 5, seed=1).sample_id.tolist() != sel.sample_id.tolist()
    more = G.select(df, summ, 4, 8, seed=0)
    assert more[more.role == "random"].sample_id.iloc[:5].tolist() == rnd.sample_id.tolist()
    # the grasp stage's variant without RICH ranks by the _norich columns
    sel_n = G.select(df, {"selected": "optimal_norich", "optimal_norich": summ["optimal"]}, 2, 0, seed=0)
    assert sel_n.q_g.tolist() == pytest.approx(best.q_g_norich.iloc[:2].tolist())


def test_selection_with_too_few_holdable_marks_points_unavailable():
    df = _samples(12)
    best = _best(df)
    n = len(best)
    sel = G.select(df, {"optimal": {"sample_id": int(best.sample_id.iloc[0])}}, 2, n, seed=0)
    assert sel.available.sum() == n and (sel.sample_id[sel.available == 0] == -1).all()
    assert sel[sel.available == 1].sample_id.nunique() == n


def test_selection_refuses_a_summary_of_another_run():
    df = _samples()
    other = int(_best(df).sample_id.iloc[1])
    with pytest.raises(UserError, match="different grasp runs"):
        G.select(df, {"selected": "optimal", "optimal": {"sample_id": other}}, 2, 2, seed=0)


def test_grasp_file_of_the_optimum_is_the_grasp_stage_optimum(quick_grasp_file, quick_reg_file, tmp_path):
    """top01's grasp file describes exactly the grasp stage's optimum, and the simulate and ocp
    stages' loader takes it (with its source)."""
    from rich_ocp.model.registration import Registration
    from rich_ocp.sim.inputs import initial_grasp, load_grasp_summary

    cfg = C.load_config(QUICK)
    G.run_select(cfg, tmp_path, grasp_dir=quick_grasp_file.parent)
    opt = json.loads(quick_grasp_file.read_text())["optimal"]
    got = json.loads((tmp_path / "grasps" / "top01.json").read_text())
    rec = got["optimal"]
    assert rec["sample_id"] == opt["sample_id"] and rec["row"] == opt["row"]
    for k in ("contacts", "q", "fingertip_centres", "theta", "axial", "ik_residual"):
        # samples.csv and candidates.csv hold 12 significant digits (%.12g)
        assert np.allclose(rec[k], opt[k], rtol=1e-11, atol=1e-15), k
    for k in ("candidates", "i_theta", "i_axial", "n_achievable", "fingers"):
        assert rec[k] == opt[k], k
    assert rec["q_g"] == pytest.approx(opt["q_g"], rel=1e-12)
    assert rec["hold_margin"] == pytest.approx(opt["hold_margin"], rel=1e-12)
    sel = pd.read_csv(tmp_path / "selection.csv")
    reg = Registration.load(quick_reg_file)
    for r in sel[sel.available == 1].itertuples():
        g = initial_grasp(reg, load_grasp_summary(tmp_path / "grasps" / f"{r.point}.json"))
        assert g.sample_id == r.sample_id and g.source.startswith(f"grasp sample {r.sample_id} (grasp-task {r.point}")
        assert g.contacts.shape == (3, 3) and g.q.shape == (3, 4)


# --------------------------------------------------------------------------------------
# Config
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("over, needle", [
    ({"ocp": {"n_intervalz": 4}}, "grasp_task.ocp: unknown key 'n_intervalz'"),
    ({"ocp": {"n_intervals": 1}}, "grasp_task.ocp.n_intervals = 1 is out of range"),
    ({"ocp": {"solver": "snopt"}}, "grasp_task.ocp.solver"),
    ({"k_top": 0}, "grasp_task.k_top = 0 is out of range"),
    ({"margin_from": "replay"}, "grasp_task.margin_from"),
])
def test_bad_config_is_one_line_naming_the_key(over, needle):
    with pytest.raises(C.ConfigError) as exc:
        C.load_config(QUICK, {"grasp_task": over})
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_study_config_applies_the_overrides():
    cfg = C.load_config(QUICK, {"grasp_task": {"ocp": {"n_intervals": 7, "tol": 1e-6}}})
    cs = G.study_config(cfg)
    assert cs.ocp.n_intervals == 7 and cs.ocp.tol == 1e-6 and cs.ocp.replay is False  # quick.yaml keeps replay: false
    assert cs.sim.hand.record_hz == 0 and cfg.sim.hand.record_hz > 0
    assert cs.ocp.w_tau == cfg.ocp.w_tau


def test_unknown_study_path_is_one_line(tmp_path):
    from rich_ocp.cli import main

    rc = main(["grasp-task", "--point", "top01", "--config", str(QUICK[0]), "--config", str(QUICK[1]),
               "--set", "grasp_task.paths=[nowhere]", "--grasp", str(tmp_path / "g.json"), "--out", str(tmp_path / "o")])
    assert rc == 2 and not (tmp_path / "o").exists()


# --------------------------------------------------------------------------------------
# Summary: recomputed independently
# --------------------------------------------------------------------------------------
def _ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n, ties sharing their mean rank (numpy only)."""
    order = np.argsort(x, kind="mergesort")
    r = np.empty(len(x))
    r[order] = np.arange(1, len(x) + 1)
    for v in np.unique(x):
        same = x == v
        r[same] = r[same].mean()
    return r


def spearman_by_hand(table: pd.DataFrame, path: str, metric: str) -> tuple[float, int]:
    t = table[table.path == path]
    ok = (t.ocp_success == 1) if metric.startswith("ocp") else (t.lp_status == "ok")
    keep = ok.to_numpy() & np.isfinite(t.q_g.to_numpy(float)) & np.isfinite(t[metric].to_numpy(float))
    x, y = t.q_g.to_numpy(float)[keep], t[metric].to_numpy(float)[keep]
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return math.nan, len(x)
    return float(np.corrcoef(_ranks(x), _ranks(y))[0, 1]), len(x)


def optimum_by_hand(table: pd.DataFrame, paths, thr: float, col: str):
    """Brute force: every grasp's summed OCP effort if feasible on every path; the least."""
    best = None
    for pid, g in table.groupby("point"):
        feas = (len(g) == len(paths) and (g.ocp_success == 1).all() and (g.lp_status == "ok").all()
                and (g[col] >= thr).all())
        if feas:
            e = g.ocp_torque_effort_Nm2s.sum()
            key = (e, -g.q_g.iloc[0], g.sample_id.iloc[0])
            if best is None or key < best[0]:
                best = (key, pid)
    return None if best is None else best[1]


def _table(seed=3, n=7, paths=("triangle", "logo")):
    rng = np.random.default_rng(seed)
    rows = []
    q = np.sort(rng.uniform(0.1, 0.25, n))[::-1]
    for i in range(n):
        for p in paths:
            rows.append({"point": f"top{i + 1:02d}" if i < 3 else f"rnd{i - 2:02d}", "role": "top" if i < 3 else "random",
                         "rank": i + 1, "sample_id": 100 + i, "q_g": q[i], "hold_margin": 3.0, "path": p,
                         "ocp_status": "Solve_Succeeded", "ocp_success": 1, "ocp_iterations": 15,
                         "ocp_solve_time_s": 1.0, "ocp_guess": "lp_run",
                         "ocp_torque_effort_Nm2s": rng.uniform(0.03, 0.08), "ocp_mean_total_force_N": rng.uniform(1, 2),
                         "ocp_peak_total_force_N": rng.uniform(2, 5), "ocp_min_friction_margin_N": rng.uniform(-0.2, 0),
                         "ocp_tip_rms_error_mm": math.nan, "lp_status": "ok",
                         "lp_torque_effort_Nm2s": rng.uniform(1, 4), "lp_mean_total_force_N": rng.uniform(16, 20),
                         "lp_peak_total_force_N": rng.uniform(18, 30), "lp_min_friction_margin_N": rng.uniform(0, 4),
                         "lp_tip_rms_error_mm": rng.uniform(0.05, 0.1), "lp_fallbacks": 0, "lp_d_min": 1.0,
                         "wall_time_s": 1.0})
    return pd.DataFrame(rows, columns=list(G.TABLE_COLUMNS))


def _check_summary_numbers(table, spearman, summary, paths, thr, margin_from):
    for r in spearman.itertuples():
        rho, n = spearman_by_hand(table, r.path, r.metric)
        assert r.n == n, (r.path, r.metric)
        assert (math.isnan(rho) and math.isnan(r.rho)) or r.rho == pytest.approx(rho, abs=1e-12), (r.path, r.metric)
    col = "lp_min_friction_margin_N" if margin_from == "hand_lp" else "ocp_min_friction_margin_N"
    to = summary["overall"]["task_optimum"]
    want = optimum_by_hand(table, paths, thr, col)
    assert (to is None) == (want is None) and (to is None or to["point"] == want)
    if to is not None:
        g = table[table.point == to["point"]]
        assert (g[col] >= thr).all() and len(g) == len(paths)       # the constraint holds on every path
        assert to["effort_Nm2s"] == pytest.approx(g.ocp_torque_effort_Nm2s.sum(), rel=1e-9)
        ref = table[table["rank"] == 1].ocp_torque_effort_Nm2s.sum()
        assert to["saving_percent"] == pytest.approx(100 * (1 - to["effort_Nm2s"] / ref), rel=1e-9)
    for p in paths:
        tp = summary["per_path"][p]["task_optimum"]
        want_p = optimum_by_hand(table[table.path == p], [p], thr, col)
        assert (tp is None) == (want_p is None) and (tp is None or tp["point"] == want_p)


@pytest.mark.parametrize("thr, margin_from", [(0.5, "hand_lp"), (2.5, "hand_lp"), (10.0, "hand_lp"), (-0.1, "ocp")])
def test_summary_on_a_synthetic_table(thr, margin_from):
    table = _table()
    table.loc[(table.point == "rnd02") & (table.path == "logo"), ["ocp_success", "ocp_status"]] = [0, "Infeasible"]
    table.loc[(table.point == "rnd02") & (table.path == "logo"), "ocp_torque_effort_Nm2s"] = math.nan
    sp = G.spearman_table(table)
    assert set(sp.metric) == set(G.SPEARMAN_METRICS) and set(sp.path) == {"triangle", "logo"}
    assert sp[(sp.path == "logo") & (sp.metric == "ocp_torque_effort_Nm2s")].n.iloc[0] == 6   # the failed solve is out
    summ = G.task_optimum(table, ["triangle", "logo"], thr, margin_from)
    summ["spearman"] = None
    _check_summary_numbers(table, sp, summ, ["triangle", "logo"], thr, margin_from)
    if thr == 10.0:
        assert summ["overall"]["task_optimum"] is None and summ["overall"]["n_feasible"] == 0


def test_claims_row_verdicts():
    from rich_ocp.study.claims import grasp_task_claim

    def gt(rho_t, rho_l, saving, same=False):
        sp = {p: {"ocp_torque_effort_Nm2s": {"rho": r, "n": 6}} for p, r in (("triangle", rho_t), ("logo", rho_l))}
        to = {"point": "top01" if same else "top03", "sample_id": 5, "rank": 1 if same else 3,
              "saving_percent": 0.0 if same else saving}
        return {"paths": ["triangle", "logo"], "spearman": sp, "counts": {"available": 6},
                "overall": {"task_optimum": to, "q_g_optimum": {"point": "top01", "sample_id": 1}}}

    assert grasp_task_claim(gt(-0.8, -0.7, 0.0, same=True))[3] == "reproduced"
    assert grasp_task_claim(gt(-0.8, -0.7, 14.0))[3] == "partly"
    assert grasp_task_claim(gt(-0.8, 0.2, 4.0))[3] == "partly"
    row = grasp_task_claim(gt(0.1, 0.3, 20.0))
    assert row[3] == "not reproduced" and row[0] == "(beyond the paper) does Q_g predict the cost of writing?"
    assert "triangle 0.10" in row[2] and "20.0 % less OCP effort" in row[2]


# --------------------------------------------------------------------------------------
# K = 2 at quick sizes: through the CLI, and the workflow's jobs
# --------------------------------------------------------------------------------------
def test_quick_k2_study_through_the_cli(quick_reg_file, quick_grasp_file, tmp_path):
    """K = 2 (2 grasps of largest Q_g, 2 random; the triangle only, to stay quick) through the
    stages' CLI: every grasp runs with its own contacts; the table, the Spearman numbers and the
    task optimum agree with an independent recomputation; the figure plots the table's values."""
    from rich_ocp.cli import main

    conf = ["--config", str(QUICK[0]), "--config", str(QUICK[1]), "--set", "grasp_task.paths=[triangle]", "-q"]
    out = tmp_path / "grasp_task"
    assert main(["grasp-task-select", *conf, "--grasp", str(quick_grasp_file.parent), "--out", str(out)]) == 0
    sel = pd.read_csv(out / "selection.csv")
    grasp = json.loads(quick_grasp_file.read_text())
    assert sel.point.tolist() == ["top01", "top02", "rnd01", "rnd02"]
    assert int(sel.available.sum()) == min(4, grasp["counts"]["holdable"])
    assert sel.sample_id.iloc[0] == grasp["optimal"]["sample_id"]
    for pid in sel.point:
        assert main(["grasp-task", *conf, "--point", pid, "--grasp", str(out / "grasps" / f"{pid}.json"),
                     "--registration", str(quick_reg_file), "--out", str(out / "points" / pid)]) == 0
    assert main(["grasp-task-summary", *conf, "--study", str(out), "--out", str(out)]) == 0
    assert main(["figure", "fig_grasp_task", *conf, "--study", str(out), "--out", str(tmp_path / "figures")]) == 0

    table = pd.read_csv(out / "table.csv")
    assert list(table.columns) == list(G.TABLE_COLUMNS)
    assert len(table) == int(sel.available.sum()) and set(table.path) == {"triangle"}
    for r in sel[sel.available == 1].itertuples():      # every grasp wrote with its own contacts
        rec = json.loads((out / "points" / r.point / "point.json").read_text())
        assert rec["sample_id"] == r.sample_id
        assert rec["paths"]["triangle"]["hand"]["grasp_sample_id"] == r.sample_id
        assert rec["paths"]["triangle"]["ocp"]["N"] == 10   # quick.yaml's study OCP
    assert table.ocp_success.sum() >= 1 and (table.lp_status == "ok").sum() >= 1
    ok = table[table.ocp_success == 1]
    assert (ok.ocp_torque_effort_Nm2s > 0).all() and (ok.ocp_mean_total_force_N > 0).all()
    assert (ok.ocp_peak_total_force_N >= ok.ocp_mean_total_force_N).all()
    assert len(set(np.round(ok.ocp_torque_effort_Nm2s, 12))) == len(ok)   # different grasps, different costs
    summary = json.loads((out / "summary.json").read_text())
    gt = C.load_config(QUICK).grasp_task
    _check_summary_numbers(table, pd.read_csv(out / "spearman.csv"), summary, ["triangle"], gt.min_margin_N,
                           gt.margin_from)
    # the figure's data are the table's
    fig = pd.read_csv(tmp_path / "figures" / "fig_grasp_task.csv", comment="#")
    a = fig[fig.quantity == "ocp_torque_effort_Nm2s"].set_index("point").value
    assert a.to_dict() == pytest.approx(ok.set_index("point").ocp_torque_effort_Nm2s.to_dict(), rel=1e-7)
    assert set(fig[fig.q_g_optimum == 1].point) <= {"top01"}
    assert (tmp_path / "figures" / "fig_grasp_task.png").stat().st_size > 20_000


def test_a_grasp_with_the_replay_gets_the_ocp_tip_error(quick_reg_file, quick_grasp_file, tmp_path):
    """With ``replay: true`` in the study's OCP overrides, the grasp's OCP is replayed in MuJoCo
    at the control period and its RMS tip error recorded; without, it is empty."""
    cfg = C.load_config(QUICK, {"grasp_task": {"paths": ["triangle"], "k_random": 0, "ocp": {"replay": True}}})
    G.run_select(cfg, tmp_path, grasp_dir=quick_grasp_file.parent)
    G.run_point(cfg, tmp_path, point="top01", grasp=tmp_path / "grasps" / "top01.json", registration=quick_reg_file)
    m = pd.read_csv(tmp_path / "metrics.csv")
    rec = json.loads((tmp_path / "point.json").read_text())["paths"]["triangle"]["ocp"]
    assert m.ocp_success.iloc[0] == 1 and rec["replay"]["status"] in ("ok", "dropped", "unstable")
    assert rec["dense_dt_s"] == pytest.approx(1.0 / cfg.sim.control_hz)
    assert m.ocp_tip_rms_error_mm.iloc[0] == pytest.approx(rec["replay"]["rms_tip_error_mm"])
    assert 0 < m.ocp_tip_rms_error_mm.iloc[0] < 5.0


def _job_counts(out: str) -> dict[str, int]:
    lines = out.split("Job stats:")[1].splitlines()[3:]
    counts = {}
    for line in lines:
        parts = line.split()
        if len(parts) != 2 or not parts[1].isdigit() or parts[0] == "total":
            break
        counts[parts[0]] = int(parts[1])
    return counts


def test_workflow_runs_one_job_per_grasp_sized_from_benchmarks(repo):
    """The default targets include the study; one grasp_task_point job per grasp (K = 20 as a
    --config), each asking for the memory and time that earlier grasp jobs' benchmarks measured."""
    bench = repo / "results" / "benchmarks" / "grasp_task"
    bench.mkdir(parents=True)
    head = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"
    (bench / "point_top01.tsv").write_text(head + "130.0\t0:02:10\t900.0\t0\t0\t0\t0\t0\t0\t100.0\n")
    st = R.read_benchmarks(R.benchmark_files(repo / "results", "grasp_task_point"))
    assert st is not None and st.files == 1
    r = snakemake(repo, "-n", "--configfile", "configs/quick.yaml", "--config", "grasp_task={k_top: 20, k_random: 20}")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    counts = _job_counts(r.stdout + r.stderr)
    assert counts["grasp_task_point"] == 40 and counts["grasp_task_select"] == 1, counts
    assert counts["grasp_task_summary"] == 1 and counts["fig_grasp_task"] == 1 and counts["claims"] == 1, counts
    jobs = [b for b in r.stdout.split("\nrule ")[1:] if b.startswith("grasp_task_point:")]
    assert len(jobs) == 40 and all(f"mem_mb={R.mem_mb(st)}," in b and f"runtime={R.runtime_min(st)}" in b
                                   for b in jobs), jobs[0]
    assert "rich-ocp claims" in r.stdout and "--grasp-task results/grasp_task" in r.stdout


def test_spearman_p_value_is_exact_for_few_grasps():
    """The exact p-value against scipy's permutation test over all orderings (an independent
    computation), ties included; a perfect order of 3 grasps has p = 1/3, not the t
    approximation's 0."""
    import numpy as np
    from scipy import stats

    from rich_ocp.study.grasp_task import spearman_exact_p

    assert spearman_exact_p([0.1, 0.2, 0.3], [3.0, 2.0, 1.0]) == pytest.approx(1 / 3, abs=1e-15)
    rng = np.random.default_rng(7)
    for n in (3, 4, 5, 6, 7):
        x = rng.normal(size=n)
        y = np.round(rng.normal(size=n), 0 if n % 2 else 3)     # odd n: ties in y
        if np.ptp(y) == 0:
            continue
        ref = stats.permutation_test((y,), lambda yy: stats.spearmanr(x, yy).statistic,
                                     permutation_type="pairings", n_resamples=np.inf).pvalue
        assert spearman_exact_p(x, y) == pytest.approx(ref, abs=1e-12), n
