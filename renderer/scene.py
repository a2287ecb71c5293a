"""Scene files (TOML or JSON) and their animation.

Coordinates are Cartesian, the hole at the origin, Schwarzschild r = |x|, units a = 1 (the
Schwarzschild radius). Example (TOML; every field has a default):

    background = [0.02, 0.02, 0.05]     # linear RGB
    light = [0, 30, -30]                # point light (default: at the observer)
    ambient = 0.25
    orders = [1, 2]                     # ray orders drawn
    colour_shift = true                 # red/blue shift of colours (gravitational and Doppler)
    beaming = 0                         # 3 or 4: self-luminous intensity times g^3 or g^4
    lensing = true                      # false: flat space (straight rays, no secondary image)
    light_time = false                  # true: moving objects drawn where their light left them

    [observer]
    position = [0, 2, -25]              # static viewer, 1 < |position| <= 1000
    look_at = [0, 0, 0]                 # or: direction = [0, 0, 1]
    up = [0, 1, 0]
    fov = 40                            # full horizontal field of view, degrees
    size = [800, 600]

    [table]
    file = "scene.bhlut"                # a 3D table, built there when absent (default: none)
    memory = "4MB"                      # per order, for a table built on demand
    slice = true                        # render from a slice of the table at the observer's
                                        # distance (a viewer slice, finer and exact in v);
                                        # false: the 3D table (default: the cached 4 MB one)

    [sky]                               # the backdrop, seen through the lens (renderer/sky.py)
    kind = "grid"                       # none (the background colour), grid, stars or image
    image = "milkyway.png"              # an equirectangular PNG or JPEG (sets kind "image")
    lensing = true                      # false: the sky as in flat space (the shadow stays)

    [[objects]]
    model = "apollo"                    # apollo, shuttle, sphere, or a model file
    position = [0, 0, 8]                # ignored on an orbit
    orientation = [0, 0, 0]             # rotations about x, y, z in degrees (applied x, y, z)
    scale = 2.0
    colour = [0.8, 0.8, 0.75]           # optional: overrides the model's colours
    velocity = [0, 0, 0]                # coordinate velocity dx/dt (c = 1), straight motion
    orbit = { radius = 8, axis = [0, 1, 0], phase = 0, start = [0, 0, 1] }
    #   circular geodesic about the hole (Omega = sqrt(1 / (2 R^3)) in coordinate time, a = 1),
    #   in the plane normal to `axis`, `phase` degrees from `start` (default: behind the hole);
    #   the model turns with its orbit.

Animation (`frames` > 1): the frames cover one period of the first orbit (or `duration`,
coordinate time, where no object orbits).
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bhlut.constants import R_MAX
from bhlut.parsing import parse_memory, parse_orders

from . import disc as disc_mod, observer, sky as sky_mod
from .camera import Camera
from .models import BUILTIN, FILE_TYPES

DEMO_OBSERVER = dict(position=[0.0, 2.0, -25.0], look_at=[0.0, 0.0, 0.0], up=[0.0, 1.0, 0.0],
                     fov=40.0, size=[800, 600])
DEMO_ORBIT = dict(radius=8.0, axis=[0.0, 1.0, 0.0], phase=0.0)


@dataclass
class Orbit:
    radius: float
    axis: np.ndarray
    start: np.ndarray        # unit vector in the orbit plane at phase 0
    phase: float             # radians at t = 0

    @property
    def omega(self) -> float:
        """Coordinate angular velocity of the circular geodesic (`observer.kepler_omega`)."""
        return observer.kepler_omega(self.radius)

    @property
    def period(self) -> float:
        return 2.0 * math.pi / self.omega

    def angle(self, t: float) -> float:
        return self.phase + self.omega * t

    def position(self, t: float) -> np.ndarray:
        a = self.angle(t)
        e2 = np.cross(self.axis, self.start)
        return self.radius * (math.cos(a) * self.start + math.sin(a) * e2)


@dataclass
class SceneObject:
    model: str
    position: np.ndarray
    rotation: np.ndarray     # 3x3
    scale: float
    colour: tuple | None
    velocity: np.ndarray
    orbit: Orbit | None
    fit: float | None = None   # centre the model and scale it to this bounding radius first
    disc: disc_mod.DiscSpec | None = None   # model "disc": its parameters (renderer/disc.py)

    @property
    def kepler(self) -> tuple:
        """A disc's unit normal in world axes (its material on circular geodesics), else 0."""
        if self.disc is None:
            return (0.0, 0.0, 0.0)
        n = self.rotation @ np.array([0.0, 0.0, 1.0])
        return tuple(float(x) for x in n / np.linalg.norm(n))

    def placement(self, t: float) -> tuple:
        """(4x4 model matrix, velocity, spin) at coordinate time t."""
        rot = self.rotation
        if self.orbit is not None:
            pos = self.orbit.position(t)
            rot = _axis_angle(self.orbit.axis, self.orbit.angle(t)) @ rot
            velocity = np.zeros(3)
            spin = self.orbit.omega * self.orbit.axis
        else:
            pos = self.position + self.velocity * t
            velocity = self.velocity
            spin = np.zeros(3)
        m = np.eye(4)
        m[:3, :3] = rot * self.scale
        m[:3, 3] = pos
        return m, velocity, spin


