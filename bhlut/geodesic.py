"""Schwarzschild null geodesics in the orbital plane, units a = 1 (Schwarzschild radius).

Parameterisation (and why). A ray is integrated in the *Binet form*: the inverse radius
u = 1/r as a function of the swept angle phi,

    u'' = -u + 3/2 u^2,        (' = d/dphi)

with first integral u'^2 + u^2 (1 - u) = 1/b^2 (b the impact parameter). This choice is
stable over the whole domain of the table:

- the right-hand side is a polynomial: no singularity at the horizon (u = 1 is an ordinary
  point, u' -> +-1/b there), at turning points (no square roots, no sign switches) or at
  large distances (u -> 0 is ordinary; r = 1000 is u = 1e-3 with full relative precision);
- in flat space the equation is the harmonic oscillator, which RK4 integrates with a
  phase error of only dphi h^4 / 120, so the error budget goes to the bending;
- the step is h = (swept angle) / n, so near-radial rays (tiny sweep) get proportionally tiny
  steps and grazing rays near the photon sphere r = 1.5 get the full resolution of n steps per
  sweep; their exponential sensitivity (Lyapunov exponent 1 per radian) is matched by the
  exponential sensitivity of the end point to the shooting angle, so the psi error stays flat;
- true rays never leave 0 < u < 1 between viewer and vertex (the largest u on a path is the
  end points' or a periapsis' <= 2/3). Trial rays of a root finder may: the force is
  continued C^1-linearly beyond the horizon (u > 1, exponential growth instead of a
  blow-up at r = 0) and set to zero for u < 0 (a ray that passed infinity stays there), so every
  trial ray stays finite and the end point stays monotone in the shooting angle.

The shooting unknown is q = cot(psi): the initial slope is u'(0) = u_v sqrt(1 - u_v) q, which
is linear in q, so Newton's method converges from far on short, near-radial rays too.

The coordinate time is split exactly, using the first integral, as

    dt/dphi = 1 / (b u^2 (1 - u)) = |u'| / (u^2 (1 - u)) + b / (1 + |b u'|),

whose first term integrates to the total variation of the tortoise coordinate
r* = r + ln(r - 1) along the ray (computed in closed form from the end points and the turning
point), and whose second term is bounded by b and integrated from the RK4 pass's nodes
(`shoot_with_time`: a corrected trapezoid rule, fourth order across the term's kink at the
turning point). This avoids the 1/u^2 and 1/(1 - u) integrands that uniform steps in phi
cannot resolve.
"""

from __future__ import annotations

import jax.numpy as jnp

from . import vecmath
from .constants import B_CRIT
from .rk4 import rk4, rk4_sampled



def binet_force(u):
    """u'' of the Binet equation, continued for trial rays outside 0 <= u <= 1 (see module doc)."""
    inside = -u + 1.5 * u * u
    beyond = 0.5 + 2.0 * (u - 1.0)  # C^1 continuation past the horizon
    return jnp.where(u > 1.0, beyond, jnp.where(u < 0.0, jnp.zeros_like(u), inside))


def _rhs_uw(y, u0):
    du, w = y
    return (w, binet_force(u0 + du))


def shoot(u0, w0, sweep, n: int):
    """Integrate from (u0, u'(0) = w0) over the swept angle `sweep` with `n` RK4 steps.

    The state carries the change u - u0 rather than u, so that short rays (where u changes
    little) keep full relative precision in float32.

    **Returns:** (u - u0, u') at the end.
    """
    return rk4(_rhs_uw, (jnp.zeros_like(u0), w0), sweep / n, n, u0)


# RK4 steps between two of the time's nodes (`shoot_with_time`)
TIME_NODE_STEPS = 2


