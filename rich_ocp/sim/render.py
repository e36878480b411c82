"""Offscreen MuJoCo renders of a writing run: Fig. 6 stills and one mp4 per run (``MUJOCO_GL=egl``).

Input: a run's recorded poses ``<mode>_<variant>_frames.npz`` (``t`` [s] plan time, ``qpos``
(K, nq) at ~50 Hz, written by ``rich-ocp simulate`` beside the CSV) and its per-step CSV (the
actual tip ``tip_x..z`` at the control rate, for the ink).

* **Model**: the run's own scene (:func:`rich_ocp.sim.scene.build_scene`), so that ``qpos``
  fits it. With ``sim.object_hand: true`` object mode frames hold the fingers at the IK
  posture that follows the pen (the sim's own tracker), so the fingers are drawn posed by IK;
  they do not touch anything in that mode (by default object mode's scene has no fingers).
* **Ink** (:func:`ink_trace`): the pen-tip positions of the CSV rows whose tip is within
  ``touch_mm`` of the paper plane (the top face of the ``paper`` box geom, i.e. where the tip
  actually touches), projected onto that plane, lifted ``lift_mm`` above it and thinned to
  one point per ``spacing_mm`` of path; each contiguous touching run is one polyline. Drawn as
  thin dark capsules added to ``scene.geoms`` (``mjv_initGeom`` + ``mjv_connector``); a frame
  shows the ink written up to its time.
* **Camera** (:func:`writing_camera`): a free camera looking at the registered tip from the
  pen's side of the paper (the paper normal points towards the pen), direction
  ``cos(el)·(a n + b l) + sin(el)·up`` mixed from the paper normal ``n``, a lateral axis ``l``
  in the paper plane and the world ``z`` (the fingers' direction), so hand, pen and paper are
  all in view. A camera on the far side of ``n`` would look through the paper.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rich_ocp.model.registration import Registration

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Camera", "InkTrace", "ink_trace", "writing_camera", "scene_model", "paper_plane",
           "Renderer", "frame_indices", "write_video", "project"]

INK_RGBA = np.array([0.05, 0.05, 0.35, 1.0], np.float32)


@dataclass(frozen=True)
class Camera:
    """A free camera: ``lookat`` [m], ``distance`` [m], ``azimuth``/``elevation`` [deg]
    (MuJoCo's convention: world ``z`` up, azimuth in the ``xy`` plane)."""

    lookat: tuple
    distance: float = 0.25
    azimuth: float = 180.0
    elevation: float = -20.0

    @classmethod
    def looking_from(cls, lookat, direction, distance: float) -> "Camera":
        """The camera at ``lookat + distance · direction`` looking at ``lookat``."""
        d = np.asarray(direction, float)
        d = d / np.linalg.norm(d)
        fwd = -d
        az = math.degrees(math.atan2(fwd[1], fwd[0]))
        el = math.degrees(math.asin(max(-1.0, min(1.0, fwd[2]))))
        return cls(tuple(float(x) for x in lookat), float(distance), az, el)

    @property
    def position(self) -> np.ndarray:
        az, el = math.radians(self.azimuth), math.radians(self.elevation)
        fwd = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        return np.asarray(self.lookat, float) - self.distance * fwd

    def mjv(self):
        import mujoco

        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = self.lookat
        cam.distance, cam.azimuth, cam.elevation = self.distance, self.azimuth, self.elevation
        return cam


def writing_camera(reg: Registration, *, normal_w: float = 1.0, lateral_w: float = 0.9, up_w: float = 0.35,
                   distance: float = 0.25, lookat=None) -> Camera:
    """Camera on the pen's side of the paper (see the module docstring).

    The lateral axis ``l`` is the pen axis projected onto the paper plane, turned by 90° about
    ``n`` (so the pen is seen from its side, not end-on); ``up`` is world ``z``."""
    n = np.asarray(reg.paper_normal, float)
    n = n / np.linalg.norm(n)
    z = np.asarray(reg.pen_axis, float)
    zp = z - (z @ n) * n
    lat = np.cross(n, zp / np.linalg.norm(zp))
    up = np.array([0.0, 0.0, 1.0])
    horiz = normal_w * n + lateral_w * lat
    d = horiz / np.linalg.norm(horiz) + up_w * up
    target = np.asarray(reg.pen_tip, float) if lookat is None else np.asarray(lookat, float)
    return Camera.looking_from(target, d, distance)


def paper_plane(model) -> tuple[np.ndarray, np.ndarray]:
    """(point on the paper's top face, unit normal towards the pen) of the ``paper`` box geom."""
    import mujoco

    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    g = model.geom("paper").id
    R = d.geom_xmat[g].reshape(3, 3)
    n = R[:, 2].copy()
    return d.geom_xpos[g] + model.geom_size[g, 2] * n, n


@dataclass(frozen=True)
class InkTrace:
    """Ink polylines: ``t`` (M,) plan time of each point, ``xyz`` (M, 3) world [m] on the paper
    (lifted), ``start`` (M,) True where a new polyline begins."""

    t: np.ndarray
    xyz: np.ndarray
    start: np.ndarray

    def segments(self, t_max: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """(from, to) (S, 3) of the segments written up to ``t_max``."""
        k = np.flatnonzero((~self.start[1:]) & (self.t[1:] <= t_max)) + 1
        return self.xyz[k - 1], self.xyz[k]


def ink_trace(t, tips, plane_point, normal, *, touch_mm: float = 0.3, lift_mm: float = 0.15,
              spacing_mm: float = 0.3, touch_plane=None) -> InkTrace:
    """The ink left by the tip positions ``tips`` (N, 3) at times ``t`` (see the module docstring).

    ``plane_point`` is on the paper's top face (the ink is drawn ``lift_mm`` above it);
    ``touch_plane`` (default: the same point) is a point of the plane the tip point reaches when
    the pen touches the paper: the writing plane through the registered tip
    (``registration.json`` ``paper_origin``), which lies above the face by the tip sphere's
    ``r_t (1 - z_o . n)`` (see :func:`rich_ocp.model.hand.paper_surface_origin`)."""
    t = np.asarray(t, float)
    tips = np.asarray(tips, float)
    n = np.asarray(normal, float)
    h = (tips - plane_point) @ n
    h_touch = h if touch_plane is None else (tips - np.asarray(touch_plane, float)) @ n
    touch = np.isfinite(h_touch) & (h_touch <= touch_mm * 1e-3)
    on = tips - np.outer(h, n) + lift_mm * 1e-3 * n
    ts, ps, ss = [], [], []
    k, N = 0, len(t)
    while k < N:
        if not touch[k]:
            k += 1
            continue
        j = k
        while j < N and touch[j]:
            j += 1
        last = on[k]
        ts.append(t[k]); ps.append(on[k]); ss.append(True)
        for i in range(k + 1, j):
            if np.linalg.norm(on[i] - last) >= spacing_mm * 1e-3 or i == j - 1:
                ts.append(t[i]); ps.append(on[i]); ss.append(False)
                last = on[i]
        k = j
    if not ts:
        return InkTrace(np.zeros(0), np.zeros((0, 3)), np.zeros(0, bool))
    return InkTrace(np.array(ts), np.array(ps), np.array(ss))


def scene_model(mode: str, desc, reg: Registration, cfg):
    """The MuJoCo model of the run's scene (object or hand mode), whose qpos the frames hold."""
    if mode not in ("object", "hand"):
        raise ValueError(f"render: mode {mode!r} is not one of ['object', 'hand']")
    from rich_ocp.sim.scene import build_scene

    return build_scene(desc, reg, cfg, mode).model


def project(model, data, camera: Camera, points, width: int, height: int) -> np.ndarray:
    """Pixel coordinates (M, 2) (column, row) of world ``points`` seen by ``camera``
    (MuJoCo's free-camera perspective: vertical field of view ``model.vis.global_.fovy``)."""
    fwd = np.asarray(camera.lookat, float) - camera.position
    fwd /= np.linalg.norm(fwd)
    up0 = np.array([0.0, 0.0, 1.0])
    right = np.cross(fwd, up0)
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    rel = np.asarray(points, float) - camera.position
    zc = rel @ fwd
    f = 0.5 * height / math.tan(math.radians(model.vis.global_.fovy) / 2)
    col = width / 2 + f * (rel @ right) / zc
    row = height / 2 - f * (rel @ up) / zc
    return np.column_stack([col, row])


class Renderer:
    """Offscreen renderer of one scene with the ink overlay (a context manager)."""

    def __init__(self, model, width: int = 640, height: int = 480, ink_radius: float = 0.0004,
                 max_geom: int = 20000, *, shadows: bool = True, reflections: bool = True,
                 geom_slices: int | None = None):
        """``shadows``/``reflections`` off and fewer ``geom_slices`` (tessellation of round
        geoms) make software (EGL/llvmpipe) rendering several times faster: the config's
        ``render`` block sets them for the videos."""
        import mujoco

        self.mj = mujoco
        self.model = model
        if geom_slices is not None:
            model.vis.quality.numslices = int(geom_slices)
            model.vis.quality.numstacks = max(2, int(geom_slices) // 2)
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
        self.width, self.height = width, height
        self.data = mujoco.MjData(model)
        self.r = mujoco.Renderer(model, height, width, max_geom=max_geom)
        self.r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(shadows)
        self.r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = bool(reflections)
        self.ink_radius = ink_radius
        self.opt = mujoco.MjvOption()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        self.r.close()

    def render(self, qpos, camera: Camera, ink: InkTrace | None = None, t_max: float = np.inf) -> np.ndarray:
        """RGB image (height, width, 3) of ``qpos`` with the ink written up to ``t_max``."""
        mj = self.mj
        d = self.data
        d.qpos[:] = qpos
        mj.mj_forward(self.model, d)
        self.r.update_scene(d, camera=camera.mjv(), scene_option=self.opt)
        scn = self.r.scene
        if ink is not None and len(ink.t):
            a, b = ink.segments(t_max)
            room = scn.maxgeom - scn.ngeom
            if len(a) > room:
                raise RuntimeError(f"render: {len(a)} ink segments exceed the scene's free geoms ({room})")
            for p, q in zip(a, b):
                g = scn.geoms[scn.ngeom]
                mj.mjv_initGeom(g, mj.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                                INK_RGBA)
                mj.mjv_connector(g, mj.mjtGeom.mjGEOM_CAPSULE, self.ink_radius, p, q)
                scn.ngeom += 1
        return self.r.render().copy()


def frame_indices(frames_t, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(video times, index of the recorded frame at or just before each) at ``fps``."""
    ft = np.asarray(frames_t, float)
    tv = np.arange(ft[0], ft[-1] + 1e-9, 1.0 / fps)
    idx = np.clip(np.searchsorted(ft, tv + 1e-9, side="right") - 1, 0, len(ft) - 1)
    return tv, idx


def write_video(path: Path, renderer: Renderer, frames_t, frames_qpos, camera: Camera, ink: InkTrace,
                fps: float = 30.0) -> int:
    """An mp4 (H.264 via imageio-ffmpeg) of the recorded poses with the growing ink; frame count."""
    import imageio.v2 as imageio

    tv, idx = frame_indices(frames_t, fps)
    w = imageio.get_writer(str(path), format="FFMPEG", mode="I", fps=fps, codec="libx264",
                           quality=7, pixelformat="yuv420p", macro_block_size=16)
    try:
        for t, i in zip(tv, idx):
            w.append_data(renderer.render(frames_qpos[i], camera, ink, t_max=t))
    finally:
        w.close()
    return len(tv)
