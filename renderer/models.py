"""Triangle models: built-in procedural ones and files (OBJ, STL, PLY, glTF via trimesh; .3DS).

A Model holds float32 vertices, unit vertex normals, linear RGB vertex colours and uint32
triangles. Built-in models (sizes in units of the Schwarzschild radius, centred on the origin):
- `apollo`: an Apollo-like command module, a surface of revolution (heat shield, shoulder
  torus, conical wall, docking tunnel): 9,100 triangles, as the paper's model;
- `shuttle`: a shuttle-like orbiter (lofted fuselage, double delta wings, fin, three nozzles):
  about 27,000 triangles, as the paper's model;
- `sphere`: a UV sphere of radius 1 (used by the tests and the Einstein-ring scenes).
"""

from __future__ import annotations

import functools
import struct
from pathlib import Path

import numpy as np

from .triangle_model import Model, make, merge
from .reader_3ds import load_3ds

FILE_TYPES = (".obj", ".stl", ".ply", ".gltf", ".glb", ".3ds")


def grid_faces(rows: int, cols: int, wrap: bool) -> np.ndarray:
    """Two triangles per quad of a rows x cols vertex grid (columns wrap round if `wrap`)."""
    c1 = cols if wrap else cols - 1
    i, j = np.meshgrid(np.arange(rows - 1), np.arange(c1), indexing="ij")
    a = i * cols + j
    b = i * cols + (j + 1) % cols
    c = (i + 1) * cols + j
    d = (i + 1) * cols + (j + 1) % cols
    return np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3),
                           np.stack([a, d, c], -1).reshape(-1, 3)])


def revolve(name, r, z, n_around: int, colour) -> Model:
    """Surface of revolution about the z axis of a profile (r, z); r = 0 at both ends closes
    them with triangle fans. Triangles: 2 n_around (len(r) - 3) + 2 n_around."""
    r = np.asarray(r, np.float64)
    z = np.asarray(z, np.float64)
    ring_r, ring_z = r[1:-1], z[1:-1]
    a = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    rings = np.stack([ring_r[:, None] * np.cos(a), ring_r[:, None] * np.sin(a),
                      np.broadcast_to(ring_z[:, None], (len(ring_r), n_around))], -1)
    verts = np.concatenate([[[0, 0, z[0]]], rings.reshape(-1, 3), [[0, 0, z[-1]]]])
    n = len(ring_r)
    top = len(verts) - 1
    j = np.arange(n_around)
    fan0 = np.stack([np.zeros(n_around, int), 1 + (j + 1) % n_around, 1 + j], -1)
    last = 1 + (n - 1) * n_around
    fan1 = np.stack([np.full(n_around, top), last + j, last + (j + 1) % n_around], -1)
    body = grid_faces(n, n_around, wrap=True) + 1
    return make(name, verts, np.concatenate([fan0, body, fan1]), colour)


def sphere(radius: float = 1.0, n_around: int = 48, n_rings: int = 24,
           colour=(0.85, 0.85, 0.85)) -> Model:
    t = np.linspace(0.0, np.pi, n_rings + 1)
    return revolve("sphere", radius * np.sin(t), -radius * np.cos(t), n_around, colour)


def apollo() -> Model:
    """Apollo-like command module: 65 profile rings x 70 segments = 9,100 triangles, 4,552
    vertices (the paper's model: 9,100 polygons, 4,594 vertices). Height 1, base radius 0.6."""
    pieces = []
    # heat shield: shallow spherical cap, centre to the shoulder (16 rings)
    t = np.linspace(0.0, 1.0, 17)[1:]
    pieces.append((0.58 * t, -0.5 + 0.06 * t ** 2))
    # shoulder torus (8 rings)
    a = np.linspace(-0.5 * np.pi, 0.0, 9)[1:]
    pieces.append((0.58 + 0.02 * np.cos(a), -0.42 + 0.02 * (1 + np.sin(a))))
    # conical wall, half-angle 33 degrees (28 rings)
    s = np.linspace(0.0, 1.0, 29)[1:]
    pieces.append((0.60 - 0.45 * s, -0.40 + 0.69 * s))
    # flat top to the tunnel, tunnel wall, and its lid (13 rings)
    pieces.append((np.linspace(0.15, 0.11, 4)[1:], np.full(3, 0.29)))
    pieces.append((np.full(6, 0.11), np.linspace(0.29, 0.48, 7)[1:]))
    pieces.append((np.linspace(0.11, 0.0, 6)[1:-1], np.full(4, 0.48)))
    r = np.concatenate([[0.0], *[p[0] for p in pieces], [0.0]])
    z = np.concatenate([[-0.5], *[p[1] for p in pieces], [0.48]])
    return revolve("apollo", r, z, 70, (0.82, 0.80, 0.74))


