"""Path planning at scale: planning time over the number of segments of a long polyline.

For each n of ``--n`` an SVG of one polyline of n segments between random points of a
10 × 10 square (seeded) is written into a temporary directory and planned as the entry
``{kind: svg, width_mm: 10, fit: true}`` with the call ``rich_ocp.sim.inputs.make_plan``
makes: ``rich_ocp.paths.plan`` with the config's ``writing`` block, sampled at the control
period ``1 / sim.control_hz``. A fixed paper frame (normal along world x, x along
``sim.paper_x_hint``) stands in for a registration's: the frame only rotates the samples, so
no stage output is read. ``writing.max_duration_s`` is raised to its largest allowed value
(86400 s) for the benchmark, since the default 600 s refuses polylines of more than about
1,500 such segments; a polyline whose writing would still take longer is reported as
refused. Segments of ~5 mm, most of them between corners (rest to rest), take ~0.4 s of
writing each at the default limits.

Printed per n: the planning time (wall and CPU of this process, the best of ``--repeat``;
the SVG read included, vpype imported beforehand), the time per segment [ms], the writing
duration [s] and the number of samples, and the process's peak resident memory so far.
Then the growth ratio: CPU time per segment at the largest n over that at the smallest
(linear planning: ~1) and the log-log slope of CPU time over n between the two largest n
(linear: 1). The target is ≤ 1 ms of planning per segment. The plan's samples (~0.4 s · n
of writing at dt) are most of the work and of the memory: the peak is ~0.35 kB per sample,
~4 GB at n = 32000, so much larger n needs a large machine. Times are of one process on a
shared machine (the load average is printed).

    uv run python benchmarks/paths.py [--n 500 2000 8000 32000] [--repeat 1] [--json FILE] [--config FILE ...] [--tiny]

``--tiny``: the quick sizes (configs/quick.yaml) and n = 50, 200 (seconds).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import _common  # noqa: E402

WIDTH_MM = 10.0
MAX_DURATION_S = 86400.0  # the largest writing.max_duration_s allowed (configs/schema.json)


def polyline_svg(path: Path, n: int, seed: int = 0) -> Path:
    """An SVG of one polyline of `n` segments between random points of a 10 × 10 square."""
    p = np.random.default_rng(seed).uniform(0.0, 10.0, (n + 1, 2))
    pts = " ".join(f"{x:.4f},{y:.4f}" for x, y in p)
    path.write_text('<svg xmlns="http://www.w3.org/2000/svg" width="10" height="10">'
                    f'<polyline fill="none" stroke="#000" points="{pts}"/></svg>')
    return path


def one(n: int, writing, frame, dt: float, tmp: Path, repeat: int) -> dict:
    """The best of `repeat` plans of the n-segment polyline."""
    from rich_ocp import paths

    svg = polyline_svg(tmp / f"polyline{n}.svg", n)
    spec = paths.parse_path_spec({"name": f"polyline{n}", "kind": "svg", "file": str(svg),
                                  "width_mm": WIDTH_MM, "fit": True})
    wall, cpu, pl = math.inf, math.inf, None
    for _ in range(repeat):
        pl = None  # the previous plan's arrays freed first
        w0, c0 = time.perf_counter(), time.process_time()
        try:
            pl = paths.plan(spec, writing, frame, dt)
        except paths.PathError as exc:
            return {"n": n, "refused": str(exc)}
        wall = min(wall, time.perf_counter() - w0)
        cpu = min(cpu, time.process_time() - c0)
    r = {"n": n, "plan_wall_s": wall, "plan_cpu_s": cpu, "ms_per_segment_wall": 1e3 * wall / n,
         "ms_per_segment_cpu": 1e3 * cpu / n, "writing_duration_s": pl.duration, "samples": len(pl.t),
         "strokes": len(pl.strokes), "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    del pl
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=None,
                    help="segments of the polylines (default: 500 2000 8000 32000; --tiny: 50 200)")
    ap.add_argument("--repeat", type=int, default=1, help="plans per n, the best one counts (default: 1)")
    ap.add_argument("--config", action="append", default=None, help="config file(s) (default: configs/config.yaml)")
    _common.add_arguments(ap, results=False)
    ap.add_argument("--json", type=Path, default=None, help="write the runs to FILE")
    args = ap.parse_args(argv)
    ns = sorted(args.n or ([50, 200] if args.tiny else [500, 2000, 8000, 32000]))
    if any(n < 1 for n in ns) or args.repeat < 1:
        ap.error("--n and --repeat must be positive integers")

    import vpype  # noqa: F401  (imported before the clock starts)

    from rich_ocp import config as C
    from rich_ocp import paths

    files = _common.config_files(args.config, args.tiny)
    cfg = C.load_config(files)
    writing = dataclasses.replace(paths.WritingConfig(**C.to_dict(cfg.writing)), max_duration_s=MAX_DURATION_S)
    frame = paths.PaperFrame.from_normal([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], cfg.sim.paper_x_hint)
    dt = 1.0 / cfg.sim.control_hz
    print(f"polyline of n random segments, {WIDTH_MM:g} mm wide, fit: true; dt = {1e3 * dt:g} ms; "
          f"writing.max_duration_s raised to {MAX_DURATION_S:g} s; config {', '.join(str(f) for f in files)}")
    runs = []
    with tempfile.TemporaryDirectory(prefix="rich_ocp_bench-paths-") as tmp:
        one(3, writing, frame, dt, Path(tmp), 1)  # warm-up: the first SVG read and plan
        print(f"{'n':>7} {'plan_wall_s':>11} {'plan_cpu_s':>10} {'ms/seg_wall':>11} {'ms/seg_cpu':>10} "
              f"{'writing_s':>10} {'samples':>10} {'rss_MB':>7}")
        for n in ns:
            r = one(n, writing, frame, dt, Path(tmp), args.repeat)
            runs.append(r)
            if "refused" in r:
                print(f"{n:>7} refused: {r['refused']}", flush=True)
                continue
            print(f"{n:>7} {r['plan_wall_s']:11.3f} {r['plan_cpu_s']:10.3f} {r['ms_per_segment_wall']:11.3f} "
                  f"{r['ms_per_segment_cpu']:10.3f} {r['writing_duration_s']:10.1f} {r['samples']:>10} "
                  f"{r['peak_rss_mb']:7.0f}", flush=True)
    done = [r for r in runs if "refused" not in r]
    out = {"machine": {"node": platform.node(), "processor": platform.processor(), "cpus": os.cpu_count(),
                       "load_average": os.getloadavg()},
           "config": [str(f) for f in files], "dt_s": dt, "width_mm": WIDTH_MM, "runs": runs}
    if len(done) >= 2:
        lo, hi = done[0], done[-1]
        growth = hi["ms_per_segment_cpu"] / lo["ms_per_segment_cpu"]
        a, b = done[-2], done[-1]
        slope = math.log(b["plan_cpu_s"] / a["plan_cpu_s"]) / math.log(b["n"] / a["n"])
        out.update(growth_ratio=growth, loglog_slope=slope)
        print(f"growth ratio (CPU ms/segment at n = {hi['n']} over n = {lo['n']}): {growth:.2f} (linear: ~1)")
        print(f"log-log slope of CPU time over n, n = {a['n']} to {b['n']}: {slope:.2f} (linear: 1)")
        worst = max(r["ms_per_segment_cpu"] for r in done)
        print(f"most CPU time per segment: {worst:.3f} ms (target <= 1 ms)")
    print(f"load average during the run: {', '.join(f'{x:.1f}' for x in os.getloadavg())} "
          f"(on {os.cpu_count()} CPUs)")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
