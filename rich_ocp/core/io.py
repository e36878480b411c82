"""Output helpers: atomic stage outputs and JSON with numpy support."""

from __future__ import annotations

import contextlib
import glob
import json
import math
import os
import shutil
import socket
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["atomic_outputs", "write_json", "read_json", "to_jsonable", "strip_run"]


@contextlib.contextmanager
def atomic_outputs(out_dir: str | Path) -> Iterator[Path]:
    """Stage outputs in a temporary directory beside `out_dir`; publish them on success.

    Usage::

        with atomic_outputs("results/workspace") as tmp:
            write_json(tmp / "registration.json", reg)
            df.to_csv(tmp / "samples.csv")

    On success every entry written into `tmp` is moved into `out_dir` (created if needed),
    replacing an existing entry of the same name; other entries of `out_dir` are left alone.
    On any exception the temporary directory is removed, `out_dir` is unchanged and the
    exception propagates. Moves are renames within one file system (the temp dir is a
    sibling of `out_dir`), so each file appears complete or not at all. A process killed
    outright (SIGKILL) leaves its temporary directory behind, never a file in `out_dir`; the
    next run for the same `out_dir` on the same host removes the temporary directories of
    processes that no longer exist (their names carry host and process id).
    """
    out_dir = Path(out_dir)
    parent = out_dir.parent
    parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temps(parent, out_dir.name)
    tmp = Path(tempfile.mkdtemp(prefix=f"{_temp_prefix(out_dir.name)}{os.getpid()}-", dir=parent))
    try:
        yield tmp
        out_dir.mkdir(parents=True, exist_ok=True)
        for entry in sorted(tmp.iterdir()):
            target = out_dir / entry.name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            os.replace(entry, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _temp_prefix(name: str) -> str:
    host = "".join(c if c.isalnum() else "_" for c in socket.gethostname())[:40] or "host"
    return f".{name}.tmp-{host}-"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _remove_stale_temps(parent: Path, name: str) -> None:
    """Remove ``.<name>.tmp-<host>-<pid>-*`` directories of this host whose process is gone."""
    prefix = _temp_prefix(name)
    for p in parent.glob(f"{glob.escape(prefix)}*"):
        pid_text = p.name[len(prefix):].split("-", 1)[0]
        if p.is_dir() and pid_text.isdigit() and int(pid_text) != os.getpid() and not _pid_alive(int(pid_text)):
            shutil.rmtree(p, ignore_errors=True)


def to_jsonable(obj: Any) -> Any:
    """Convert numpy arrays/scalars, paths, tuples and sets into JSON-ready data."""
    try:
        import numpy as np
    except ImportError:  # pragma: no cover - numpy is a dependency
        np = None
    if np is not None:
        if isinstance(obj, np.ndarray):
            return to_jsonable(obj.tolist())
        if isinstance(obj, np.bool_):
            return bool(obj)
        if isinstance(obj, np.integer):
            return int(obj)
        if isinstance(obj, np.floating):
            return float(obj)
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, (set, frozenset)):
        return sorted(to_jsonable(v) for v in obj)
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, float) and math.isnan(obj):
        return obj
    return obj


def write_json(path: str | Path, data: Any) -> None:
    """Write `data` as JSON: sorted keys, indent 2, floats at full precision (repr)."""
    text = json.dumps(to_jsonable(data), sort_keys=True, indent=2) + "\n"
    Path(path).write_text(text, encoding="utf-8")


def read_json(path: str | Path) -> Any:
    """Read a JSON file."""
    return json.loads(Path(path).read_text(encoding="utf-8"))


def strip_run(data: Any) -> Any:
    """A stage's JSON object without its ``run`` key (provenance and timing,
    rich_ocp/core/provenance.py): what two runs of the same config and seed must agree on."""
    return {k: v for k, v in data.items() if k != "run"} if isinstance(data, dict) else data
