"""Fig. 4 data regenerated at quick sizes and compared with tests/reference/fig4.csv."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rich_ocp.config import load_config

REFERENCE = Path(__file__).parent / "reference" / "fig4.csv"
# Per-column tolerances and why:
#   panel/kind/finger: exact (which points the figure shows).
#   x_mm, y_mm, z_mm: 1e-6 mm. Samples, cells and the pen come from closed-form FK/geometry
#   (floating-point noise ~1e-12 mm); nominal contacts are grid points on the pen chosen by a
#   discrete search, so they are exact too unless the search picks another grid point, which
#   the tolerance is meant to catch.
TOL_MM = 1e-6


def make_fig4_data(out: Path) -> pd.DataFrame:
    from rich_ocp import workspace
    from rich_ocp.figures import fig4

    cfg = load_config(["configs/config.yaml", "configs/quick.yaml"])
    workspace.run(cfg, out / "workspace")
    fig4.make(out / "workspace", out / "figures", cfg)
    assert (out / "figures" / "fig4.png").stat().st_size > 10_000
    assert (out / "figures" / "fig4.pdf").exists()
    return pd.read_csv(out / "figures" / "fig4.csv", comment="#", keep_default_na=False)


def test_fig4_matches_reference(tmp_path):
    got = make_fig4_data(tmp_path)
    if not REFERENCE.exists():  # pragma: no cover - bootstrap: write, then fail loudly
        got.to_csv(REFERENCE, index=False)
        pytest.fail(f"reference written to {REFERENCE}; review and commit it")
    ref = pd.read_csv(REFERENCE, keep_default_na=False)
    assert list(got.columns) == list(ref.columns)
    assert len(got) == len(ref)
    for col in ("panel", "kind", "finger"):
        assert (got[col].astype(str) == ref[col].astype(str)).all(), col
    for col in ("x_mm", "y_mm", "z_mm"):
        np.testing.assert_allclose(got[col], ref[col], atol=TOL_MM, rtol=0, err_msg=col)
