"""Mesh optimisation: tune the density warps (and the split) to minimise the max psi error.

`optimize` runs an exchange loop: build the real table, measure every sample through the real
lookup, add the worst samples to an active set, take quasi-Newton steps (optimistix BFGS) on the
smooth surrogate of the active set's max error (`objective.surrogate`), and accept the step only
if the *real* max error of the rebuilt table falls (halving the step otherwise). `search_split`
tries the splits 2^i x 2^j x 2^k of a fixed memory around the best one.
"""

from __future__ import annotations

import dataclasses
import time

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ..builder import build
from ..mesh import FULL_VIEWER, Grid, MeshParams
from ..meshfile import mesh_doc, start_mesh
from . import objective

METHODS = ("bfgs", "lbfgsb")

@dataclasses.dataclass
class Result:
    grid: Grid
    params: MeshParams
    order: int
    max_deg: float
    mean_deg: float
    samples: int
    seconds: float
    history: list
    table: object = dataclasses.field(default=None, repr=False)  # the best mesh's real table

    def to_json(self) -> dict:
        return mesh_doc(self.grid, self.params, self.order,
                        objective={"psi_max_deg": self.max_deg, "psi_mean_deg": self.mean_deg,
                                   "samples": self.samples, "protocol": "paper"},
                        seconds=self.seconds, history=self.history)


def _better(err, best_err) -> bool:
    """Lower max; or the same max (within 1e-4) and a lower mean."""
    m, bm = float(err.max()), float(best_err.max())
    return m < bm * (1 - 1e-4) or (m <= bm * (1 + 1e-4) and err.mean() < best_err.mean())


def _measure(grid, params, order, data, steps, table=None, viewer=FULL_VIEWER):
    """(table, its |psi errors| over the samples, seconds); the table is built unless given."""
    v, p, theta, truth = data
    t0 = time.perf_counter()
    if table is None:
        table = build(grid, params, (order,), steps=steps, progress=False, viewer=viewer)
    err = objective.lookup_errors(table, order, v, p, theta, truth)
    return table, err, time.perf_counter() - t0


