"""Property tests (hypothesis) of the solver and the lookup over the whole domain and its edges:
finite, converged outputs; the v = p symmetry psi + gamma = pi; the two orders meeting at
theta = pi; primary psi continuous in theta (not monotone: a counterexample next to the horizon,
checked against the closed form, is kept below). Each example is a batch of 16 points
(one compiled shape), so a few hundred examples cover thousands of rays."""

import numpy as np
from hypothesis import given, settings, strategies as st

from bhlut import solve

N = 16
PROPS = settings(max_examples=60, deadline=None, database=None)


def radius():
    # the domain's edges (next to the horizon, the photon sphere, the far end) and its inside,
    # log-uniform
    edge = st.sampled_from([1.0 + 1e-6, 1.0001, 1.001, 1.01, 1.5 - 1e-4, 1.5, 1.5 + 1e-4, 3.0,
                            999.0, 1000.0])
    inside = st.floats(0.0, np.log(999.0)).map(lambda x: 1.0 + float(np.exp(x)) * (1 - 1e-9))
    return st.one_of(edge, inside)


def angle():
    edge = st.sampled_from([0.0, 1e-6, 1e-3, np.pi / 2, np.pi - 1e-3, np.pi - 1e-6, np.pi])
    return st.one_of(edge, st.floats(0.0, np.pi))


batch = st.lists(st.tuples(radius(), radius(), angle()), min_size=N, max_size=N)


def _arrays(points):
    return (np.array(c, np.float64) for c in zip(*points))


@PROPS
@given(points=batch, order=st.sampled_from([1, 2]), dtype=st.sampled_from(["float32",
                                                                            "float64"]))
def test_outputs_are_finite_and_converged(points, order, dtype):
    v, p, t = _arrays(points)
    s = solve(v, p, t, order, dtype=dtype)
    for name in ("psi", "gamma", "d", "e"):
        x = np.asarray(getattr(s, name))
        assert np.isfinite(x).all(), (name, [pt for pt, ok in zip(points, np.isfinite(x))
                                             if not ok][:3])
    assert np.asarray(s.converged).all()
    psi = np.asarray(s.psi)
    assert np.all((psi >= 0) & (psi <= np.pi + 1e-6))


@PROPS
@given(r=st.lists(radius(), min_size=N, max_size=N), t=st.lists(angle(), min_size=N,
                                                                 max_size=N),
       order=st.sampled_from([1, 2]))
def test_equal_radii_symmetry(r, t, order):
    # v = p: the ray is symmetric about its turning point, so psi + gamma = pi (float64, 128
    # steps: the solver's floor is 4e-7 deg, 1e-8 rad allows for it)
    r, t = np.array(r), np.array(t)
    keep = t > 1e-3      # (theta -> 0 at v = p: the vertex is the viewer, psi is undefined)
    s = solve(r, r, np.where(keep, t, 0.5), order, dtype="float64", steps=128)
    total = np.asarray(s.psi) + np.asarray(s.gamma)
    np.testing.assert_allclose(total[keep], np.pi, atol=1e-7)


@PROPS
@given(points=st.lists(st.tuples(radius(), radius()), min_size=N, max_size=N))
def test_orders_meet_at_theta_pi(points):
    # behind the hole the two orders sweep the same angle pi, on either side: the same psi
    v, p = (np.array(c) for c in zip(*points))
    one = solve(v, p, np.pi, 1, dtype="float64", steps=128)
    two = solve(v, p, np.pi, 2, dtype="float64", steps=128)
    np.testing.assert_allclose(np.asarray(one.psi), np.asarray(two.psi), atol=1e-7)
    np.testing.assert_allclose(np.asarray(one.d), np.asarray(two.d), rtol=1e-7, atol=1e-7)


@PROPS
@given(v=radius(), p=radius())
def test_primary_psi_is_continuous_in_theta(v, p):
    # a step of pi / 63 in theta moves psi by less than the largest jump a continuous psi
    # could make there: the flat-space bound |d psi / d theta| <= max(p / |v - p|, 1) times a
    # lensing factor of 8
    theta = np.linspace(0.0, np.pi, 4 * N)
    psi = np.asarray(solve(np.full_like(theta, v), np.full_like(theta, p), theta, 1,
                           dtype="float64", steps=128).psi)
    slope = max(p / max(abs(v - p), 1e-12), 1.0)
    assert np.all(np.abs(np.diff(psi)) <= 8.0 * slope * np.diff(theta) + 1e-9)


