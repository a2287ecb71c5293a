"""Triangles large against their distance from the hole, cut before upload.

The paper's edge rule cuts an edge into at most 2^6 parts; a triangle spanning much of the sky
(a wall or a floor in the scene) has edges that leave the view, out to where the pinhole
projection stretches any bend without bound, and the lens map bends inside it far faster than
a uniform grid of 64 follows near the hole: such triangles were dropped. Cut here, in world
space, until every edge is at most `k` times its distance from the hole (and no shorter than
`k` there: the horizon's radius is the floor), each part then subtends at most about
2 atan(k / 2) from the hole and the rule takes it from there.

The cut is conforming: an edge is marked by a test on the edge alone, so both triangles along
it cut it at the same midpoint, and each triangle is split by how many of its edges are marked
(red-green: 2, 3 or 4 parts, the winding kept); repeated until no edge is marked. New vertices
take the mean of their edge's ends (normals renormalised). Only for objects that do not move
(the test needs world positions; renderer/render.py).
"""

from __future__ import annotations

import numpy as np

from .triangle_model import Model

K = 0.5            # largest edge length over its distance from the hole
FLOOR = 1.0        # distances below this count as this (the horizon's radius)
MAX_ROUNDS = 32    # each round halves the marked edges


def _segment_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each segment ab from the origin (the hole)."""
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    t = np.clip(-np.einsum("ij,ij->i", a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return np.linalg.norm(a + t[:, None] * d, axis=1)


def _split_round(world, faces, attrs, k):
    """One round: the marked edges' midpoints added, the triangles split. None where nothing
    is marked."""
    n_v = len(world)
    e = np.stack([faces[:, [1, 2]], faces[:, [2, 0]], faces[:, [0, 1]]], 1).reshape(-1, 2)
    es = np.sort(e, axis=1)
    keys, inv = np.unique(es[:, 0] * n_v + es[:, 1], return_inverse=True)
    ue = np.stack([keys // n_v, keys % n_v], 1)
    a, b = world[ue[:, 0]], world[ue[:, 1]]
    mark = np.linalg.norm(b - a, axis=1) > k * np.maximum(_segment_distance(a, b), FLOOR)
    if not mark.any():
        return None
    mid = np.full(len(ue), -1, np.int64)
    mid[mark] = n_v + np.arange(int(mark.sum()))
    world = np.concatenate([world, 0.5 * (a[mark] + b[mark])])
    attrs = [np.concatenate([x, 0.5 * (x[ue[mark, 0]] + x[ue[mark, 1]])]) for x in attrs]
    m = mid[inv.reshape(-1, 3)]          # m[:, j]: the midpoint of the edge opposite corner j
    cut = m >= 0
    n = cut.sum(1)
    out = [faces[n == 0]]
    f, mm = faces[n == 3], m[n == 3]     # four: the corners' and the middle one
    out += [np.stack([f[:, 0], mm[:, 2], mm[:, 1]], 1), np.stack([mm[:, 2], f[:, 1], mm[:, 0]], 1),
            np.stack([mm[:, 1], mm[:, 0], f[:, 2]], 1), np.stack([mm[:, 2], mm[:, 0], mm[:, 1]], 1)]
    rows = np.nonzero(n == 1)[0]         # two: the cut edge's midpoint to the opposite corner
    j = np.argmax(cut[rows], 1)
    x, y, z = (faces[rows, (j + s) % 3] for s in (1, 2, 0))
    mz = m[rows, j]
    out += [np.stack([x, mz, z], 1), np.stack([mz, y, z], 1)]
    rows = np.nonzero(n == 2)[0]         # three: y is the corner opposite the uncut edge
    j = np.argmin(cut[rows], 1)
    x, y, z = (faces[rows, (j + s) % 3] for s in (2, 0, 1))
    mz, mx = m[rows, (j + 1) % 3], m[rows, (j + 2) % 3]
    out += [np.stack([mz, y, mx], 1), np.stack([x, mz, mx], 1), np.stack([x, mx, z], 1)]
    return world, np.concatenate(out), attrs


def split_large(model: Model, placement: np.ndarray, k: float = K) -> Model:
    """`model` with its triangles cut until every edge, placed in world space by the 4x4
    `placement`, is at most k times its distance from the hole; the same object where none is
    that large."""
    m = np.asarray(placement, np.float64)
    verts = model.vertices.astype(np.float64)
    world = verts @ m[:3, :3].T + m[:3, 3]
    faces = model.faces.astype(np.int64)
    temps = model.temperatures
    attrs = [verts, model.normals.astype(np.float64), model.colours.astype(np.float64)]
    if temps is not None:
        attrs.append(np.asarray(temps, np.float64)[:, None])
    changed = False
    for _ in range(MAX_ROUNDS):
        step = _split_round(world, faces, attrs, k)
        if step is None:
            break
        world, faces, attrs = step
        changed = True
    if not changed:
        return model
    normals = attrs[1] / np.maximum(np.linalg.norm(attrs[1], axis=1, keepdims=True), 1e-30)
    return Model(model.name, attrs[0].astype(np.float32), normals.astype(np.float32),
                 attrs[2].astype(np.float32), faces.astype(np.uint32),
                 None if temps is None else attrs[3][:, 0].astype(np.float32))
