"""The Kerr point-to-point solver: throughput per order, the share of rays that converge, the
screen direction's accuracy against float64 at 512 steps (float32 at 64 steps, float64 at 256)
and, on a few rays per spin, the miss of an independent integrator (scipy's DOP853 on the
Boyer-Lindquist Hamiltonian, tests/kerr_reference.py) launched along the solved direction.

Observer: a ZAMO at r_o = 20, theta_o = 60 deg. Vertices log-uniform in r from r+ + 0.05 to
30, theta uniform in [0.05, pi - 0.05], delta phi uniform (seed 2014); spins 0, 0.5, 0.9, 0.99.
Throughput: the second of two calls (the first compiles), wall time of `solve_kerr` with its
Schwarzschild start. (A table's error against memory needs Kerr tables, which bhlut does not
build.)

Writes benchmarks/results/kerr.{json,md}. Usage: python benchmarks/kerr.py [--n N] [--quick]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from common import write  # noqa: E402

R_O, THETA_O = 20.0, math.radians(60.0)
SPINS = (0.0, 0.5, 0.9, 0.99)
NEAR = 0.5      # a vertex closer than this above the horizon counts as near it


def vertices(n: int, chi: float, seed: int = 2014):
    from bhlut import kerr

    rng = np.random.default_rng(seed)
    lo = float(kerr.horizon(chi)) + 0.05
    r = np.exp(rng.uniform(np.log(lo), np.log(30.0), n))
    return r, rng.uniform(0.05, np.pi - 0.05, n), rng.uniform(-np.pi, np.pi, n)


def timed(fn):
    fn()
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def row(chi: float, order: int, n: int) -> dict:
    import jax

    from bhlut import kerr, kerr_bvp
    from kerr_reference import dop853_miss

    r, th, dp = vertices(n, chi)
    ref = kerr_bvp.solve_kerr(chi, R_O, THETA_O, r, th, dp, order=order, steps=512)
    out = {"chi": chi, "order": order, "n": n,
           "converged_reference": float(np.mean(ref.converged))}
    near = r < float(kerr.horizon(chi)) + NEAR
    for dtype, steps in (("float32", 64), ("float64", 256)):
        sol, sec = timed(lambda: jax.block_until_ready(kerr_bvp.solve_kerr(
            chi, R_O, THETA_O, r, th, dp, order=order, steps=steps, dtype=dtype)))
        ok = np.asarray(sol.converged) & np.asarray(ref.converged)
        err = np.degrees(np.linalg.norm(np.asarray(sol.direction, np.float64)
                                        - np.asarray(ref.direction), axis=1))
        far = ok & ~near
        out[dtype] = {
            "steps": steps, "seconds": sec, "solves_per_s": n / sec,
            "converged": float(np.mean(sol.converged)),
            "err_deg_p50": float(np.median(err[far])),
            "err_deg_p99": float(np.quantile(err[far], 0.99)),
            "err_deg_max": float(err[far].max()),
            "share_over_1e-4_deg": float(np.mean(err[far] > 1e-4)),
            "near_err_deg_max": float(err[ok & near].max()) if np.any(ok & near) else None}
    pick = np.nonzero(np.asarray(ref.converged) & (np.abs(np.cos(th)) < 0.6))[0][:4]
    misses = [dop853_miss(chi, R_O, THETA_O, np.asarray(ref.direction)[i], r[i], th[i], dp[i])
              / r[i] for i in pick]
    out["dop853_miss_over_r_max"] = float(max(misses))
    return out


def main(argv=None) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=16384)
    ap.add_argument("--quick", action="store_true", help="2,048 vertices, spins 0 and 0.9")
    args = ap.parse_args(argv)
    n = 2048 if args.quick else args.n
    spins = (0.0, 0.9) if args.quick else SPINS
    rows = []
    for chi in spins:
        for order in (1, 2):
            rows.append(row(chi, order, n))
            report(rows, n)   # (after each row: a long run keeps what it measured)
            r = rows[-1]
            print(f"chi {chi} order {order}: float32 {r['float32']['solves_per_s']:.0f}/s "
                  f"(conv {r['float32']['converged']:.4f}, max {r['float32']['err_deg_max']:.2e}"
                  f" deg), float64 {r['float64']['solves_per_s']:.0f}/s, DOP853 miss/r "
                  f"{r['dop853_miss_over_r_max']:.1e}", flush=True)
    return 0


def report(rows: list, n: int) -> None:
    md = ["# The Kerr point-to-point solver", "",
          f"ZAMO at r_o = {R_O:g}, theta_o = 60 deg; {n} vertices per row, r log-uniform from "
          "r+ + 0.05 to 30 (seed 2014). Errors: the screen direction's angle from the float64 "
          f"solution at 512 RK4 steps, over rays both converged, outside {NEAR} above the "
          "horizon (`near` column: inside it). DOP853: the independent integrator's distance "
          "from the vertex over r, on 4 rays a row (clear of the poles). Throughput: wall time "
          "on this machine's 2 cores, the second call.", "",
          "| chi | order | float32 solves/s (64 steps) | converged | p50 deg | p99 deg | max deg "
          "| share > 1e-4 deg | near max deg | float64 solves/s (256 steps) | converged | max deg "
          "| DOP853 miss / r |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        a, b = r["float32"], r["float64"]
        near = "-" if a["near_err_deg_max"] is None else f"{a['near_err_deg_max']:.1e}"
        md.append(f"| {r['chi']} | {r['order']} | {a['solves_per_s']:.0f} | {a['converged']:.4f} "
                  f"| {a['err_deg_p50']:.1e} | {a['err_deg_p99']:.1e} | {a['err_deg_max']:.1e} "
                  f"| {100 * a['share_over_1e-4_deg']:.2f} % | {near} | {b['solves_per_s']:.0f} "
                  f"| {b['converged']:.4f} | "
                  f"{b['err_deg_max']:.1e} | {r['dop853_miss_over_r_max']:.1e} |")
    md += ["", "Targets: float32 >= 300,000 solves a second per order; float32 within 1e-4 deg "
           "of float64; DOP853 misses <= 1e-8 r.", ""]
    write("kerr", {"rows": rows, "observer": [R_O, 60.0]}, "\n".join(md) + "\n")


if __name__ == "__main__":
    sys.exit(main())
