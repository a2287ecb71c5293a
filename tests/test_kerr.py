"""Kerr rays and the point-to-point problem (bhlut.kerr, bhlut.kerr_bvp) against things that
are not the code under test: today's Schwarzschild solver at chi = 0, the conserved
quantities along rays, an independent integrator (scipy's DOP853 on the Hamiltonian in
Boyer-Lindquist coordinates, written here from the inverse metric), the equatorial circular
photon orbits from R = R' = 0 solved here, the shadow's edge in closed form (rays just inside
fall in, just outside escape), and finite differences of the screen direction."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bhlut import kerr, kerr_bvp, solve

M = 0.5
RTOL = 1e-12
R_O, THETA_O = 20.0, math.radians(60.0)


def _vertices(n, seed, r_lo=1.3, r_hi=30.0, polar_margin=0.05):
    rng = np.random.default_rng(seed)
    r = np.exp(rng.uniform(np.log(r_lo), np.log(r_hi), n))
    th = rng.uniform(polar_margin, np.pi - polar_margin, n)
    dp = rng.uniform(-np.pi, np.pi, n)
    return r, th, dp


def _separation(theta_o, th, dp):
    o = np.array([np.sin(theta_o), 0.0, np.cos(theta_o)])
    ph = np.stack([np.sin(th) * np.cos(dp), np.sin(th) * np.sin(dp), np.cos(th)], -1)
    return np.arccos(np.clip(ph @ o, -1.0, 1.0))


@pytest.mark.parametrize("order", [1, 2])
def test_zero_spin_is_the_schwarzschild_solver(order):
    """chi = 0: the angle from the hole's direction is the Schwarzschild solver's psi within
    1e-6 deg (float64; both at 512 RK4 steps, each ray's error then ~1e-8 deg), the
    travel time its d within 1e-5 (relative; the Schwarzschild solver's d carries ~1e-6)."""
    r, th, dp = _vertices(48, 1)
    s = kerr_bvp.solve_kerr(0.0, R_O, THETA_O, r, th, dp, order=order, steps=512)
    ref = solve(R_O, r, _separation(THETA_O, th, dp), order=order, dtype="float64", steps=512)
    assert np.all(s.converged) and np.all(ref.converged)
    dpsi = np.degrees(np.abs(np.asarray(s.psi) - np.asarray(ref.psi)))
    assert dpsi.max() <= 1e-6, dpsi.max()
    rel = np.abs(np.asarray(s.time) / np.asarray(ref.d) - 1.0)
    assert rel.max() <= 1e-5, rel.max()


def test_constants_hold_along_rays():
    """The null condition, Carter's constant, L and |m| = 1 along rays at chi = 0.9 through
    turning points and past the poles: within 1e-9 of their scale (float64, 4,000 steps; RK4
    drifts like h^4, about 4e-10 here)."""
    rng = np.random.default_rng(3)
    n = rng.normal(size=(64, 3))
    n[:, 0] = -np.abs(n[:, 0]) - 0.3            # towards the hole, some close to its edge
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    k, y0, _ = kerr.zamo_constants(0.9, R_O, THETA_O, jnp.asarray(n))
    path = kerr.trace_path(y0, k, 1.5, 4000)
    u_h = 1.0 / float(kerr.horizon(0.9))
    # before any fall-in, and before u = 1/r passes 0 (the ray's escape, at finite lambda)
    outside = np.asarray(jnp.cumsum((path.u > 0.98 * u_h) | (path.u < 1e-3), 0) == 0)
    scale = np.asarray(k.Q + k.L ** 2 + 1.0)
    for c in kerr.constraints(path, k):
        err = np.where(outside, np.abs(np.asarray(c)) / scale, 0.0)
        assert err.max() <= 1e-9, err.max()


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


def _dop853_miss(chi, sol, r, th, dp):
    """Distance (Kerr-Schild-like Cartesian) from the vertex to the nearest of the points
    where the ray launched back from the observer along the solved direction, integrated by
    DOP853 (rtol 1e-12), crosses the vertex's radius."""
    j = chi * M
    n = np.asarray(sol.direction, np.float64)
    # the ZAMO frame, from the metric: lapse, frame dragging, the frame's spatial legs
    s, c = math.sin(THETA_O), math.cos(THETA_O)
    sigma = R_O ** 2 + j * j * c * c
    delta = R_O ** 2 - 2 * M * R_O + j * j
    big_a = (R_O ** 2 + j * j) ** 2 - j * j * delta * s * s
    omega, alpha = 2 * M * R_O * j / big_a, math.sqrt(sigma * delta / big_a)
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
    x0 = [0.0, R_O, THETA_O, 0.0, p_r, p_th]
    res = solve_ivp(f, (0.0, 400.0), x0, method="DOP853",
                    rtol=RTOL, atol=1e-14, events=(fall, cross))
    best = np.inf
    for sg in res.t_events[1]:
        # integrated again to the crossing of the vertex's radius, so that the point is a step
        # of the integrator's own (its dense output's interpolation errs by ~1e-7 here)
        end = solve_ivp(f, (0.0, sg), x0, method="DOP853", rtol=RTOL, atol=1e-14).y[:, -1]
        best = min(best, float(np.linalg.norm(cart(end) - target)))
    return best


@pytest.mark.parametrize("order", [1, 2])
def test_an_independent_integrator_passes_through_the_vertex(order):
    """DOP853 on the Boyer-Lindquist Hamiltonian, launched along the solved direction (float64,
    512 steps), passes within 1e-8 r of the vertex (chi = 0.9; vertices whose rays keep
    clear of the poles, where the Boyer-Lindquist Hamiltonian is singular)."""
    r = np.array([3.0, 8.0, 15.0])
    th = np.radians([80.0, 100.0, 70.0])
    dp = np.radians([150.0, -120.0, 170.0])
    sol = kerr_bvp.solve_kerr(0.9, R_O, THETA_O, r, th, dp, order=order, steps=512)
    assert np.all(sol.converged)
    for i in range(len(r)):
        one = jax.tree_util.tree_map(lambda a: a[i], sol)
        miss = _dop853_miss(0.9, one, r[i], th[i], dp[i])
        assert miss <= 1e-8 * r[i], (i, miss)


@pytest.mark.parametrize("chi", [0.5, 0.9, 0.99])
def test_circular_photon_orbits(chi):
    """The equatorial circular photon orbits, solved here from R(r) = R'(r) = 0 with Q = 0
    (R = 0 gives L(r) in closed form, then R'(r) = 0 by brentq), at the closed form
    2 M (1 + cos(2/3 arccos(-+chi))) to 1e-10; a ray launched along one stays on it (float64:
    |r - r_ph| < 1e-6 over a quarter turn, the orbit being unstable)."""
    from scipy.optimize import brentq

    j = chi * M
    for prograde, sign, bracket in ((True, 1.0, (float(kerr.horizon(chi)) + 1e-6, 1.5)),
                                    (False, -1.0, (1.5, 2.0))):
        def L_of(r):   # R = 0: P = sign sqrt(Delta) (L - j), solved for L
            sd = sign * math.sqrt(r * r - 2 * M * r + j * j)
            return (r * r + j * j + sd * j) / (j + sd)

        def dR(r):
            L = L_of(r)
            P = r * r + j * j - j * L
            return 4 * r * P - (2 * r - 2 * M) * (L - j) ** 2

        r_ph = brentq(dR, *bracket, xtol=1e-15)
        L_ph = L_of(r_ph)
        assert abs(r_ph - float(kerr.photon_orbit(chi, prograde))) <= 1e-10
        k = kerr.Constants(jnp.asarray(j), jnp.asarray(L_ph), jnp.asarray(0.0))
        z = jnp.asarray(0.0)
        y0 = kerr.Ray(jnp.asarray(1.0 / r_ph), z, jnp.asarray(1.0), z, z, z, jnp.asarray(L_ph),
                      z, z, z)
        path = kerr.trace_path(y0, k, 0.5 * math.pi / abs(L_ph), 400)
        assert np.max(np.abs(1.0 / np.asarray(path.u) - r_ph)) < 1e-6


@pytest.mark.parametrize("chi,theta_o_deg", [(0.9, 60.0), (0.9, 90.0), (0.99, 75.0), (0.0, 90.0)])
def test_shadow_edge_in_closed_form(chi, theta_o_deg):
    """The shadow's edge for a ZAMO at r_o = 20 (Grenzebach, Perlick and Laemmerzahl 2014):
    rays 0.2 % inside it (towards the edge's centre on screen) fall into the hole, rays
    0.2 % outside escape."""
    th_o = math.radians(theta_o_deg)
    dirs, _ = kerr.shadow_edge(chi, R_O, th_o, n=24)
    dirs = np.asarray(dirs)
    psi = np.arccos(np.clip(-dirs[:, 0], -1, 1))
    xy = dirs[:, 1:] / np.linalg.norm(dirs[:, 1:], axis=1, keepdims=True) * psi[:, None]
    centre = xy.mean(0)
    u_h = 1.0 / float(kerr.horizon(chi))
    for f, falls in ((0.998, True), (1.002, False)):
        z = centre + f * (xy - centre)
        n = np.asarray(kerr_bvp.screen_direction(jnp.asarray(z[:, 0]), jnp.asarray(z[:, 1])))
        k, y0, _ = kerr.zamo_constants(chi, R_O, th_o, jnp.asarray(n))
        path = kerr.trace_path(y0, k, 12.0, 12000)
        u = np.asarray(path.u)
        fell = np.argmax(u > 0.98 * u_h, 0)
        fell = np.where(np.any(u > 0.98 * u_h, 0), fell, u.shape[0])
        esc = np.argmax(u < 1.0 / 200.0, 0)
        esc = np.where(np.any(u < 1.0 / 200.0, 0), esc, u.shape[0])
        if falls:
            assert np.all(fell < esc), np.nonzero(fell >= esc)
        else:
            assert np.all(esc < fell), np.nonzero(esc >= fell)


def test_float32_within_1e4_degrees_of_float64():
    """float32 (64 steps) against float64 (512 steps): the screen direction within 1e-4 deg
    for vertices farther than 0.5 from the observer (there the direction turns fastest with
    the point) and farther than r = 1.2 from the hole, at chi = 0.9 (r+ = 0.72), both orders.
    Between the horizon and r = 1.2 float32's rounding, amplified along rays that graze the
    photon region, leaves up to about 1e-2 deg (benchmarks/results/kerr.md)."""
    r, th, dp = _vertices(1500, 7, r_lo=float(kerr.horizon(0.9)) + 0.05)
    obs = np.array([R_O * math.sin(THETA_O), 0.0, R_O * math.cos(THETA_O)])
    pts = np.stack([r * np.sin(th) * np.cos(dp), r * np.sin(th) * np.sin(dp), r * np.cos(th)], -1)
    far = (np.linalg.norm(pts - obs, axis=1) > 0.5) & (r > 1.2)
    for order in (1, 2):
        a = kerr_bvp.solve_kerr(0.9, R_O, THETA_O, r, th, dp, order=order, steps=64,
                                dtype="float32")
        b = kerr_bvp.solve_kerr(0.9, R_O, THETA_O, r, th, dp, order=order, steps=512)
        both = np.asarray(a.converged) & np.asarray(b.converged)
        assert both.mean() > 0.95, both.mean()   # (the rest: order 2 next to the horizon)
        both &= far
        d = np.degrees(np.linalg.norm(np.asarray(a.direction, np.float64)
                                      - np.asarray(b.direction), axis=1))
        assert d[both].max() <= 1e-4, (order, d[both].max())


def test_gradients_against_finite_differences():
    """jax.grad of the screen direction's components with respect to chi, theta_o and the
    vertex's (r, theta, delta phi), by the implicit derivative of the point-to-point
    problem, within 1e-5 relative of central differences (float64, steps 512)."""
    r, th, dp = np.array([6.0, 12.0]), np.radians([75.0, 110.0]), np.radians([140.0, -100.0])
    for order in (1, 2):
        sol = kerr_bvp.solve_kerr(0.9, R_O, THETA_O, r, th, dp, order=order, steps=512)
        z = jnp.stack([sol.psi * jnp.cos(sol.xi), sol.psi * jnp.sin(sol.xi), sol.span], -1)

        def f(x):
            chi, theta_o, rr, tt, pp = x
            n = kerr_bvp.direction(chi, R_O, theta_o, rr, tt, pp, z, steps=512)
            return n[:, 1:].sum() + 0.3 * n[:, 2].sum()

        x0 = jnp.array([0.9, THETA_O, 1.0, 1.0, 1.0])
        # the last three scale the vertices' coordinates (r, theta, dphi) together
        def g(x):
            return f((x[0], x[1], x[2] * r, x[3] * th, x[4] * dp))

        grad = np.asarray(jax.grad(g)(x0))
        for i in range(5):
            h = 1e-5
            e = np.zeros(5)
            e[i] = h
            fd = (float(g(x0 + e)) - float(g(x0 - e))) / (2 * h)
            assert abs(grad[i] - fd) <= 1e-5 * max(abs(fd), 1e-3), (order, i, grad[i], fd)


@pytest.mark.parametrize("kw,match", [
    (dict(chi=1.0), "spin chi must be in"), (dict(chi=-0.1), "spin chi must be in"),
    (dict(chi=float("nan")), "spin chi must be in"),
    (dict(r_o=0.6), "r_o=0.6: the observer inside the horizon"),
    (dict(r_o=0.9), "r_o=0.9: observers closer than"),
    (dict(r=0.7), "r=0.7: a vertex inside the horizon"),
    (dict(theta=float("nan")), "theta must be finite"),
])
def test_bad_input_is_one_line(kw, match):
    args = dict(chi=0.9, r_o=20.0, theta_o=1.0, r=5.0, theta=1.0, dphi=2.0)
    args.update(kw)
    with pytest.raises(ValueError, match=match) as exc:
        kerr_bvp.solve_kerr(args["chi"], args["r_o"], args["theta_o"], args["r"], args["theta"],
                            args["dphi"])
    assert "\n" not in str(exc.value)


def test_throw_false_marks_bad_elements():
    """throw=False: no check; an element inside the horizon comes back not converged."""
    s = kerr_bvp.solve_kerr(0.9, R_O, THETA_O, np.array([5.0, 0.5]), np.array([1.0, 1.0]),
                            np.array([2.0, 2.0]), throw=False, steps=512)
    assert bool(s.converged[0]) and not bool(s.converged[1])