def optimize(grid: Grid, order: int, data, params: MeshParams | None = None, *, outer: int = 6,
             inner: int = 8, top: int = 512, active_cap: int = 4096, steps: int = 64,
             beta: float = 30.0, free=None, scan: bool = False, table=None,
             log=None, method: str = "bfgs", viewer=FULL_VIEWER,
             scan_factors: dict | None = None) -> Result:
    """Minimise the max |psi error| of the `order` table on `grid` over the samples `data`.

    **Arguments:**
    - `data`: (v, p, theta, truth_psi) float64 arrays (the samples the max is taken over).
    - `params`: starting mesh (default `meshfile.start_mesh(order)`); `free`: the MeshParams
      fields moved (default `objective.free_params(order)`).
    - `outer`: table builds of the gradient stage at most; `inner`: BFGS steps per surrogate
      solve.
    - `scan`: first scan each free parameter by factors 1/10, 1/3, 3, 10 (16 builds);
      `scan_factors` ({name: factors}, in its order) scans those instead.
    - `top`, `active_cap`: worst samples added to / kept in the active set.
    - `table`: the table already built on `grid` and `params`, if there is one (saves a build).
    - `log`: called with each history entry (dict) as it is made.
    - `method`: the surrogate's minimiser: "bfgs" (optimistix BFGS in logistic / log
      variables, a 10x backtracking line search) or "lbfgsb" (jaxopt's box-constrained
      L-BFGS-B on the parameters themselves, strengths as log k; `objective.box_bounds`).
    - `viewer`: the viewer range of the tables built (a slab's; default the whole range).

    **Returns:** the best mesh found (by the real max error) as a `Result`.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    t_start = time.perf_counter()
    params = start_mesh(order) if params is None else params
    free = objective.free_params(order) if free is None else tuple(free)
    v, p, theta, truth = data
    history = []

    def record(kind, prm, err, secs):
        entry = {"iter": len(history), "kind": kind, "psi_max_deg": float(err.max()),
                 "psi_mean_deg": float(err.mean()), "seconds": secs,
                 "mesh": {k: float(x) for k, x in prm._asdict().items()}}
        history.append(entry)
        if log is not None:
            log(entry)

    table, err, secs = _measure(grid, params, order, data, steps, table, viewer)
    record("start", params, err, secs)
    best = (float(err.max()), params, err)
    active = np.argsort(err)[-top:]
    # Coarse scan first (derivative-free): the max is flat in some strengths over wide ranges
    # (one region sets it), where a gradient sees nothing; a factor-of-3 scan of each free
    # parameter finds the wide moves, and ties in the max are broken by the mean.
    plan = scan_factors or {name: (1 / 10, 1 / 3, 3, 10) for name in free}
    for name, factors in (plan.items() if scan else ()):
        for factor in factors:
            x = getattr(best[1], name)
            if name.endswith("_c"):
                x = min(max(x + 0.05 * np.sign(factor - 1) * (1 + (factor in (1 / 10, 10))),
                            0.0), 1.0)
            elif name.endswith("_w"):
                x = min(x * factor, 0.6)   # a second peak's weight stays below the first's
            else:
                x = x * factor
            cand = best[1]._replace(**{name: float(x)})
            table_c, err_c, secs = _measure(grid, cand, order, data, steps, viewer=viewer)
            record(f"scan {name}", cand, err_c, secs)
            active = np.union1d(active, np.argsort(err_c)[-top:])
            if _better(err_c, best[2]):
                best, table = (float(err_c.max()), cand, err_c), table_c
    # BFGS with a line search that backtracks by 10x, not 2x: the surrogate is stiff (with the
    # cells held fixed, a strength change of 0.1 in log can raise it 15x, measured at 64 MB), so
    # halving from the unit step used up the 8 steps and returned the start unmoved
    solver = eqx.tree_at(lambda s: s.search, optx.BFGS(rtol=1e-6, atol=1e-8),
                         optx.BacktrackingArmijo(decrease_factor=0.1))
    steps_left = outer
    while steps_left > 1:
        # a fixed-size active set (padded with copies of its worst sample, of weight 0) and
        # traced sizes keep the surrogate's shapes, so it compiles once per order
        act = active[np.argsort(best[2][active])[-active_cap:]]
        weight = np.concatenate([np.ones(len(act)), np.zeros(active_cap - len(act))])
        act = np.concatenate([act, np.full(active_cap - len(act), act[-1])])
        lay = table.layer(order)
        cell = objective.cells(best[1], grid, v[act], p[act], theta[act], lay.mapping,
                               lay.viewer)
        psi0 = objective.corner_values(table, order, cell)
        base = MeshParams(*(jnp.asarray(x, jnp.float64) for x in best[1]))  # traced, not static
        choices = (lay.mapping, lay.base, lay.interpolation, lay.viewer)
        arrays = (base, jnp.asarray(grid, jnp.float64), jnp.asarray(cell), jnp.asarray(psi0),
                  v[act], p[act], theta[act], truth[act], jnp.asarray(weight))
        if method == "lbfgsb":
            import jaxopt

            to_params = objective.from_box
            z0 = objective.to_box(best[1], free)
            fun = objective.box_surrogate(tuple(free), order, choices, steps, beta)
            sol = jaxopt.LBFGSB(fun=fun, maxiter=inner).run(
                z0, objective.box_bounds(free), *arrays, jnp.asarray(best[0]))
            step = np.asarray(sol.params) - np.asarray(z0)
        else:
            to_params = objective.from_vector
            z0 = objective.to_vector(best[1], free)
            args = (arrays[0], tuple(free), *arrays[1:], order, choices, steps,
                    jnp.asarray(best[0]), beta)
            sol = optx.minimise(objective.surrogate, solver, z0, args, max_steps=inner,
                                throw=False)
            step = np.asarray(sol.value) - np.asarray(z0)
        improved = False
        for frac in (1.0, 0.5, 0.25):
            if steps_left <= 1:
                break
            cand = to_params(np.asarray(z0) + frac * step, best[1], free)
            cand = MeshParams(*(float(x) for x in cand))
            table_c, err_c, secs = _measure(grid, cand, order, data, steps, viewer=viewer)
            steps_left -= 1
            record(f"step x{frac:g}", cand, err_c, secs)
            active = np.union1d(active, np.argsort(err_c)[-top:])
            if _better(err_c, best[2]):
                best, table, improved = (float(err_c.max()), cand, err_c), table_c, True
                break
        if not improved:
            break
    return Result(grid=grid, params=best[1], order=order, max_deg=best[0],
                  mean_deg=float(best[2].mean()), samples=len(v),
                  seconds=time.perf_counter() - t_start, history=history, table=table)


def candidate_splits(bits: int):
    """Splits 2^i x 2^j x 2^k of 2^bits nodes around the default: i from round(bits/4) up by
    two, j within one of half the rest (nine candidates)."""
    i0 = max(3, round(bits / 4))
    out = []
    for i in range(i0, i0 + 3):
        j0 = (bits - i) // 2
        for j in range(j0 - 1, j0 + 2):
            k = bits - i - j
            if j >= 3 and k >= 3:
                out.append(Grid(2**i, 2**j, 2**k))
    return out


def search_split(grids, order: int, data, params: MeshParams, *, steps: int = 64, log=None):
    """(best grid, its table, rows): the candidate split with the lowest real max error."""
    rows, best = [], (np.inf, None, None)
    for grid in grids:
        table, err, secs = _measure(grid, params, order, data, steps)
        row = {"grid": list(grid), "psi_max_deg": float(err.max()),
               "psi_mean_deg": float(err.mean()), "seconds": secs}
        rows.append(row)
        if log is not None:
            log(row)
        if row["psi_max_deg"] < best[0]:
            best = (row["psi_max_deg"], grid, table)
        del table
    return best[1], best[2], rows


def refine(grid: Grid):
    """The three splits of twice the memory: one more bit on each axis."""
    return [Grid(grid.nv * 2, grid.nu, grid.nt), Grid(grid.nv, grid.nu * 2, grid.nt),
            Grid(grid.nv, grid.nu, grid.nt * 2)]


def plot_history(history, path, title="") -> None:
    """Objective (real max and mean |psi error|) per table build, log scale."""
    from matplotlib.figure import Figure   # (no pyplot: no global backend)

    it = [h["iter"] for h in history]
    fig = Figure(figsize=(5, 3.2))
    ax = fig.subplots()
    ax.semilogy(it, [h["psi_max_deg"] for h in history], "o-", label="max")
    ax.semilogy(it, [h["psi_mean_deg"] for h in history], "s--", label="mean")
    ax.set_xlabel("table build")
    ax.set_ylabel("psi error (deg)")
    ax.set_title(title, fontsize=9)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
