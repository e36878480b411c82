"""Parameter sweeps (rich_ocp/study/sweep.py, workflow/rules/sweep.smk): expansion, key checks,
hashing, the summary table, job resources from benchmark files, and a two-point quick sweep
run through Snakemake in a temporary copy of the repository."""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
from pathlib import Path

import jsonschema
import pandas as pd
import pytest

from rich_ocp import config as C
from rich_ocp.core import resources as R
from rich_ocp.study import sweep as S
from rich_ocp.cli import stage_blocks

ROOT = Path(__file__).resolve().parent.parent
QUICK = [ROOT / "configs" / "config.yaml", ROOT / "configs" / "quick.yaml"]
EXAMPLE_GRID = {  # the grid of configs/sweep_example.yaml
    "friction.mu": [0.5, 1.0, 1.5], "friction.c_max": [5, 10], "pen.radius": [0.004, 0.005, 0.006]}

_spec = importlib.util.spec_from_file_location("_wf", Path(__file__).with_name("test_workflow.py"))
_wf = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_wf)
snakemake = _wf.snakemake
repo = _wf.repo  # the fixture: a temporary copy of the repository (one per module)


BLOCKS = {st: stage_blocks(st) for st in S.ALL_SWEPT_STAGES}


def plan(cfg: C.Config):
    return S.plan(cfg, BLOCKS)


def cfg_with(grid, files=QUICK, **sweep) -> C.Config:
    return C.load_config(files, {"sweep": {"grid": grid, **sweep}})


# --------------------------------------------------------------------------------------
# Expansion
# --------------------------------------------------------------------------------------
def test_default_config_has_no_sweep():
    assert C.Config().sweep.grid == {}
    assert plan(C.load_config(QUICK)) is None


def test_example_grid_expands_first_key_slowest():
    sw = plan(cfg_with(EXAMPLE_GRID))
    assert sw.keys == ("friction.mu", "friction.c_max", "pen.radius")
    assert len(sw.points) == 18 and [p.id for p in sw.points][:3] == ["p000", "p001", "p002"]
    combos = [tuple(v for _, v in p.values) for p in sw.points]
    assert combos[0] == (0.5, 5.0, 0.004) and combos[1] == (0.5, 5.0, 0.005) and combos[-1] == (1.5, 10.0, 0.006)
    assert len(set(combos)) == 18
    for p in sw.points:  # each point's config is the base config with its values set
        assert (p.cfg.friction.mu, p.cfg.friction.c_max, p.cfg.pen.radius) == tuple(v for _, v in p.values)
        assert p.cfg.grasp == sw.points[0].cfg.grasp and p.cfg.workspace.step_deg == 15.0  # quick.yaml kept
        assert p.cfg.sweep.grid == {}  # a point is not a sweep


def test_workspace_jobs_only_for_points_that_change_a_workspace_block():
    sw = plan(cfg_with(EXAMPLE_GRID))
    by_radius: dict[float, set] = {}
    for p in sw.points:
        by_radius.setdefault(p.cfg.pen.radius, set()).add(p.workspace)
    assert by_radius[0.005] == {None}  # the base radius: the base workspace
    assert all(len(v) == 1 for v in by_radius.values())  # friction does not matter
    assert by_radius[0.004] != by_radius[0.006]
    assert set(sw.workspaces) == by_radius[0.004] | by_radius[0.006]
    assert sw.workspaces[next(iter(by_radius[0.004]))].pen.radius == 0.004
    # a friction-only sweep needs no workspace of its own; a paper tilt (read by the workspace) does
    assert all(p.workspace is None for p in plan(cfg_with({"friction.mu": [0.5, 1.0]})).points)
    assert all(p.workspace is not None for p in plan(cfg_with({"paper.tilt_deg": [30.0, 40.0]})).points)


