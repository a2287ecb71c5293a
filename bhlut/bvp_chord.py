"""The chord pass of float32 batches: the full rays stepped with the coarse rays' derivative,
each step checked after the fact by the ray traced for the values (its u' and time moved along
the step in closed form); elements whose check fails go to the safeguarded solver."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import geodesic
from .constants import R_MAX
from .jit import jit
from .bvp_problem import (Inputs, _end_residual, _impact, _problem, _Problem, _psi_resolution,
                          _residual, _rtol, _shot, _values, _vertex_a)
from .bvp_start import _coarse, _start

class _Chord(NamedTuple):
    """The chord iteration's derivatives (`_chord_pass`): the coarse rays' derivatives in q
    of the residual and of u' at the ray's end. (The time's needs none: `_time_move`.)"""

    df: jax.Array
    dw: jax.Array


# the chord iteration's measured contraction accepted: the derivative it steps with is then
# within a factor 2 of the full rays' own (the steps' ratio is 1 - f'_full / f'_coarse), so
# a step's size bounds the error of q before it to within that factor
_CHORD_CONTRACTION = 0.5


def _time_move(pr: _Problem, q, f, w_end):
    """The change of the ray's time d (`_values`) when q moves so that the ray's end, now at
    residual f and u' = w_end, reaches the vertex (u_p - u_end = -f u_p), to first order.

    From the eikonal: the time T(r, phi) in which light from the viewer reaches a point has
    the ray's momentum as its gradient, dT/dr = -b w / (1 - u) at fixed phi (first integral:
    b |w| = sqrt(1 - b^2 u^2 (1 - u))). d is T with the end's tortoise term taken at p
    instead of at the end, which removes sign(w) / (1 - u) of it, so
    dd/du_end = -sign(w) (1 - b |w|) / (u^2 (1 - u)) = -sign(w) b^2 / (1 + b |w|) (the first
    integral again): closed form, no derivative of the time along the ray (its forward-mode
    lanes doubled the coarse rays' cost: 86-92 against 44-45 ns an element, 16 steps).
    Against the forward-mode derivative of the 256-step float64 rays' d at the roots of the
    speed sets: within 1e-5 relative at the 99th percentile, except where the vertex is a
    turning point (w -> 0), where d has a kink (the turning point's side changes) and the
    move is not made (`_chord_trace`). Against the 64-step rays' own derivative: 3e-8 to 5e-5
    at the median, 6e-4 to 1e-1 at the 99th percentile (the time rule's kink term, at the
    first node past the turning point, moves with q: the discrete d's derivative wobbles
    while d itself stays within 2e-6 to 4e-5 of 8,192-step rays', `geodesic.shoot_with_time`);
    the moves are a last step's size, and the chord pass's d stays within the float32 solver's
    error against float64 (benchmarks/bvp.py's speed sets, benchmarks/stress.py)."""
    b = _impact(pr, q)
    return jnp.sign(w_end) * (b * b / (1 + b * jnp.abs(w_end))) * (f * pr.up)


def _traced(pr: _Problem, q, steps):
    """(residual, u' at the end, bounded time) of the rays with cot(psi) = q."""
    du, w_end, t_bounded = geodesic.shoot_with_time(pr.u0, pr.k0 * q, _impact(pr, q),
                                                    pr.sweep, steps)
    return _end_residual(du, pr.v, pr.p, pr.vmp), w_end, t_bounded


# The chord pass's tolerances for the values' moves along its last step (`_chord_trace`), in
# units of the working precision's eps: gamma's within 4 (2.7e-5 deg in float32; the target is
# 1e-4 deg), d's within 16, relative. d in float32 is itself that far off: against the float64
# solver its error is 8 eps at the 99th percentile of the log-uniform order-2 speed set (the
# rounding of the time's samples and the tortoise terms) and 240 at its worst; a tighter bound
# on d sends elements to the tail without making d better.
_GAMMA_MOVE_ULPS = 4


_D_MOVE_ULPS = 16


def _chord_trace(x: Inputs, pr: _Problem, ch: _Chord, q, steps):
    """(values of the ray with cot(psi) = q + the next step, unflagged; the next step from q,
    NaN where not finite; a function of the contraction: the values' moves are within their
    tolerance), from one traced ray at q. The step's end is formed from the step
    with the chord derivative, and the values there: psi, b and the vertex's u' in closed form
    (`_values`), u' at the ray's end from the traced ray's, moved along the step with the
    coarse rays' derivative, and the time from the traced ray's, moved by the end's move to
    the vertex (`_time_move`). What is left is the step's error (the derivative's error,
    measured by the contraction, times the step) times the values' derivatives."""
    f, w_end, t_bounded = _traced(pr, q, steps)
    step = -f / ch.df
    step = jnp.where(jnp.isfinite(step), step, jnp.nan)
    s = jnp.where(jnp.isfinite(step), step, 0.0)
    w = w_end + s * ch.dw
    dd = jnp.where(jnp.isfinite(step), _time_move(pr, q, f, w_end), 0.0)
    sol = _values(x, pr, q + s, w, t_bounded, jnp.ones_like(q, bool), q_time=q, w_time=w_end,
                  d_move=dd)
    # the values' own tolerance: the moves' errors (at most the contraction times the moves)
    # below `_GAMMA_MOVE_ULPS` units in the last place of gamma and `_D_MOVE_ULPS` of d. gamma
    # depends on the moved u' only next to a turning point (|u'| <= A, `_values`); beyond it,
    # where the move's error cannot carry u' across A, only u''s sign is used, and gamma comes
    # from q in closed form
    a_p = _vertex_a(pr)
    eps = float(jnp.finfo(q.dtype).eps)

    w_move = jnp.abs(s * ch.dw)

    def move_ok(rho):
        w_err = rho * w_move
        gamma_ok = ((a_p * w_err <= _GAMMA_MOVE_ULPS * eps * (a_p * a_p + w * w))
                     | (jnp.abs(w) - w_err > a_p))
        # (d's move: not across the kink where the vertex is a turning point, u' = 0)
        d_ok = ((rho * jnp.abs(dd) <= _D_MOVE_ULPS * eps * sol.d)
                & (jnp.abs(w_end) > w_err + w_move))
        return gamma_ok & d_ok
    return sol, step, move_ok


def _chord_tolerances(q, step, eps):
    """(two units in the last place of psi in q at both ends of the step, the Newton solver's
    own tolerance: that or eps^0.75 relative)."""
    res = jnp.minimum(_psi_resolution(q, eps), _psi_resolution(q + step, eps))
    return res, jnp.maximum(res, _rtol(q.dtype, None) * (1 + jnp.abs(q)))


def _chord_accepted(step, rho, res, tol):
    """The chord iteration has converged: the step is below the Newton solver's tolerance and
    q's error after it, at most the contraction times the step, below two units in the last
    place of psi (or q was already that close before the step)."""
    a = jnp.abs(step)
    return (a <= tol) & (rho <= _CHORD_CONTRACTION) & ((rho * a <= res) | (a <= res))


@jit(static_argnames=("order", "steps", "r_max"))
def _chord_pass(x: Inputs, *, order, steps, r_max=R_MAX):
    """(Solution, (q1: the q of the last ray traced, the `_Chord` derivatives)) of a batch from
    the coarse solves (`_coarse`) and the chord iteration on the full rays: Newton steps taken
    with the derivative of the last coarse rays (with steps / 5 steps: within 1e-3 relative of
    the full rays' on 99 % of the speed benchmark's rays, 25 % at most), so the full rays need
    no forward-mode pass.

    One step from the coarse root q0 to q1; the ray traced at q1 for its values also gives the
    residual there and with it the next step (`_chord_trace`), whose ratio to the first
    measures the derivative's error (their ratio is 1 - f'_full / f'_coarse where the error of
    q is not rounding noise). Converged by `_chord_accepted`; the rest are finished by the
    safeguarded solver from q1 (`_tail`)."""
    pr = _problem(x, order, r_max)
    eps = float(jnp.finfo(x.v.dtype).eps)
    *coarse, (c_steps, c_its) = _coarse(steps, order)
    q0 = _start(pr, order, (*coarse, (c_steps, c_its - 1)))
    # the last coarse iteration, with the derivatives of the residual and of u' at the end
    (f, _w), (df, dw) = jax.jvp(lambda q: _shot(pr, q, c_steps), (q0,), (jnp.ones_like(q0),))
    ok = (df > 0) & jnp.isfinite(df) & jnp.isfinite(dw)
    df = jnp.where(ok, df, 1.0)
    q0 = jnp.where(ok, q0 - f / df, q0)
    first = -_residual(pr, steps)(q0, None) / df
    ok = ok & jnp.isfinite(first)
    q1 = jnp.where(ok, q0 + first, q0)
    ch = _Chord(df, jnp.where(ok, dw, 0.0))
    sol, step, move_ok = _chord_trace(x, pr, ch, q1, steps)
    rho = jnp.where(ok, jnp.abs(step) / jnp.abs(first), jnp.inf)
    res, tol = _chord_tolerances(q1, step, eps)
    # (both steps below the resolution: q0 was that close already, noise decides the ratio)
    converged = ok & ((_chord_accepted(step, rho, res, tol) & move_ok(rho))
                      | ((jnp.abs(first) <= res) & (jnp.abs(step) <= res) & move_ok(1.0)))
    return sol._replace(converged=sol.converged & (converged | pr.radial)), (q1, ch)
