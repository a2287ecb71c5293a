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

Ground truth comes from the float64 solver (128 RK4 steps, <= 4e-7 deg max, 3e-8 mean; see
benchmarks/results/bvp.md), computed once and kept in the store (`bhlut.store`) under a key of
protocol, size, seed, order, steps and solver version; a missing, stale or damaged entry is
recomputed, never trusted.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import store
from .bvp import solve

PROTOCOLS = ("paper", "log")
TRUTH_STEPS = 128
HELD_OUT_SEED = 7     # samples no optimiser sees (they use the default seed, 2014)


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


def truth(protocol: str, n: int, order: int, seed: int = 2014, *, progress: bool = True):
    """Float64 (psi, gamma, d, e) of every sample, shape (n, 4), from the store."""
    from tqdm import tqdm

    def compute():
        v, p, theta = samples(protocol, n, seed)
        out = np.empty((n, 4))
        chunk = 1 << 18
        for s in tqdm(range(0, n, chunk), desc=f"truth {protocol} order {order}", unit="chunk",
                      disable=not progress):
            sol = solve(v[s:s + chunk], p[s:s + chunk], theta[s:s + chunk], order,
                        dtype="float64", steps=TRUTH_STEPS)
            if not bool(np.all(sol.converged)):
                raise RuntimeError("ground truth solver did not converge")
            out[s:s + chunk] = np.stack([np.asarray(x) for x in sol[:4]], -1)
        return out

    spec = {"protocol": _name(protocol), "n": int(n), "seed": int(seed), "order": int(order),
            "steps": TRUTH_STEPS}
    return store.array("truth", spec, compute)


def evaluate(table, protocol="paper", n: int = 5_000_000, order: int = 1,
             seed: int = 2014, *, progress: bool = True, ascend_from: int = 0) -> dict:
    """Errors of `table.sample` (the renderer's lookup path) against the float64 truth; with
    `ascend_from` = k > 0 the max is also raised by `ascend` from the k worst samples
    (`psi_max_ascended_deg`, and where it sits)."""
    ref = truth(protocol, n, order, seed, progress=progress)
    v, p, theta = samples(protocol, n, seed)
    chunk = 1 << 20
    psi_max = psi_sum = g_max = d_max = e_max = 0.0
    worst = np.empty(0, np.int64), np.empty(0)
    for s in range(0, n, chunk):
        out = table.sample(v[s:s + chunk], p[s:s + chunk], theta[s:s + chunk], order)
        r = ref[s:s + chunk]
        err = np.abs(np.stack([np.asarray(x, np.float64) for x in out], -1) - r)
        dpsi = np.degrees(err[:, 0])
        psi_max = max(psi_max, float(dpsi.max()))
        psi_sum += float(dpsi.sum())
        g_max = max(g_max, float(np.degrees(err[:, 1].max())))
        d_max = max(d_max, float((err[:, 2] / np.maximum(r[:, 2], 1e-3)).max()))
        e_max = max(e_max, float(err[:, 3].max()))
        if ascend_from:
            idx = np.concatenate([worst[0], s + np.argsort(dpsi)[-ascend_from:]])
            val = np.concatenate([worst[1], np.sort(dpsi)[-ascend_from:]])
            keep = np.argsort(val)[-ascend_from:]
            worst = idx[keep], val[keep]
    out = {"protocol": _name(protocol), "samples": n, "order": order, "seed": seed,
           "psi_max_deg": psi_max, "psi_mean_deg": psi_sum / n, "gamma_max_deg": g_max,
           "d_max_rel": d_max, "e_max_abs": e_max}
    if ascend_from:
        i = worst[0]
        out.update(ascend(table, order, protocol, v[i], p[i], theta[i]))
    return out


def psi_errors(table, order, v, p, theta):
    """|psi error| (deg) of the lookup at samples against the float64 solver (TRUTH_STEPS)."""
    ref = np.asarray(solve(v, p, theta, order, dtype="float64", steps=TRUTH_STEPS).psi)
    got = np.asarray(table.sample(v, p, theta, order)[0], np.float64)
    return np.degrees(np.abs(got - ref))


def ascend(table, order: int, protocol, v, p, theta, *, iters: int = 24) -> dict:
    """Raise the max |psi error| by a local pattern search from the samples (v, p, theta): in
    (log(v - 1), log(p - 1), theta), each start tries a step of h up and down every coordinate
    and moves to the best if the error grows, else halves its h (from 0.05); `iters` rounds,
    inside the protocol's bounds; the truth is the float64 solver's at every point.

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
        ce = psi_errors(table, order, *cand.T).reshape(k, 6)
        best = np.argmax(ce, axis=1)
        up = ce[np.arange(k), best] > err
        x = np.where(up[:, None], cand.reshape(k, 6, 3)[np.arange(k), best], x)
        err = np.where(up, ce[np.arange(k), best], err)
        z = to_z(x)
        h = np.where(up, h, 0.5 * h)
    i = int(np.argmax(err))
    return {"psi_max_ascended_deg": float(err[i]), "ascended_at": [float(a) for a in x[i]],
            "ascent_starts": k}
