"""Model error: every controller writing a path on a plant that differs from its model.

The controllers (``CONTROLLERS``), each planning with the nominal registration and config:

* ``lp_rich``: the per-step RICH LP in hand mode (:mod:`rich_ocp.sim.hand_mode`);
* ``ocp_replay``: the OCP's plan (solved once on the nominal model, as ``rich-ocp ocp``)
  replayed in hand mode with the object-level feedback (:mod:`rich_ocp.sim.replay`,
  ``ocp.replay_law``, gains and squeeze as configured);
* ``mpc``: the receding-horizon re-planning (:mod:`rich_ocp.ocp.mpc_stage`) from the measured
  joint state.

The cases (``CASES``): one difference at a time, applied to the MuJoCo scene only
(:class:`rich_ocp.sim.plant.Plant`): the pen's mass ×0.5 and ×1.5; the fingertips' true
friction coefficient 0.7 × the planned ``friction.mu`` (the OCP's cones already use
``ocp.mu_scale · friction.mu``); the pen's radius +0.5 mm; each fingertip's sphere 1 mm off the
model along the pen's axis (towards its back end; offsets in the distal links' frames at the
grasp's posture on the registered pose, :func:`rich_ocp.sim.plant.tip_offsets_along_axis`);
white torque noise on the writing joints, σ = 2 % of the torque limit per control step (seed
``seed``). ``nominal`` is the plant of the model, for reference.

Per controller and case (``model_error.csv``, ``COLUMNS``): the run's status and whether the
pen was held (the run ends ``ok``: the modes' own failure criteria), the RMS and largest tip
error while the pen is down [mm], the smallest friction margin of the measured fingertip
forces with the plant's μ (``μ f_n − |f_t|`` per fingertip in contact on the pen's barrel,
normal from the pen's axis; writing rows) [N], the fewest fingertips in contact, the applied
commanded torque effort ``Σ τ² dt`` [N² m² s] (the noise not included), for the MPC its solves
in the loop, those late (wall time above the period: machine-dependent) and failed, and the
wall time. ``summary.json`` holds the cases' plants
and the table by ``controller/case``.

Time: the cases are independent runs, so they run in forked processes, one per CPU this
process may use (:func:`case_jobs`: 2 here; 1 under a one-CPU SLURM allocation), with the
same rows as one after another (tests/test_robustness.py compares them). The MPC's window
(gcc -O1, ~60-75 s on an empty compile cache) compiles in a forked child from the moment the
problem is built (:func:`rich_ocp.ocp.mpc.prebuild`), beside the OCP's solve and the other
controllers' cases. Measured on an empty compile cache, default config, 2 cores: 121 s alone; in
the default reproduction (beside the other rules) 169 s, against 231 and 238 s before, one case
after another with the compile in line, on the same host the same day (the same tables, the
late solves aside).

Pulses (``pulses.csv``, ``PULSE_COLUMNS``; ``robustness.pulses``, along ``robustness.directions``):
the disturbance stage's pulse (the ``disturbance`` block: ``t_pulse_s``, ``duration_s``,
``point``, ``window_s``, ``max_N``, ``resolution_N``)
applied to every controller the same way, by the plant (:attr:`rich_ocp.sim.plant.Plant.pulse_N`:
``qfrc_applied`` on the pen, no controller told of it), each trial a run on the nominal plant
from the path's start to ``t_pulse_s + duration_s + window_s`` that survives when it ends
``ok``. The LP's largest survivable pulse per direction is found by bisection on ``[0, max_N]``
to ``resolution_N`` (as the disturbance stage does in hand mode); the other controllers are
tried at the LP's value first (``robustness.pulses: from_lp``): when they survive it their row is a
lower bound (``bound: lower``, the goal "at least as large as the LP's" met); when they do not,
the bisection goes on below it (``bound: exact``). ``robustness.pulses: full`` bisects
every controller on ``[0, max_N]``.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from rich_ocp.config.blocks import ROBUSTNESS_CONTROLLERS as CONTROLLERS

log = logging.getLogger(__name__)

__all__ = ["CASES", "COLUMNS", "CONTROLLERS", "PULSE_COLUMNS", "PULSE_SEARCHES", "friction_margin", "plant_of",
           "pulse_runner", "pulse_search", "pulse_trial", "row_of", "run", "run_case"]

CASES = {
    "nominal": {},
    "pen_mass_x0.5": {"pen_mass_scale": 0.5},
    "pen_mass_x1.5": {"pen_mass_scale": 1.5},
    "mu_x0.7": {"mu_scale": 0.7},
    "pen_radius_+0.5mm": {"pen_radius_delta_m": 0.5e-3},
    "contact_offset_1mm": {"contact_offset_m": 1.0e-3},
    "torque_noise_2pct": {"torque_noise": 0.02},
}
"""Case name -> the plant's difference (``contact_offset_m``: the fingertip spheres moved this
far along the pen's axis, :func:`plant_of`; the other keys: :class:`rich_ocp.sim.plant.Plant`)."""
COLUMNS = ["controller", "case", "status", "held", "rms_tip_error_mm", "max_tip_error_mm", "min_friction_margin_N",
           "min_fingertips_in_contact", "torque_effort_Nm2s", "solves", "solves_late", "solves_failed",
           "failure_reason", "wall_time_s"]

