"""``rich-ocp ocp``: the trajectory-optimisation stage (I/O at the edge of the package).

Plan, problem, transcription, initial guess, compiled NLP, solve, verification, the dense
trajectory at the control period, the MuJoCo replay, and the outputs (``docs/data.md``,
results/ocp): ``solution.csv`` (one row per knot), ``trajectory.csv`` (the dense
trajectory), ``replay.csv``, ``comparison.csv`` (with ``--sim``) and ``summary.json``. A
failed solve raises :class:`rich_ocp.core.errors.StageFailure` (exit 3, one line, no outputs).

This is, with :mod:`rich_ocp.ocp.mpc_stage`, the only module of :mod:`rich_ocp.ocp` that uses
the simulation package; it does so
through :class:`SimAdapter` (inputs, plan, grasp) and :func:`replay_hook` (the replay), so
that moving the simulation code is a change here only.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from rich_ocp.core.errors import StageFailure

log = logging.getLogger(__name__)

__all__ = ["SimAdapter", "replay_hook", "run", "solution_columns", "solution_table", "trajectory_table",
           "replay_table"]


# --------------------------------------------------------------------------------------
# The one place that touches the simulation package
# --------------------------------------------------------------------------------------
class SimAdapter:
    """Stage inputs from the simulation package (:func:`rich_ocp.sim.inputs.load_inputs`): hand
    description, registration, the grasp's contacts and posture, the path's plan."""

    @staticmethod
    def load(cfg, registration: Path, grasp: Path | None, path: str, base_dir: Path):
        """``(desc, reg, contacts (3, 3), q (3, 4), contacts_source, plan)``."""
        from rich_ocp.sim.inputs import load_inputs

        inp = load_inputs(cfg, registration, grasp, path, base_dir)
        return inp.desc, inp.reg, inp.grasp.contacts, inp.grasp.q, inp.grasp.source, inp.plan


def replay_hook(traj, pb, cfg) -> dict:
    """THE REPLAY HOOK: replay the dense trajectory ``traj``
    (:class:`rich_ocp.ocp.dense.DenseTrajectory` at the control period from ``t = 0``) of the
    problem ``pb`` in the MuJoCo hand mode. Returns a JSON-able dict with at least
    ``status``, ``held``, ``rms_tip_error_mm``, ``max_tip_error_mm``,
    ``min_fingertips_in_contact``, ``torque_clipped_steps``, and a ``_trace`` entry (``t``,
    ``tip``, ``tip_des``, ``n_touch`` arrays) for ``replay.csv``. Today: the simulation
    package's replay (:func:`rich_ocp.sim.replay.replay`): the dense torques as feedforward, a
    joint PD ``ocp.replay_kp``, ``replay_kd`` towards the dense joints, and with
    ``ocp.replay_law: object_fb`` the object-level feedback and the grip's squeeze,
    :class:`rich_ocp.sim.replay.Grip` from ``ocp.replay_squeeze_N``, ``replay_grip_margin_N``,
    ``replay_slip_margin_N``). The
    ``_rows`` entry (the replay's log, :mod:`rich_ocp.sim.schema` layout ``replay``) feeds the
    comparison's ``ocp_replay`` row."""
    from rich_ocp.sim.replay import Trajectory, law_options, replay

    return replay(Trajectory(traj.t, traj.q, traj.dq, traj.tau, traj.f), pb.desc, pb.reg, pb.plan, cfg,
                  **law_options(cfg))


def replay_prebuild(pb, cfg):
    """Start compiling the replay hook's law in the background (empty compile cache):
    :func:`rich_ocp.sim.replay.prebuild`; None when it is cached."""
    from rich_ocp.sim.replay import law_options, prebuild

    opts = law_options(cfg)
    opts.pop("settle_s")                    # the replay's, not its law's
    return prebuild(pb.desc, pb.reg, cfg, **opts)


MARGIN_KEYS = ("min_friction_margin_N", "min_normal_force_N", "margin_points")
"""The margin keys (rich_ocp/ocp/margin.py): listed in ``settings`` only when the margin rows
exist, so a run without them writes the summary it wrote before they were added."""


def settings(oc) -> dict:
    """``summary.json``'s ``settings``: the ``ocp`` block's keys (without the MPC's sub-block)."""
    on = float(oc.min_friction_margin_N) > 0 or float(oc.min_normal_force_N) > 0
    return {k: getattr(oc, k) for k in oc.__dataclass_fields__ if k != "mpc" and (on or k not in MARGIN_KEYS)}


# --------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------
def solution_columns(joint_names) -> list[str]:
    cols = ["t"] + [f"q_{n}" for n in joint_names] + [f"dq_{n}" for n in joint_names]
    cols += [f"tau_{n}" for n in joint_names]
    cols += [f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"] + [f"c{i}{a}" for i in (1, 2, 3) for a in "xyz"]
    cols += ["xi", "fn_paper", "pen_px", "pen_py", "pen_pz", "pen_qw", "pen_qx", "pen_qy", "pen_qz"]
    cols += [f"tip_des_{a}" for a in "xyz"] + [f"tip_{a}" for a in "xyz"]
    return cols


def solution_table(traj):
    """``solution.csv`` from the dense trajectory sampled at the knots: one row per knot, the
    torques and forces of the interval that starts there (their value at its start; the last
    knot: the last interval's at its end)."""
    import pandas as pd

    n = len(traj)
    arr = np.hstack([traj.t[:, None], traj.q, traj.dq, traj.tau, traj.f, traj.contacts.reshape(n, 9),
                     traj.xi[:, None], traj.fn[:, None], traj.pen_p, traj.pen_quat, traj.tip_des, traj.tip_p])
    return pd.DataFrame(arr, columns=solution_columns(traj.joint_names))


def trajectory_table(traj):
    """``trajectory.csv``: the dense trajectory (``solution.csv``'s columns plus ``ddq_<joint>``,
    the tip's velocity and acceleration, ``pen_down``)."""
    import pandas as pd

    df = solution_table(traj)
    for j, n in enumerate(traj.joint_names):
        df[f"ddq_{n}"] = traj.ddq[:, j]
    for i, a in enumerate("xyz"):
        df[f"tip_v{a}"] = traj.tip_v[:, i]
    for i, a in enumerate("xyz"):
        df[f"tip_a{a}"] = traj.tip_a[:, i]
    df["pen_down"] = traj.pen_down.astype(int)
    return df


REPLAY_EXTRA = ("fm1", "fm2", "fm3", "xi_meas", "tau_ff_norm", "tau_fb_norm", "squeeze_N")
"""``replay.csv``'s columns taken from the replay's log (when given)."""


def replay_table(trace: dict, traj=None, rows=None):
    """``replay.csv`` from a replay's ``_trace``: ``t``, ``tip_des_x..z``, ``tip_x..z``,
    ``n_fingertips``, (with the dense trajectory ``traj`` it replayed) ``pen_down``, and (with
    the replay's log ``rows``) the measured fingertip-force magnitudes ``fm1..3`` [N], the
    palm's measured normal force ``xi_meas`` [N], the feedforward and feedback torque norms
    ``tau_ff_norm``, ``tau_fb_norm`` [N m], the grip's squeeze ``squeeze_N`` [N]."""
    import pandas as pd

    df = pd.DataFrame({"t": trace["t"], **{f"tip_des_{a}": trace["tip_des"][:, i] for i, a in enumerate("xyz")},
                       **{f"tip_{a}": trace["tip"][:, i] for i, a in enumerate("xyz")},
                       "n_fingertips": trace["n_touch"]})
    if traj is not None and len(df):
        k = np.clip(np.searchsorted(traj.t, np.asarray(trace["t"], float) - 1e-9), 0, len(traj.t) - 1)
        df["pen_down"] = traj.pen_down[k].astype(int)
    if rows is not None and len(rows) == len(df):
        for c in REPLAY_EXTRA:
            df[c] = rows[c].to_numpy()
    return df


# --------------------------------------------------------------------------------------
# The stage
# --------------------------------------------------------------------------------------
def run(cfg, out_dir: Path, *, path: str, registration: Path, grasp: Path | None = None,
        sim_dir: Path | None = None, base_dir: Path = Path("."), guess_csv: Path | None = None) -> dict:
    """``rich-ocp ocp``: see the module docstring. With ``ocp.guess: lp_run`` the initial
    guess's forces come from ``guess_csv`` (default ``sim_dir/object_rich.csv``)."""
    from rich_ocp.core.io import write_json
    from rich_ocp.ocp import compare, dense, guess, margin, problem, solver, transcription, verify

    t_start = time.perf_counter()
    desc, reg, contacts, q_grasp, contacts_source, plan = SimAdapter.load(cfg, registration, grasp, path, base_dir)
    oc = cfg.ocp
    pb = problem.build_problem(cfg, reg, plan, contacts, q_grasp, desc=desc)
    t0 = time.perf_counter()
    tr = transcription.make_transcription(pb)
    lp_run, why = None, ""
    if oc.guess == "lp_run":
        if guess_csv is None and sim_dir is not None:
            guess_csv = Path(sim_dir) / "object_rich.csv"
        lp_run, why = guess.load_lp_run(guess_csv)
    Zn, ginfo = guess.z_guess(pb, tr.nodes, lp_run, why)
    if ginfo["source"] == "lp_run":
        ginfo["lp_run_csv"] = str(guess_csv)
    sol0 = tr.guess(Zn)
    t_guess = time.perf_counter() - t0
    log.info("ocp %s: %s (%s %d, degree %d), N = %d, h = %.1f ms; guess from %s in %.1f s", path,
             tr.kind, oc.collocation, tr.d, tr.d, tr.N, tr.h * 1e3, ginfo["source"], t_guess)
    nlp = tr.build(compile=tr.kind == "collocation")
    log.info("ocp %s: NLP %d variables, %d constraints; built in %.1f s, compiled/loaded in %.1f s (%s)", path,
             nlp.nw, nlp.ngt, nlp.build_time_s, nlp.compile_time_s, "compiled" if nlp.compiled else "interpreted")
    # the replay's law compiles (empty cache) beside the solve, in a child process (~1.5 s of
    # gcc, shorter than the solve: joining it afterwards costs nothing)
    pre = replay_prebuild(pb, cfg) if oc.replay else None
    try:
        res = solver.solve(tr, nlp, sol0)
    finally:
        if pre is not None:
            pre.join()
    if not res.success:
        raise StageFailure(f"ocp {path}: {res.solver.upper()} returned {res.status} after {res.iterations} iterations "
                           f"({res.solve_time_s:.1f} s): no trajectory satisfies the constraints from this guess "
                           f"(check friction.mu, ocp.mu_scale, torque limits and the path)")
    # ---- verification and the dense trajectory
    t0 = time.perf_counter()
    ver = verify.residuals(tr, res.w, res.g)
    dt_ctrl = 1.0 / cfg.sim.control_hz
    traj = dense.dense_trajectory(tr, res.sol, dt=dt_ctrl)
    checks = verify.dense_checks(tr, traj)
    rest = verify.rest_conditions(tr, res.sol)
    reint = verify.reintegrate(tr, res.sol)
    knots = dense.dense_trajectory(tr, res.sol, t=tr.t)
    t_verify = time.perf_counter() - t0
    F = traj.f.reshape(-1, 3, 3)
    tot = np.linalg.norm(F, axis=2).sum(axis=1)
    summary: dict[str, Any] = {
        "path": path, "status": res.status, "success": res.success, "status_code": 0, "failure_reason": "",
        "solver": res.solver, "transcription": tr.kind, "collocation": oc.collocation, "degree": tr.d,
        "objective": res.objective, "iterations": res.iterations, "solve_time_s": res.solve_time_s,
        "N": tr.N, "n_intervals": tr.N, "h_s": tr.h, "n_variables": int(nlp.nw), "n_constraints": int(nlp.ngt),
        "transcribe_time_s": t_guess, "build_time_s": nlp.build_time_s, "compile_time_s": nlp.compile_time_s,
        "nlpsol_build_time_s": nlp.build_time_s + nlp.compile_time_s, "compiled": nlp.compiled,
        "timing_s": {"guess": t_guess, "verify": t_verify}, "guess": ginfo, "solver_timing": res.stats,
        "redundant_joints": ([pb.joint_names[j] for j in tr.jr] if hasattr(tr, "jr") else []),
        "contacts_source": contacts_source,
        "armature": pb.armature, "damping": pb.damping, "friction_model": pb.friction_model,
        "design_mu": pb.mu_d,
        "torque_effort_Nm2s": float(np.trapezoid(np.sum(traj.tau ** 2, axis=1), traj.t)),
        "force_term_N2s": float(np.trapezoid(np.sum(traj.f ** 2, axis=1), traj.t)),
        "mean_total_force_N": float(tot.mean()), "peak_total_force_N": float(tot.max()),
        "tip_error_at_knots_m": float(np.abs(knots.tip_p - knots.tip_des).max()),
        "verification": ver, "dense_checks": checks, "rest": rest, "reintegration": reint,
        "between_knot_contact_deviation_m": max(reint["max_contact_dev_m"], checks["max_contact_dev_m"]),
        "settings": settings(oc),
    }
    if margin.active(pb):
        summary["margin"] = {"min_friction_margin_N": float(oc.min_friction_margin_N),
                             "min_normal_force_N": float(oc.min_normal_force_N),
                             "margin_points": int(oc.margin_points), **margin.measure(pb, traj)}
    log.info("ocp %s: between-knot contact deviation %.2e m (re-integration: MuJoCo %.2e, Lagrangian %.2e); "
             "rest: |dq| %.1e / %.1e rad/s at start / end", path, summary["between_knot_contact_deviation_m"],
             reint["mujoco"]["max_contact_dev_m"], reint["lagrangian"]["max_contact_dev_m"],
             rest["dq_start_rad_s"], rest["dq_end_rad_s"])
    replay_rows = None
    if oc.replay:
        t0 = time.perf_counter()
        rp = replay_hook(traj, pb, cfg)
        tr_ = rp.pop("_trace")
        replay_rows = rp.pop("_rows", None)
        summary["replay"] = rp
        replay_table(tr_, traj, replay_rows).to_csv(out_dir / "replay.csv", index=False, float_format="%.9g")
        log.info("ocp %s: replay %s, RMS tip error %.2f mm, max %.2f mm, min fingertips %d (%.1f s)", path,
                 rp.get("status"), rp.get("rms_tip_error_mm", np.nan), rp.get("max_tip_error_mm", np.nan),
                 rp.get("min_fingertips_in_contact", -1), time.perf_counter() - t0)
    else:
        # ocp.replay: false: the header only (the workflow's output list stays the same)
        empty = {"t": np.zeros(0), "tip_des": np.zeros((0, 3)), "tip": np.zeros((0, 3)), "n_touch": np.zeros(0)}
        replay_table(empty).to_csv(out_dir / "replay.csv", index=False)
    solution_table(knots).to_csv(out_dir / "solution.csv", index=False, float_format="%.10g")
    trajectory_table(traj).to_csv(out_dir / "trajectory.csv", index=False, float_format="%.10g")
    if sim_dir is not None:
        cmp = compare.comparison(summary, traj, Path(sim_dir), pb.mu, replay_rows=replay_rows)
        cmp.to_csv(out_dir / "comparison.csv", index=False, float_format="%.6g")
    summary["timing_s"]["stage"] = time.perf_counter() - t_start
    write_json(out_dir / "summary.json", summary)
    return summary


# --------------------------------------------------------------------------------------
# The price of robustness: the optimum at several friction margins
# --------------------------------------------------------------------------------------
MARGIN_COLUMNS = ["path", "margin_N", "N", "status", "success", "iterations", "solve_time_s", "objective",
                  "torque_effort_Nm2s", "effort_ratio", "min_friction_margin_design_mu_N", "min_friction_margin_mu_N",
                  "min_normal_force_N", "mean_total_force_N"]


def margin_study(cfg, out_dir: Path, *, paths, margins, registration: Path, grasp: Path | None = None,
                 sim_dir: Path | None = None, base_dir: Path = Path(".")) -> dict:
    """``rich-ocp ocp-margin``: per path the OCP solved with ``ocp.min_friction_margin_N`` at each
    of ``margins`` (the rest of the ``ocp`` block as configured; from the same initial guess,
    ``ocp.guess`` with ``sim_dir/<path>/object_rich.csv``), its torque effort on the dense
    trajectory at the control period, the effort's ratio to the first margin's, and the margins
    reached there (:func:`rich_ocp.ocp.margin.measure`). Writes ``table.csv`` (``MARGIN_COLUMNS``)
    and ``summary.json`` and returns the summary. A failed solve is a row with its status and NaN
    quantities."""
    import dataclasses

    import pandas as pd

    from rich_ocp.core.io import write_json
    from rich_ocp.ocp import dense, guess, margin, problem, solver, transcription

    rows = []
    for path in paths:
        desc, reg, contacts, q_grasp, _source, plan = SimAdapter.load(cfg, registration, grasp, path, base_dir)
        pb = problem.build_problem(cfg, reg, plan, contacts, q_grasp, desc=desc)
        oc0 = pb.oc
        lp_run, why = (None, "no --sim directory")
        if oc0.guess == "lp_run" and sim_dir is not None:
            lp_run, why = guess.load_lp_run(Path(sim_dir) / path / "object_rich.csv")
        e0 = None
        for m in margins:
            pb.oc = dataclasses.replace(oc0, min_friction_margin_N=float(m))
            tr = transcription.make_transcription(pb)
            Zn, _ = guess.z_guess(pb, tr.nodes, lp_run, why)
            nlp = tr.build(compile=True)
            res = solver.solve(tr, nlp, tr.guess(Zn))
            row = {"path": path, "margin_N": float(m), "N": tr.N, "status": res.status, "success": res.success,
                   "iterations": res.iterations, "solve_time_s": res.solve_time_s, "objective": res.objective}
            if res.success:
                traj = dense.dense_trajectory(tr, res.sol, dt=1.0 / cfg.sim.control_hz)
                eff = float(np.trapezoid(np.sum(traj.tau ** 2, axis=1), traj.t))
                e0 = eff if e0 is None else e0
                F = np.linalg.norm(traj.f.reshape(-1, 3, 3), axis=2).sum(axis=1)
                mm = margin.measure(pb, traj)
                row.update({"torque_effort_Nm2s": eff, "effort_ratio": eff / e0,
                            "min_friction_margin_design_mu_N": mm["min_friction_margin_design_mu_N"],
                            "min_friction_margin_mu_N": mm["min_friction_margin_mu_N"],
                            "min_normal_force_N": mm["min_normal_force_N"], "mean_total_force_N": float(F.mean())})
            log.info("ocp-margin %s: margin %.3g N: %s, effort %.4g N^2 m^2 s (x%.3g), dense margin %.4g N", path,
                     m, res.status, row.get("torque_effort_Nm2s", np.nan), row.get("effort_ratio", np.nan),
                     row.get("min_friction_margin_design_mu_N", np.nan))
            rows.append(row)
        pb.oc = oc0
    df = pd.DataFrame(rows).reindex(columns=MARGIN_COLUMNS)
    df.to_csv(out_dir / "table.csv", index=False, float_format="%.9g")
    summary = {"paths": list(paths), "margins_N": [float(m) for m in margins], "n_failed": int((~df["success"]).sum()),
               "rows": df.drop(columns=["solve_time_s"]).to_dict(orient="records"),
               "timing_s": {"solves": float(df["solve_time_s"].sum())}}
    write_json(out_dir / "summary.json", summary)
    return summary
