"""Fig. 5 data regenerated at quick sizes and compared with tests/reference/fig5*.csv."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rich_ocp.config import load_config

ROOT = Path(__file__).resolve().parent.parent
REF = Path(__file__).parent / "reference"
QUICK = [ROOT / "configs" / "config.yaml", ROOT / "configs" / "quick.yaml"]

# Per-column tolerances and why:
#   rank, sample_id, n_achievable(_norich), optimal(_norich): exact. Which samples pass the
#     filter and which wrenches are achievable are discrete verdicts; a change means the
#     geometry, the IK or the QP verdicts changed, which this test is meant to catch.
#   mean_force(_norich) [N], q_g(_norich): rtol 1e-7. The forces are exact active-set
#     solutions of small QPs (vertices/faces solved by QR); run to run they agree to ~1e-14,
#     across BLAS builds to ~1e-12 relative; 1e-7 leaves room for conditioning (c_max-bound
#     rows nearly parallel) while still catching any change of the formulation.
EXACT = ["rank", "sample_id", "n_achievable", "n_achievable_norich", "optimal", "optimal_norich"]
FLOAT = ["mean_force", "q_g", "mean_force_norich", "q_g_norich"]
RTOL = 1e-7
#   fig5_optimum.csv: kind/label exact; value (R_j) rtol 1e-7 (as q_g); x/y/z_mm atol 1e-6 mm
#     (closed-form geometry on the candidate grid, FK of the IK posture: ~1e-9 mm noise).
ATOL_MM = 1e-6


@pytest.fixture(scope="module")
def fig5_out(tmp_path_factory):
    from rich_ocp import grasp, workspace
    from rich_ocp.figures import fig5

    out = tmp_path_factory.mktemp("fig5")
    cfg = load_config(QUICK)
    workspace.run(cfg, out / "workspace")
    grasp.run(cfg, out / "grasp", workspace_dir=out / "workspace")
    fig5.make(out / "grasp", out / "workspace", out / "figures", cfg)
    return out / "figures"


def _compare_or_bootstrap(got: pd.DataFrame, name: str) -> pd.DataFrame:
    ref_path = REF / name
    if not ref_path.exists():  # pragma: no cover - bootstrap: write, then fail loudly
        got.to_csv(ref_path, index=False, float_format="%.12g", na_rep="nan")
        pytest.fail(f"reference written to {ref_path}; review and commit it")
    ref = pd.read_csv(ref_path, keep_default_na=False, na_values=["nan"])
    assert list(got.columns) == list(ref.columns)
    assert len(got) == len(ref)
    return ref


def test_fig5_files(fig5_out):
    assert (fig5_out / "fig5.png").stat().st_size > 50_000
    assert (fig5_out / "fig5.pdf").stat().st_size > 10_000


def test_fig5_matches_reference(fig5_out):
    got = pd.read_csv(fig5_out / "fig5.csv", comment="#", keep_default_na=False, na_values=["nan"])
    ref = _compare_or_bootstrap(got, "fig5.csv")
    for c in EXACT:
        np.testing.assert_array_equal(got[c].to_numpy(), ref[c].to_numpy(), err_msg=c)
    for c in FLOAT:
        g, r = got[c].to_numpy(float), ref[c].to_numpy(float)
        np.testing.assert_array_equal(np.isnan(g), np.isnan(r), err_msg=c)
        np.testing.assert_allclose(g, r, rtol=RTOL, atol=0, err_msg=c)
    assert got["optimal"].sum() == 1


def test_fig5_optimum_matches_reference(fig5_out):
    got = pd.read_csv(fig5_out / "fig5_optimum.csv", comment="#", keep_default_na=False, na_values=["nan"])
    ref = _compare_or_bootstrap(got, "fig5_optimum.csv")
    for c in ("kind", "label"):
        assert (got[c].astype(str) == ref[c].astype(str)).all(), c
    np.testing.assert_allclose(got["value"].to_numpy(float), ref["value"].to_numpy(float), rtol=RTOL, equal_nan=True)
    for c in ("x_mm", "y_mm", "z_mm"):
        np.testing.assert_allclose(got[c].to_numpy(float), ref[c].to_numpy(float), atol=ATOL_MM, equal_nan=True)
