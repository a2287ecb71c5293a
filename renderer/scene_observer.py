"""A scene's `[observer]` table: the camera at t = 0, the observer's motion (at rest, a fall,
a circular orbit or a keyframed path), its clock and what it looks at."""

from __future__ import annotations

import math

import numpy as np

from bhlut.constants import R_MAX

from . import observer
from .camera import Camera
from .scene_fields import known, num, same_point, vec

DEMO_OBSERVER = dict(position=[0.0, 2.0, -25.0], look_at=[0.0, 0.0, 0.0], up=[0.0, 1.0, 0.0],
                     fov=40.0, size=[800, 600])


def camera(d) -> tuple:
    """(Camera at t = 0, Motion, clock, look) of the `[observer]` table."""
    w = "observer"
    known(d, ("position", "look_at", "direction", "up", "fov", "size", "fall", "orbit", "path",
               "clock"), w)
    moves = [k for k in ("fall", "orbit", "path") if k in d]
    if len(moves) > 1:
        raise ValueError(f"observer: give one of fall, orbit and path, not {' and '.join(moves)}")
    if "direction" in d and "look_at" in d:
        raise ValueError("observer: give look_at or direction, not both")
    clock = d.get("clock", "coordinate")
    if clock not in ("coordinate", "proper"):
        raise ValueError(f"observer.clock must be \"coordinate\" or \"proper\", got {clock!r}")
    size = d.get("size", DEMO_OBSERVER["size"])
    if (not isinstance(size, (list, tuple)) or len(size) != 2
            or not all(isinstance(s, int) and not isinstance(s, bool) for s in size)):
        raise ValueError(f"observer.size must be two integers [width, height], got {size!r}")
    up = tuple(vec(d, "up", w, DEMO_OBSERVER["up"]))
    fov = num(d, "fov", w, DEMO_OBSERVER["fov"], 0.0, 179.0)
    if "path" in d:
        if any(k in d for k in ("position", "look_at", "direction")):
            raise ValueError("observer: a path gives the positions and view targets; drop "
                             "position, look_at and direction")
        motion = _path(d["path"])
        look = ("path", None)
    else:
        pos = vec(d, "position", w, DEMO_OBSERVER["position"])
        if "fall" in d:
            motion = _fall(d["fall"], pos if "position" in d else None)
        elif "orbit" in d:
            motion = _observer_orbit(d["orbit"], pos)
        else:
            motion = observer.Static(pos)
        if "direction" in d:
            look = ("direction", vec(d, "direction", w))
        elif "look_at" in d or motion.__class__ is observer.Static:
            look = ("target", vec(d, "look_at", w, DEMO_OBSERVER["look_at"]))
        else:
            look = ("target", np.zeros(3))   # a moving observer looks at the hole by default
    s0 = motion.state(0.0)
    if look[0] == "target" and "look_at" in d and same_point(look[1], s0.position):
        raise ValueError(f"observer.look_at {list(map(float, look[1]))} is the observer's own "
                         "position: it gives no view direction")
    cam = Camera(tuple(s0.position), tuple(forward(look, s0)), up, fov, tuple(size),
                 tuple(s0.beta))
    return cam, motion, clock, look


def forward(look, state) -> np.ndarray:
    kind, x = look
    if kind == "direction":
        return np.asarray(x, np.float64)
    target = state.target if kind == "path" else x
    f = np.asarray(target, np.float64) - state.position
    return f if np.linalg.norm(f) > 1e-9 else -state.position


def _fall(d, pos) -> observer.Fall:
    w = "observer.fall"
    known(d, ("from", "end"), w)
    frm = d.get("from", "infinity")
    if frm == "infinity":
        r0 = math.inf
    else:
        r0 = num(d, "from", w, 30.0, 1.0)
        if r0 > R_MAX:
            raise ValueError(f"{w}.from must be <= {R_MAX:g} or \"infinity\", got {frm!r}")
    # from rest at r = from: the fall starts there, on the line of `position` (default: the
    # demo observer's); from rest at infinity: it starts at `position` (default r = 30)
    line = np.asarray(DEMO_OBSERVER["position"] if pos is None else pos, np.float64)
    line = line / np.linalg.norm(line)
    if math.isfinite(r0):
        start = line * r0
    else:
        start = pos if pos is not None else 30.0 * line
    return observer.Fall(start, r0, num(d, "end", w, 1.1, 1.0))


def _observer_orbit(d, pos) -> observer.Orbit:
    w = "observer.orbit"
    known(d, ("radius", "axis"), w)
    r = num(d, "radius", w, float(np.linalg.norm(pos)), 0.0)
    axis = vec(d, "axis", w, [0.0, 1.0, 0.0])
    if np.linalg.norm(axis) == 0:
        raise ValueError(f"{w}.axis must not be zero")
    return observer.Orbit(r, axis, pos)


def _path(keys) -> observer.Path:
    w = "observer.path"
    if not isinstance(keys, list) or len(keys) < 2:
        raise ValueError(f"{w} must be a list of at least two keyframes, got {keys!r}")
    times, positions, targets = [], [], []
    for i, k in enumerate(keys):
        wk = f"{w}[{i}]"
        known(k, ("time", "position", "look_at"), wk)
        times.append(num(k, "time", wk, float(i), lo=None))
        positions.append(vec(k, "position", wk))
        targets.append(vec(k, "look_at", wk, [0.0, 0.0, 0.0]))
        if same_point(targets[-1], positions[-1]):
            raise ValueError(f"{wk}.look_at is the keyframe's own position: it gives no view "
                             "direction")
    if any(b <= a for a, b in zip(times, times[1:])):
        raise ValueError(f"{w}: keyframe times must increase, got {times}")
    return observer.Path(np.array(times), np.array(positions), np.array(targets))