def test_hash_covers_spec_and_base_blocks_of_the_swept_stages_only():
    h = plan(cfg_with(EXAMPLE_GRID)).hash
    assert h == plan(cfg_with(EXAMPLE_GRID)).hash and len(h) == S.HASH_LENGTH
    assert plan(cfg_with({**EXAMPLE_GRID, "friction.mu": ["0.5", "1.0", "1.5"]})).hash == h  # same values
    reordered = dict(reversed(list(EXAMPLE_GRID.items())))
    assert plan(cfg_with(reordered)).hash != h  # another point order
    assert plan(cfg_with({**EXAMPLE_GRID, "friction.mu": [0.5, 1.0]})).hash != h
    for over in ({"grasp": {"n_theta": 7}}, {"workspace": {"cell_mm": 8.0}}, {"seed": 1}, {"paper": {"tilt_deg": 40.0}}):
        assert plan(C.load_config(QUICK, {**over, "sweep": {"grid": EXAMPLE_GRID}})).hash != h, over
    for over in ({"ocp": {"max_iter": 7}}, {"sim": {"control_hz": 500.0}}, {"writing": {"dwell_s": 0.1}}):
        assert plan(C.load_config(QUICK, {**over, "sweep": {"grid": EXAMPLE_GRID}})).hash == h, over
    # with simulate, the simulate stage's blocks count too, and only the swept path of paths:
    hs = plan(cfg_with(EXAMPLE_GRID, simulate=True)).hash
    assert hs != h
    assert plan(C.load_config(QUICK, {"sim": {"control_hz": 500.0},
                                        "sweep": {"grid": EXAMPLE_GRID, "simulate": True}})).hash != hs
    other_paths = {"paths": [{"name": "triangle", "kind": "triangle", "side_mm": 8.0}, {"name": "x", "kind": "logo"}]}
    assert plan(C.load_config(QUICK, {**other_paths, "sweep": {"grid": EXAMPLE_GRID, "simulate": True}})).hash == hs


def test_point_json_holds_exactly_the_stage_blocks_with_the_point_values():
    sw = plan(cfg_with({"friction.mu": [0.7]}, simulate=True))
    p = sw.points[0]
    g = json.loads(S.point_json(p, "grasp", sw))
    assert sorted(g) == sorted(stage_blocks("grasp")) and g["friction"]["mu"] == 0.7
    sim = json.loads(S.point_json(p, "simulate", sw))
    assert [e["name"] for e in sim["paths"]] == ["triangle"] and sim["friction"]["mu"] == 0.7
    # the summary stage's JSON keeps the grid's order (it orders the points), the rest sorted
    cfg = cfg_with(dict(reversed(list(EXAMPLE_GRID.items()))))
    data = json.loads(S.stage_json(cfg, stage_blocks("sweep-summary")))
    assert list(data["sweep"]["grid"]) == ["pen.radius", "friction.c_max", "friction.mu"]
    assert list(data) == sorted(data)
    assert plan(C.load_config(QUICK, data)).hash == plan(cfg).hash


