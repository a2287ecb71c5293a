"""Kerr null geodesics in Boyer-Lindquist coordinates, integrated in Mino time.

Units: the Schwarzschild radius is 1, so the mass is M = 1/2; the spin is chi = J / M^2 in
[0, 1), the hole turns about +z, and the Kerr parameter (a length) is `spin_length(chi)` =
chi M. With Sigma = r^2 + j^2 cos^2(theta) and Delta = r^2 - 2 M r + j^2 (j the spin length)
a photon of energy E = 1 (the equations are homogeneous in the momentum), axial angular
momentum L and Carter's constant Q moves, in Mino time lambda (d lambda = d tau / Sigma), by

    (dr/dlambda)^2 = R(r) = P(r)^2 - Delta (Q + (L - j)^2),   P(r) = r^2 + j^2 - j L,
    (dtheta/dlambda)^2 = Theta(theta) = Q + j^2 cos^2(theta) - L^2 cot^2(theta),
    dphi/dlambda = j P / Delta - j + L / sin^2(theta),
    dt/dlambda = (r^2 + j^2) P / Delta - j (j sin^2(theta) - L).

The square roots change sign at the radial and polar turning points. The state here is
u = 1/r and mu = cos(theta) with their velocities, integrated through their second-order
equations, whose right-hand sides (`radial_u`, `polar`) are polynomials: smooth through the
turning points, the poles and out to u = 0, where dr/dlambda grows like r^2 (with chi = 0 the
radial one is Binet's equation). (du/dlambda)^2 = u^4 R and (dmu/dlambda)^2 = sin^2 Theta hold
along the ray (`constraints`: the null condition and Carter's constant, checked by the tests).
With chi = 0 these are Schwarzschild's rays.

The observer is a ZAMO (zero angular momentum observer) at (r_o, theta_o): its local frame
(e_r, e_theta, e_phi) gives a screen direction, and `constants` the ray's (L, Q) and its start
(dr/dlambda, dtheta/dlambda) for a ray arriving from that direction; the ray is then traced
back from the observer (`trace`, negative Mino steps on the project's RK4).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .rk4 import rk4, rk4_step

M = 0.5                 # the mass in units of the Schwarzschild radius
SPIN_MAX = 0.999        # the largest spin the solvers take


def spin_length(chi):
    """The Kerr parameter J / M (a length): chi M."""
    return chi * M


def horizon(chi):
    """The outer horizon r+ = M (1 + sqrt(1 - chi^2)) = (1 + sqrt(1 - chi^2)) / 2."""
    return M * (1.0 + jnp.sqrt(1.0 - jnp.asarray(chi) ** 2))


def photon_orbit(chi, prograde: bool = True):
    """The radius of the equatorial circular photon orbit, prograde or retrograde:
    2 M (1 + cos(2/3 arccos(-+chi)))."""
    s = -1.0 if prograde else 1.0
    return 2.0 * M * (1.0 + jnp.cos(2.0 / 3.0 * jnp.arccos(s * jnp.asarray(chi))))


def ergosphere(chi, theta):
    """The static limit r = M + sqrt(M^2 - j^2 cos^2(theta)): a static observer exists
    outside it only."""
    lc = spin_length(chi) * jnp.cos(theta)
    return M + jnp.sqrt(M * M - lc * lc)


class Metric(NamedTuple):
    """Functions of the Kerr metric at (r, theta): Sigma, Delta, A = (r^2 + j^2)^2 -
    j^2 Delta sin^2(theta), the frame-dragging rate omega = 2 M r j / A and the ZAMO's lapse
    alpha = sqrt(Sigma Delta / A)."""

    sigma: jax.Array
    delta: jax.Array
    big_a: jax.Array
    omega: jax.Array
    lapse: jax.Array
    sin: jax.Array


def metric(j, r, theta) -> Metric:
    s, c = jnp.sin(theta), jnp.cos(theta)
    r2j2 = r * r + j * j
    sigma = r * r + j * j * c * c
    delta = r * r - 2.0 * M * r + j * j
    big_a = r2j2 * r2j2 - j * j * delta * s * s
    return Metric(sigma, delta, big_a, 2.0 * M * r * j / big_a, jnp.sqrt(sigma * delta / big_a),
                  s)


class Ray(NamedTuple):
    """A ray's state in Mino time: u = 1/r and w = du/dlambda; the angular point m (a unit
    3-vector, the polar angle's cos its z) with its velocity dm, whose azimuth is phi less the
    frame-dragging part phi_drag; and the coordinate time t."""

    u: jax.Array
    w: jax.Array
    mx: jax.Array
    my: jax.Array
    mz: jax.Array
    dmx: jax.Array
    dmy: jax.Array
    dmz: jax.Array
    phi_drag: jax.Array
    t: jax.Array

    @property
    def m(self):
        return jnp.stack([self.mx, self.my, self.mz], -1)

    @property
    def dm(self):
        return jnp.stack([self.dmx, self.dmy, self.dmz], -1)

    @property
    def r(self):
        return 1.0 / self.u

    @property
    def mu(self):
        return self.mz

    @property
    def theta(self):
        return jnp.arccos(jnp.clip(self.mu, -1.0, 1.0))

    @property
    def phi(self):
        return jnp.arctan2(self.m[..., 1], self.m[..., 0]) + self.phi_drag


class Constants(NamedTuple):
    """The spin length j (J / M) and a ray's constants of motion (E = 1): axial angular
    momentum L and Carter's constant Q."""

    j: jax.Array
    L: jax.Array
    Q: jax.Array


