"""Classical fixed-step fourth-order Runge-Kutta integration, vectorised over arrays.

The integrator is written once here and used by every geodesic computation in the
package. It works on pytrees of arrays, so a whole batch of rays (each with its own step
size) advances in one fused XLA loop.
"""

from __future__ import annotations

from typing import Any, Callable

import jax

PyTree = Any


def _axpy(a, x, y):
    return jax.tree_util.tree_map(lambda xi, yi: yi + a * xi, x, y)


def rk4_step(f: Callable[[PyTree, Any], PyTree], y: PyTree, h: jax.Array, args: Any) -> PyTree:
    """One classical RK4 step.

    **Arguments:**
    - `f`: right-hand side `f(y, args)`; autonomous (the independent variable does not appear).
    - `y`: state pytree.
    - `h`: step size, an array broadcastable against each leaf of `y`.
    - `args`: passed through to `f`.

    **Returns:** the state after one step.
    """
    k1 = f(y, args)
    k2 = f(_axpy(0.5 * h, k1, y), args)
    k3 = f(_axpy(0.5 * h, k2, y), args)
    k4 = f(_axpy(h, k3, y), args)
    return jax.tree_util.tree_map(
        lambda yi, a, b, c, d: yi + (h / 6.0) * (a + 2.0 * b + 2.0 * c + d), y, k1, k2, k3, k4
    )


def rk4(f: Callable[[PyTree, Any], PyTree], y0: PyTree, h: jax.Array, n: int, args: Any = None,
        *, unroll: int = 4) -> PyTree:
    """Integrate an autonomous ODE with `n` fixed RK4 steps of size `h`.

    **Arguments:**
    - `f`: right-hand side `f(y, args)`.
    - `y0`: initial state pytree.
    - `h`: step size (per element: an array broadcastable against the leaves of `y0`).
    - `n`: number of steps (static).
    - `args`: passed through to `f`.
    - `unroll`: loop unrolling factor passed to `lax.fori_loop` (speed only).

    **Returns:** the state after `n` steps.
    """
    return jax.lax.fori_loop(0, n, lambda _, y: rk4_step(f, y, h, args), y0,
                             unroll=max(1, min(unroll, n)))
