"""Where the viewer sees a point: the tests' host-side twin of `bhlut_image` in
renderer/shaders/bhlut_project.glsl (table lookup through `Table.sample`, the same float32
path as the shader; the weak-field branch for far vertices of order 1), the oracle the
shader's projection and edge depths are checked against."""

from __future__ import annotations

import numpy as np

from bhlut.constants import B_WEAK, P_MAX, P_MIN
from bhlut.geodesic import flat_psi

from renderer.camera import perpendicular
from renderer.observer import aberrate


def _unit_or(x, fallback):
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return np.where(n > 1e-7, x / np.where(n > 0, n, 1.0), fallback)


def weak_field(V, P, v, p, theta):
    """(psi, d) of the weak-field order-1 ray (Born approximation, Shapiro delay), a = 1."""
    c = V - P
    L = np.linalg.norm(c, axis=-1)
    uh = c / L[..., None]
    sP = (P * uh).sum(-1)
    sV = sP + L
    b = np.maximum(np.linalg.norm(P - sP[..., None] * uh, axis=-1), 1e-3)
    hP = np.hypot(b, sP)
    hV = np.hypot(b, sV)
    delta = ((-b / hV + b / hP) - (sP / b) * (sV / hV - sP / hP)) / L
    d = L + np.log((p + v + L) / np.maximum(p + v - L, 1e-6))
    return np.asarray(flat_psi(v, p, theta), np.float64) + delta, d


def image(table, order: int, viewer, points, beta=(0.0, 0.0, 0.0)):
    """Apparent directions (..., 3) (world axes, unit, the viewer's frame), emission
    directions, d, e and the drawn mask of world points (..., 3) for a viewer at `viewer`
    moving with velocity `beta` through its static frame (aberration and the viewer's Doppler
    factor, `renderer.observer.aberrate`)."""
    V = np.asarray(viewer, np.float64)
    P = np.asarray(points, np.float64)
    v = float(np.linalg.norm(V))
    p = np.linalg.norm(P, axis=-1)
    vh = V / v
    ph = P / np.maximum(p, 1e-20)[..., None]
    theta = np.arctan2(np.linalg.norm(np.cross(vh, ph), axis=-1), (ph * vh).sum(-1))
    side = _unit_or(ph - (ph * vh).sum(-1, keepdims=True) * vh,
                    perpendicular(np.broadcast_to(vh, P.shape)))
    # on the axis the limit from the side's direction (behind the hole +side, in front -side)
    behind = (ph * vh).sum(-1, keepdims=True) < 0
    tang = _unit_or(vh - (vh * ph).sum(-1, keepdims=True) * ph, np.where(behind, side, -side))
    s = 1.0 if order == 1 else -1.0
    ok = p > P_MIN
    pl = np.clip(p, P_MIN, P_MAX)
    psi, gamma, d, e = (np.asarray(x, np.float64) for x in
                        table.sample(np.full_like(pl, v), pl, theta, order))
    if order == 1:
        chord = V - P
        b = np.linalg.norm(np.cross(P, chord / np.linalg.norm(chord, axis=-1, keepdims=True)),
                           axis=-1)
        weak = (p > P_MAX) & (b > B_WEAK)
        if np.any(weak):
            wpsi, wd = weak_field(V, P, v, p, theta)
            cg = np.clip((_unit_or(chord, ph) * ph).sum(-1), -1.0, 1.0)
            psi = np.where(weak, wpsi, psi)
            d = np.where(weak, wd, d)
            gamma = np.where(weak, np.arccos(cg), gamma)
    direction = np.cos(psi)[..., None] * (-vh) + s * np.sin(psi)[..., None] * side
    direction, doppler = aberrate(direction, beta)
    emit = np.cos(gamma)[..., None] * ph + s * np.sin(gamma)[..., None] * tang
    return direction, emit, d, e * doppler, ok
