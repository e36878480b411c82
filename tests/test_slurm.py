"""The SLURM proof (docs/slurm.md): tests/slurm/run.sh installs Debian's slurm-wlm, slurmdbd,
MariaDB and munge, starts a one-node cluster on localhost, runs a two-point quick sweep with
`snakemake --workflow-profile profiles/slurm`, checks with sacct that its jobs ran as SLURM
jobs and ended COMPLETED, and stops the cluster. Skipped where the packages can neither be
found nor installed (not root, no apt-get, no package registry): the script's --check says so
with exit status 77. Run it alone: `uv run pytest -m slurm -s` (prints the sacct lines)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "tests" / "slurm" / "run.sh"
SKIP = 77


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"  # snakemake, rich-ocp
    env.setdefault("MUJOCO_GL", "egl")
    return env


@pytest.mark.slurm
def test_two_point_sweep_on_a_one_node_slurm_cluster():
    check = subprocess.run(["bash", str(SCRIPT), "--check"], capture_output=True, text=True, timeout=300,
                           env=_env())
    if check.returncode == SKIP:
        pytest.skip(f"cannot run the SLURM test here: {check.stdout.strip()}")
    assert check.returncode == 0, check.stdout + check.stderr
    r = subprocess.run(["bash", str(SCRIPT)], capture_output=True, text=True, timeout=1500, env=_env(), cwd=ROOT)
    out = r.stdout + r.stderr
    if r.returncode == SKIP:
        pytest.skip(f"cannot run the SLURM test here: {out.strip().splitlines()[-1]}")
    print(out)
    assert r.returncode == 0, out[-8000:]
    lines = out.split("-o JobID,JobName")[1].split("[slurm-test")[0].strip().splitlines()[2:]
    rules = sorted(line.split("|")[2].split("_wildcards_")[0] for line in lines)
    assert rules == ["rule_sweep_grasp", "rule_sweep_grasp", "rule_sweep_summary", "rule_sweep_workspace",
                     "rule_workspace"], lines
    assert all(line.endswith("|COMPLETED|0:0") for line in lines), lines
    assert "OK: 5 SLURM jobs" in out and "cluster stopped; exit 0" in out
