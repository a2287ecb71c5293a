"""The accuracy protocol: interpolation errors of a table against cached float64 ground truth.

- "paper": the paper's protocol (Sec. 5.3): v, p uniform in [1, 1000], theta uniform in
  [0, pi] (radii below 1 + 1e-6 are raised to it: the domain is v, p > 1);
- "log": the harder one: v, p log-uniform in [1.001, 1000], theta uniform in [0, pi] (most
  of the bending happens near the hole).

Ground truth comes from the float64 solver (128 RK4 steps, <= 4e-7 deg max, 3e-8 mean; see
benchmarks/results/bvp.md), computed once and kept in the store (`bhlut.store`) under a key of
protocol, size, seed, order, steps and solver version; a missing, stale or damaged entry is
recomputed, never trusted.
"""

from __future__ import annotations

import numpy as np

from . import store
from .bvp import solve

PROTOCOLS = ("paper", "log")
TRUTH_STEPS = 128


def samples(protocol: str, n: int, seed: int = 2014):
    """(v, p, theta) float64 arrays of a protocol."""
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

    spec = {"protocol": protocol, "n": int(n), "seed": int(seed), "order": int(order),
            "steps": TRUTH_STEPS}
    return store.array("truth", spec, compute)


def evaluate(table, protocol: str = "paper", n: int = 5_000_000, order: int = 1,
             seed: int = 2014, *, progress: bool = True) -> dict:
    """Errors of `table.sample` (the renderer's lookup path) against the float64 truth."""
    ref = truth(protocol, n, order, seed, progress=progress)
    v, p, theta = samples(protocol, n, seed)
    chunk = 1 << 20
    psi_max = psi_sum = g_max = d_max = e_max = 0.0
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
    return {"protocol": protocol, "samples": n, "order": order, "seed": seed,
            "psi_max_deg": psi_max, "psi_mean_deg": psi_sum / n, "gamma_max_deg": g_max,
            "d_max_rel": d_max, "e_max_abs": e_max}
