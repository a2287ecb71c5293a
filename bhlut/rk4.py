"""Classical fixed-step fourth-order Runge-Kutta integration, vectorised over arrays.

The integrator is written once here and used by every geodesic computation in the
package. It works on pytrees of arrays, so a whole batch of rays (each with its own step
size) advances in one fused XLA loop.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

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

    Between steps, pairs of real leaves of one shape and dtype travel through the loop as one
    complex array (`_pack`): XLA's CPU backend emits one kernel per array the loop carries, and
    each kernel computes the whole coupled step again for its own output, so a state of two
    leaves cost two steps, one of three three. Measured on 200,000 float32 rays of 64 steps:
    (u, u') 1.35 against 0.73 ns a ray-step (0.43 with `bhlut.jit`'s 512-bit vectors), with
    the time (a third leaf, carried alone: what depends on the pair is computed again for it)
    1.59 against 1.03 with 512-bit vectors. The arithmetic is unchanged, and so are the
    results, bit for bit. (A quantity integrated along the solution is cheaper from its nodes:
    `rk4_sampled`. The time as a third leaf packed with the pair into one complex128, as the
    bits of four float32 lanes, was slower than the leaf carried alone.)
    """
    state = _Packing.of(y0)

    def step(_, packed):
        return state.pack(rk4_step(f, state.unpack(packed), h, args))

    return state.unpack(jax.lax.fori_loop(0, n, step, state.pack(y0),
                                          unroll=max(1, min(unroll, n))))


def rk4_sampled(f: Callable[[PyTree, Any], PyTree], y0: PyTree, h: jax.Array, n: int,
                args: Any, sample: Callable[[PyTree, PyTree], PyTree], acc0: PyTree,
                every: int = 1) -> tuple[PyTree, PyTree]:
    """As `rk4`, also folding the state at every `every`-th node into an accumulator:
    `acc = sample(y_k, acc)` for k = 0, every, 2 every, ... < n (`every` divides n; the last
    node, y_n, is the result's).

    **Returns:** (y_n, acc).

    What this is for: a quantity integrated along the solution from its node values (a
    quadrature rule: `bhlut.geodesic.shoot_with_time`'s time) costs one cheap kernel every
    `every` steps. Carried as a further leaf of the state instead, it had a kernel of its own
    that computed the coupled RK4 step again for its stages (`rk4`: each carried array is one
    kernel). `sample` sees only the loop's input, so its kernel reads the node and computes
    nothing of the steps; the `every` steps between two nodes are one kernel (the loop's body
    holds them, as `rk4`'s unrolled loop does). The state and the accumulator are each packed
    as in `rk4` (a pair of accumulator leaves is one array, one kernel).
    """
    if n % every:
        raise ValueError(f"every={every} must divide n={n}")
    state, accumulator = _Packing.of(y0), _Packing.of(acc0)

    def trip(_, carry):
        py, pa = carry
        y = state.unpack(py)
        acc = sample(y, accumulator.unpack(pa))
        for _step in range(every):
            y = rk4_step(f, y, h, args)
        return state.pack(y), accumulator.pack(acc)

    py, pa = jax.lax.fori_loop(0, n // every, trip, (state.pack(y0), accumulator.pack(acc0)))
    return state.unpack(py), accumulator.unpack(pa)


class _Packing(NamedTuple):
    """How a pytree travels through `rk4`'s loop: its structure, and which consecutive leaves
    travel as one complex array (`_pairs`)."""

    tree: Any
    plan: tuple[bool, ...]

    @classmethod
    def of(cls, value) -> "_Packing":
        leaves, tree = jax.tree_util.tree_flatten(value)
        return cls(tree, _pairs(leaves))

    def pack(self, value) -> list:
        return _pack(jax.tree_util.tree_leaves(value), self.plan)

    def unpack(self, packed) -> PyTree:
        return jax.tree_util.tree_unflatten(self.tree, _unpack(packed, self.plan))


def _pairs(leaves) -> tuple[bool, ...]:
    """For each carried array, whether it packs two consecutive leaves (`rk4`): real floating
    leaves of one shape and dtype, paired in order."""
    plan, i = [], 0
    while i < len(leaves):
        a = leaves[i]
        b = leaves[i + 1] if i + 1 < len(leaves) else None
        pair = (b is not None and jnp.shape(a) == jnp.shape(b)
                and jnp.result_type(a) == jnp.result_type(b)
                and jnp.result_type(a) in (jnp.float32, jnp.float64))
        plan.append(pair)
        i += 2 if pair else 1
    return tuple(plan)


def _pack(leaves, plan):
    out, i = [], 0
    for pair in plan:
        out.append(jax.lax.complex(leaves[i], leaves[i + 1]) if pair else leaves[i])
        i += 2 if pair else 1
    return out


def _unpack(packed, plan):
    out = []
    for c, pair in zip(packed, plan):
        out.extend((jnp.real(c), jnp.imag(c)) if pair else (c,))
    return out