@dataclass
class Scene:
    camera: Camera
    objects: list
    table_file: str | None = None
    table_memory: int = 4 << 20
    table_slice: bool = True
    background: tuple = (0.02, 0.02, 0.05)
    light: tuple | None = None
    ambient: float = 0.25
    orders: tuple = (1, 2)
    colour_shift: bool = True
    duration: float | None = None
    source: str = ""
    extra: dict = field(default_factory=dict)
    motion: observer.Motion | None = None   # the observer's (None: static at camera.position)
    clock: str = "coordinate"                # frame times in "coordinate" or "proper" time
    look: tuple = ("camera", None)           # how the view direction follows the motion
    sky: sky_mod.Sky = field(default_factory=sky_mod.Sky)
    beaming: int = 0                         # a self-luminous object's intensity times g^k
    lensing: bool = True                     # false: flat space (primary image only)
    light_time: bool = False                 # true: moving objects where their light left them

    @property
    def moving(self) -> bool:
        return self.motion is not None and not isinstance(self.motion, observer.Static)

    def period(self) -> float:
        """Coordinate time an animation covers: `duration`, else the moving observer's motion,
        else the first orbit's period (100 where nothing moves)."""
        if self.duration is not None:
            return float(self.duration)
        if self.moving:
            return float(self.motion.duration)
        for o in self.objects:
            if o.orbit is not None:
                return o.orbit.period
        return 100.0

    def times(self, n: int) -> np.ndarray:
        """Coordinate times of n frames over the animation, evenly spaced in the scene's clock
        (a moving observer's proper time with clock = "proper")."""
        if self.clock == "proper" and self.moving:
            end = self.motion.state(self.period()).tau
            return np.array([self.motion.t_of_tau(k * end / max(n, 1)) for k in range(n)])
        return np.arange(n) * (self.period() / max(n, 1))

    def camera_at(self, t: float) -> Camera:
        """The camera at coordinate time t: the observer's position, view direction and
        velocity from its motion (the static camera where it does not move)."""
        if not self.moving:
            return self.camera
        s = self.motion.state(t)
        fwd = _forward(self.look, s)
        up = np.asarray(self.camera.up, np.float64)
        if abs(float(up @ fwd)) > (1.0 - 1e-6) * np.linalg.norm(fwd) * np.linalg.norm(up):
            up = np.cross(fwd, [1.0, 0.0, 0.0] if abs(fwd[0]) < 0.9 * np.linalg.norm(fwd)
                          else [0.0, 1.0, 0.0])
        return Camera(tuple(s.position), tuple(fwd), tuple(up), self.camera.fov_deg,
                      self.camera.size, tuple(s.beta))


