"""Table node values as differentiable functions of the node position (implicit function theorem).

A node's psi is the root of the shooting residual R(psi; v, p, sweep) = 0
(`bhlut.bvp_problem.shooting_residual`). Given a converged value psi0 at the node's current position
(the table entry), one Newton step at the *moved* position x,

    q(x) = q0 - R(q0; x) / R_q(q0; x),   q = cot(psi),

equals psi0 at x0 (where R = 0) and has exactly the implicit-function derivative
dq/dx = -R_x / R_q there; away from x0 it is a second-order accurate approximation of the moved
node's value. So the optimiser differentiates the table with respect to the mesh parameters
without differentiating through the iterative solve, and without re-solving nodes.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..bvp_problem import shooting_residual


def refined_psi(psi0, v, p, theta, order: int, steps: int = 64):
    """One Newton step (in cot psi) from psi0 for the ray (v, p, theta, order); elementwise.

    Order 1 at theta = 0 (the radial ray, no sweep) keeps psi0: it is 0 or pi whatever the
    radii, so its derivative is zero.
    """
    sweep = theta if order == 1 else 2 * jnp.pi - theta
    radial = sweep <= 0
    sweep_s = jnp.where(radial, 0.5, sweep)
    q0 = jax.lax.stop_gradient(1.0 / jnp.tan(psi0))
    finite = jnp.isfinite(q0)  # psi0 = 0 or pi: radial, keep (and keep NaN out of gradients)
    q0 = jnp.where(finite, q0, 1.0)

    def res(q):
        return shooting_residual(q, v, p, sweep_s, steps)

    r, dr = jax.jvp(res, (q0,), (jnp.ones_like(q0),))
    # dr held constant: the derivative is then exactly the implicit one, -R_x / R_q, even where
    # psi0 is the float32 table value (R(q0) != 0 by rounding)
    dr = jax.lax.stop_gradient(dr)
    q = q0 - r / jnp.where(dr == 0, 1.0, dr)
    ok = ~radial & finite & jnp.isfinite(q) & (dr != 0)
    return jnp.where(ok, jnp.arctan2(1.0, jnp.where(ok, q, 1.0)), psi0)
