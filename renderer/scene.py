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
from .scene_fields import axis_angle, flag, known, num, rgb, vec
from .scene_observer import camera, forward

DEMO_ORBIT = dict(radius=8.0, axis=[0.0, 1.0, 0.0], phase=0.0)


@dataclass
class ObjectOrbit:
    """An object's circular geodesic about the hole (the observer's is `observer.Orbit`)."""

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
    orbit: ObjectOrbit | None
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
            rot = axis_angle(self.orbit.axis, self.orbit.angle(t)) @ rot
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
        fwd = forward(self.look, s)
        up = np.asarray(self.camera.up, np.float64)
        if abs(float(up @ fwd)) > (1.0 - 1e-6) * np.linalg.norm(fwd) * np.linalg.norm(up):
            up = np.cross(fwd, [1.0, 0.0, 0.0] if abs(fwd[0]) < 0.9 * np.linalg.norm(fwd)
                          else [0.0, 1.0, 0.0])
        return Camera(tuple(s.position), tuple(fwd), tuple(up), self.camera.fov_deg,
                      self.camera.size, tuple(s.beta))


def _orbit(d, where, viewer) -> ObjectOrbit:
    known(d, ("radius", "axis", "phase", "start"), where)
    r = num(d, "radius", where, DEMO_ORBIT["radius"], 1.5)
    if r > R_MAX:
        raise ValueError(f"{where}.radius must be <= {R_MAX:g}, got {r:g}")
    axis = vec(d, "axis", where, DEMO_ORBIT["axis"])
    if np.linalg.norm(axis) == 0:
        raise ValueError(f"{where}.axis must not be zero")
    axis = axis / np.linalg.norm(axis)
    start = vec(d, "start", where, -viewer) if "start" in d else -np.asarray(viewer)
    start = start - (start @ axis) * axis
    if np.linalg.norm(start) < 1e-9:   # observer on the axis: any direction in the plane
        start = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    return ObjectOrbit(r, axis, start / np.linalg.norm(start),
                 math.radians(num(d, "phase", where, 0.0)))


def _object(d, i, viewer) -> SceneObject:
    w = f"objects[{i}]"
    known(d, ("model", "position", "orientation", "scale", "colour", "color", "velocity",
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
    vel = vec(d, "velocity", w, [0.0, 0.0, 0.0])
    if np.linalg.norm(vel) >= 1.0:
        raise ValueError(f"{w}.velocity must be slower than light (|v| < 1), got {vel.tolist()}")
    orbit = _orbit(d["orbit"], f"{w}.orbit", viewer) if "orbit" in d else None
    if orbit is not None and ("velocity" in d or "position" in d):
        raise ValueError(f"{w}: an orbit sets the position and velocity; drop them")
    return SceneObject(model, vec(d, "position", w, [0.0, 0.0, 8.0]), rot,
                       num(d, "scale", w, 1.0, 0.0), rgb(d, "colour", w, None), vel, orbit)


def _orientation(d, w, default) -> np.ndarray:
    """The rotation of `orientation` (degrees about x, y, z, applied x, y, z)."""
    ang = np.radians(vec(d, "orientation", w, default))
    return (axis_angle([0, 0, 1], ang[2]) @ axis_angle([0, 1, 0], ang[1])
            @ axis_angle([1, 0, 0], ang[0]))


def _disc_object(d, w) -> SceneObject:
    """A disc: centred on the hole, its material orbiting by itself (no position, velocity,
    orbit or scale), in the plane the orientation turns the xy-plane to (default [-90, 0, 0]:
    the xz-plane, normal +y)."""
    for k in ("position", "velocity", "orbit", "scale"):
        if k in d:
            raise ValueError(f"{w}: a disc is centred on the hole and its material orbits by "
                             f"itself; drop {k!r} (set its size with disc.inner, disc.outer)")
    spec = d.get("disc", {})
    known(spec, ("inner", "outer", "thickness", "resolution", "temperature", "profile"),
           f"{w}.disc")
    kw = {}
    for k in ("inner", "outer", "thickness", "temperature"):
        if k in spec:
            kw[k] = num(spec, k, f"{w}.disc", 0.0)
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
    return SceneObject("disc", np.zeros(3), rot, 1.0, rgb(d, "colour", w, None),
                       np.zeros(3), None, disc=disc)


def from_dict(doc: dict, source: str = "", base: Path | None = None) -> Scene:
    known(doc, ("observer", "table", "objects", "background", "light", "ambient", "orders",
                 "colour_shift", "duration", "sky", "beaming", "lensing", "light_time"), "scene")
    cam, motion, clock, look = camera(doc.get("observer", {}))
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
    known(table, ("file", "memory", "slice"), "table")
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
                 rgb(doc, "background", "scene", [0.02, 0.02, 0.05]),
                 None if light is None else tuple(vec(doc, "light", "scene")),
                 num(doc, "ambient", "scene", 0.25, 0.0, 1.0, lo_open=False), orders, shift,
                 None if duration is None else num(doc, "duration", "scene", 1.0, 0.0), source,
                 motion=motion, clock=clock, look=look, sky=_sky(doc.get("sky", {}), base),
                 beaming=_beaming(doc.get("beaming", 0)), lensing=flag(doc, "lensing"),
                 light_time=flag(doc, "light_time", False))


def _beaming(b) -> int:
    if isinstance(b, bool) or b not in (0, 3, 4):
        raise ValueError(f"scene: beaming must be 0 (off), 3 (I_nu ~ g^3) or 4 (bolometric, "
                         f"g^4), got {b!r}")
    return int(b)


def _sky(d, base) -> sky_mod.Sky:
    known(d, ("kind", "image", "lensing"), "sky")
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
