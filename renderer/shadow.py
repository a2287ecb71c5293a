"""The hole's shadow on screen: its angular radius for a static viewer, the scissor box round
it and the polygons of the flat background's shadow (a black fan and a band across its edge
with the per-pixel test), for a camera that may move (its directions aberrated)."""

from __future__ import annotations

import functools

import numpy as np

from bhlut.geodesic import shadow_psi

from .camera import Camera, perpendicular


def shadow_cos(camera: Camera) -> float:
    """cos of the hole shadow's angular radius psi_c for a static viewer
    (`bhlut.geodesic.shadow_psi`; psi_c > 90 deg inside the photon sphere)."""
    return _shadow_cos(float(np.linalg.norm(np.asarray(camera.position, np.float64))))


@functools.lru_cache(maxsize=64)
def _shadow_cos(v: float) -> float:   # (a JAX call: once per viewer distance, not per frame)
    return float(np.cos(float(shadow_psi(v))))


def _shadow_cone(camera: Camera, cos_shadow: float, n: int):
    """(direction to the hole, the shadow's angular radius, n unit vectors round the
    direction, perpendicular to it) for a camera."""
    pos = np.asarray(camera.position, np.float64)
    h = -pos / np.linalg.norm(pos)
    e1 = perpendicular(h)
    e2 = np.cross(h, e1)
    phi = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)[:, None]
    return h, float(np.arccos(np.clip(cos_shadow, -1.0, 1.0))), np.cos(phi) * e1 + np.sin(phi) * e2


def shadow_scissor(camera: Camera, cos_shadow: float, margin: float = 2.0):
    """The pixel box (x, y, w, h; GL's origin at the bottom left) that holds the hole's shadow
    (the cone of directions within acos(cos_shadow) of the hole), for a static camera: "full"
    where the cone reaches behind the camera (or the camera moves: aberration bends the cone),
    None where it misses the view. From 256 directions on the cone's edge: between them the
    projected conic bulges by under 1e-4 of its size, inside the margin of 2 px."""
    if any(float(b) != 0.0 for b in camera.velocity):
        return "full"
    h, half, ring = _shadow_cone(camera, cos_shadow, 256)
    d = np.cos(half) * h + np.sin(half) * ring
    if half > np.radians(80.0) or np.min(d @ camera.basis()[:, 2]) < 0.05:
        return "full"
    xy = camera.pixel(d)
    w, hgt = camera.size
    x0, x1 = np.min(xy[:, 0]) - margin, np.max(xy[:, 0]) + margin
    y0, y1 = hgt - np.max(xy[:, 1]) - margin, hgt - np.min(xy[:, 1]) + margin   # GL: y up
    x0, y0 = max(0, int(np.floor(x0))), max(0, int(np.floor(y0)))
    x1, y1 = min(w, int(np.ceil(x1))), min(hgt, int(np.ceil(y1)))
    if x1 <= x0 or y1 <= y0:
        return None
    return (x0, y0, x1 - x0, y1 - y0)


SHADOW_EDGE_POINTS = 32    # vertices a shadow polygon
SHADOW_BAND_PX = 3.0       # the band's half width, in pixels at least


def shadow_polygons(camera: Camera, cos_shadow: float, n: int = SHADOW_EDGE_POINTS):
    """The hole's shadow for a static camera as (fan, band) vertex arrays in normalised device
    coordinates (float32): `fan` (a triangle fan: the shadow's centre and an n-gon inside the
    cone SHADOW_BAND_PX pixels inside the edge) is black everywhere, and `band` (a triangle
    strip from that n-gon to one outside the cone as far outside the edge) holds every pixel
    whose centre the edge can pass, drawn with the per-pixel test. So the picture is the
    per-pixel test's everywhere, bit for bit, with that test run only along the edge. None
    where `shadow_scissor` would not give a box (a moving camera, a cone reaching behind it or
    out of view) or the shadow is too small.

    In angle the band is +-3 / f each side of the edge (f the focal length in pixels): a pixel
    spans at most 1 / f (at the image centre, less off it), so at least 3 pixels. A pinhole
    maps great circles to lines, so a polygon's edge is the image of the great-circle arc
    between its vertices: the inner n-gon's vertices lie on the cone of half-angle
    psi_c - 3 / f (its edges inside it), the outer one's where its edges' midpoints touch the
    cone of psi_c + 3 / f (tan a = tan(psi_c + 3 / f) / cos(pi / n))."""
    box = shadow_scissor(camera, cos_shadow)
    if box is None or box == "full":
        return None
    h, half, ring = _shadow_cone(camera, cos_shadow, n)
    w, hgt = camera.size
    delta = SHADOW_BAND_PX / (0.5 * float(camera.focal[0]) * w)
    a_in = half - delta
    a_out = float(np.arctan(np.tan(half + delta) / np.cos(np.pi / n)))
    if a_in <= delta or a_out >= np.radians(85.0):
        return None
    outer_d = np.cos(a_out) * h + np.sin(a_out) * ring
    if np.min(outer_d @ camera.basis()[:, 2]) < 0.05:
        return None

    def ndc(d):
        xy = camera.pixel(d)
        return np.stack([2.0 * xy[..., 0] / w - 1.0, 1.0 - 2.0 * xy[..., 1] / hgt],
                        -1).astype(np.float32)

    inner = ndc(np.cos(a_in) * h + np.sin(a_in) * ring)
    outer = ndc(outer_d)
    fan = np.concatenate([ndc(h)[None], inner, inner[:1]])
    band = np.stack([np.concatenate([inner, inner[:1]]), np.concatenate([outer, outer[:1]])],
                    1).reshape(-1, 2)
    return fan, band