def shoot_with_time(u0, w0, b, sweep, n: int):
    """As `shoot`, also integrating the bounded part of the coordinate time,
    g = b / (1 + |b u'|), from the ray's nodes: every `TIME_NODE_STEPS`-th (`rk4_sampled`;
    every node where n is odd), spacing H.

    The rule: the trapezoid rule with Euler-Maclaurin's end correction
    -H^2 / 12 (g'(end) - g'(start)), g' = dg/du' u'' (fourth order for a smooth integrand),
    corrected for g's one kink, where u' changes sign (a turning point): g's slope jumps there
    by J = -2 b^2 |u''|, which costs the trapezoid rule J / 2 a (H - a) in the kink's cell (a:
    its distance from either end; u' is linear there, so a = |u'| / |u''| at the first node
    past it) and the end correction J H^2 / 12. Both terms are added at that node, from its
    own u' and u'' (the accumulator's second lane records that it was passed).

    Measured against 8,192-step float64 rays (100,000 solved rays, log-uniform / uniform
    radii, 64 steps, error relative to d): order 1 2.1e-6 / 1.6e-6 against 2.6e-5 / 2.6e-5
    with the time as an RK4 leaf (that rule's error was the kink's), order 2 4.2e-5 / 1.9e-6
    against 4.2e-5 / 9.3e-6 (the log-uniform figure is the ray's own error); 256 steps 8e-9 /
    1.6e-7 against 1.6e-6 / 1.3e-6. With the kink placed by the exact turning point
    (`turning_point`) instead, the rule was as accurate and the chord pass 20 % slower than
    with the RK4 leaf (its arccos and cos, in several kernels). Speed: the RK4 leaf had a
    kernel of its own that computed the coupled step again for its stages; here a cheap
    kernel every other step reads the node (200,000 float32 rays of 64 steps: 84 against
    125 ns a ray; the chord pass, interleaved in one process: 215 / 292 against 253 / 336 ns
    an element, orders 1 / 2).

    **Returns:** (u - u0, u', t_bounded) at the end.
    """
    every = TIME_NODE_STEPS if n % TIME_NODE_STEPS == 0 else 1
    h = sweep / n
    big_h = every * h
    rising = w0 >= 0     # u' >= 0 at the start (a turning point is then a periapsis)

    def g(w):
        return b / (1.0 + jnp.abs(b * w))

    def past_turn(w, u, seen):
        """(the kink's terms where (u', u) is the first node past the turning point, that
        the first node has been passed)."""
        first = ((w >= 0) != rising) & (seen == 0)
        curv = jnp.abs(binet_force(u))
        a = jnp.clip(jnp.abs(w) / jnp.where(curv > 0, curv, 1.0), 0.0, big_h)
        kink = -b * b * curv * (big_h * big_h / 6.0 - a * (big_h - a))
        return jnp.where(first, kink, 0.0), jnp.where(first, 1.0, seen)

    def sample(y, acc):
        du, w = y
        t, seen = acc
        kink, seen = past_turn(w, u0 + du, seen)
        return t + big_h * g(w) + kink, seen

    def slope(w, u):   # dg/dphi = dg/du' u''
        bw = 1.0 + jnp.abs(b * w)
        return -b * b * jnp.sign(w) / (bw * bw) * binet_force(u)

    z = jnp.zeros_like(u0)
    (du, w), (t, seen) = rk4_sampled(_rhs_uw, (z, w0), h, n, u0, sample,
                                     (-0.5 * big_h * g(w0), z), every)
    kink, _seen = past_turn(w, u0 + du, seen)
    ends = slope(w, u0 + du) - slope(w0, u0)
    return du, w, t + 0.5 * big_h * g(w) + kink - (big_h * big_h / 12.0) * ends


def redshift(v, p, vm1=None, pm1=None):
    """e = nu_observed / nu_emitted = sqrt((1 - 1/p) / (1 - 1/v)), static emitter and viewer.

    Formed as (p - 1) v / ((v - 1) p), exact near the horizon (`vm1` = v - 1 and `pm1` = p - 1,
    if given, are used instead of forming them: `bvp_problem.Inputs`). It depends on the radii
    alone, so the table lookup evaluates it in closed form (as the shader's bhlut_redshift does)
    instead of interpolating the stored channel, which near the horizon varies too fast for
    any mesh.
    """
    vm1 = v - 1.0 if vm1 is None else vm1
    pm1 = p - 1.0 if pm1 is None else pm1
    return jnp.sqrt(pm1 * v / (vm1 * p))


def tortoise(u):
    """Tortoise coordinate r* = r + ln(r - 1) as a function of u = 1/r (0 < u < 1)."""
    r = 1.0 / u
    return r + jnp.log((1.0 - u) * r)


def turning_point(c, periapsis):
    """Root u of u^2 (1 - u) = c, c = 1/b^2 in (0, 4/27].

    **Arguments:**
    - `c`: 1 / b^2.
    - `periapsis`: True for the root below the photon sphere (u <= 2/3, a periapsis outside
      r = 1.5), False for the root above it (an apoapsis inside r = 1.5).

    **Returns:** the root, from the trigonometric solution of the cubic, polished by two Newton
    steps (which restore full relative precision when c is tiny).
    """
    arg = jnp.clip(1.0 - 13.5 * c, -1.0, 1.0)
    a = vecmath.arccos(arg) / 3.0
    k = jnp.where(periapsis, 2.0 * jnp.pi / 3.0, 0.0)
    u = 1.0 / 3.0 + (2.0 / 3.0) * vecmath.cos(a - k)
    u = jnp.where(periapsis & (c < 1e-3), jnp.sqrt(c) * (1.0 + 0.5 * jnp.sqrt(c)), u)
    for _ in range(2):
        g = u * u * (1.0 - u) - c
        dg = 2.0 * u - 3.0 * u * u
        step = jnp.where(jnp.abs(dg) > 1e-3, g / jnp.where(dg == 0, 1.0, dg), 0.0)
        u = u - step
    return u


