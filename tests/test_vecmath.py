"""The vectorised atan2, arccos, sin and cos (bhlut.vecmath) against numpy's float64 functions, the
correctly rounded value to within a fraction of a float32 unit (numpy's float64 atan2 is
accurate to about 1e-16: far below a float32 unit)."""

import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings, strategies as st

from bhlut import vecmath

# units in the last place allowed: the polynomial's own error (Cephes: 1.6 units in float32,
# under 1 in float64), the rounding of its reduction (r - 1) / (r + 1) and of the quotient
# (half a unit each, damped by 1 / (1 + r^2)) and of pi / 4 + ..., pi / 2 - a or pi - a (half
# a unit each). Measured on the grid below: float32 2.65 units, float64 1.0.
ULPS = {np.float32: 3, np.float64: 2}


def _ulps(got, want, dt):
    """|got - want| in units in the last place of want in dtype dt."""
    dt = np.dtype(dt).type
    want = np.asarray(want, np.float64)
    ulp = np.spacing(np.abs(want).astype(dt)).astype(np.float64)
    return np.abs(np.asarray(got, np.float64) - want) / ulp


def _grid():
    rng = np.random.default_rng(5)
    mags = np.concatenate([10.0 ** rng.uniform(-30, 30, 20_000), rng.uniform(0, 2, 20_000),
                           [0.0, 1e-38, 1.0, 3.0e38]])
    signs = rng.choice([-1.0, 1.0], (2, mags.size))
    return signs[0] * mags, signs[1] * rng.permutation(mags)


def test_atan2_every_quadrant_float32_and_float64():
    y, x = _grid()
    for dt in (np.float32, np.float64):
        yy, xx = y.astype(dt), x.astype(dt)
        got = np.asarray(vecmath.atan2(jnp.asarray(yy), jnp.asarray(xx)))
        assert got.dtype == dt
        want = np.arctan2(yy.astype(np.float64), xx.astype(np.float64))
        # results below the smallest normal number are flushed to zero, as XLA's CPU
        # arithmetic flushes subnormals (20 of the 40,004 float32 points)
        normal = np.abs(want) >= np.finfo(dt).tiny
        assert np.max(_ulps(got, want, dt)[normal]) <= ULPS[dt]
        assert np.max(np.abs(got[~normal]), initial=0.0) <= np.finfo(dt).tiny


def test_atan2_axes_and_signed_zeros_as_arctan2():
    z = [0.0, -0.0, 1.0, -1.0, 2.5, -2.5]
    y, x = np.meshgrid(np.array(z, np.float32), np.array(z, np.float32))
    got = np.asarray(vecmath.atan2(jnp.asarray(y), jnp.asarray(x)))
    want = np.arctan2(y, x)
    np.testing.assert_array_max_ulp(got, want, maxulp=ULPS[np.float32])
    assert np.array_equal(np.signbit(got), np.signbit(want))


@settings(max_examples=300, deadline=None)
@given(st.floats(-1.0, 1.0, width=32))
def test_arccos_on_its_domain(x):
    # one unit more than atan2's: sqrt((1 - x)(1 + x)) is rounded twice (half a unit, halved
    # by the root, each); found by hypothesis, x = 0.92: 3.1 units. (The turning point, its
    # one use, polishes the result with two Newton steps.)
    got = float(vecmath.arccos(jnp.float32(x)))
    want = np.arccos(np.float64(x))
    assert _ulps(got, want, np.float32) <= ULPS[np.float32] + 1


# sin and cos (vecmath.sincos): Cephes' polynomials (under a unit) after a three-part
# reduction by pi / 2. Measured against numpy's float64 functions: float32 1.5 units for
# |x| <= 10 (the solver's angles are within 2 pi), 7.7 up to 1e4 (next to the multiples of pi,
# where the reduction's absolute error shows); float64 2 units where |f| > 1e-8, and an
# absolute 2.3e-16 at the multiples of pi / 2 themselves.
SINCOS_ULPS = {np.float32: 2, np.float64: 2}


def test_sincos_against_numpy():
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.uniform(-10, 10, 100_000),
                        rng.choice([-1.0, 1.0], 20_000) * 10.0 ** rng.uniform(-30, 1, 20_000),
                        [0.0, np.pi / 4, np.pi / 2, np.pi, 2 * np.pi, 10.0]])
    for dt in (np.float32, np.float64):
        xx = x.astype(dt)
        got = vecmath.sincos(jnp.asarray(xx))
        for g, f in zip(got, (np.sin, np.cos)):
            assert g.dtype == dt
            want = f(xx.astype(np.float64))
            resolved = np.abs(want) > (1e-8 if dt == np.float64 else 0.0)
            assert np.max(_ulps(g, want, dt)[resolved]) <= SINCOS_ULPS[dt], f
            if dt == np.float64:
                assert np.max(np.abs(np.asarray(g, np.float64) - want)) <= 2.3e-16
    # the signs of zero, and the reduction's four quadrants by their exact values
    s, c = vecmath.sincos(jnp.asarray([-0.0, 0.0], jnp.float32))
    assert list(np.signbit(np.asarray(s))) == [True, False] and np.all(np.asarray(c) == 1)
    k = np.arange(-8, 9)
    s, c = (np.asarray(a) for a in vecmath.sincos(jnp.asarray(k * np.pi / 2)))
    np.testing.assert_allclose(s, np.sin(k * np.pi / 2), atol=3e-16)
    np.testing.assert_allclose(c, np.cos(k * np.pi / 2), atol=3e-16)


def test_under_the_package_options_on_vector_lengths():
    # 4,096 elements: the vectorised code, where XLA's own arctan under bhlut.jit's 512-bit
    # vectors was 2.4 rad off; the package's compiled atan2 must hold its accuracy there, and
    # the other elementary functions the package uses must agree with plain jax.jit's bit for
    # bit
    import jax
    from bhlut.jit import jit

    rng = np.random.default_rng(3)
    for dt in (jnp.float32, jnp.float64):
        x = jnp.asarray(rng.uniform(-3, 3, 4096), dt)
        xp = jnp.abs(x) + 1e-3
        got = np.asarray(jit(vecmath.atan2)(x, xp - 1.5))
        want = np.arctan2(np.asarray(x, np.float64), np.asarray(xp - 1.5, np.float64))
        assert np.max(_ulps(got, want, dt)) <= ULPS[dt]
        for g, w, f in zip(jit(vecmath.sincos)(x), jax.jit(vecmath.sincos)(x),
                           (np.sin, np.cos)):
            assert np.array_equal(np.asarray(g), np.asarray(w))
            assert np.max(_ulps(g, f(np.asarray(x, np.float64)), dt)) <= SINCOS_ULPS[dt]
        for f, a in ((jnp.log, xp), (jnp.log1p, xp), (jnp.exp, x), (jnp.sqrt, xp),
                     (jnp.sin, x), (jnp.cos, x), (jnp.tanh, x), (jnp.sinh, x), (jnp.cosh, x),
                     (jnp.arcsinh, x), (jnp.arccosh, xp + 1), (jnp.arctan2, x)):
            args = (a, xp - 1.5) if f is jnp.arctan2 else (a,)
            assert np.array_equal(np.asarray(jit(f)(*args)), np.asarray(jax.jit(f)(*args))), f
