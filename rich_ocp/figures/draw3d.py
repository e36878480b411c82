"""Draw MuJoCo model geometry (boxes, capsules, spheres, cylinders) on matplotlib 3-D axes.

Everything is drawn from the compiled model and its data (``geom_xpos``, ``geom_xmat``,
``geom_size``), so the figures show exactly the simulated geometry. Axes are in mm.
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

MM = 1000.0


def sphere(ax, c, r, color, alpha, n=10):
    """A sphere of radius ``r`` [m] at ``c`` [m] (``n`` meridians)."""
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n // 2 + 1))
    x = c[0] + r * np.cos(u) * np.sin(v)
    y = c[1] + r * np.sin(u) * np.sin(v)
    z = c[2] + r * np.cos(v)
    ax.plot_surface(x * MM, y * MM, z * MM, color=color, alpha=alpha, linewidth=0, shade=True)


def cylinder(ax, a, b, r, color, alpha, n=14):
    """The side of a cylinder of radius ``r`` [m] from ``a`` to ``b`` [m] (``n`` facets)."""
    axis = b - a
    L = np.linalg.norm(axis)
    if L < 1e-12:
        return
    z = axis / L
    ref = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(z, ref)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    t, s = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.array([0.0, 1.0]))
    pts = a[:, None, None] + axis[:, None, None] * s + r * (x[:, None, None] * np.cos(t) + y[:, None, None] * np.sin(t))
    ax.plot_surface(pts[0] * MM, pts[1] * MM, pts[2] * MM, color=color, alpha=alpha, linewidth=0, shade=True)


def _box(ax, c, R, hs, color, alpha):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * hs
    P = (c + corners @ R.T) * MM
    faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    ax.add_collection3d(Poly3DCollection([P[f] for f in faces], facecolor=color, alpha=alpha, edgecolor="k", linewidth=0.3))


def draw_geoms(ax, model, data, names: Iterable[str] | None = None, skip: Iterable[str] = (), alpha: float = 0.9, color_override=None):
    """Draw the model's geoms (optionally only ``names``, never ``skip``)."""
    import mujoco

    want = set(names) if names is not None else None
    skip = set(skip)
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if (want is not None and name not in want) or name in skip:
            continue
        c = data.geom_xpos[g]
        R = data.geom_xmat[g].reshape(3, 3)
        size = model.geom_size[g]
        color = color_override if color_override is not None else model.geom_rgba[g][:3]
        t = int(model.geom_type[g])
        if t == mujoco.mjtGeom.mjGEOM_SPHERE:
            sphere(ax, c, size[0], color, alpha)
        elif t in (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER)):
            a = c - R[:, 2] * size[1]
            b = c + R[:, 2] * size[1]
            cylinder(ax, a, b, size[0], color, alpha)
            if t == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
                sphere(ax, b, size[0], color, alpha, n=8)
        elif t == mujoco.mjtGeom.mjGEOM_BOX:
            _box(ax, c, R, size, color, alpha * 0.5)


def set_equal(ax, pts_mm: np.ndarray, pad: float = 5.0):
    lo = pts_mm.min(axis=0) - pad
    hi = pts_mm.max(axis=0) + pad
    mid = (lo + hi) / 2
    half = (hi - lo).max() / 2
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    try:
        ax.set_box_aspect((1, 1, 1))
    except AttributeError:  # pragma: no cover
        pass
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
