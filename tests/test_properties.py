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
    # found by hypothesis when monotonicity in theta was asserted (as the issue proposed): a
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
