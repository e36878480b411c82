"""The simulated plant where it differs from the model the controller plans with.

A :class:`Plant` changes the MuJoCo scene only (:func:`rich_ocp.sim.scene.build_scene`,
``plant=``); the controllers keep building their model from the nominal registration and
config (the LP's desired wrench and RICH, the OCP's problem, the replay's object-level
feedback). Its fields, each off by default (``Plant()`` builds the nominal scene):

* ``pen_mass_scale``: the pen's mass (and with it its inertia) times this;
* ``mu_scale``: the fingertips' friction coefficient (every hand geom and the pen barrel, as
  :func:`rich_ocp.model.hand.build_spec` sets them from ``friction.mu``) times this;
* ``pen_radius_delta_m``: the pen barrel's radius plus this (the inertia follows);
* ``tip_offset_m``: per writing finger (rows, registration order) a displacement of its
  fingertip sphere in its distal link's frame: the real contact is off the model's by it. The
  fingertip *site* stays where the model has it (the sphere centre that the joint encoders and
  the kinematic model would report); :func:`tip_offsets_along_axis` gives the offsets that
  move each contact along the pen's axis at a posture;
* ``torque_noise``: white noise on the writing joints' torques, standard deviation this
  fraction of the actuator limit, drawn per control step (held over it; seeded by ``seed``) and
  applied as MuJoCo's ``qfrc_applied`` on the joints by the actuation's hook
  (:meth:`Plant.attach`): the actuators' clipping does not remove it.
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

    def attach(self, act, scene) -> None:
        """Install the torque noise on the actuation ``act`` of ``scene`` (hand mode, replay): its
        hook sets ``qfrc_applied`` of the writing joints every control step, after any hook the
        actuation has (which keeps running, every step)."""
        if not float(self.torque_noise) > 0:
            return
        n, k0 = act.n_steps, int(act.k0)
        sigma = float(self.torque_noise) * float(scene.tau_limit)
        noise = np.random.default_rng(int(self.seed)).normal(0.0, sigma, (max(n, 1), len(scene.dadr)))
        dadr = np.asarray(scene.dadr, int)
        prev, every = act.hook, int(act.hook_every)

        def hook(k, data, state):
            if prev is not None and (every <= 1 or (k - k0) % every == 0):
                prev(k, data, state)
            data.qfrc_applied[dadr] = noise[min(max(k - k0, 0), len(noise) - 1)]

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
