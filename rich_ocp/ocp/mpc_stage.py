"""``rich-ocp mpc``: the receding-horizon re-planning of :mod:`rich_ocp.ocp.mpc` in MuJoCo hand
mode (I/O at the edge of the package; with :mod:`rich_ocp.ocp.stage` the only modules of
:mod:`rich_ocp.ocp` that use the simulation package).

Outputs (docs/data.md, "results/mpc/<path>/"): ``log.csv`` (one row per control step: the
replay's columns and ``plan_solve``, the solve whose plan is applied), ``solves.csv`` (one row
per solve: simulated time, wall time, iterations, status, used / late / failed, the plan's
margin) and ``summary.json`` (tracking, contacts, torque effort against the hand-mode LP's,
solve-time statistics against the period).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from rich_ocp.ocp.mpc import MPC, SolveRecord, cold_z_guess
from rich_ocp.ocp.problem import NQ, Problem

log = logging.getLogger(__name__)

__all__ = ["run_mpc", "run"]


def run_mpc(pb: Problem, cfg, *, compile: bool = True, max_solves: int | None = None, progress=None,
            plant=None, t_end: float | None = None, fork_at: float | None = None) -> dict:
    """The MPC run in hand mode (see the module docstring). Returns ``summary`` (JSON-able),
    ``rows`` (the per-step log as a DataFrame, the replay's columns plus ``plan_solve``) and
    ``solves`` (a DataFrame of :class:`SolveRecord`). ``max_solves`` stops re-planning after
    that many solves in the loop (the last plan then runs to its end, held past it). ``plant``
    (a :class:`rich_ocp.sim.plant.Plant`) makes the simulated hand and pen differ from the
    problem ``pb`` the windows are solved on. ``t_end`` ends the run at that plan time (the
    windows still see the path beyond it; the disturbance pulses' trials).

    ``fork_at`` (plan time): run once up to that time, then return ``{"prefix": LoopResult,
    "trial": trial}`` instead of a run, where ``trial(plant)`` runs the rest from the state
    reached there (MuJoCo's data, the law's internal state, the reference table, the plans
    pending and the warm start: as the unforked run would have them) on ``plant`` (e.g. a
    pulse that starts at or after ``fork_at``) and returns ``(status, reason, rows)`` with
    the rows of the whole run. Trials share the prefix and the compiled window: the pulse
    search's trials at the cost of their suffix."""
    import pandas as pd

    from rich_ocp.ocp import margin
    from rich_ocp.ocp.dense import dense_trajectory
    from rich_ocp.sim import loop, replay as RP
    from rich_ocp.sim.schema import to_frame

    mc, s = cfg.ocp.mpc, cfg.sim
    dt = 1.0 / s.control_hz
    period = 1.0 / float(mc.rate_hz)
    n_per = int(round(period / dt))
    if abs(n_per * dt - period) > 1e-9:
        from rich_ocp.ocp.problem import OCPError

        raise OCPError(f"ocp.mpc.rate_hz = {mc.rate_hz:g}: its period must be a whole number of control periods "
                       f"(sim.control_hz = {s.control_hz:g})")
    t_build = time.perf_counter()
    M = MPC.build(pb, compile=compile)
    build_s = time.perf_counter() - t_build
    win = M.win
    zg = cold_z_guess(pb)
    T = float(pb.plan.duration) if t_end is None else min(float(pb.plan.duration), float(t_end))
    n_plan = int(np.floor(T / dt + 1e-9)) + 1
    t_grid = np.arange(n_plan) * dt

    # ---- the first window from the rest start (before the run: not against the deadline)
    out0, rec0 = M.solve(0.0, win.state_of(pb.q_start, np.zeros(NQ)), zg)
    if not out0["ok"]:
        from rich_ocp.core.errors import StageFailure

        raise StageFailure(f"mpc: the first window failed ({rec0.status} after {rec0.iterations} iterations)")
    M.accept(out0)
    first = {"wall_s": rec0.wall_s, "iterations": rec0.iterations, "status": rec0.status}

    def dense_rows(out, t_from):
        """The plan of ``out`` at the control times from ``t_from`` to its window's end."""
        t0w = out["t0"]
        t_end = t0w + win.N * win.h
        sel = np.flatnonzero((t_grid >= t_from - 1e-9) & (t_grid <= t_end + 1e-9))
        if not len(sel):
            return sel, None
        if win.t0 != t0w:               # the solve left the window there (set_start: ~8 ms)
            win.set_start(t0w)
        tr = dense_trajectory(win, out["sol"], t=t_grid[sel])
        return sel, tr

    # ---- the replay's scene, law and reference (the first window's plan, held past its end)
    sel, tr0 = dense_rows(out0, 0.0)
    q_plan = np.repeat(tr0.q[-1:], n_plan, axis=0)
    dq_plan = np.zeros((n_plan, NQ))
    tau_plan = np.repeat(tr0.tau[-1:], n_plan, axis=0)
    f_plan = np.repeat(tr0.f[-1:], n_plan, axis=0)
    q_plan[sel], dq_plan[sel], tau_plan[sel], f_plan[sel] = tr0.q, tr0.dq, tr0.tau, tr0.f
    traj = RP.Trajectory(t_grid, q_plan, dq_plan, tau_plan, f_plan)
    pr = RP.prepare(traj, pb.desc, pb.reg, pb.plan, cfg, **RP.law_options(cfg), plant=plant)
    sc, act, n_settle = pr.scene, pr.act, pr.n_settle
    plan_solve = np.full(n_settle + n_plan, -1, int)
    plan_solve[n_settle:] = 0
    ses = loop.Session(sc, pr.data, act, pr.monitors, n_sub=pr.n_sub, lp="simplex", frames_hz=0.0,
                       control_hz=s.control_hz)
    stepper = ses.stepper
    M.records.append(rec0)
    rec0.used = True
    _fill_margin(rec0, pb, tr0, margin)
    pending: list = []          # (row to install from, rows, trajectory, record)

    def ref_table():
        """The reference table the stepper reads (the native stepper's own copy)."""
        return stepper.ref if stepper.native else stepper.act.ref

    qadr, dadr = sc.qadr, sc.dadr
    state = {"solves": 0, "late": 0, "failed": 0}

    def install(k_from, sel_, tr_, rec):
        rows = sel_[sel_ >= k_from]
        j = rows - sel_[0]
        base = n_settle
        R, F = ref_table(), RP.REF
        R[base + rows, F["q_ref"]], R[base + rows, F["dq_ref"]] = tr_.q[j], tr_.dq[j]
        R[base + rows, F["tau_ff"]], R[base + rows, F["f_ref"]] = tr_.tau[j], tr_.f[j]
        last = rows[-1] if len(rows) else k_from - 1
        if last + 1 < n_plan:           # past the window: hold its last sample
            past = slice(base + last + 1, base + n_plan)
            R[past, F["q_ref"]], R[past, F["dq_ref"]] = tr_.q[-1], 0.0
            R[past, F["tau_ff"]], R[past, F["f_ref"]] = tr_.tau[-1], tr_.f[-1]
        plan_solve[base + k_from:] = rec.index

    def hook(k, data, _state):
        if k < 0:
            return
        while pending and pending[0][0] <= k:
            k_from, sel_, tr_, rec = pending.pop(0)
            install(k_from, sel_, tr_, rec)
        if k % n_per or k >= n_plan - 1 or (max_solves is not None and state["solves"] >= max_solves):
            return
        t_k = k * dt
        q = np.asarray(data.qpos[qadr], float)
        dq = np.asarray(data.qvel[dadr], float)
        x0 = win.state_of(q, dq)
        nq = win.nx // 2
        pred = win.state_of(RP.REF.get(ref_table()[n_settle + k], "q_ref"), np.zeros(NQ))[:nq]
        out, rec = M.solve(t_k, x0, zg)
        state["solves"] += 1
        rec.x0_prediction_error_rad = float(np.abs(pred - x0[:nq]).max())
        rec.late = rec.wall_s > period
        M.records.append(rec)
        use = out["ok"] and not (rec.late and mc.deadline == "enforce")
        state["late"] += rec.late
        state["failed"] += rec.failed
        if rec.late or rec.failed:
            log.info("mpc solve %d at t = %.3f s: %s%s (%s, %d iterations%s, %.1f ms)", rec.index, t_k,
                     "late" if rec.late else "", " failed" if rec.failed else "", rec.status, rec.iterations,
                     ", adaptive fallback" if rec.fallback else "", rec.wall_s * 1e3)
        if use:
            M.accept(out)
            t_d = time.perf_counter()
            sel_, tr_ = dense_rows(out, t_k + period)
            rec.dense_wall_s = time.perf_counter() - t_d
            rec.used = True
            if tr_ is not None:
                _fill_margin(rec, pb, tr_, margin)
                pending.append((k + n_per, sel_, tr_, rec))

    act.hook, act.hook_every = hook, 1
    if plant is not None:
        plant.attach(act, sc, dt)
    if fork_at is not None:
        return _forks(ses, act, sc, pr, M, hook, ref_table, pending, plan_solve, state, n_settle, n_plan, dt,
                      float(fork_at))
    t_run = time.perf_counter()
    res, lg = ses.run(progress=progress)
    run_wall = time.perf_counter() - t_run
    wl = lg[n_settle:res.n_rows]
    df = to_frame(wl, "replay")
    df["plan_solve"] = plan_solve[n_settle:n_settle + len(df)]
    solves = pd.DataFrame([r.__dict__ for r in M.records])
    summary = _summary(df, solves, res, pb, cfg, period, n_plan, build_s, first, run_wall, M)
    return {"summary": summary, "rows": df, "solves": solves}


def _forks(ses, act, sc, pr, M, hook, ref_table, pending, plan_solve, state, n_settle, n_plan, dt, fork_at):
    """The prefix up to ``fork_at`` and the trial function of :func:`run_mpc`'s ``fork_at``."""
    import mujoco

    from rich_ocp.sim import loop
    from rich_ocp.sim.schema import to_frame

    stepper, data, log = ses.stepper, ses.data, ses.log
    k_fork = min(max(int(round(fork_at / dt)), 0), n_plan - 1)
    n_pre = n_settle + k_fork
    base_hook = act.hook
    pre = loop.run(stepper, data, log[:n_pre], k0=act.k0, n_steps=n_pre, monitors=ses.monitors,
                   check_every=ses.check_every, hook=base_hook, hook_every=1)
    snap = {"data": mujoco.MjData(sc.model), "state": np.array(stepper.state, float).copy(),
            "ref": np.array(ref_table(), float).copy(), "pending": list(pending), "plan_solve": plan_solve.copy(),
            "counts": dict(state), "last": M.last, "records": list(M.records),
            "monitors": [getattr(m, "run", None) for m in ses.monitors], "log": log[:n_pre].copy()}
    mujoco.mj_copyData(snap["data"], sc.model, data)

    def trial(plant=None):
        if pre.status != "ok":
            return pre.status, pre.reason, to_frame(snap["log"][n_settle:], "replay")
        mujoco.mj_copyData(data, sc.model, snap["data"])
        stepper.reset(snap["ref"], snap["state"], int(act.k0))
        pending[:] = list(snap["pending"])
        plan_solve[:] = snap["plan_solve"]
        state.update(snap["counts"])
        M.last, M.records[:] = snap["last"], list(snap["records"])
        for m, r in zip(ses.monitors, snap["monitors"]):
            if r is not None:
                m.run = r
        act.hook, act.hook_every = base_hook, 1
        if plant is not None:
            plant.attach(act, sc, dt)
        n_rest = n_settle + n_plan - n_pre
        res = loop.run(stepper, data, log[n_pre:n_pre + n_rest], k0=k_fork, n_steps=n_rest, monitors=ses.monitors,
                       check_every=ses.check_every, hook=act.hook, hook_every=1)
        full = np.concatenate([snap["log"], log[n_pre:n_pre + res.n_rows]])
        df = to_frame(full[n_settle:], "replay")
        df["plan_solve"] = plan_solve[n_settle:n_settle + len(df)]
        return res.status, res.reason, df

    return {"prefix": pre, "trial": trial, "k_fork": k_fork}


def _fill_margin(rec: SolveRecord, pb, tr, margin) -> None:
    mm = margin.measure(pb, tr)
    rec.plan_margin_N = mm["min_friction_margin_design_mu_N"]
    rec.plan_min_normal_N = mm["min_normal_force_N"]


def _summary(df, solves, res, pb, cfg, period, n_plan, build_s, first, run_wall, M) -> dict:
    mc = cfg.ocp.mpc
    tip = df[["tip_x", "tip_y", "tip_z"]].to_numpy()
    des = df[["tip_des_x", "tip_des_y", "tip_des_z"]].to_numpy()
    e = np.linalg.norm(tip - des, axis=1) * 1e3
    dn = df["pen_down"].to_numpy(bool)
    tau = df[[f"tau{i}" for i in range(12)]].to_numpy()
    dt = 1.0 / cfg.sim.control_hz
    loop_s = solves.iloc[1:] if len(solves) > 1 else solves.iloc[0:0]
    wt = loop_s["wall_s"].to_numpy(float)
    ct = loop_s["cpu_s"].to_numpy(float)
    # the loop's own work per period: the window moved and its warm start (prep), the solve,
    # the plan sampled at the control rate (dense)
    lt = (loop_s["prep_wall_s"] + loop_s["wall_s"] + loop_s["dense_wall_s"]).to_numpy(float)

    def stat(f, a=wt):
        return float(f(a)) if len(a) else float("nan")

    p95 = stat(lambda a: np.percentile(a, 95))
    cpu_p95 = stat(lambda a: np.percentile(a, 95), ct)
    loop_p95 = stat(lambda a: np.percentile(a, 95), lt)
    return {
        "status": res.status, "failure_reason": res.reason, "held": bool(res.status == "ok"),
        "completed": bool(res.status == "ok" and len(df) == n_plan), "steps": int(len(df)),
        "steps_planned": int(n_plan), "control_dt_s": dt,
        "rms_tip_error_mm": float(np.sqrt(np.mean(e[dn] ** 2))) if dn.any() else float("nan"),
        "max_tip_error_mm": float(e[dn].max()) if dn.any() else float("nan"),
        "rms_tip_error_all_mm": float(np.sqrt(np.mean(e ** 2))) if len(e) else float("nan"),
        "min_fingertips_in_contact": int(df["n_contacts"].min()) if len(df) else 0,
        "torque_effort_Nm2s": float((tau ** 2).sum() * dt),
        "torque_clipped_steps": int(np.sum(df["clipped"].to_numpy() > 0.5)) if "clipped" in df else 0,
        "settings": {k: getattr(mc, k) for k in mc.__dataclass_fields__},
        "period_s": period, "window_h_s": M.win.h, "shift_stages": M.shift,
        "solver": mc.solver, "n_variables": int(M.nlp.nw), "n_constraints": int(M.nlp.ngt),
        "compiled": bool(M.nlp.compiled),
        "first_solve": first,
        "solves": {
            "count": int(len(loop_s)), "used": int(loop_s["used"].sum()) if len(loop_s) else 0,
            "late": int(loop_s["late"].sum()) if len(loop_s) else 0,
            "failed": int(loop_s["failed"].sum()) if len(loop_s) else 0,
            "warm": int(loop_s["warm"].sum()) if len(loop_s) else 0,
            "fallback": int(loop_s["fallback"].sum()) if len(loop_s) else 0,
            "iterations_mean": float(loop_s["iterations"].mean()) if len(loop_s) else float("nan"),
            "iterations_max": int(loop_s["iterations"].max()) if len(loop_s) else 0,
            "statuses": {str(k): int(v) for k, v in loop_s["status"].value_counts().sort_index().items()},
            "min_plan_margin_N": float(solves["plan_margin_N"].min()),
        },
        "wall": {   # wall-clock: machine-dependent, kept apart from the simulated quantities above
            "solve_mean_s": stat(np.mean), "solve_p50_s": stat(np.median), "solve_p95_s": p95,
            "solve_max_s": stat(np.max), "p95_over_period": p95 / period if len(wt) else float("nan"),
            "mean_over_period": stat(np.mean) / period if len(wt) else float("nan"),
            "max_over_period": stat(np.max) / period if len(wt) else float("nan"),
            "real_time": bool(len(wt) and p95 <= period), "build_s": build_s, "run_s": run_wall,
            # the solver thread's CPU time: what the solve cost without the time other processes
            # held the cores (wall above CPU: the host, not the solver)
            "cpu_mean_s": stat(np.mean, ct), "cpu_p95_s": cpu_p95,
            "cpu_p95_over_period": cpu_p95 / period if len(ct) else float("nan"),
            # the whole per-period work of the loop (prep + solve + dense), its p95 against the period
            "loop_mean_s": stat(np.mean, lt), "loop_p95_s": loop_p95,
            "loop_p95_over_period": loop_p95 / period if len(lt) else float("nan"),
        },
    }


def run(cfg, out_dir: Path, *, path: str, registration: Path, grasp: Path | None = None,
        sim_dir: Path | None = None, base_dir: Path = Path("."), max_solves: int | None = None) -> dict:
    """``rich-ocp mpc``: see the module docstring. With ``sim_dir`` the hand-mode RICH LP's run
    (``hand_rich.csv``) gives the effort ratio."""
    import pandas as pd

    from rich_ocp.core.errors import UserError
    from rich_ocp.core.io import write_json
    from rich_ocp.ocp import compare, problem
    from rich_ocp.ocp.stage import SimAdapter

    t0 = time.perf_counter()
    desc, reg, contacts, q_grasp, source, plan = SimAdapter.load(cfg, registration, grasp, path, base_dir)
    pb = problem.build_problem(cfg, reg, plan, contacts, q_grasp, desc=desc)
    out = run_mpc(pb, cfg, max_solves=max_solves)
    summary = {"path": path, "contacts_source": source, **out["summary"]}
    if sim_dir is not None:
        csv = Path(sim_dir) / "hand_rich.csv"
        if not csv.exists():
            raise UserError(f"--sim {sim_dir}: {csv} does not exist (run rich-ocp simulate --mode hand first)")
        row = compare.lp_row(pd.read_csv(csv), {}, "lp_rich", "hand", pb.mu)
        e_lp = float(row["torque_effort_Nm2s"])
        summary["lp_hand"] = {"csv": str(csv), "torque_effort_Nm2s": e_lp,
                              "effort_ratio": summary["torque_effort_Nm2s"] / e_lp if e_lp > 0 else float("nan")}
    log.info("mpc %s: %s, RMS tip error %.3f mm (max %.3f), min fingertips %d, effort %.4g N^2 m^2 s; %d solves "
             "(%d late, %d failed), p95 solve %.1f ms = %.2f x the period", path, summary["status"],
             summary["rms_tip_error_mm"], summary["max_tip_error_mm"], summary["min_fingertips_in_contact"],
             summary["torque_effort_Nm2s"], summary["solves"]["count"], summary["solves"]["late"],
             summary["solves"]["failed"], summary["wall"]["solve_p95_s"] * 1e3, summary["wall"]["p95_over_period"])
    out["rows"].to_csv(out_dir / "log.csv", index=False, float_format="%.9g")
    out["solves"].to_csv(out_dir / "solves.csv", index=False, float_format="%.9g")
    summary["wall"]["stage_s"] = time.perf_counter() - t0
    write_json(out_dir / "summary.json", summary)
    return summary
