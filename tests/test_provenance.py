"""Provenance names the arithmetic (rich_ocp/core/provenance.py): the CPU model, numpy's SIMD
dispatch targets and the BLAS libraries and kernels are in every stage's ``run`` key, so that
two runs' differences can be attributed. Checked against independent readings of the same
facts (``/proc/cpuinfo``, numpy's feature tables, ctypes calls into OpenBLAS)."""

from __future__ import annotations

import ctypes
import json
import platform
import re
from pathlib import Path

import numpy as np

from rich_ocp import cli

from rich_ocp.core import provenance


def test_record_names_cpu_simd_and_blas():
    rec = provenance.record()
    ar = rec["arithmetic"]
    assert set(ar) == {"cpu", "machine", "numpy_simd", "blas"}
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        m = re.search(r"^model name\s*:\s*(.+)$", cpuinfo.read_text(errors="replace"), re.M)
        assert m is not None and ar["cpu"] == m.group(1).strip()
    else:  # pragma: no cover - not Linux
        assert ar["cpu"] == (platform.processor() or "unknown")
    assert ar["machine"] == platform.machine()
    # SIMD: the compiled-in baseline, and the dispatch targets split by what this CPU has
    from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__

    simd = ar["numpy_simd"]
    assert simd["baseline"] == list(__cpu_baseline__)
    assert sorted(simd["found"] + simd["not_found"]) == sorted(__cpu_dispatch__)
    assert all(__cpu_features__[f] for f in simd["found"]) and not any(__cpu_features__[f] for f in simd["not_found"])
    # BLAS: numpy's and scipy's libraries, each with its kernel; OpenBLAS asked directly agrees
    assert ar["blas"], "no BLAS library reported"
    for lib in ar["blas"]:
        assert lib["internal_api"] and lib["version"] and lib["file"] and lib["num_threads"] >= 1
        if lib["internal_api"] == "openblas":
            assert lib["architecture"], lib
    import scipy.linalg  # noqa: F401  (loaded by the record too)
    from threadpoolctl import threadpool_info

    # the record is taken once per process (provenance.arithmetic is cached): a BLAS that another
    # test loads later is not in it, so each OpenBLAS the record names is checked against itself
    checked = 0
    infos = {Path(i["filepath"]).name: i for i in threadpool_info() if i.get("internal_api") == "openblas"}
    for lib in ar["blas"]:
        if lib["internal_api"] != "openblas":
            continue
        info = infos[lib["file"]]
        so = ctypes.CDLL(info["filepath"])
        names = [f"{p}openblas_get_corename{s}" for p in ("", "scipy_") for s in ("", "64_")]
        fn = next((getattr(so, n) for n in names if hasattr(so, n)), None)
        assert fn is not None, f"{info['filepath']}: no openblas_get_corename"
        fn.restype = ctypes.c_char_p
        assert lib["architecture"].lower() == fn().decode().strip().lower()
        checked += 1
    assert checked >= 1


def test_arithmetic_is_computed_once():
    assert provenance.arithmetic() is provenance.arithmetic()
    # numpy arithmetic is not disturbed by the probing
    assert np.dot(np.arange(3.0), np.arange(3.0)) == 5.0


def test_stage_json_carries_the_arithmetic(tmp_path, monkeypatch):
    def probe(args, cfg, out_dir):
        (out_dir / "x.json").write_text(json.dumps({"mu": cfg.friction.mu}))
        return {"files": [str(out_dir / "x.json")]}

    monkeypatch.setitem(cli.STAGES, "fig4", cli.Stage("fig4", "h", ("friction",), probe, "x", "figure",
                                                      cli._workspace_dir_arg))
    assert cli.main(["figure", "fig4", "--out", str(tmp_path / "f"), "-q"]) == 0
    written = json.loads((tmp_path / "f" / "x.json").read_text())
    assert written["mu"] == 1.0
    assert written["run"]["provenance"]["arithmetic"] == json.loads(json.dumps(provenance.arithmetic()))


def test_version_prints_the_arithmetic(capsys):
    import pytest

    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    ar = provenance.arithmetic()
    assert f"cpu {ar['cpu']}" in out
    assert all(f"kernel {b['architecture']} ({b['file']})" in out for b in ar["blas"])
