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


@pytest.fixture(scope="session")
def quick_reg_file(tmp_path_factory) -> Path:
    from rich_ocp import config as C
    from rich_ocp import workspace

    out = tmp_path_factory.mktemp("quick_workspace")
    workspace.run(C.load_config(QUICK), out)
    return out / "registration.json"


@pytest.fixture(scope="session")
def quick_reg(quick_reg_file):
    from rich_ocp.registration import Registration

    return Registration.load(quick_reg_file)
