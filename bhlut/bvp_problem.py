"""The shooting problem behind `bhlut.bvp.solve`: the inputs (with the differences formed
before rounding), the solution type, the residual of a ray shot with q = cot(psi) and the values
(psi, gamma, d, e) of a solved ray, in closed form where they have one."""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import geodesic, vecmath
from .constants import R_MAX
from .jit import jit

jax.config.update("jax_enable_x64", True)

class Solution(NamedTuple):
    """Result of `solve`: arrays of the broadcast input shape."""

    psi: jax.Array
    gamma: jax.Array
    d: jax.Array
    e: jax.Array
    converged: jax.Array


class Inputs(NamedTuple):
    """The solver's inputs, with the three differences on which psi, d and e are
    ill-conditioned formed before rounding to the working precision.

    Next to the viewer psi turns with (v - p) / |VP| and next to the horizon with v - 1: formed
    from float32-rounded v and p these lose up to all their digits (v = 10, p = 9.9999,
    theta = 1e-3 was 8e-4 deg off; v = 1.001, p = 1.0010001, theta = 1e-4 was 1.8 deg off).
    Formed in float64 and then rounded, each keeps its own relative precision, and psi is well
    conditioned in it, so the float32 solver answers for the inputs it was given.
    """

    v: jax.Array
    p: jax.Array
    theta: jax.Array
    vm1: jax.Array  # v - 1
    pm1: jax.Array  # p - 1
    vmp: jax.Array  # v - p


def _inputs(v, p, theta, dt) -> Inputs:
    if any(isinstance(a, jax.core.Tracer) for a in (v, p, theta)):
        return _differences(v, p, theta, dt, dt)
    # formed in float64 in one compiled function (op by op, each operation of a new shape
    # was a compilation of its own: 0.04 s each)
    return _differences_jit(*(jnp.asarray(a, jnp.float64) for a in (v, p, theta)), dt=dt)


def _differences(v, p, theta, hi, dt) -> Inputs:
    v, p, theta = jnp.broadcast_arrays(*(jnp.asarray(a, hi) for a in (v, p, theta)))
    return Inputs(*(a.astype(dt) for a in (v, p, theta, v - 1, p - 1, v - p)))


_differences_jit = jit(partial(_differences, hi=jnp.float64), static_argnames="dt")


def shooting_residual(q, v, p, sweep, steps: int, vm1=None, vmp=None):
    """The shooting residual whose root in q = cot(psi) is the ray: (u(sweep) - u_p) / u_p.

    The ray leaves the viewer at radius v at incidence angle psi and is integrated over the
    swept angle `sweep` (theta for order 1, 2 pi - theta for order 2); zero when it arrives at
    radius p. It increases with q, and is nearly linear in it (u'(0) = u_v sqrt(1 - u_v) q).
    Smooth in all four arguments, so the implicit-function theorem gives the solution's
    derivatives from its partial derivatives (`bhlut.mesh_opt.implicit`). `vm1` = v - 1 and
    `vmp` = v - p, if given, are used instead of forming them (see `Inputs`).
    """
    vm1 = v - 1 if vm1 is None else vm1
    vmp = v - p if vmp is None else vmp
    u0 = 1 / v
    k0 = u0 * jnp.sqrt(vm1 / v)  # u'(0) = k0 cot(psi)
    du, _w = geodesic.shoot(u0, k0 * q, sweep, steps)
    return _end_residual(du, v, p, vmp)


def _end_residual(du, v, p, vmp):
    """The shooting residual of a ray whose end has u - u_v = du (`shooting_residual`)."""
    return (du - vmp / (v * p)) / (1 / p)  # u_p - u_v formed without cancellation


def _log_ratio(vm1, pm1, vmp):
    """ln((v - 1) / (p - 1)) = ln(1 + (v - p) / (p - 1)): log1p where the ratio is near 1 (next
    to the viewer), the plain log of the ratio elsewhere (log1p(-1 + 6e-8) rounds to log(0)
    in float32: found by `benchmarks/stress.py`, v = 1 + 1.3e-6, p = 119)."""
    x = vmp / pm1
    near = jnp.abs(x) < 0.5
    return jnp.where(near, jnp.log1p(jnp.where(near, x, 0.0)), jnp.log(vm1 / pm1))


