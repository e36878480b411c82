"""The whole workflow at quick sizes in a temporary copy of the repository: `snakemake`
makes every default target, a second `snakemake` has nothing to do,
`snakemake --report` writes Snakemake's report whose first page is the claims table, and a
rerun from a registration changed at rounding level (1e-12 relative, which also moves every
writing plan) gives the same outputs within stated tolerances (tests/_stability.py)."""

from __future__ import annotations

import importlib.util
import re
import shutil
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location("_wf", Path(__file__).with_name("test_workflow.py"))
_wf = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_wf)
snakemake = _wf.snakemake
repo = _wf.repo  # the fixture

QUICK = ["--configfile", "configs/quick.yaml"]


@pytest.fixture(scope="module")
def full_run(repo):
    r = snakemake(repo, *QUICK, timeout=2400)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    return repo


@pytest.mark.slow
def test_every_default_target_is_made(full_run):
    res = full_run / "results"
    for f in ("workspace/registration.json", "grasp/summary.json", "sim/triangle/object_rich.csv",
              "sim/logo/hand_norich.csv", "ocp/triangle/summary.json", "ocp/logo/summary.json", "ocp/logo/comparison.csv", "disturbance/triangle/table.csv",
              "hypothesis/triangle/table.csv", "hypothesis/triangle/sweep.csv",
              "claims/claims.csv", "claims/force_decomposition.csv", "claims/headline.csv",
              "video/triangle/hand_rich.mp4", "grasp_task/table.csv", "grasp_task/spearman.csv",
              "mpc/triangle/log.csv", "mpc/triangle/solves.csv", "mpc/triangle/summary.json",
              "robustness/triangle/model_error.csv", "robustness/triangle/pulses.csv"):
        assert (res / f).is_file(), f
    for fig in ("fig2", "fig4", "fig5", "fig6", "fig7", "fig8", "fig_ocp_triangle", "fig_ocp_logo",
                "fig_disturbance", "fig_claims", "fig_grasp_task", "fig_robustness"):
        for ext in ("png", "pdf", "csv"):
            assert (res / "figures" / f"{fig}.{ext}").is_file(), (fig, ext)
        head = (res / "figures" / f"{fig}.csv").read_text().splitlines()[0]
        assert head.startswith("# rich_ocp provenance: {"), (fig, head[:80])


@pytest.mark.slow
def test_second_run_has_nothing_to_do(full_run):
    r = snakemake(full_run, "-n", *QUICK)
    assert r.returncode == 0 and "Nothing to be done" in r.stdout + r.stderr, r.stdout[-3000:]