# --------------------------------------------------------------------------------------
# Bad keys and values: one line naming the key and what is allowed
# --------------------------------------------------------------------------------------
BAD_GRIDS = [
    ({"friction.muu": [1.0]}, "sweep.grid: unknown key 'friction.muu'; sweepable keys in 'friction': "
                              "friction.mu, friction.c_max, friction.model"),
    ({"frction.mu": [1.0]}, "sweep.grid: unknown key 'frction.mu'; the first part must be one of the sweepable "
                            "blocks: seed, hand, pen, paper, workspace, friction, wrench, grasp"),
    ({"ocp.max_iter": [10]}, "sweep.grid: key 'ocp.max_iter' is in 'ocp', which no swept stage (workspace, grasp) "
                             "reads; sweepable blocks: seed, hand, pen, paper, workspace, friction, wrench, grasp"),
    ({"sim.control_hz": [500.0]}, "key 'sim.control_hz' is in 'sim', which no swept stage (workspace, grasp) reads"),
    ({"grasp.W_w": [1.0]}, "sweep.grid: 'grasp.W_w' is not a single number, string or boolean; sweepable keys in "
                           "'grasp': grasp.n_theta"),
    ({"friction": [1.0]}, "sweep.grid: 'friction' is a block, not a value; sweepable keys in it: friction.mu"),
    ({"friction.mu.x": [1.0]}, "sweep.grid: unknown key 'friction.mu.x': 'friction.mu' is a value, not a block"),
    ({"friction..mu": [1.0]}, "sweep.grid: bad key 'friction..mu'"),
    ({"friction.mu": [1.0, 0.0]}, "sweep.grid[friction.mu][1] = 0.0: friction.mu = 0.0 is out of range; "
                                  "must be a number in (0, 5]"),
    ({"friction.model": ["pyramid", "cones"]}, "sweep.grid[friction.model][1] = \"cones\": friction.model = "
                                               "\"cones\" is not allowed; must be one of: pyramid, cone"),
    ({"friction.mu": [1, 1.0]}, "sweep.grid[friction.mu] = [1, 1.0] has repeated elements"),
    ({"friction.mu": []}, "sweep.grid[friction.mu] has 0 elements; must have at least 1"),
    ({"friction.mu": [[1.0]]}, "sweep.grid[friction.mu][0] = [1.0] has the wrong type; must be a number, string"),
    ({"friction.mu": [1.0], "pen.radius": [0.004, 0.005], "seed": list(range(501))},
     "sweep.grid has 1002 points (1 x 2 x 501); more than sweep.max_points = 1000"),
]


@pytest.mark.parametrize("grid, needle", BAD_GRIDS)
def test_bad_grid_is_one_line_naming_the_key(grid, needle):
    with pytest.raises(C.ConfigError) as exc:
        plan(cfg_with(grid))  # the block's own checks at loading, the keys and values by plan
    msg = str(exc.value)
    assert needle in msg and "\n" not in msg


def test_simulate_opens_the_simulate_stage_blocks_but_not_paths():
    cfg = cfg_with({"sim.control_hz": [500.0, 1000.0], "wrench.pos_hz": [10.0]}, simulate=True)
    assert len(plan(cfg).points) == 2
    with pytest.raises(C.ConfigError, match="'paths' is a list of paths, whose entries a sweep cannot set"):
        plan(cfg_with({"paths.name": ["x"]}, simulate=True))
    with pytest.raises(C.ConfigError, match=r"sweep.path = \"nosuch\" is not in paths:; must be one of: triangle"):
        plan(cfg_with({"friction.mu": [1.0]}, simulate=True, path="nosuch"))
    # a point whose values break a cross-field check names the point
    with pytest.raises(C.ConfigError, match=r"sweep.grid\[sim.physics_dt\]\[0\] = 0.0003: sim.physics_dt = 0.0003"):
        plan(cfg_with({"sim.physics_dt": [0.0003]}, simulate=True))


def test_schema_rejects_what_the_dataclasses_reject_for_the_sweep_block():
    schema = json.loads((ROOT / "configs" / "schema.json").read_text())
    for data in ({"sweep": {"grid": [1]}}, {"sweep": {"grid": {"friction.mu": []}}},
                 {"sweep": {"grid": {"friction.mu": [[1]]}}}, {"sweep": {"grid": {"friction.mu": [1, 1]}}},
                 {"sweep": {"simulate": "yes please"}}, {"sweep": {"max_points": 0}}):
        with pytest.raises(C.ConfigError):
            C.from_dict(data)
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(C.coerce_scalars(data), schema)
    good = {"sweep": {"grid": {"friction.mu": ["0.5", 1.0], "friction.model": ["cone"]}}}
    jsonschema.validate(C.coerce_scalars(good), schema)
    assert C.coerce_scalars(good)["sweep"]["grid"]["friction.mu"] == [0.5, 1.0]