def radial(k: Constants, r):
    """R(r) = P^2 - Delta K and R'(r) / 2, with P = r^2 + j^2 - j L, K = Q + (L - j)^2."""
    j, L, Q = k
    P = r * r + j * j - j * L
    K = Q + (L - j) ** 2
    delta = r * r - 2.0 * M * r + j * j
    return P * P - delta * K, 2.0 * r * P - (r - M) * K


def radial_u(k: Constants, u):
    """In u = 1/r: U(u) = u^4 R(1/u) = (du/dlambda)^2 = (1 + A u^2)^2 - K (u^2 - 2 M u^3 +
    j^2 u^4), A = j^2 - j L, and U'(u) / 2 (polynomials: regular at u -> 0 and at turning
    points; with j = 0 this is Binet's equation, lambda = phi / b)."""
    j, L, Q = k
    A = j * j - j * L
    K = Q + (L - j) ** 2
    u2 = u * u
    B = 1.0 + A * u2
    return B * B - K * u2 * (1.0 - 2.0 * M * u + j * j * u2), \
        2.0 * A * u * B - K * u * (1.0 - 3.0 * M * u + 2.0 * j * j * u2)


def polar(k: Constants, mu):
    """In mu = cos(theta): Theta_mu(mu) = (dmu/dlambda)^2 = (Q + j^2 mu^2)(1 - mu^2) - L^2
    mu^2 and Theta_mu'(mu) / 2."""
    j, L, Q = k
    m2 = mu * mu
    return (Q + j * j * m2) * (1.0 - m2) - L * L * m2, \
        mu * (j * j - Q - L * L) - 2.0 * j * j * m2 * mu


def _dot(a, b):
    return jnp.sum(a * b, -1)


def rhs(y: Ray, k: Constants) -> Ray:
    """d/dlambda of the state. The angular motion in Mino time is that of a point on the unit
    sphere in the potential -j^2 cos^2(theta) / 2 (Hamilton's equations of p_theta^2 / 2 +
    L^2 / (2 sin^2) - j^2 cos^2 / 2 are the polar equation and dphi/dlambda = L / sin^2):
    d^2m/dlambda^2 = j^2 m_z (z - m_z m) - |dm|^2 m, with no coordinate singularity at the
    poles; the rest of dphi/dlambda, j P / Delta - j, depends on r alone."""
    j, L, _ = k
    _, u_acc = radial_u(k, y.u)
    z = y.mz
    v2 = y.dmx * y.dmx + y.dmy * y.dmy + y.dmz * y.dmz
    c = -(j * j * z * z + v2)          # d^2m/dlambda^2 = c m + j^2 z e_z
    u2 = y.u * y.u
    r2j2 = 1.0 + j * j * u2                  # (r^2 + j^2) / r^2
    dl = 1.0 - 2.0 * M * y.u + j * j * u2    # Delta / r^2
    P = r2j2 - j * L * u2                    # P / r^2
    # past u = 0 (infinity) and inside the horizon (Delta <= 0; a coarse step can jump over
    # it) no ray that reaches the observer goes on: NaN, which the solver backs away from
    u_acc = jnp.where((y.u > 0) & (dl > 0), u_acc, jnp.nan)
    return Ray(y.w, u_acc, y.dmx, y.dmy, y.dmz, c * y.mx, c * y.my, c * z + j * j * z,
               j * P / dl - j, r2j2 * P / (dl * u2) - j * (j * (1.0 - z * z) - L))


