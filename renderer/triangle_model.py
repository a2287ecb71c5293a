"""The triangle model type: float32 vertices, unit vertex normals, linear RGB vertex colours
and uint32 triangles; built by `make` and `merge` (used by the built-in models and the file
readers, `renderer.models` and `renderer.reader_3ds`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Model:
    name: str
    vertices: np.ndarray   # (n, 3) float32
    normals: np.ndarray    # (n, 3) float32, unit
    colours: np.ndarray    # (n, 3) float32, linear RGB in [0, 1]
    faces: np.ndarray      # (m, 3) uint32
    temperatures: np.ndarray | None = None   # (n,) K: colour temperatures, where known exactly
                                             # (else those of the colours; renderer.colour)

    @property
    def radius(self) -> float:
        """Radius of the bounding sphere about the origin."""
        return float(np.linalg.norm(self.vertices, axis=1).max()) if len(self.vertices) else 0.0

    def centred(self, size: float | None = None) -> "Model":
        """The model moved to its bounding-box centre and, with `size`, scaled to that radius."""
        v = self.vertices.astype(np.float64)
        v = v - 0.5 * (v.min(0) + v.max(0))
        if size is not None:
            r = float(np.linalg.norm(v, axis=1).max())
            v *= size / r if r > 0 else 1.0
        return Model(self.name, v.astype(np.float32), self.normals, self.colours, self.faces)


def vertex_normals(vertices, faces) -> np.ndarray:
    """Area-weighted unit vertex normals."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return (n / np.where(ln > 0, ln, 1.0)).astype(np.float32)


def outward(model: "Model") -> tuple:
    """(normals, closed): whether the model is closed (vertices welded by position, zero-area
    triangles left out: every directed edge once, and the reverse edge once, so each connected
    part is a closed, consistently wound surface), and its normals turned outward part by part
    (by the sign of each part's volume; the normals follow the winding). An open model keeps
    its normals and is drawn two-sided."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    normals = model.normals
    if not len(model.faces):
        return normals, False
    uniq, inv = np.unique(model.vertices, axis=0, return_inverse=True)
    inv = inv.ravel()
    f = inv[np.asarray(model.faces, np.int64)]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]
    n = len(uniq)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = np.sort(e[:, 0] * n + e[:, 1])
    if not len(f) or np.any(key[1:] == key[:-1]) or not np.all(
            np.isin(e[:, 1] * n + e[:, 0], key, assume_unique=True)):
        return normals, False
    graph = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    p = uniq.astype(np.float64)[f]
    vol = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2]))
    part_vol = np.bincount(label[f[:, 0]], vol, minlength=label.max() + 1)
    sign = np.where(part_vol < 0, -1.0, 1.0)[label[inv]]
    return (normals * sign[:, None]).astype(np.float32), True


def check(name, vertices, faces) -> None:
    """ValueError naming the model and the first bad entry unless the vertices are finite
    (n, 3) numbers (in float32 too) and the faces (m, 3) indices of them."""
    v = np.asarray(vertices)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"model {name!r}: vertices must be (n, 3), got shape {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"model {name!r}: faces must be triangles (m, 3), got shape {f.shape}")
    with np.errstate(over="ignore", invalid="ignore"):
        bad = ~np.isfinite(np.asarray(v, np.float64)).all(1) | \
            ~np.isfinite(v.astype(np.float32)).all(1)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"model {name!r}: vertex {i} is not finite in float32 "
                         f"({', '.join(repr(float(x)) for x in v[i])})")
    if f.size and not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"model {name!r}: face indices must be integers")
    out = (f < 0) | (f >= len(v))
    if out.any():
        j, k = (int(a[0]) for a in np.nonzero(out))
        raise ValueError(f"model {name!r}: face {j} refers to vertex {int(f[j, k])}, the model "
                         f"has {len(v)} vertices")


def make(name, vertices, faces, colours) -> Model:
    check(name, vertices, faces)
    v = np.asarray(vertices, np.float32)
    f = np.asarray(faces, np.uint32)
    c = np.broadcast_to(np.asarray(colours, np.float32), v.shape).copy()
    return Model(name, v, vertex_normals(v, f), c, f)


def merge(name, parts) -> Model:
    verts, faces, cols, off = [], [], [], 0
    for p in parts:
        verts.append(p.vertices)
        faces.append(p.faces.astype(np.int64) + off)
        cols.append(p.colours)
        off += len(p.vertices)
    v = np.concatenate(verts)
    f = np.concatenate(faces).astype(np.uint32)
    return Model(name, v, vertex_normals(v, f), np.concatenate(cols), f)
