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
    kk = k.reshape((3,) + (1,) * c.ndim)
    trig = 1.0 / 3.0 + (2.0 / 3.0) * np.cos(a[None] - 2.0 * np.pi * kk / 3.0)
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
    # sweep of the first leg (to the turning point, the horizon or infinity)
    leg1 = sweep_between(lo1, hi1, roots)
    # reach u_p on leg 1?
    on1 = (up >= lo1) & (up <= hi1)
    s_to_p1 = sweep_between(np.minimum(uv, up).clip(lo1, hi1),
                            np.maximum(uv, up).clip(lo1, hi1), roots)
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
    # fell in: deeper; escaped: not
    caseB = np.where(turning, np.where(inward, b_peri, b_apo), inward)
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


def sphere_on_axis_image(v, p, radius, size, focal_px, ambient, step=2e-4, orders=2):
    """Per-pixel reference image (grey levels 0-255, float) of a white sphere of `radius`
    centred at radius p exactly behind the hole, seen by a static viewer at radius v looking
    at the hole (pinhole camera of `focal_px`, pixel centres at +0.5), lit by a point light at
    the viewer with the renderer's rule (ambient + (1 - ambient) max(n . l, 0), l the
    straight line from the surface to the light). By symmetry the image depends on psi alone:
    backward rays over a grid of psi are integrated by their own RK4 on the Binet equation
    (step `step` rad of swept angle) until they first come within `radius` of the centre
    (refined by bisection on the step); the swept angle at the hit gives the image order.

    **Returns:** (image, order): order 0 where the ray misses (or falls in), 1, 2, or 3 for
    rays that hit after sweeping more than 2 pi (an image the renderer does not draw)."""
    w, h = size
    xs, ys = np.meshgrid(np.arange(w) + 0.5 - w / 2, np.arange(h) + 0.5 - h / 2)
    psi_px = np.arctan(np.hypot(xs, ys) / focal_px)
    grid = np.linspace(psi_px.min(), psi_px.max(), 6000)
    with np.errstate(over="ignore", invalid="ignore"):   # captured rays run off (dropped)
        shade, order = _trace_sphere(v, p, radius, grid, ambient, step, orders)
    k = np.clip(np.searchsorted(grid, psi_px), 1, len(grid) - 1)
    near = np.where(psi_px - grid[k - 1] < grid[k] - psi_px, k - 1, k)
    # pixels whose psi lies between grid rays of different outcome take the nearer one
    return shade[near], order[near]


def binet_rk4_step(u, w, h):
    """One classical RK4 step of the Binet equation u'' = -u + 3/2 u^2 (u = 1/r, a = 1), in
    numpy: the tests' and benchmarks' own integrator, sharing nothing with bhlut's."""
    def f(x):
        return -x + 1.5 * x * x

    k1u, k1w = w, f(u)
    k2u, k2w = w + 0.5 * h * k1w, f(u + 0.5 * h * k1u)
    k3u, k3w = w + 0.5 * h * k2w, f(u + 0.5 * h * k2u)
    k4u, k4w = w + h * k3w, f(u + h * k3u)
    return (u + h / 6 * (k1u + 2 * k2u + 2 * k3u + k4u),
            w + h / 6 * (k1w + 2 * k2w + 2 * k3w + k4w))


def _trace_sphere(v, p, radius, psi, ambient, step, orders):
    f = np.sqrt(1.0 - 1.0 / v)
    b = v * np.sin(psi) / f
    u = np.full(psi.shape, 1.0 / v)
    w = np.sqrt(np.maximum(1.0 / b ** 2 - u ** 2 + u ** 3, 0.0)) * np.where(psi < np.pi / 2,
                                                                             1.0, -1.0)
    centre = np.array([0.0, p])
    alive = np.ones(psi.shape, bool)
    hit_phi = np.full(psi.shape, np.nan)
    hit_pos = np.full(psi.shape + (2,), np.nan)
    prev = np.stack([np.zeros_like(psi), np.full(psi.shape, -v)], -1)
    n = int(np.ceil((orders + 1) * np.pi / step))
    for i in range(1, n + 1):
        u, w = binet_rk4_step(u, w, step)
        alive &= (u > 0) & (u < 1)
        phi = i * step
        r = 1.0 / np.where(alive, u, 1.0)
        pos = np.stack([r * np.sin(phi), -r * np.cos(phi)], -1)
        inside = alive & np.isnan(hit_phi) & (np.linalg.norm(pos - centre, axis=-1) < radius)
        if inside.any():
            a, c = prev[inside], pos[inside]
            lo, hi = np.zeros(len(a)), np.ones(len(a))
            for _ in range(40):   # the step is short: the ray is straight on it
                m = 0.5 * (lo + hi)
                q = a + m[:, None] * (c - a)
                ins = np.linalg.norm(q - centre, axis=-1) < radius
                hi, lo = np.where(ins, m, hi), np.where(ins, lo, m)
            hit_pos[inside] = a + hi[:, None] * (c - a)
            hit_phi[inside] = phi
        prev = pos
    hit = ~np.isnan(hit_phi)
    nrm = (hit_pos - centre) / radius
    light = np.array([0.0, -v])
    ldir = light - hit_pos
    ldir /= np.linalg.norm(ldir, axis=-1, keepdims=True)
    lam = np.maximum(np.einsum("ij,ij->i", nrm, ldir), 0.0)
    shade = np.where(hit, 255.0 * np.clip(ambient + (1 - ambient) * lam, 0, 1), 0.0)
    order = np.where(hit, np.minimum(np.floor(hit_phi / np.pi) + 1, 3), 0).astype(int)
    return shade, order
