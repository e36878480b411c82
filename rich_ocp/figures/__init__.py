"""The figures (the paper's Figs. 2 and 4–8, and the studies beyond it): one module per figure,
one function per panel.

In: the stages' and studies' outputs under ``results/``. Out: ``<fig>.png``, ``<fig>.pdf`` and
the plotted data ``<fig>.csv`` (``results/figures/``), which the tests compare with
``tests/reference/``. Figures sit above every stage and study; nothing below imports them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def require(directory: Path, files, fig: str, command: str) -> Path:
    """``directory`` with each of ``files`` present, else a one-line UserError naming the
    missing file and the ``rich-ocp`` command that makes it."""
    from rich_ocp.core.errors import UserError

    directory = Path(directory)
    for f in files:
        if not (directory / f).exists():
            raise UserError(f"{fig}: {directory / f} does not exist (run `rich-ocp {command}`)")
    return directory


def save(fig: Any, data: Any, out_dir: Path, name: str, *, dpi: int = 110, float_format: str = "%.6g") -> Path:
    """Write ``<name>.png``, ``.pdf`` and the plotted data ``.csv`` atomically into ``out_dir``
    and close the figure; returns the PNG's path."""
    import matplotlib.pyplot as plt

    from rich_ocp.core.io import atomic_outputs

    with atomic_outputs(out_dir) as tmp:
        fig.savefig(tmp / f"{name}.png", dpi=dpi)
        fig.savefig(tmp / f"{name}.pdf")
        data.to_csv(tmp / f"{name}.csv", index=False, float_format=float_format)
    plt.close(fig)
    return Path(out_dir) / f"{name}.png"
