"""The boundary-value problem (v, p, theta) -> (psi, gamma, d, e) for primary and secondary rays.

Conventions (units a = 1, the Schwarzschild radius; angles in radians):

- `v`: viewer radius, `p`: vertex radius, both in (1, 1000]; `theta`: angle VOP at the hole's
  centre, in [0, pi].
- order 1 (primary) sweeps the angle theta from viewer to vertex; order 2 (secondary) sweeps
  2 pi - theta, round the other side of the hole.
- `psi`: angle at the viewer between the direction to the hole's centre and the direction in
  which the viewer sees the vertex, in [0, pi];
- `gamma`: angle at the vertex between the outward radial direction and the direction in which
  the photon leaves it, in the static frame, in [0, pi];
- `d`: coordinate time the light needs from vertex to viewer (the depth value);
- `e`: frequency ratio nu_observed / nu_emitted for a static emitter and a static viewer,
  sqrt((1 - 1/p) / (1 - 1/v)).

Method: shooting on the Binet equation (see `bhlut.geodesic`) with unknown q = cot(psi).
The end point u(sweep) decreases monotonically in psi, so [0, pi] brackets the root; an
element-wise safeguarded Newton solver (`bhlut.rootfind.SafeguardedNewton`, an `optimistix`
root finder) takes Newton steps in q and falls back to bisection in psi, starting from the
flat-space direction (order 1) or the critical angle of the photon sphere (order 2). Every
element is an independent scalar problem, so one forward-mode JVP gives all derivatives.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from . import geodesic
from .constants import P_MAX, R_MAX
from .rootfind import SafeguardedNewton

jax.config.update("jax_enable_x64", True)

SOLVER_VERSION = "1"


class Solution(NamedTuple):
    """Result of `solve`: arrays of the broadcast input shape."""

    psi: jax.Array
    gamma: jax.Array
    d: jax.Array
    e: jax.Array
    converged: jax.Array


def _check_domain(name, x, lo, hi, lo_open):
    x = np.asarray(x)
    if not np.issubdtype(x.dtype, np.number) or np.iscomplexobj(x):
        raise ValueError(f"{name} must be real numbers, got dtype {x.dtype}")
    bad = ~np.isfinite(x) | (x > hi) | ((x <= lo) if lo_open else (x < lo))
    if np.any(bad):
        idx = np.argwhere(bad)[0]
        val = float(x[tuple(idx)] if x.ndim else x)
        where = f" at index {tuple(int(i) for i in idx)}" if x.ndim else ""
        interval = f"({lo:g}, {hi:g}]" if lo_open else f"[{lo:g}, {hi:g}]"
        raise ValueError(f"{name} must be in {interval}, got {name}={val:g}{where}")


def validate(v, p, theta, order):
    """Raise `ValueError` naming the first value outside the domain."""
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got order={order!r}")
    _check_domain("v", v, 1.0, R_MAX, True)
    _check_domain("p", p, 1.0, R_MAX, True)
    _check_domain("theta", theta, 0.0, float(np.pi), False)


def solve(v, p, theta, order: int = 1, *, steps: int = 64, dtype="float32",
          newton_steps: int = 40, throw: bool = True) -> Solution:
    """Solve the viewer-vertex boundary-value problem for rays of one order.

    **Arguments:**
    - `v`, `p`, `theta`: viewer radius, vertex radius (in (1, 1000]) and angle VOP in [0, pi],
      broadcast against each other.
    - `order`: 1 (primary: sweep theta) or 2 (secondary: sweep 2 pi - theta).
    - `steps`: RK4 steps per ray.
    - `dtype`: "float32" (default) or "float64".
    - `newton_steps`: most Newton iterations.
    - `throw`: if True, input outside the domain raises `ValueError` naming the value; if
      False (useful under `jit`/`vmap`), no check is made and such elements come back with
      `converged = False`.

    **Returns:** a `Solution` with `psi`, `gamma` (radians), `d`, `e` and `converged`.
    """
    if throw:
        validate(v, p, theta, order)
    elif order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got order={order!r}")
    dt = jnp.dtype(dtype)
    if dt not in (jnp.float32, jnp.float64):
        raise ValueError(f"dtype must be float32 or float64, got dtype={dtype!r}")
    v, p, theta = jnp.broadcast_arrays(jnp.asarray(v, dt), jnp.asarray(p, dt),
                                       jnp.asarray(theta, dt))
    kw = dict(order=order, steps=int(steps))
    traced = any(isinstance(x, jax.core.Tracer) for x in (v, p, theta))
    if traced or v.size < 4 * _MIN_SECOND_PASS:
        return _solve(v, p, theta, newton_steps=int(newton_steps), **kw)
    return _solve_two_pass(v, p, theta, int(newton_steps), kw)


# Newton iterations of the first pass over all elements; the few elements that need more
# (rays that graze the photon sphere) are gathered and finished in a second, small batch, so
# the whole batch no longer waits for its slowest element. Measured on 200,000 uniform points:
# after 3 iterations 8% of primary rays remain, after 8 iterations 0.3% of secondary rays.
_FIRST_PASS = {1: 3, 2: 8}
_MIN_SECOND_PASS = 256


def _solve_two_pass(v, p, theta, newton_steps, kw):
    shape = v.shape
    v, p, theta = v.ravel(), p.ravel(), theta.ravel()
    sol = _solve(v, p, theta, newton_steps=_FIRST_PASS[kw["order"]], **kw)
    bad = np.flatnonzero(~np.asarray(sol.converged))
    if bad.size:
        n = max(_MIN_SECOND_PASS, 1 << int(np.ceil(np.log2(bad.size))))  # few distinct shapes
        idx = jnp.asarray(np.concatenate([bad, np.full(n - bad.size, bad[0])]))
        sub = _solve(v[idx], p[idx], theta[idx], sol.psi[idx], newton_steps=newton_steps, **kw)
        at = jnp.asarray(bad)
        sol = Solution(*(a.at[at].set(b[: bad.size]) for a, b in zip(sol, sub)))
    return Solution(*(a.reshape(shape) for a in sol))


def solve_nodes(v, p, theta, order: int, *, steps: int = 64, dtype="float32",
                r_max: float = P_MAX) -> Solution:
    """As `solve(throw=False)`, for table nodes: vertex radii up to `r_max` are allowed."""
    dt = jnp.dtype(dtype)
    v, p, theta = (jnp.asarray(x, dt) for x in (v, p, theta))
    return _solve_two_pass(v, p, theta, 40, dict(order=order, steps=int(steps),
                                                 r_max=float(r_max)))


def shooting_residual(psi, v, p, sweep, steps: int):
    """The shooting residual whose root in psi is the ray: (u(sweep) - u_p) / u_p.

    The ray leaves the viewer at radius v at incidence angle psi and is integrated over the
    swept angle `sweep` (theta for order 1, 2 pi - theta for order 2); zero when it arrives at
    radius p. Smooth in all four arguments, so the implicit-function theorem gives the solution's
    derivatives from its partial derivatives (`bhlut.mesh_opt.implicit`).
    """
    u0 = 1 / v
    k0 = u0 * jnp.sqrt((v - 1) / v)  # u'(0) = k0 cot(psi); (v - 1)/v is exact near the horizon
    du, _w = geodesic.shoot(u0, k0 / jnp.tan(psi), sweep, steps)
    return (du - (v - p) / (v * p)) / (1 / p)  # u_p - u_v formed without cancellation


@partial(jax.jit, static_argnames=("order", "steps", "newton_steps", "r_max"))
def _solve(v, p, theta, guess=None, *, order, steps, newton_steps, r_max=R_MAX):
    dt = v.dtype
    pi = jnp.asarray(np.pi, dt)
    in_domain = (v > 1) & (v <= R_MAX) & (p > 1) & (p <= r_max) & (theta >= 0) & (theta <= pi)
    sweep = theta if order == 1 else 2 * pi - theta
    # Order 1 at theta = 0 is the radial ray (no sweep): solved in closed form below. Such
    # elements get a harmless stand-in problem so that they cannot disturb the batch. So are
    # sweeps below sqrt(tiny) (1.5e-154 rad in float64, 1.1e-19 in float32): their psi, at
    # most the sweep over (v - p) / p, is below the closed form's rounding, and cot(psi)^2
    # would overflow (found by tests/test_properties.py: theta = 1.3e-233 did not converge).
    radial = sweep <= jnp.sqrt(jnp.finfo(dt).tiny)
    sweep_s = jnp.where(radial, jnp.asarray(0.5, dt), sweep)
    v_s = jnp.where(in_domain, v, 2.0)
    p_s = jnp.where(in_domain & ~radial, p, v_s)
    u0 = 1 / v_s
    up = 1 / p_s
    # 1 - 1/r is formed as (r - 1)/r: r - 1 is exact in floating point near the horizon.
    k0 = u0 * jnp.sqrt((v_s - 1) / v_s)  # u'(0) = k0 cot(psi)

    def residual(psi, _args):
        return shooting_residual(psi, v_s, p_s, sweep_s, steps)

    tiny = jnp.finfo(dt).tiny
    eps = jnp.finfo(dt).eps
    zeros = jnp.zeros_like(v)
    if order == 1:
        # Start from the flat-space direction.
        if guess is None:
            guess = jnp.arctan2(p_s * jnp.sin(sweep_s), v_s - p_s * jnp.cos(sweep_s))
    else:
        # Secondary rays pass close to the photon sphere: start from its critical angle psi_c
        # (Newton in q again; the bracket [0, pi] takes care of the logarithmic winding).
        if guess is None:
            sin_c = jnp.clip(geodesic.B_CRIT * k0, 0.0, 1.0)
            guess = jnp.where(v_s > 1.5, jnp.arcsin(sin_c), pi - jnp.arcsin(sin_c))
    lower, upper = zeros, jnp.full_like(v, pi)

    def to_newton(y, _args):
        return 1 / jnp.tan(y)

    def from_newton(z, _args):
        return jnp.arctan2(jnp.ones_like(z), z)

    guess = jnp.clip(guess, jnp.maximum(lower, tiny), jnp.minimum(upper, pi * (1 - eps)))
    # Stop once a Newton step is below tol relative: the step just taken is then accurate to
    # about tol^2 (quadratic convergence), far below the rounding level.
    tol = float(eps) ** 0.75
    solver = SafeguardedNewton(rtol=tol, atol=float(tiny), to_newton=to_newton,
                               from_newton=from_newton)
    sol = optx.root_find(residual, solver, guess,
                         options=dict(lower=lower, upper=upper), max_steps=newton_steps,
                         throw=False)
    psi = sol.value
    q = 1 / jnp.tan(psi)
    w0 = k0 * q
    b = 1 / (k0 * jnp.sqrt(1 + q * q))
    du_end, w_end, t_bounded = geodesic.shoot_with_time(u0, w0, b, sweep_s, steps)
    gamma = jnp.arctan2(up * jnp.sqrt((p_s - 1) / p_s), w_end)

    rs_v = v_s + jnp.log(v_s - 1)
    rs_p = p_s + jnp.log(p_s - 1)
    periapsis = (w0 > 0) & (w_end < 0)
    apoapsis = (w0 < 0) & (w_end > 0)
    c = jnp.minimum(1 / (b * b), 4.0 / 27.0)
    u_tp = geodesic.turning_point(c, periapsis)
    rs_tp = geodesic.tortoise(jnp.clip(u_tp, 1e-6, 1 - 1e-7))
    tv = jnp.where(periapsis | apoapsis, jnp.abs(rs_v - rs_tp) + jnp.abs(rs_tp - rs_p),
                   jnp.abs(rs_v - rs_p))
    d = tv + t_bounded
    e = geodesic.redshift(v, p)
    converged = (in_domain & sol.stats["converged"] & jnp.isfinite(psi) & jnp.isfinite(d)
                 & jnp.isfinite(gamma))

    # Closed form for the radial order-1 ray (theta = 0).
    inward = p < v
    psi_r = jnp.where(p == v, pi / 2, jnp.where(inward, 0.0, pi))
    gamma_r = jnp.where(p == v, pi / 2, jnp.where(inward, 0.0, pi))
    d_r = jnp.abs((v + jnp.log(v - 1)) - (p + jnp.log(p - 1)))
    psi = jnp.where(radial, psi_r, psi)
    gamma = jnp.where(radial, gamma_r, gamma)
    d = jnp.where(radial, d_r, d)
    converged = jnp.where(radial, in_domain, converged)
    return Solution(psi.astype(dt), gamma.astype(dt), d.astype(dt), e.astype(dt), converged)
