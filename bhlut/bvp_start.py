"""Where the solver's Newton iteration starts: the flat-space direction (order 1), the
strong-deflection limit's direction (order 2 between radii outside the photon sphere), the
thin-lens ray's where the deflection is weak, and the schedule of coarse solves (rays of a few
RK4 steps) that bring the start close."""

from __future__ import annotations


import jax.numpy as jnp
import numpy as np

from . import geodesic, vecmath
from .rootfind import SafeguardedNewton, unrolled_steps
from .bvp_problem import _Problem, _residual

def _coarse(steps, order, nodes=False):
    """(RK4 steps, most Newton iterations) of the coarse solves before the full one: a few
    steps a ray bring the start close, the last stage's rays within about their truncation
    error. The stages are written out unrolled (`rootfind.unrolled_steps`); some counts
    compile to code many times slower, so a change here must be timed
    (`benchmarks/bvp_profile.py`, `benchmarks/bvp.py --speed-only`). Order 1: (4, 2) and
    (steps / 8, 2); order 2: (6, 1), (10, 2), (steps / 4, 2), the schedules that left the
    fewest elements to the tail at the least time on the speed sets. `nodes`: the schedule of
    the float64 table nodes' float32 start (`_node_start`): (4, 4), (steps / 5, 2) and (8, 4),
    (steps / 4, 3)."""
    if steps < 32:
        return ()
    if nodes:
        return (((4, 4), (max(8, steps // 5), 2)) if order == 1 else
                ((8, 4), (max(8, steps // 4), 3)))
    if order == 1:
        return ((4, 2), (max(8, steps // 8), 2))
    return ((6, 1), (10, 2), (max(8, steps // 4), 2))


# The coarse solves' derivative by order: a forward difference (two plain rays; True) or the
# forward-mode pass (a ray carrying its tangent too, in two of RK4's complex pairs instead of
# one: about three plain rays). Measured on the speed sets (float32, 200,000 rays, two runs,
# `benchmarks/bvp_profile.py`): order 2's chord pass 317-334 -> 237-256 ns an element, the
# elements left unchanged (0.12-0.14 / 4.0-4.1 %); order 1's (rays of 4 and 12 steps) 197-221
# against 203-213 ns, no gain. The difference's step is sqrt(eps) relative; its error (about
# that, relative) is far below the coarse rays' own (they only start the full solve).
_COARSE_DIFFERENCE = {1: False, 2: True}


# Bozza's (2002) strong-deflection constant for Schwarzschild: the deflection of a ray from
# and to infinity is -ln(b / b_c - 1) + ln(216 (7 - 4 sqrt 3)) - pi
_SDL_B = float(np.log(216 * (7 - 4 * np.sqrt(3))) - np.pi)


def _strong_deflection_q(pr: _Problem):
    """cot(psi) of a secondary ray between radii outside the photon sphere, from the
    strong-deflection limit: the sweep from infinity past the periapsis and back is
    pi - ln(b / b_c - 1) + _SDL_B; what the legs from radius u to infinity leave out is, at
    b = b_c, int_0^u du / ((2/3 - u) sqrt(u + 1/3)) = 2 (atanh(sqrt(u + 1/3)) - atanh(1 /
    sqrt 3)) in closed form. Measured as the order-2 start (20,000 rays of the speed sets
    outside the photon sphere, |q - q_root| / (1 + |q_root|), median / 90th percentile):
    uniform radii 3.9e-2 / 0.79 against 0.18 / 1.6 from the critical direction, log-uniform
    5.9e-3 / 0.15 against 6.6e-2 / 0.47 (after the first coarse stage, (6, 2): 2.3e-2 / 0.45
    and 4.4e-3 / 6.6e-2); the chord pass with the coarse stages as they were then left 263 of
    200,000 uniform elements against 4,286."""
    def leg(u):
        s = jnp.sqrt(jnp.minimum(u + 1 / 3, 1 - 1e-6))
        return jnp.log((1 + s) / (1 - s)) - float(np.log((1 + 3 ** -0.5) / (1 - 3 ** -0.5)))
    deflection = pr.sweep - np.pi + leg(pr.u0) + leg(pr.up)
    b = geodesic.B_CRIT * (1 + jnp.exp(_SDL_B - deflection))
    kb = pr.k0 * b
    return jnp.sqrt(jnp.maximum((1 - kb) * (1 + kb), 0.0)) / kb


def _weak_deflection_q(pr: _Problem):
    """(cot(psi), b) of the thin-lens ray: legs as straight lines from the periapsis, bent by
    the weak-field deflection 2 / b (4 G M / (c^2 b) in units a = 1). With the legs
    linearised (acos(b / r) ~ pi / 2 - b / r) the sweep is pi - b (u_v + u_p) + 2 / b, a
    quadratic in b: b = (sqrt(delta^2 + 8 D) - delta) / (2 D), delta = sweep - pi,
    D = u_v + u_p; at delta = 0 (the vertex right behind the hole) the Einstein ring,
    b = sqrt(2 v p / (v + p)). Where this is the start is measured in `_start`."""
    dd = pr.u0 + pr.up
    delta = pr.sweep - np.pi
    b = (jnp.sqrt(delta * delta + 8 * dd) - delta) / (2 * dd)
    kb = pr.k0 * b
    return jnp.sqrt(jnp.maximum((1 - kb) * (1 + kb), 0.0)) / kb, b


# The weak-deflection start's domain, by order. Order 1: where the sweep is within
# sqrt(_WEAK_RING * 8 D) of pi (the flat-space direction's error there is the ring's angle);
# order 2: where its b is above _WEAK_B (beyond that the strong-deflection limit's is closer).
# Measured as the start on 40,000 rays of each speed set, |q - q_root| / (1 + |q_root|) at
# theta > 2.5, median / 90th percentile (float64 64-step roots): order 1, uniform radii
# 0.015 / 0.042 against 0.11 / 1.5 from the flat direction (ring factor 1: 0.031 / 0.12,
# 16: 0.0099 / 0.032, but at theta < 2.5 the 90th percentile rose from 0.017 to 0.061);
# order 2, uniform 0.24 / 0.41 against 0.75 / 2.5 from the strong-deflection limit (b above
# 6: 0.32 / 0.70, 10: 0.50 / 1.2), log-uniform 0.056 / 0.15 against 0.057 / 0.20.
_WEAK_RING = 4.0


_WEAK_B = 4.0


def _start(pr: _Problem, order, coarse_steps):
    """A start in q: the flat-space direction (order 1) or the photon sphere's (order 2),
    the thin-lens ray's where the deflection is weak (`_weak_deflection_q`) and, order 2,
    the strong-deflection limit's between radii outside the photon sphere, refined by the
    `coarse_steps` solves ((RK4 steps, most iterations) each)."""
    dt = pr.v.dtype
    tiny = jnp.finfo(dt).tiny
    # the largest |q| a guess may have: sweeps below sqrt(tiny) are the radial stand-ins
    q_max = float(1e3 / np.sqrt(float(tiny)))
    if order == 1:
        # Start from the flat-space direction, cot psi_flat (psi_flat: `geodesic.flat_psi`)
        # (|sin|: float32's pi rounds up, and sin(theta) came out negative at theta = pi,
        # a start on the wrong side: 178 deg off with 16 steps)
        half, half_cos = vecmath.sincos(0.5 * pr.sweep)
        guess = (pr.vmp + 2 * pr.p * half * half) / (pr.p * jnp.abs(2 * half * half_cos))
        # next to theta = pi (the vertex behind the hole) the thin-lens ray's
        q_weak, _b = _weak_deflection_q(pr)
        delta = pr.sweep - np.pi
        guess = jnp.where(delta * delta < _WEAK_RING * 8 * (pr.u0 + pr.up), q_weak, guess)
    else:
        # Secondary rays pass close to the photon sphere: start from its critical angle
        # psi_c (the bracket takes care of the logarithmic winding)
        sin_c = jnp.clip(geodesic.B_CRIT * pr.k0, tiny, 1.0)
        cot_c = jnp.sqrt((1 - sin_c) * (1 + sin_c)) / sin_c
        guess = jnp.where(pr.v > 1.5, cot_c, -cot_c)
        # between radii outside the photon sphere, the strong-deflection limit's direction
        guess = jnp.where((pr.v > 1.5) & (pr.p > 1.5), _strong_deflection_q(pr), guess)
        # and where the deflection is weak (sweeps next to pi), the thin-lens ray's
        q_weak, b_weak = _weak_deflection_q(pr)
        guess = jnp.where(b_weak > _WEAK_B, q_weak, guess)
    guess = jnp.clip(jnp.nan_to_num(guess, nan=0.0), -q_max, q_max)
    # Solves with few RK4 steps (a fraction of the cost) give the full solve a start within
    # the coarse rays' truncation error, from which one or two Newton steps converge.
    eps = float(jnp.finfo(dt).eps)
    coarse = SafeguardedNewton(rtol=eps ** 0.5, atol=0.0, increasing=True,
                               difference=eps ** 0.5 if _COARSE_DIFFERENCE[order] else None)
    for c_steps, c_its in coarse_steps:
        guess = unrolled_steps(coarse, lambda q, c_steps=c_steps: _residual(pr, c_steps)(q, None),
                               guess, c_its, dict(lower=-jnp.inf, upper=jnp.inf))
    return guess
