"""The Kerr point-to-point problem: where a ZAMO at (r_o, theta_o) sees a point (r, theta,
delta phi) round a hole of spin chi, for the direct image (order 1) and the first image round
the hole (order 2).

The unknowns of each ray are the screen direction in tangent-plane coordinates (x, y) =
psi (cos xi, sin xi) about the direction of the hole (psi the angle from it, xi the azimuth
from e_theta towards e_phi in the ZAMO's frame; regular at psi = 0, where the Einstein ring is)
and the Mino span of the ray from the observer to the point. Newton's method (optimistix, a
3 x 3 Jacobian per ray by forward differentiation through the RK4 ray) drives the traced ray's
end onto the point in Cartesian form (`kerr.cartesian`, continuous through the poles). The
orders are those of Schwarzschild continued in spin: each ray starts from the Schwarzschild
solution (`bhlut.solve` in the plane of hole, observer and point) and is followed through a
few spins up to chi, Newton's method at each (`PASSES`: all rays first straight to chi; those
left unconverged through spins ever closer together).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from . import kerr
from .jit import jit
from .rootfind import BlockNewton


class KerrSolution(NamedTuple):
    """Per ray: `direction` (..., 3) the unit screen direction in the ZAMO's (e_r, e_theta,
    e_phi) (towards the sky the light arrives from), `psi` and `xi` (radians: the angle from
    the hole's direction -e_r and the azimuth from e_theta towards e_phi), `time` the
    coordinate travel time from the point to the observer, `L` and `Q` the photon's constants
    (E = 1), `ur` and `uth` its dr/dlambda and dtheta/dlambda at the point (their signs are
    those of the photon's motion there), `e_obs` the photon's energy in the ZAMO's frame over
    E, `span` the Mino span, `miss` the distance from the traced end to the point, and
    `converged`."""

    direction: jax.Array
    psi: jax.Array
    xi: jax.Array
    time: jax.Array
    L: jax.Array
    Q: jax.Array
    ur: jax.Array
    uth: jax.Array
    e_obs: jax.Array
    span: jax.Array
    miss: jax.Array
    converged: jax.Array


def screen_direction(x, y):
    """The unit direction of tangent-plane coordinates (x, y): psi = |(x, y)| from -e_r."""
    psi = jnp.sqrt(x * x + y * y)
    small = psi < 1e-4
    ps = jnp.where(small, 1.0, psi)
    sinc = jnp.where(small, 1.0 - psi * psi / 6.0, jnp.sin(ps) / ps)
    return jnp.stack([-jnp.cos(psi), x * sinc, y * sinc], -1)


def _end(z, chi, r_o, theta_o, steps):
    """The traced ray's end state, its constants and e_obs for unknowns z = (x, y, span)."""
    n = screen_direction(z[..., 0], z[..., 1])
    k, y0, e_loc = kerr.zamo_constants(chi, r_o, theta_o, n)
    return kerr.trace(y0, k, z[..., 2], steps), k, e_loc


def _tol(dtype) -> float:
    """Newton's step tolerance of a working precision."""
    return 1e-11 if jnp.dtype(dtype) == jnp.float64 else 1e-5


def _residual(z, args):
    chi, r_o, theta_o, target, steps = args
    end, k, _ = _end(z, chi, r_o, theta_o, steps)
    return kerr.ray_cartesian(k.j, end) - target, None


def _max_step(z):
    """Newton's steps limited on screen to a quarter of the angle from the hole's direction
    (at least 0.005 rad: the order-2 images lie in a thin annulus) and to half the span."""
    lim = jnp.maximum(0.25 * jnp.sqrt(z[..., 0] ** 2 + z[..., 1] ** 2), 0.005)
    return jnp.stack([lim, lim, 0.5 * jnp.abs(z[..., 2])], -1)


def start(r_o, theta_o, r, theta, dphi, order: int, dtype, beta=None):
    """Schwarzschild's solution of the same positions: (x, y, span) per ray (float64 host
    arrays; the ray in the plane of hole, observer and point, `bhlut.solve`). `beta`: the
    plane's azimuth about the observer's direction where it is known (a point on the line
    through hole and observer, where Schwarzschild's image is a ring, then starts at that
    azimuth); default from the points (e_theta on that line)."""
    from .bvp import solve

    o = np.array([np.sin(theta_o), 0.0, np.cos(theta_o)])
    e_th = np.array([np.cos(theta_o), 0.0, -np.sin(theta_o)])
    e_ph = np.array([0.0, 1.0, 0.0])
    ph = np.stack([np.sin(theta) * np.cos(dphi), np.sin(theta) * np.sin(dphi), np.cos(theta)], -1)
    cos_sep = np.clip(ph @ o, -1.0, 1.0)
    sep = np.arccos(cos_sep)
    side = ph - cos_sep[..., None] * o
    ns = np.linalg.norm(side, axis=-1)
    side = np.where(ns[..., None] > 1e-12, side / np.where(ns > 0, ns, 1.0)[..., None], e_th)
    if beta is not None:
        beta = np.broadcast_to(beta, ns.shape)
        side = np.cos(beta)[..., None] * e_th + np.sin(beta)[..., None] * e_ph
    sol = solve(np.broadcast_to(r_o, r.shape), np.maximum(r, START_RADIUS), sep, order=order,
                dtype="float64", throw=False)
    psi = np.asarray(sol.psi, np.float64)
    s = 1.0 if order == 1 else -1.0
    x, y = s * psi * (side @ e_th), s * psi * (side @ e_ph)
    b = r_o * np.sin(psi) / math.sqrt(1.0 - 1.0 / r_o)
    sweep = sep if order == 1 else 2.0 * np.pi - sep
    radial = np.abs(1.0 / np.maximum(r, START_RADIUS) - 1.0 / r_o)
    span = np.where(b > 1e-9, sweep / np.where(b > 1e-9, b, 1.0), radial)
    return np.stack([x, y, span], -1).astype(dtype)


# Points closer than this start from Schwarzschild's ray to this radius (the Schwarzschild
# horizon is r = 1), and the continuation in spin brings the target in to them.
START_RADIUS = 1.05


def _target(chi, r, theta, dphi, share):
    """The point aimed at when the spin is share * chi: the point itself, or for points inside
    START_RADIUS one whose height above the horizon of spin share * chi moves linearly from
    START_RADIUS - 1 (at chi = 0) to the point's own."""
    j = kerr.spin_length(chi * share)
    gap0 = START_RADIUS - 1.0
    gap1 = r - kerr.horizon(chi)
    r_s = jnp.where(r < START_RADIUS, kerr.horizon(chi * share) + gap0 + share * (gap1 - gap0), r)
    return kerr.cartesian(j, 1.0 / r_s, jnp.cos(theta), dphi)


def validate(chi, r_o, theta_o, r, theta, dphi) -> None:
    """ValueError naming the first value outside the problem's domain."""
    if not (np.isfinite(chi) and 0.0 <= chi <= kerr.SPIN_MAX):
        raise ValueError(f"spin chi must be in [0, {kerr.SPIN_MAX}], got chi={chi!r}")
    rh = float(kerr.horizon(chi))
    for name, x in (("r_o", r_o), ("theta_o", theta_o), ("r", r), ("theta", theta),
                    ("dphi", dphi)):
        a = np.asarray(x, np.float64)
        if not np.all(np.isfinite(a)):
            bad = float(a[~np.isfinite(a)].flat[0])
            raise ValueError(f"{name} must be finite, got {name}={bad!r}")
    for name, x in (("r_o", r_o), ("r", r)):
        a = np.asarray(x, np.float64)
        if np.any(a <= rh):
            bad = float(a[a <= rh].flat[0])
            what = "the observer" if name == "r_o" else "a vertex"
            raise ValueError(f"{name}={bad!r}: {what} inside the horizon r+ = {rh:.6g} "
                             f"(chi = {chi:g})")
    for name, x in (("theta_o", theta_o), ("theta", theta)):
        a = np.asarray(x, np.float64)
        if np.any((a < 0) | (a > np.pi)):
            bad = float(a[(a < 0) | (a > np.pi)].flat[0])
            raise ValueError(f"{name} must be in [0, pi], got {name}={bad!r}")
    if float(r_o) < START_RADIUS:
        raise ValueError(f"r_o={float(r_o)!r}: observers closer than {START_RADIUS} to the hole "
                         "are not supported (the solver starts from Schwarzschild's rays)")
    t_o = float(np.asarray(theta_o))
    if min(t_o, np.pi - t_o) < 1e-3:
        raise ValueError(f"theta_o={t_o!r}: an observer on the spin axis is not supported "
                         "(its frame's azimuth is undefined); take theta_o >= 1e-3")


# The passes: the spins each ray is continued through on the way to chi (shares of chi) and
# the most Newton iterations at each; a pass takes the rays the one before left unconverged.
PASSES = (((1.0,), 6), ((0.5, 1.0), 16), (tuple(np.linspace(0.1, 1.0, 10)), 16),
          (tuple(np.linspace(0.025, 1.0, 40)), 16))


def solve_kerr(chi: float, r_o: float, theta_o: float, r, theta, dphi, order: int = 1, *,
               steps: int = 256, dtype="float64", throw: bool = True, z0=None,
               passes=PASSES) -> KerrSolution:
    """Solve the point-to-point problem for rays of one order (module doc).

    **Arguments:**
    - `chi`: the spin in [0, 0.999]; `r_o`, `theta_o`: the ZAMO's radius and polar angle
      (radians, not on the axis).
    - `r`, `theta`, `dphi`: the points' radii, polar angles and azimuths from the observer's
      (radians), broadcast against each other.
    - `order`: 1 (direct image) or 2 (the first image round the hole).
    - `steps`: RK4 steps per ray; `dtype`: "float64" (default) or "float32".
    - `throw`: if True, input outside the domain raises `ValueError` naming the value (one
      line); if False no check is made and such rays come back with `converged = False`.
    - `z0`: the unknowns (x, y, span) to start from ((..., 3), e.g. a neighbouring ray's
      solution); default Schwarzschild's solution of the same positions (`start`).
    - `passes`: the spin shares and Newton iterations of each pass (`PASSES`; with a `z0`
      already at chi, `((1.0,), n)` is Newton's method at chi alone).

    **Returns:** a `KerrSolution`.
    """
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got order={order!r}")
    if throw:
        validate(chi, r_o, theta_o, r, theta, dphi)
    dt = jnp.dtype(dtype)
    if dt not in (jnp.float32, jnp.float64):
        raise ValueError(f"dtype must be float32 or float64, got dtype={dtype!r}")
    r, theta, dphi = np.broadcast_arrays(*(np.asarray(a, np.float64) for a in (r, theta, dphi)))
    shape = r.shape
    r, theta, dphi = (a.ravel() for a in (r, theta, dphi))
    if z0 is None:
        z0 = start(float(r_o), float(theta_o), r, theta, dphi, order, np.float64)
    else:
        z0 = np.broadcast_to(np.asarray(z0, np.float64), shape + (3,)).reshape(-1, 3)
    ok_start = np.all(np.isfinite(z0), -1)
    z0 = np.where(ok_start[:, None], z0, np.array([0.1, 0.0, 0.1]))
    kw = dict(steps=int(steps), tol=_tol(dt))
    args = (jnp.asarray(chi, dt), jnp.asarray(r_o, dt), jnp.asarray(theta_o, dt))
    out = None
    todo = np.arange(len(r))
    for shares, newton_steps in passes:
        # (padded to a power of two, so that the passes' sizes compile once each)
        size = max(64, 1 << int(len(todo) - 1).bit_length())
        pad = np.concatenate([todo, np.full(size - len(todo), todo[0])])
        pts = tuple(jnp.asarray(a[pad], dt) for a in (r, theta, dphi))
        got = _solve(jnp.asarray(z0[pad], dt), pts, *args,
                     jnp.asarray(shares, dt), newton_steps=newton_steps, order=order, **kw)
        got = jax.tree_util.tree_map(lambda a: a[:len(todo)], got)
        if out is None:
            out = jax.tree_util.tree_map(np.array, got)
        else:
            for field, a in zip(out, got):
                field[todo] = np.asarray(a)
        todo = todo[~np.asarray(got.converged)]
        if len(todo) == 0:
            break
    inside = (r <= float(kerr.horizon(chi))) | ~np.isfinite(r) | (float(r_o) < START_RADIUS)
    out = out._replace(converged=out.converged & ok_start & ~inside)
    out = jax.tree_util.tree_map(jnp.asarray, out)
    return jax.tree_util.tree_map(lambda a: a.reshape(shape + a.shape[1:]), out)


# The angle an order's rays sweep round the hole: Schwarzschild's theta in [0, pi] and
# 2 pi - theta in [pi, 2 pi], with room for the spin's bending.
ORDER_SWEEP = {1: (-1.0, 1.5 * np.pi), 2: (0.5 * np.pi, 2.5 * np.pi)}


@jit(static_argnames=("steps", "newton_steps", "tol", "order"))
def _solve(z0, points, chi, r_o, theta_o, shares, steps: int, newton_steps: int, tol: float,
           order: int):
    solver = BlockNewton(rtol=tol, atol=tol, max_step=_max_step)
    def stage(z, share):
        target = _target(chi, *points, share)
        return optx.root_find(_residual, solver, z, args=(chi * share, r_o, theta_o, target,
                                                          steps),
                              max_steps=newton_steps, throw=False, has_aux=True).value, None

    z, _ = jax.lax.scan(stage, z0, shares)
    target = _target(chi, *points, 1.0)
    # the solution traced once more, with the angle it sweeps round the hole: the order by
    # that angle (Schwarzschild: theta or 2 pi - theta), so that a ray that converged onto
    # another image (one more or one less turn) is not this order's; nor one that passed
    # through u = 0 (`kerr.trace_sweep`)
    n = screen_direction(z[:, 0], z[:, 1])
    k, y0, e_loc = kerr.zamo_constants(chi, r_o, theta_o, n)
    end, swept, u_min = kerr.trace_sweep(y0, k, z[:, 2], steps)
    miss = jnp.linalg.norm(kerr.ray_cartesian(k.j, end) - target, axis=-1)
    scale = jnp.linalg.norm(target, axis=-1)
    psi = jnp.sqrt(z[:, 0] ** 2 + z[:, 1] ** 2)
    lo, hi = ORDER_SWEEP[order]
    converged = (jnp.isfinite(miss) & (miss <= 100 * tol * (1.0 + scale)) & (z[:, 2] > 0)
                 & (swept > lo) & (swept < hi) & (u_min > 0))
    # the photon's dr/dlambda and dtheta/dlambda at the point (the state's are d/dlambda
    # already: the trace steps lambda backwards): dr = -r^2 du, dtheta = dm . e_theta
    r = end.r
    sin_th = jnp.sqrt(jnp.maximum(1.0 - end.mz * end.mz, 0.0))
    ur = -end.w * r * r
    uth = -end.dmz / jnp.where(sin_th > 0, sin_th, 1.0)
    return KerrSolution(n, psi, jnp.arctan2(z[:, 1], z[:, 0]), -end.t, k.L, k.Q, ur, uth,
                        e_loc, z[:, 2], miss, converged)


def direction(chi, r_o, theta_o, r, theta, dphi, z, steps: int = 256):
    """The unit screen directions (..., 3) of the rays to points (r, theta, dphi) whose
    solution lies near z ((..., 3): (x, y, span) of a converged `solve_kerr`, e.g.
    `stack([psi cos(xi), psi sin(xi), span])`), differentiable in chi, r_o, theta_o and the
    points by the implicit derivative of the point-to-point problem (the solve's own
    iterations are not differentiated)."""
    j = kerr.spin_length(chi)
    target = kerr.cartesian(j, 1.0 / r, jnp.cos(theta), dphi)
    tol = _tol(jnp.result_type(z))
    solver = BlockNewton(rtol=tol, atol=tol, max_step=_max_step)
    sol = optx.root_find(_residual, solver, jax.lax.stop_gradient(z),
                         args=(chi, r_o, theta_o, target, steps), max_steps=8, throw=False,
                         has_aux=True, adjoint=optx.ImplicitAdjoint())
    return screen_direction(sol.value[..., 0], sol.value[..., 1])
