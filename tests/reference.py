"""Independent closed-form reference for the Schwarzschild boundary-value problem.

Shares no code with `bhlut`: NumPy float64 and Carlson's symmetric elliptic integral R_F from
`scipy.special.elliprf`. The swept angle between inverse radii y < x along a ray of impact
parameter b is

    phi = int_y^x du / sqrt(P(u)),   P(u) = u^3 - u^2 + 1/b^2 = (u - e1)(u - e2)(u - e3),

which DLMF 19.29.4 (with a fourth factor 1) writes as 2 R_F(U12^2, U13^2, U14^2). Complex
conjugate roots (rays with no turning point) use the same formula with complex square roots.
The root in psi (monotone in the end point) is found by vectorised bisection to 1e-15 rad.
"""

from __future__ import annotations

import numpy as np
from scipy.special import elliprf


def cubic_roots(c):
    """Roots of u^3 - u^2 + c (c > 0), sorted by real part, complex dtype, vectorised.

    Three real roots (trigonometric form) for c <= 4/27, otherwise one negative real root
    (Cardano) and a complex pair from Vieta's formulas; real roots polished by Newton steps.
    """
    c = np.asarray(c, dtype=float)
    three = c <= 4.0 / 27.0
    a = np.arccos(np.clip(1.0 - 13.5 * np.where(three, c, 0.0), -1.0, 1.0)) / 3.0
    k = np.arange(3)[:, None] if c.ndim else np.arange(3)
    trig = 1.0 / 3.0 + (2.0 / 3.0) * np.cos(a[None] - 2.0 * np.pi * (k.reshape((3,) + (1,) * c.ndim)) / 3.0)
    # Cardano for the single real root: u = t + 1/3, t^3 - t/3 + (c - 2/27) = 0
    q = c - 2.0 / 27.0
    disc = np.sqrt(np.maximum(q * q / 4.0 - 1.0 / 729.0, 0.0))
    t = np.cbrt(-q / 2.0 + disc) + np.cbrt(-q / 2.0 - disc)
    e1 = t + 1.0 / 3.0
    real = np.where(three[None], trig, np.stack([e1, e1, e1]))
    for _ in range(3):
        g = real**3 - real**2 + c
        dg = 3 * real**2 - 2 * real
        real = real - np.where(np.abs(dg) > 1e-8, g / np.where(dg == 0, 1, dg), 0.0)
    s = 1.0 - real[0]
    prod = -c / np.where(real[0] == 0, 1e-300, real[0])
    im = np.sqrt(np.maximum(prod - s * s / 4.0, 0.0))
    cplx = np.stack([real[0] + 0j, s / 2 - 1j * im, s / 2 + 1j * im])
    roots = np.where(three[None], real + 0j, cplx)
    roots = np.moveaxis(roots, 0, -1)
    order = np.argsort(roots.real, axis=-1)
    return np.take_along_axis(roots, order, axis=-1)


def sweep_between(y, x, roots):
    """int_y^x du / sqrt(P(u)) for y <= x, with P(u) > 0 on (y, x)."""
    y = np.asarray(y, float)
    x = np.asarray(x, float)
    same = np.abs(x - y) < 1e-300
    xs = np.where(same, y + 1.0, x)
    X = []
    Y = []
    for i in range(3):
        e = roots[..., i]
        real = np.abs(e.imag) < 1e-300
        # factor chosen positive on the interval: (t - e) for e <= y, (e - t) for e >= x
        above = real & (e.real >= (y + xs) / 2)
        sgn = np.where(above, -1.0, 1.0)
        X.append(np.sqrt((sgn * (xs - e)).astype(complex)))
        Y.append(np.sqrt((sgn * (y - e)).astype(complex)))
    X1, X2, X3 = X
    Y1, Y2, Y3 = Y
    dx = xs - y
    U12 = (X1 * X2 * Y3 + Y1 * Y2 * X3) / dx
    U13 = (X1 * X3 * Y2 + Y1 * Y3 * X2) / dx
    U14 = (X1 * Y2 * Y3 + Y1 * X2 * X3) / dx
    with np.errstate(invalid="ignore"):  # masked-out elements (same == True) only
        val = 2.0 * elliprf(U12**2, U13**2, U14**2)
    return np.where(same, 0.0, val.real)


