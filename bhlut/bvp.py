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

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from . import vecmath
from .constants import P_MAX, R_MAX
from .jit import jit
from .rootfind import SafeguardedNewton
from .bvp_chord import _chord_pass, _chord_trace, _traced
from .bvp_problem import (Inputs, Solution, _inputs, _newton_step, _problem, _psi_resolution,
                          _residual, _rtol, _values)
from .bvp_start import _coarse, _start

jax.config.update("jax_enable_x64", True)

SOLVER_VERSION = "2"   # 2: the time from the rays' nodes (`geodesic.shoot_with_time`)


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