PULSE_COLUMNS = ["controller", "direction", "max_pulse_N", "bound", "at_cap", "trials", "lp_max_pulse_N",
                 "ratio_to_lp", "max_tip_dev_mm"]
PULSE_SEARCHES = ("from_lp", "full")


def plant_of(case: str, inputs, cfg, seed: int = 0):
    """The :class:`rich_ocp.sim.plant.Plant` of case ``case`` for the grasp of ``inputs``."""
    from rich_ocp.core.errors import UserError
    from rich_ocp.sim.plant import Plant

    if case not in CASES:
        raise UserError(f"robustness case {case!r} is unknown; allowed: {', '.join(CASES)}")
    kw = dict(CASES[case])
    off = kw.pop("contact_offset_m", None)
    if off is not None:
        import mujoco

        from rich_ocp.sim.plant import tip_offsets_along_axis
        from rich_ocp.sim.scene import build_scene

        sc = build_scene(inputs.desc, inputs.reg, cfg, "hand")
        d = mujoco.MjData(sc.model)
        d.qpos[sc.qadr] = np.asarray(inputs.grasp.q, float).reshape(-1)
        mujoco.mj_kinematics(sc.model, d)
        kw["tip_offset_m"] = tip_offsets_along_axis(sc, d, float(off))
    return Plant(seed=int(seed), **kw)


def friction_margin(df, mu: float) -> float:
    """The smallest ``μ f_n − |f_t|`` [N] of the measured fingertip forces on the pen (``fm*``)
    at their contact points (``p*``) over the rows of ``df`` (a hand-mode or replay table), the
    normal the outward radial direction from the pen's axis (``tip`` to ``com``); fingertips
    off the pen (no force, or no point) are left out. NaN when none touches."""
    if not len(df):
        return float("nan")
    tip = df[["tip_x", "tip_y", "tip_z"]].to_numpy()
    com = df[["com_x", "com_y", "com_z"]].to_numpy()
    z = com - tip
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    best = np.inf
    for i in (1, 2, 3):
        p = df[[f"p{i}{a}" for a in "xyz"]].to_numpy()
        f = df[[f"fm{i}{a}" for a in "xyz"]].to_numpy()
        r = p - com
        r -= np.sum(r * z, axis=1, keepdims=True) * z
        e = r / np.linalg.norm(r, axis=1, keepdims=True)
        fn = -np.sum(f * e, axis=1)                     # the finger pushes the pen inwards
        ft = np.linalg.norm(f + fn[:, None] * e, axis=1)
        m = mu * fn - ft
        on = np.isfinite(m) & (np.linalg.norm(f, axis=1) > 0)
        if on.any():
            best = min(best, float(m[on].min()))
    return best if np.isfinite(best) else float("nan")


def row_of(controller: str, case: str, status: str, reason: str, df, mu_plant: float, dt: float,
           wall_s: float) -> dict:
    """A ``model_error.csv`` row from a run's table ``df`` (writing rows)."""
    tip = df[["tip_x", "tip_y", "tip_z"]].to_numpy()
    des = df[["tip_des_x", "tip_des_y", "tip_des_z"]].to_numpy()
    e = np.linalg.norm(tip - des, axis=1) * 1e3
    dn = df["pen_down"].to_numpy(bool)
    tau = df[[f"tau{k}" for k in range(12)]].to_numpy()
    return {"controller": controller, "case": case, "status": status, "held": bool(status == "ok"),
            "rms_tip_error_mm": float(np.sqrt(np.mean(e[dn] ** 2))) if dn.any() else float("nan"),
            "max_tip_error_mm": float(e[dn].max()) if dn.any() else float("nan"),
            "min_friction_margin_N": friction_margin(df, mu_plant),
            "min_fingertips_in_contact": int(df["n_contacts"].min()) if len(df) else 0,
            "torque_effort_Nm2s": float((tau ** 2).sum() * dt), "failure_reason": reason, "wall_time_s": wall_s}


