"""The Snakemake workflow, run in a temporary copy of the repository."""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest

from rich_ocp import config as C

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
COPY = ["Snakefile", "workflow", "configs", "profiles"]


def snakemake(cwd: Path, *args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"  # rules call rich-ocp from this venv
    env.setdefault("MUJOCO_GL", "egl")
    exe = shutil.which("snakemake", path=env["PATH"])
    assert exe, "snakemake not found in the environment"
    return subprocess.run([exe, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)


@pytest.fixture(scope="module")
def repo(tmp_path_factory) -> Path:
    dst = tmp_path_factory.mktemp("repo")
    for name in COPY:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dst / name)
        else:
            shutil.copy2(src, dst / name)
    return dst


def test_dry_run_lists_the_dag(repo):
    r = snakemake(repo, "-n")
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout + r.stderr
    assert "Using workflow specific profile profiles/default" in out
    for rule in ("workspace", "fig4", "all"):
        assert f"rule {rule}:" in out
    # the workspace rule gets exactly the blocks it reads, as JSON
    assert "rich-ocp workspace --config-json" in out and '"pen": {"length": 0.18' in out
    assert '"friction"' not in out.split("rich-ocp workspace --config-json")[1].split("\n")[0]
    assert not (repo / "results").exists()


def test_lint_has_no_lints_besides_software_env(repo):
    """The only lint left is "specify a conda env or container": the environment is uv's."""
    r = snakemake(repo, "--lint")
    out = r.stdout + r.stderr
    titles = [line.strip()[2:].rstrip(":") for line in out.splitlines() if line.startswith("    * ")]
    assert titles, f"lint output not parsed: {out}"
    assert set(titles) == {"Specify a conda environment or container for each rule."}, titles


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--config", "friction={mu: 0}"], "friction.mu = 0 is out of range; must be a number in (0, 5]"),
        (["--config", "frction={mu: 1}"], "unknown key 'frction'"),
        (["--config", "workspace={step_degs: 20}"], "unknown key 'workspace.step_degs'"),
        (["--config", "friction={model: cones}"], "friction.model"),
        (["--config", "paper={normal: [1, 0]}"], "paper.normal"),
        (["--config", "seed=-1"], "seed = -1 is out of range"),
    ],
)
def test_snakefile_rejects_bad_config(repo, args, needle):
    r = snakemake(repo, "-n", *args)
    assert r.returncode != 0
    assert needle in r.stdout + r.stderr


@pytest.mark.parametrize(
    "data",
    [
        {"friction": {"mu": 0}},
        {"frction": {"mu": 1}},
        {"workspace": {"step_deg": 0.5}},
        {"friction": {"model": "cones"}},
        {"paper": {"normal": [0, 0, 0]}},
        {"hand": {"writing_fingers": ["thumb", "index", "index"]}},
        {"hand": {"writing_fingers": ["thumb", "index"]}},
        {"seed": 1.5},
    ],
)
def test_schema_file_rejects_what_dataclasses_reject(data):
    schema = json.loads((ROOT / "configs" / "schema.json").read_text())
    with pytest.raises(C.ConfigError):
        C.from_dict(data)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(C.coerce_scalars(data), schema)


def test_overrides_reach_the_rules(repo):
    r = snakemake(repo, "-n", "--configfile", "configs/quick.yaml")
    assert r.returncode == 0, r.stderr
    quick = C.load_config([repo / "configs" / "config.yaml", repo / "configs" / "quick.yaml"]).workspace
    assert f'"workspace": {{"cell_mm": {quick.cell_mm}, "step_deg": {quick.step_deg}}}' in r.stdout
    r = snakemake(repo, "-n", "--config", "workspace={step_deg: 30}")
    assert r.returncode == 0, r.stderr
    # nested --config values arrive as strings; they are parsed, the other keys kept
    assert f'"workspace": {{"cell_mm": {C.Config().workspace.cell_mm}, "step_deg": 30.0}}' in r.stdout


@pytest.mark.slow
@pytest.mark.skipif(
    importlib.util.find_spec("rich_ocp.workspace") is None,
    reason="rich_ocp.workspace is not written yet (the workspace stage's module)",
)
def test_quick_workspace_run_and_params_rerun(repo):
    target = "results/workspace/registration.json"
    quick = ["--configfile", "configs/quick.yaml"]
    r = snakemake(repo, target, *quick)
    assert r.returncode == 0, r.stdout + r.stderr + _log(repo, "workspace")
    for name in ("samples.csv", "common_cells.csv", "registration.json"):
        assert (repo / "results" / "workspace" / name).stat().st_size > 0
    assert (repo / "results" / "logs" / "workspace.log").exists()
    assert (repo / "results" / "benchmarks" / "workspace.tsv").exists()
    leftovers = [p.name for p in (repo / "results").iterdir() if p.name.startswith(".")]
    assert leftovers == [], leftovers  # no temp dirs of atomic_outputs left behind

    # same config: nothing to do
    r = snakemake(repo, "-n", target, *quick)
    assert r.returncode == 0 and "Nothing to be done" in r.stdout + r.stderr, r.stdout
    # a block the stage reads changed: it reruns because its params changed
    r = snakemake(repo, "-n", target, *quick, "--config", "pen={tip_offset: 0.046}")
    assert r.returncode == 0, r.stderr
    assert "rule workspace:" in r.stdout and "Params have changed" in r.stdout
    # editing the hand description (an input) reruns it too
    hand = repo / C.Config().hand.description
    hand.write_text(hand.read_text() + "\n# edited\n")
    later = (repo / "results" / "workspace" / "registration.json").stat().st_mtime + 10
    os.utime(hand, (later, later))
    r = snakemake(repo, "-n", target, *quick)
    assert "rule workspace:" in r.stdout and "Updated input files" in r.stdout, r.stdout


def _log(repo: Path, name: str) -> str:
    p = repo / "results" / "logs" / f"{name}.log"
    return p.read_text() if p.exists() else ""
