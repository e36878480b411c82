# Job resources from the benchmark: files of earlier runs (rich_ocp/core/resources.py), for
# cluster executors such as profiles/slurm. In a rule:
#     threads: bench_threads("workspace")
#     resources: **bench_resources("workspace")
# gives mem_mb and runtime (minutes) from the largest measurements of the same kind of job
# with a margin, times the attempt (retries get more), and defaults before any benchmark.

from functools import lru_cache

from rich_ocp.core import resources as _resources


@lru_cache(maxsize=None)
def _bench_stats(kind):
    return _resources.read_benchmarks(_resources.benchmark_files(RESULTS, kind))


def bench_resources(kind):
    """`resources: **bench_resources(kind)`: mem_mb and runtime of a job of `kind`."""
    return {
        "mem_mb": lambda wildcards, attempt: _resources.mem_mb(_bench_stats(kind), attempt),
        "runtime": lambda wildcards, attempt: _resources.runtime_min(_bench_stats(kind), attempt),
    }


def bench_threads(kind):
    """`threads: bench_threads(kind)`: the CPU parallelism measured for `kind` (1 without)."""
    return _resources.threads(_bench_stats(kind))
