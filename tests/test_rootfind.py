"""The element-wise safeguarded Newton solver on problems with known roots."""

import jax.numpy as jnp
import numpy as np
import optimistix as optx

from bhlut.rootfind import SafeguardedNewton


def test_finds_known_roots_from_poor_starts():
    # f(y) = a - y^3 - y, decreasing; root known from numpy. Starts at the bracket's far end,
    # where plain Newton on this cubic overshoots; the bracket must keep it in [lower, upper].
    a = jnp.asarray(np.linspace(-50, 50, 101))
    fn = lambda y, args: args - y**3 - y  # noqa: E731
    sol = optx.root_find(fn, SafeguardedNewton(rtol=1e-12, atol=1e-12), jnp.full_like(a, 9.9),
                         a, options=dict(lower=-10.0, upper=10.0), max_steps=100, throw=False)
    roots = np.array([np.real(r[np.abs(np.imag(r)) < 1e-9][0])
                      for r in (np.roots([1, 0, 1, -ai]) for ai in np.asarray(a))])
    np.testing.assert_allclose(np.asarray(sol.value), roots, atol=1e-10)
    assert bool(np.all(sol.stats["converged"]))


def test_step_in_other_coordinate():
    # Newton in z = cot(y) on f(y) = c cot(y) - 1, exactly linear in z: one Newton step lands.
    c = jnp.asarray([1e-6, 1e-3, 1.0, 1e3])
    fn = lambda y, args: args / jnp.tan(y) - 1  # noqa: E731
    solver = SafeguardedNewton(rtol=1e-14, atol=0.0, to_newton=lambda y, _: 1 / jnp.tan(y),
                               from_newton=lambda z, _: jnp.arctan2(jnp.ones_like(z), z))
    sol = optx.root_find(fn, solver, jnp.full_like(c, 1.0), c,
                         options=dict(lower=0.0, upper=np.pi), max_steps=10, throw=False)
    np.testing.assert_allclose(np.asarray(sol.value), np.arctan(np.asarray(c)), rtol=1e-12)