def _axis_angle(axis, angle) -> np.ndarray:
    a = np.asarray(axis, np.float64)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def _vec(d, key, where, default=None, n=3):
    x = d.get(key, default)
    try:
        v = np.asarray(x, np.float64)
        ok = v.shape == (n,) and np.all(np.isfinite(v))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"{where}.{key} must be a list of {n} numbers, got {x!r}")
    return v


def _num(d, key, where, default, lo=None, hi=None, lo_open=True):
    x = d.get(key, default)
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise ValueError(f"{where}.{key} must be a number, got {x!r}")
    if lo is not None and (x <= lo if lo_open else x < lo):
        raise ValueError(f"{where}.{key} must be {'>' if lo_open else '>='} {lo:g}, got {x!r}")
    if hi is not None and x > hi:
        raise ValueError(f"{where}.{key} must be <= {hi:g}, got {x!r}")
    return float(x)


def _known(d, keys, where):
    if not isinstance(d, dict):
        raise ValueError(f"{where} must be a table/object, got {d!r}")
    bad = sorted(set(d) - set(keys), key=str)
    if bad:
        import difflib

        near = difflib.get_close_matches(str(bad[0]), keys, n=1, cutoff=0.6)
        hint = f"did you mean {near[0]!r}? " if near else ""
        raise ValueError(f"{where}: unknown field {bad[0]!r} ({hint}known: "
                         f"{', '.join(sorted(keys))})")


def _colour(d, key, where, default):
    if key not in d and default is None:
        return None
    c = _vec(d, key, where, default)
    if np.any(c < 0) or np.any(c > 1):
        raise ValueError(f"{where}.{key} must be RGB in [0, 1], got {d.get(key)!r}")
    return tuple(float(x) for x in c)


