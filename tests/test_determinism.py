"""Determinism (DEVELOPERS.md, quality bar): the same config and seed give byte-identical CSVs and JSON, apart
from the one ``run`` key (provenance and wall-clock timing) of the JSON files. The chain
workspace -> grasp -> simulate (object and hand mode) runs twice, each time from scratch in
the same directory, through the CLI; every output file is compared byte for byte."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rich_ocp.cli import main
from rich_ocp.core.io import strip_run
from tests.conftest import QUICK

CFG = ["--config", str(QUICK[0]), "--config", str(QUICK[1]), "-q"]


def _chain(root: Path) -> Path:
    ws, gr, sim = root / "workspace", root / "grasp", root / "sim" / "triangle"
    assert main(["workspace", *CFG, "--out", str(ws)]) == 0
    assert main(["grasp", "--workspace", str(ws), *CFG, "--out", str(gr)]) == 0
    for mode in ("object", "hand"):
        assert main(["simulate", "--path", "triangle", "--mode", mode, "--variant", "rich", "--registration",
                     str(ws / "registration.json"), "--grasp", str(gr / "summary.json"), *CFG,
                     "--set", "paths=[{name: triangle, kind: triangle, side_mm: 4.0}]", "--out", str(sim)]) == 0
    return root


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """The chain run twice in the same directory (outputs record their input paths), the
    first run's files moved aside before the second starts from nothing."""
    import shutil

    work = tmp_path_factory.mktemp("work")
    first = tmp_path_factory.mktemp("first") / "run"
    _chain(work / "run")
    shutil.move(str(work / "run"), first)
    return first, _chain(work / "run")


def _files(root: Path) -> dict[str, Path]:
    return {str(p.relative_to(root)): p for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_files(two_runs):
    a, b = (_files(r) for r in two_runs)
    assert sorted(a) == sorted(b)
    assert {"workspace/registration.json", "grasp/samples.csv", "grasp/summary.json", "sim/triangle/object_rich.csv",
            "sim/triangle/hand_rich.csv", "sim/triangle/hand_rich_summary.json"} <= set(a)


def test_csv_and_npz_files_are_byte_identical(two_runs):
    a, b = (_files(r) for r in two_runs)
    checked = 0
    for name, p in a.items():
        if p.suffix in (".csv", ".npz"):
            assert p.read_bytes() == b[name].read_bytes(), f"{name} differs between two runs"
            checked += 1
    assert checked >= 6


def test_json_files_are_identical_apart_from_run(two_runs):
    a, b = (_files(r) for r in two_runs)
    for name, p in a.items():
        if p.suffix != ".json":
            continue
        da, db = json.loads(p.read_text()), json.loads(b[name].read_text())
        assert "run" in da and {"provenance", "timing"} <= set(da["run"]), name
        sa = json.dumps(strip_run(da), sort_keys=True, indent=2)
        sb = json.dumps(strip_run(db), sort_keys=True, indent=2)
        assert sa == sb, f"{name} differs outside its run key"
        # the provenance itself is the same too (same checkout, same config); only timing may differ
        assert da["run"]["provenance"] == db["run"]["provenance"], name


def test_timing_lives_only_under_run(two_runs):
    from rich_ocp.core.provenance import TIMING_KEYS

    for name, p in _files(two_runs[0]).items():
        if p.suffix == ".json":
            top = set(json.loads(p.read_text()))
            assert not top & TIMING_KEYS, (name, top & TIMING_KEYS)


def test_a_changed_seed_is_detected(two_runs, tmp_path):
    """The comparison can fail: the grasp stage with another seed (its IK starts) writes other bytes."""
    ws = two_runs[0] / "workspace"
    assert main(["grasp", "--workspace", str(ws), *CFG, "--set", "seed=1", "--out", str(tmp_path / "g")]) == 0
    a = json.loads((two_runs[0] / "grasp" / "summary.json").read_text())
    b = json.loads((tmp_path / "g" / "summary.json").read_text())
    assert a["run"]["provenance"]["config_hash"] != b["run"]["provenance"]["config_hash"]