def viewer_limit(v, theta_c):
    """psi (= gamma) of a vertex arriving at the viewer along a circle that leaves V at
    coordinate angle theta_c from the outward radial (the A.1 mesh's u = 0 edge).

    Space is locally flat at V, but the static viewer's orthonormal frame stretches radial
    coordinate lengths by 1 / f, f = sqrt(1 - 1/v): the direction is atan2(f sin, cos) from the
    outward radial, and psi is measured from the inward one.
    """
    f = jnp.sqrt((v - 1) / v)
    return jnp.pi - jnp.arctan2(f * jnp.sin(theta_c), jnp.cos(theta_c))


def flat_psi(v, p, theta):
    """Flat-space psi: the angle at the viewer between the hole and the vertex (order 1).

    atan2(p sin theta, v - p cos theta) with v - p cos theta = (v - p) + 2 p sin^2(theta/2),
    free of cancellation next to the viewer. The order-1 texture stores psi minus this (the
    bending alone, smooth where psi itself is not: next to the viewer and in the far field), and
    the lookup adds it back (`Table.sample`, GLSL `bhlut_flat_psi`).
    """
    s = jnp.sin(0.5 * theta)
    return jnp.arctan2(p * jnp.sin(theta), (v - p) + 2.0 * p * s * s)


def bent_psi(v, psi_flat):
    """The order-1 base: a flat-space psi bent by Beloborodov's formula, weighted by 1/v.

    Beloborodov (2002) relates the angle alpha of a ray at radius v (from the outward radial)
    to the angle it sweeps on its way to infinity: 1 - cos(alpha) = (1 - cos(swept))(1 - 1/v),
    i.e. alpha = 2 asin(sin(swept / 2) sqrt(1 - 1/v)). For a far vertex the flat-space angle
    pi - psi_flat is the swept angle, so the bent value is close to the true psi of the whole
    far sky; on the A.1 mesh every far direction meets in one point (u = 1/2, theta_c = 0),
    where psi minus the flat psi varies with the direction by up to the whole escape cone for a
    viewer near the horizon (measured at 64 MB: the worst samples were far vertices, p > 900,
    seen from v = 1.008-1.04). The bent value is wrong for vertices between the viewer and the
    hole (the radial ingoing ray has psi = 0 exactly; the formula puts a corner of width
    ~ 1/sqrt(v) there), so the correction is weighted by 1/v: full next to the horizon, gone for
    far viewers, where the corner would be sharper than the mesh. Measured on the meshes shipped
    for the flat base (5M paper-protocol samples, max deg; flat / weight 1 / 1/sqrt(v) / 1/v /
    1/v^2): 64 MB 0.0213 / - / 0.025 / 0.0139 / 0.0140; 16 MB 0.045 / 1.1 / 0.083 / 0.030 / -;
    4 MB 0.103 / 1.05 / 0.090 / 0.122 / 0.26 (before re-optimising the mesh). Smooth in both
    arguments for v >= 1; v -> infinity gives psi_flat. GLSL twin `bhlut_bent_psi`.
    """
    # asin(c f) as atan2(c f, sqrt(1 - c^2 f^2)), 1 - c^2 f^2 = s^2 + c^2 / v: no cancellation,
    # and GLSL's atan is accurate where its asin is not (llvmpipe's asin: 1e-4 rad off)
    c, s = jnp.cos(0.5 * psi_flat), jnp.sin(0.5 * psi_flat)
    f = jnp.sqrt(jnp.maximum(1.0 - 1.0 / v, 0.0))
    bent = jnp.pi - 2.0 * jnp.arctan2(c * f, jnp.sqrt(s * s + c * c / v))
    return psi_flat + (bent - psi_flat) / v


def shadow_psi(v):
    """Angular radius psi_c of the hole's shadow for a static viewer at v (the critical ray,
    impact parameter B_CRIT, seen from v): sin psi_c = B_CRIT sqrt(1 - 1/v) / v, psi_c > pi/2
    inside the photon sphere. Written as atan2(3 sqrt(3) sqrt(v - 1), (2v - 3) sqrt(v + 3)),
    using 1 - sin^2 psi_c = (2v - 3)^2 (v + 3) / (4 v^3): smooth in v, no branch at v = 1.5.

    The order-2 texture stores psi minus this: a secondary image lies just outside the shadow
    for most vertices, so what is left varies little with v (GLSL `bhlut_shadow_psi`).
    """
    return jnp.arctan2(2.0 * B_CRIT * jnp.sqrt(jnp.maximum(v - 1.0, 0.0)),
                       (2.0 * v - 3.0) * jnp.sqrt(v + 3.0))
