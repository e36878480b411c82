"""The README's own-writing example (examples/my_text.yaml with examples/house.svg): every
path of it plans on the quick registration from the repository alone, `gram` is fitted into
the writing area, and the SVG is written in object mode through the CLI."""

from __future__ import annotations

import json
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np

from rich_ocp import config as C
from rich_ocp.sim.inputs import make_plan

EXAMPLE = Path("examples/my_text.yaml")


def test_example_config_plans_every_path(quick_reg, caplog):
    cfg = C.load_config([Path("configs/config.yaml"), EXAMPLE])
    names = [p.name for p in cfg.paths]
    assert names == ["triangle", "logo", "hello", "gram", "fox", "house"]
    with caplog.at_level(logging.INFO, logger="rich_ocp.paths"):
        plans = {n: make_plan(cfg, quick_reg, n) for n in names}
    fitted = [r.getMessage() for r in caplog.records if "to fit the writing area" in r.getMessage()]
    assert len(fitted) == 1 and "'gram'" in fitted[0], fitted
    for n, pl in plans.items():
        assert pl.pen_down.any(), n
        assert np.abs(pl.paper_xy[pl.pen_down]).max() <= max(cfg.writing.area_mm) + 1e-3, n
    # fox: four lines of 3 mm letters (wrap: true), not scaled
    fox = plans["fox"]
    ys = fox.paper_xy[fox.pen_down, 1]
    assert ys.max() - ys.min() > 3 * 1.8 * 3.0
    # house.svg: walls+roof, door, window, smoke = 4 strokes, 20 mm wide
    house = plans["house"]
    strokes = set(house.stroke[house.pen_down].tolist())
    assert len(strokes) == 4, strokes
    xs = house.paper_xy[house.pen_down, 0]
    assert abs((xs.max() - xs.min()) - 20.0) < 0.2


def test_example_svg_is_written_through_the_cli(quick_reg_file, tmp_path):
    out = tmp_path / "house"
    r = subprocess.run([sys.executable, "-m", "rich_ocp.cli", "simulate", "--path", "house", "--mode", "object",
                        "--variant", "rich", "--registration", str(quick_reg_file), "--config",
                        "configs/config.yaml", "--config", "configs/quick.yaml", "--config", str(EXAMPLE),
                        "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    s = json.loads((out / "object_rich_summary.json").read_text())
    assert s["status"] == "ok" and s["rms_tip_error_mm"] < 0.3, s
