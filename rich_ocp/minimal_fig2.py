"""The paper's Fig. 2 in MuJoCo: one constant active force and a reaction, against two constant
active forces.

The paper (Sec. I): "unlike two constant active forces, one constant active force and one
reaction force can make equilibrium in spite of external disturbance unless its magnitude is
greater than that of the active force". The minimal model of that sentence:

* **the body**: a sphere (``minimal.radius``, ``minimal.mass``) that translates only (three slide
  joints). Every force of Fig. 2 passes through one line, so no moment acts; locking the
  rotation keeps MuJoCo's contact point, which sits half the penetration (µm) inside the
  surface, from giving an across-the-line force a lever that would roll the sphere.
* **reaction** case: a constant active force ``f_f = −|f_f| n`` presses the body against a fixed
  wall (an infinite plane with outward normal ``n = +x``); one point contact with friction
  ``minimal.mu`` (MuJoCo cone ``minimal.cone``, ``minimal.impratio``). The wall's force on the
  body is the reaction ``f_r``, measured by a contact sensor.
* **two_active** case: two constant active forces ``−|f_f| n`` and ``+|f_f| n`` on the same body,
  no wall, no contact.
* **the disturbance** ``f_e`` (applied as generalised forces on the slide joints, with the active
  forces, through :func:`mujoco.rollout.rollout`: MuJoCo's own open-loop stepping, no loop here)
  along the line of the forces (``unload``: ``+n``, away from the wall; ``load``: ``−n``, into it;
  ``along``: ``+n`` in the two-force case, which is symmetric) and across it (``across``: ``+y``);
  ramped slowly from 0 to ``ramp_to |f_f|`` over ``ramp_s``, and as pulses of ``pulse_s``.

Prediction (a rigid body, Coulomb friction with equal static and kinetic coefficients):

* with the reaction, along the line: ``f_r = |f_f| − f_e·n`` must stay ≥ 0, so equilibrium holds
  while the unloading component is below ``|f_f|`` (limit ratio 1), and for any magnitude in the
  loading direction (the reaction grows with the load: limit ∞);
* with the reaction, across the line: friction holds the tangential part while
  ``|f_e,t| ≤ μ f_r = μ (|f_f| − f_e·n)``; a purely tangential ``f_e`` is held up to ``μ |f_f|``
  (limit ratio ``μ``), and a loading component raises that limit, an unloading one lowers it;
* with two active forces there is no reaction: the active forces cancel whatever the body does,
  so any net ``f_e`` accelerates it, ``a = f_e / m`` (limit ratio 0, along and across).

Beyond its limit ``L`` the body moves with ``m a = f_e − L |f_f|`` (the wall's reaction is 0 and
the active force pulls back once the contact opens; sliding friction is ``μ |f_f|``); from that
the predicted displacement of the ramp (``x = ḟ (t − t*)³ / 6m`` from the time ``t*`` at which
``f_e`` reaches ``L |f_f|``) and the peak displacement of a pulse (the excess ``e = f_e − L |f_f|``
acts for ``pulse_s``, then ``L |f_f|`` brakes the body; none with two active forces) follow in
closed form and are drawn over the measurement. "Held" is a displacement of at most
``hold_mm``; the measured break point of the ramp and the largest held pulse are compared with
the predicted ones (the same threshold applied to the predicted curves).

Cones (``cone_study``, written as ``minimal_cones.csv``): MuJoCo's friction is a soft constraint,
so a body pressed against the wall *creeps* under a tangential force below ``μ |f_f|``. Measured
on this model (1 s at 0.5, 0.9 and 0.99 μ|f_f|): pyramidal 0.8–3.2 mm/s, elliptic with impratio 1
0.65–1.3 mm/s, 10: 0.065–0.13 mm/s, 100: 0.0065–0.013 mm/s; the break at μ|f_f| is sharp in every
case. The default is elliptic with impratio 100 (the hand mode's contacts): its creep over the
whole ramp stays far below ``hold_mm``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["CASES", "Case", "build_model", "predicted_limit", "ramp_prediction", "pulse_prediction",
           "constant", "ramp", "pulses", "cone_study", "summary_table", "run"]


@dataclass(frozen=True)
class Case:
    """One experiment: ``config`` (``reaction`` | ``two_active``) and the disturbance's direction."""

    config: str
    direction: str
    unit: tuple[float, float, float]

    @property
    def name(self) -> str:
        return f"{self.config}/{self.direction}"


