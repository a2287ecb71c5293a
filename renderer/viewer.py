"""`bhlut view`: the scene in a window, the observer moved by the user.

Controls (the same handler serves real key presses and a scripted `--keys` list):

| key | does |
|---|---|
| left / right (a / d) | orbit the observer round the hole, about the camera's up axis (5 deg) |
| up / down | orbit over the hole, about the camera's right axis (5 deg, within +-85 deg) |
| w / page up / + | move in (r / 1.05) |
| s / page down / - | move out (r x 1.05) |
| mouse drag (left button) | look around (0.2 deg a pixel: yaw about up, pitch about right) |
| space | pause / resume the objects (and a scene's own observer motion) |
| r | back to the scene's view |
| escape / q | quit |

A scene whose observer moves plays its motion until a movement key takes over; the observer
the user moves is at rest in its static frame at each position. Every view is drawn from the
same table (the scene's 3D table, `renderer.scene_table`, so that moving in and out needs no
new solve), r kept within its viewer range.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from bhlut.constants import R_MAX, V_LO

from .camera import Camera

STEP_DEG = 5.0
ZOOM = 1.05
LOOK_DEG_PER_PX = 0.2
KEYS = ("left", "right", "up", "down", "in", "out", "pause", "reset")


def _rotate(v, axis, deg):
    a = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    t = math.radians(deg)
    v = np.asarray(v, np.float64)
    return v * math.cos(t) + np.cross(a, v) * math.sin(t) + a * (a @ v) * (1 - math.cos(t))


@dataclasses.dataclass
class ViewState:
    """The user's observer: position and view direction relative to the scene's camera."""

    scene: object
    r_range: tuple = (V_LO * 1.0001, R_MAX)
    azimuth: float = 0.0     # degrees about the camera's up axis
    elevation: float = 0.0   # degrees about its right axis
    scale: float = 1.0       # r over the scene camera's
    yaw: float = 0.0         # look offsets, degrees
    pitch: float = 0.0
    paused: bool = False
    manual: bool = False     # a movement key has taken over from the scene's motion

    def key(self, name: str) -> None:
        """Apply one control (`KEYS`)."""
        if name not in KEYS:
            raise ValueError(f"unknown view key {name!r} (known: {', '.join(KEYS)})")
        if name == "pause":
            self.paused = not self.paused
            return
        if name == "reset":
            self.azimuth = self.elevation = self.yaw = self.pitch = 0.0
            self.scale, self.manual = 1.0, False
            return
        self.manual = True
        if name in ("left", "right"):
            self.azimuth += STEP_DEG if name == "left" else -STEP_DEG
        elif name in ("up", "down"):
            self.elevation = float(np.clip(self.elevation + (STEP_DEG if name == "up"
                                                             else -STEP_DEG), -85.0, 85.0))
        else:
            r0 = float(np.linalg.norm(self.scene.camera.position))
            s = self.scale / ZOOM if name == "in" else self.scale * ZOOM
            self.scale = float(np.clip(s, self.r_range[0] / r0, self.r_range[1] / r0))

    def drag(self, dx: float, dy: float) -> None:
        """Look around by a mouse drag of (dx, dy) pixels (right, down)."""
        self.yaw -= LOOK_DEG_PER_PX * dx
        self.pitch = float(np.clip(self.pitch - LOOK_DEG_PER_PX * dy, -89.0, 89.0))

    def camera(self, t: float) -> Camera:
        """The camera at scene time t."""
        if not self.manual and self.yaw == 0.0 and self.pitch == 0.0:
            return self.scene.camera_at(t)
        base = self.scene.camera if self.manual else self.scene.camera_at(t)
        basis = base.basis()
        right, up, fwd = basis[:, 0], basis[:, 1], basis[:, 2]
        pos = np.asarray(base.position, np.float64)
        velocity = base.velocity
        if self.manual:
            pos = _rotate(pos, up, self.azimuth)
            fwd, right = _rotate(fwd, up, self.azimuth), _rotate(right, up, self.azimuth)
            pos, fwd = _rotate(pos, right, self.elevation), _rotate(fwd, right, self.elevation)
            up = _rotate(up, right, self.elevation)
            pos = pos * self.scale
            velocity = (0.0, 0.0, 0.0)
        fwd, right = _rotate(fwd, up, self.yaw), _rotate(right, up, self.yaw)
        fwd, up = _rotate(fwd, right, self.pitch), _rotate(up, right, self.pitch)
        return Camera(tuple(pos), tuple(fwd), tuple(up), base.fov_deg, base.size,
                      tuple(velocity))


def parse_keys(text: str) -> list:
    """'left,left,in' -> the list of controls (each checked)."""
    keys = [k.strip().lower() for k in text.split(",") if k.strip()]
    for k in keys:
        if k not in KEYS:
            raise ValueError(f"--keys: unknown key {k!r} (known: {', '.join(KEYS)})")
    return keys