def _loft(sections) -> tuple:
    """Vertex grid and faces of a closed tube through (n_sections, n_around, 3) rings."""
    s = np.asarray(sections, np.float64)
    return s.reshape(-1, 3), grid_faces(s.shape[0], s.shape[1], wrap=True)


def _tube(name, sections, colour) -> Model:
    v, f = _loft(sections)
    return make(name, v, f, colour)


def shuttle() -> Model:
    """Shuttle-like orbiter, about 27,000 triangles; length 1 along x, nose at +x."""
    parts = []
    # fuselage: super-elliptic sections, nose to tail, 128 sections x 64 around
    x = np.linspace(0.5, -0.5, 128)
    s = (0.5 - x)                            # 0 at the nose
    half_w = 0.075 * np.sqrt(np.clip(s / 0.18, 0, 1)) * (1.0 - 0.1 * np.clip(s - 0.8, 0, 1))
    half_h = 0.065 * np.sqrt(np.clip(s / 0.14, 0, 1))
    half_w = np.maximum(half_w, 1e-3)
    half_h = np.maximum(half_h, 1e-3)
    a = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    ca, sa = np.cos(a), np.sin(a)
    ex = 0.6
    cy = np.sign(ca) * np.abs(ca) ** ex
    cz = np.sign(sa) * np.abs(sa) ** ex
    secs = np.stack([np.broadcast_to(x[:, None], (128, 64)), half_w[:, None] * cy,
                     half_h[:, None] * cz + 0.01 * (s[:, None] > 0.2)], -1)
    parts.append(_tube("fuselage", secs, (0.92, 0.92, 0.90)))

    # wings: double delta, airfoil-like tubes along the span (48 stations x 40 round)
    def wing(side):
        span = np.linspace(0.0, 1.0, 48)
        y = side * (0.06 + 0.30 * span)
        lead = 0.05 - 0.45 * span ** 0.8 - 0.15 * (span < 0.25) * (0.25 - span)
        trail = np.full_like(span, -0.48)
        chord = np.maximum(lead - trail, 0.02)
        t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
        xc = trail[:, None] + chord[:, None] * 0.5 * (1 + np.cos(t))
        zc = -0.03 + 0.012 * (1 - 0.7 * span[:, None]) * np.sin(t)
        return np.stack([xc, np.broadcast_to(y[:, None], xc.shape), zc], -1)

    parts.append(_tube("wing_l", wing(1.0), (0.25, 0.25, 0.27)))
    parts.append(_tube("wing_r", wing(-1.0), (0.25, 0.25, 0.27)))
    # vertical fin (24 stations x 32 round)
    h = np.linspace(0.0, 1.0, 24)
    lead = -0.22 - 0.2 * h
    trail = np.full_like(h, -0.48)
    t = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    xc = trail[:, None] + (lead - trail)[:, None] * 0.5 * (1 + np.cos(t))
    yc = 0.008 * (1 - 0.6 * h[:, None]) * np.sin(t)
    zc = np.broadcast_to((0.06 + 0.2 * h)[:, None], xc.shape)
    parts.append(_tube("fin", np.stack([xc, yc, zc], -1), (0.92, 0.92, 0.90)))
    # three engine nozzles (cones, 12 sections x 32 round)
    for (yy, zz) in ((0.0, 0.05), (0.035, 0.0), (-0.035, 0.0)):
        xs = np.linspace(-0.49, -0.56, 12)
        rr = 0.012 + 0.018 * (-(xs + 0.49) / 0.07)
        t = np.linspace(0, 2 * np.pi, 32, endpoint=False)
        secs = np.stack([np.broadcast_to(xs[:, None], (12, 32)), yy + rr[:, None] * np.cos(t),
                         zz + rr[:, None] * np.sin(t)], -1)
        parts.append(_tube("nozzle", secs, (0.35, 0.33, 0.30)))
    return merge("shuttle", parts)


BUILTIN = {"apollo": apollo, "shuttle": shuttle, "sphere": sphere}


