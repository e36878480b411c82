"""Processes: how many CPUs this process may use, and work started in forked children.

A CasADi call holds the GIL, so work beside it (a compile, an independent simulation) runs in a
forked process, not a thread. ``fork`` inherits the parent's objects without pickling them (the
compiled libraries stay loaded); where there is no ``fork`` (Windows) callers run the work in
line instead.
"""

from __future__ import annotations

import os

__all__ = ["usable_cpus", "fork_context", "start_in_background"]


def usable_cpus() -> int:
    """The CPUs this process may run on: its affinity mask (under SLURM or ``taskset`` the ones
    allotted), else the machine's count; at least 1."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:            # not on Linux
        n = os.cpu_count() or 1
    return max(1, n)


def fork_context():
    """The ``multiprocessing`` context of ``fork``, or None where there is none (Windows)."""
    import multiprocessing

    try:
        return multiprocessing.get_context("fork")
    except ValueError:
        return None


def start_in_background(target, args: tuple, name: str):
    """Start ``target(*args)`` in a forked daemon process and return it (``join()`` it), or None
    where there is no ``fork``. A daemon: it ends with its parent."""
    ctx = fork_context()
    if ctx is None:
        return None
    proc = ctx.Process(target=target, args=args, name=name, daemon=True)
    proc.start()
    return proc
