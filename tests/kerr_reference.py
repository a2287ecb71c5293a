"""An independent Kerr integrator for the tests and benchmarks: the Hamiltonian
1/2 g^{mu nu} p_mu p_nu in Boyer-Lindquist coordinates, written from the inverse Kerr metric,
integrated by scipy's DOP853 in the affine parameter (nothing of bhlut.kerr's Mino-time
formulation, only its Cartesian form of a point)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

from bhlut import kerr

M = 0.5


# The Hamiltonian 1/2 g^{mu nu} p_mu p_nu in Boyer-Lindquist coordinates, from the inverse
# Kerr metric (p_t = -1, p_phi = L fixed), with x = (t, r, theta, phi, p_r, p_theta).
def _inverse_metric(j, r, th):
    s2, c2 = jnp.sin(th) ** 2, jnp.cos(th) ** 2
    sigma = r * r + j * j * c2
    delta = r * r - 2 * M * r + j * j
    big_a = (r * r + j * j) ** 2 - j * j * delta * s2
    return (-big_a / (sigma * delta), -2 * M * r * j / (sigma * delta),
            (delta - j * j * s2) / (sigma * delta * s2), delta / sigma, 1.0 / sigma)


def _hamiltonian(q, p, j, L):
    r, th = q[1], q[2]
    gtt, gtp, gpp, grr, gthth = _inverse_metric(j, r, th)
    pt, pr, pth = -1.0, p[0], p[1]
    return 0.5 * (gtt * pt * pt + 2 * gtp * pt * L + gpp * L * L + grr * pr * pr
                  + gthth * pth * pth)


@jax.jit
def _hamilton_rhs(x, j, L):
    q, p = x[:4], x[4:]
    dq = jax.grad(lambda pp: _hamiltonian(q, pp, j, L))(p)
    dp = -jax.grad(lambda qq: _hamiltonian(qq, p, j, L))(q)
    g = _inverse_metric(j, q[1], q[2])
    dt = -g[0] + g[1] * L                     # dt/dsigma = g^{tt} p_t + g^{tphi} p_phi
    dphi = -g[1] + g[2] * L
    return jnp.array([dt, dq[0], dq[1], dphi, dp[1], dp[2]])   # (dp[0] = -dH/dt = 0)


def dop853_miss(chi, r_o, theta_o, direction, r, th, dp, rtol=1e-12):
    """Distance (Kerr-Schild-like Cartesian) from the vertex to the nearest of the points
    where the ray launched back from the observer along the solved direction, integrated by
    DOP853 (rtol), crosses the vertex's radius."""
    j = chi * M
    n = np.asarray(direction, np.float64)
    # the ZAMO frame, from the metric: lapse, frame dragging, the frame's spatial legs
    s, c = math.sin(theta_o), math.cos(theta_o)
    sigma = r_o ** 2 + j * j * c * c
    delta = r_o ** 2 - 2 * M * r_o + j * j
    big_a = (r_o ** 2 + j * j) ** 2 - j * j * delta * s * s
    omega, alpha = 2 * M * r_o * j / big_a, math.sqrt(sigma * delta / big_a)
    rho = math.sqrt(big_a / sigma) * s
    e_loc = 1.0 / (alpha - omega * rho * n[2])
    L = -n[2] * e_loc * rho
    p_r, p_th = -n[0] * e_loc * math.sqrt(sigma / delta), -n[1] * e_loc * math.sqrt(sigma)
    target = np.asarray(kerr.cartesian(j, 1.0 / r, math.cos(th), dp))

    def f(_, x):
        return -np.asarray(_hamilton_rhs(jnp.asarray(x), j, L))   # backwards in time

    def cart(x):
        return np.asarray(kerr.cartesian(j, 1.0 / x[1], np.cos(x[2]), x[3]))

    fall = lambda _, x: x[1] - (float(kerr.horizon(chi)) + 1e-3)
    fall.terminal = True
    cross = lambda _, x: x[1] - r
    x0 = [0.0, r_o, theta_o, 0.0, p_r, p_th]
    res = solve_ivp(f, (0.0, 400.0), x0, method="DOP853",
                    rtol=rtol, atol=1e-14, events=(fall, cross))
    best = np.inf
    for sg in res.t_events[1]:
        # integrated again to the crossing of the vertex's radius, so that the point is a step
        # of the integrator's own (its dense output's interpolation errs by ~1e-7 here)
        end = solve_ivp(f, (0.0, sg), x0, method="DOP853", rtol=rtol, atol=1e-14).y[:, -1]
        best = min(best, float(np.linalg.norm(cart(end) - target)))
    return best
