"""An element-wise safeguarded Newton root finder, as an `optimistix` solver.

Every element of the unknown array is an independent scalar problem f_i(y_i) = 0 with f_i
monotone on a known bracket [lower_i, upper_i], which may be infinite. One forward-mode JVP
with a vector of ones (or a forward difference: `difference`) gives all derivatives at once
(the Jacobian is diagonal). Each step shrinks the bracket with the sign of f and takes a Newton
step, replaced by bisection whenever it leaves the bracket or is not finite. So the method
converges quadratically near a root (with a difference's derivative, of relative error d,
linearly with rate d) and can never leave the bracket ("rtsafe"), and one slow element does
not disturb the others (each keeps its own bracket and convergence flag).

The unknown should be the coordinate in which f is nearly linear (for the ray solver
q = cot(psi), in which the end point is nearly linear, with the bracket (-inf, inf)); bisection
halves the bracket in the compactified coordinate y / (1 + |y|), so infinite ends need no
special case. A step is arithmetic apart from f: no transcendental functions (on a CPU a tan or
an atan2 costs 40 additions, and the earlier version, which stepped in cot(psi) but kept psi as
the unknown, spent 60 ns an element an iteration converting between the two, more than a
16-step ray).
"""

from __future__ import annotations

from typing import Callable, ClassVar, Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx


class _State(eqx.Module):
    lower: jax.Array  # the bracket (the root lies between)
    upper: jax.Array
    done: jax.Array
    seen_lo: jax.Array  # an f of the lower end's sign was seen (lower is a real bracket end)
    seen_hi: jax.Array


def _compact(y):
    """y / (1 + |y|): a monotone map of the real line onto (-1, 1), +-inf to +-1."""
    return jnp.where(jnp.isinf(y), jnp.sign(y), y / (1 + jnp.abs(y)))


def _expand(s):
    return s / (1 - jnp.abs(s))


class SafeguardedNewton(optx.AbstractRootFinder):
    """Bracketed Newton for independent scalar monotone problems.

    **Arguments:**
    - `rtol`, `atol`: an element has converged when a Newton step is below
      `atol + rtol * (1 + |y|)` (the result is then that step's end point, accurate to about
      the square of it) or below `resolution(y)`, or its bracket is that narrow with both signs
      of f seen; the solve stops when every element has.
    - `increasing`: f increases with y (False: decreases).
    - `resolution`: optional element-wise function of y: steps that the quantity finally wanted
      can no longer resolve (for the ray solver, two units in the last place of psi expressed
      in q); default none.
    - `difference`: if given, the derivative is the forward difference over a step of this
      size relative to 1 + |y| (two plain evaluations of f) instead of a forward-mode pass
      (for the package's rays, whose tangent doubles what they carry, about three); default
      none.

    **Options:** `lower`, `upper`: the bracket (arrays like `y`, may be +-inf).

    **Stats:** `converged` (per element).
    """

    rtol: float
    atol: float
    increasing: bool = False
    resolution: Optional[Callable] = None
    difference: Optional[float] = None
    norm: ClassVar[Callable] = optx.max_norm

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        lower = jnp.broadcast_to(jnp.asarray(options["lower"], y.dtype), y.shape)
        upper = jnp.broadcast_to(jnp.asarray(options["upper"], y.dtype), y.shape)
        no = jnp.zeros(y.shape, bool)
        return _State(lower=lower, upper=upper, done=no, seen_lo=no, seen_hi=no)

    def step(self, fn, y, args, options, state, tags):
        if self.difference is None:
            # one forward-mode pass gives f, its (diagonal) derivative and the aux output
            f, df, aux = jax.jvp(lambda yy: fn(yy, args), (y,), (jnp.ones_like(y),),
                                 has_aux=True)
        else:
            y_h = y + self.difference * (1 + jnp.abs(y))
            (f, aux), (f_h, _aux) = fn(y, args), fn(y_h, args)
            df = (f_h - f) / (y_h - y)
        below = (f < 0) if self.increasing else (f > 0)   # the root lies above y
        lower = jnp.where(below, y, state.lower)
        upper = jnp.where(below, state.upper, y)
        y_newton = y - f / jnp.where(df == 0, 1.0, df)
        scale = self.atol + self.rtol * (1 + jnp.abs(y))
        ok = (jnp.isfinite(y_newton) & (df != 0) & (y_newton >= lower - scale)
              & (y_newton <= upper + scale))
        y_bisect = _expand(0.5 * (_compact(lower) + _compact(upper)))
        y_new = jnp.where(ok, jnp.clip(y_newton, lower, upper), y_bisect)
        seen_lo = state.seen_lo | below
        seen_hi = state.seen_hi | (~below & (f != 0))
        step = jnp.abs(y_newton - y)
        width = upper - lower
        small = step <= scale
        closed = width <= scale
        if self.resolution is not None:
            # at both ends of the step: from a start where the wanted quantity resolves
            # nothing (psi next to pi for q -> -inf) a long step would look small
            res = jnp.minimum(self.resolution(y), self.resolution(jnp.where(ok, y_newton, y)))
            small = small | (step <= res)
            closed = closed | (width <= res)
        # An element has converged when a Newton step (not a bisection) was small, or the
        # bracket has closed; it is then frozen, since further steps only add rounding noise.
        done = state.done | (f == 0) | (ok & small) | (closed & seen_lo & seen_hi)
        frozen = state.done | (f == 0)
        y_new = jnp.where(frozen, y, y_new)
        return y_new, _State(lower, upper, done, seen_lo, seen_hi), aux

    def terminate(self, fn, y, args, options, state, tags):
        return jnp.all(state.done), optx.RESULTS.successful

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return y, aux, {"converged": state.done}


