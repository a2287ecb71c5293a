"""The lensed sky: where a static viewer's ray goes, by the viewer's radius v and the angle psi
between the ray (traced back from the viewer) and the direction of the hole (units a = 1).

A ray with psi below the shadow's radius psi_c (`geodesic.shadow_psi`) is captured; any other
escapes to infinity after sweeping the angle `sweep` round the hole, measured from the
viewer's radial direction in the plane of hole, viewer and ray (flat space: pi - psi). The sky
seen in a direction d is then the sky at cos(sweep) r + sin(sweep) t, r the viewer's outward
radial unit vector and t the unit part of d perpendicular to it. Next to the shadow's edge the
sweep grows without bound like -log(psi - psi_c) (the ray winds round the photon sphere),
which is why the table's second axis is x = log(psi - psi_c): there the sweep is linear in x,
and interpolation keeps the windings (the higher-order images of the sky) resolved.

The sweep is a quadrature along the ray, int du / sqrt(P(u)), P(u) = u^3 - u^2 + 1/b^2 (u = 1/r,
b the impact parameter), written with the substitution that removes both of its
difficulties: with the negative root u2 and P = (u - u2) ((u - m)^2 + D), u - m = -s cosh(tau)
(two real roots m -+ s: a turning point at tau = 0) or sqrt(D) sinh(tau) (none) turns the
integrand into 1 / sqrt(u - u2), smooth and bounded, the turning point's square-root
singularity and the near-double root's logarithm gone into tau's range. The project's RK4
(`bhlut.rk4`) integrates d(sweep)/d(tau) with SKY_STEPS steps a segment, in float64.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from .constants import R_MAX, SKY_DPSI_LO, SKY_NV, SKY_NX, SKY_STEPS, V_LO
from .geodesic import shadow_psi
from .rk4 import rk4

jax.config.update("jax_enable_x64", True)   # (as bhlut.bvp: the nodes are solved in float64)

def _negative_root(c):
    """The negative root of u^3 - u^2 + c (c > 0): Newton from -sqrt(c), where the cubic is
    negative, increasing and concave, so the iterates rise monotonically to the root."""
    u = -jnp.sqrt(c)
    for _ in range(40):
        f = u * u * u - u * u + c
        u = u - f / (3.0 * u * u - 2.0 * u)
    return u


def _quad(u_of, u2, t0, t1, n):
    """int_{t0}^{t1} dtau / sqrt(u(tau) - u2) by n RK4 steps of the ODE (tau, phi)' = (1, g)."""
    def f(y, _):
        tau, _phi = y
        return (jnp.ones_like(tau), 1.0 / jnp.sqrt(jnp.maximum(u_of(tau) - u2, 1e-300)))

    _, phi = rk4(f, (t0, jnp.zeros_like(t0)), (t1 - t0) / n, n)
    return phi


@partial(jax.jit, static_argnames="n")
def sweep(v, psi, n: int = SKY_STEPS):
    """Swept angle (rad) of the escaping ray seen at angle psi from the hole by a static viewer
    at radius v; NaN where the ray is captured. float64."""
    v = jnp.asarray(v, jnp.float64)
    psi = jnp.asarray(psi, jnp.float64)
    uv = 1.0 / v
    s2 = jnp.sin(psi) ** 2
    radial = s2 < 1e-300
    c = uv * uv * (1.0 - uv) / jnp.where(radial, 1.0, s2)   # 1 / b^2
    u2 = _negative_root(c)
    m = 0.5 * (1.0 - u2)
    D = -c / u2 - m * m
    outward = psi >= 0.5 * jnp.pi
    real = D <= 0.0
    s = jnp.sqrt(jnp.maximum(-D, 1e-300))
    q = jnp.sqrt(jnp.maximum(D, 1e-300))
    # two real roots m -+ s: u = m - s cosh(tau), tau = 0 at the turning point u0 = m - s
    inside = real & (uv > m)         # beyond the outer root: the ray turns back inwards
    t_v = jnp.arccosh(jnp.maximum((m - uv) / s, 1.0))
    t_inf = jnp.arccosh(jnp.maximum(m / s, 1.0))
    cosh_u = lambda t: m - s * jnp.cosh(t)
    both = _quad(cosh_u, u2, jnp.zeros_like(t_v), t_inf, n)
    near = _quad(cosh_u, u2, jnp.zeros_like(t_v), t_v, n)
    real_sweep = jnp.where(outward, both - near, both + near)
    # no real roots: u = m + q sinh(tau), from u = 0 to the viewer (outward rays only)
    sinh_u = lambda t: m + q * jnp.sinh(t)
    c_sweep = _quad(sinh_u, u2, jnp.arcsinh(-m / q), jnp.arcsinh((uv - m) / q), n)
    captured = jnp.where(real, inside, ~outward) | (psi < shadow_psi(v))
    out = jnp.where(real, real_sweep, c_sweep)
    out = jnp.where(radial, 0.0, out)
    return jnp.where(captured & ~radial, jnp.nan, out)


def _v_axis():
    return np.linspace(np.log(V_LO - 1.0), np.log(R_MAX - 1.0), int(SKY_NV))


