"""Faults (DEVELOPERS.md's quality bar; docs/design.md, "Stage outputs"): a stage killed
outright (SIGKILL) while it writes leaves no output that could be taken for a finished one,
and its rerun completes; malformed inputs each get a one-line error, a non-zero exit and no
result files."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from rich_ocp.cli import main
from tests.conftest import QUICK
from tests.test_paths import ENTITY_BOMB_SVG

CFG = ["--config", str(QUICK[0]), "--config", str(QUICK[1])]


def _cli(*args: str, timeout: float = 600) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "rich_ocp.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_sigkill_mid_write_leaves_no_output_and_the_rerun_completes(quick_reg_file, tmp_path):
    """Kill `rich-ocp simulate` once its first output file exists in its temporary directory
    (the CSV is being written; the summary is not yet), then rerun: the output directory
    holds only what a finished earlier run published, never a file of the killed run; the
    killed run's temporary directory is removed by the rerun, which completes."""
    out = tmp_path / "sim"
    args = ["simulate", "--path", "logo", "--mode", "object", "--registration", str(quick_reg_file), *CFG,
            "--out", str(out)]
    # an earlier, finished run of the other variant
    p = _cli(*args, "--variant", "norich")
    assert p.wait(timeout=600) == 0, p.stderr.read()
    before = {f.name: f.stat().st_mtime_ns for f in out.iterdir()}
    assert "object_norich.csv" in before and "object_rich.csv" not in before

    p = _cli(*args, "--variant", "rich")
    deadline = time.time() + 300
    killed_with = None
    while time.time() < deadline and p.poll() is None:
        temps = [d for d in tmp_path.glob(".sim.tmp-*") if d.is_dir()]
        files = [f for d in temps for f in d.iterdir()]
        if files:
            os.kill(p.pid, signal.SIGKILL)
            killed_with = sorted(f.name for f in files)
            break
        time.sleep(0.002)
    assert p.wait(timeout=60) == -signal.SIGKILL, "the stage ended before it could be killed mid-write"
    assert killed_with, killed_with
    after = {f.name: f.stat().st_mtime_ns for f in out.iterdir()}
    assert after == before, (before, after)            # nothing of the killed run was published
    assert [d for d in tmp_path.glob(".sim.tmp-*")]     # its temporary directory is left behind ...

    p = _cli(*args, "--variant", "rich")
    assert p.wait(timeout=600) == 0, p.stderr.read()
    assert not [d for d in tmp_path.glob(".sim.tmp-*")]  # ... and removed by the rerun
    names = {f.name for f in out.iterdir()}
    assert {"object_rich.csv", "object_rich_summary.json", "object_norich.csv"} <= names
    import pandas as pd

    df = pd.read_csv(out / "object_rich.csv")
    plan = pd.read_csv(out / "plan.csv")
    assert len(df) == len(plan) and df["t"].iloc[-1] == pytest.approx(plan["t"].iloc[-1])


# --------------------------------------------------------------------------------------
# Malformed inputs: one line, exit 2, no result files
# --------------------------------------------------------------------------------------
TRUNCATED_SVG = '<svg xmlns="http://www.w3.org/2000/svg" width="10" height="10"><path d="M 1 1 L 8 8'
NO_STROKES_SVG = ('<svg xmlns="http://www.w3.org/2000/svg" width="10" height="10">'
                  '<rect x="0" y="0" width="0" height="0"/><text x="1" y="5">hi</text></svg>')


def _polyline_svg(n: int) -> str:
    """One polyline of `n` segments between random points of a 10 x 10 square."""
    import numpy as np

    p = np.random.default_rng(0).uniform(0.0, 10.0, (n + 1, 2))
    pts = " ".join(f"{x:.4f},{y:.4f}" for x, y in p)
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="10" height="10">'
            f'<polyline fill="none" stroke="#000" points="{pts}"/></svg>')


CASES = {
    "truncated_svg": ("{name: art, kind: svg, file: art.svg}", TRUNCATED_SVG, ["'art'", "art.svg"]),
    "entity_expansion_svg": ("{name: art, kind: svg, file: art.svg}", ENTITY_BOMB_SVG, ["'art'", "art.svg"]),
    # writing.max_duration_s (600 s): ~870 s of writing at the quick limits (3,000 segments of
    # ~5 mm, most of them rest to rest)
    "too_long_polyline": ("{name: art, kind: svg, file: art.svg, width_mm: 10}", _polyline_svg(3000),
                          ["'art'", "at least", "writing.max_duration_s = 600 s"]),
    "too_long_fit_polyline": ("{name: art, kind: svg, file: art.svg, width_mm: 10, fit: true}",
                              _polyline_svg(3000), ["'art'", "at least", "writing.max_duration_s = 600 s"]),
    "too_long_duration": ("{name: art, kind: triangle, duration_s: 700}", None,
                          ["'art'", "duration_s 700 s", "writing.max_duration_s = 600 s"]),
    "svg_without_strokes": ("{name: art, kind: svg, file: art.svg}", NO_STROKES_SVG, ["'art'", "no"]),
    "non_ascii_text": ("{name: art, kind: text, text: 'grüß'}", None, ["'art'", "printable ASCII", "ü"]),
    "missing_font": ("{name: art, kind: text, text: hi, font: nosuchfont}", None,
                     ["'art'", "unknown font 'nosuchfont'", "futural"]),
    "negative_size": ("{name: art, kind: triangle, side_mm: -5}", None, ["side_mm", "-5", "(0, 1000]"]),
    "name_with_slash": ("{name: a/b, kind: triangle}", None, ["'a/b'", "invalid name"]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_malformed_input_is_one_line_and_writes_nothing(case, quick_reg_file, tmp_path, capsys):
    entry, svg, words = CASES[case]
    if svg is not None:
        (tmp_path / "art.svg").write_text(svg)
        entry = entry.replace("file: art.svg", f"file: {tmp_path / 'art.svg'}")
    cfg_file = tmp_path / "paths.yaml"
    cfg_file.write_text(f"paths:\n  - {entry}\n")
    out = tmp_path / "out"
    rc = main(["simulate", "--path", "art" if "a/b" not in entry else "a/b", "--registration", str(quick_reg_file),
               *CFG, "--config", str(cfg_file), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, (rc, err)
    errors = [line for line in err if line.startswith("error:")]
    assert len(errors) == 1, err
    for w in words:
        assert w in errors[0], (w, errors[0])
    assert not out.exists() or not any(out.iterdir())
    assert not list(tmp_path.glob(".out.tmp-*"))


def test_malformed_input_exit_status_through_the_shell(quick_reg_file, tmp_path):
    """The same through a real process: exit status 2, one stderr line."""
    cfg_file = tmp_path / "paths.yaml"
    cfg_file.write_text("paths:\n  - {name: art, kind: text, text: hi, font: nosuchfont}\n")
    p = _cli("simulate", "--path", "art", "--registration", str(quick_reg_file), *CFG, "--config", str(cfg_file),
             "--out", str(tmp_path / "out"), "-q")
    out, err = p.communicate(timeout=300)
    assert p.returncode == 2, err
    lines = [x for x in err.strip().splitlines() if x]
    assert len(lines) == 1 and lines[0].startswith("error:") and "nosuchfont" in lines[0], err
