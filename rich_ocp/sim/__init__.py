"""The writing simulation in MuJoCo (Sec. IV): one stepping loop for the object mode, the
hand mode and the OCP replay.

Data flow (one way): :mod:`~rich_ocp.sim.inputs` (registration, grasp, plan) ->
:mod:`~rich_ocp.sim.scene` (the MuJoCo model and its sensors) -> a mode's
:class:`~rich_ocp.sim.actuation.Actuation` (:mod:`~rich_ocp.sim.object_mode`,
:mod:`~rich_ocp.sim.hand_mode`, :mod:`~rich_ocp.sim.replay`; shared environment models in
:mod:`~rich_ocp.sim.env`) -> :func:`rich_ocp.sim.loop.run` with its monitors, logging by name
(:mod:`~rich_ocp.sim.schema`) -> the stage's outputs (:mod:`~rich_ocp.sim.stage`). This
package imports nothing from :mod:`rich_ocp.ocp`.
"""

from __future__ import annotations

__all__ = ["simulate"]


def simulate(inputs, cfg, mode: str = "object", **kw):
    """Simulate ``inputs.plan`` in ``mode`` (``object`` or ``hand``); see the modes' ``simulate``."""
    if mode == "object":
        from rich_ocp.sim import object_mode

        return object_mode.simulate(inputs, cfg, **kw)
    if mode == "hand":
        from rich_ocp.sim import hand_mode

        return hand_mode.simulate(inputs, cfg, **kw)
    raise ValueError(f"mode {mode!r} is not one of: object, hand")
