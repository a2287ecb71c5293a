"""The Kerr table's accuracy: held-out points of its domain, the angle between looked-up and
solved screen directions, and a local search that pushes the maximum up from the worst."""

from __future__ import annotations

import numpy as np

from . import kerr_bvp
from .kerr_table import KerrTable, Observer, position


def samples(obs: Observer, n: int, seed: int):
    """n random points (r, theta, dphi) of the table's domain: r log-uniform in (r_in, r_out),
    directions uniform on the sphere."""
    rng = np.random.default_rng(seed)
    r = np.exp(rng.uniform(np.log(obs.r_in), np.log(obs.r_out), n))
    return r, np.arccos(rng.uniform(-1.0, 1.0, n)), rng.uniform(-np.pi, np.pi, n)


def angle_deg(d1, d2):
    """Angles in degrees between unit directions (..., 3)."""
    c = np.sum(np.asarray(d1, np.float64) * np.asarray(d2, np.float64), -1)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def errors(table: KerrTable, order: int, r, theta, dphi, *, steps: int = 128):
    """(angle in degrees between the table's screen direction and the solved one, converged)
    at points (r, theta, dphi); the solved one is `kerr_bvp.solve_kerr` (float32, `steps` RK4
    steps, continuation in spin from Schwarzschild's ray)."""
    obs = table.observer
    sol = kerr_bvp.solve_kerr(obs.chi, obs.r_o, obs.theta_o, r, theta, dphi, order, steps=steps,
                              dtype="float32", throw=False)
    got, _, _ = table.sample(position(obs, r, theta, dphi), order)
    return angle_deg(got, sol.direction), np.asarray(sol.converged)


def ascend(table: KerrTable, order: int, r, theta, dphi, err, *, worst: int = 8,
           rounds: int = 6, tries: int = 8, seed: int = 0, exclude: float = 0.0):
    """The largest error found by a local random search from the `worst` points: each round
    perturbs every point `tries` times (steps shrinking from 1/8 of the radius and 0.05 rad)
    and keeps the worst converged one; points within `exclude` of the observer and outside
    the domain are not taken. Returns (max error in degrees, its point (r, theta, dphi))."""
    obs = table.observer
    rng = np.random.default_rng(seed)
    idx = np.argsort(np.where(np.isfinite(err), err, -1.0))[-worst:]
    pts = np.stack([r[idx], theta[idx], dphi[idx]], -1)
    best = err[idx].copy()
    xo = position(obs, obs.r_o, obs.theta_o, 0.0)
    for k in range(rounds):
        scale = 0.5 ** k
        trial = np.repeat(pts, tries, 0)
        trial[:, 0] *= np.exp(rng.normal(0.0, 0.125 * scale, len(trial)))
        trial[:, 1:] += rng.normal(0.0, 0.05 * scale, (len(trial), 2))
        trial[:, 0] = np.clip(trial[:, 0], obs.r_in, obs.r_out)
        trial[:, 1] = np.clip(trial[:, 1], 0.0, np.pi)
        e, ok = errors(table, order, *trial.T)
        far = np.linalg.norm(position(obs, *trial.T) - xo, axis=-1) > exclude
        e = np.where(ok & far, e, -1.0).reshape(len(pts), tries)
        j = np.argmax(e, 1)
        gain = e[np.arange(len(pts)), j] > best
        pts[gain] = trial.reshape(len(pts), tries, 3)[np.arange(len(pts)), j][gain]
        best = np.where(gain, e[np.arange(len(pts)), j], best)
    i = int(np.argmax(best))
    return float(best[i]), tuple(float(x) for x in pts[i])
