"""Job resources (memory, run time, threads) from the `benchmark:` files of earlier runs.

Every rule of the workflow writes a Snakemake benchmark TSV (``results/benchmarks/...``;
columns ``s, h:m:s, max_rss, max_vms, max_uss, max_pss, io_in, io_out, mean_load,
cpu_time``: wall seconds, peak resident memory in MB, CPU seconds). On a cluster each job
must say beforehand how much memory and time it needs; :func:`job_resources` takes the
largest values that earlier runs of the same kind of job measured (`BENCHMARK_GLOBS`) and
adds a margin:

* ``mem_mb`` = max(``MIN_MEM_MB``, ``MEM_FACTOR`` * max_rss + ``MEM_EXTRA_MB``) * attempt
  (default ``DEFAULT_MEM_MB`` * attempt when no benchmark exists yet);
* ``runtime`` (minutes) = max(``MIN_RUNTIME_MIN``, ``TIME_FACTOR`` * s / 60) * attempt
  (default ``DEFAULT_RUNTIME_MIN`` * attempt);
* threads: the measured CPU parallelism cpu_time / s, rounded (at least 1), for stages that
  do not set their parallelism in the config (the grasp stage uses ``grasp.processes``).

``attempt`` is Snakemake's attempt counter: with ``retries`` (profiles/slurm), a job killed
for exceeding its memory or time is resubmitted with twice, then three times, as much.
Benchmarks measured at other problem sizes do not tell the memory of this one: run the
workflow once at the sizes of the cluster run (a one-point sweep, or the default
workflow) before a large sweep, or set ``--set-resources`` by hand (docs/slurm.md).
"""

from __future__ import annotations

import csv
import glob
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

DEFAULT_MEM_MB = 4096
DEFAULT_RUNTIME_MIN = 120
MIN_MEM_MB = 1024
MIN_RUNTIME_MIN = 10
MEM_FACTOR = 1.5
MEM_EXTRA_MB = 512
TIME_FACTOR = 3.0


@dataclass(frozen=True)
class BenchStats:
    """The largest values over the benchmark files of one kind of job."""

    files: int
    max_rss_mb: float
    wall_s: float
    parallelism: float  # cpu_time / s of the run with the largest cpu_time / s


def _float(text: str | None) -> float | None:
    try:
        x = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None  # "NA", "-" (no measurement)
    return x if math.isfinite(x) else None


def read_benchmarks(paths: Iterable[str | Path]) -> BenchStats | None:
    """Stats over the benchmark TSVs that exist and can be read (None if there is none)."""
    rss: list[float] = []
    wall: list[float] = []
    par: list[float] = []
    n = 0
    for p in paths:
        try:
            with open(p, newline="", encoding="utf-8") as fh:
                rows = list(csv.DictReader(fh, delimiter="\t"))
        except (OSError, csv.Error, UnicodeDecodeError):
            continue
        used = False
        for r in rows:
            s, m, c = _float(r.get("s")), _float(r.get("max_rss")), _float(r.get("cpu_time"))
            if s is not None:
                wall.append(s)
                used = True
                if c is not None and s > 0:
                    par.append(c / s)
            if m is not None:
                rss.append(m)
                used = True
        n += used
    if n == 0:
        return None
    return BenchStats(files=n, max_rss_mb=max(rss, default=0.0), wall_s=max(wall, default=0.0),
                      parallelism=max(par, default=1.0))


# where the benchmarks of each kind of job are, relative to <results>/benchmarks: the
# workflow's own rule, and the jobs of every sweep (workflow/rules/sweep.smk)
BENCHMARK_GLOBS = {
    "workspace": ("workspace.tsv", "sweep/*/workspace_*.tsv"),
    "grasp": ("grasp.tsv", "sweep/*/grasp_*.tsv"),
    "simulate": ("sim/*.tsv", "sweep/*/simulate_*.tsv"),
    "sweep_summary": ("sweep/*/sweep_summary.tsv",),
    # the grasp-task study (workflow/rules/grasp_task.smk): one job per grasp, and its summary
    "grasp_task_point": ("grasp_task/point_*.tsv",),
    "grasp_task_summary": ("grasp_task/summary.tsv",),
}


def benchmark_files(results: str | Path, kind: str) -> list[str]:
    """The benchmark TSVs of the jobs of `kind` (a key of `BENCHMARK_GLOBS`, or any rule
    name: ``benchmarks/<kind>.tsv``) under `results`."""
    root = Path(results) / "benchmarks"
    out: list[str] = []
    for pattern in BENCHMARK_GLOBS.get(kind, (f"{kind}.tsv",)):
        out += sorted(glob.glob(str(root / pattern)))
    return out


def mem_mb(stats: BenchStats | None, attempt: int = 1) -> int:
    base = DEFAULT_MEM_MB if stats is None else max(MIN_MEM_MB, MEM_FACTOR * stats.max_rss_mb + MEM_EXTRA_MB)
    return int(math.ceil(base * max(1, attempt)))


def runtime_min(stats: BenchStats | None, attempt: int = 1) -> int:
    base = DEFAULT_RUNTIME_MIN if stats is None else max(MIN_RUNTIME_MIN, TIME_FACTOR * stats.wall_s / 60.0)
    return int(math.ceil(base * max(1, attempt)))


def threads(stats: BenchStats | None, cap: int | None = None) -> int:
    """Measured CPU parallelism, rounded (0.5 up); 1 without a benchmark; at most `cap`."""
    n = 1 if stats is None else max(1, int(math.floor(stats.parallelism + 0.5)))
    return min(n, cap) if cap else n