class _OcpPlan:
    """The OCP's problem and its plan (dense at the control period), solved once on the nominal model."""

    def __init__(self, cfg, inputs, sim_dir: Path | None, prebuild_mpc: bool = False):
        from rich_ocp.core.errors import StageFailure
        from rich_ocp.ocp import dense, guess, mpc, problem, solver, transcription

        pb = problem.build_problem(cfg, inputs.reg, inputs.plan, inputs.grasp.contacts, inputs.grasp.q,
                                   desc=inputs.desc)
        # the MPC's window compiles (gcc -O1, about a minute on an empty cache) beside the OCP's
        # solve and the other controllers' runs
        self.mpc_build = mpc.prebuild(pb) if prebuild_mpc else None
        tr = transcription.make_transcription(pb)
        lp_run, why = guess.load_lp_run(Path(sim_dir) / "object_rich.csv" if sim_dir is not None else None)
        Zn, self.guess_info = guess.z_guess(pb, tr.nodes, lp_run, why)
        nlp = tr.build(compile=tr.kind == "collocation")
        res = solver.solve(tr, nlp, tr.guess(Zn))
        if not res.success:
            raise StageFailure(f"robustness: the OCP of {inputs.plan.name!r} returned {res.status} after "
                               f"{res.iterations} iterations (no plan to replay)")
        self.pb, self.status, self.solve_time_s = pb, res.status, res.solve_time_s
        self.traj = dense.dense_trajectory(tr, res.sol, dt=1.0 / cfg.sim.control_hz)


def _run_controller(controller: str, plant, inputs, cfg, ocp: _OcpPlan | None, *, max_solves: int | None = None,
                    t_end: float | None = None) -> tuple[str, str, object, dict]:
    """One run of ``controller`` on ``plant``, to plan time ``t_end`` (default: the path's end):
    ``(status, failure_reason, table, extra)`` (``extra``: the MPC's solve counts)."""
    if controller == "lp_rich":
        import dataclasses

        from rich_ocp.sim import hand_mode
        from rich_ocp.study.disturbance import window_plan

        inp = inputs if t_end is None else dataclasses.replace(inputs, plan=window_plan(inputs.plan, t_end))
        sr = hand_mode.simulate(inp, cfg, rich=True, plant=plant)
        return sr.summary["status"], sr.summary["failure_reason"], sr.rows, {}
    if controller == "ocp_replay":
        from rich_ocp.sim.replay import Trajectory, law_options, replay

        tj = ocp.traj
        n = len(tj.t) if t_end is None else int(np.searchsorted(tj.t, float(t_end) + 1e-9, side="right"))
        rp = replay(Trajectory(tj.t[:n], tj.q[:n], tj.dq[:n], tj.tau[:n], tj.f[:n] if tj.f is not None else None),
                    inputs.desc, inputs.reg, inputs.plan, cfg, **law_options(cfg), plant=plant)
        return rp["status"], rp["failure_reason"], rp["_rows"], {}
    from rich_ocp.ocp.mpc_stage import run_mpc

    out = run_mpc(ocp.pb, cfg, max_solves=max_solves, plant=plant, t_end=t_end)
    sm = out["summary"]
    return sm["status"], sm["failure_reason"], out["rows"], {
        "solves": sm["solves"]["count"], "solves_late": sm["solves"]["late"], "solves_failed": sm["solves"]["failed"]}


