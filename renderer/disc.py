"""The accretion disc: a built-in model (`model = "disc"` in a scene), its material on
circular geodesics and its temperature profile.

Geometry: an annulus in the model's xy-plane (normal +z; the object's `orientation` puts it in
any plane), radii `inner` to `outer`, `resolution` = (rings, segments); with `thickness` > 0
a closed slab (top, bottom, inner and outer rims), else one two-sided sheet. Units a = 1 (the
Schwarzschild radius; M = 1/2).

Motion: each point moves on the circular geodesic through it, Omega = sqrt(1 / (2 r^3)) in
coordinate time about the disc's normal (speed 1 / sqrt(2 (r - 1)) in the static frame: 0.5 c
at r = 3). Inside the innermost stable circular orbit r = 3 there is no disc: `inner` must be
at least 3 (no plunging region is drawn).

Temperature: "novikov-thorne" (default): the relativistic thin disc's flux with zero torque at
its inner edge, F(r) = -Omega_r / (r (E - Omega L)^2) int_inner^r (E - Omega L) L_r dr (Page &
Thorne 1974, in the equatorial plane, sqrt(-g) = r), integrated numerically, T ~ F^(1/4); or
"power": T ~ r^(-3/4). Either is scaled so that its hottest point has `temperature` K. The
vertex colour is that blackbody's (luminance 1); the renderer draws the disc self-luminous,
its colour temperature shifted by the full frequency ratio g (gravitational and Doppler), and
with beaming on its intensity multiplied by g^4 (bolometric; g^3: at a fixed frequency).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .colour import T_MAX, T_MIN, blackbody_rgb
from .triangle_model import Model, make, merge

ISCO = 3.0
PROFILES = ("novikov-thorne", "power")


@dataclass(frozen=True)
class DiscSpec:
    inner: float = ISCO
    outer: float = 12.0
    thickness: float = 0.0
    resolution: tuple = (24, 192)
    temperature: float = 10000.0   # K at the hottest point
    profile: str = "novikov-thorne"

    def __post_init__(self):
        if not (np.isfinite(self.inner) and self.inner >= ISCO):
            raise ValueError(f"disc.inner must be at least the innermost stable orbit r = {ISCO:g} "
                             f"(a = 1), got {self.inner!r}")
        if not (np.isfinite(self.outer) and self.outer > self.inner and self.outer <= 1000.0):
            raise ValueError(f"disc.outer must lie in ({self.inner:g}, 1000], got {self.outer!r}")
        if not (np.isfinite(self.thickness) and 0.0 <= self.thickness < self.inner):
            raise ValueError(f"disc.thickness must lie in [0, inner), got {self.thickness!r}")
        n_r, n_phi = self.resolution
        if not (2 <= n_r <= 2048 and 8 <= n_phi <= 8192):
            raise ValueError("disc.resolution must be [rings 2-2048, segments 8-8192], got "
                             f"{list(self.resolution)}")
        if not (np.isfinite(self.temperature) and T_MIN <= self.temperature <= T_MAX):
            raise ValueError(f"disc.temperature must lie in [{T_MIN:g}, {T_MAX:g}] K, got "
                             f"{self.temperature!r}")
        if self.profile not in PROFILES:
            raise ValueError(f"disc.profile must be one of {', '.join(PROFILES)}, got "
                             f"{self.profile!r}")


def _circular(r):
    """E, L and Omega of the circular geodesic at r (a = 1, M = 1/2), per unit rest mass."""
    m = 0.5
    s = np.sqrt(1.0 - 3.0 * m / r)
    return (1.0 - 2.0 * m / r) / s, np.sqrt(m * r) / s, np.sqrt(m / r ** 3)


def novikov_thorne_flux(r, inner: float = ISCO, n: int = 20001):
    """The thin disc's flux (arbitrary units) at radii r >= inner, zero torque at `inner`."""
    r = np.asarray(r, np.float64)
    grid = np.linspace(inner, max(float(r.max()), inner * (1 + 1e-9)), n)
    E, L, W = _circular(grid)
    dL = np.gradient(L, grid)
    integrand = (E - W * L) * dL
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (integrand[1:] + integrand[:-1])
                                           * np.diff(grid))])
    Er, Lr, Wr = _circular(r)
    dW = -1.5 * Wr / r
    return -dW / (r * (Er - Wr * Lr) ** 2) * np.interp(r, grid, cum)


def temperature(r, spec: DiscSpec):
    """T (K) at radii r of the disc: the profile scaled to spec.temperature at its peak."""
    r = np.asarray(r, np.float64)
    if spec.profile == "power":
        t = (r / spec.inner) ** -0.75
    else:
        rr = np.linspace(spec.inner, spec.outer, 4001)
        t = (np.maximum(novikov_thorne_flux(r, spec.inner), 0.0)
             / novikov_thorne_flux(rr, spec.inner).max()) ** 0.25
    return np.clip(spec.temperature * t, T_MIN, T_MAX)


def model(spec: DiscSpec) -> Model:
    """The disc's triangles, its vertex colours the blackbody of each vertex's temperature and
    `temperatures` those temperatures (K)."""
    n_r, n_phi = spec.resolution
    # rings spaced so that cells stay roughly square (geometric in r)
    r = np.geomspace(spec.inner, spec.outer, n_r)
    a = np.linspace(0.0, 2 * np.pi, n_phi, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a)], -1)
    from .models import grid_faces

    def sheet(z, flip):
        v = np.concatenate([r[:, None, None] * ring[None], np.full((n_r, n_phi, 1), z)], -1)
        f = grid_faces(n_r, n_phi, wrap=True)
        return v.reshape(-1, 3), f[:, ::-1] if flip else f

    h = 0.5 * spec.thickness
    parts = []
    if h > 0:
        for z, flip in ((h, False), (-h, True)):
            v, f = sheet(z, flip)
            parts.append(make("disc", v, f, (1.0, 1.0, 1.0)))
        for rad, flip in ((spec.inner, False), (spec.outer, True)):   # the rims
            v = np.concatenate([rad * np.repeat(ring[None], 2, 0),
                                np.array([-h, h])[:, None, None] * np.ones((2, n_phi, 1))], -1)
            f = grid_faces(2, n_phi, wrap=True)
            parts.append(make("disc", v.reshape(-1, 3), f[:, ::-1] if flip else f,
                              (1.0, 1.0, 1.0)))
        m = merge("disc", parts)
    else:
        v, f = sheet(0.0, False)
        m = make("disc", v, f, (1.0, 1.0, 1.0))
    temps = temperature(np.hypot(m.vertices[:, 0], m.vertices[:, 1]), spec)
    colours = np.clip(blackbody_rgb(temps), 0.0, 1.0).astype(np.float32)
    return Model(m.name, m.vertices, m.normals, colours, m.faces,
                 temperatures=temps.astype(np.float32))
