"""Fig. 8: drawing the logo ("RI" in a Hershey font, standing in for the Robotics Institute's
logo), with and without RICH (see :mod:`rich_ocp.figures.writing`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from rich_ocp.figures import writing

TITLE = ("Fig. 8 — drawing the logo (\"RI\"): a more complicated sequence of motions; RICH reduces "
         "the finger force when it is operative (shaded)")


def make(sim_dir: Path, workspace_dir: Path, out_dir: Path, cfg, modes: Sequence[str] = ("object",)) -> dict[str, Any]:
    return writing.make("fig8", TITLE, sim_dir, workspace_dir, out_dir, cfg, modes)