def run_case(controller: str, case: str, inputs, cfg, *, seed: int = 0, ocp: _OcpPlan | None = None,
             max_solves: int | None = None, sim_dir: Path | None = None) -> dict:
    """One controller on the plant of one case: its ``model_error.csv`` row (see the module
    docstring). ``ocp``: the OCP's plan (``ocp_replay``; solved here when not given) or the
    problem (``mpc``); ``max_solves`` caps the MPC's re-planning (tests)."""
    from rich_ocp.core.errors import UserError

    if controller not in CONTROLLERS:
        raise UserError(f"robustness controller {controller!r} is unknown; allowed: {', '.join(CONTROLLERS)}")
    plant = plant_of(case, inputs, cfg, seed)
    mu = plant.friction(cfg.friction.mu)
    dt = 1.0 / cfg.sim.control_hz
    t0 = time.perf_counter()
    if ocp is None and controller != "lp_rich":
        ocp = _OcpPlan(cfg, inputs, sim_dir)
    status, reason, rows, extra = _run_controller(controller, plant, inputs, cfg, ocp, max_solves=max_solves)
    row = row_of(controller, case, status, reason, rows, mu, dt, time.perf_counter() - t0)
    row.update(extra)
    return row


def _pulse_plant(force_N, dc):
    from rich_ocp.sim.plant import Plant

    return Plant(pulse_N=tuple(float(v) for v in force_N), pulse_t0_s=float(dc.t_pulse_s),
                 pulse_duration_s=float(dc.duration_s), pulse_point=str(dc.point))


def _trial_record(status: str, reason: str, rows, dc) -> dict:
    t = rows["t"].to_numpy(float)
    e = np.linalg.norm(rows[["tip_x", "tip_y", "tip_z"]].to_numpy() - rows[["tip_des_x", "tip_des_y", "tip_des_z"]]
                       .to_numpy(), axis=1) * 1e3
    after = t >= float(dc.t_pulse_s + dc.duration_s) - 1e-12
    return {"status": status, "reason": reason,
            "max_tip_dev_mm": float(e[after].max()) if after.any() else float("nan")}


def pulse_trial(controller: str, force_N, inputs, cfg, ocp: _OcpPlan | None) -> dict:
    """One pulse trial (see the module docstring): ``controller`` on the nominal plant with the
    pulse ``force_N`` (world, N), a run of its own from the path's start; its status and the
    largest tip deviation after the pulse [mm]."""
    dc = cfg.disturbance
    t_end = float(dc.t_pulse_s + dc.duration_s + dc.window_s)
    status, reason, rows, _ = _run_controller(controller, _pulse_plant(force_N, dc), inputs, cfg, ocp, t_end=t_end)
    return _trial_record(status, reason, rows, dc)


def pulse_runner(controller: str, inputs, cfg, ocp: _OcpPlan | None):
    """``F (world force, N) -> trial record`` for ``controller``: :func:`pulse_trial`, except the
    MPC's, whose trials share the run up to the pulse (``run_mpc(fork_at=...)``: the same state,
    plans and warm start there as a run of its own; tests/test_robustness.py compares them)."""
    dc = cfg.disturbance
    if controller != "mpc":
        return lambda F: pulse_trial(controller, F, inputs, cfg, ocp)
    from rich_ocp.ocp.mpc_stage import run_mpc

    forks = run_mpc(ocp.pb, cfg, t_end=float(dc.t_pulse_s + dc.duration_s + dc.window_s),
                    fork_at=float(dc.t_pulse_s))

    def run(F):
        status, reason, rows = forks["trial"](_pulse_plant(F, dc))
        return _trial_record(status, reason, rows, dc)
    return run


def pulse_search(runner, direction, cfg, *, lp_max: float | None = None) -> tuple[dict, list[dict]]:
    """The largest survivable pulse along the unit ``direction`` of the controller that
    ``runner`` (:func:`pulse_runner`) runs (see the module docstring): with ``lp_max``
    (``robustness.pulses: from_lp``) tried there first, a lower bound when survived; otherwise a
    bisection on ``[0, lp_max or max_N]`` to ``resolution_N``. Returns the ``pulses.csv`` row's
    search part and the trials."""
    from rich_ocp.study.disturbance import largest_survived

    dc = cfg.disturbance
    u = np.asarray(direction, float)
    trials: list[dict] = []

    def ok(F: float) -> bool:
        r = runner(F * u)
        trials.append({"magnitude_N": float(F), **r})
        return r["status"] == "ok"

    def best_dev(F):
        return next((t["max_tip_dev_mm"] for t in trials if t["magnitude_N"] == F and t["status"] == "ok"),
                    float("nan"))

    hi = float(dc.max_N) if lp_max is None else float(lp_max)
    F, at_hi = largest_survived(ok, hi, float(dc.resolution_N), hi_first=lp_max is not None)
    return {"max_pulse_N": F, "bound": "lower" if at_hi else "exact", "at_cap": at_hi and lp_max is None,
            "max_tip_dev_mm": best_dev(F)}, trials


