"""The boundary-value solver against things that are not the solver."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import bhlut
from helpers import domain_points, max_abs_deg
from reference import reference_psi

# 5,000 log-uniform + 5,000 uniform + 567 edge points: >= 10,000 over the whole domain.
V, P, T = domain_points(5000, 5000, seed=7)


@pytest.fixture(scope="module", params=[1, 2])
def ref(request):
    order = request.param
    return order, reference_psi(V, P, T, order)


def test_float64_matches_closed_form(ref):
    # 256 RK4 steps in float64: the benchmark measures ~1e-9 deg (order 1) and ~3e-8 deg
    # (order 2) at 512 steps; 1e-6 deg leaves room for the 16x larger h^4 error at 256.
    order, psi_ref = ref
    sol = bhlut.solve(V, P, T, order, steps=256, dtype="float64")
    assert bool(np.all(sol.converged))
    assert max_abs_deg(sol.psi, psi_ref) < 1e-6


def test_default_float32_matches_closed_form(ref):
    # The default (float32, 64 steps) must stay within 1e-4 deg everywhere, of
    # the float64 inputs given: the solver forms v - 1, p - 1 and v - p before rounding
    # (`bvp_problem.Inputs`; rounding v = 1.0005 to float32 alone moves psi by ~1e-3 deg).
    order, psi_ref = ref
    sol = bhlut.solve(V, P, T, order)
    assert sol.psi.dtype == np.float32
    assert bool(np.all(sol.converged))
    assert max_abs_deg(sol.psi, psi_ref) < 1e-4
    for x in sol:
        assert bool(np.all(np.isfinite(np.asarray(x, float))))
    assert float(np.min(sol.psi)) >= 0 and float(np.max(sol.psi)) <= np.float32(np.pi)
    assert float(np.min(sol.gamma)) >= 0 and float(np.max(sol.gamma)) <= np.float32(np.pi)


@pytest.mark.parametrize("order", [1, 2])
def test_time_move_is_the_derivative_of_the_depth(order):
    # The chord path moves d along its last step by the eikonal's closed form
    # (`bvp_chord._time_move`: dd/du_end = -sign(u') b^2 / (1 + b |u'|)) instead of the coarse rays'
    # forward-mode derivative of the time. Against forward mode through the float64 rays of
    # 256 steps and the time rule (an independent route: the integrator's own derivative), at
    # the roots of 4,000 rays (log-uniform and uniform radii), vertices that are no turning
    # point (|u'| > 1e-3: d has a kink where u' = 0). Tolerance: 1e-4 relative at the 99th
    # percentile, 1e-5 at the median (measured 1e-5 and 1e-6 at most: the derivative of the
    # 256-step rays' own error); a wrong sign or a missing factor is off by order 1.
    import jax
    import jax.numpy as jnp
    from bhlut import bvp, bvp_chord, bvp_problem

    rng = np.random.default_rng(5)
    log_r = 1 + np.exp(rng.uniform(np.log(1e-3), np.log(999.0), (2, 2000)))
    v, p = np.concatenate([log_r, rng.uniform(1.001, 1000.0, (2, 2000))], axis=1)
    t = rng.uniform(0, np.pi, 4000)
    ref = bhlut.solve(v, p, t, order, dtype="float64")
    x = bvp_problem._inputs(v, p, t, np.float64)
    pr = bvp_problem._problem(x, order, bvp.R_MAX)
    q = jnp.asarray(1 / np.tan(np.asarray(ref.psi)))

    def depth(q):
        f, w, t_b = bvp_chord._traced(pr, q, 256)
        return bvp_problem._values(x, pr, q, w, t_b, jnp.ones_like(q, bool)).d, (f, w)

    (_d, (f, w)), (dd_dq, (df_dq, _dw)) = jax.jvp(depth, (q,), (jnp.ones_like(q),))
    # _time_move gives d's change for the end's move -f u_p; per unit of q that is f = -df/dq
    closed = bvp_chord._time_move(pr, q, -df_dq, w)
    rel = np.abs(np.asarray(closed - dd_dq)) / np.abs(np.asarray(dd_dq))
    keep = (np.abs(np.asarray(w)) > 1e-3) & ~np.asarray(pr.radial)
    assert keep.sum() > 3500
    assert np.percentile(rel[keep], 99) < 1e-4 and np.median(rel[keep]) < 1e-5, (
        np.percentile(rel[keep], [50, 99]))


@pytest.mark.parametrize("order", [1, 2])
def test_float32_gamma_and_depth_as_good_as_the_newton_solver(order):
    # Batches of 1,024 and more take the chord iteration (`bvp_chord._chord_pass`: full rays
    # stepped with the coarse rays' derivative, the values' ray checking the step); smaller
    # ones the safeguarded Newton solver alone. Both in float32 against the float64 solver on
    # 20,000 log-uniform rays (the hard half: viewers next to the horizon, where the coarse
    # derivative is up to 25 % off and gamma moves 1e4 deg per unit of cot psi). The chord
    # path's worst gamma and d may not exceed the Newton solver's by more than 25 % plus one
    # float32 unit (both are limited by the float32 rays' rounding there; without its values'
    # check the chord path was 0.17 deg off in gamma against 5e-3).
    from bhlut import bvp, bvp_problem, bvp_start

    rng = np.random.default_rng(21)
    v, p = 1 + np.exp(rng.uniform(np.log(1e-3), np.log(999.0), (2, 20_000)))
    t = rng.uniform(0, np.pi, 20_000)
    ref = bhlut.solve(v, p, t, order, dtype="float64")
    chord = bhlut.solve(v, p, t, order)
    x = bvp_problem._inputs(v, p, t, np.float32)
    newton = bvp._solve(x, order=order, steps=64, newton_steps=40,
                        coarse_steps=bvp_start._coarse(64, order))[0]
    assert bool(np.all(chord.converged)) and bool(np.all(newton.converged))

    def worst(sol):
        d_rel = np.abs(np.asarray(sol.d, float) - np.asarray(ref.d)) / np.asarray(ref.d)
        return max_abs_deg(sol.gamma, ref.gamma), float(np.max(d_rel))

    (g_c, d_c), (g_n, d_n) = worst(chord), worst(newton)
    ulp = float(np.finfo(np.float32).eps)
    assert g_c <= 1.25 * g_n + np.degrees(ulp * np.pi), (g_c, g_n)
    assert d_c <= 1.25 * d_n + ulp, (d_c, d_n)
    assert max_abs_deg(chord.psi, ref.psi) < 1e-4


def _sigma_rhs(_s, y):
    # An independent parameterisation and integrator: static-frame angle alpha between the
    # integration direction and the outward radial, d(proper length) = r sqrt(1 - 1/r) dsigma.
    r, phi, alpha, t = y
    return [(r - 1) * np.cos(alpha), np.sqrt(1 - 1 / r) * np.sin(alpha),
            -np.sin(alpha) * (1 - 1.5 / r), r]


def _integrate_dop853(v, psi, sweep):
    ev = lambda s, y: y[1] - sweep  # noqa: E731
    ev.terminal = True
    sol = solve_ivp(_sigma_rhs, (0, 200), [v, 0.0, np.pi - psi, 0.0], method="DOP853",
                    rtol=1e-12, atol=1e-12, events=ev)
    r, _, alpha, t = sol.y_events[0][0]
    return r, np.pi - alpha, t


@pytest.mark.parametrize("order", [1, 2])
def test_gamma_and_depth_against_dop853(order):
    # gamma and d of the solver against scipy's DOP853 on a different parameterisation,
    # started from the closed-form psi; tolerances: 1e-7 rad and 1e-6 relative (the solver's
    # own float64 figures at 256 steps are ~1e-9 rad and ~1e-8).
    rng = np.random.default_rng(3)
    v = np.exp(rng.uniform(np.log(1.01), np.log(1000), 40))
    p = np.exp(rng.uniform(np.log(1.01), np.log(1000), 40))
    t = rng.uniform(0.05, np.pi - 0.05, 40)
    psi = reference_psi(v, p, t, order)
    sol = bhlut.solve(v, p, t, order, steps=256, dtype="float64")
    sweep = t if order == 1 else 2 * np.pi - t
    for i in range(len(v)):
        r_end, gamma, d = _integrate_dop853(v[i], psi[i], sweep[i])
        assert abs(r_end - p[i]) < 1e-6 * p[i]
        assert abs(float(sol.gamma[i]) - gamma) < 1e-7
        assert abs(float(sol.d[i]) - d) < 1e-6 * d


def test_depth_at_64_steps_across_a_turning_point_against_dop853():
    # The default 64-step rays' d against DOP853 (another parameterisation, started from the
    # closed-form psi) on primary rays with a periapsis between two nearby radii (p within
    # 0.74-1.35 v, theta 0.5 to pi): the time's bounded part has a kink there. Its rule
    # (`geodesic.shoot_with_time`: trapezoid with end terms, the kink corrected) was measured
    # at most 2.1e-6 of d on 100,000 solved order-1 rays (1.1e-6 on these); 5e-6 leaves room.
    # The time carried as an RK4 leaf, the rule before, was 2.0e-5 off here (33 of 40 above
    # 1e-6).
    rng = np.random.default_rng(5)
    v = np.exp(rng.uniform(np.log(1.6), np.log(1000), 40))
    p = np.clip(v * np.exp(rng.uniform(-0.3, 0.3, 40)), 1.6, 1000)
    t = rng.uniform(0.5, np.pi - 0.05, 40)
    psi = reference_psi(v, p, t, 1)
    sol = bhlut.solve(v, p, t, 1, steps=64, dtype="float64")
    worst = 0.0
    for i in range(len(v)):
        _r_end, _gamma, d = _integrate_dop853(v[i], psi[i], t[i])
        worst = max(worst, abs(float(sol.d[i]) - d) / d)
    assert worst < 5e-6, worst


def test_flat_space_limit():
    # Far from the hole the apparent direction is the straight line's plus a deflection of at
    # most the total weak-field angle 2/b (b: the straight line's distance from the hole);
    # d exceeds the Euclidean distance by a Shapiro delay.
    rng = np.random.default_rng(4)
    v, p = rng.uniform(600, 1000, (2, 2000))
    t = rng.uniform(0, 0.3, 2000)
    sol = bhlut.solve(v, p, t, 1, dtype="float64", steps=128)
    vx, vy = v, 0.0 * v
    px, py = p * np.cos(t), p * np.sin(t)
    psi_flat = np.arctan2(p * np.sin(t), v - p * np.cos(t))
    dist = np.hypot(px - vx, py - vy)
    b_flat = np.abs(vx * py - vy * px) / np.maximum(dist, 1e-12)
    b_flat = np.where(np.cos(t) * p < v, np.minimum(b_flat, np.minimum(v, p)), np.minimum(v, p))
    dev = np.asarray(sol.psi) - psi_flat
    far = b_flat > 100
    assert np.all(np.abs(dev[far]) > 0)  # the hole does bend them
    assert np.all(np.abs(dev[far]) <= 2.0 / b_flat[far])
    shapiro = np.asarray(sol.d) - dist
    assert np.all(shapiro > 0)
    assert np.all(shapiro < 2 + np.log(4 * v * p))
    np.testing.assert_allclose(np.asarray(sol.e), np.sqrt((1 - 1 / p) / (1 - 1 / v)), rtol=1e-12)


@pytest.mark.parametrize("order", [1, 2])
def test_symmetry_equal_radii(order):
    # v = p: the ray is symmetric about its turning point, so psi + gamma = pi.
    rng = np.random.default_rng(5)
    r = np.exp(rng.uniform(np.log(1.001), np.log(1000), 3000))
    t = rng.uniform(0, np.pi, 3000)
    sol = bhlut.solve(r, r, t, order, steps=128, dtype="float64")
    np.testing.assert_allclose(np.asarray(sol.psi + sol.gamma), np.pi, atol=1e-9)


def test_orders_agree_behind_the_hole():
    # theta = pi: the two orders are mirror images.
    r1, r2 = np.meshgrid(np.geomspace(1.001, 1000, 30), np.geomspace(1.001, 1000, 30))
    a = bhlut.solve(r1, r2, np.pi, 1, dtype="float64", steps=128)
    b = bhlut.solve(r1, r2, np.pi, 2, dtype="float64", steps=128)
    np.testing.assert_allclose(np.asarray(a.psi), np.asarray(b.psi), atol=1e-12)
    np.testing.assert_allclose(np.asarray(a.d), np.asarray(b.d), rtol=1e-12)


@pytest.mark.parametrize("order", [1, 2])
def test_thin_lens_start_next_to_theta_pi_against_the_closed_form(order):
    # The solver's start for far radii next to theta = pi is the thin-lens ray
    # (`bvp_start._weak_deflection_q`: legs bent by the deflection's first term 2 / b). Its psi
    # lies within the series' next term of the closed form's: 15 pi / (16 b^2) against
    # 2 / b is 1.5 / b of the deflection, which moves b (and psi) by about half that; the
    # tolerance 1.2 / b leaves a factor 1.6 for the linearised legs (measured 0.72-0.82 / b).
    # The flat-space direction is off by the whole ring there (psi = 0 at theta = pi).
    import jax.numpy as jnp

    from bhlut import bvp_problem, bvp_start
    from bhlut.constants import R_MAX

    v, p = np.array([500.0, 800.0, 300.0, 100.0]), np.array([500.0, 900.0, 1000.0, 200.0])
    theta = np.pi - np.array([0.0, 0.01, 0.03, 0.05])
    pr = bvp_problem._problem(bvp_problem._inputs(v, p, theta, jnp.float64), order, R_MAX)
    psi_start = np.arctan2(1.0, np.asarray(bvp_start._start(pr, order, ())))
    _q, b = bvp_start._weak_deflection_q(pr)
    psi = reference_psi(v, p, theta, order)
    assert np.all(np.abs(psi_start / psi - 1) <= 1.2 / np.asarray(b))


def test_rk4_convergence_order():
    # The psi error against the closed form falls as h^4: fitted slope within 3.5..4.5.
    rng = np.random.default_rng(6)
    v = np.exp(rng.uniform(np.log(2), np.log(100), 200))
    p = np.exp(rng.uniform(np.log(2), np.log(100), 200))
    t = rng.uniform(0.5, 2.5, 200)
    psi_ref = reference_psi(v, p, t, 1)
    steps = np.array([8, 16, 32, 64])
    errs = [np.max(np.abs(np.asarray(bhlut.solve(v, p, t, 1, steps=int(n), dtype="float64").psi)
                          - psi_ref)) for n in steps]
    slope = -np.polyfit(np.log(steps), np.log(errs), 1)[0]
    assert 3.5 < slope < 4.5, (slope, errs)


@pytest.mark.parametrize("kw,name", [
    (dict(v=1.0, p=2.0, theta=0.1), "v=1$"),
    (dict(v=2.0, p=0.5, theta=0.1), "p=0.5$"),
    (dict(v=2.0, p=1001.0, theta=0.1), "p=1001"),
    (dict(v=float("nan"), p=2.0, theta=0.1), "v=nan"),
    (dict(v=2.0, p=float("inf"), theta=0.1), "p=inf"),
    (dict(v=2.0, p=2.0, theta=-0.1), "theta=-0.1"),
    (dict(v=2.0, p=2.0, theta=3.2), "theta=3.2"),
])
def test_bad_input_names_the_value(kw, name):
    with pytest.raises(ValueError, match=name.replace("(", r"\(")):
        bhlut.solve(**kw)


def test_bad_order():
    with pytest.raises(ValueError, match="order"):
        bhlut.solve(2.0, 3.0, 0.1, order=3)


def test_no_throw_marks_bad_elements():
    sol = bhlut.solve(np.array([0.5, 2.0]), 3.0, 0.1, throw=False)
    assert list(np.asarray(sol.converged)) == [False, True]


def test_shadow_radius_closed_form_and_secondary_limit():
    # geodesic.shadow_psi (the order-2 texture's base) against known values: 90 deg at the
    # photon sphere v = 1.5, 45 deg at v = 3 (sin = (3 sqrt 3 / 2) sqrt(2/3) / 3 = 1/sqrt 2),
    # the small-angle limit B_CRIT / v far away, 180 deg at the horizon.
    from bhlut import geodesic

    got = np.degrees(np.asarray(geodesic.shadow_psi(np.array([1.5, 3.0, 1e6, 1.0]))))
    np.testing.assert_allclose(got[:2], [90.0, 45.0], atol=1e-12)
    assert abs(got[2] - np.degrees(1.5 * np.sqrt(3) / 1e6)) < 1e-9
    assert abs(got[3] - 180.0) < 1e-12
    # and against the solver: the secondary ray of a far vertex straight behind the viewer
    # sweeps 2 pi round the hole, so its impact parameter is just above the critical one:
    # Bozza's strong-deflection limit (deflection pi, both ends far) gives
    # b / b_c - 1 = exp(-0.4002 - pi) = 2.9 %; psi lies just outside the shadow, by 0 to 4 %.
    v = np.array([1.2, 2.0, 3.0, 10.0, 100.0])
    sol = bhlut.solve(v, np.full(5, 999.0), np.zeros(5), 2, dtype="float64", steps=128)
    psi, psic = np.asarray(sol.psi), np.asarray(geodesic.shadow_psi(v))
    assert np.all(psi > psic) and np.all(psi - psic < 0.04 * psic)


def test_bent_base_holds_the_far_sky_of_a_viewer_at_the_horizon():
    # geodesic.bent_psi (the order-1 texture's base) against the float64 solver: for a viewer
    # at v = 1.02 the far sky (p = 1000, theta 0.05-3.1) crowds into the escape cone, so psi
    # minus the flat-space psi spans 160 deg; minus the bent psi at most 1.84 deg (measured).
    # Asserted: below 1/40 of the flat residual (3 deg here), so a base that missed the escape
    # cone's scaling fails. Far away (v = 1e6) it is the flat psi to 1e-8 rad (its weight 1/v).
    from bhlut import geodesic

    th = np.linspace(0.05, 3.1, 40)
    sol = bhlut.solve(np.full(40, 1.02), np.full(40, 1000.0), th, 1, dtype="float64", steps=128)
    psi = np.asarray(sol.psi)
    flat = np.asarray(geodesic.flat_psi(1.02, 1000.0, th))
    bent = np.asarray(geodesic.bent_psi(1.02, flat))
    assert np.all(np.asarray(sol.converged))
    assert np.max(np.abs(psi - bent)) < np.max(np.abs(psi - flat)) / 40
    x = np.array([0.0, 1.0, 3.0])
    np.testing.assert_allclose(np.asarray(geodesic.bent_psi(1e6, x)), x, atol=1e-8)