@pytest.mark.slow
def test_report_first_page_is_the_claims_table(full_run):
    r = snakemake(full_run, *QUICK, "--report", "results/report.html", timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    html = (full_run / "results" / "report.html").read_text()
    m = re.search(r'var workflow_desc = "(.*?)";\n', html, re.S)
    assert m, "no workflow description in the report"
    desc = m.group(1)
    assert "system-message" not in desc, "docutils reported a problem in the first page"
    first_table = desc.index("<table")
    assert desc.index(">Claims<") < first_table
    header = desc[first_table:desc.index("</thead>", first_table)]
    for col in ("claim", "paper", "reproduced", "verdict", "figure"):
        assert f">{col}</th>" in header, header
    assert "RICH raises the grasp quality Q_g" in desc and "Headline numbers" in desc
    # every figure is in the report with its caption naming the config it used
    for fig in ("fig2", "fig4", "fig5", "fig6", "fig7", "fig8", "fig_ocp_triangle", "fig_ocp_logo",
                "fig_disturbance", "fig_claims", "fig_grasp_task", "fig_robustness"):
        assert f"{fig}.png" in html, fig
    assert "does Q_g predict the cost of writing?" in desc
    assert "optimal control in closed loop holds the pen" in desc
    assert "Config used" in html and "c_max" in html


@pytest.fixture(scope="module")
def perturbed_run(full_run, tmp_path_factory):
    """A copy of the finished quick run whose registration.json (the workspace stage's output that
    every later stage reads, and the frame of every writing plan) is changed by 1e-12 (relative)
    in every float; Snakemake reruns everything downstream of it."""
    from tests._stability import perturb_registration

    dst = tmp_path_factory.mktemp("perturbed") / "repo"
    shutil.copytree(full_run, dst, symlinks=True)
    perturb_registration(dst / "results" / "workspace" / "registration.json")
    r = snakemake(dst, *QUICK, timeout=2400)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    assert "grasp" in r.stdout + r.stderr              # the stages downstream of the registration ran
    return dst


@pytest.mark.slow
def test_outputs_are_stable_under_rounding_level_changes(full_run, perturbed_run, capsys):
    """Forces agree to 1e-6 N, positions to 1e-9 m, counts and statuses exactly, in every CSV and
    JSON file of the quick workflow (tolerance per column and its reason: tests/_stability.py)."""
    from tests._stability import compare_results

    problems, report = compare_results(full_run / "results", perturbed_run / "results")
    with capsys.disabled():                             # the largest difference per file, for the record
        for name, w in report.items():
            worst = max(w.values(), default=0.0) if isinstance(w, dict) else w
            print(f"  {name}: largest difference {worst:.3g}")
    assert not problems, "\n".join(problems[:40])


# --------------------------------------------------------------------------------------
# The code reorganised (one folder per section of the paper, one kinematics API, named
# layouts, claims as entries, long paths planned in linear time) gives the same outputs
# --------------------------------------------------------------------------------------
CODE_BEFORE = "51b6c6b435a58c0748870683c86c471c674c33ec"
"""The last commit of the flat layout (``rich_ocp/*.py``), before the package took one folder per
section of the paper (docs/design.md, "Layout")."""


def _changed_since():
    from tests._stability import Changed

    knot_forces = ([f"tau_{f}_j{j}" for f in ("thumb", "index", "middle") for j in (1, 2, 3, 4)]
                   + [f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"] + ["xi"])
    return {
        "grasp_task/spearman.csv": Changed("exact permutation p-value for up to 8 grasps (scipy's t "
                                           "approximation gave p = 0 for a perfect order of 3)", columns={"p_value"}),
        "grasp_task/summary.json": Changed("the same p-values", columns={"p_value"}),
        "figures/fig_grasp_task.png": Changed("its panels print the same p-values (fig_grasp_task.csv is compared)",
                                              drawn=True),
        # the closed-loop optimal-control claim (the robustness stage, added to `rule all` with
        # the MPC and fig_robustness): new files, one claims row more
        "mpc/*": Changed("the MPC on the triangle, added to rule all", new=True),
        "robustness/*": Changed("the robustness stage, added to rule all", new=True),
        "figures/fig_robustness.*": Changed("fig_robustness, added to rule all", new=True),
        "claims/claims.csv": Changed("one row more: the closed-loop optimal-control claim; the OCP claim's "
                                     "replay numbers (the replay's grip)",
                                     added_rows=["(beyond the paper) optimal control in closed loop"],
                                     changed_rows={"claim": [GRIP_CLAIM]}),
        "claims/headline.csv": Changed("the replay's grip: the replay's effort and tip error",
                                       changed_rows={"quantity": ["OCP replay torque effort (applied in MuJoCo)",
                                                                  "OCP replay RMS tip error"]}),
        # the replay's grip (rich_ocp.sim.replay.Grip: the squeeze follows the commanded and
        # measured friction margins instead of a fixed 0.5 N): every measured series of the
        # replay changes; the plan does not (compared as before). The replay is compared with
        # tests/reference/fig_ocp_triangle.csv in tests/test_ocp.py instead.
        "ocp/*/comparison.csv": Changed("the replay's grip: the replay's row, and the tip errors of the plan's row "
                                        "(measured in its replay)", changed_rows={"method": ["ocp", "ocp_replay"]}),
        "claims/summary.json": Changed("the same row's verdict among the verdicts and their counts",
                                       columns={"verdicts", "counts"}),
        "claims/report.rst": Changed("the report's first page, built from claims.csv and summary.json (compared)",
                                     derived=True),
        # one kinematics API: the OCP's dense trajectory evaluates the contact point as the grasp
        # stage's IK does (R @ p, where it had einsum: the last bit of a 3-term sum); the replay
        # carries that to the 9th digit. Compared within the rounding tolerances instead.
        "ocp/*/trajectory.csv": Changed("one kinematics API (last bit)", rounding=True),
        "ocp/*/replay.csv": Changed("one kinematics API (last bit, carried by the replay); the replay's grip: "
                                    "its measured columns, and the squeeze per step (new)", rounding=True,
                                    columns={"tip_x", "tip_y", "tip_z", "n_fingertips", "fm1", "fm2", "fm3",
                                             "xi_meas", "tau_fb_norm", "squeeze_N"}),
        "ocp/*/summary.json": Changed("one kinematics API (last bit); its settings gained ocp.knots_per_s (the "
                                      "knots per second of the path, used when n_intervals is null; quick.yaml "
                                      "fixes n_intervals: 10) and the grip's keys; the replay's grip: its replay "
                                      "summary", rounding=True,
                                      columns={"knots_per_s", "replay", "replay_grip_margin_N", "replay_slip_margin_N",
                                               "replay_grip_decay_s"}),
        "figures/fig_ocp_*.csv": Changed("drawn from the OCP's outputs; the replay's grip: the replay's series",
                                         rounding=True, changed_rows={"series": ["ocp_replay", "ocp_replay_palm"]}),
        "figures/fig_ocp_*.png": Changed("drawn from the OCP's outputs (their CSV is compared)", drawn=True),
        # a knot inside a touch-down interval lies between two equidistant nodes: the force there
        # was the nearer node's by rounding, now the later node's (ocp/transcription.py NODE_TIE_BAND_S)
        "ocp/*/solution.csv": Changed("knot forces at a touch-down: the later of two equidistant nodes; "
                                      "the rest within rounding (one kinematics API)", columns=knot_forces,
                                      rounding=True),
    }


GRIP_CLAIM = "(future work) trajectory optimisation with finger dynamics needs less effort than the per-step LP"
"""The claims row that quotes the OCP replay's numbers."""
CHANGED_SINCE = _changed_since()
"""Outputs changed on purpose since :data:`CODE_BEFORE`, with the reason: these columns and keys
are left out of the comparison, everything else must match."""


@pytest.fixture(scope="module")
def before_run(tmp_path_factory):
    """The quick workflow run by the code of :data:`CODE_BEFORE`, in its own environment."""
    import os
    import subprocess

    root = Path(__file__).resolve().parent.parent
    uv = os.environ.get("UV") or shutil.which("uv")
    git = shutil.which("git")
    if git is None or uv is None or not (root / ".git").exists():
        pytest.skip("needs git, uv and the repository's history to check out the code before the layout change")
    full = subprocess.run([git, "-C", str(root), "rev-parse", "--verify", "--quiet", CODE_BEFORE[:12] + "^{commit}"],
                          capture_output=True, text=True)
    if full.returncode != 0:
        pytest.skip(f"commit {CODE_BEFORE[:12]} is not in this clone's history (a shallow clone?)")
    dst = tmp_path_factory.mktemp("before") / "repo"
    dst.mkdir()
    archive = subprocess.run([git, "-C", str(root), "archive", full.stdout.strip()], capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(dst)], input=archive.stdout, check=True)
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "UV_PROJECT_ENVIRONMENT")}
    # its environment compiled to bytecode as the current pyproject.toml asks: its workflow's
    # jobs then start as fast as today's (the old pyproject.toml predates the setting)
    r = subprocess.run([uv, "sync", "--frozen", "--quiet"], cwd=dst, env={**env, "UV_COMPILE_BYTECODE": "1"},
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    env["PATH"] = f"{dst / '.venv' / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env.setdefault("MUJOCO_GL", "egl")
    r = subprocess.run([str(dst / ".venv" / "bin" / "snakemake"), *QUICK], cwd=dst, env=env,
                       capture_output=True, text=True, timeout=2400)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    return dst


@pytest.mark.slow
def test_outputs_are_byte_identical_to_the_code_before_the_layout_change(full_run, before_run, capsys):
    """Every output of the quick workflow, byte for byte apart from the ``run`` key (CSV rows as
    text, JSON values, PNG pixels, other files' bytes; tests/_stability.py ``identical_results``)."""
    from tests._stability import identical_results

    problems, n = identical_results(before_run / "results", full_run / "results", CHANGED_SINCE)
    with capsys.disabled():
        print(f"  {n} output files compared with the code of {CODE_BEFORE[:7]}: {len(problems)} differ")
    assert n > 100 and not problems, "\n".join(problems[:40])
