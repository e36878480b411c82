"""Fig. 7: drawing the triangle, with and without RICH (see :mod:`rich_ocp.figures.writing`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from rich_ocp.figures import writing

TITLE = ("Fig. 7 — drawing a simple triangle: RICH reduces the required finger force only "
         "while it is operative (shaded)")


def make(sim_dir: Path, workspace_dir: Path, out_dir: Path, cfg, modes: Sequence[str] = ("object",)) -> dict[str, Any]:
    return writing.make("fig7", TITLE, sim_dir, workspace_dir, out_dir, cfg, modes)
