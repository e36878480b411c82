"""What the benchmark scripts share (not a benchmark itself): their config files, the results
they read, and the tiny size.

A benchmark reads the workflow's results (``results/``, or ``--results DIR``: run
``uv run snakemake`` first) at the sizes of its config files (default
``configs/config.yaml``). With ``--tiny`` it runs at the quick sizes (``configs/quick.yaml``
merged over its config files) with small counts of its own, and unless ``--results`` is given
it computes the stages it reads (workspace, grasp, the object-mode RICH run) at those sizes
into a temporary directory first, so it needs no earlier run and finishes in seconds.
``tests/test_benchmarks.py`` runs every benchmark so.
"""

from __future__ import annotations

import argparse
import contextlib
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CONFIG = ROOT / "configs" / "config.yaml"
QUICK_CONFIG = ROOT / "configs" / "quick.yaml"
STAGES = ("workspace", "grasp", "sim")


def add_arguments(ap: argparse.ArgumentParser, results: bool = True) -> None:
    """``--tiny`` and (when the benchmark reads results) ``--results``."""
    ap.add_argument("--tiny", action="store_true",
                    help="quick sizes (configs/quick.yaml) and small counts, inputs computed here: seconds")
    if results:
        ap.add_argument("--results", type=Path, default=None,
                        help="the workflow's results directory (default: results/; with --tiny: the stages "
                             "it needs computed at quick sizes into a temporary directory)")


def config_files(config: Sequence[str | Path] | None, tiny: bool) -> list[Path]:
    """The config files (default ``configs/config.yaml``), with ``configs/quick.yaml`` last
    for ``--tiny``."""
    files = [Path(f) for f in (config or [DEFAULT_CONFIG])]
    if tiny and QUICK_CONFIG.resolve() not in {f.resolve() for f in files}:
        files.append(QUICK_CONFIG)
    return files


def compute_stages(cfg, root: Path, stages: Sequence[str], path: str = "triangle") -> None:
    """The stages ``stages`` (of workspace, grasp, sim; each needs the ones before it) of
    ``cfg`` written under ``root`` as the workflow lays them out:
    ``workspace/registration.json``, ``grasp/summary.json`` and ``samples.csv``,
    ``sim/<path>/object_rich.csv`` (object mode, RICH)."""
    from rich_ocp import grasp, workspace

    unknown = sorted(set(stages) - set(STAGES))
    if unknown:
        raise ValueError(f"unknown stages {unknown}; allowed: {', '.join(STAGES)}")
    t = time.perf_counter()
    if "workspace" in stages:
        workspace.run(cfg, root / "workspace")
    if "grasp" in stages:
        grasp.run(cfg, root / "grasp", workspace_dir=root / "workspace")
    if "sim" in stages:
        from rich_ocp.sim import stage

        out = root / "sim" / path
        out.mkdir(parents=True, exist_ok=True)
        stage.run(cfg, out, path=path, mode="object", variant="rich",
                  registration=root / "workspace" / "registration.json", grasp=root / "grasp" / "summary.json",
                  base_dir=ROOT)
    done = [s if s != "sim" else f"sim ({path}, object, rich)" for s in STAGES if s in stages]
    print(f"inputs: {', '.join(done)} computed in {time.perf_counter() - t:.1f} s", flush=True)


@contextlib.contextmanager
def results_dir(args: argparse.Namespace, cfg, stages: Sequence[str] = ("workspace", "grasp"),
                path: str = "triangle") -> Iterator[Path]:
    """The results directory the benchmark reads: ``--results``; else, with ``--tiny``, a
    temporary directory holding ``stages`` computed from ``cfg`` (removed afterwards); else
    (or when ``stages`` is empty) ``results/``."""
    if args.results is not None or not args.tiny or not stages:
        yield Path(args.results) if args.results is not None else ROOT / "results"
        return
    with tempfile.TemporaryDirectory(prefix="rich_ocp_bench-") as tmp:
        compute_stages(cfg, Path(tmp), stages, path)
        yield Path(tmp)


def require(*files: Path) -> None:
    """Exit with one line naming the first missing input file."""
    for f in files:
        if not Path(f).exists():
            raise SystemExit(f"error: {f} does not exist: run `uv run snakemake` first, or use --tiny")