def constraints(y: Ray, k: Constants):
    """Along a ray, zero: (du/dlambda)^2 - U(u) (the null condition), |dm|^2 - (Q + L^2 +
    j^2 m_z^2) (Carter's constant), (m x dm)_z - L (the axial angular momentum) and
    |m|^2 - 1."""
    U, _ = radial_u(k, y.u)
    z = y.m[..., 2]
    lz = y.m[..., 0] * y.dm[..., 1] - y.m[..., 1] * y.dm[..., 0]
    return (y.w * y.w - U, _dot(y.dm, y.dm) - (k.Q + k.L * k.L + k.j * k.j * z * z),
            lz - k.L, _dot(y.m, y.m) - 1.0)


def zamo_constants(chi, r_o, theta_o, n):
    """A ray seen by the ZAMO at (r_o, theta_o) in the direction n = (n_r, n_theta, n_phi)
    (unit, its local frame; the ray arrives from there, its momentum along -n): its
    constants (E = 1), its start state at the observer (phi = t = 0), and the ratio
    E_local / E of the photon's energy in the ZAMO's frame to its conserved energy."""
    j = spin_length(chi)
    g = metric(j, r_o, theta_o)
    rho = jnp.sqrt(g.big_a / g.sigma) * g.sin     # g_phiphi^(1/2)
    e_loc = 1.0 / (g.lapse - g.omega * rho * n[..., 2])   # so that E = 1
    L = -n[..., 2] * e_loc * rho
    p_r = -n[..., 0] * e_loc * jnp.sqrt(g.sigma / g.delta)   # covariant p_r
    p_th = -n[..., 1] * e_loc * jnp.sqrt(g.sigma)            # covariant p_theta
    c = jnp.cos(theta_o)
    Q = p_th * p_th + c * c * (L * L / (g.sin * g.sin) - j * j)
    k = Constants(jnp.broadcast_to(j, L.shape), L, Q)
    zero = jnp.zeros_like(L)
    u_o = 1.0 / r_o
    # dr/dlambda = Delta p_r, du = -u^2 dr; dtheta/dlambda = p_theta along e_theta, and
    # sin(theta) dphi_L/dlambda = L / sin(theta) along e_phi
    e_th = jnp.stack([c, 0.0 * c, -g.sin])
    e_ph = jnp.array([0.0, 1.0, 0.0], dtype=e_th.dtype)
    dm0 = p_th[..., None] * e_th + (L / g.sin)[..., None] * e_ph
    y0 = Ray(u_o + zero, -u_o * u_o * g.delta * p_r, g.sin + zero, zero, c + zero,
             dm0[..., 0], dm0[..., 1], dm0[..., 2], zero, zero)
    return k, y0, e_loc


def trace(y0: Ray, k: Constants, span, n: int) -> Ray:
    """The ray traced back from y0 over a Mino span `span` (> 0) in n RK4 steps."""
    return rk4(rhs, y0, -span / n, n, k)


def trace_sweep(y0: Ray, k: Constants, span, n: int):
    """As `trace` (the end state), with the angle the ray's position swept round the hole
    over the trace (the arc length of its direction from the centre: with chi = 0 the angle
    in the ray's plane, theta for the direct image and 2 pi - theta for the one round the
    hole) and the least u = 1/r at the steps (u's equation continues through u = 0, where the
    ray reaches infinity, to negative u: a trace whose least u is not positive is no physical
    ray)."""
    def f(ya, kk):
        y, _ = ya
        d = rhs(y, kk)
        s2 = 1.0 - y.mz * y.mz
        v2 = y.dmx * y.dmx + y.dmy * y.dmy + y.dmz * y.dmz
        lz = y.mx * y.dmy - y.my * y.dmx
        w = d.phi_drag
        return d, jnp.sqrt(jnp.maximum(v2 + w * w * s2 + 2.0 * w * lz, 0.0))

    h = -span / n

    def step(carry, _):
        ya, u_min = carry
        ya = rk4_step(f, ya, h, k)
        return (ya, jnp.minimum(u_min, ya[0].u)), None

    ((end, s), u_min), _ = jax.lax.scan(step, ((y0, jnp.zeros_like(y0.u)), y0.u), None,
                                        length=n)
    return end, jnp.abs(s), u_min


def trace_path(y0: Ray, k: Constants, span, n: int) -> Ray:
    """As `trace`, with the state at every step (leading axis n + 1)."""
    h = -span / n

    def step(y, _):
        y1 = rk4_step(rhs, y, h, k)
        return y1, y1

    _, ys = jax.lax.scan(step, y0, None, length=n)
    return jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), y0, ys)


