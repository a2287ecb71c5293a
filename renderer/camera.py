"""The viewer's pinhole camera: position, view direction, up vector, field of view, velocity.

The viewer's local orthonormal static frame is identified with the world axes (the radial axis
is the direction of the viewer's position); a viewer moving with velocity `velocity` through
that frame (c = 1; zero: a static viewer) has its rest frame's axes identified with the same
axes (a boost without rotation). A direction seen in the viewer's frame projects through a
rectilinear (pinhole) camera whose field of view is the full horizontal angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bhlut.constants import R_MAX, V_LO


def perpendicular(n):
    """Unit vectors (..., 3) perpendicular to the unit vectors n."""
    a = np.where(np.abs(n[..., :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    a = a - (a * n).sum(-1, keepdims=True) * n
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def _unit(x, name):
    x = np.asarray(x, np.float64)
    n = float(np.linalg.norm(x))
    if x.shape != (3,) or not np.isfinite(n) or n == 0.0:
        raise ValueError(f"{name} must be a non-zero 3-vector, got {x.tolist()}")
    return x / n


@dataclass(frozen=True)
class Camera:
    position: tuple          # world position of the viewer, 1 < |x| <= 1000
    forward: tuple           # view direction
    up: tuple = (0.0, 1.0, 0.0)
    fov_deg: float = 60.0    # full horizontal angle
    size: tuple = (800, 600)  # (width, height) in pixels
    velocity: tuple = (0.0, 0.0, 0.0)  # the viewer's velocity in its static frame, |v| < 1

    def __post_init__(self):
        v = float(np.linalg.norm(np.asarray(self.position, np.float64)))
        if not (V_LO < v <= R_MAX):
            raise ValueError(f"observer distance from the hole must be in ({V_LO:g}, {R_MAX:g}], "
                             f"got {v:g}")
        if not (0.0 < float(self.fov_deg) < 179.0):
            raise ValueError(f"field of view must be in (0, 179) degrees, got {self.fov_deg}")
        w, h = self.size
        if int(w) != w or int(h) != h or not (1 <= w <= 16384 and 1 <= h <= 16384):
            raise ValueError(f"image size must be two integers in [1, 16384], got {self.size}")
        b = np.asarray(self.velocity, np.float64)
        if b.shape != (3,) or not np.all(np.isfinite(b)) or float(b @ b) >= 1.0:
            raise ValueError(f"observer velocity must be a 3-vector slower than light (|v| < 1), "
                             f"got {np.asarray(self.velocity).tolist()}")
        f = _unit(self.forward, "view direction")
        u = _unit(self.up, "up vector")
        if abs(float(f @ u)) > 1.0 - 1e-9:
            raise ValueError("up vector is parallel to the view direction")

    def basis(self) -> np.ndarray:
        """3x3 matrix with columns right, up, forward (orthonormal, world axes; read-only: a
        frame asks for it several times, so it is formed once a camera)."""
        b = self.__dict__.get("_basis")
        if b is None:   # (a frozen dataclass: stored past its __setattr__)
            f = _unit(self.forward, "view direction")
            r = np.cross(f, _unit(self.up, "up vector"))
            r /= np.linalg.norm(r)
            b = np.stack([r, np.cross(r, f), f], axis=1)
            b.flags.writeable = False
            self.__dict__["_basis"] = b
        return b

    @property
    def focal(self) -> tuple:
        """(1 / tan(fov_x / 2), 1 / tan(fov_y / 2))."""
        fx = 1.0 / math.tan(math.radians(self.fov_deg) / 2.0)
        return fx, fx * self.size[0] / self.size[1]

    @property
    def focal_px(self) -> float:
        """Focal length in pixels."""
        return self.focal[0] * self.size[0] / 2.0

    def pixel(self, direction) -> np.ndarray:
        """Image position (x right, y down, pixel centres at +0.5) of world directions (..., 3)."""
        c = np.asarray(direction, np.float64) @ self.basis()
        w, h = self.size
        fx, fy = self.focal
        x = (c[..., 0] / c[..., 2] * fx * 0.5 + 0.5) * w
        y = (0.5 - c[..., 1] / c[..., 2] * fy * 0.5) * h
        return np.stack([x, y], -1)


def looking_at(position, target=(0.0, 0.0, 0.0), **kw) -> Camera:
    p = np.asarray(position, np.float64)
    return Camera(tuple(p), tuple(np.asarray(target, np.float64) - p), **kw)