CASES = (
    Case("reaction", "unload", (1.0, 0.0, 0.0)),
    Case("reaction", "load", (-1.0, 0.0, 0.0)),
    Case("reaction", "across", (0.0, 1.0, 0.0)),
    Case("two_active", "along", (1.0, 0.0, 0.0)),
    Case("two_active", "across", (0.0, 1.0, 0.0)),
)
"""The cases of the figure and the table, in order."""

CONE_SETTINGS = (("pyramidal", 1.0), ("elliptic", 1.0), ("elliptic", 10.0), ("elliptic", 100.0))
CONE_RATIOS = (0.5, 0.9, 0.99, 1.01)


def build_model(mc, *, wall: bool, cone: str | None = None, impratio: float | None = None):
    """The MuJoCo model (MjSpec): the sphere on three slide joints at ``x = radius`` and, with
    ``wall``, the fixed plane ``x = 0`` it touches, with a contact sensor ``wall`` (the wall's
    force on the body, world frame). No gravity."""
    import mujoco

    from rich_ocp.sim.scene import SOLIMP, contact_sensor

    cone = mc.cone if cone is None else cone
    spec = mujoco.MjSpec()
    spec.option.timestep = float(mc.timestep)
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    spec.option.impratio = float(mc.impratio if impratio is None else impratio)
    w = spec.worldbody.add_geom()
    w.name = "wall"
    w.type = mujoco.mjtGeom.mjGEOM_PLANE
    w.size = [0.0, 0.0, 1.0]
    w.quat = [math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0]     # plane normal z -> +x
    b = spec.worldbody.add_body()
    b.name = "body"
    b.pos = [float(mc.radius), 0.0, 0.0]
    for axis, name in zip(np.eye(3), "xyz"):
        j = b.add_joint()
        j.name = f"slide_{name}"
        j.type = mujoco.mjtJoint.mjJNT_SLIDE
        j.axis = axis
    g = b.add_geom()
    g.name = "ball"
    g.type = mujoco.mjtGeom.mjGEOM_SPHERE
    g.size = [float(mc.radius), 0.0, 0.0]
    g.mass = float(mc.mass)
    for geom in (w, g):
        geom.friction = [float(mc.mu), 0.0, 0.0]
        geom.condim = 3
        geom.solref = [float(mc.contact_timeconst), 1.0]
        geom.solimp = list(SOLIMP)
    if not wall:
        w.contype, w.conaffinity = 0, 0
    contact_sensor(spec, "wall", ("geom", "wall"), ("geom", "ball"), "force", "netforce")
    return spec.compile()


def active_forces(config: str, F: float) -> np.ndarray:
    """The constant active forces of ``config`` (rows, world frame)."""
    n = np.array([1.0, 0.0, 0.0])
    if config == "reaction":
        return np.array([-F * n])
    if config == "two_active":
        return np.array([-F * n, F * n])
    raise ValueError(f"config {config!r} is not one of: reaction, two_active")


def _rollout(model, forces: np.ndarray):
    """Positions (nbatch, nstep, 3) and the wall's force (nbatch, nstep, 3) after each step of
    the generalised forces ``forces`` (nbatch, nstep, 3), from the body at rest touching the
    wall."""
    import mujoco
    from mujoco import rollout

    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    x0 = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, d, x0, spec)
    state, sens = rollout.rollout(model, d, x0[None], np.ascontiguousarray(forces, float),
                                  control_spec=int(mujoco.mjtState.mjSTATE_QFRC_APPLIED))
    iq = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)       # qpos follows the time
    return state[:, :, iq:iq + 3], sens[:, :, 0:3]


def _forces(case: Case, mc, magnitudes: np.ndarray, n_settle: int, profile: np.ndarray) -> np.ndarray:
    """(nbatch, n_settle + len(profile), 3): the active forces throughout, plus
    ``magnitude · profile(t) · unit`` after the settling steps."""
    F = float(mc.force_N)
    act = active_forces(case.config, F).sum(axis=0)
    n = n_settle + len(profile)
    out = np.empty((len(magnitudes), n, 3))
    out[:] = act
    out[:, n_settle:, :] += (np.asarray(magnitudes, float)[:, None, None] * profile[None, :, None]
                             * np.asarray(case.unit)[None, None, :])
    return out


def _displacement(pos: np.ndarray, n_settle: int) -> np.ndarray:
    """|x(t) − x(settled)| [m] (nbatch, nstep − n_settle), from the last settling step."""
    ref = pos[:, n_settle - 1:n_settle, :] if n_settle > 0 else pos[:, :1, :]
    return np.linalg.norm(pos[:, n_settle:, :] - ref, axis=2)