class _Problem(NamedTuple):
    """A batch's shooting problems as solved: out-of-domain and radial elements replaced by
    harmless stand-ins (`_problem`), with the quantities the solve and the values share."""

    in_domain: jax.Array
    radial: jax.Array
    sweep: jax.Array   # stand-in sweeps
    v: jax.Array       # stand-in radii and differences
    p: jax.Array
    vm1: jax.Array
    pm1: jax.Array
    vmp: jax.Array
    u0: jax.Array
    up: jax.Array
    k0: jax.Array      # u'(0) = k0 cot(psi)


def _problem(x: Inputs, order, r_max) -> _Problem:
    v, p, theta = x.v, x.p, x.theta
    dt = v.dtype
    pi = jnp.asarray(np.pi, dt)
    # v - 1 > 0 rather than v > 1: v = 1 + 1e-9 rounds to 1 in float32, its difference does not
    in_domain = ((x.vm1 > 0) & (v <= R_MAX) & (x.pm1 > 0) & (p <= r_max) & (theta >= 0)
                 & (theta <= pi))
    sweep = theta if order == 1 else 2 * pi - theta
    # Order 1 at theta = 0 is the radial ray (no sweep): solved in closed form (`_values`).
    # Such elements get a harmless stand-in problem so that they cannot disturb the batch. So
    # are sweeps below sqrt(tiny) (1.5e-154 rad in float64, 1.1e-19 in float32): their psi, at
    # most the sweep over (v - p) / p, is below the closed form's rounding, and cot(psi)^2
    # would overflow (found by tests/test_properties.py: theta = 1.3e-233 did not converge).
    radial = sweep <= jnp.sqrt(jnp.finfo(dt).tiny)
    sweep_s = jnp.where(radial, jnp.asarray(0.5, dt), sweep)
    stand_in = ~in_domain | radial
    v_s = jnp.where(in_domain, v, 2.0)
    p_s = jnp.where(stand_in, v_s, p)
    vm1 = jnp.where(in_domain, x.vm1, 1.0)
    pm1 = jnp.where(stand_in, vm1, x.pm1)
    vmp = jnp.where(stand_in, 0.0, x.vmp)
    u0 = 1 / v_s
    # 1 - 1/r is formed as (r - 1)/r, with r - 1 from `Inputs`.
    k0 = u0 * jnp.sqrt(vm1 / v_s)
    return _Problem(in_domain, radial, sweep_s, v_s, p_s, vm1, pm1, vmp, u0, 1 / p_s, k0)


def _rtol(dt, rtol):
    """The Newton step accepted as converged, relative: eps^0.75 unless given. The step just
    taken is then accurate to about its square (quadratic convergence), far below rounding."""
    return float(jnp.finfo(dt).eps) ** 0.75 if rtol is None else rtol


def _residual(pr: _Problem, steps):
    """The shooting residual of the batch's problems as an optimistix function of q."""
    def fn(q, _args):
        return _shot(pr, q, steps)[0]
    return fn


def _psi_resolution(q, eps):
    """Two units in the last place of psi = acot(q), expressed in q: dpsi = -dq / (1 + q^2);
    psi within a factor 2 from t = tan(psi / 2) for q >= 0 (2 t) and pi - 2 t for q < 0."""
    a = jnp.abs(q)
    r = jnp.where(a > 1, a * jnp.sqrt(1 + 1 / jnp.maximum(a, 1) ** 2), jnp.sqrt(1 + q * q))
    t = 1 / (a + r)
    return 2 * eps * jnp.where(q >= 0, 2 * r * (r * t), (np.pi - 2 * t) * r * r)


def _impact(pr: _Problem, q):
    """The impact parameter b of the ray leaving the viewer with cot(psi) = q."""
    return 1 / (pr.k0 * jnp.sqrt(1 + q * q))


def _newton_step(pr: _Problem, q, steps):
    """(q after one Newton step of the `steps`-step residual, the derivative it was taken
    with); q is kept where the derivative is not positive or the step not finite."""
    f, df = jax.jvp(lambda q: _residual(pr, steps)(q, None), (q,), (jnp.ones_like(q),))
    step = q - f / jnp.where(df > 0, df, 1.0)
    return jnp.where((df > 0) & jnp.isfinite(step), step, q), df


def _shot(pr: _Problem, q, steps):
    """(residual, u' at the end) of the rays with cot(psi) = q."""
    du, w_end = geodesic.shoot(pr.u0, pr.k0 * q, pr.sweep, steps)
    return _end_residual(du, pr.v, pr.p, pr.vmp), w_end


