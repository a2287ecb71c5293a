"""Stress sweeps of the solver's hard regions: float32 against float64 on the same inputs.

Each region is sampled densely (log-uniform distances to its edge), both orders; the inputs
are float64 and both precisions solve them (so the float32 column includes the rounding of the
inputs, as a user's float64 arrays would). Reported per region and order: the max and 99.99th
percentile |psi_32 - psi_64| and |gamma_32 - gamma_64| in degrees, the max relative error of d,
and the counts of NaN, inf and non-converged results in either precision.

The grazing region is sampled as an initial-value problem, independently of the solver: rays
leave the viewer within 1e-9 to 1e-2 rad of the shadow's edge psi_c and are integrated (numpy,
float64 RK4, 1,024 steps) until a random swept angle; the end radius is the vertex.
Its psi is then known, and the float64 solver's distance from it is reported too.

    python benchmarks/stress.py [--points 250000] [--quick]

Writes `benchmarks/results/stress.json` and `.md`. The model-size row (1,000,000 triangles,
peak RSS and frame rate) is `benchmarks/stress_render.py`.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from common import write  # noqa: E402
from reference import binet_rk4_step  # noqa: E402

import bhlut  # noqa: E402
from bhlut.constants import B_CRIT, R_MAX

LO = 1.0 + 1e-9


def _logu(rng, lo, hi, n):
    return 10.0 ** rng.uniform(np.log10(lo), np.log10(hi), n)


def _radii(rng, n):
    return np.clip(1.0 + _logu(rng, 1e-6, R_MAX - 1.0, n), LO, R_MAX)


def region_uniform(rng, n):
    return _radii(rng, n), _radii(rng, n), rng.uniform(0.0, np.pi, n)


def region_near_viewer(rng, n):
    # vertex within 1e-7 to 1e-2 of the viewer in relative distance and in angle
    v = _radii(rng, n)
    p = v * (1.0 + rng.choice([-1.0, 1.0], n) * _logu(rng, 1e-7, 1e-2, n))
    return v, np.clip(p, LO, R_MAX), _logu(rng, 1e-7, 1e-2, n)


def region_theta_zero(rng, n):
    return _radii(rng, n), _radii(rng, n), _logu(rng, 1e-12, 1e-3, n)


def region_theta_pi(rng, n):
    return _radii(rng, n), _radii(rng, n), np.pi - _logu(rng, 1e-12, 1e-3, n)


def region_horizon(rng, n):
    # viewer, vertex or both within 1e-6 to 1e-1 of the horizon
    v, p = _radii(rng, n), _radii(rng, n)
    near_v, near_p = rng.random(n) < 2 / 3, rng.random(n) < 2 / 3
    v = np.where(near_v, 1.0 + _logu(rng, 1e-6, 1e-1, n), v)
    p = np.where(near_p | ~near_v, 1.0 + _logu(rng, 1e-6, 1e-1, n), p)
    return v, p, rng.uniform(0.0, np.pi, n)


def region_far(rng, n):
    # viewer, vertex or both within 1e-4 to 10 of r = 1000
    v, p = _radii(rng, n), _radii(rng, n)
    far_v, far_p = rng.random(n) < 2 / 3, rng.random(n) < 2 / 3
    v = np.where(far_v, R_MAX - _logu(rng, 1e-4, 10.0, n), v)
    p = np.where(far_p | ~far_v, R_MAX - _logu(rng, 1e-4, 10.0, n), p)
    return v, p, rng.uniform(0.0, np.pi, n)


def _binet_rk4(u, w, h, steps):
    """Independent float64 RK4 of u'' = -u + 3/2 u^2; returns the end and the path's min/max u."""
    lo, hi = u.copy(), u.copy()
    with np.errstate(over="ignore", invalid="ignore"):   # captured rays run off; dropped
        for _ in range(steps):
            u, w = binet_rk4_step(u, w, h)
            lo, hi = np.minimum(lo, u), np.maximum(hi, u)
    return u, lo, hi


def region_grazing(rng, n, steps=1024):
    """Rays within 1e-9 to 1e-2 rad of the shadow's edge, integrated to a random sweep."""
    out_v, out_p, out_sweep, out_psi = [], [], [], []
    while sum(map(len, out_v)) < n:
        m = 2 * n
        v = np.clip(1.0 + _logu(rng, 1e-3, R_MAX - 1.0, m), LO, R_MAX)
        f = np.sqrt((v - 1.0) / v)
        psi_c = np.arctan2(2 * B_CRIT * np.sqrt(v - 1), (2 * v - 3) * np.sqrt(v + 3))
        psi = np.clip(psi_c + rng.choice([-1.0, 1.0], m) * _logu(rng, 1e-9, 1e-2, m),
                      1e-6, np.pi - 1e-6)
        sweep = rng.uniform(0.05, 2 * np.pi, m)
        u0 = 1.0 / v
        u, lo, hi = _binet_rk4(u0, u0 * f / np.tan(psi), sweep / steps, steps)
        ok = (lo > 1.0 / R_MAX) & (hi < 1.0 - 1e-9) & (u > 1.0 / R_MAX) & (u < 1.0 - 1e-9)
        out_v.append(v[ok]), out_p.append(1.0 / u[ok])
        out_sweep.append(sweep[ok]), out_psi.append(psi[ok])
    v, p, sweep, psi = (np.concatenate(a)[:n] for a in (out_v, out_p, out_sweep, out_psi))
    return v, p, sweep, psi