def predicted_limit(case: Case, mu: float) -> float:
    """The largest ``|f_e| / |f_f|`` held in equilibrium (inf: any)."""
    if case.config == "two_active":
        return 0.0
    return {"unload": 1.0, "load": math.inf, "across": float(mu)}[case.direction]


def ramp_prediction(case: Case, mc, ratio: np.ndarray) -> np.ndarray:
    """Predicted displacement [m] of the rigid body when ``f_e`` has ramped to ``ratio · |f_f|``."""
    F, m = float(mc.force_N), float(mc.mass)
    L = predicted_limit(case, mc.mu)
    rate = float(mc.ramp_to) * F / float(mc.ramp_s)                 # N/s
    dt = np.maximum(0.0, (np.asarray(ratio, float) - L) * F / rate) if math.isfinite(L) else np.zeros_like(ratio)
    return rate * dt ** 3 / (6.0 * m)


def pulse_prediction(case: Case, mc, ratio: np.ndarray) -> np.ndarray:
    """Predicted peak displacement [m] within ``window_s`` of a pulse of ``ratio · |f_f|`` for
    ``pulse_s``: the excess over the limit accelerates the body, then the limit force brakes it
    (none with two active forces)."""
    F, m, T, W = float(mc.force_N), float(mc.mass), float(mc.pulse_s), float(mc.window_s)
    L = predicted_limit(case, mc.mu)
    r = np.asarray(ratio, float)
    if not math.isfinite(L):
        return np.zeros_like(r)
    e = np.maximum(0.0, (r - L) * F)                                 # excess force
    a1 = e / m
    x1, v1 = 0.5 * a1 * T * T, a1 * T
    if L == 0.0:
        return x1 + v1 * (W - T)
    a2 = L * F / m
    t_stop = np.minimum(v1 / a2, W - T)
    return x1 + v1 * t_stop - 0.5 * a2 * t_stop ** 2


def _first_crossing(x: np.ndarray, value: np.ndarray, limit: float) -> float:
    """``value`` at the first sample where ``x > limit`` (NaN: never)."""
    i = np.flatnonzero(x > limit)
    return float(value[i[0]]) if i.size else float("nan")


def _largest_held(x: np.ndarray, value: np.ndarray, limit: float) -> float:
    """The largest ``value`` below the first one not held (all held: the last)."""
    bad = np.flatnonzero(x > limit)
    if not bad.size:
        return float(value[-1])
    return float(value[bad[0] - 1]) if bad[0] > 0 else float("nan")


def constant(mc, case: Case, ratios, duration_s: float, *, cone: str | None = None,
             impratio: float | None = None) -> dict[str, np.ndarray]:
    """A constant ``f_e = ratio · |f_f|`` for ``duration_s`` after settling, one run per ratio:
    ``t`` (from the disturbance's start), ``disp`` [m] (nbatch, nstep) and ``reaction`` [N] (the
    wall's force, nbatch, nstep, 3)."""
    model = build_model(mc, wall=case.config == "reaction", cone=cone, impratio=impratio)
    dt = float(mc.timestep)
    n_settle = max(1, int(round(float(mc.settle_s) / dt)))
    n = max(1, int(round(duration_s / dt)))
    ratios = np.atleast_1d(np.asarray(ratios, float))
    pos, sens = _rollout(model, _forces(case, mc, ratios * float(mc.force_N), n_settle, np.ones(n)))
    return {"t": (np.arange(n) + 1) * dt, "disp": _displacement(pos, n_settle), "reaction": sens[:, n_settle:, :]}


def ramp(mc, case: Case) -> dict[str, np.ndarray]:
    """The slow ramp ``f_e = ramp_to |f_f| t / ramp_s``: per step ``t``, ``ratio``, ``disp`` [m],
    ``normal`` and ``tangential`` [N] (the wall's force along ``n`` and across)."""
    model = build_model(mc, wall=case.config == "reaction")
    dt = float(mc.timestep)
    n_settle = max(1, int(round(float(mc.settle_s) / dt)))
    n = int(round(float(mc.ramp_s) / dt))
    t = (np.arange(n) + 1) * dt
    profile = float(mc.ramp_to) * t / float(mc.ramp_s)
    pos, sens = _rollout(model, _forces(case, mc, np.array([float(mc.force_N)]), n_settle, profile))
    r = sens[0, n_settle:, :]
    return {"t": t, "ratio": profile, "disp": _displacement(pos, n_settle)[0], "normal": r[:, 0],
            "tangential": np.linalg.norm(r[:, 1:], axis=1)}


