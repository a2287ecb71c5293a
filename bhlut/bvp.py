"""The boundary-value problem (v, p, theta) -> (psi, gamma, d, e) for primary and secondary rays.

Conventions (units a = 1, the Schwarzschild radius; angles in radians):

- `v`: viewer radius, `p`: vertex radius, both in (1, 1000]; `theta`: angle VOP at the hole's
  centre, in [0, pi].
- order 1 (primary) sweeps the angle theta from viewer to vertex; order 2 (secondary) sweeps
  2 pi - theta, round the other side of the hole.
- `psi`: angle at the viewer between the direction to the hole's centre and the direction in
  which the viewer sees the vertex, in [0, pi];
- `gamma`: angle at the vertex between the outward radial direction and the direction in which
  the photon leaves it, in the static frame, in [0, pi];
- `d`: coordinate time the light needs from vertex to viewer (the depth value);
- `e`: frequency ratio nu_observed / nu_emitted for a static emitter and a static viewer,
  sqrt((1 - 1/p) / (1 - 1/v)).

Method: shooting on the Binet equation (see `bhlut.geodesic`) with unknown q = cot(psi).
The end point u(sweep) increases monotonically in q, so the real line brackets the root; an
element-wise safeguarded Newton solver (`bhlut.rootfind.SafeguardedNewton`, an `optimistix`
root finder) takes Newton steps in q and falls back to bisection, starting from the
flat-space direction (order 1) or, order 2, the strong-deflection limit's direction between
radii outside the photon sphere (`_strong_deflection_q`) and its critical angle elsewhere,
and the thin-lens ray's (`_weak_deflection_q`) where the deflection is weak (sweeps next to pi),
first with rays of a few RK4 steps (`_coarse`: cheap, and close), then with the full rays.
Every element is an independent scalar problem, so one forward-mode JVP, or a forward
difference (two plain rays, cheaper here: order 2's coarse solves and the safeguarded solver
use it), gives all derivatives. Float32 batches of 1,024 and more step the full rays with the
coarse rays' derivative (a chord iteration, `_chord_pass`: no forward-mode pass over the full
rays), each step checked after the fact by the ray traced for the values; elements whose
check fails get the safeguarded solver (`_tail`). Float64 batches take three safeguarded
iterations after the coarse solves and finish the rest in a second pass. Float64 table nodes
start from the float32 root (`solve_nodes`).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from . import geodesic, vecmath
from .constants import P_MAX, R_MAX
from .jit import jit
from .rootfind import SafeguardedNewton, unrolled_steps

jax.config.update("jax_enable_x64", True)

SOLVER_VERSION = "2"   # 2: the time from the rays' nodes (`geodesic.shoot_with_time`)


class Solution(NamedTuple):
    """Result of `solve`: arrays of the broadcast input shape."""

    psi: jax.Array
    gamma: jax.Array
    d: jax.Array
    e: jax.Array
    converged: jax.Array


def _check_domain(name, x, lo, hi, lo_open):
    x = np.asarray(x)
    if not np.issubdtype(x.dtype, np.number) or np.iscomplexobj(x):
        raise ValueError(f"{name} must be real numbers, got dtype {x.dtype}")
    if x.size and (x.min() > lo if lo_open else x.min() >= lo) and x.max() <= hi:
        return   # two reductions (a NaN fails both comparisons), no temporaries
    bad = ~np.isfinite(x) | (x > hi) | ((x <= lo) if lo_open else (x < lo))
    if np.any(bad):
        idx = np.argwhere(bad)[0]
        val = float(x[tuple(idx)] if x.ndim else x)
        where = f" at index {tuple(int(i) for i in idx)}" if x.ndim else ""
        interval = f"({lo:g}, {hi:g}]" if lo_open else f"[{lo:g}, {hi:g}]"
        raise ValueError(f"{name} must be in {interval}, got {name}={val:g}{where}")


def validate(v, p, theta, order):
    """Raise `ValueError` naming the first value outside the domain."""
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got order={order!r}")
    _check_domain("v", v, 1.0, R_MAX, True)
    _check_domain("p", p, 1.0, R_MAX, True)
    _check_domain("theta", theta, 0.0, float(np.pi), False)


def solve(v, p, theta, order: int = 1, *, steps: int = 64, dtype="float32",
          newton_steps: int = 40, throw: bool = True) -> Solution:
    """Solve the viewer-vertex boundary-value problem for rays of one order.

    **Arguments:**
    - `v`, `p`, `theta`: viewer radius, vertex radius (in (1, 1000]) and angle VOP in [0, pi],
      broadcast against each other.
    - `order`: 1 (primary: sweep theta) or 2 (secondary: sweep 2 pi - theta).
    - `steps`: RK4 steps per ray.
    - `dtype`: "float32" (default) or "float64".
    - `newton_steps`: most Newton iterations.
    - `throw`: if True, input outside the domain raises `ValueError` naming the value; if
      False (useful under `jit`/`vmap`), no check is made and such elements come back with
      `converged = False`.

    **Returns:** a `Solution` with `psi`, `gamma` (radians), `d`, `e` and `converged`.
    """
    if throw:
        validate(v, p, theta, order)
    elif order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got order={order!r}")
    dt = jnp.dtype(dtype)
    if dt not in (jnp.float32, jnp.float64):
        raise ValueError(f"dtype must be float32 or float64, got dtype={dtype!r}")
    x = _inputs(v, p, theta, dt)
    kw = dict(order=order, steps=int(steps))
    if isinstance(x.v, jax.core.Tracer) or x.v.size < 4 * _SECOND_PASS_SIZES[0]:
        return _solve(x, newton_steps=int(newton_steps),
                      coarse_steps=_coarse(kw["steps"], order), **kw)[0]
    return _solve_two_pass(x, int(newton_steps), kw)


class Inputs(NamedTuple):
    """The solver's inputs, with the three differences on which psi, d and e are
    ill-conditioned formed before rounding to the working precision.

    Next to the viewer psi turns with (v - p) / |VP| and next to the horizon with v - 1: formed
    from float32-rounded v and p these lose up to all their digits (v = 10, p = 9.9999,
    theta = 1e-3 was 8e-4 deg off; v = 1.001, p = 1.0010001, theta = 1e-4 was 1.8 deg off).
    Formed in float64 and then rounded, each keeps its own relative precision, and psi is well
    conditioned in it, so the float32 solver answers for the inputs it was given.
    """

    v: jax.Array
    p: jax.Array
    theta: jax.Array
    vm1: jax.Array  # v - 1
    pm1: jax.Array  # p - 1
    vmp: jax.Array  # v - p


def _inputs(v, p, theta, dt) -> Inputs:
    if any(isinstance(a, jax.core.Tracer) for a in (v, p, theta)):
        return _differences(v, p, theta, dt, dt)
    # formed in float64 in one compiled function (op by op, each operation of a new shape
    # was a compilation of its own: 0.04 s each)
    return _differences_jit(*(jnp.asarray(a, jnp.float64) for a in (v, p, theta)), dt=dt)


def _differences(v, p, theta, hi, dt) -> Inputs:
    v, p, theta = jnp.broadcast_arrays(*(jnp.asarray(a, hi) for a in (v, p, theta)))
    return Inputs(*(a.astype(dt) for a in (v, p, theta, v - 1, p - 1, v - p)))


_differences_jit = jit(partial(_differences, hi=jnp.float64), static_argnames="dt")


# Newton iterations of the first pass over all elements where there is no chord pass
# (`_chord_pass`): rays of fewer than 32 steps (no coarse solves either) and float64 batches,
# after the coarse solves. The few elements that need more are gathered and finished in a
# second, small batch, so the whole batch does not wait for its slowest element. (The chord
# iteration steps with the coarse rays' derivative, which is not within float64's tolerance in
# its few steps: its pass left 50-100 % of float64 batches; 3 safeguarded iterations after the
# coarse solves were 1.5-2.1x faster on 200,000 rays of each of `benchmarks/bvp.py`'s speed
# sets, and 2 or 4 slower than 3.)
_FIRST_PASS = {1: 2, 2: 2}
_FIRST_PASS_COARSE = 3
_SECOND_PASS_SIZES = (256, 4096, 65536)   # the first: batches below 4x it get no second pass


def _coarse(steps, order, nodes=False):
    """(RK4 steps, most Newton iterations) of the coarse solves before the full one: a few
    steps a ray bring the start close, the last stage's rays within about their truncation
    error. The stages are written out unrolled (`rootfind.unrolled_steps`); some counts
    compile to code many times slower, so a change here must be timed
    (`benchmarks/bvp_profile.py`, `benchmarks/bvp.py --speed-only`). Order 1: (4, 2) and
    (steps / 8, 2); order 2: (6, 1), (10, 2), (steps / 4, 2), the schedules that left the
    fewest elements to the tail at the least time on the speed sets. `nodes`: the schedule of
    the float64 table nodes' float32 start (`_node_start`): (4, 4), (steps / 5, 2) and (8, 4),
    (steps / 4, 3)."""
    if steps < 32:
        return ()
    if nodes:
        return (((4, 4), (max(8, steps // 5), 2)) if order == 1 else
                ((8, 4), (max(8, steps // 4), 3)))
    if order == 1:
        return ((4, 2), (max(8, steps // 8), 2))
    return ((6, 1), (10, 2), (max(8, steps // 4), 2))


def _solve_two_pass(x: Inputs, newton_steps, kw):
    shape = x.v.shape
    x = Inputs(*(a.ravel() for a in x))
    coarse = _coarse(kw["steps"], kw["order"])
    if coarse and x.v.dtype == jnp.float32:
        sol, last = _chord_pass(x, **kw)
    else:
        first = _FIRST_PASS_COARSE if coarse else _FIRST_PASS[kw["order"]]
        sol, last = _solve(x, newton_steps=first, coarse_steps=coarse, **kw)
    return Solution(*(a.reshape(shape) for a in _finish(sol, x, last, newton_steps, kw)))


def _finish(sol: Solution, x: Inputs, last, newton_steps, kw) -> Solution:
    """`sol` (donated) with the elements the first pass left finished on the device, in
    blocks (`_blocks`): gathered, solved (`_tail`, from `last`: the first pass's last q) and
    written back (`_scatter`)."""
    bad = np.flatnonzero(~np.asarray(sol.converged))
    for _part, idx in _blocks(bad):
        sol = _scatter(sol, idx, _tail(*_gather(x, last, idx), newton_steps=newton_steps, **kw))
    return sol


def _blocks(bad):
    """(indices, padded block indices) covering the indices `bad` in blocks of a few sizes
    (each new shape costs a compilation, about 1 s), the last one padded: the size that covers
    the rest at the least cost (`_block_size`)."""
    start = 0
    while start < bad.size:
        n = _block_size(bad.size - start)
        part = bad[start:start + n]
        start += n
        yield part, jnp.asarray(_padded(part, n))


def _padded(part, n: int) -> np.ndarray:
    """Indices `part` padded to a block of n with repeats of the first."""
    return np.concatenate([part, np.full(n - part.size, part[0])])


def _put(out, part, sub) -> None:
    """Write the results of a padded block `sub` (a tuple of arrays: a Solution) at indices
    `part` of `out` (the same tuple, of numpy arrays)."""
    for o, b in zip(out, sub):
        o[part] = np.asarray(b)[:part.size]


# A second-pass block's cost, measured (`_tail` after the chord pass, log-uniform, 200,000
# rays, both orders): about 0.9 us an element and 0.9 ms a block, i.e. a block costs as much
# as this many more elements
_BLOCK_OVERHEAD = 1000


def _block_size(left: int) -> int:
    """The second-pass block size that covers `left` elements (in blocks of that size) at the
    least cost: 22,800 left of 200,000 were 5 blocks of 4,096 and 9 of 256, now 6 of 4,096."""
    return min(_SECOND_PASS_SIZES, key=lambda s: -(-left // s) * (s + _BLOCK_OVERHEAD))


@jit
def _gather(x, q, idx):
    return Inputs(*(a[idx] for a in x)), jax.tree_util.tree_map(lambda a: a[idx], q)


# A float64 node starts from the float32 root (`solve_nodes`) and is accepted when the Newton
# step from its value would be below this, relative: q is then that close to the root, psi
# within 1e-10 rad, far below the 64-step rays' own truncation error (4e-6 deg).
_NODE_QTOL = 1e-10
# the relative agreement of the secant derivative with the one the step was taken with
_SECANT_AGREE = 0.1


def solve_nodes(v, p, theta, order: int, *, steps: int = 64, dtype="float32",
                r_max: float = P_MAX) -> Solution:
    """As `solve(throw=False)`, for table nodes: vertex radii up to `r_max` are allowed.

    In float64 the nodes are first solved in float32 (RK4 arithmetic at twice the speed), then
    one float64 Newton step from that root, taken with the float32 derivative, gives the
    float64 root; the ray traced at its end gives the values and checks the step (`_polish`).
    The few nodes that fail the check (0-0.4 % on a 256 MB table's chunks) take up to
    `_POLISH_ROUNDS` more (secant) steps in blocks of one size (one compilation), and any left
    after those the safeguarded solver from their last step."""
    kw = dict(order=order, steps=int(steps), r_max=float(r_max))
    x = _inputs(v, p, theta, jnp.dtype(dtype))
    if x.v.dtype != jnp.float64 or x.v.size < 4 * _SECOND_PASS_SIZES[0]:
        return _solve_two_pass(x, 40, kw)
    shape = x.v.shape
    x = Inputs(*(a.ravel() for a in x))
    q32, df = _node_start(x, **kw)
    sol, q, df = _polish(x, q32.astype(jnp.float64), df.astype(jnp.float64), **kw)
    sol, q, df = Solution(*(np.array(a) for a in sol)), np.array(q), np.array(df)
    x = Inputs(*(np.asarray(a) for a in x))
    block = _POLISH_BLOCK

    def blocks():
        bad = np.flatnonzero(~sol.converged)
        for start in range(0, bad.size, block):
            part = bad[start:start + block]
            yield part, _padded(part, block)

    for _ in range(_POLISH_ROUNDS):
        for part, idx in blocks():
            sub, q_sub, df_sub = _polish(Inputs(*(a[idx] for a in x)), q[idx], df[idx], **kw)
            _put(sol, part, sub)
            q[part] = np.asarray(q_sub)[:part.size]
            df[part] = np.asarray(df_sub)[:part.size]
    for part, idx in blocks():   # the safeguarded solver for what is left, from q
        _put(sol, part, _solve(Inputs(*(a[idx] for a in x)), jnp.asarray(q[idx]),
                               newton_steps=40, rtol=_NODE_RTOL, **kw)[0])
    return Solution(*(jnp.asarray(a).reshape(shape) for a in sol))


# the safeguarded solver's Newton step accepted as converged, relative, for the nodes left
# after the polish steps: its error is then about C 1e-12, C = f'' / 2 f' (at most about 100,
# for grazing secondary rays: measured through the float32 solver's errors at looser
# tolerances).
_NODE_RTOL = 1e-6
# the float64 node steps after the first (`solve_nodes`): at most this many, in blocks of this
# size. Measured on the chunks of 1,048,576 nodes of a 256 MB order-1 table: all but 0-0.4 %
# converged after the first step; the rest, vertices beyond r = 1000 seen almost behind the
# hole (q ~ 9-13, where the residual bends most), after 2-5 steps.
_POLISH_ROUNDS = 6
_POLISH_BLOCK = 16384


def shooting_residual(q, v, p, sweep, steps: int, vm1=None, vmp=None):
    """The shooting residual whose root in q = cot(psi) is the ray: (u(sweep) - u_p) / u_p.

    The ray leaves the viewer at radius v at incidence angle psi and is integrated over the
    swept angle `sweep` (theta for order 1, 2 pi - theta for order 2); zero when it arrives at
    radius p. It increases with q, and is nearly linear in it (u'(0) = u_v sqrt(1 - u_v) q).
    Smooth in all four arguments, so the implicit-function theorem gives the solution's
    derivatives from its partial derivatives (`bhlut.mesh_opt.implicit`). `vm1` = v - 1 and
    `vmp` = v - p, if given, are used instead of forming them (see `Inputs`).
    """
    vm1 = v - 1 if vm1 is None else vm1
    vmp = v - p if vmp is None else vmp
    u0 = 1 / v
    k0 = u0 * jnp.sqrt(vm1 / v)  # u'(0) = k0 cot(psi)
    du, _w = geodesic.shoot(u0, k0 * q, sweep, steps)
    return _end_residual(du, v, p, vmp)


def _end_residual(du, v, p, vmp):
    """The shooting residual of a ray whose end has u - u_v = du (`shooting_residual`)."""
    return (du - vmp / (v * p)) / (1 / p)  # u_p - u_v formed without cancellation


def _log_ratio(vm1, pm1, vmp):
    """ln((v - 1) / (p - 1)) = ln(1 + (v - p) / (p - 1)): log1p where the ratio is near 1 (next
    to the viewer), the plain log of the ratio elsewhere (log1p(-1 + 6e-8) rounds to log(0)
    in float32: found by `benchmarks/stress.py`, v = 1 + 1.3e-6, p = 119)."""
    x = vmp / pm1
    near = jnp.abs(x) < 0.5
    return jnp.where(near, jnp.log1p(jnp.where(near, x, 0.0)), jnp.log(vm1 / pm1))


class _Problem(NamedTuple):
    """A batch's shooting problems as solved: out-of-domain and radial elements replaced by
    harmless stand-ins (`_problem`), with the quantities the solve and the values share."""

    in_domain: jax.Array
    radial: jax.Array
    sweep: jax.Array   # stand-in sweeps
    v: jax.Array       # stand-in radii and differences
    p: jax.Array
    vm1: jax.Array
    pm1: jax.Array
    vmp: jax.Array
    u0: jax.Array
    up: jax.Array
    k0: jax.Array      # u'(0) = k0 cot(psi)


def _problem(x: Inputs, order, r_max) -> _Problem:
    v, p, theta = x.v, x.p, x.theta
    dt = v.dtype
    pi = jnp.asarray(np.pi, dt)
    # v - 1 > 0 rather than v > 1: v = 1 + 1e-9 rounds to 1 in float32, its difference does not
    in_domain = ((x.vm1 > 0) & (v <= R_MAX) & (x.pm1 > 0) & (p <= r_max) & (theta >= 0)
                 & (theta <= pi))
    sweep = theta if order == 1 else 2 * pi - theta
    # Order 1 at theta = 0 is the radial ray (no sweep): solved in closed form (`_values`).
    # Such elements get a harmless stand-in problem so that they cannot disturb the batch. So
    # are sweeps below sqrt(tiny) (1.5e-154 rad in float64, 1.1e-19 in float32): their psi, at
    # most the sweep over (v - p) / p, is below the closed form's rounding, and cot(psi)^2
    # would overflow (found by tests/test_properties.py: theta = 1.3e-233 did not converge).
    radial = sweep <= jnp.sqrt(jnp.finfo(dt).tiny)
    sweep_s = jnp.where(radial, jnp.asarray(0.5, dt), sweep)
    stand_in = ~in_domain | radial
    v_s = jnp.where(in_domain, v, 2.0)
    p_s = jnp.where(stand_in, v_s, p)
    vm1 = jnp.where(in_domain, x.vm1, 1.0)
    pm1 = jnp.where(stand_in, vm1, x.pm1)
    vmp = jnp.where(stand_in, 0.0, x.vmp)
    u0 = 1 / v_s
    # 1 - 1/r is formed as (r - 1)/r, with r - 1 from `Inputs`.
    k0 = u0 * jnp.sqrt(vm1 / v_s)
    return _Problem(in_domain, radial, sweep_s, v_s, p_s, vm1, pm1, vmp, u0, 1 / p_s, k0)


def _rtol(dt, rtol):
    """The Newton step accepted as converged, relative: eps^0.75 unless given. The step just
    taken is then accurate to about its square (quadratic convergence), far below rounding."""
    return float(jnp.finfo(dt).eps) ** 0.75 if rtol is None else rtol


def _residual(pr: _Problem, steps):
    """The shooting residual of the batch's problems as an optimistix function of q."""
    def fn(q, _args):
        return _shot(pr, q, steps)[0]
    return fn


# The coarse solves' derivative by order: a forward difference (two plain rays; True) or the
# forward-mode pass (a ray carrying its tangent too, in two of RK4's complex pairs instead of
# one: about three plain rays). Measured on the speed sets (float32, 200,000 rays, two runs,
# `benchmarks/bvp_profile.py`): order 2's chord pass 317-334 -> 237-256 ns an element, the
# elements left unchanged (0.12-0.14 / 4.0-4.1 %); order 1's (rays of 4 and 12 steps) 197-221
# against 203-213 ns, no gain. The difference's step is sqrt(eps) relative; its error (about
# that, relative) is far below the coarse rays' own (they only start the full solve).
_COARSE_DIFFERENCE = {1: False, 2: True}


# Bozza's (2002) strong-deflection constant for Schwarzschild: the deflection of a ray from
# and to infinity is -ln(b / b_c - 1) + ln(216 (7 - 4 sqrt 3)) - pi
_SDL_B = float(np.log(216 * (7 - 4 * np.sqrt(3))) - np.pi)


def _strong_deflection_q(pr: _Problem):
    """cot(psi) of a secondary ray between radii outside the photon sphere, from the
    strong-deflection limit: the sweep from infinity past the periapsis and back is
    pi - ln(b / b_c - 1) + _SDL_B; what the legs from radius u to infinity leave out is, at
    b = b_c, int_0^u du / ((2/3 - u) sqrt(u + 1/3)) = 2 (atanh(sqrt(u + 1/3)) - atanh(1 /
    sqrt 3)) in closed form. Measured as the order-2 start (20,000 rays of the speed sets
    outside the photon sphere, |q - q_root| / (1 + |q_root|), median / 90th percentile):
    uniform radii 3.9e-2 / 0.79 against 0.18 / 1.6 from the critical direction, log-uniform
    5.9e-3 / 0.15 against 6.6e-2 / 0.47 (after the first coarse stage, (6, 2): 2.3e-2 / 0.45
    and 4.4e-3 / 6.6e-2); the chord pass with the coarse stages as they were then left 263 of
    200,000 uniform elements against 4,286."""
    def leg(u):
        s = jnp.sqrt(jnp.minimum(u + 1 / 3, 1 - 1e-6))
        return jnp.log((1 + s) / (1 - s)) - float(np.log((1 + 3 ** -0.5) / (1 - 3 ** -0.5)))
    deflection = pr.sweep - np.pi + leg(pr.u0) + leg(pr.up)
    b = geodesic.B_CRIT * (1 + jnp.exp(_SDL_B - deflection))
    kb = pr.k0 * b
    return jnp.sqrt(jnp.maximum((1 - kb) * (1 + kb), 0.0)) / kb


def _weak_deflection_q(pr: _Problem):
    """(cot(psi), b) of the thin-lens ray: legs as straight lines from the periapsis, bent by
    the weak-field deflection 2 / b (4 G M / (c^2 b) in units a = 1). With the legs
    linearised (acos(b / r) ~ pi / 2 - b / r) the sweep is pi - b (u_v + u_p) + 2 / b, a
    quadratic in b: b = (sqrt(delta^2 + 8 D) - delta) / (2 D), delta = sweep - pi,
    D = u_v + u_p; at delta = 0 (the vertex right behind the hole) the Einstein ring,
    b = sqrt(2 v p / (v + p)). Where this is the start is measured in `_start`."""
    dd = pr.u0 + pr.up
    delta = pr.sweep - np.pi
    b = (jnp.sqrt(delta * delta + 8 * dd) - delta) / (2 * dd)
    kb = pr.k0 * b
    return jnp.sqrt(jnp.maximum((1 - kb) * (1 + kb), 0.0)) / kb, b


# The weak-deflection start's domain, by order. Order 1: where the sweep is within
# sqrt(_WEAK_RING * 8 D) of pi (the flat-space direction's error there is the ring's angle);
# order 2: where its b is above _WEAK_B (beyond that the strong-deflection limit's is closer).
# Measured as the start on 40,000 rays of each speed set, |q - q_root| / (1 + |q_root|) at
# theta > 2.5, median / 90th percentile (float64 64-step roots): order 1, uniform radii
# 0.015 / 0.042 against 0.11 / 1.5 from the flat direction (ring factor 1: 0.031 / 0.12,
# 16: 0.0099 / 0.032, but at theta < 2.5 the 90th percentile rose from 0.017 to 0.061);
# order 2, uniform 0.24 / 0.41 against 0.75 / 2.5 from the strong-deflection limit (b above
# 6: 0.32 / 0.70, 10: 0.50 / 1.2), log-uniform 0.056 / 0.15 against 0.057 / 0.20.
_WEAK_RING = 4.0
_WEAK_B = 4.0


def _start(pr: _Problem, order, coarse_steps):
    """A start in q: the flat-space direction (order 1) or the photon sphere's (order 2),
    the thin-lens ray's where the deflection is weak (`_weak_deflection_q`) and, order 2,
    the strong-deflection limit's between radii outside the photon sphere, refined by the
    `coarse_steps` solves ((RK4 steps, most iterations) each)."""
    dt = pr.v.dtype
    tiny = jnp.finfo(dt).tiny
    # the largest |q| a guess may have: sweeps below sqrt(tiny) are the radial stand-ins
    q_max = float(1e3 / np.sqrt(float(tiny)))
    if order == 1:
        # Start from the flat-space direction, cot psi_flat (psi_flat: `geodesic.flat_psi`)
        # (|sin|: float32's pi rounds up, and sin(theta) came out negative at theta = pi,
        # a start on the wrong side: 178 deg off with 16 steps)
        half, half_cos = vecmath.sincos(0.5 * pr.sweep)
        guess = (pr.vmp + 2 * pr.p * half * half) / (pr.p * jnp.abs(2 * half * half_cos))
        # next to theta = pi (the vertex behind the hole) the thin-lens ray's
        q_weak, _b = _weak_deflection_q(pr)
        delta = pr.sweep - np.pi
        guess = jnp.where(delta * delta < _WEAK_RING * 8 * (pr.u0 + pr.up), q_weak, guess)
    else:
        # Secondary rays pass close to the photon sphere: start from its critical angle
        # psi_c (the bracket takes care of the logarithmic winding)
        sin_c = jnp.clip(geodesic.B_CRIT * pr.k0, tiny, 1.0)
        cot_c = jnp.sqrt((1 - sin_c) * (1 + sin_c)) / sin_c
        guess = jnp.where(pr.v > 1.5, cot_c, -cot_c)
        # between radii outside the photon sphere, the strong-deflection limit's direction
        guess = jnp.where((pr.v > 1.5) & (pr.p > 1.5), _strong_deflection_q(pr), guess)
        # and where the deflection is weak (sweeps next to pi), the thin-lens ray's
        q_weak, b_weak = _weak_deflection_q(pr)
        guess = jnp.where(b_weak > _WEAK_B, q_weak, guess)
    guess = jnp.clip(jnp.nan_to_num(guess, nan=0.0), -q_max, q_max)
    # Solves with few RK4 steps (a fraction of the cost) give the full solve a start within
    # the coarse rays' truncation error, from which one or two Newton steps converge.
    eps = float(jnp.finfo(dt).eps)
    coarse = SafeguardedNewton(rtol=eps ** 0.5, atol=0.0, increasing=True,
                               difference=eps ** 0.5 if _COARSE_DIFFERENCE[order] else None)
    for c_steps, c_its in coarse_steps:
        guess = unrolled_steps(coarse, lambda q, c_steps=c_steps: _residual(pr, c_steps)(q, None),
                               guess, c_its, dict(lower=-jnp.inf, upper=jnp.inf))
    return guess


def _solve_batch(x: Inputs, guess=None, *, order, steps, newton_steps, r_max=R_MAX,
                 coarse_steps=(), rtol=None, chord=None):
    """(Solution, q = cot psi of the root) of a batch; `guess`: a start in q (default: the
    flat-space direction or the photon sphere's, refined by the `coarse_steps` solves: (RK4
    steps, most iterations) each); `rtol`: the Newton step accepted as converged, relative
    (default eps^0.75); `chord`: the chord pass's derivatives (`_Chord`), with which the
    values are taken at the step after the last iterate instead of at it (`_chord_trace`)."""
    pr = _problem(x, order, r_max)
    dt = x.v.dtype
    tiny = jnp.finfo(dt).tiny
    eps = jnp.finfo(dt).eps

    if guess is None:
        guess = _start(pr, order, coarse_steps)

    # the derivative by a forward difference over sqrt(eps) relative (two plain rays, against
    # about three for the forward-mode pass: float64 solves of the speed sets 15-20 % faster;
    # the results within 2e-13 rad of the pass's; its error, about sqrt(eps) relative, leaves
    # a converged step's end within sqrt(eps) times the step of the root)
    solver = SafeguardedNewton(rtol=_rtol(dt, rtol), atol=float(tiny), increasing=True,
                               resolution=partial(_psi_resolution, eps=eps),
                               difference=float(eps) ** 0.5)
    sol = optx.root_find(_residual(pr, steps), solver, guess,
                         options=dict(lower=-jnp.inf, upper=jnp.inf), max_steps=newton_steps,
                         throw=False)
    q = sol.value
    if chord is not None:
        out, _step, _move_ok = _chord_trace(x, pr, chord, q, steps)
        return out._replace(converged=out.converged & sol.stats["converged"]), q
    _f, w_end, t_bounded = _traced(pr, q, steps)
    return _values(x, pr, q, w_end, t_bounded, sol.stats["converged"]), q


_solve = jit(_solve_batch, static_argnames=("order", "steps", "newton_steps", "r_max",
                                            "coarse_steps", "rtol"))


def _psi_resolution(q, eps):
    """Two units in the last place of psi = acot(q), expressed in q: dpsi = -dq / (1 + q^2);
    psi within a factor 2 from t = tan(psi / 2) for q >= 0 (2 t) and pi - 2 t for q < 0."""
    a = jnp.abs(q)
    r = jnp.where(a > 1, a * jnp.sqrt(1 + 1 / jnp.maximum(a, 1) ** 2), jnp.sqrt(1 + q * q))
    t = 1 / (a + r)
    return 2 * eps * jnp.where(q >= 0, 2 * r * (r * t), (np.pi - 2 * t) * r * r)


def _impact(pr: _Problem, q):
    """The impact parameter b of the ray leaving the viewer with cot(psi) = q."""
    return 1 / (pr.k0 * jnp.sqrt(1 + q * q))


# float32 Newton steps of the full rays in `_node_start`, by order
_NODE_START_STEPS = {1: 1, 2: 2}


@jit(static_argnames=("order", "steps", "r_max"))
def _node_start(x: Inputs, *, order, steps, r_max):
    """(q, dq), float32: a start for float64 nodes `x` (`solve_nodes`): the coarse solves and
    one Newton step of the full rays in float32, with that step's derivative of the residual in
    q (`_polish` reuses it; NaN where the float32 problem is a stand-in for another)."""
    x = Inputs(*(a.astype(jnp.float32) for a in x))
    pr = _problem(x, order, r_max)
    q = _start(pr, order, _coarse(steps, order, nodes=True))
    for _ in range(_NODE_START_STEPS[order]):
        q, df = _newton_step(pr, q, steps)
    stand_in = pr.radial | ~pr.in_domain
    return q, jnp.where(stand_in, jnp.nan, df)


def _newton_step(pr: _Problem, q, steps):
    """(q after one Newton step of the `steps`-step residual, the derivative it was taken
    with); q is kept where the derivative is not positive or the step not finite."""
    f, df = jax.jvp(lambda q: _residual(pr, steps)(q, None), (q,), (jnp.ones_like(q),))
    step = q - f / jnp.where(df > 0, df, 1.0)
    return jnp.where((df > 0) & jnp.isfinite(step), step, q), df


class _Chord(NamedTuple):
    """The chord iteration's derivatives (`_chord_pass`): the coarse rays' derivatives in q
    of the residual and of u' at the ray's end. (The time's needs none: `_time_move`.)"""

    df: jax.Array
    dw: jax.Array


# the chord iteration's measured contraction accepted: the derivative it steps with is then
# within a factor 2 of the full rays' own (the steps' ratio is 1 - f'_full / f'_coarse), so
# a step's size bounds the error of q before it to within that factor
_CHORD_CONTRACTION = 0.5


def _shot(pr: _Problem, q, steps):
    """(residual, u' at the end) of the rays with cot(psi) = q."""
    du, w_end = geodesic.shoot(pr.u0, pr.k0 * q, pr.sweep, steps)
    return _end_residual(du, pr.v, pr.p, pr.vmp), w_end


def _time_move(pr: _Problem, q, f, w_end):
    """The change of the ray's time d (`_values`) when q moves so that the ray's end, now at
    residual f and u' = w_end, reaches the vertex (u_p - u_end = -f u_p), to first order.

    From the eikonal: the time T(r, phi) in which light from the viewer reaches a point has
    the ray's momentum as its gradient, dT/dr = -b w / (1 - u) at fixed phi (first integral:
    b |w| = sqrt(1 - b^2 u^2 (1 - u))). d is T with the end's tortoise term taken at p
    instead of at the end, which removes sign(w) / (1 - u) of it, so
    dd/du_end = -sign(w) (1 - b |w|) / (u^2 (1 - u)) = -sign(w) b^2 / (1 + b |w|) (the first
    integral again): closed form, no derivative of the time along the ray (its forward-mode
    lanes doubled the coarse rays' cost: 86-92 against 44-45 ns an element, 16 steps).
    Against the forward-mode derivative of the 256-step float64 rays' d at the roots of the
    speed sets: within 1e-5 relative at the 99th percentile, except where the vertex is a
    turning point (w -> 0), where d has a kink (the turning point's side changes) and the
    move is not made (`_chord_trace`). Against the 64-step rays' own derivative: 3e-8 to 5e-5
    at the median, 6e-4 to 1e-1 at the 99th percentile (the time rule's kink term, at the
    first node past the turning point, moves with q: the discrete d's derivative wobbles
    while d itself stays within 2e-6 to 4e-5 of 8,192-step rays', `geodesic.shoot_with_time`);
    the moves are a last step's size, and the chord pass's d against the float64 solver is
    as before (speed sets and stress sweeps)."""
    b = _impact(pr, q)
    return jnp.sign(w_end) * (b * b / (1 + b * jnp.abs(w_end))) * (f * pr.up)


def _traced(pr: _Problem, q, steps):
    """(residual, u' at the end, bounded time) of the rays with cot(psi) = q."""
    du, w_end, t_bounded = geodesic.shoot_with_time(pr.u0, pr.k0 * q, _impact(pr, q),
                                                    pr.sweep, steps)
    return _end_residual(du, pr.v, pr.p, pr.vmp), w_end, t_bounded


# The chord pass's tolerances for the values' moves along its last step (`_chord_trace`), in
# units of the working precision's eps: gamma's within 4 (2.7e-5 deg in float32; the target is
# 1e-4 deg), d's within 16, relative. d in float32 is itself that far off: against the float64
# solver its error is 8 eps at the 99th percentile of the log-uniform order-2 speed set (the
# rounding of the time's samples and the tortoise terms) and 240 at its worst; a tighter bound
# on d sends elements to the tail without making d better.
_GAMMA_MOVE_ULPS = 4
_D_MOVE_ULPS = 16


def _chord_trace(x: Inputs, pr: _Problem, ch: _Chord, q, steps):
    """(values of the ray with cot(psi) = q + the next step, unflagged; the next step from q,
    NaN where not finite; a function of the contraction: the values' moves are within their
    tolerance), from one traced ray at q. The step's end is formed from the step
    with the chord derivative, and the values there: psi, b and the vertex's u' in closed form
    (`_values`), u' at the ray's end from the traced ray's, moved along the step with the
    coarse rays' derivative, and the time from the traced ray's, moved by the end's move to
    the vertex (`_time_move`). What is left is the step's error (the derivative's error,
    measured by the contraction, times the step) times the values' derivatives."""
    f, w_end, t_bounded = _traced(pr, q, steps)
    step = -f / ch.df
    step = jnp.where(jnp.isfinite(step), step, jnp.nan)
    s = jnp.where(jnp.isfinite(step), step, 0.0)
    w = w_end + s * ch.dw
    dd = jnp.where(jnp.isfinite(step), _time_move(pr, q, f, w_end), 0.0)
    sol = _values(x, pr, q + s, w, t_bounded, jnp.ones_like(q, bool), q_time=q, w_time=w_end,
                  d_move=dd)
    # the values' own tolerance: the moves' errors (at most the contraction times the moves)
    # below `_GAMMA_MOVE_ULPS` units in the last place of gamma and `_D_MOVE_ULPS` of d. gamma
    # depends on the moved u' only next to a turning point (|u'| <= A, `_values`); beyond it,
    # where the move's error cannot carry u' across A, only u''s sign is used, and gamma comes
    # from q in closed form
    a_p = _vertex_a(pr)
    eps = float(jnp.finfo(q.dtype).eps)

    w_move = jnp.abs(s * ch.dw)

    def move_ok(rho):
        w_err = rho * w_move
        gamma_ok = ((a_p * w_err <= _GAMMA_MOVE_ULPS * eps * (a_p * a_p + w * w))
                     | (jnp.abs(w) - w_err > a_p))
        # (d's move: not across the kink where the vertex is a turning point, u' = 0)
        d_ok = ((rho * jnp.abs(dd) <= _D_MOVE_ULPS * eps * sol.d)
                & (jnp.abs(w_end) > w_err + w_move))
        return gamma_ok & d_ok
    return sol, step, move_ok


def _chord_tolerances(q, step, eps):
    """(two units in the last place of psi in q at both ends of the step, the Newton solver's
    own tolerance: that or eps^0.75 relative)."""
    res = jnp.minimum(_psi_resolution(q, eps), _psi_resolution(q + step, eps))
    return res, jnp.maximum(res, _rtol(q.dtype, None) * (1 + jnp.abs(q)))


def _chord_accepted(step, rho, res, tol):
    """The chord iteration has converged: the step is below the Newton solver's tolerance and
    q's error after it, at most the contraction times the step, below two units in the last
    place of psi (or q was already that close before the step)."""
    a = jnp.abs(step)
    return (a <= tol) & (rho <= _CHORD_CONTRACTION) & ((rho * a <= res) | (a <= res))


@jit(static_argnames=("order", "steps", "r_max"))
def _chord_pass(x: Inputs, *, order, steps, r_max=R_MAX):
    """(Solution, (q1: the q of the last ray traced, the `_Chord` derivatives)) of a batch from
    the coarse solves (`_coarse`) and the chord iteration on the full rays: Newton steps taken
    with the derivative of the last coarse rays (with steps / 5 steps: within 1e-3 relative of
    the full rays' on 99 % of the speed benchmark's rays, 25 % at most), so the full rays need
    no forward-mode pass.

    One step from the coarse root q0 to q1; the ray traced at q1 for its values also gives the
    residual there and with it the next step (`_chord_trace`), whose ratio to the first
    measures the derivative's error (their ratio is 1 - f'_full / f'_coarse where the error of
    q is not rounding noise). Converged by `_chord_accepted`; the rest are finished by the
    safeguarded solver from q1 (`_tail`)."""
    pr = _problem(x, order, r_max)
    eps = float(jnp.finfo(x.v.dtype).eps)
    *coarse, (c_steps, c_its) = _coarse(steps, order)
    q0 = _start(pr, order, (*coarse, (c_steps, c_its - 1)))
    # the last coarse iteration, with the derivatives of the residual and of u' at the end
    (f, _w), (df, dw) = jax.jvp(lambda q: _shot(pr, q, c_steps), (q0,), (jnp.ones_like(q0),))
    ok = (df > 0) & jnp.isfinite(df) & jnp.isfinite(dw)
    df = jnp.where(ok, df, 1.0)
    q0 = jnp.where(ok, q0 - f / df, q0)
    first = -_residual(pr, steps)(q0, None) / df
    ok = ok & jnp.isfinite(first)
    q1 = jnp.where(ok, q0 + first, q0)
    ch = _Chord(df, jnp.where(ok, dw, 0.0))
    sol, step, move_ok = _chord_trace(x, pr, ch, q1, steps)
    rho = jnp.where(ok, jnp.abs(step) / jnp.abs(first), jnp.inf)
    res, tol = _chord_tolerances(q1, step, eps)
    # (both steps below the resolution: q0 was that close already, noise decides the ratio)
    converged = ok & ((_chord_accepted(step, rho, res, tol) & move_ok(rho))
                      | ((jnp.abs(first) <= res) & (jnp.abs(step) <= res) & move_ok(1.0)))
    return sol._replace(converged=sol.converged & (converged | pr.radial)), (q1, ch)


@jit(static_argnames=("order", "steps", "newton_steps", "r_max"))
def _tail(x: Inputs, last, *, order, steps, newton_steps, r_max=R_MAX) -> Solution:
    """The Solution of a block of elements `x` left by the first pass (gathered by `_gather`,
    written back by `_scatter`): the safeguarded solver from the first pass's last q (`last`:
    q, or the chord pass's (q1, `_Chord`): its last traced ray, two iterations from the root
    for all of the speed sets' elements it leaves; the values are then taken a chord step on,
    as the chord pass takes them: at the last iterate instead, 111 of 20,000 log-uniform
    order-2 elements had gamma more than 1e-3 deg off, 31 with the chord iteration's further
    steps, none this way: worst 7.4e-5 deg). Those further steps here first (two
    secant-updated steps, then the solver for the block, converged or not: a `where` computes
    both) cost 2.2-2.8x as much on a block of 4,096 of the log-uniform order-2 set's elements
    (7.7 / 6.0 ms against 2.7). On the device, in three compiled calls a block: done from the
    host (results converted to numpy and written element by element, the batch moved back after),
    the transfers and copies of the whole batch had cost more than the solves (200,000 rays,
    order 2, 265 left: 10.6 ms against the chord pass's 60). Only gather and scatter depend on
    the batch's size, so a new size compiles those two (cheap) alone."""
    q, chord = last if isinstance(last, tuple) else (last, None)
    return _solve_batch(x, q, order=order, steps=steps, newton_steps=newton_steps,
                        r_max=r_max, chord=chord)[0]


@jit(donate_argnames="sol")
def _scatter(sol: Solution, idx, sub: Solution) -> Solution:
    """`sol` with `sub` written at the indices `idx` (padded with repeats, which write the same
    values), in place (`sol` donated)."""
    return Solution(*(a.at[idx].set(b) for a, b in zip(sol, sub)))


@jit(static_argnames=("order", "steps", "r_max"))
def _polish(x: Inputs, q0, df, *, order, steps, r_max=R_MAX):
    """(Solution, q, derivative for a next step) after one Newton step from `q0`, a start next
    to the root, taken with `df`, an approximate derivative of the residual in q there (the
    float32 solve's, from `_node_start`, or a previous step's secant): no forward-mode pass.

    The ray of the step's end q, traced for its values, also gives the residual there, so the
    step is checked after the fact: converged when the next step (with the secant derivative
    of the two residuals) would be below `_NODE_QTOL` relative, so q's own error is that small,
    and the secant agrees with `df` to `_SECANT_AGREE` (a derivative that was wrong, as for a
    float32 start of a different problem, cannot pass)."""
    pr = _problem(x, order, r_max)
    f0 = _residual(pr, steps)(q0, None)
    # no derivative (a float32 stand-in: a sweep below float32's sqrt(tiny)): that of the flat
    # Binet equation u'' = -u, exact as the sweep goes to 0
    df = jnp.where(jnp.isfinite(df), df, pr.k0 * pr.p * vecmath.sin(pr.sweep))
    ok = (df > 0) & jnp.isfinite(df)
    q = q0 - f0 / jnp.where(ok, df, 1.0)
    q = jnp.where(ok & jnp.isfinite(q), q, q0)
    f1, w_end, t_bounded = _traced(pr, q, steps)
    moved = q != q0
    secant = (f1 - f0) / jnp.where(moved, q - q0, 1.0)
    agree = moved & (jnp.abs(secant - df) <= _SECANT_AGREE * jnp.abs(df))
    small = agree & (jnp.abs(f1) <= _NODE_QTOL * (1 + jnp.abs(q)) * jnp.abs(secant))
    # the next step (if one is needed) with the secant: measured on this problem in float64
    valid = moved & (secant > 0) & jnp.isfinite(secant)
    return _values(x, pr, q, w_end, t_bounded, small), q, jnp.where(valid, secant, df)


def _vertex_a(pr: _Problem):
    """A = u_p sqrt(1 - u_p) at the vertex: gamma = atan2(A, u'(vertex)) (`_values`)."""
    return pr.up * jnp.sqrt(pr.pm1 / pr.p)


def _pi_below(dt):
    """The largest value not above pi, psi's upper bound (float32's pi rounds up, and atan2's
    float32 result can be that rounded pi)."""
    return jnp.asarray(np.pi if np.dtype(dt) == np.float64 else
                       np.nextafter(np.float32(np.pi), np.float32(0)), dt)


def _values(x: Inputs, pr: _Problem, q, w_end, t_bounded, converged, *, q_time=None,
            w_time=None, d_move=0.0) -> Solution:
    """The Solution of rays with cot(psi) = q whose end has u' = w_end and bounded time
    t_bounded (`geodesic.shoot_with_time`); `converged`: the root finder's flags. `q_time`,
    `w_time`: the q and end u' of the ray the time was traced on, if another (default q,
    w_end), and `d_move` a change added to its d (`_chord_trace`)."""
    q_time = q if q_time is None else q_time
    w_time = w_end if w_time is None else w_time
    dt = x.v.dtype
    pi = jnp.asarray(np.pi, dt)
    psi = jnp.minimum(vecmath.atan2(jnp.ones_like(q), q), _pi_below(dt))
    # gamma = atan2(A, u'(vertex)), A = u_p sqrt(1 - u_p). Away from a turning point at the
    # vertex u' is taken from the first integral, u'^2 = 1/b^2 - A^2, with the sign of the
    # integrated u': the integrated value inherits the exponential sensitivity of grazing rays
    # to psi's rounding (float32 gamma was 0.8 deg off for secondary rays, b is not sensitive).
    # Next to a turning point (|u'| < A, gamma within 45 deg of pi / 2) the difference would
    # cancel and the integrated u' is used.
    a_p = _vertex_a(pr)
    w_first = jnp.sign(w_end) * jnp.sqrt(jnp.maximum(pr.k0 * pr.k0 * (1 + q * q) - a_p * a_p,
                                                     0.0))
    gamma = vecmath.atan2(a_p, jnp.where(jnp.abs(w_end) > a_p, w_first, w_end))

    rs_v = pr.v + jnp.log(pr.vm1)
    rs_p = pr.p + jnp.log(pr.pm1)
    rs_vp = pr.vmp + _log_ratio(pr.vm1, pr.pm1, pr.vmp)  # rs_v - rs_p without cancellation
    w0_time = pr.k0 * q_time
    periapsis = (w0_time > 0) & (w_time < 0)
    apoapsis = (w0_time < 0) & (w_time > 0)
    b_time = _impact(pr, q_time)
    c = jnp.minimum(1 / (b_time * b_time), 4.0 / 27.0)
    u_tp = geodesic.turning_point(c, periapsis)
    rs_tp = geodesic.tortoise(jnp.clip(u_tp, 1e-6, 1 - 1e-7))
    tv = jnp.where(periapsis | apoapsis, jnp.abs(rs_v - rs_tp) + jnp.abs(rs_tp - rs_p),
                   jnp.abs(rs_vp))
    d = tv + t_bounded + d_move
    e = geodesic.redshift(x.v, x.p, x.vm1, x.pm1)   # of the real radii (not the stand-ins)
    converged = (pr.in_domain & converged & jnp.isfinite(psi) & jnp.isfinite(d)
                 & jnp.isfinite(gamma))

    # Closed form for the radial order-1 ray (theta = 0).
    inward = x.vmp > 0
    psi_r = jnp.where(x.vmp == 0, pi / 2, jnp.where(inward, 0.0, pi))
    gamma_r = psi_r
    d_r = jnp.abs(x.vmp + _log_ratio(x.vm1, x.pm1, x.vmp))
    radial = pr.radial
    psi = jnp.where(radial, psi_r, psi)
    gamma = jnp.where(radial, gamma_r, gamma)
    d = jnp.where(radial, d_r, d)
    converged = jnp.where(radial, pr.in_domain, converged)
    return Solution(psi.astype(dt), gamma.astype(dt), d.astype(dt), e.astype(dt), converged)
