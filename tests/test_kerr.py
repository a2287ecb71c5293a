"""Kerr rays and the point-to-point problem (bhlut.kerr, bhlut.kerr_bvp) against things that
are not the code under test: the Schwarzschild solver at chi = 0, the conserved
quantities along rays, an independent integrator (scipy's DOP853 on the Hamiltonian in
Boyer-Lindquist coordinates, tests/kerr_reference.py), the equatorial circular
photon orbits from R = R' = 0 solved here, the shadow's edge in closed form (rays just inside
fall in, just outside escape), and finite differences of the screen direction."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bhlut import kerr, kerr_bvp, solve
from kerr_reference import dop853_miss

M = 0.5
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
        miss = dop853_miss(0.9, R_O, THETA_O, one.direction, r[i], th[i], dp[i])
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


@functools.lru_cache(maxsize=None)
def _float32_against_float64(order):
    r, th, dp = _vertices(600, 7, r_lo=float(kerr.horizon(0.9)) + 0.05)
    obs = np.array([R_O * math.sin(THETA_O), 0.0, R_O * math.cos(THETA_O)])
    pts = np.stack([r * np.sin(th) * np.cos(dp), r * np.sin(th) * np.sin(dp), r * np.cos(th)], -1)
    far = (np.linalg.norm(pts - obs, axis=1) > 0.5) & (r > 1.2)
    a = kerr_bvp.solve_kerr(0.9, R_O, THETA_O, r, th, dp, order=order, steps=64, dtype="float32")
    b = kerr_bvp.solve_kerr(0.9, R_O, THETA_O, r, th, dp, order=order, steps=512)
    both = np.asarray(a.converged) & np.asarray(b.converged)
    d = np.degrees(np.linalg.norm(np.asarray(a.direction, np.float64)
                                  - np.asarray(b.direction), axis=1))
    return both, d[both & far].max()


@pytest.mark.parametrize("order,converged", [(1, 0.99), (2, 0.94)])
def test_float32_against_float64(order, converged):
    """float32 (64 steps) against float64 (512 steps) at chi = 0.9 (r+ = 0.72): the share of
    rays both solve (order 2 leaves about 5 % unconverged: rays that loop nearly a full turn,
    and rays next to the horizon), and the screen direction for vertices farther than 0.5
    from the observer (there the direction turns fastest with the point) and than r = 1.2
    from the hole: within 1e-4 deg for order 1; order 2 within 1e-2 deg here (its 1e-4 target
    is the strict xfail below). Between the horizon and r = 1.2 float32's rounding, amplified
    along rays that graze the photon region, leaves up to about 1e-2 deg."""
    both, worst = _float32_against_float64(order)
    assert both.mean() >= converged, both.mean()
    assert worst <= (1e-4 if order == 1 else 1e-2), worst


@pytest.mark.xfail(strict=True, reason="order 2 in float32 at 64 steps: up to 2e-3 deg from "
                   "float64 on rays that loop close to the photon orbit")
def test_float32_order_2_within_1e4_degrees():
    _, worst = _float32_against_float64(2)
    assert worst <= 1e-4, worst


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
