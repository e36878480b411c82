"""The hypothesis under disturbance (the paper's Fig. 2): how hard can the pen be knocked while
it writes before it is lost, with the palm's reaction counted on (RICH) and without?

The paper's argument for a reaction force: "one constant active force and one reaction force
can make equilibrium in spite of external disturbance unless its magnitude is greater than
that of the active force", which two active forces cannot. Here that is measured on the writing
simulation itself (object and hand mode, with and without RICH, the same grasp): while the pen
writes the path (``disturbance.path``), an external force pulse of magnitude ``F`` is applied
to it for ``duration_s`` from plan time ``t_pulse_s`` (at the tip, or the centre of mass:
``disturbance.point``), along a direction of the object frame at the registered pose:

* ``into_palm`` ``+x_o`` and ``off_palm`` ``−x_o`` (towards / away from the palm contact),
* ``lateral_pos`` ``+y_o`` and ``lateral_neg`` ``−y_o``,
* ``into_paper`` ``−n`` and ``off_paper`` ``+n`` (the paper normal).

The run goes on for ``window_s`` after the pulse. The pen *survives* when the run ends ``ok``
(not dropped, no slip, stable; the modes' own failure criteria). For each mode, variant and
direction the largest survivable ``F`` is found by bisection on ``[0, max_N]`` to
``resolution_N`` (``max_pulse_N``; reported as ``max_N`` when even that is survived, flagged
``at_cap``). Per trial the largest tip deviation after the pulse, the recovery time (until the
tip error is back within ``recovery_mm`` for good) and, in hand mode, the largest fingertip
slip are recorded.

Outputs (``results/disturbance/<path>/``): ``table.csv`` (``mode, variant, direction,
max_pulse_N`` and the survivor's response), ``trials.csv`` (every trial) and ``summary.json``;
``fig_disturbance`` draws them (:mod:`rich_ocp.figures.fig_disturbance`).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["DIRECTIONS", "directions", "largest_survived", "pulse_table", "search", "run", "window_plan"]

DIRECTIONS = ("into_palm", "off_palm", "lateral_pos", "lateral_neg", "into_paper", "off_paper")


def directions(reg) -> dict[str, np.ndarray]:
    """Unit world vectors of the named directions at the registered pose."""
    x, y, n = (np.array(v, float) for v in (reg.x_o, reg.y_o, reg.paper_normal))
    n = n / np.linalg.norm(n)
    return {"into_palm": x, "off_palm": -x, "lateral_pos": y, "lateral_neg": -y, "into_paper": -n,
            "off_paper": n}


def window_plan(plan, t_end: float):
    """The plan cut at ``t_end`` (the trials simulate up to there)."""
    n = min(len(plan.t), int(np.floor(t_end / plan.dt + 1e-9)) + 1)
    return dataclasses.replace(plan, t=plan.t[:n], pos=plan.pos[:n], vel=plan.vel[:n], acc=plan.acc[:n],
                               pen_down=plan.pen_down[:n], stroke=plan.stroke[:n], paper_xy=plan.paper_xy[:n],
                               height_mm=plan.height_mm[:n])


def pulse_table(plan, pm, direction: np.ndarray, magnitude: float, t0: float, duration: float,
                point: str) -> np.ndarray:
    """The pulse as a wrench about the pen's COM per plan step (N, 6): ``[F; (p − p_o) × F]`` with
    ``p`` the tip (``point: tip``, the planned pose) or the COM."""
    F = float(magnitude) * np.asarray(direction, float)
    on = (plan.t >= t0 - 1e-12) & (plan.t < t0 + duration - 1e-12)
    W = np.zeros((len(plan.t), 6))
    for k in np.flatnonzero(on):
        M = np.zeros(3)
        if point == "tip":
            R, p_o = pm.pose(plan.pos[k])
            M = np.cross(np.asarray(plan.pos[k]) - p_o, F)
        W[k, :3], W[k, 3:] = F, M
    return W


def _response(log_rows, t_end_pulse: float, recovery_mm: float) -> dict:
    t = log_rows["t"]
    e = np.sqrt(sum((log_rows[f"tip_{a}"] - log_rows[f"tip_des_{a}"]) ** 2 for a in "xyz")) * 1e3
    after = t >= t_end_pulse - 1e-12
    out = {"max_tip_dev_mm": float(np.max(e[after])) if after.any() else float("nan")}
    bad = np.flatnonzero(after & (e > recovery_mm))
    out["recovery_s"] = float(t[bad[-1]] - t_end_pulse + (t[1] - t[0])) if bad.size else 0.0
    slips = [f"slip{i}" for i in (1, 2, 3) if f"slip{i}" in log_rows.dtype.names]
    out["max_slip_mm"] = (float(np.nanmax([np.nanmax(log_rows[c][after]) for c in slips]))
                          if slips and after.any() else float("nan"))
    return out


def largest_survived(ok, hi: float, resolution: float, *, hi_first: bool = False) -> tuple[float, bool]:
    """The largest magnitude in ``[0, hi]`` that ``ok(F)`` survives, by bisection to ``resolution``:
    ``0`` is tried first (not survived: 0), then ``hi`` (survived: ``hi``, the second value True),
    then the bisection. ``hi_first`` tries ``hi`` before ``0`` (a value expected to be survived,
    e.g. another controller's limit: one trial when it is). Returns ``(F, F is hi)``."""
    if hi_first and hi > 0 and ok(hi):
        return hi, True
    if not ok(0.0):
        return 0.0, False
    if not hi_first and ok(hi):
        return hi, True
    lo = 0.0
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return lo, False


def search(ses, mode_ref, plan, pm, direction, dc, *, k0: int | None = None, wrench=None, judge=None,
           monitors=None) -> tuple[float, bool, list[dict]]:
    """Bisection of the largest survivable pulse for one session (mode and variant) and
    direction. Returns ``(max_pulse_N, at_cap, trials)``.

    ``dc`` has ``t_pulse_s``, ``duration_s``, ``point``, ``max_N``, ``resolution_N`` and
    ``recovery_mm``. By default a trial runs ``mode_ref(pulse_table(...))`` from the session's
    first step and survives when the run ends ``ok``; ``k0`` is the first step of the table
    (a session moved on with :meth:`rich_ocp.sim.loop.Session.advance`), ``wrench(F)`` the
    pulse's table (N, 6) instead of :func:`pulse_table`, ``judge(res, rows) -> (ok, extra)``
    another survival criterion (``extra`` goes into the trial's record) and ``monitors`` the
    runs' failure criteria."""
    t0, dur = float(dc.t_pulse_s), float(dc.duration_s)
    trials: list[dict] = []
    start = ses.act.k0 if k0 is None else int(k0)

    def trial(F: float) -> bool:
        W = wrench(F) if wrench is not None else pulse_table(plan, pm, direction, F, t0, dur, dc.point)
        res, rows = ses.run(mode_ref(W), start, monitors=monitors)
        ok, extra = judge(res, rows) if judge is not None else (res.status == "ok", {})
        trials.append({"magnitude_N": F, "status": res.status, "reason": res.reason,
                       **_response(rows[rows["writing"] > 0.5], t0 + dur, float(dc.recovery_mm)), **extra})
        return bool(ok)

    F, cap = largest_survived(trial, float(dc.max_N), float(dc.resolution_N))
    return F, cap, trials


def run(cfg, out_dir: Path, *, registration: Path, grasp: Path | None, base_dir: Path = Path(".")) -> dict:
    """The ``disturbance`` stage: every mode, variant and direction of the config's
    ``disturbance`` block; writes ``table.csv``, ``trials.csv``, ``summary.json``."""
    import pandas as pd

    from rich_ocp.core.io import write_json
    from rich_ocp.core.progress import Progress
    from rich_ocp.sim import hand_mode, object_mode
    from rich_ocp.sim.inputs import load_inputs

    dc = cfg.disturbance
    inputs = load_inputs(cfg, registration, grasp, dc.path, base_dir)
    t_end = float(dc.t_pulse_s + dc.duration_s + dc.window_s)
    plan = window_plan(inputs.plan, t_end)
    if plan.t[-1] < dc.t_pulse_s + dc.duration_s:
        from rich_ocp.core.errors import UserError

        raise UserError(f"disturbance.t_pulse_s = {dc.t_pulse_s} is after the end of path {dc.path!r} "
                        f"({inputs.plan.t[-1]:.2f} s); allowed: a pulse that ends within the path")
    inputs = dataclasses.replace(inputs, plan=plan)
    dirs = directions(inputs.reg)
    rows, trial_rows = [], []
    t_start = time.perf_counter()
    with Progress(len(dc.modes) * 2 * len(dc.directions), f"disturbance {dc.path}") as prog:
        for mode in dc.modes:
            for variant in ("rich", "norich"):
                rich = variant == "rich"
                sim_mode = object_mode if mode == "object" else hand_mode
                ses = sim_mode.session(inputs, cfg, rich=rich)
                base = ses.act.ref.copy()
                n_settle = ses.info["n_settle"]

                def mode_ref(W, base=base, n_settle=n_settle, layout=ses.act.ref_layout):
                    ref = base.copy()
                    layout.view(ref[n_settle:n_settle + len(W)])["f_ext"] = W       # the external wrench
                    return ref

                pm = ses.info["pm"]
                for dname in dc.directions:
                    F, cap, trials = search(ses, mode_ref, plan, pm, dirs[dname], dc)
                    best = max((t for t in trials if t["status"] == "ok"), key=lambda t: t["magnitude_N"],
                               default={})
                    rows.append({"mode": mode, "variant": variant, "direction": dname, "max_pulse_N": F,
                                 "at_cap": bool(cap), "trials": len(trials),
                                 "max_tip_dev_mm": best.get("max_tip_dev_mm", float("nan")),
                                 "recovery_s": best.get("recovery_s", float("nan")),
                                 "max_slip_mm": best.get("max_slip_mm", float("nan"))})
                    for t in trials:
                        trial_rows.append({"mode": mode, "variant": variant, "direction": dname, **t})
                    prog.update(1)
    table = pd.DataFrame(rows)
    table.to_csv(out_dir / "table.csv", index=False, float_format="%.6g")
    pd.DataFrame(trial_rows).to_csv(out_dir / "trials.csv", index=False, float_format="%.6g")
    summary = {
        "path": dc.path, "modes": list(dc.modes), "directions": list(dc.directions),
        "t_pulse_s": dc.t_pulse_s, "duration_s": dc.duration_s, "point": dc.point, "window_s": dc.window_s,
        "max_N": dc.max_N, "resolution_N": dc.resolution_N, "recovery_mm": dc.recovery_mm,
        "direction_vectors": {k: dirs[k].tolist() for k in dc.directions}, "contacts_source": inputs.grasp.source,
        "max_pulse_N": {f"{r['mode']}/{r['variant']}/{r['direction']}": r["max_pulse_N"] for r in rows},
        "trials": len(trial_rows), "wall_time_s": time.perf_counter() - t_start,
    }
    write_json(out_dir / "summary.json", summary)
    log.info("disturbance: %d trials in %.1f s", len(trial_rows), summary["wall_time_s"])
    return summary