def test_cli_reports_a_bad_sweep_key_in_one_line(tmp_path):
    r = subprocess.run([str(Path(_wf.BIN) / "rich-ocp"), "sweep-summary", "--points", str(tmp_path),
                        "--set", "sweep.grid={ocp.max_iter: [3]}", "--out", str(tmp_path / "out")],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    err = [line for line in r.stderr.strip().splitlines() if " INFO " not in line]
    assert len(err) == 1 and err[0].startswith("error: sweep.grid: key 'ocp.max_iter' is in 'ocp'"), r.stderr
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------------------
# Summary rows (from grasp summaries)
# --------------------------------------------------------------------------------------
def _grasp_summary(q, q_n, mean, mean_n, gain, kept=10):
    return {
        "counts": {"total": 100, "unreachable": 50, "object_collision": 30, "finger_collision": 100 - 80 - kept,
                   "kept": kept, "evaluated": kept, "solver_failures": 0, "solver_failures_norich": 1},
        "comparison": {"n_nondegenerate": 6, "n_nondegenerate_norich": 4, "n_both": 4, "mean_q_g_both": mean,
                       "mean_q_g_norich_both": mean_n, "mean_q_g_gain_percent": gain, "fraction_rich_higher": 1.0},
        "optimal": None if q is None else {"q_g": q},
        "optimal_norich": None if q_n is None else {"q_g": q_n},
    }


def test_point_row_values():
    sw = plan(cfg_with({"friction.mu": [0.5, 1.0]}))
    row = S.point_row(sw.points[1], _grasp_summary(0.3, 0.1, 0.2, 0.05, 300.0),
                      {"rich": {"status": "ok", "mean_total_force_N": 8.0, "rms_tip_error_mm": 0.1},
                       "norich": {"status": "dropped", "mean_total_force_N": 10.0, "rms_tip_error_mm": 0.2}})
    assert row["point"] == "p001" and row["friction.mu"] == 1.0 and row["workspace"] == "base"
    assert row["kept"] == 10 and row["n_nondegenerate"] == 6 and row["solver_failures_norich"] == 1
    assert row["q_g_opt_gain_percent"] == pytest.approx(200.0) and row["rich_gain_percent"] == 300.0
    assert row["sim_status_norich"] == "dropped" and row["sim_force_reduction_percent"] == pytest.approx(20.0)
    row = S.point_row(sw.points[0], _grasp_summary(None, None, None, None, None))
    assert all(math.isnan(row[k]) for k in ("q_g_opt", "q_g_opt_norich", "q_g_opt_gain_percent", "mean_q_g_both",
                                            "rich_gain_percent"))


# --------------------------------------------------------------------------------------
# Resources from benchmark files
# --------------------------------------------------------------------------------------
BENCH_HEADER = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"


def test_resources_from_benchmark_files(tmp_path):
    b = tmp_path / "benchmarks"
    (b / "sweep" / "abc").mkdir(parents=True)
    (b / "grasp.tsv").write_text(BENCH_HEADER + "100.0\t0:01:40\t2000.0\t1\t1\t1\t0\t0\t180\t190.0\n")
    (b / "sweep" / "abc" / "grasp_p000.tsv").write_text(BENCH_HEADER + "40.0\t0:00:40\t3000.0\t1\t1\t1\t0\t0\t90\t40.0\n")
    (b / "sweep" / "abc" / "grasp_p001.tsv").write_text(BENCH_HEADER + "NA\t-\tNA\tNA\tNA\tNA\tNA\tNA\tNA\tNA\n")
    (b / "sweep" / "abc" / "workspace_wx.tsv").write_text("not a benchmark\n")
    files = R.benchmark_files(tmp_path, "grasp")
    assert len(files) == 3 and all("grasp" in f for f in files)
    st = R.read_benchmarks(files)
    assert st.files == 2 and st.max_rss_mb == 3000.0 and st.wall_s == 100.0 and st.parallelism == pytest.approx(1.9)
    assert R.mem_mb(st) == math.ceil(1.5 * 3000 + 512) and R.mem_mb(st, attempt=2) == 2 * R.mem_mb(st)
    assert R.runtime_min(st) == max(R.MIN_RUNTIME_MIN, math.ceil(3 * 100 / 60))
    assert R.threads(st) == 2 and R.threads(st, cap=1) == 1
    assert R.read_benchmarks(R.benchmark_files(tmp_path, "workspace")) is None  # unreadable: no stats
    assert (R.mem_mb(None), R.runtime_min(None), R.threads(None)) == (R.DEFAULT_MEM_MB, R.DEFAULT_RUNTIME_MIN, 1)
    small = R.BenchStats(files=1, max_rss_mb=50.0, wall_s=2.0, parallelism=0.4)
    assert (R.mem_mb(small), R.runtime_min(small), R.threads(small)) == (R.MIN_MEM_MB, R.MIN_RUNTIME_MIN, 1)


# --------------------------------------------------------------------------------------
# A two-point quick sweep through Snakemake (default profile)
# --------------------------------------------------------------------------------------
SWEEP2 = "sweep:\n  grid:\n    pen.radius: [0.0045, 0.005]\n"


def _job_counts(out: str) -> dict[str, int]:
    lines = out.split("Job stats:")[1].splitlines()[3:]
    counts = {}
    for line in lines:
        parts = line.split()
        if len(parts) != 2 or not parts[1].isdigit() or parts[0] == "total":
            break
        counts[parts[0]] = int(parts[1])
    return counts


def test_empty_sweep_target_says_how_to_configure_one(repo):
    r = snakemake(repo, "-n", "sweep")
    assert r.returncode != 0 and "no sweep configured: set sweep.grid" in r.stdout + r.stderr


def test_snakefile_rejects_a_bad_sweep_key(repo):
    (repo / "configs" / "bad_sweep.yaml").write_text("sweep:\n  grid:\n    ocp.max_iter: [3]\n")
    r = snakemake(repo, "-n", "sweep", "--configfile", "configs/bad_sweep.yaml")
    assert r.returncode != 0
    assert "invalid config: sweep.grid: key 'ocp.max_iter' is in 'ocp'" in r.stdout + r.stderr


@pytest.mark.slow
def test_quick_two_point_sweep_runs_locally(repo):
    (repo / "configs" / "sweep2.yaml").write_text(SWEEP2)
    args = ["sweep", "--configfile", "configs/quick.yaml", "configs/sweep2.yaml"]
    r = snakemake(repo, *args)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    counts = _job_counts(r.stdout + r.stderr)
    # one grasp job per point; a workspace job for the point off the base radius only
    assert counts == {"sweep_grasp": 2, "sweep_workspace": 1, "workspace": 1, "sweep_summary": 1, "sweep": 1}, counts

    sw = plan(C.load_config([repo / "configs" / f for f in ("config.yaml", "quick.yaml", "sweep2.yaml")]))
    out = repo / "results" / "sweep" / sw.hash
    assert sorted(p.name for p in out.iterdir()) == [
        "points", "summary.csv", "summary.pdf", "summary.png", "summary_plot.csv", "sweep.json", "workspace"]
    rec = json.loads((out / "sweep.json").read_text())
    assert rec["hash"] == sw.hash and [p["values"] for p in rec["points"]] == [{"pen.radius": 0.0045},
                                                                                {"pen.radius": 0.005}]
    # the point off the base radius has its own registration; the other reads the base one
    g0 = json.loads((out / "points" / "p000" / "grasp" / "summary.json").read_text())
    g1 = json.loads((out / "points" / "p001" / "grasp" / "summary.json").read_text())
    ws0 = repo / g0["workspace"]
    assert ws0.parent == out / "workspace" and json.loads((ws0 / "registration.json").read_text())["pen_radius"] == 0.0045
    assert g1["workspace"] == "results/workspace"

    # the table agrees with the points' own summaries
    df = pd.read_csv(out / "summary.csv")
    assert list(df.columns) == ["point", "pen.radius", *S.SUMMARY_COLUMNS]
    assert df["point"].tolist() == ["p000", "p001"] and df["pen.radius"].tolist() == [0.0045, 0.005]
    assert df["workspace"].tolist() == [ws0.name, "base"]
    for row, g in zip(df.itertuples(), (g0, g1)):
        assert row.kept == g["counts"]["kept"] and row.samples == g["counts"]["total"]
        assert row.q_g_opt == pytest.approx(g["optimal"]["q_g"], rel=1e-9)
        assert row.q_g_opt_norich == pytest.approx(g["optimal_norich"]["q_g"], rel=1e-9)
        assert row.rich_gain_percent == pytest.approx(g["comparison"]["mean_q_g_gain_percent"], rel=1e-9)
        assert row.n_nondegenerate == g["comparison"]["n_nondegenerate"]
    assert df["kept"].iloc[0] != df["kept"].iloc[1]  # the radius changes the collision filter
    # the figure's data are the table's values
    plot = pd.read_csv(out / "summary_plot.csv")
    for col in ("q_g_opt", "q_g_opt_norich", "rich_gain_percent", "kept"):
        assert plot.loc[plot["quantity"] == col, "value"].tolist() == pytest.approx(df[col].tolist(), rel=1e-9)
    assert (out / "summary.png").stat().st_size > 20_000

    # the base-radius point is the base config: the workflow's own grasp stage gives the same numbers
    r = snakemake(repo, "results/grasp/summary.json", "--configfile", "configs/quick.yaml")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    base = json.loads((repo / "results" / "grasp" / "summary.json").read_text())
    assert base["counts"] == g1["counts"] and base["optimal"]["q_g"] == g1["optimal"]["q_g"]
    assert base["comparison"] == g1["comparison"]

    # same config: nothing to do
    r = snakemake(repo, "-n", *args)
    assert r.returncode == 0 and "Nothing to be done" in r.stdout + r.stderr, r.stdout[-3000:]

    # a next sweep's jobs ask for the memory and time this one's benchmarks measured
    (repo / "configs" / "sweep3.yaml").write_text(SWEEP2 + "    friction.mu: [0.8]\n")
    r = snakemake(repo, "-n", "sweep", "--configfile", "configs/quick.yaml", "configs/sweep3.yaml")
    assert r.returncode == 0, r.stderr[-3000:]
    st = R.read_benchmarks(R.benchmark_files(repo / "results", "grasp"))
    assert st is not None and st.files == 3  # results/benchmarks/grasp.tsv and the two points'
    grasp_jobs = [b for b in r.stdout.split("\nrule ")[1:] if b.startswith("sweep_grasp:")]
    assert len(grasp_jobs) == 2
    for block in grasp_jobs:
        assert f"mem_mb={R.mem_mb(st)}," in block and f"runtime={R.runtime_min(st)}" in block, block


@pytest.mark.slow
def test_quick_sweep_with_simulations(repo):
    """sweep.simulate: one simulation per point and variant; their results in the table."""
    (repo / "configs" / "sweep_sim.yaml").write_text("sweep:\n  grid:\n    friction.mu: [0.9]\n  simulate: true\n")
    args = ["sweep", "--configfile", "configs/quick.yaml", "configs/sweep_sim.yaml"]
    r = snakemake(repo, *args, timeout=900)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    counts = _job_counts(r.stdout + r.stderr)
    assert counts.get("sweep_simulate") == 2 and counts.get("sweep_grasp") == 1 and "sweep_workspace" not in counts
    sw = plan(C.load_config([repo / "configs" / f for f in ("config.yaml", "quick.yaml", "sweep_sim.yaml")]))
    out = repo / "results" / "sweep" / sw.hash
    df = pd.read_csv(out / "summary.csv")
    assert list(df.columns) == ["point", "friction.mu", *S.SUMMARY_COLUMNS, *S.SIM_COLUMNS]
    for v, suffix in (("rich", ""), ("norich", "_norich")):
        s = json.loads((out / "points" / "p000" / "sim" / f"object_{v}_summary.json").read_text())
        assert s["path"] == "triangle" and s["contacts_source"] == "grasp optimum"
        assert df[f"sim_status{suffix}"].iloc[0] == s["status"]
        assert df[f"mean_total_force_N{suffix}"].iloc[0] == pytest.approx(s["mean_total_force_N"], rel=1e-9)
