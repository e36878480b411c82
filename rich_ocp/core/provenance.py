"""Provenance of every output: which code, environment and configuration made it.

A stage's JSON outputs carry one key, ``run``, with everything that is not a function of the
config and seed alone::

    "run": {"provenance": {...}, "timing": {...}}

``provenance`` (:func:`record`): the package version, the git commit and whether the
working tree had uncommitted changes (``dirty``), the SHA-256 of ``uv.lock``, the SHA-256
of the stage's config blocks (``config_hash``: the JSON the stage read, keys sorted; the
same hash for the same blocks, whatever else the config holds), the stage's name, and the
versions of Python, numpy, scipy, mujoco, casadi, cvxpy, clarabel, highspy, daqp and
threadpoolctl.
``arithmetic`` (:func:`arithmetic`) names the machine's arithmetic, so that two runs'
differences can be attributed: the CPU model (``/proc/cpuinfo`` "model name", else
``platform.processor()``) and architecture, numpy's SIMD extensions (the compiled-in
``baseline``, and which of the run-time ``dispatch`` targets this CPU has: ``found``,
``not_found``; the data of ``numpy.show_runtime``) and every BLAS library loaded by numpy and
scipy as threadpoolctl reports it (library, version, the kernel ``architecture`` OpenBLAS
picked for this CPU, threading layer, threads). The stages' decisions and results do not
depend on these (docs/conventions.md, "Decisions and tolerances"); the record says which
arithmetic made the numbers.
``timing``: the stage's wall-clock fields (:data:`TIMING_KEYS`), moved there from the top
level. Everything outside ``run`` is byte-identical between two runs of the same config and
seed (tests/test_determinism.py); ``rich_ocp.core.io.strip_run`` removes the key for such
comparisons.

Figure CSVs (stages of the ``figure`` group) start with one comment line,
``# rich_ocp provenance: {...}`` (the same record, one line of JSON); read them with
``pandas.read_csv(path, comment="#")``.

``rich-ocp --version`` prints the record without a stage.
"""

from __future__ import annotations

import functools
import hashlib
import json
import subprocess
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = ["TIMING_KEYS", "LIBRARIES", "package_version", "git_state", "uv_lock_hash", "config_hash",
           "library_versions", "arithmetic", "record", "finalize_json", "csv_header"]

TIMING_KEYS = frozenset({
    "timing_s", "wall_time_s", "cpu_time_s", "real_time_factor", "real_time_factor_cpu", "control_us_median",
    "control_us_p95", "nlpsol_build_time_s", "transcribe_time_s", "build_time_s", "compile_time_s",
    "ipopt_timing", "solver_timing", "time_split_us",
})
"""Top-level keys of a stage's JSON moved under ``run.timing`` (wall-clock measurements; the
OCP summary's ``solve_time_s`` stays at the top level, where docs/data.md documents it)."""

LIBRARIES = ("numpy", "scipy", "mujoco", "casadi", "cvxpy", "clarabel", "highspy", "daqp", "threadpoolctl")
ROOT = Path(__file__).resolve().parents[2]


def package_version() -> str:
    try:
        return metadata.version("rich-ocp")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        return "unknown"


@functools.lru_cache(maxsize=1)
def git_state() -> dict[str, Any]:
    """``{"commit": <sha or "unknown">, "dirty": bool | None}`` of the checkout holding the
    package (``dirty``: tracked or untracked changes outside ``results/``)."""
    def git(*args: str) -> str | None:
        try:
            r = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=20)
        except (OSError, subprocess.SubprocessError):
            return None
        return r.stdout if r.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    if commit is None:
        return {"commit": "unknown", "dirty": None}
    status = git("status", "--porcelain", "--", ".", ":(exclude)results")
    return {"commit": commit.strip(), "dirty": bool(status.strip()) if status is not None else None}


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def uv_lock_hash() -> str:
    p = ROOT / "uv.lock"
    return _sha256_file(p) if p.is_file() else "unknown"


def config_hash(blocks: Mapping[str, Any]) -> str:
    """SHA-256 of the config blocks as sorted JSON (paths as strings)."""
    from rich_ocp.core.io import to_jsonable

    text = json.dumps(to_jsonable(dict(blocks)), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


@functools.lru_cache(maxsize=1)
def library_versions() -> dict[str, str]:
    import platform

    out = {"python": platform.python_version()}
    for name in LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def cpu_model() -> str:
    """The CPU model: ``/proc/cpuinfo``'s first "model name" (Linux), else ``platform.processor()``."""
    import platform

    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                key, sep, value = line.partition(":")
                if sep and key.strip() == "model name":
                    return value.strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def numpy_simd() -> dict[str, list[str]]:
    """numpy's SIMD extensions: ``baseline`` (compiled in), ``found`` / ``not_found`` (the
    run-time dispatch targets this CPU has / lacks), as ``numpy.show_runtime`` reports them."""
    try:
        from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__
    except ImportError:  # pragma: no cover - numpy < 2
        from numpy.core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__
    return {"baseline": list(__cpu_baseline__),
            "found": [f for f in __cpu_dispatch__ if __cpu_features__.get(f)],
            "not_found": [f for f in __cpu_dispatch__ if not __cpu_features__.get(f)]}


def blas_libraries() -> list[dict[str, Any]]:
    """The BLAS libraries of numpy and scipy as threadpoolctl reports them (scipy.linalg is
    imported first so that its own copy is loaded and listed)."""
    import numpy  # noqa: F401
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_info

    keys = ("internal_api", "prefix", "version", "architecture", "threading_layer", "num_threads")
    out = []
    for info in threadpool_info():
        if info.get("user_api") != "blas":
            continue
        out.append({k: info.get(k) for k in keys} | {"file": Path(info.get("filepath", "")).name})
    return sorted(out, key=lambda d: d["file"])


@functools.lru_cache(maxsize=1)
def arithmetic() -> dict[str, Any]:
    """CPU model, numpy's SIMD targets and the BLAS kernels (module docstring); computed once."""
    import platform

    return {"cpu": cpu_model(), "machine": platform.machine(), "numpy_simd": numpy_simd(),
            "blas": blas_libraries()}


def record(stage: str | None = None, blocks: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The provenance record (see the module docstring)."""
    rec: dict[str, Any] = {"package": "rich_ocp", "version": package_version(), **git_state(),
                           "uv_lock_sha256": uv_lock_hash(), "libraries": library_versions(),
                           "arithmetic": arithmetic()}
    if stage is not None:
        rec["stage"] = stage
    if blocks is not None:
        rec["config_hash"] = config_hash(blocks)
    return rec


def finalize_json(data: Any, prov: Mapping[str, Any]) -> Any:
    """A stage's JSON object with its timing keys moved under ``run.timing`` and ``prov`` as
    ``run.provenance`` (non-objects are returned unchanged)."""
    if not isinstance(data, dict):
        return data
    out = {k: v for k, v in data.items() if k not in TIMING_KEYS and k != "run"}
    timing = dict(data.get("run", {}).get("timing", {})) if isinstance(data.get("run"), dict) else {}
    timing.update({k: data[k] for k in data if k in TIMING_KEYS})
    out["run"] = {"provenance": dict(prov), "timing": timing}
    return out


def csv_header(prov: Mapping[str, Any]) -> str:
    """The comment line figure CSVs start with."""
    return "# rich_ocp provenance: " + json.dumps(dict(prov), sort_keys=True, separators=(",", ":")) + "\n"
