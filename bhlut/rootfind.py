"""An element-wise safeguarded Newton root finder, as an `optimistix` solver.

Every element of the unknown array is an independent scalar problem f_i(y_i) = 0 with f_i
monotone decreasing on a known bracket [lower_i, upper_i]. One forward-mode JVP with a vector
of ones gives all derivatives at once (the Jacobian is diagonal). Each step shrinks the
bracket with the sign of f; the Newton step is taken in a user-chosen coordinate
z = to_newton(y) (for the ray solver: z = cot(psi), in which the end point is nearly linear),
and replaced by bisection in y whenever it leaves the bracket or is not finite. So the method
converges quadratically near a root and can never leave the bracket ("rtsafe"), and one slow
element does not disturb the others (each keeps its own bracket and convergence flag).
"""

from __future__ import annotations

from typing import Callable, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx


class _State(eqx.Module):
    lower: jax.Array
    upper: jax.Array
    done: jax.Array
    f: jax.Array
    seen_pos: jax.Array  # f > 0 was seen (the lower end is a real bracket end)
    seen_neg: jax.Array
    z: jax.Array  # the Newton coordinate of y, carried at its own precision


def _identity(y, args):
    return y


class SafeguardedNewton(optx.AbstractRootFinder):
    """Bracketed Newton for independent scalar problems with decreasing f.

    **Arguments:**
    - `rtol`, `atol`: an element has converged when a Newton step, measured in the Newton
      coordinate z, is below `atol + rtol * (1 + |z|)` (the result is then that step's end
      point, accurate to about the square of it) or below two units in the last place of y, or
      its bracket is that narrow with a sign change seen at both ends; the solve stops when
      every element has. The test is made in z, where f is nearly linear, because a step that
      is small relative to y need not be small relative to the scale on which f bends: for the
      ray solver next to the horizon psi is within 3e-3 of pi, and a psi step of rtol * pi
      stopped float32 solves 1e-5 rad short (found by `benchmarks/stress.py`).
    - `to_newton`, `from_newton`: the coordinate in which Newton steps are taken and its
      inverse (element-wise, monotone), called as `to_newton(y, args)`, `from_newton(z, args)`
      with the problem's `args`.

    **Options:** `lower`, `upper`: the bracket (arrays like `y`), f(lower) > 0 > f(upper).

    **Stats:** `converged` (per element) and `z`, the Newton coordinate of the result as the
    last Newton step computed it: where from_newton compresses (psi next to 0 or pi, with
    z = cot psi), z holds digits that the rounded y has lost.
    """

    rtol: float
    atol: float
    to_newton: Callable = _identity
    from_newton: Callable = _identity
    norm: ClassVar[Callable] = optx.max_norm

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        lower = jnp.broadcast_to(jnp.asarray(options["lower"], y.dtype), y.shape)
        upper = jnp.broadcast_to(jnp.asarray(options["upper"], y.dtype), y.shape)
        inf = jnp.full_like(y, jnp.inf)
        no = jnp.zeros(y.shape, bool)
        return _State(lower=lower, upper=upper, done=no, f=inf, seen_pos=no, seen_neg=no,
                      z=self.to_newton(y, args))

    def step(self, fn, y, args, options, state, tags):
        # one forward-mode pass gives f, its (diagonal) derivative and the aux output
        f, df, aux = jax.jvp(lambda yy: fn(yy, args), (y,), (jnp.ones_like(y),), has_aux=True)
        lower = jnp.where(f > 0, y, state.lower)
        upper = jnp.where(f > 0, state.upper, y)
        z, dz = jax.jvp(lambda yy: self.to_newton(yy, args), (y,), (jnp.ones_like(y),))
        dfdz = df / dz
        z_new = z - f / jnp.where(dfdz == 0, 1.0, dfdz)
        # The step is taken as a difference of back-transformed values, so that the rounding
        # of the coordinate round trip cannot bias it (or push it just out of the bracket).
        delta = self.from_newton(z_new, args) - self.from_newton(z, args)
        y_newton = y + delta
        scale = self.atol + self.rtol * jnp.abs(y)
        ok = (jnp.isfinite(y_newton) & (dfdz != 0) & (y_newton >= lower - scale)
              & (y_newton <= upper + scale))
        scale_z = self.atol + self.rtol * (1 + jnp.abs(z))
        width_z = jnp.abs(self.to_newton(upper, args) - self.to_newton(lower, args))
        ulps = 2 * jnp.finfo(y.dtype).eps * jnp.abs(y)  # steps y can no longer resolve
        y_new = jnp.where(ok, jnp.clip(y_newton, lower, upper), 0.5 * (lower + upper))
        # An element has converged when a Newton step (not a bisection) was small, or the
        # bracket has closed; it is then frozen, since further steps only add rounding noise.
        seen_pos = state.seen_pos | (f > 0)
        seen_neg = state.seen_neg | (f < 0)
        small = (jnp.abs(z_new - z) <= scale_z) | (jnp.abs(y_newton - y) <= ulps)
        closed = (width_z <= scale_z) | (upper - lower <= ulps)
        done = (state.done | (f == 0) | (ok & small) | (closed & seen_pos & seen_neg))
        frozen = state.done | (f == 0)
        # z_new is y_new's coordinate only where the Newton step was taken unclipped
        z_next = jnp.where(ok & (y_new == y_newton), z_new, self.to_newton(y_new, args))
        y_new = jnp.where(frozen, y, y_new)
        z_next = jnp.where(frozen, state.z, z_next)
        return y_new, _State(lower, upper, done, f, seen_pos, seen_neg, z_next), aux

    def terminate(self, fn, y, args, options, state, tags):
        return jnp.all(state.done), optx.RESULTS.successful

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return y, aux, {"converged": state.done, "z": state.z}