def _camera(d) -> tuple:
    """(Camera at t = 0, Motion, clock, look) of the `[observer]` table."""
    w = "observer"
    _known(d, ("position", "look_at", "direction", "up", "fov", "size", "fall", "orbit", "path",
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
    up = tuple(_vec(d, "up", w, DEMO_OBSERVER["up"]))
    fov = _num(d, "fov", w, DEMO_OBSERVER["fov"], 0.0, 179.0)
    if "path" in d:
        if any(k in d for k in ("position", "look_at", "direction")):
            raise ValueError("observer: a path gives the positions and view targets; drop "
                             "position, look_at and direction")
        motion = _path(d["path"])
        look = ("path", None)
    else:
        pos = _vec(d, "position", w, DEMO_OBSERVER["position"])
        if "fall" in d:
            motion = _fall(d["fall"], pos if "position" in d else None)
        elif "orbit" in d:
            motion = _observer_orbit(d["orbit"], pos)
        else:
            motion = observer.Static(pos)
        if "direction" in d:
            look = ("direction", _vec(d, "direction", w))
        elif "look_at" in d or motion.__class__ is observer.Static:
            look = ("target", _vec(d, "look_at", w, DEMO_OBSERVER["look_at"]))
        else:
            look = ("target", np.zeros(3))   # a moving observer looks at the hole by default
    s0 = motion.state(0.0)
    if look[0] == "target" and "look_at" in d and _same_point(look[1], s0.position):
        raise ValueError(f"observer.look_at {list(map(float, look[1]))} is the observer's own "
                         "position: it gives no view direction")
    cam = Camera(tuple(s0.position), tuple(_forward(look, s0)), up, fov, tuple(size),
                 tuple(s0.beta))
    return cam, motion, clock, look


def _same_point(a, b) -> bool:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.linalg.norm(a - b)) <= 1e-9 * max(1.0, float(np.linalg.norm(b)))


def _forward(look, state) -> np.ndarray:
    kind, x = look
    if kind == "direction":
        return np.asarray(x, np.float64)
    target = state.target if kind == "path" else x
    f = np.asarray(target, np.float64) - state.position
    return f if np.linalg.norm(f) > 1e-9 else -state.position


def _fall(d, pos) -> observer.Fall:
    w = "observer.fall"
    _known(d, ("from", "end"), w)
    frm = d.get("from", "infinity")
    if frm == "infinity":
        r0 = math.inf
    else:
        r0 = _num(d, "from", w, 30.0, 1.0)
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
    return observer.Fall(start, r0, _num(d, "end", w, 1.1, 1.0))


def _observer_orbit(d, pos) -> observer.Orbit:
    w = "observer.orbit"
    _known(d, ("radius", "axis"), w)
    r = _num(d, "radius", w, float(np.linalg.norm(pos)), 0.0)
    axis = _vec(d, "axis", w, [0.0, 1.0, 0.0])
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
        _known(k, ("time", "position", "look_at"), wk)
        times.append(_num(k, "time", wk, float(i), lo=None))
        positions.append(_vec(k, "position", wk))
        targets.append(_vec(k, "look_at", wk, [0.0, 0.0, 0.0]))
        if _same_point(targets[-1], positions[-1]):
            raise ValueError(f"{wk}.look_at is the keyframe's own position: it gives no view "
                             "direction")
    if any(b <= a for a, b in zip(times, times[1:])):
        raise ValueError(f"{w}: keyframe times must increase, got {times}")
    return observer.Path(np.array(times), np.array(positions), np.array(targets))


def _orbit(d, where, viewer) -> Orbit:
    _known(d, ("radius", "axis", "phase", "start"), where)
    r = _num(d, "radius", where, DEMO_ORBIT["radius"], 1.5)
    if r > R_MAX:
        raise ValueError(f"{where}.radius must be <= {R_MAX:g}, got {r:g}")
    axis = _vec(d, "axis", where, DEMO_ORBIT["axis"])
    if np.linalg.norm(axis) == 0:
        raise ValueError(f"{where}.axis must not be zero")
    axis = axis / np.linalg.norm(axis)
    start = _vec(d, "start", where, -viewer) if "start" in d else -np.asarray(viewer)
    start = start - (start @ axis) * axis
    if np.linalg.norm(start) < 1e-9:   # observer on the axis: any direction in the plane
        start = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    return Orbit(r, axis, start / np.linalg.norm(start),
                 math.radians(_num(d, "phase", where, 0.0)))


def _object(d, i, viewer) -> SceneObject:
    w = f"objects[{i}]"
    _known(d, ("model", "position", "orientation", "scale", "colour", "color", "velocity",
               "orbit", "disc"), w)
    model = d.get("model", "apollo")
    if not isinstance(model, str):
        raise ValueError(f"{w}.model must be a name or a file path, got {model!r}")
    if model == "disc":
        return _disc_object(d, w)
    if "disc" in d:
        raise ValueError(f"{w}.disc goes with model = \"disc\"")
    if "color" in d:
        d = dict(d, colour=d["color"])
    rot = _orientation(d, w, [0.0, 0.0, 0.0])
    vel = _vec(d, "velocity", w, [0.0, 0.0, 0.0])
    if np.linalg.norm(vel) >= 1.0:
        raise ValueError(f"{w}.velocity must be slower than light (|v| < 1), got {vel.tolist()}")
    orbit = _orbit(d["orbit"], f"{w}.orbit", viewer) if "orbit" in d else None
    if orbit is not None and ("velocity" in d or "position" in d):
        raise ValueError(f"{w}: an orbit sets the position and velocity; drop them")
    return SceneObject(model, _vec(d, "position", w, [0.0, 0.0, 8.0]), rot,
                       _num(d, "scale", w, 1.0, 0.0), _colour(d, "colour", w, None), vel, orbit)


def _orientation(d, w, default) -> np.ndarray:
    """The rotation of `orientation` (degrees about x, y, z, applied x, y, z)."""
    ang = np.radians(_vec(d, "orientation", w, default))
    return (_axis_angle([0, 0, 1], ang[2]) @ _axis_angle([0, 1, 0], ang[1])
            @ _axis_angle([1, 0, 0], ang[0]))


def _disc_object(d, w) -> SceneObject:
    """A disc: centred on the hole, its material orbiting by itself (no position, velocity,
    orbit or scale), in the plane the orientation turns the xy-plane to (default [-90, 0, 0]:
    the xz-plane, normal +y)."""
    for k in ("position", "velocity", "orbit", "scale"):
        if k in d:
            raise ValueError(f"{w}: a disc is centred on the hole and its material orbits by "
                             f"itself; drop {k!r} (set its size with disc.inner, disc.outer)")
    spec = d.get("disc", {})
    _known(spec, ("inner", "outer", "thickness", "resolution", "temperature", "profile"),
           f"{w}.disc")
    kw = {}
    for k in ("inner", "outer", "thickness", "temperature"):
        if k in spec:
            kw[k] = _num(spec, k, f"{w}.disc", 0.0)
    if "resolution" in spec:
        res = spec["resolution"]
        if (not isinstance(res, list) or len(res) != 2
                or not all(isinstance(x, int) and not isinstance(x, bool) for x in res)):
            raise ValueError(f"{w}.disc.resolution must be [rings, segments], got {res!r}")
        kw["resolution"] = tuple(res)
    if "profile" in spec:
        kw["profile"] = spec["profile"]
    try:
        disc = disc_mod.DiscSpec(**kw)
    except ValueError as exc:
        raise ValueError(f"{w}.{exc}") from None
    rot = _orientation(d, w, [-90.0, 0.0, 0.0])
    return SceneObject("disc", np.zeros(3), rot, 1.0, _colour(d, "colour", w, None),
                       np.zeros(3), None, disc=disc)


def from_dict(doc: dict, source: str = "", base: Path | None = None) -> Scene:
    _known(doc, ("observer", "table", "objects", "background", "light", "ambient", "orders",
                 "colour_shift", "duration", "sky", "beaming", "lensing", "light_time"), "scene")
    cam, motion, clock, look = _camera(doc.get("observer", {}))
    observer_pos = np.asarray(cam.position)
    objs = doc.get("objects", [])
    if not isinstance(objs, list):
        raise ValueError(f"scene: objects must be a list of [[objects]] tables, got {objs!r}")
    objects = [_object(o, i, observer_pos) for i, o in enumerate(objs)]
    for o in objects:
        if base is not None and o.model.lower().endswith(FILE_TYPES):
            p = Path(o.model)
            o.model = str(p if p.is_absolute() else base / p)
    table = doc.get("table", {})
    _known(table, ("file", "memory", "slice"), "table")
    tslice = table.get("slice", True)
    if not isinstance(tslice, bool):
        raise ValueError(f"table.slice must be true or false, got {tslice!r}")
    tfile = table.get("file")
    if tfile is not None:
        if not isinstance(tfile, str):
            raise ValueError(f"table.file must be a path, got {tfile!r}")
        if base is not None and not Path(tfile).is_absolute():
            tfile = str(base / tfile)
    memory = table.get("memory", "4MB")
    if isinstance(memory, bool) or not isinstance(memory, (str, int, float)):
        raise ValueError(f"table.memory must be a size like \"4MB\", got {memory!r}")
    memory = parse_memory(memory, "table.memory")
    orders = doc.get("orders", [1, 2])
    if not isinstance(orders, list):
        raise ValueError(f"scene: orders must be a list like [1, 2], got {orders!r}")
    orders = parse_orders(orders, "scene: orders")
    shift = doc.get("colour_shift", True)
    if not isinstance(shift, bool):
        raise ValueError(f"scene: colour_shift must be true or false, got {shift!r}")
    light = doc.get("light")
    duration = doc.get("duration")
    return Scene(cam, objects, tfile, memory, tslice,
                 _colour(doc, "background", "scene", [0.02, 0.02, 0.05]),
                 None if light is None else tuple(_vec(doc, "light", "scene")),
                 _num(doc, "ambient", "scene", 0.25, 0.0, 1.0, lo_open=False), orders, shift,
                 None if duration is None else _num(doc, "duration", "scene", 1.0, 0.0), source,
                 motion=motion, clock=clock, look=look, sky=_sky(doc.get("sky", {}), base),
                 beaming=_beaming(doc.get("beaming", 0)), lensing=_flag(doc, "lensing"),
                 light_time=_flag(doc, "light_time", False))


def _flag(doc, key, default=True) -> bool:
    x = doc.get(key, default)
    if not isinstance(x, bool):
        raise ValueError(f"scene: {key} must be true or false, got {x!r}")
    return x


def _beaming(b) -> int:
    if isinstance(b, bool) or b not in (0, 3, 4):
        raise ValueError(f"scene: beaming must be 0 (off), 3 (I_nu ~ g^3) or 4 (bolometric, "
                         f"g^4), got {b!r}")
    return int(b)


def _sky(d, base) -> sky_mod.Sky:
    _known(d, ("kind", "image", "lensing"), "sky")
    image = d.get("image")
    kind = d.get("kind", "image" if image is not None else "none")
    if not isinstance(kind, str) or kind not in sky_mod.KINDS:
        raise ValueError(f"sky.kind must be one of {', '.join(sky_mod.KINDS)}, got {kind!r}")
    if (kind == "image") != (image is not None):
        raise ValueError("sky: an image goes with kind \"image\" (give sky.image = \"file.png\")")
    lensing = d.get("lensing", True)
    if not isinstance(lensing, bool):
        raise ValueError(f"sky.lensing must be true or false, got {lensing!r}")
    arr = None
    if image is not None:
        if not isinstance(image, str) or not image:
            raise ValueError(f"sky.image must be a file path, got {image!r}")
        p = Path(image)
        arr = sky_mod.load_image(p if p.is_absolute() or base is None else base / p)
    return sky_mod.Sky(kind, arr, lensing)


def demo_scene() -> Scene:
    """The demo: the Apollo-like model on the demo orbit (r = 8, scale 2) round a
    Novikov-Thorne disc in the orbit's plane (r = 3 to 6.5, 9,000 K at its hottest), beaming
    g^4, in front of a lensed star field; the default observer."""
    return from_dict({"objects": [{"model": "apollo", "scale": 2.0, "orbit": DEMO_ORBIT},
                                  {"model": "disc", "disc": {"inner": 3.0, "outer": 6.5,
                                                             "resolution": [12, 96],
                                                             "temperature": 9000.0}}],
                      "sky": {"kind": "stars"}, "beaming": 4}, source="demo scene")


def default_for_model(model: str) -> Scene:
    """The demo scene round one model on the demo orbit: a built-in model at scale 2, a model
    file centred and scaled to a bounding radius of 1.5."""
    if model == "disc":
        return from_dict({"objects": [{"model": "disc"}], "beaming": 4},
                         source="default scene round a disc")
    builtin = model in BUILTIN
    scene = from_dict({"objects": [{"model": model, "scale": 2.0 if builtin else 1.0,
                                    "orbit": DEMO_ORBIT}]}, source=f"default scene round {model}")
    if not builtin:
        scene.objects[0].fit = 1.5
    return scene


def load(path) -> Scene:
    """A scene file (.toml or .json), or a bare model file / built-in model name (the default
    scene round it)."""
    key = str(path)
    p = Path(key)
    ext = p.suffix.lower()
    if key in BUILTIN or key == "disc" or ext in FILE_TYPES:
        if ext in FILE_TYPES and not p.is_file():
            raise ValueError(f"model file {key!r} does not exist")
        return default_for_model(key)
    if ext not in (".toml", ".json"):
        raise ValueError(f"scene {key!r}: expected a .toml or .json scene, a model file "
                         f"({', '.join(FILE_TYPES)}) or a built-in model name")
    if not p.is_file():
        raise ValueError(f"scene file {key!r} does not exist")
    try:
        text = p.read_text()
        doc = tomllib.loads(text) if ext == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"scene file {key!r} is not valid {ext[1:].upper()}: {exc}") from None
    except RecursionError:
        raise ValueError(f"scene file {key!r} is nested too deeply to be a scene") from None
    except OSError as exc:
        raise ValueError(f"scene file {key!r} cannot be read: {exc.strerror or exc}") from None
    if not isinstance(doc, dict):
        raise ValueError(f"scene file {key!r} must hold a table/object at the top")
    return from_dict(doc, source=key, base=p.parent)
