"""Shared fixtures: one quick-size workspace registration per test session.

Tests never read `results/` (what a developer's last run left there must not change what
the tests check); they compute the quick registration into a temporary directory.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering, no display needed

from pathlib import Path

import pytest

QUICK = [Path("configs/config.yaml"), Path("configs/quick.yaml")]

LONG_FIRST = [
    # files whose tests take longest, longest first (seconds on 2 cores, an empty compile cache,
    # gcc): pytest-xdist hands out whole files (``--dist loadfile``) in collection order
    # (``--no-loadscope-reorder``), so a long file that started last would keep one worker busy
    # while the other idles
    "test_workflow_full.py",    # ~520: three quick workflows
    "test_slurm.py",            # ~145: a one-node SLURM cluster
    "test_benchmarks.py",       # ~130: every benchmark at its tiny size
    "test_ocp.py",              # ~100
    "test_workflow.py",         # ~100
    "test_sweep.py",            # ~90
    "test_claims.py",           # ~60
    "test_ocp_declaration.py",  # ~50
    "test_workflow_sim.py",     # ~50
]


def pytest_collection_modifyitems(session, config, items):
    """The files of :data:`LONG_FIRST` first, in that order; the rest as collected."""
    rank = {name: k for k, name in enumerate(LONG_FIRST)}
    items[:] = sorted(items, key=lambda it: rank.get(Path(str(it.fspath)).name, len(LONG_FIRST)))


@pytest.fixture(scope="session")
def quick_reg_file(tmp_path_factory) -> Path:
    from rich_ocp import config as C
    from rich_ocp import workspace

    out = tmp_path_factory.mktemp("quick_workspace")
    workspace.run(C.load_config(QUICK), out)
    return out / "registration.json"


@pytest.fixture(scope="session")
def quick_reg(quick_reg_file):
    from rich_ocp.model.registration import Registration

    return Registration.load(quick_reg_file)


@pytest.fixture(scope="session")
def quick_grasp_file(quick_reg_file, tmp_path_factory) -> Path:
    """The quick grasp stage's summary.json (about 1 s), computed once per session."""
    from rich_ocp import config as C
    from rich_ocp import grasp as G

    out = tmp_path_factory.mktemp("quick_grasp")
    G.run(C.load_config(QUICK), out, workspace_dir=quick_reg_file.parent)
    return out / "summary.json"


@pytest.fixture(scope="session")
def quick_grasp(quick_grasp_file) -> dict:
    import json

    return json.loads(quick_grasp_file.read_text())


def quick_inputs(cfg, reg, grasp_summary=None, path="triangle", plan=None):
    """StageInputs of the quick registration (and the grasp stage's optimum if given)."""
    from rich_ocp.model.hand import hand_description
    from rich_ocp.sim.inputs import StageInputs, initial_grasp, make_plan

    desc = hand_description(cfg)
    return StageInputs(desc, reg, initial_grasp(reg, grasp_summary), plan or make_plan(cfg, reg, path))
