"""The simulated plant where it differs from the model the controller plans with.

A :class:`Plant` changes the MuJoCo scene only (:func:`rich_ocp.sim.scene.build_scene`,
``plant=``); the controllers keep building their model from the nominal registration and
config (the LP's desired wrench and RICH, the OCP's problem, the replay's object-level
feedback). Its fields, each off by default (``Plant()`` builds the nominal scene):

* ``pen_mass_scale``: the pen's mass (and with it its inertia) times this;
* ``mu_scale``: the fingertips' friction coefficient (every hand geom and the pen barrel, as
  :func:`rich_ocp.model.hand.build_spec` sets them from ``friction.mu``) times this;
* ``pen_radius_delta_m``: the pen barrel's radius plus this (the inertia follows). The OCP
  replay and the MPC start (:func:`rich_ocp.sim.replay.prepare`) with the fingertips
  ``sim.hand.initial_gap_mm`` off the plant's barrel, radially out from the planned contacts,
  as a grasp closes until contact: started on the model's barrel, 0.5 mm inside the plant's,
  the fingertips' penetration shot the pen out at t ≈ 0.06 s, before the plan acted. Their
  plans keep the model's radius. The LP's hand mode starts at its grasp posture on the model's
  barrel (:func:`rich_ocp.sim.hand_mode.initial_state`) and ramps its grip in; it holds so;
* ``tip_offset_m``: per writing finger (rows, registration order) a displacement of its
  fingertip sphere in its distal link's frame: the real contact is off the model's by it. The
  fingertip *site* stays where the model has it (the sphere centre that the joint encoders and
  the kinematic model would report); :func:`tip_offsets_along_axis` gives the offsets that
  move each contact along the pen's axis at a posture;
* ``torque_noise``: white noise on the writing joints' torques, standard deviation this
  fraction of the actuator limit, drawn per control step (held over it; seeded by ``seed``) and
  applied as MuJoCo's ``qfrc_applied`` on the joints by the actuation's hook
  (:meth:`Plant.attach`): the actuators' clipping does not remove it;
* ``pulse_N``: an external force on the pen (world frame, N) from plan time ``pulse_t0_s`` for
  ``pulse_duration_s``, at the pen's tip as simulated (``pulse_point: tip``) or its centre of
  mass (``com``): the disturbance stage's pulse (:mod:`rich_ocp.study.disturbance`) applied
  the same way to every controller, as ``qfrc_applied`` on the pen's free joint
  (``mj_applyFT``) by the actuation's hook; no controller is told of it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

__all__ = ["Plant", "tip_offsets_along_axis"]


@dataclass(frozen=True)
class Plant:
    """How the simulated plant differs from the controller's model (see the module docstring)."""

    pen_mass_scale: float = 1.0
    mu_scale: float = 1.0
    pen_radius_delta_m: float = 0.0
    tip_offset_m: tuple[tuple[float, float, float], ...] | None = None
    torque_noise: float = 0.0
    pulse_N: tuple[float, float, float] | None = None
    pulse_t0_s: float = 0.0
    pulse_duration_s: float = 0.0
    pulse_point: str = "tip"
    seed: int = 0

    def __post_init__(self):
        for key, lo in (("pen_mass_scale", 0.0), ("mu_scale", 0.0)):
            if not float(getattr(self, key)) > lo:
                raise ValueError(f"plant.{key} = {getattr(self, key)}: allowed values are > {lo:g}")
        if not float(self.torque_noise) >= 0.0:
            raise ValueError(f"plant.torque_noise = {self.torque_noise}: allowed values are >= 0")
        if self.tip_offset_m is not None and np.shape(self.tip_offset_m) != (3, 3):
            raise ValueError(f"plant.tip_offset_m has shape {np.shape(self.tip_offset_m)}: allowed: (3, 3), one "
                             "offset per writing finger")
        if self.pulse_N is not None and np.shape(self.pulse_N) != (3,):
            raise ValueError(f"plant.pulse_N has shape {np.shape(self.pulse_N)}: allowed: (3,), a force in the world frame")
        if self.pulse_point not in ("tip", "com"):
            raise ValueError(f"plant.pulse_point = {self.pulse_point!r}: allowed values are tip, com")
        if not float(self.pulse_duration_s) >= 0.0:
            raise ValueError(f"plant.pulse_duration_s = {self.pulse_duration_s}: allowed values are >= 0")

    @property
    def nominal(self) -> bool:
        return self == Plant(seed=self.seed)

    def pen(self, pen):
        """The plant's :class:`rich_ocp.model.hand.PenPlacement` from the model's."""
        return dataclasses.replace(pen, mass=float(pen.mass) * float(self.pen_mass_scale),
                                   radius=float(pen.radius) + float(self.pen_radius_delta_m))

    def friction(self, mu: float) -> float:
        return float(mu) * float(self.mu_scale)

    def apply(self, spec, fingers) -> None:
        """Move the writing fingers' tip spheres (``tip_offset_m``) in the spec before it compiles."""
        if self.tip_offset_m is None:
            return
        for f, off in zip(fingers, np.asarray(self.tip_offset_m, float)):
            g = spec.geom(f"{f}_tip")
            g.pos = np.asarray(g.pos, float) + off

    def attach(self, act, scene, dt: float | None = None) -> None:
        """Install the torque noise and the pulse on the actuation ``act`` of ``scene`` (hand
        mode, replay, MPC): its hook sets ``qfrc_applied`` of the writing joints (noise) and of
        the pen's free joint (pulse) every control step, after any hook the actuation has (which
        keeps running, every step). Plan time is ``k · dt`` at control step ``k`` (the settling
        steps are ``k < 0``), ``dt`` the control period (needed for the pulse)."""
        noisy = float(self.torque_noise) > 0
        pulsed = self.pulse_N is not None and float(self.pulse_duration_s) > 0
        if not (noisy or pulsed):
            return
        import mujoco

        n, k0 = act.n_steps, int(act.k0)
        dadr = np.asarray(scene.dadr, int)
        if noisy:
            sigma = float(self.torque_noise) * float(scene.tau_limit)
            noise = np.random.default_rng(int(self.seed)).normal(0.0, sigma, (max(n, 1), len(dadr)))
        if pulsed:
            model = scene.model
            if dt is None or not float(dt) > 0:
                raise ValueError("Plant.attach: a pulse needs the control period dt")
            F = np.asarray(self.pulse_N, float)
            pen_dofs = slice(int(scene.pen_dadr), int(scene.pen_dadr) + 6)
            qfrc = np.zeros(model.nv)
            zero3 = np.zeros(3)
        t0, t1 = float(self.pulse_t0_s), float(self.pulse_t0_s) + float(self.pulse_duration_s)
        prev, every = act.hook, int(act.hook_every)

        def hook(k, data, state):
            if prev is not None and (every <= 1 or (k - k0) % every == 0):
                prev(k, data, state)
            if noisy:
                data.qfrc_applied[dadr] = noise[min(max(k - k0, 0), len(noise) - 1)]
            if pulsed:
                t = k * float(dt)
                on = t0 - 1e-12 <= t < t1 - 1e-12
                qfrc[:] = 0.0
                if on:
                    point = (data.site_xpos[scene.pen_tip_site] if self.pulse_point == "tip"
                             else data.xipos[scene.pen_body])
                    mujoco.mj_applyFT(model, data, F, zero3, np.asarray(point, float), int(scene.pen_body), qfrc)
                data.qfrc_applied[pen_dofs] = qfrc[pen_dofs]

        act.hook, act.hook_every = hook, 1


def tip_offsets_along_axis(scene, data, distance_m: float) -> tuple:
    """Per writing finger the offset, in its distal link's frame at the posture of ``data``
    (positions computed), that moves its fingertip sphere ``distance_m`` along the pen's axis
    (towards the back end when positive): the contact moves along the pen, at the same distance
    from its axis."""
    R_pen = np.asarray(data.xmat[scene.pen_body], float).reshape(3, 3)
    d = float(distance_m) * R_pen[:, 2]
    out = []
    for b in scene.distal_body:
        R = np.asarray(data.xmat[int(b)], float).reshape(3, 3)
        out.append(tuple(float(v) for v in R.T @ d))
    return tuple(out)
