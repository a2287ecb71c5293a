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


def test_infinite_bracket_and_divergent_newton():
    # f(y) = atan(y) - a, increasing on the whole real line: plain Newton diverges from
    # |y0| > 1.39 (each step overshoots further), so only the bisection in y / (1 + |y|) over
    # the infinite bracket brings these starts in. Root: tan(a).
    a = jnp.asarray(np.linspace(-1.5, 1.5, 31))
    fn = lambda y, args: jnp.arctan(y) - args  # noqa: E731
    sol = optx.root_find(fn, SafeguardedNewton(rtol=1e-13, atol=0.0, increasing=True),
                         jnp.full_like(a, 30.0), a,
                         options=dict(lower=-jnp.inf, upper=jnp.inf), max_steps=200,
                         throw=False)
    np.testing.assert_allclose(np.asarray(sol.value), np.tan(np.asarray(a)), rtol=1e-11,
                               atol=1e-12)
    assert bool(np.all(sol.stats["converged"]))


def test_linear_problem_lands_in_one_step():
    # f(y) = c y - 1, exactly linear: the first Newton step lands; the second (of size 0)
    # confirms convergence, whatever the scale c.
    c = jnp.asarray([1e-6, 1e-3, 1.0, 1e3])
    fn = lambda y, args: args * y - 1  # noqa: E731
    sol = optx.root_find(fn, SafeguardedNewton(rtol=1e-14, atol=0.0, increasing=True),
                         jnp.full_like(c, 1.0), c, options=dict(lower=-jnp.inf, upper=jnp.inf),
                         max_steps=2, throw=False)
    np.testing.assert_allclose(np.asarray(sol.value), 1 / np.asarray(c), rtol=1e-14)
    assert bool(np.all(sol.stats["converged"]))


def test_forward_difference_derivative():
    # `difference`: the derivative from two plain evaluations instead of a forward-mode pass.
    # The function's forward-mode rule is made wrong on purpose (a tangent 100 times too
    # small: Newton steps 100 times too long, clipped to the bracket and replaced by bisection),
    # so only the difference reaches the roots within 20 steps; on the cubic of the first test,
    # its step of 1e-7 relative (derivative error ~1e-7) leaves the roots within 1e-10.
    import jax

    @jax.custom_jvp
    def cubic(y, a):
        return a - y**3 - y

    @cubic.defjvp
    def _wrong_tangent(primals, tangents):
        y, a = primals
        dy, _da = tangents
        return cubic(y, a), 0.01 * (-3 * y**2 - 1) * dy

    a = jnp.asarray(np.linspace(-50, 50, 101))
    roots = np.array([np.real(r[np.abs(np.imag(r)) < 1e-9][0])
                      for r in (np.roots([1, 0, 1, -ai]) for ai in np.asarray(a))])

    def solve(difference):
        return optx.root_find(lambda y, args: cubic(y, args),
                              SafeguardedNewton(rtol=1e-12, atol=1e-12, difference=difference),
                              jnp.full_like(a, 9.9), a, options=dict(lower=-10.0, upper=10.0),
                              max_steps=20, throw=False)

    sol = solve(1e-7)
    np.testing.assert_allclose(np.asarray(sol.value), roots, atol=1e-10)
    assert bool(np.all(sol.stats["converged"]))
    assert not bool(np.all(solve(None).stats["converged"]))   # the wrong tangent's steps
