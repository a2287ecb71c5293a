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

The square roots change sign at the radial and polar turning points; the state here carries
the velocities dr/dlambda and dtheta/dlambda and integrates their derivatives R'(r) / 2 and
Theta'(theta) / 2 instead, which are smooth through the turning points. R = (dr/dlambda)^2
and Theta = (dtheta/dlambda)^2 hold along the ray (`constraints`: the null condition and
Carter's constant, checked by the tests). With chi = 0 these are Schwarzschild's rays.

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
    """A ray's state in Mino time: position (r, theta, phi, t) and the velocities
    dr/dlambda, dtheta/dlambda."""

    r: jax.Array
    ur: jax.Array
    theta: jax.Array
    uth: jax.Array
    phi: jax.Array
    t: jax.Array


class Constants(NamedTuple):
    """The spin length and a ray's constants of motion (E = 1): axial angular momentum L
    and Carter's constant Q."""

    j: jax.Array
    L: jax.Array
    Q: jax.Array


def radial(k: Constants, r):
    """R(r) and R'(r) / 2."""
    j, L, Q = k
    P = r * r + j * j - j * L
    K = Q + (L - j) ** 2
    delta = r * r - 2.0 * M * r + j * j
    return P * P - delta * K, 2.0 * r * P - (r - M) * K


def polar(k: Constants, theta):
    """Theta(theta) and Theta'(theta) / 2."""
    j, L, Q = k
    s, c = jnp.sin(theta), jnp.cos(theta)
    s2 = s * s
    return Q + j * j * c * c - L * L * c * c / s2, c * (L * L / (s2 * s) - j * j * s)


def rhs(y: Ray, k: Constants) -> Ray:
    """d/dlambda of the state."""
    j, L, _ = k
    _, r_acc = radial(k, y.r)
    _, th_acc = polar(k, y.theta)
    s = jnp.sin(y.theta)
    s2 = s * s
    r2j2 = y.r * y.r + j * j
    P = r2j2 - j * L
    delta = y.r * y.r - 2.0 * M * y.r + j * j
    return Ray(y.ur, r_acc, y.uth, th_acc, j * P / delta - j + L / s2,
               r2j2 * P / delta - j * (j * s2 - L))


def constraints(y: Ray, k: Constants):
    """(dr/dlambda)^2 - R(r) and (dtheta/dlambda)^2 - Theta(theta): zero along a ray (the null
    condition and Carter's constant)."""
    R, _ = radial(k, y.r)
    T, _ = polar(k, y.theta)
    return y.ur * y.ur - R, y.uth * y.uth - T


def zamo_constants(chi, r_o, theta_o, n):
    """A ray seen by the ZAMO at (r_o, theta_o) in the direction n = (n_r, n_theta, n_phi)
    (unit, its local frame; the ray arrives from there, its momentum along -n): its
    constants (E = 1) and its start (r_o, dr/dlambda, theta_o, dtheta/dlambda, 0, 0), and the
    ratio E_local / E of the photon's energy in the ZAMO's frame to its conserved energy."""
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
    y0 = Ray(jnp.broadcast_to(r_o, L.shape) + zero, g.delta * p_r,
             jnp.broadcast_to(theta_o, L.shape) + zero, p_th, zero, zero)
    return k, y0, e_loc


def trace(y0: Ray, k: Constants, span, n: int) -> Ray:
    """The ray traced back from y0 over a Mino span `span` (> 0) in n RK4 steps."""
    return rk4(rhs, y0, -span / n, n, k)


def trace_path(y0: Ray, k: Constants, span, n: int) -> Ray:
    """As `trace`, with the state at every step (leading axis n + 1)."""
    h = -span / n

    def step(y, _):
        y1 = rk4_step(rhs, y, h, k)
        return y1, y1

    _, ys = jax.lax.scan(step, y0, None, length=n)
    return jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), y0, ys)


def cartesian(j, r, theta, phi):
    """Boyer-Lindquist (r, theta, phi) as the Kerr-Schild-like Cartesian point
    (sqrt(r^2 + j^2) sin(theta) cos(phi), sqrt(r^2 + j^2) sin(theta) sin(phi), r cos(theta)),
    continuous through the poles."""
    rho = jnp.sqrt(r * r + j * j) * jnp.sin(theta)
    return jnp.stack([rho * jnp.cos(phi), rho * jnp.sin(phi), r * jnp.cos(theta)], -1)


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
    T, _ = polar(k, jnp.full_like(L, theta_o))
    ok = T >= 0
    g = metric(j, r_o, theta_o)
    R, _ = radial(k, jnp.full_like(L, r_o))
    p_r = jnp.sqrt(jnp.maximum(R, 0.0)) / g.delta
    p_th = jnp.sqrt(jnp.maximum(T, 0.0))
    rho = jnp.sqrt(g.big_a / g.sigma) * g.sin
    e_loc = (1.0 - g.omega * L) / g.lapse
    # the arriving photon moves inwards... traced back it goes in; its momentum's local parts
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