REGIONS = {
    "uniform": region_uniform,
    "near viewer (1e-7..1e-2)": region_near_viewer,
    "theta -> 0 (1e-12..1e-3)": region_theta_zero,
    "theta -> pi (1e-12..1e-3)": region_theta_pi,
    "horizon (1e-6..0.1)": region_horizon,
    "r -> 1000 (1e-4..10)": region_far,
}


def _bad(s):
    arrays = [np.asarray(getattr(s, k), np.float64) for k in ("psi", "gamma", "d", "e")]
    nan = sum(np.isnan(a) for a in arrays) > 0
    inf = sum(np.isinf(a) for a in arrays) > 0
    return nan, inf, ~np.asarray(s.converged)


def measure(v, p, theta, order, truth=None):
    t0 = time.perf_counter()
    s32 = bhlut.solve(v, p, theta, order, dtype="float32")
    s64 = bhlut.solve(v, p, theta, order, dtype="float64")
    seconds = time.perf_counter() - t0
    nan32, inf32, nc32 = _bad(s32)
    nan64, inf64, nc64 = _bad(s64)
    dpsi = np.degrees(np.abs(np.asarray(s32.psi, np.float64) - np.asarray(s64.psi)))
    dgam = np.degrees(np.abs(np.asarray(s32.gamma, np.float64) - np.asarray(s64.gamma)))
    d64 = np.asarray(s64.d)
    rel_d = np.abs(np.asarray(s32.d, np.float64) - d64) / np.maximum(d64, 1e-300)
    ok = ~(nan32 | inf32 | nc32 | nan64 | inf64 | nc64)
    worst = int(np.flatnonzero(ok)[np.argmax(dpsi[ok])]) if ok.any() else 0
    row = {
        "order": order, "points": int(v.size),
        "psi_max_deg": float(dpsi[ok].max()), "psi_p9999_deg": float(np.quantile(dpsi[ok],
                                                                                 0.9999)),
        "gamma_max_deg": float(dgam[ok].max()), "d_max_rel": float(rel_d[ok].max()),
        "worst": {"v": float(v[worst]), "p": float(p[worst]), "theta": float(theta[worst])},
        "nan_32": int(nan32.sum()), "inf_32": int(inf32.sum()), "unconverged_32": int(nc32.sum()),
        "nan_64": int(nan64.sum()), "inf_64": int(inf64.sum()), "unconverged_64": int(nc64.sum()),
        "seconds": seconds,
    }
    if truth is not None:
        row["psi64_vs_ivp_max_deg"] = float(np.degrees(np.abs(np.asarray(s64.psi) - truth)).max())
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=250_000, help="points per region and order")
    ap.add_argument("--quick", action="store_true", help="20,000 points per region")
    args = ap.parse_args()
    n = 20_000 if args.quick else args.points
    rng = np.random.default_rng(2026)
    rows = {}
    for name, make in REGIONS.items():
        v, p, t = make(rng, n)
        rows[name] = [measure(v, p, t, order) for order in (1, 2)]
        print(name, [(r["psi_max_deg"], r["unconverged_32"]) for r in rows[name]], flush=True)
    v, p, sweep, psi = region_grazing(rng, n)
    graze = []
    for order in (1, 2):
        sel = sweep <= np.pi if order == 1 else sweep >= np.pi
        theta = sweep[sel] if order == 1 else 2 * np.pi - sweep[sel]
        graze.append(measure(v[sel], p[sel], theta, order, truth=psi[sel]))
    rows["grazing photon sphere (IVP, 1e-9..1e-2 rad)"] = graze
    print("grazing", [(r["psi_max_deg"], r["psi64_vs_ivp_max_deg"]) for r in graze])
    total = sum(r["points"] for rs in rows.values() for r in rs)
    md = ["# Stress sweeps: float32 against float64 on the same (float64) inputs", "",
          f"{total:,} points in all, {n:,} per region and order (grazing: split by sweep). "
          "Max and 99.99th percentile of |psi_32 - psi_64|, max |gamma_32 - gamma_64|, "
          "max relative d error; counts of NaN / inf / non-converged in float32 and float64. "
          "Target: psi float32 within 1e-4 deg everywhere, no NaN, inf or "
          "non-converged result.", "",
          "| region | order | psi max deg | psi 99.99% | gamma max deg | d max rel | "
          "NaN/inf/nc 32 | NaN/inf/nc 64 | worst (v, p, theta) |",
          "|---|---|---|---|---|---|---|---|---|"]
    for name, rs in rows.items():
        for r in rs:
            w = r["worst"]
            md.append(f"| {name} | {r['order']} | {r['psi_max_deg']:.2e} | "
                      f"{r['psi_p9999_deg']:.2e} | {r['gamma_max_deg']:.2e} | "
                      f"{r['d_max_rel']:.1e} | {r['nan_32']}/{r['inf_32']}/"
                      f"{r['unconverged_32']} | {r['nan_64']}/{r['inf_64']}/"
                      f"{r['unconverged_64']} | ({w['v']:.6g}, {w['p']:.6g}, "
                      f"{w['theta']:.3g}) |")
    md += ["", "Grazing rays, float64 solver against the independent IVP's psi (max deg): "
           + ", ".join(f"order {r['order']}: {r['psi64_vs_ivp_max_deg']:.1e}" for r in graze)
           + " (psi is the IVP's initial condition; a grazing ray's psi hardly moves with its end"
           " point, so the IVP's own RK4 error does not enter).",
           "", "Reproduce: `python benchmarks/stress.py` (about " +
           f"{sum(r['seconds'] for rs in rows.values() for r in rs) / 60:.0f} min of solves).",
           ""]
    write("stress", {"points_per_region": n, "rows": rows}, "\n".join(md))
    print("\n".join(md))


if __name__ == "__main__":
    main()