def test_primary_psi_is_not_monotone_next_to_the_horizon():
    # found by hypothesis when monotonicity in theta was asserted: a
    # viewer at v = 1.000001 sees a vertex at p = 1.0001 at psi = pi on the radial line, nearer
    # the outward direction's far side first (psi falls to 3.061 at theta = 0.01) and then back
    # towards pi (3.1389 at theta -> pi). Physical, not a solver fault: the independent closed
    # form (tests/reference.py, Carlson R_F) has the same dip; the solver agrees with it to
    # 1e-9 rad at every point
    from reference import reference_psi

    v, p = 1.000001, 1.0001
    theta = np.array([1e-4, 1e-3, 0.01, np.pi / 63, 0.2, 1.0, 2.0, np.pi - 1e-3])
    ref = np.array([float(np.squeeze(reference_psi(v, p, t))) for t in theta])
    got = np.asarray(solve(np.full(8, v), np.full(8, p), theta, 1, dtype="float64",
                           steps=128).psi)
    np.testing.assert_allclose(got, ref, atol=1e-9)
    assert np.any(np.diff(ref) < -1e-3) and np.any(np.diff(ref) > 1e-3)


def test_tiny_sweeps_converge():
    # regression (found by test_outputs_are_finite_and_converged): theta = 1.26e-233 next to the
    # horizon did not converge (cot(psi)^2 overflowed); below sqrt(tiny) the ray is the radial
    # one, psi within the sweep times p / |v - p| of it
    for dtype, t in (("float64", 1.26e-233), ("float64", 1e-160), ("float32", 1e-30)):
        s = solve(np.array([1.0001, 10.0, 10.0]), np.array([1.000001, 20.0, 5.0]), t, 1,
                  dtype=dtype)
        assert np.asarray(s.converged).all(), (dtype, t)
        np.testing.assert_allclose(np.asarray(s.psi, np.float64), [0.0, np.pi, 0.0], atol=1e-12)


# float32 against float64 on the same (float64) inputs, over the hard regions: the
# 1e-4 deg everywhere. Each strategy draws a batch next to one edge of the domain.
def _near(lo_exp, hi_exp):
    return st.floats(lo_exp, hi_exp).map(lambda e: float(10.0 ** e))


def _clip(r):
    return float(np.clip(r, 1.0 + 1e-9, 1000.0))


near_viewer = st.tuples(radius(), _near(-7, -2), st.sampled_from([-1.0, 1.0]),
                        _near(-7, -2)).map(lambda a: (a[0], _clip(a[0] * (1 + a[2] * a[1])),
                                                      a[3]))
theta_edge = st.tuples(radius(), radius(), _near(-12, -3), st.booleans()).map(
    lambda a: (a[0], a[1], np.pi - a[2] if a[3] else a[2]))
horizon = st.tuples(_near(-6, -1), _near(-6, -1), angle()).map(
    lambda a: (1.0 + a[0], 1.0 + a[1], a[2]))
far = st.tuples(_near(-4, 1), radius(), angle(), st.booleans()).map(
    lambda a: ((1000.0 - a[0], a[1]) if a[3] else (a[1], 1000.0 - a[0])) + (a[2],))
hard = st.one_of(near_viewer, theta_edge, horizon, far, st.tuples(radius(), radius(), angle()))


@settings(max_examples=80, deadline=None, database=None)
@given(points=st.lists(hard, min_size=N, max_size=N), order=st.sampled_from([1, 2]))
def test_float32_within_1e4_deg_of_float64(points, order):
    # 1e-4 deg: the README's float32 promise; measured max over 3.25M stress points 7.8e-5
    # deg (benchmarks/results/stress.md)
    v, p, t = _arrays(points)
    s32 = solve(v, p, t, order)
    s64 = solve(v, p, t, order, dtype="float64")
    assert np.asarray(s32.converged).all() and np.asarray(s64.converged).all()
    err = np.degrees(np.abs(np.asarray(s32.psi, np.float64) - np.asarray(s64.psi)))
    assert err.max() < 1e-4, points[int(np.argmax(err))]
    for name in ("gamma", "d", "e"):
        assert np.isfinite(np.asarray(getattr(s32, name))).all(), name


