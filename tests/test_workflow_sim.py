"""The simulate rule in a temporary copy of the repository: a user's text path runs end to
end (workspace -> grasp -> simulate), and editing the path's entry reruns it."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location("_wf", Path(__file__).with_name("test_workflow.py"))
_wf = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_wf)
snakemake = _wf.snakemake
repo = _wf.repo  # the fixture

PATHS = """paths:
  - {name: triangle, kind: triangle, side_mm: 8.0}
  - {name: logo, kind: logo}
  - {name: hello, kind: text, text: hello, font: cursive, height_mm: 5.0}
"""


@pytest.fixture(scope="module")
def hello_cfg(repo):
    p = repo / "configs" / "hello.yaml"
    p.write_text(PATHS)
    return ["--configfile", "configs/quick.yaml", "configs/hello.yaml"]


def test_text_path_runs_end_to_end(repo, hello_cfg):
    target = "results/sim/hello/object_rich.csv"
    r = snakemake(repo, target, *hello_cfg, timeout=1200)
    log = repo / "results" / "logs" / "sim" / "hello_object_rich.log"
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:] + (log.read_text() if log.exists() else "")
    s = json.loads((repo / "results" / "sim" / "hello" / "object_rich_summary.json").read_text())
    assert s["status"] == "ok" and s["path"] == "hello" and s["contacts_source"] == "grasp optimum"
    assert s["rms_tip_error_mm"] <= 0.5
    header = (repo / target).read_text().splitlines()[0].split(",")
    from rich_ocp.sim.schema import csv_columns

    assert header == csv_columns("object")
    # same config: nothing to do; editing this path's entry reruns its simulation
    r = snakemake(repo, "-n", target, *hello_cfg)
    assert r.returncode == 0 and "Nothing to be done" in r.stdout + r.stderr, r.stdout
    edited = PATHS.replace("text: hello", "text: hallo")
    (repo / "configs" / "hello.yaml").write_text(edited)
    r = snakemake(repo, "-n", target, *hello_cfg)
    assert r.returncode == 0 and "Params have changed" in r.stdout, r.stdout
    (repo / "configs" / "hello.yaml").write_text(PATHS)


def test_unknown_wildcard_path_is_not_a_target(repo, hello_cfg):
    r = snakemake(repo, "-n", "results/sim/nosuchpath/object_rich.csv", *hello_cfg)
    assert r.returncode != 0
    assert "MissingRuleException" in r.stderr + r.stdout or "No rule to produce" in r.stderr + r.stdout
