"""The hypothesis as the paper states it (Sec. I, Fig. 2): constant active forces with and without
a reaction, in a minimal model and in the writing hand.

The paper: "unlike two constant active forces, one constant active force and one reaction force
can make equilibrium in spite of external disturbance unless its magnitude is greater than that
of the active force". Two parts:

1. **The minimal Fig. 2** (:mod:`rich_ocp.minimal_fig2`): one body, one constant active force
   against a fixed wall (the reaction) or two constant active forces, in MuJoCo, with the
   rigid-body prediction (``minimal_*.csv``).
2. **Fig. 2 in the writing hand.** The pen is held at rest at the first point of path
   ``hypothesis.path`` (the plan up to ``t_s``, then that point with zero velocity), by the
   per-step LP of :mod:`rich_ocp.sim` in object and hand mode, and from ``t_s`` on disturbed.
   The variants (``hypothesis.variants``):

   * ``frozen_palm``: the RICH LP's fingertip forces at ``t_s`` frozen — constant active
     forces — with the pen on the palm. In object mode the frozen forces act on the pen as a
     constant external wrench (they translate with it but do not turn with it); in hand mode the
     writing joints' torques ``τ = J_cᵀ f + …`` of that step are held
     (:mod:`rich_ocp.sim.object_mode`, :mod:`rich_ocp.sim.hand_mode`);
   * ``frozen_nopalm``: the palm contact removed (:func:`rich_ocp.sim.scene.build_scene`), the
     same grasp held by the fingertips alone: the LP without a reaction (RICH off), then frozen;
   * ``closed_rich``, ``closed_norich``: the per-step LP with and without RICH in closed loop,
     pen on the palm (the disturbance stage's experiment, :mod:`rich_ocp.disturbance`, at rest);
   * ``closed_nopalm``: the LP without RICH and no palm contact, in closed loop.

   One session per (palm, RICH) pair serves its frozen and its closed-loop variant: it is run
   to ``t_s`` once (:meth:`rich_ocp.sim.loop.Session.advance`) and every trial starts from the
   state reached there, so all variants of a pair are disturbed from the same state.

**Pulses** (``table.csv``): per mode, variant and direction (those of :mod:`rich_ocp.disturbance`)
the largest pulse of ``duration_s`` at the pen's ``point`` after which the run survives
``window_s`` by the modes' own failure criteria (dropped, slip, unstable), by bisection
(:func:`rich_ocp.disturbance.search`) — the disturbance stage's measure. A frozen grip can fail
it without any disturbance (``undisturbed_lost_s``): the pen on the palm and on the paper has two
reactions for six degrees of freedom, so with constant forces the other four are held by nothing,
and any imbalance — the controller's last feedback correction, the 1-kHz loop's step-to-step
chatter (±0.5 mN·m about the pen) — moves them; and a pulse at the tip is not on the line of
either reaction.

**Sweep** (``sweep.csv``): Fig. 2's geometry in the hand. A constant disturbance on the line of
the palm's reaction — at MuJoCo's palm contact at the freeze, along its normal (``sweep_point:
palm``; 2.7° from ``x_o`` and 0.6 mm from ``p_r`` on the default registration) — into and off the
palm, ``sweep_points`` magnitudes from 0 to ``sweep_to |f_f|``, for ``sweep_variants``. ``|f_f|``
is the magnitude of the frozen palm grip's resultant fingertip force ``‖Σ_i f_i‖`` at ``t_s``
(what the reactions and the weight balance: the internal squeeze cancels in it), per mode. The
measure is the tip's displacement from the *undisturbed* run of the same variant after
``sweep_window_s`` (a frozen grip drifts by itself), ``held`` when at most ``hold_mm``. Fig. 2
predicts (:func:`predicted_sweep_limit`): with the palm, held for any load into the palm and off
it up to the palm's force at the freeze ``ξ0``; without the palm, held for none.

The runs' applied forces and torques are logged per step (``undisturbed.csv``: every variant's
undisturbed run), so that a frozen grip's constancy and the palm-less grip's zero palm force can
be checked.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["VARIANTS", "Variant", "hold_plan", "wrench_table", "experiment", "run"]


@dataclass(frozen=True)
class Variant:
    """A grip: frozen forces or the closed-loop LP, with or without the palm contact and RICH."""

    loop: str          # frozen | closed
    palm: bool
    rich: bool

    @property
    def session_key(self) -> tuple[bool, bool]:
        return (self.palm, self.rich)


VARIANTS = {
    "frozen_palm": Variant("frozen", True, True),
    "frozen_nopalm": Variant("frozen", False, False),
    "closed_rich": Variant("closed", True, True),
    "closed_norich": Variant("closed", True, False),
    "closed_nopalm": Variant("closed", False, False),
}


def hold_plan(plan, t_s: float, t_end: float):
    """``plan`` up to ``t_end``, holding its point at ``t_s`` at rest from then on (the pen
    held still; its pen-down flag kept)."""
    from rich_ocp.disturbance import window_plan
    from rich_ocp.errors import UserError

    if t_s > plan.t[-1] + 1e-12:
        raise UserError(f"hypothesis.t_s = {t_s} is after the end of path {plan.name!r} ({plan.t[-1]:.2f} s); "
                        f"allowed: [0, {plan.t[-1]:.2f}]")
    k = int(round(t_s / plan.dt))
    n = int(np.floor(t_end / plan.dt + 1e-9)) + 1
    p = window_plan(plan, min(t_end, plan.t[-1]))
    if len(p.t) < n:                                   # the path ends first: extend its grid
        m = n - len(p.t)
        t = np.concatenate([p.t, p.t[-1] + plan.dt * (np.arange(m) + 1)])

        def ext(a):
            return np.concatenate([a, np.repeat(a[-1:], m, axis=0)])

        p = dataclasses.replace(p, t=t, pos=ext(p.pos), vel=ext(p.vel), acc=ext(p.acc), pen_down=ext(p.pen_down),
                                stroke=ext(p.stroke), paper_xy=ext(p.paper_xy), height_mm=ext(p.height_mm))
    pos, vel, acc = p.pos.copy(), p.vel.copy(), p.acc.copy()
    pos[k:] = pos[k]
    vel[k:] = 0.0
    acc[k:] = 0.0
    pen_down = p.pen_down.copy()
    pen_down[k:] = pen_down[k]
    return dataclasses.replace(p, pos=pos, vel=vel, acc=acc, pen_down=pen_down), k


def wrench_table(plan, pm, reg, direction, magnitude: float, t0: float, duration: float, point: str,
                 at=None) -> np.ndarray:
    """The disturbance as a wrench about the pen's COM per plan step (N, 6), ``[F; (p − p_o) × F]``
    at the planned pose, with ``p`` the tip, the COM (as :func:`rich_ocp.disturbance.pulse_table`)
    or, for ``point`` ``palm``, the world point ``at`` (default the palm contact point ``p_r``).
    The pose map is evaluated once per distinct planned point (the held plan has one)."""
    F = float(magnitude) * np.asarray(direction, float)
    on = (plan.t >= t0 - 1e-12) & (plan.t < t0 + duration - 1e-12)
    W = np.zeros((len(plan.t), 6))
    poses: dict[bytes, np.ndarray] = {}
    for k in np.flatnonzero(on):
        W[k, :3] = F
        if point == "com":
            continue
        p_e = np.asarray(plan.pos[k], float)
        key = p_e.tobytes()
        if key not in poses:
            poses[key] = np.asarray(pm.pose(p_e)[1], float)
        p = p_e if point == "tip" else np.asarray(reg.p_r if at is None else at, float)
        W[k, 3:] = np.cross(p - poses[key], F)
    return W


def _tip(rows) -> np.ndarray:
    return np.stack([rows[f"tip_{a}"] for a in "xyz"], axis=1)


def _forces(rows) -> np.ndarray:
    return np.stack([rows[f"f{i}{a}"] for i in (1, 2, 3) for a in "xyz"], axis=1)


def palm_gap(rows, reg) -> np.ndarray:
    """Per row, the gap [m] between the pen's surface and the internal-link sphere (negative:
    they overlap), from the logged COM and tip."""
    com, tip = np.stack([rows[f"com_{a}"] for a in "xyz"], axis=1), _tip(rows)
    z = com - tip
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    c = np.asarray(reg.internal_link_center, float) - com
    perp = c - np.sum(c * z, axis=1, keepdims=True) * z
    return np.linalg.norm(perp, axis=1) - float(reg.internal_link_radius) - float(reg.pen_radius)


@dataclass(frozen=True)
class _Pulses:
    """The pulse settings :func:`rich_ocp.disturbance.search` reads."""

    t_pulse_s: float
    duration_s: float
    point: str
    max_N: float
    resolution_N: float
    recovery_mm: float


@dataclass
class _Pair:
    """One session (palm, RICH) moved on to the freeze step, and its undisturbed runs."""

    ses: object
    base: np.ndarray       # the session's reference table from the freeze step on
    pm: object
    undisturbed: dict      # loop -> (LoopResult, rows) over window_s


def _pair(mod, inputs, cfg, palm: bool, rich: bool, k_s: int) -> _Pair:
    from rich_ocp.errors import StageFailure

    ses = mod.session(inputs, cfg, rich=rich, palm=palm)
    n_settle = ses.info["n_settle"]
    full = ses.act.ref.copy()
    res, _ = ses.advance(full, -n_settle, n_settle + k_s)
    if res.status != "ok":
        raise StageFailure(f"hypothesis: the {'palm' if palm else 'no-palm'} grip "
                           f"({'RICH' if rich else 'no RICH'}) lost the pen before t_s: {res.reason}")
    return _Pair(ses, full[n_settle + k_s:].copy(), ses.info["pm"], {})


def _ref(pair: _Pair, W: np.ndarray, k_s: int, frozen: bool) -> np.ndarray:
    """The reference from the freeze step with the external wrench ``W`` (plan rows) and the
    freeze flag."""
    ref = pair.base.copy()
    row = pair.ses.act.ref_layout.view(ref)
    row["f_ext"] = W[k_s:k_s + len(ref)]
    row["freeze"] = 1.0 if frozen else 0.0
    return ref


def palm_contact(ses):
    """The palm's contact with the pen in the session's start state (MuJoCo's contact list):
    ``(point, into)`` with ``into`` the unit normal from the pen into the internal link (the
    palm pushes the pen along ``−into``), or None without a palm contact."""
    m, d, sc = ses.scene.model, ses.data0, ses.scene
    for i in range(d.ncon):
        c = d.contact[i]
        if sc.internal_geom not in (c.geom1, c.geom2):
            continue
        n = np.asarray(c.frame[:3], float)           # from geom1 to geom2
        into = -n if c.geom1 == sc.internal_geom else n
        return np.asarray(c.pos, float).copy(), into / np.linalg.norm(into)
    return None


def first_failure(ses, rows):
    """The first :class:`rich_ocp.sim.loop.Failure` of the session's own failure criteria in
    ``rows`` (a run made with the failure criteria off), or None."""
    fails = []
    for mon in ses.monitors:
        if hasattr(mon, "run"):
            mon.run = 0
        f = mon.check(rows, 0, len(rows))
        if f is not None:
            fails.append(f)
    return min(fails, key=lambda f: f.row) if fails else None


def predicted_sweep_limit(variant: Variant, direction: str, point: str, xi0: float) -> float:
    """Fig. 2's prediction for a constant disturbance on the palm reaction's line (``point``
    palm, ``into_palm``/``off_palm``) of a frozen grip: with the palm, held for any load and up
    to the palm's force ``xi0`` at the freeze when unloading; without it, for none. NaN where
    Fig. 2 does not apply (closed loop, another point or direction)."""
    if variant.loop != "frozen" or point != "palm" or direction not in ("into_palm", "off_palm"):
        return float("nan")
    if not variant.palm:
        return 0.0
    return math.inf if direction == "into_palm" else float(xi0)


def experiment(cfg, inputs, *, progress=None) -> dict:
    """The hand part (module docstring) for ``inputs`` (registration, grasp, the plan of
    ``hypothesis.path``): returns ``table``, ``trials``, ``sweep``, ``undisturbed`` (every
    variant's undisturbed run, per step: the applied forces and torques, the palm force and gap;
    lists of dicts) and ``info``."""
    from rich_ocp.disturbance import directions, search
    from rich_ocp.sim import hand_mode, object_mode
    from rich_ocp.sim.loop import UnstableMonitor

    hc = cfg.hypothesis
    reg = inputs.reg
    dt = 1.0 / cfg.sim.control_hz
    t_end = float(hc.t_s + hc.window_s)
    plan, k_s = hold_plan(inputs.plan, float(hc.t_s), t_end)
    inputs = dataclasses.replace(inputs, plan=plan)
    dirs = directions(reg)
    table, trials, sweep, frozen_rows = [], [], [], []
    info: dict = {"f_active_N": {}, "undisturbed": {}, "timing_s": {}}
    pulse_cfg = _Pulses(t_pulse_s=float(hc.t_s), duration_s=float(hc.duration_s), point=hc.point,
                        max_N=float(hc.max_N), resolution_N=float(hc.resolution_N), recovery_mm=float(hc.recovery_mm))
    zero = np.zeros((len(plan.t), 6))
    n_sweep = max(1, int(round(float(hc.sweep_window_s) / dt)))
    for mode in hc.modes:
        mod = object_mode if mode == "object" else hand_mode
        clock = {"sessions": time.perf_counter(), "pulses": 0.0, "sweep": 0.0}
        pairs: dict[tuple[bool, bool], _Pair] = {}
        for vname in hc.variants:
            key = VARIANTS[vname].session_key
            if key not in pairs:
                pairs[key] = _pair(mod, inputs, cfg, key[0], key[1], k_s)
        clock["sessions"] = time.perf_counter() - clock["sessions"]
        # the palm reaction's line for the sweep: MuJoCo's palm contact at the freeze (of the palm
        # grip with RICH), else the controller's model of it (p_r, x_o)
        line = palm_contact(pairs[(True, True)].ses) if (True, True) in pairs else None
        at, into = (line if line is not None else (np.asarray(reg.p_r, float), dirs["into_palm"]))
        info.setdefault("palm_line", {})[mode] = {
            "source": "mujoco" if line is not None else "model", "point": at.tolist(), "into_palm": into.tolist(),
            "angle_to_x_o_deg": float(np.degrees(np.arccos(np.clip(into @ dirs["into_palm"], -1.0, 1.0)))),
            "offset_from_p_r_mm": float(np.linalg.norm(at - np.asarray(reg.p_r, float)) * 1e3)}
        sweep_dirs = dict(dirs)
        if hc.sweep_point == "palm":
            sweep_dirs["into_palm"], sweep_dirs["off_palm"] = into, -into
        undist = {}
        for vname in hc.variants:                      # the undisturbed runs: failure criteria, then all of it
            var = VARIANTS[vname]
            pair = pairs[var.session_key]
            ref0 = _ref(pair, zero, k_s, var.loop == "frozen")
            res, _ = pair.ses.run(ref0, k_s)
            _, rows = pair.ses.run(ref0, k_s, monitors=[UnstableMonitor()])
            undist[vname] = (res, rows)
        # |f_f|: the frozen palm grip's resultant fingertip force at t_s (else the first variant's)
        ref_var = "frozen_palm" if "frozen_palm" in hc.variants else hc.variants[0]
        f0 = _forces(undist[ref_var][1])[0].reshape(3, 3)
        f_active = float(np.linalg.norm(f0.sum(axis=0)))
        info["f_active_N"][mode] = f_active
        for vname in hc.variants:
            var = VARIANTS[vname]
            pair = pairs[var.session_key]
            frozen = var.loop == "frozen"
            ures, urows = undist[vname]
            tip_u = _tip(urows)
            tip0 = tip_u[0]
            xi0 = float(urows["xi_meas"][0])
            lost_s = float(ures.n_rows * dt) if ures.status != "ok" else float("nan")
            gap = palm_gap(urows, reg)
            info["undisturbed"][f"{mode}/{vname}"] = {
                "status": ures.status, "reason": ures.reason, "lost_after_s": lost_s,
                "drift_mm": float(np.linalg.norm(tip_u[-1] - tip0) * 1e3), "xi0_N": xi0,
                "palm_force_max_N": float(np.nanmax(np.abs(urows["xi_meas"]))),
                "palm_gap_min_mm": float(np.min(gap) * 1e3)}
            F = _forces(urows)
            for i, r in enumerate(urows):
                row = {"mode": mode, "variant": vname, "loop": var.loop, "palm": var.palm, "t": float(r["t"]),
                       "tip_disp_mm": float(np.linalg.norm(tip_u[i] - tip0) * 1e3), "xi_meas_N": float(r["xi_meas"]),
                       "palm_gap_mm": float(gap[i] * 1e3), "lost": bool(i >= ures.n_rows)}
                row.update({f"f{j}{a}": float(F[i, 3 * (j - 1) + k]) for j in (1, 2, 3) for k, a in enumerate("xyz")})
                row.update({f"tau{k}": float(r[f"tau{k}"]) for k in range(12)})
                frozen_rows.append(row)

            def mode_ref(W, pair=pair, frozen=frozen):
                return _ref(pair, W, k_s, frozen)

            t_pulses = time.perf_counter()
            for dname in hc.directions:
                def pulse(F, d=dirs[dname], pm=pair.pm):
                    return wrench_table(plan, pm, reg, d, F, float(hc.t_s), float(hc.duration_s), hc.point)

                Fmax, cap, tr = search(pair.ses, mode_ref, plan, pair.pm, dirs[dname], pulse_cfg, k0=k_s, wrench=pulse)
                best = max((t for t in tr if t["status"] == "ok"), key=lambda t: t["magnitude_N"], default={})
                table.append({
                    "mode": mode, "variant": vname, "loop": var.loop, "palm": var.palm, "rich": var.rich,
                    "direction": dname, "max_pulse_N": Fmax, "at_cap": bool(cap), "f_active_N": f_active,
                    "max_pulse_ratio": Fmax / f_active if f_active > 0 else float("nan"),
                    "undisturbed_status": ures.status, "undisturbed_lost_s": lost_s, "trials": len(tr),
                    "max_tip_dev_mm": best.get("max_tip_dev_mm", float("nan")),
                    "recovery_s": best.get("recovery_s", float("nan")),
                })
                for t in tr:
                    trials.append({"mode": mode, "variant": vname, "loop": var.loop, "direction": dname, **t})
                if progress is not None:
                    progress(1)
            clock["pulses"] += time.perf_counter() - t_pulses
            if vname not in hc.sweep_variants:
                continue
            t_sweep = time.perf_counter()
            for dname in hc.sweep_directions:
                limit = predicted_sweep_limit(var, dname, hc.sweep_point, xi0)
                for Fm in np.linspace(0.0, float(hc.sweep_to) * f_active, int(hc.sweep_points)):
                    W = wrench_table(plan, pair.pm, reg, sweep_dirs[dname], float(Fm), float(hc.t_s), t_end + 1.0,
                                     hc.sweep_point, at=at)
                    _, rows = pair.ses.run(_ref(pair, W, k_s, frozen)[:n_sweep], k_s, monitors=[UnstableMonitor()])
                    fail = first_failure(pair.ses, rows)
                    tip = _tip(rows)
                    n = min(len(tip), len(tip_u), n_sweep)
                    dev = np.linalg.norm(tip[:n] - tip_u[:n], axis=1) * 1e3
                    growth = float(dev[-1] - dev[n // 2 - 1]) if n >= 2 else float("nan")
                    sweep.append({
                        "mode": mode, "variant": vname, "loop": var.loop, "palm": var.palm, "direction": dname,
                        "point": hc.sweep_point, "magnitude_N": float(Fm),
                        "ratio": float(Fm) / f_active if f_active > 0 else float("nan"), "f_active_N": f_active,
                        "t_read_s": float(n * dt), "disp_mm": float(np.linalg.norm(tip[n - 1] - tip0) * 1e3),
                        "rel_disp_mm": float(dev[-1]), "rel_disp_half_mm": float(dev[n // 2 - 1]) if n >= 2 else 0.0,
                        "growth_mm": growth,
                        "held": bool(n == n_sweep and dev[-1] <= float(hc.hold_mm)),
                        "survived": fail is None, "status": "ok" if fail is None else fail.status,
                        "survived_s": float((fail.row + 1 if fail is not None else len(rows)) * dt), "xi0_N": xi0,
                        "xi_read_N": float(rows["xi_meas"][n - 1]),
                        "predicted_limit_N": limit,
                        "predicted_held": (bool(Fm <= limit + 1e-12) if math.isfinite(limit) or limit == math.inf
                                           else None),
                    })
            clock["sweep"] += time.perf_counter() - t_sweep
        info["timing_s"][mode] = clock
    return {"table": table, "trials": trials, "sweep": sweep, "undisturbed": frozen_rows, "info": info}


def run(cfg, out_dir: Path, *, registration: Path, grasp: Path | None, base_dir: Path = Path(".")) -> dict:
    """The ``hypothesis`` stage: the minimal Fig. 2 (``minimal_ramp.csv``, ``minimal_pulses.csv``,
    ``minimal_table.csv``, ``minimal_cones.csv``) and the hand experiment (``table.csv``,
    ``trials.csv``, ``sweep.csv``, ``undisturbed.csv``) with ``summary.json`` (docs/data.md)."""
    import pandas as pd

    from rich_ocp import minimal_fig2
    from rich_ocp.io import write_json
    from rich_ocp.progress import Progress
    from rich_ocp.sim.inputs import load_inputs

    hc = cfg.hypothesis
    t0 = time.perf_counter()
    inputs = load_inputs(cfg, registration, grasp, hc.path, base_dir)
    hold_plan(inputs.plan, float(hc.t_s), float(hc.t_s + hc.window_s))     # bad t_s: a one-line error first
    mini = minimal_fig2.run(hc.minimal)
    t_min = time.perf_counter() - t0
    with Progress(len(hc.modes) * len(hc.variants) * len(hc.directions), f"hypothesis {hc.path}") as prog:
        hand = experiment(cfg, inputs, progress=prog.update)
    for name, rows in (("minimal_ramp", mini["ramp"]), ("minimal_pulses", mini["pulses"]),
                       ("minimal_table", mini["table"]), ("minimal_cones", mini["cones"]), ("table", hand["table"]),
                       ("trials", hand["trials"]), ("sweep", hand["sweep"]), ("undisturbed", hand["undisturbed"])):
        # the undisturbed runs exactly (a frozen force is checked for constancy bit by bit)
        pd.DataFrame(rows).to_csv(out_dir / f"{name}.csv", index=False,
                                  float_format="%.17g" if name == "undisturbed" else "%.6g")
    summary = {
        "path": hc.path, "modes": list(hc.modes), "variants": list(hc.variants), "directions": list(hc.directions),
        "t_s": hc.t_s, "duration_s": hc.duration_s, "point": hc.point, "window_s": hc.window_s,
        "hold_mm": hc.hold_mm, "sweep_point": hc.sweep_point, "sweep_window_s": hc.sweep_window_s, "max_N": hc.max_N, "resolution_N": hc.resolution_N,
        "f_active_N": hand["info"]["f_active_N"], "undisturbed": hand["info"]["undisturbed"],
        "palm_line": hand["info"].get("palm_line", {}),
        "minimal": {r["case"]: {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                                for k, v in r.items() if k not in ("case",)} for r in mini["table"]},
        "max_pulse_N": {f"{r['mode']}/{r['variant']}/{r['direction']}": r["max_pulse_N"] for r in hand["table"]},
        "contacts_source": inputs.grasp.source, "trials": len(hand["trials"]),
        "timing_s": {"minimal": t_min, **hand["info"]["timing_s"]}, "wall_time_s": time.perf_counter() - t0,
    }
    write_json(out_dir / "summary.json", summary)
    log.info("hypothesis: %d trials in %.1f s", len(hand["trials"]), summary["wall_time_s"])
    return summary
