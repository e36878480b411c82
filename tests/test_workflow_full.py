"""The whole workflow at quick sizes in a temporary copy of the repository: `snakemake`
makes every default target, a second `snakemake` has nothing to do, and
`snakemake --report` writes Snakemake's report whose first page is the claims table."""

from __future__ import annotations

import importlib.util
import re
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
              "video/triangle/hand_rich.mp4"):
        assert (res / f).is_file(), f
    for fig in ("fig2", "fig4", "fig5", "fig6", "fig7", "fig8", "fig_ocp_triangle", "fig_ocp_logo",
                "fig_disturbance", "fig_claims"):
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
                "fig_disturbance", "fig_claims"):
        assert f"{fig}.png" in html, fig
    assert "Config used" in html and "c_max" in html
