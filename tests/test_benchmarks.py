"""Every benchmark runs: each script in ``benchmarks/`` (and each one the README lists) is run
at its tiny size (``--tiny``: quick sizes, small counts, inputs computed into a temporary
directory) as its own process; it must exit 0 and print its table.

The benchmarks are found by globbing ``benchmarks/*.py`` (files starting with ``_`` are their
shared helpers, not benchmarks), so a new one is run without editing this file; it must
support ``--tiny``. No figure is checked: the benchmarks print speed, not pass/fail.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"

# per benchmark, lines its table must contain (regular expressions, searched line by line);
# a benchmark not listed here must print at least two lines with a number
TABLES: dict[str, tuple[str, ...]] = {
    "grasp_quality": (r"^1\. stage .* QPs$", r"^2\. per QP", r"ratio fast/DAQP = [\d.]+", r"^3\. filter off: "),
    "grasp_quality_solvers": (r"fast path, 1 process .* us$", r"DAQP direct .* us$", r"ratio reference/direct = \d+x"),
    "controller": (r"compiled \(the simulation's\) +[\d.]+ µs", r"cvxpy-DPP reference +[\d.]+ µs",
                   r"^object mode: real-time factor [\d.]+", r"^hand mode: status \w+, real-time factor"),
    "sim_modes": (r"^object: rtf_cpu +[\d.]+", r"^hand  : rtf_cpu +[\d.]+", r"^controller_to_physics [\d.]+"),
    "hand_creep": (r"^defaults +status \w+ +sliding mm/s", r"^impratio 1 +status \w+"),
    "hand_grasps": (r"q_g +[\d.]+: \w+ +rms", r"^held \d+ of \d+; \d+ with RMS"),
    "ocp": (r"^ +path +N +h_ms", r"^ +triangle +10 .* ipopt ", r"^check build_cold_s: [\d.]+ s"),
    "paths": (r"^ +n +plan_wall_s +plan_cpu_s +ms/seg_wall", r"^ +200 +[\d.]+ +[\d.]+ +[\d.]+ +[\d.]+ +[\d.]+ +\d+",
              r"^growth ratio .*: [\d.]+ \(linear: ~1\)$"),
    "long_writing": (r"^ +T_s +N +ocp_solve_s +iter", r"^ +[\d.]+ +10 +[\d.]+ +\d+ .* 'hi'$", r"^figure: "),
    "ocp_stage": (r"^compiler +cache +wall_s +stage_s +solve_s", r"^median \S+ empty: wall [\d.]+ s, stage [\d.]+ s",
                  r"^objective: 1 distinct value\(s\) over \d+ runs"),
    "mpc": (r"^window [\d.]+ s, \d+ knots", r"^ +triangle +ipopt +5 ", r"^ +triangle +fatrop +5 ",
            r"^ipopt: 5 solves, mean [\d.]+ ms, p95 [\d.]+ ms, max [\d.]+ ms, p95/period [\d.]+"),
}


def discovered() -> list[str]:
    return sorted(p.stem for p in BENCH.glob("*.py") if not p.name.startswith("_"))


def readme_listed() -> list[str]:
    return sorted(set(re.findall(r"`benchmarks/(\w+)\.py`", (ROOT / "README.md").read_text(encoding="utf-8"))))


def test_the_readme_lists_every_benchmark_and_only_those():
    assert discovered(), "no benchmark found in benchmarks/"
    assert readme_listed() == discovered(), (
        f"README.md lists {readme_listed()}, benchmarks/ holds {discovered()}")


def check_table(name: str, out: str) -> None:
    lines = out.splitlines()
    for pattern in TABLES.get(name, ()):
        assert any(re.search(pattern, ln) for ln in lines), f"{name}: no line matches {pattern!r} in:\n{out}"
    if name not in TABLES:
        numbers = [ln for ln in lines if re.search(r"\d", ln)]
        assert len(numbers) >= 2, f"{name}: printed no table:\n{out}"


def test_check_table_rejects_a_missing_table():
    with pytest.raises(AssertionError):
        check_table("ocp", "inputs: workspace computed in 3.0 s\n")
    with pytest.raises(AssertionError):
        check_table("a_new_benchmark", "done\n")
    check_table("a_new_benchmark", "n   time_s\n1   0.5\n2   0.7\n")


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(set(discovered()) | set(readme_listed())))
def test_benchmark_runs_at_its_tiny_size(name):
    script = BENCH / f"{name}.py"
    assert script.is_file(), f"README.md lists benchmarks/{name}.py, which does not exist"
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, str(script), "--tiny"], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=600)
    wall = time.perf_counter() - t0
    assert p.returncode == 0, (f"benchmarks/{name}.py --tiny exited {p.returncode} after {wall:.0f} s "
                               f"(a benchmark must support --tiny):\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    check_table(name, p.stdout)
    print(f"benchmarks/{name}.py --tiny: {wall:.1f} s")