def pulse_table(inputs, cfg, controllers, ocp: _OcpPlan | None, *, search: str = "from_lp",
                progress=None) -> tuple[list[dict], list[dict]]:
    """``pulses.csv``'s rows and every trial: each controller and direction of
    ``robustness.directions`` (the LP first: the others start from its value)."""
    from rich_ocp.core.errors import UserError
    from rich_ocp.study.disturbance import directions

    if search not in PULSE_SEARCHES:
        raise UserError(f"robustness: pulse search {search!r} is unknown; allowed: {', '.join(PULSE_SEARCHES)}")
    dirs = directions(inputs.reg)
    order = sorted(controllers, key=lambda c: c != "lp_rich")
    lp: dict[str, float] = {}
    rows, trials = [], []
    for c in order:
        runner = pulse_runner(c, inputs, cfg, ocp)
        for dname in cfg.robustness.directions:
            start = lp.get(dname) if (search == "from_lp" and c != "lp_rich") else None
            res, tr = pulse_search(runner, dirs[dname], cfg, lp_max=start)
            if c == "lp_rich":
                lp[dname] = res["max_pulse_N"]
            ref = lp.get(dname, float("nan"))
            rows.append({"controller": c, "direction": dname, **res, "trials": len(tr), "lp_max_pulse_N": ref,
                         "ratio_to_lp": res["max_pulse_N"] / ref if ref and ref > 0 else float("nan")})
            trials += [{"controller": c, "direction": dname, **t} for t in tr]
            log.info("robustness pulse %s %s: %s%.3g N (%d trials)", c, dname,
                     ">= " if res["bound"] == "lower" else "", res["max_pulse_N"], len(tr))
            if progress is not None:
                progress.update(1)
    return rows, trials


_CASE_ARGS: tuple = ()
"""What the forked case workers of :func:`_run_cases` read (inherited by ``fork``, not pickled)."""


def _case_worker(k: int) -> dict:
    pairs, inputs, cfg, seed, ocp = _CASE_ARGS
    c, case = pairs[k]
    return run_case(c, case, inputs, cfg, seed=seed, ocp=ocp)


def case_jobs() -> int:
    """Processes for the model-error cases: the CPUs this process may use (at most 4; under
    SLURM or ``taskset`` the ones allotted)."""
    from rich_ocp.core.processes import usable_cpus

    return min(4, usable_cpus())


def _run_cases(pairs, inputs, cfg, seed: int, ocp):
    """The rows of ``run_case`` for every ``(controller, case)`` pair, in the pairs' order. The
    cases are independent (each its own plant and run), so they run in :func:`case_jobs`
    forked processes where there are several CPUs: the same numbers as one after another, as
    every run starts from the same inputs."""
    global _CASE_ARGS
    from rich_ocp.core.processes import fork_context

    jobs = min(case_jobs(), len(pairs))
    ctx = fork_context() if jobs > 1 else None
    if ctx is None:
        for c, case in pairs:
            yield run_case(c, case, inputs, cfg, seed=seed, ocp=ocp)
        return
    _CASE_ARGS = (pairs, inputs, cfg, seed, ocp)
    try:
        with ctx.Pool(jobs) as pool:
            yield from pool.imap(_case_worker, range(len(pairs)))
    finally:
        _CASE_ARGS = ()