def pulses(mc, case: Case) -> dict[str, np.ndarray]:
    """Pulses of ``ratio |f_f|`` (``pulse_points`` ratios from 0 to ``pulse_to``) for
    ``pulse_s``, each followed to ``window_s``: ``ratio``, ``peak`` and ``final`` displacement [m]."""
    model = build_model(mc, wall=case.config == "reaction")
    dt = float(mc.timestep)
    n_settle = max(1, int(round(float(mc.settle_s) / dt)))
    n = int(round(float(mc.window_s) / dt))
    profile = np.zeros(n)
    profile[:max(1, int(round(float(mc.pulse_s) / dt)))] = 1.0
    ratio = np.linspace(0.0, float(mc.pulse_to), int(mc.pulse_points))
    pos, _ = _rollout(model, _forces(case, mc, ratio * float(mc.force_N), n_settle, profile))
    disp = _displacement(pos, n_settle)
    return {"ratio": ratio, "peak": disp.max(axis=1), "final": disp[:, -1]}


def cone_study(mc) -> list[dict]:
    """Creep and break of the reaction case across the line, per friction cone and impratio
    (:data:`CONE_SETTINGS`): a constant tangential ``f_e`` of each of :data:`CONE_RATIOS` times
    ``μ |f_f|`` for 1 s; the displacement after 1 s and the mean speed over its last half."""
    case = next(c for c in CASES if c.name == "reaction/across")
    rows = []
    for cone, imp in CONE_SETTINGS:
        res = constant(mc, case, np.array(CONE_RATIOS) * float(mc.mu), 1.0, cone=cone, impratio=imp)
        half = len(res["t"]) // 2
        for k, q in enumerate(CONE_RATIOS):
            d = res["disp"][k]
            rows.append({"cone": cone, "impratio": imp, "ratio_of_mu_f": q, "disp_1s_mm": d[-1] * 1e3,
                         "creep_mm_s": (d[-1] - d[half]) / (res["t"][-1] - res["t"][half]) * 1e3})
    return rows


def summary_table(mc, ramps: dict, pulse: dict) -> list[dict]:
    """One row per case: the predicted limit, and the ramp's break point and the largest held
    pulse, measured and predicted (the same ``hold_mm`` applied to both)."""
    hold = float(mc.hold_mm) * 1e-3
    rows = []
    for c in CASES:
        r, p = ramps[c.name], pulse[c.name]
        L = predicted_limit(c, mc.mu)
        rows.append({
            "case": c.name, "config": c.config, "direction": c.direction,
            "predicted_limit": L,
            "ramp_break_measured": _first_crossing(r["disp"], r["ratio"], hold),
            "ramp_break_predicted": _first_crossing(ramp_prediction(c, mc, r["ratio"]), r["ratio"], hold),
            "pulse_held_measured": _largest_held(p["peak"], p["ratio"], hold),
            "pulse_held_predicted": _largest_held(pulse_prediction(c, mc, p["ratio"]), p["ratio"], hold),
            "max_disp_held_mm": float(np.max(r["disp"][r["ratio"] <= min(L, float(mc.ramp_to))] * 1e3,
                                          initial=0.0)),
        })
    return rows


def run(mc) -> dict:
    """The whole minimal Fig. 2: ``ramp`` and ``pulses`` rows (with the predictions), the
    summary ``table`` and the ``cones`` study, as lists of dicts (no I/O)."""
    ramps = {c.name: ramp(mc, c) for c in CASES}
    pulse = {c.name: pulses(mc, c) for c in CASES}
    every = max(1, int(round(1.0 / (float(mc.record_hz) * float(mc.timestep)))))
    ramp_rows, pulse_rows = [], []
    for c in CASES:
        r = ramps[c.name]
        pred = ramp_prediction(c, mc, r["ratio"])
        for k in range(every - 1, len(r["t"]), every):
            ramp_rows.append({"case": c.name, "config": c.config, "direction": c.direction, "t": r["t"][k],
                              "ratio": r["ratio"][k], "disp_mm": r["disp"][k] * 1e3, "pred_disp_mm": pred[k] * 1e3,
                              "normal_N": r["normal"][k], "tangential_N": r["tangential"][k]})
        p = pulse[c.name]
        pp = pulse_prediction(c, mc, p["ratio"])
        for k in range(len(p["ratio"])):
            pulse_rows.append({"case": c.name, "config": c.config, "direction": c.direction, "ratio": p["ratio"][k],
                               "peak_disp_mm": p["peak"][k] * 1e3, "final_disp_mm": p["final"][k] * 1e3,
                               "pred_peak_mm": pp[k] * 1e3})
    return {"ramp": ramp_rows, "pulses": pulse_rows, "table": summary_table(mc, ramps, pulse),
            "cones": cone_study(mc)}
