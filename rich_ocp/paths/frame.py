"""The paper frame: the writing surface in the world (palm) frame.

`PaperFrame`: origin [m] and orthonormal ``u`` (paper x), ``v`` (paper y), ``n`` (normal
towards the pen), ``u × v = n``; maps paper millimetres to world metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rich_ocp.paths.spec import PathError


# --------------------------------------------------------------------------------------
# Paper frame
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PaperFrame:
    """The paper in the world frame: ``origin`` [m], paper axes ``u`` (x), ``v`` (y) and the
    normal ``n`` pointing towards the pen; orthonormal and right-handed (``u × v = n``)."""

    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    n: np.ndarray

    def __post_init__(self) -> None:
        for key in ("origin", "u", "v", "n"):
            arr = np.asarray(getattr(self, key), dtype=float).reshape(-1)
            if arr.shape != (3,) or not np.all(np.isfinite(arr)):
                raise PathError(f"paper frame: {key} must be a finite 3-vector, got {getattr(self, key)!r}")
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
        R = self.rotation
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-9):
            raise PathError("paper frame: u, v, n must be orthonormal")
        if not np.allclose(np.cross(self.u, self.v), self.n, atol=1e-9):
            raise PathError("paper frame: u, v, n must be right-handed (u × v = n)")

    @classmethod
    def from_normal(cls, origin, n, up_hint) -> "PaperFrame":
        """``u`` = ``up_hint`` projected onto the paper plane (normalised), ``v = n × u``."""
        n = np.asarray(n, dtype=float).reshape(-1)
        h = np.asarray(up_hint, dtype=float).reshape(-1)
        if n.shape != (3,) or h.shape != (3,):
            raise PathError("paper frame: n and up_hint must be 3-vectors")
        nn = np.linalg.norm(n)
        if not nn > 1e-12:
            raise PathError("paper frame: the normal n must be non-zero")
        n = n / nn
        u = h - (h @ n) * n
        nu = np.linalg.norm(u)
        if not nu > 1e-9 * max(1.0, np.linalg.norm(h)):
            raise PathError("paper frame: up_hint must not be parallel to the normal n")
        u = u / nu
        return cls(origin=np.asarray(origin, dtype=float), u=u, v=np.cross(n, u), n=n)

    @property
    def rotation(self) -> np.ndarray:
        """3×3 matrix with columns u, v, n (paper -> world)."""
        return np.column_stack([self.u, self.v, self.n])

    def to_world(self, xy_mm, height_mm=0.0) -> np.ndarray:
        """Paper coordinates [mm] (``(..., 2)``; optional height along n [mm]) -> world [m]."""
        xy = np.asarray(xy_mm, dtype=float)
        h = np.broadcast_to(np.asarray(height_mm, dtype=float), xy.shape[:-1])
        local = np.concatenate([xy, h[..., None]], axis=-1) * 1e-3
        return self.origin + local @ self.rotation.T

    def vec_to_world(self, vec_mm) -> np.ndarray:
        """A paper-frame vector (x, y, height) in mm/... -> world vector in m/..."""
        return np.asarray(vec_mm, dtype=float) @ self.rotation.T * 1e-3