@dataclass(frozen=True)
class SkyTable:
    """The swept angle on a grid of (log(v - 1), x = log(psi - psi_c)), x from log(SKY_DPSI_LO)
    to log(pi - psi_c) in SKY_NX equal steps per row (the last node psi = pi). `data`
    (SKY_NV, SKY_NX) float32."""

    data: np.ndarray

    def sample(self, v, psi):
        """The swept angle at (v, psi) by the renderer's bilinear interpolation (twin of
        `bhlut_sky_sweep` in renderer/shaders/bhlut_sky.glsl); NaN where captured. The angle
        enters as beta = pi - psi (from the viewer's outward radial direction), formed in
        float64 and rounded to float32 as the shader has it (next to pi, psi itself would lose
        the digits that its distance from the shadow's edge needs)."""
        beta = np.pi - np.asarray(psi, np.float64)
        hi, lo = edge_split(v)
        return np.asarray(_sample(jnp.asarray(self.data, jnp.float32),
                                  jnp.asarray(v, jnp.float32), jnp.asarray(beta, jnp.float32),
                                  hi, lo))


def edge_beta(v):
    """pi - psi_c, the shadow's edge seen from the viewer's outward radial direction: exact
    where it is small (a viewer by the horizon), unlike pi - shadow_psi(v) (as
    `geodesic.shadow_psi`, with the sign of the cosine turned)."""
    from .constants import B_CRIT
    return jnp.arctan2(2.0 * B_CRIT * jnp.sqrt(jnp.maximum(v - 1.0, 0.0)),
                       -(2.0 * v - 3.0) * jnp.sqrt(v + 3.0))


def edge_split(v):
    """pi - psi_c of float32 radii v, in float64, as two float32 parts (hi, lo): the renderer
    forms the distance from the edge as (hi - beta) + lo, exact where beta is near the edge
    (where the sweep's sensitivity 1 / (psi - psi_c) would magnify a rounded edge)."""
    bc = np.asarray(edge_beta(jnp.asarray(np.asarray(v, np.float32), jnp.float64)))
    hi = bc.astype(np.float32)
    return hi, (bc - hi).astype(np.float32)


def coords(v, beta, hi, lo):
    """Fractional texel indices (row, column) of (v, beta = pi - psi) and whether the ray
    escapes, the edge given by `edge_split(v)`; float32 as on the GPU, the twin of
    `bhlut_sky_coords` (bhlut_sky.glsl)."""
    f = jnp.float32
    v = jnp.asarray(v, f)
    beta = jnp.asarray(beta, f)
    hi = jnp.asarray(hi, f)
    lo = jnp.asarray(lo, f)
    lv0, lv1 = f(np.log(V_LO - 1.0)), f(np.log(R_MAX - 1.0))
    iv = (jnp.log(jnp.maximum(v - 1.0, f(V_LO - 1.0))) - lv0) / (lv1 - lv0) * f(SKY_NV - 1)
    x0 = f(np.log(SKY_DPSI_LO))
    dpsi = (hi - beta) + lo
    ix = (jnp.log(jnp.maximum(dpsi, f(1e-30))) - x0) / (jnp.log(hi) - x0) * f(SKY_NX - 1)
    return jnp.clip(iv, 0.0, f(SKY_NV - 1)), jnp.minimum(ix, f(SKY_NX - 1)), dpsi > 0


@jax.jit
def _sample(tab, v, beta, hi, lo):
    iv, ix, escapes = coords(v, beta, hi, lo)
    nv, nx = tab.shape
    i0 = jnp.clip(jnp.floor(iv).astype(jnp.int32), 0, nv - 2)
    # below the first column (closer to the edge than SKY_DPSI_LO) the sweep is extrapolated
    # linearly in x, as it grows there
    j0 = jnp.clip(jnp.floor(ix).astype(jnp.int32), 0, nx - 2)
    fv = iv - i0
    fx = ix - j0
    row = lambda i: tab[i, j0] + fx * (tab[i, j0 + 1] - tab[i, j0])
    out = row(i0) + fv * (row(i0 + 1) - row(i0))
    return jnp.where(escapes, out, jnp.nan)


def nodes():
    """(v, psi) of the table's nodes, float64, each (SKY_NV, SKY_NX)."""
    v = 1.0 + np.exp(_v_axis())
    bc = np.asarray(edge_beta(jnp.asarray(v, jnp.float64)))
    t = np.linspace(0.0, 1.0, int(SKY_NX))
    x0 = np.log(SKY_DPSI_LO)
    x = x0 + t[None, :] * (np.log(bc)[:, None] - x0)
    psi = np.pi - bc[:, None] + np.exp(x)
    psi[:, -1] = np.pi
    return np.broadcast_to(v[:, None], psi.shape), psi


def build() -> SkyTable:
    """Solve every node (float64) and round to float32."""
    v, psi = nodes()
    out = np.asarray(sweep(jnp.asarray(v), jnp.asarray(psi)))
    if not np.all(np.isfinite(out)):
        raise RuntimeError(f"{int((~np.isfinite(out)).sum())} sky nodes did not solve")
    return SkyTable(out.astype(np.float32))


def spec() -> dict:
    """What the sky table's content depends on (its store key)."""
    return {"kind": "sky", "nv": int(SKY_NV), "nx": int(SKY_NX), "dpsi_lo": SKY_DPSI_LO,
            "steps": int(SKY_STEPS), "v": [V_LO, R_MAX], "version": 1}