def run(cfg, out_dir: Path, *, path: str, registration: Path, grasp: Path | None = None,
        controllers=None, cases=None, seed: int = 0, sim_dir: Path | None = None,
        base_dir: Path = Path("."), pulses: str | None = None) -> dict:
    """``rich-ocp robustness``: every controller on every case's plant and under the disturbance
    pulses (see the module docstring; ``controllers``, ``cases``, ``pulses``: the ``robustness``
    block's unless given, ``pulses: none`` for no pulses); writes ``model_error.csv``,
    ``pulses.csv``, ``pulse_trials.csv`` and ``summary.json`` and returns the summary."""
    import pandas as pd

    from rich_ocp.core.errors import UserError
    from rich_ocp.core.io import write_json
    from rich_ocp.core.progress import Progress
    from rich_ocp.sim.inputs import load_inputs

    rc = cfg.robustness
    controllers = tuple(rc.controllers if controllers is None else controllers)
    cases = tuple(rc.cases if cases is None else cases)
    pulses = rc.pulses if pulses is None else pulses
    pulses = None if pulses == "none" else pulses
    for what, got, allowed in (("controller", controllers, CONTROLLERS), ("case", cases, tuple(CASES))):
        bad = [g for g in got if g not in allowed]
        if bad or not got:
            raise UserError(f"robustness: {what}s {', '.join(bad) or '(none)'} not allowed; allowed: "
                            f"{', '.join(allowed)}")
    t_start = time.perf_counter()
    inputs = load_inputs(cfg, registration, grasp, path, base_dir)
    ocp, ocp_info = None, {}
    if any(c != "lp_rich" for c in controllers):
        ocp = _OcpPlan(cfg, inputs, sim_dir, prebuild_mpc="mpc" in controllers)
        ocp_info = {"status": ocp.status, "solve_time_s": ocp.solve_time_s, "guess": ocp.guess_info,
                    "torque_effort_Nm2s": float(np.trapezoid(np.sum(ocp.traj.tau ** 2, axis=1), ocp.traj.t))}
    if pulses is not None and pulses not in PULSE_SEARCHES:
        raise UserError(f"robustness: pulse search {pulses!r} is unknown; allowed: {', '.join(PULSE_SEARCHES)}")
    n_pulse = len(controllers) * len(rc.directions) if pulses is not None else 0
    pairs = [(c, case) for c in controllers for case in cases]
    with Progress(len(pairs) + n_pulse, f"robustness {path}") as prog:
        rows = []
        for r in _run_cases(pairs, inputs, cfg, seed, ocp):
            log.info("robustness %s %s: %s, RMS %.3f mm, min margin %.3g N, min fingertips %d", r["controller"],
                     r["case"], r["status"], r["rms_tip_error_mm"], r["min_friction_margin_N"],
                     r["min_fingertips_in_contact"])
            rows.append(r)
            prog.update(1)
        if ocp is not None and ocp.mpc_build is not None:
            ocp.mpc_build.join()
        p_rows, p_trials = (pulse_table(inputs, cfg, controllers, ocp, search=pulses, progress=prog)
                            if pulses is not None else ([], []))
    df = pd.DataFrame(rows).reindex(columns=COLUMNS)
    pdf = pd.DataFrame(p_rows).reindex(columns=PULSE_COLUMNS)
    ptr = pd.DataFrame(p_trials).reindex(columns=["controller", "direction", "magnitude_N", "status", "reason",
                                                  "max_tip_dev_mm"])
    df.to_csv(out_dir / "model_error.csv", index=False, float_format="%.6g")
    pdf.to_csv(out_dir / "pulses.csv", index=False, float_format="%.6g")
    ptr.to_csv(out_dir / "pulse_trials.csv", index=False, float_format="%.6g")
    plants = {}
    for case in cases:
        p = plant_of(case, inputs, cfg, seed)
        plants[case] = {k: getattr(p, k) for k in p.__dataclass_fields__}
    summary = {
        "path": path, "controllers": list(controllers), "cases": list(cases), "seed": int(seed),
        "contacts_source": inputs.grasp.source, "planned_mu": float(cfg.friction.mu), "plants": plants,
        "ocp": ocp_info,
        "held": {f"{r['controller']}/{r['case']}": r["held"] for r in rows},
        "table": df.drop(columns=["wall_time_s"]).to_dict(orient="records"),
        "pulses": {"search": pulses, "t_pulse_s": float(cfg.disturbance.t_pulse_s),
                   "duration_s": float(cfg.disturbance.duration_s), "point": cfg.disturbance.point,
                   "window_s": float(cfg.disturbance.window_s), "resolution_N": float(cfg.disturbance.resolution_N),
                   "max_N": float(cfg.disturbance.max_N), "directions": list(rc.directions),
                   "max_pulse_N": {f"{r['controller']}/{r['direction']}": r["max_pulse_N"] for r in p_rows},
                   "bound": {f"{r['controller']}/{r['direction']}": r["bound"] for r in p_rows},
                   "trials": len(p_trials)},
        "wall_time_s": time.perf_counter() - t_start,
    }
    write_json(out_dir / "summary.json", summary)
    return summary