def unrolled_steps(solver: SafeguardedNewton, fn: Callable, y, n: int, options):
    """y after `n` steps of `solver` on `fn(y) = 0` (`fn` of y alone), written out one after
    another instead of in `optimistix.root_find`'s loop: for a few steps of cheap functions the
    loop's own work (its state carried through a while loop, the termination test) costs more
    than the function (measured: 4 steps of 4-step rays, 90 ns an element in the loop, 28 ns
    unrolled). Converged elements are frozen as in the loop; there is no early exit."""
    f = lambda yy, _args: (fn(yy), None)
    state = solver.init(f, y, None, options, None, None, frozenset())
    for _ in range(n):
        y, state, _aux = solver.step(f, y, None, options, state, frozenset())
    return y


class _BlockState(eqx.Module):
    done: jax.Array
    last: jax.Array     # the last point whose f was finite


class BlockNewton(optx.AbstractRootFinder):
    """Newton's method for independent small systems: y (..., k), f(y) (..., k), element i's
    f depending on element i's y alone. One forward pass with k tangents (one-hot along the
    last axis for every element at once) gives every element's k x k Jacobian; each element
    takes its own Newton step, its length limited to `max_step(y)` (element-wise, same shape
    as y: a trust region in the unknowns' own scales), and is frozen once its step is below
    `atol + rtol |y|` in every component. An element whose f is not finite (for a ray: one
    that fell into the hole) goes back half way to the last point where it was (a
    backtracking line search at no extra evaluation).

    **Stats:** `converged` (per element, (...)).
    """

    rtol: float
    atol: float
    max_step: Optional[Callable] = None
    norm: ClassVar[Callable] = optx.max_norm

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        return _BlockState(done=jnp.zeros(y.shape[:-1], bool), last=y)

    def step(self, fn, y, args, options, state, tags):
        k = y.shape[-1]
        basis = jnp.broadcast_to(jnp.eye(k, dtype=y.dtype)[:, None], (k, *y.shape)) \
            if y.ndim > 1 else jnp.eye(k, dtype=y.dtype)
        f_of = lambda yy: fn(yy, args)
        f, cols, aux = jax.vmap(lambda t: jax.jvp(f_of, (y,), (t,), has_aux=True),
                                out_axes=(None, 0, None))(basis)
        jac = jnp.moveaxis(cols, 0, -1)            # (..., k equations, k unknowns)
        finite = jnp.all(jnp.isfinite(f), -1, keepdims=True) & \
            jnp.all(jnp.isfinite(jac), (-2, -1))[..., None]
        safe = jnp.where(finite[..., None], jac, jnp.eye(k, dtype=y.dtype))
        dy = -jnp.linalg.solve(safe, jnp.where(finite, f, 0.0)[..., None])[..., 0]
        ok = finite & jnp.all(jnp.isfinite(dy), -1, keepdims=True)
        dy = jnp.where(ok, dy, 0.0)
        if self.max_step is not None:
            lim = self.max_step(y)
            shrink = jnp.min(jnp.where(jnp.abs(dy) > lim, lim / jnp.abs(dy), 1.0), -1,
                             keepdims=True)
            dy = dy * shrink
        small = jnp.all(jnp.abs(dy) <= self.atol + self.rtol * jnp.abs(y), -1)
        frozen = state.done[..., None]
        back = 0.5 * (y + state.last)              # f not finite here: half way back
        y_new = jnp.where(frozen, y, jnp.where(finite, y + dy, back))
        last = jnp.where(finite, y, state.last)
        return y_new, _BlockState(done=state.done | (small & ok[..., 0]), last=last), aux

    def terminate(self, fn, y, args, options, state, tags):
        return jnp.all(state.done), optx.RESULTS.successful

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return y, aux, {"converged": state.done}
