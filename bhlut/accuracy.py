"""The accuracy protocol: interpolation errors of a table against cached float64 ground truth.

- "paper": the paper's protocol (Sec. 5.3): v, p uniform in [1, 1000], theta uniform in
  [0, pi] (radii below 1 + 1e-6 are raised to it: the domain is v, p > 1);
- "log": the harder one: v, p log-uniform in [1.001, 1000], theta uniform in [0, pi] (most
  of the bending happens near the hole);
- `Box(viewer, vertex)`: a scene's domain: v and p log-uniform in the given ranges (v fixed
  for a single radius), theta uniform in [0, pi].

Honest maxima: a maximum is measured on samples the optimiser never saw (`HELD_OUT_SEED`; the
optimiser's are seed 2014) and then raised by `ascend`, a local pattern search of the error
from the worst of them (truth from the float64 solver at every step).

The viewer's neighbourhood: a vertex within VIEWER_GAP v of the viewer (|P - V| < 1e-3 v) is
where float32 positions set the error, not the table: the renderer's inputs round each
coordinate by up to 2^-24 of |V|, which turns the direction from viewer to vertex by up to
6e-8 v / |P - V| rad: 0.0034 deg at the neighbourhood's edge (a sixth of the 0.02-deg
target), and without bound inside. `evaluate(..., viewer_gap=VIEWER_GAP)` reports the maxima
outside it, and what the samples and an ascent inside it reach, separately.

Ground truth comes from the float64 solver (128 RK4 steps, <= 4e-7 deg max, 3e-8 mean; see
benchmarks/results/bvp.md), computed once and kept in the store (`bhlut.store`) under a key of
protocol, size, seed, order, steps and solver version; a missing, stale or damaged entry is
recomputed, never trusted.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import multiprocess, store
from .bvp import solve

PROTOCOLS = ("paper", "log")
TRUTH_STEPS = 128
HELD_OUT_SEED = 7     # samples no optimiser sees (they use the default seed, 2014)
VIEWER_GAP = 1e-3     # the viewer's neighbourhood: |P - V| < VIEWER_GAP v (module doc)


def viewer_distance(v, p, theta):
    """|P - V| / v: the vertex's distance from the viewer in units of the viewer's radius."""
    v, p, theta = (np.asarray(a, np.float64) for a in (v, p, theta))
    return np.sqrt((p - v) ** 2 + 2.0 * p * v * (1.0 - np.cos(theta))) / v


@dataclasses.dataclass(frozen=True)
class Box:
    """A sampling protocol over a domain: viewer radii (lo, hi) and vertex radii (lo, hi)."""

    viewer: tuple
    vertex: tuple

    def __post_init__(self):
        for name, (lo, hi) in (("viewer", self.viewer), ("vertex", self.vertex)):
            if not (1.0 < lo <= hi <= 1e8):
                raise ValueError(f"a {name} range needs 1 < lo <= hi, got ({lo!r}, {hi!r})")

    def __str__(self) -> str:
        return (f"box v {self.viewer[0]:.6g}-{self.viewer[1]:.6g}, p {self.vertex[0]:.6g}-"
                f"{self.vertex[1]:.6g}")


def _bounds(protocol) -> np.ndarray:
    """[[lo, hi] of v, p, theta] of a protocol."""
    if isinstance(protocol, Box):
        return np.array([protocol.viewer, protocol.vertex, (0.0, np.pi)], np.float64)
    lo = 1.0 + 1e-6 if protocol == "paper" else 1.001
    return np.array([(lo, 1000.0), (lo, 1000.0), (0.0, np.pi)])


def _name(protocol) -> str:
    return str(protocol) if isinstance(protocol, Box) else protocol


def samples(protocol, n: int, seed: int = 2014):
    """(v, p, theta) float64 arrays of a protocol."""
    if isinstance(protocol, Box):
        rng = np.random.default_rng([seed, len(PROTOCOLS)])
        (v0, v1), (p0, p1) = protocol.viewer, protocol.vertex
        v = np.exp(rng.uniform(np.log(v0), np.log(v1), n))
        p = np.exp(rng.uniform(np.log(p0), np.log(p1), n))
        return v, p, rng.uniform(0.0, np.pi, n)
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {PROTOCOLS} or a Box, got {protocol!r}")
    rng = np.random.default_rng([seed, PROTOCOLS.index(protocol)])
    if protocol == "paper":
        v, p = rng.uniform(1.0, 1000.0, (2, n))
        v, p = np.maximum(v, 1.0 + 1e-6), np.maximum(p, 1.0 + 1e-6)
    elif protocol == "log":
        v, p = np.exp(rng.uniform(np.log(1.001), np.log(1000.0), (2, n)))
    else:
        raise ValueError(f"protocol must be one of {PROTOCOLS}, got {protocol!r}")
    theta = rng.uniform(0.0, np.pi, n)
    return v, p, theta


# samples a chunk: a ground-truth solve, a lookup (chunk c is process c mod n's under the
# multi-process runtime)
TRUTH_CHUNK = 1 << 16
EVAL_CHUNK = 1 << 16


def truth(protocol: str, n: int, order: int, seed: int = 2014, *, progress: bool = True):
    """Float64 (psi, gamma, d, e) of every sample, shape (n, 4), from the store.

    Under JAX's multi-process runtime (`bhlut.multiprocess`) the processes compute it together
    unless every one of them has it stored (each solves every n-th chunk; all get the whole
    array, the same as one process's, and each stores it where it is missing)."""
    from tqdm import tqdm

    spec = {"protocol": _name(protocol), "n": int(n), "seed": int(seed), "order": int(order),
            "steps": TRUTH_STEPS}
    ref = store.load_array("truth", spec)
    if multiprocess.everywhere(ref is not None):
        return ref
    v, p, theta = samples(protocol, n, seed)
    out = np.zeros((n, 4))
    starts = range(0, n, TRUTH_CHUNK)
    for c in tqdm([c for c in range(len(starts)) if multiprocess.mine(c)],
                  desc=f"truth {protocol} order {order}", unit="chunk", disable=not progress):
        s = slice(starts[c], starts[c] + TRUTH_CHUNK)
        sol = solve(v[s], p[s], theta[s], order, dtype="float64", steps=TRUTH_STEPS)
        if not bool(np.all(sol.converged)):
            raise RuntimeError("ground truth solver did not converge")
        out[s] = np.stack([np.asarray(x) for x in sol[:4]], -1)
    out = multiprocess.gather_chunks(out, np.arange(n) // TRUTH_CHUNK)
    if ref is None:
        store.save_array("truth", spec, out)
    return out


def evaluate(table, protocol="paper", n: int = 5_000_000, order: int = 1,
             seed: int = 2014, *, progress: bool = True, ascend_from: int = 0,
             viewer_gap: float = 0.0) -> dict:
    """Errors of `table.sample` (the renderer's lookup path) against the float64 truth; with
    `ascend_from` = k > 0 the max is also raised by `ascend` from the k worst samples
    (`psi_max_ascended_deg`, and where it sits). With `viewer_gap` > 0 the samples within
    that distance of the viewer (`viewer_distance`) are left out of every figure and the
    ascent stays outside it; what they reach is reported apart under "near_viewer" (its
    samples' count and max, and an ascent inside it from its k worst).

    Under JAX's multi-process runtime each process looks up every n-th chunk of samples; the
    chunks' figures are gathered and combined in chunk order, so the result is the one
    process's, to the bit."""
    ref = truth(protocol, n, order, seed, progress=progress)
    v, p, theta = samples(protocol, n, seed)
    k = max(int(ascend_from), 1)
    chunks = -(-n // EVAL_CHUNK)
    # per chunk: psi max, psi sum, gamma max, d max, e max; its k worst samples (index, error)
    figs = np.zeros((chunks, 5))
    worst_i = np.zeros((chunks, k), np.int64)
    worst_e = np.full((chunks, k), -np.inf)
    near_max, near_n = np.zeros(chunks), np.zeros(chunks, np.int64)
    for c in range(chunks):
        if not multiprocess.mine(c):
            continue
        s = c * EVAL_CHUNK
        out = table.sample(v[s:s + EVAL_CHUNK], p[s:s + EVAL_CHUNK], theta[s:s + EVAL_CHUNK],
                           order)
        r = ref[s:s + EVAL_CHUNK]
        err = np.abs(np.stack([np.asarray(x, np.float64) for x in out], -1) - r)
        if viewer_gap > 0:
            sl = slice(s, s + EVAL_CHUNK)
            near = viewer_distance(v[sl], p[sl], theta[sl]) < viewer_gap
            near_max[c] = np.degrees(err[near, 0]).max() if near.any() else 0.0
            near_n[c] = near.sum()
            err[near] = 0.0
        dpsi = np.degrees(err[:, 0])
        figs[c] = (dpsi.max(), dpsi.sum(), np.degrees(err[:, 1].max()),
                   (err[:, 2] / np.maximum(r[:, 2], 1e-3)).max(), err[:, 3].max())
        top = np.argsort(dpsi)[-k:]
        worst_i[c, -top.size:], worst_e[c, -top.size:] = s + top, dpsi[top]
    figs, worst_i, worst_e, near_max, near_n = (
        multiprocess.gather_chunks(a, np.arange(chunks))
        for a in (figs, worst_i, worst_e, near_max, near_n))
    psi_sum = 0.0
    for c in range(chunks):   # in chunk order, as one process sums
        psi_sum += float(figs[c, 1])
    n_out = n - int(near_n.sum())
    out = {"protocol": _name(protocol), "samples": n, "order": order, "seed": seed,
           "psi_max_deg": float(figs[:, 0].max()), "psi_mean_deg": psi_sum / max(n_out, 1),
           "gamma_max_deg": float(figs[:, 2].max()), "d_max_rel": float(figs[:, 3].max()),
           "e_max_abs": float(figs[:, 4].max())}
    if ascend_from:
        e, i = worst_e.ravel(), worst_i.ravel()
        keep = np.argsort(e, kind="stable")[-k:]
        i = i[keep[np.isfinite(e[keep])]]
        out.update(ascend(table, order, protocol, v[i], p[i], theta[i],
                          outside=viewer_gap if viewer_gap > 0 else None))
    if viewer_gap > 0:
        near = {"viewer_gap": viewer_gap, "samples": int(near_n.sum()),
                "psi_max_deg": float(near_max.max())}
        if ascend_from:
            # an ascent inside it, from its k worst samples, or (where the samples missed it)
            # from the worst samples' viewers with the vertex moved in (p = v (1 + gap / 2),
            # theta = gap / 2)
            inside = np.nonzero(viewer_distance(v, p, theta) < viewer_gap)[0]
            if len(inside):
                worst = inside[np.argsort(psi_errors(table, order, v[inside], p[inside],
                                                     theta[inside]))[-k:]]
                sv, sp, st = v[worst], p[worst], theta[worst]
            else:
                sv = v[i]
                sp, st = sv * (1.0 + 0.5 * viewer_gap), np.full(len(sv), 0.5 * viewer_gap)
            a = ascend(table, order, protocol, sv, sp, st, inside=viewer_gap)
            near.update({"psi_max_ascended_deg": a["psi_max_ascended_deg"],
                         "ascended_at": a["ascended_at"]})
        out["near_viewer"] = near
    return out


def psi_errors(table, order, v, p, theta):
    """|psi error| (deg) of the lookup at samples against the float64 solver (TRUTH_STEPS)."""
    ref = np.asarray(solve(v, p, theta, order, dtype="float64", steps=TRUTH_STEPS).psi)
    got = np.asarray(table.sample(v, p, theta, order)[0], np.float64)
    return np.degrees(np.abs(got - ref))


def ascend(table, order: int, protocol, v, p, theta, *, iters: int = 24,
           outside: float | None = None, inside: float | None = None) -> dict:
    """Raise the max |psi error| by a local pattern search from the samples (v, p, theta): in
    (log(v - 1), log(p - 1), theta), each start tries a step of h up and down every coordinate
    and moves to the best if the error grows, else halves its h (from 0.05); `iters` rounds,
    inside the protocol's bounds (and `outside` / `inside` that distance of the viewer,
    `viewer_distance`, where given); the truth is the float64 solver's at every point.

    **Returns:** {"psi_max_ascended_deg", "ascended_at" (v, p, theta of the maximum),
    "ascent_starts"}."""
    lo, hi = _bounds(protocol).T
    x = np.stack([np.asarray(a, np.float64) for a in (v, p, theta)], -1)
    k = len(x)

    def to_z(x):
        return np.stack([np.log(x[:, 0] - 1.0), np.log(x[:, 1] - 1.0), x[:, 2]], -1)

    def to_x(z):
        x = np.stack([1.0 + np.exp(z[:, 0]), 1.0 + np.exp(z[:, 1]), z[:, 2]], -1)
        return np.clip(x, lo, hi)

    err = psi_errors(table, order, *x.T)
    z = to_z(x)
    h = np.full(k, 0.05)
    steps = np.concatenate([np.eye(3), -np.eye(3)])          # (6, 3)
    for _ in range(iters):
        cand = to_x((z[:, None, :] + h[:, None, None] * steps[None]).reshape(-1, 3))
        ce = psi_errors(table, order, *cand.T)
        if outside is not None:
            ce = np.where(viewer_distance(*cand.T) >= outside, ce, -np.inf)
        if inside is not None:
            ce = np.where(viewer_distance(*cand.T) < inside, ce, -np.inf)
        ce = ce.reshape(k, 6)
        best = np.argmax(ce, axis=1)
        up = ce[np.arange(k), best] > err
        x = np.where(up[:, None], cand.reshape(k, 6, 3)[np.arange(k), best], x)
        err = np.where(up, ce[np.arange(k), best], err)
        z = to_z(x)
        h = np.where(up, h, 0.5 * h)
    i = int(np.argmax(err))
    return {"psi_max_ascended_deg": float(err[i]), "ascended_at": [float(a) for a in x[i]],
            "ascent_starts": k}