def cartesian(j, u, mu, phi):
    """Boyer-Lindquist (r = 1/u, cos(theta) = mu, phi) as the Kerr-Schild-like Cartesian
    point (sqrt(r^2 + j^2) sin(theta) cos(phi), sqrt(r^2 + j^2) sin(theta) sin(phi),
    r cos(theta)), continuous through the poles."""
    r = 1.0 / u
    rho = jnp.sqrt((r * r + j * j) * jnp.maximum(1.0 - mu * mu, 0.0))
    return jnp.stack([rho * jnp.cos(phi), rho * jnp.sin(phi), r * mu], -1)


def ray_cartesian(j, y: Ray):
    """A ray state's point as `cartesian` gives it, from m and phi_drag without an angle's
    wrap: m's (x, y) scaled by sqrt(r^2 + j^2) / |m| and turned by phi_drag."""
    r = 1.0 / y.u
    nm = jnp.sqrt(_dot(y.m, y.m))
    sc = jnp.sqrt(r * r + j * j) / nm
    c, s = jnp.cos(y.phi_drag), jnp.sin(y.phi_drag)
    x0, y0 = y.m[..., 0] * sc, y.m[..., 1] * sc
    return jnp.stack([c * x0 - s * y0, s * x0 + c * y0, r * y.m[..., 2] / nm], -1)


def shadow_edge(chi, r_o, theta_o, n: int = 256):
    """The shadow's edge for the ZAMO at (r_o, theta_o) in closed form (Grenzebach, Perlick
    and Laemmerzahl 2014): spherical photon orbits r_p between the prograde and the
    retrograde equatorial ones give the constants L(r_p), Q(r_p) of the rays that approach
    them; those reaching the observer's theta_o (Theta(theta_o) >= 0) mark the edge. Returns
    the edge's screen directions (k, 3) in the ZAMO's (e_r, e_theta, e_phi) (pointing at the
    sky; the ray arrives from there) and the orbit radii (k,), both signs of n_theta."""
    j = spin_length(chi)
    r1, r2 = photon_orbit(chi, True), photon_orbit(chi, False)
    rp = jnp.linspace(r1, r2, n + 2)[1:-1] if chi > 0 else jnp.full((n,), 1.5)
    if chi > 0:
        # the spherical photon orbits' constants (E = 1), M = 1/2
        L = -(rp ** 3 - 3.0 * M * rp * rp + j * j * rp + j * j * M) / (j * (rp - M))
        Q = -rp ** 3 * (rp ** 3 - 6.0 * M * rp * rp + 9.0 * M * M * rp - 4.0 * j * j * M) / (
            j * j * (rp - M) ** 2)
    else:   # Schwarzschild: b^2 = 27/4, every plane
        b2 = 27.0 / 4.0
        ang = jnp.linspace(0.0, jnp.pi, n)
        L = jnp.sqrt(b2) * jnp.cos(ang)
        Q = b2 - L * L
    k = Constants(jnp.full_like(L, j), L, Q)
    T, _ = polar(k, jnp.full_like(L, jnp.cos(theta_o)))
    T = T / jnp.sin(theta_o) ** 2      # Theta(theta_o) = Theta_mu / sin^2
    ok = T >= 0
    g = metric(j, r_o, theta_o)
    R, _ = radial(k, jnp.full_like(L, r_o))
    p_r = jnp.sqrt(jnp.maximum(R, 0.0)) / g.delta
    p_th = jnp.sqrt(jnp.maximum(T, 0.0))
    rho = jnp.sqrt(g.big_a / g.sigma) * g.sin
    e_loc = (1.0 - g.omega * L) / g.lapse
    # the photon's momentum in the ZAMO's frame (e_r, e_theta, e_phi)
    pr_loc = jnp.sqrt(g.delta / g.sigma) * p_r
    pth_loc = p_th / jnp.sqrt(g.sigma)
    pph_loc = L / rho
    # the sky direction is minus the momentum; the ray that grazes the orbit arrives moving
    # outwards, so n_r = -pr_loc / e_loc < 0 (towards the hole)
    n_r = -pr_loc / e_loc
    n_ph = -pph_loc / e_loc
    n_th = pth_loc / e_loc
    up = jnp.stack([n_r, n_th, n_ph], -1)
    down = jnp.stack([n_r, -n_th, n_ph], -1)
    dirs = jnp.concatenate([up[ok], down[ok][::-1]])
    return dirs, jnp.concatenate([rp[ok], rp[ok][::-1]])