def test_float32_regressions():
    # failing examples found by the stress sweeps, kept: (v, p, theta, order, what went wrong)
    cases = [
        (10.0, 9.9999, 1e-3, 1),        # v - p formed after rounding: psi 8e-4 deg off
        (10.0, 10.0001, 1e-3, 1),
        (10.0, 9.99999, 1e-5, 1),       # the same, 0.28 deg off
        (1.001, 1.0010001, 1e-4, 1),    # and v - 1: 1.8 deg off
        (1000.0, 999.99, 1e-5, 1),      # 0.028 deg off
        (1.0 + 1.21e-6, 45.59, 0.2706, 2),  # Newton stopped on a psi step of rtol * pi: 5e-4
        (1.0 + 1.3e-6, 119.2, 1.31, 1),     # d = inf: log1p(-1 + 1e-8) in float32
        (1.0 + 1.3e-6, 119.2, 1.31, 2),
        (1.0 + 1e-9, 5.0, 1.0, 1),          # v rounds to 1 in float32: was not converged
    ]
    for v, p, t, order in cases:
        s32, s64 = solve(v, p, t, order), solve(v, p, t, order, dtype="float64")
        assert bool(s32.converged) and bool(s64.converged), (v, p, t, order)
        assert np.isfinite(float(s32.d)) and np.isfinite(float(s32.e))
        err = np.degrees(abs(float(s32.psi) - float(s64.psi)))
        assert err < 1e-4, (v, p, t, order, err)
    # the radial ray's frequency ratio is the closed form's (the stand-in problem that radial
    # elements are given had leaked into e = 1)
    v, p = np.array([10.0, 10.0, 2.0]), np.array([5.0, 20.0, 1.5])
    for dtype in ("float32", "float64"):
        e = np.asarray(solve(v, p, 0.0, 1, dtype=dtype).e, np.float64)
        np.testing.assert_allclose(e, np.sqrt((p - 1) * v / ((v - 1) * p)), rtol=1e-6)
    # outward radial at theta -> 0: float32's pi rounds up, and past pi tan(psi) changed the
    # ray's direction (gamma came out 0 instead of pi)
    s = solve(np.full(4, 1.4), np.full(4, 900.0), 7e-12, 1)
    np.testing.assert_allclose(np.asarray(s.gamma, np.float64), np.pi, atol=1e-6)
    # order 1 at theta = pi (the vertex behind the hole): float32's pi rounds up, sin(theta)
    # came out negative and put the flat-space start on the wrong side, from where a long
    # step looked small in psi (178 deg off with 16 steps; 64 steps hid it behind the coarse
    # solves). Same steps in both precisions, so the truncation error cancels.
    v, p = np.full(4, 100.0), np.array([10.0, 1.5, 2.0, 1.01])
    for steps in (16, 64):
        s32 = solve(v, p, np.pi, 1, steps=steps)
        s64 = solve(v, p, np.pi, 1, steps=steps, dtype="float64")
        err = np.degrees(np.abs(np.asarray(s32.psi, np.float64) - np.asarray(s64.psi)))
        assert bool(np.all(s32.converged)) and err.max() < 1e-4, (steps, err)


# Table.sample (the renderer's lookup) over the domain and its edges: finite everywhere, and
# continuous: a step of 1e-6 in theta or relative in p moves psi by less than 1e-4 rad (a
# visible crack) beyond what the flat-space slope allows.
@settings(max_examples=40, deadline=None, database=None)
@given(points=st.lists(st.tuples(radius(), radius(), angle()), min_size=N, max_size=N),
       order=st.sampled_from([1, 2]))
def test_table_sample_is_finite_and_continuous(small_table, points, order):
    v, p, t = _arrays(points)
    psi, gamma, d, e = (np.asarray(a, np.float64) for a in small_table.sample(v, p, t, order))
    for name, a in zip(("psi", "gamma", "d", "e"), (psi, gamma, d, e)):
        assert np.isfinite(a).all(), (name, points[int(np.argmin(np.isfinite(a)))])
    h = 1e-6
    slope = np.maximum(p / np.maximum(np.abs(v - p), 1e-6), 1.0)
    t2 = np.clip(t + h, 0.0, np.pi)
    psi_t = np.asarray(small_table.sample(v, p, t2, order)[0], np.float64)
    assert np.all(np.abs(psi_t - psi) <= 8 * slope * np.abs(t2 - t) + 1e-4)
    p2 = np.clip(p * (1 + h), 1.0 + 1e-6, 1000.0)
    psi_p = np.asarray(small_table.sample(v, p2, t, order)[0], np.float64)
    assert np.all(np.abs(psi_p - psi) <= 8 * slope * np.abs(p2 - p) / p + 1e-4)
