"""Offscreen MuJoCo renders of a hand-mode run (Fig. 6, videos); ``MUJOCO_GL=egl``.

Replays the qpos snapshots a run recorded (``<mode>_<variant>_frames.npz``: ``t``,
``qpos``) in the hand-mode scene and draws the ink trace (the pen-tip positions of the
snapshots so far while the tip touched the paper) as small dark spheres added to
``scene.geoms`` with ``mjv_initGeom``. Fixed free camera looking at the paper, the pen and
the hand.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Camera", "render_frames"]


class Camera:
    """A fixed free camera: ``lookat`` [m], ``distance`` [m], ``azimuth``/``elevation`` [deg]."""

    def __init__(self, lookat, distance=0.32, azimuth=200.0, elevation=-35.0):
        self.lookat, self.distance = np.asarray(lookat, float), float(distance)
        self.azimuth, self.elevation = float(azimuth), float(elevation)

    def mjv(self):
        import mujoco

        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = self.lookat
        cam.distance, cam.azimuth, cam.elevation = self.distance, self.azimuth, self.elevation
        return cam


def render_frames(model, qpos: np.ndarray, *, camera: Camera, pen_tip_site: str = "pen_tip",
                  paper_normal=None, paper_origin=None, width: int = 640, height: int = 480,
                  every: int = 1, ink_radius: float = 0.0006, touch_mm: float = 0.3):
    """Yield RGB images (height, width, 3) for ``qpos[::every]`` with the ink trace so far."""
    import mujoco

    d = mujoco.MjData(model)
    sid = model.site(pen_tip_site).id
    renderer = mujoco.Renderer(model, height, width)
    cam = camera.mjv()
    ink = []
    n = np.asarray(paper_normal, float) if paper_normal is not None else None
    o = np.asarray(paper_origin, float) if paper_origin is not None else None
    try:
        for k, q in enumerate(qpos):
            d.qpos[:] = q
            mujoco.mj_forward(model, d)
            tip = d.site_xpos[sid].copy()
            if n is None or float((tip - o) @ n) < touch_mm * 1e-3:
                ink.append(tip)
            if k % every:
                continue
            renderer.update_scene(d, camera=cam)
            scn = renderer.scene
            for p in ink[-(scn.maxgeom - scn.ngeom - 1):]:
                if scn.ngeom >= scn.maxgeom:
                    break
                mujoco.mjv_initGeom(scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE,
                                    np.array([ink_radius, 0, 0]), p, np.eye(3).ravel(),
                                    np.array([0.05, 0.05, 0.1, 1.0], np.float32))
                scn.ngeom += 1
            yield renderer.render().copy()
    finally:
        renderer.close()
