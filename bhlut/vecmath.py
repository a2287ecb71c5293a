"""Elementary functions that XLA's CPU backend vectorises, for the solver's hot paths: atan2,
arccos, sin and cos.

XLA compiles `arctan2` and `arccos` on a CPU to a call of the C library's function for each
element. Measured, float32, 200,000 elements: atan2 10.3 ns an element, arccos 9.5 ns, a
polynomial arctan of a quotient 0.6 ns. In `_values` the two atan2 and the turning point's
arccos were 30 of its 33 ns, more than a 64-step ray. XLA's own vectorised `arctan` cannot stand
in: with `bhlut.jit`'s 512-bit vectors it returns wrong values (2.4 rad off, float32 and float64,
from 2,000 elements up; tests/test_vecmath.py checks the package's other elementary functions
under those options). So `atan` here is a polynomial of its own (Cephes' minimax
coefficients, after reduction to |x| <= tan(pi / 8) in float32, a rational function on
|x| <= 0.66 in float64). atan2 is within 3 float32 units (2.65 measured) and 2 float64 units
(1.0) of the correctly rounded result, arccos within one unit more (tests/test_vecmath.py).
sin and cos (`sincos`): XLA's cost 2 and 3 ns an element, and each fused kernel that uses one
computes it again; here Cephes' polynomials after a three-part reduction by pi / 2, within 2
float32 units for |x| <= 10 (1.5 measured) and 2 float64 units away from their zeros.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


# Cephes' atanf (float32, |x| <= tan(pi / 8)): atan(x) = x + x z P(z), z = x^2
_P32 = (8.05374449538e-2, -1.38776856032e-1, 1.99777106478e-1, -3.33329491539e-1)
# Cephes' atan (float64, |x| <= 0.66): atan(x) = x + x z P(z) / Q(z), Q monic
_P64 = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
        -1.228866684490136173410e2, -6.485021904942025371773e1)
_Q64 = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
        4.853903996359136964868e2, 1.945506571482613964425e2)


# Cephes' sinf / cosf (float32) and sin / cos (float64) on |r| <= pi / 4: sin r = r + r z S(z),
# cos r = 1 - z / 2 + z^2 C(z), z = r^2
_SIN32 = (-1.9515295891e-4, 8.3321608736e-3, -1.6666654611e-1)
_COS32 = (2.443315711809948e-5, -1.388731625493765e-3, 4.166664568298827e-2)
_SIN64 = (1.58962301576546568060e-10, -2.50507477628578072866e-8, 2.75573136213857245213e-6,
          -1.98412698295895385996e-4, 8.33333333332211858878e-3, -1.66666666666666307295e-1)
_COS64 = (-1.13585365213876817300e-11, 2.08757008419747316778e-9, -2.75573141792967388112e-7,
          2.48015872888517045348e-5, -1.38888888888730564116e-3, 4.16666666666665929218e-2)
# pi / 2 in three parts (Cody and Waite; Cephes' pi / 4 parts doubled): k times the first is
# exact for |k| < 2^16 (float32) and 2^29 (float64)
_PIO2 = {np.dtype(np.float32): (1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8),
         np.dtype(np.float64): (1.57079625129699707031, 7.54978941586159635336e-8,
                                5.39030285815811905290e-15)}


def _horner(z, coeffs, monic=False):
    acc = jnp.ones_like(z) if monic else jnp.zeros_like(z)
    for c in coeffs:
        acc = acc * z + c
    return acc


def atan01(r):
    """arctan(r) for r in [0, 1] (a polynomial: `jnp.arctan` is wrong under `bhlut.jit`)."""
    dt = r.dtype
    split = 0.41421356237309503 if dt == jnp.float32 else 0.66
    big = r > split
    x = jnp.where(big, (r - 1) / (r + 1), r)   # (r - 1) / (r + 1) in [-0.414, 0] or [-0.2, 0]
    z = x * x
    if dt == jnp.float32:
        poly = z * _horner(z, _P32)
    else:
        poly = z * _horner(z, _P64) / _horner(z, _Q64, monic=True)
    return jnp.where(big, jnp.asarray(np.pi / 4, dt), 0) + (x + x * poly)


def atan2(y, x):
    """The angle of the point (x, y) in [-pi, pi], as `jnp.arctan2` for finite input (the
    signs of zeros included; two infinities give NaN, where `arctan2` gives a multiple of
    pi / 4; results below the smallest normal number are flushed to zero, as XLA's CPU
    arithmetic flushes subnormals)."""
    ax, ay = jnp.abs(x), jnp.abs(y)
    hi, lo = jnp.maximum(ax, ay), jnp.minimum(ax, ay)
    a = atan01(lo / jnp.where(hi == 0, 1, hi))   # in [0, pi / 4]
    dt = a.dtype
    a = jnp.where(ay > ax, jnp.asarray(np.pi / 2, dt) - a, a)
    a = jnp.where(jnp.signbit(x), jnp.asarray(np.pi, dt) - a, a)
    return jnp.where(jnp.signbit(y), -a, a)


def arccos(x):
    """arccos(x) for x in [-1, 1], as the angle of (x, sqrt(1 - x^2)), 1 - x^2 formed as
    (1 - x)(1 + x) (exact next to +-1)."""
    return atan2(jnp.sqrt((1 - x) * (1 + x)), x)


def sincos(x):
    """(sin x, cos x) for |x| <= 1e4 (beyond, the reduction loses accuracy gradually): x
    reduced to r = x - k pi / 2, |r| <= pi / 4 (k = round(2 x / pi), pi / 2 in three parts),
    then Cephes' polynomials, the pair chosen and signed by k mod 4. XLA's `sin` and `cos` on
    a CPU cost 2 and 3 ns an element (float32), and every fused kernel that uses one computes
    it again: the solver's order-1 chord pass took 200 ns an element with them, 180 with a
    stand-in of no cost."""
    dt = x.dtype
    p1, p2, p3 = (jnp.asarray(c, dt) for c in _PIO2[np.dtype(dt)])
    k = jnp.round(x * jnp.asarray(2 / np.pi, dt))
    r = ((x - k * p1) - k * p2) - k * p3
    z = r * r
    sin_coef, cos_coef = (_SIN32, _COS32) if dt == jnp.float32 else (_SIN64, _COS64)
    s = r + r * z * _horner(z, sin_coef)
    c = 1 - 0.5 * z + z * z * _horner(z, cos_coef)
    q = k.astype(jnp.int32) & 3
    sin = jnp.where(q & 1, c, s)
    cos = jnp.where(q & 1, s, c)
    sin = jnp.where(q >= 2, -sin, sin)
    # (x - k p1 turns -0 into +0: the zero's sign restored)
    return jnp.where(x == 0, x, sin), jnp.where((q == 1) | (q == 2), -cos, cos)


def sin(x):
    """sin x for |x| <= 1e4 (`sincos`)."""
    return sincos(x)[0]


def cos(x):
    """cos x for |x| <= 1e4 (`sincos`)."""
    return sincos(x)[1]