def _vertex_a(pr: _Problem):
    """A = u_p sqrt(1 - u_p) at the vertex: gamma = atan2(A, u'(vertex)) (`_values`)."""
    return pr.up * jnp.sqrt(pr.pm1 / pr.p)


def _pi_below(dt):
    """The largest value not above pi, psi's upper bound (float32's pi rounds up, and atan2's
    float32 result can be that rounded pi)."""
    return jnp.asarray(np.pi if np.dtype(dt) == np.float64 else
                       np.nextafter(np.float32(np.pi), np.float32(0)), dt)


def _values(x: Inputs, pr: _Problem, q, w_end, t_bounded, converged, *, q_time=None,
            w_time=None, d_move=0.0) -> Solution:
    """The Solution of rays with cot(psi) = q whose end has u' = w_end and bounded time
    t_bounded (`geodesic.shoot_with_time`); `converged`: the root finder's flags. `q_time`,
    `w_time`: the q and end u' of the ray the time was traced on, if another (default q,
    w_end), and `d_move` a change added to its d (`_chord_trace`)."""
    q_time = q if q_time is None else q_time
    w_time = w_end if w_time is None else w_time
    dt = x.v.dtype
    pi = jnp.asarray(np.pi, dt)
    psi = jnp.minimum(vecmath.atan2(jnp.ones_like(q), q), _pi_below(dt))
    # gamma = atan2(A, u'(vertex)), A = u_p sqrt(1 - u_p). Away from a turning point at the
    # vertex u' is taken from the first integral, u'^2 = 1/b^2 - A^2, with the sign of the
    # integrated u': the integrated value inherits the exponential sensitivity of grazing rays
    # to psi's rounding (float32 gamma was 0.8 deg off for secondary rays, b is not sensitive).
    # Next to a turning point (|u'| < A, gamma within 45 deg of pi / 2) the difference would
    # cancel and the integrated u' is used.
    a_p = _vertex_a(pr)
    w_first = jnp.sign(w_end) * jnp.sqrt(jnp.maximum(pr.k0 * pr.k0 * (1 + q * q) - a_p * a_p,
                                                     0.0))
    gamma = vecmath.atan2(a_p, jnp.where(jnp.abs(w_end) > a_p, w_first, w_end))

    rs_v = pr.v + jnp.log(pr.vm1)
    rs_p = pr.p + jnp.log(pr.pm1)
    rs_vp = pr.vmp + _log_ratio(pr.vm1, pr.pm1, pr.vmp)  # rs_v - rs_p without cancellation
    w0_time = pr.k0 * q_time
    periapsis = (w0_time > 0) & (w_time < 0)
    apoapsis = (w0_time < 0) & (w_time > 0)
    b_time = _impact(pr, q_time)
    c = jnp.minimum(1 / (b_time * b_time), 4.0 / 27.0)
    u_tp = geodesic.turning_point(c, periapsis)
    rs_tp = geodesic.tortoise(jnp.clip(u_tp, 1e-6, 1 - 1e-7))
    tv = jnp.where(periapsis | apoapsis, jnp.abs(rs_v - rs_tp) + jnp.abs(rs_tp - rs_p),
                   jnp.abs(rs_vp))
    d = tv + t_bounded + d_move
    e = geodesic.redshift(x.v, x.p, x.vm1, x.pm1)   # of the real radii (not the stand-ins)
    converged = (pr.in_domain & converged & jnp.isfinite(psi) & jnp.isfinite(d)
                 & jnp.isfinite(gamma))

    # Closed form for the radial order-1 ray (theta = 0).
    inward = x.vmp > 0
    psi_r = jnp.where(x.vmp == 0, pi / 2, jnp.where(inward, 0.0, pi))
    gamma_r = psi_r
    d_r = jnp.abs(x.vmp + _log_ratio(x.vm1, x.pm1, x.vmp))
    radial = pr.radial
    psi = jnp.where(radial, psi_r, psi)
    gamma = jnp.where(radial, gamma_r, gamma)
    d = jnp.where(radial, d_r, d)
    converged = jnp.where(radial, pr.in_domain, converged)
    return Solution(psi.astype(dt), gamma.astype(dt), d.astype(dt), e.astype(dt), converged)