@functools.lru_cache(maxsize=32)
def bounding_radius(name_or_path) -> float:
    """Radius of a model's bounding sphere about its origin (read once)."""
    return load(name_or_path).radius


def load(name_or_path) -> Model:
    """A built-in model by name, or a model file (OBJ, STL, PLY, glTF/GLB, 3DS)."""
    key = str(name_or_path)
    if key in BUILTIN:
        return BUILTIN[key]()
    path = Path(key)
    ext = path.suffix.lower()
    if ext not in FILE_TYPES:
        raise ValueError(f"model {key!r}: not a built-in model ({', '.join(BUILTIN)}) and not a "
                         f"model file ({', '.join(FILE_TYPES)})")
    if not path.is_file():
        raise ValueError(f"model file {key!r} does not exist")
    if ext == ".3ds":
        return load_3ds(path)
    return _load_trimesh(path)


def _check_obj_indices(path: Path) -> None:
    """ValueError for an OBJ face index 0 (OBJ counts from 1; trimesh would wrap it to the
    last vertex)."""
    with open(path, "rb") as f:
        for n, line in enumerate(f, 1):
            if line.startswith(b"f ") or line.startswith(b"f\t"):
                for tok in line.split()[1:]:
                    if tok.split(b"/")[0] in (b"0", b"+0", b"-0"):
                        raise ValueError(f"model file {str(path)!r}: line {n}: face index 0 "
                                         "(OBJ indices start at 1)")


def _check_glb_length(path: Path) -> None:
    """ValueError for a GLB whose header's total length (bytes 8-12) is not the file's."""
    with open(path, "rb") as f:
        head = f.read(12)
    size = path.stat().st_size
    if len(head) < 12 or head[:4] != b"glTF":
        raise ValueError(f"model file {str(path)!r}: not a GLB file (no 'glTF' header)")
    (length,) = struct.unpack_from("<I", head, 8)
    if length > size:
        raise ValueError(f"model file {str(path)!r}: its header gives a length of {length} "
                         f"bytes, but the file has {size} (truncated?)")


def _ply_counts(path: Path) -> dict:
    """The element counts a PLY header declares ({"vertex": n, "face": m, ...})."""
    counts = {}
    with open(path, "rb") as f:
        for _ in range(10000):
            line = f.readline()
            if not line or line.strip() == b"end_header":
                break
            words = line.split()
            if len(words) == 3 and words[0] == b"element" and words[2].isdigit():
                counts[words[1].decode("latin-1")] = int(words[2])
    return counts


def _load_trimesh(path: Path) -> Model:
    import trimesh

    ext = path.suffix.lower()
    if ext == ".obj":
        _check_obj_indices(path)
    elif ext == ".glb":
        _check_glb_length(path)
    try:
        scene = trimesh.load(str(path), force="scene", process=False)
    except ImportError:   # trimesh asks an optional text-encoding detector for undecodable text
        raise ValueError(f"model file {str(path)!r} could not be read: its text is neither "
                         "UTF-8 nor ASCII, or it is not a valid "
                         f"{path.suffix.lstrip('.').upper()} file") from None
    except Exception as exc:
        raise ValueError(f"model file {str(path)!r} could not be read: {exc}") from None
    parts = []
    for geom in scene.dump() if hasattr(scene, "dump") else [scene]:
        if not hasattr(geom, "faces") or len(geom.faces) == 0:
            continue
        col = np.full((len(geom.vertices), 3), 0.8, np.float32)
        try:
            vc = np.asarray(geom.visual.to_color().vertex_colors, np.float32)
            if vc.shape == (len(geom.vertices), 4):
                col = vc[:, :3] / 255.0
        except Exception:
            pass
        parts.append(make(path.name, geom.vertices, geom.faces, col))
    if not parts:
        raise ValueError(f"model file {str(path)!r} has no triangles")
    if ext == ".ply":   # a truncated ASCII PLY loads what it holds without complaint
        declared = _ply_counts(path)
        held = {"vertex": sum(len(p.vertices) for p in parts),
                "face": sum(len(p.faces) for p in parts)}
        for what, n in held.items():
            if n < declared.get(what, 0):
                raise ValueError(f"model file {str(path)!r}: its header declares "
                                 f"{declared[what]} {what} elements, the file holds {n} "
                                 "(truncated?)")
    return merge(path.stem, parts)