def _deeper(psi, v, p, sweep):
    """True where the trial ray of angle psi is at u > 1/p after sweeping `sweep`."""
    uv, up = 1.0 / v, 1.0 / p
    b = v * np.sin(psi) / np.sqrt(1.0 - uv)
    c = 1.0 / b**2
    roots = cubic_roots(c)
    real = np.abs(roots.imag) < 1e-12 * np.maximum(1.0, np.abs(roots.real))
    rr = roots.real
    inward = np.cos(psi) > 0
    # periapsis: smallest real root above uv reached moving inward (must be < 2/3 branch)
    peri = np.full(uv.shape, np.inf)
    apo = np.full(uv.shape, -np.inf)
    for i in range(3):
        ok = real[..., i]
        ri = rr[..., i]
        peri = np.where(ok & (ri >= uv * (1 - 1e-9)) & (ri < peri), ri, peri)
        apo = np.where(ok & (ri <= uv * (1 + 1e-9)) & (ri > apo), ri, apo)
    has_peri = inward & np.isfinite(peri) & (peri <= 2.0 / 3.0 + 1e-12)
    has_apo = ~inward & np.isfinite(apo) & (apo >= 2.0 / 3.0 - 1e-12)
    peri = np.maximum(peri, uv)  # a tangent start (psi = pi/2) is its own turning point
    apo = np.minimum(apo, uv)
    horizon_or_far = np.where(inward, 1.0, 0.0)
    u_tp = np.where(has_peri, peri, np.where(has_apo, apo, horizon_or_far))
    u_tp = np.where(has_peri | has_apo, u_tp, horizon_or_far)
    lo1 = np.minimum(uv, u_tp)
    hi1 = np.maximum(uv, u_tp)
    leg1 = sweep_between(lo1, hi1, roots)  # sweep of the first leg (to turning point / horizon / infinity)
    # reach u_p on leg 1?
    on1 = (up >= lo1) & (up <= hi1)
    s_to_p1 = sweep_between(np.minimum(uv, up).clip(lo1, hi1), np.maximum(uv, up).clip(lo1, hi1), roots)
    turning = has_peri | has_apo
    # Without a turning point the first leg continues beyond the horizon (inward) or infinity.
    # Case A: sweep within the first leg
    in_leg1 = sweep <= leg1
    # moving inward: u increases along leg 1
    a_in = np.where(on1, s_to_p1 < sweep, up <= uv)
    a_out = np.where(on1, s_to_p1 > sweep, up < uv)
    caseA = np.where(inward, a_in, a_out)
    # Case B: past the first leg
    rem = sweep - leg1
    # second leg from u_tp back: for periapsis u decreases from peri, for apoapsis increases
    s2 = sweep_between(np.minimum(u_tp, up), np.maximum(u_tp, up), roots)
    b_peri = (up < u_tp) & (s2 > rem)
    b_apo = (up > u_tp) & (s2 < rem) | (up <= u_tp)
    caseB = np.where(turning, np.where(inward, b_peri, b_apo), inward)  # fell in: deeper; escaped: not
    res = np.where(in_leg1, caseA, caseB)
    return res


def reference_psi(v, p, theta, order=1, iters=56):
    """psi (radians) of the ray of the given order, by bisection on the closed form."""
    v, p, theta = np.broadcast_arrays(np.asarray(v, float), np.asarray(p, float),
                                      np.asarray(theta, float))
    sweep = theta if order == 1 else 2 * np.pi - theta
    lo = np.zeros(v.shape)
    hi = np.full(v.shape, np.pi)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        deep = _deeper(mid, v, p, sweep)
        lo = np.where(deep, mid, lo)
        hi = np.where(deep, hi, mid)
    psi = 0.5 * (lo + hi)
    # v = p = 1.5: the circular photon orbit (psi = pi/2 for every sweep); the bisection's
    # comparison is degenerate there (the double root of P), so use the exact value.
    psi = np.where((v == 1.5) & (p == 1.5), np.pi / 2, psi)
    radial = sweep <= 0
    psi = np.where(radial, np.where(p < v, 0.0, np.where(p > v, np.pi, np.pi / 2)), psi)
    return psi
