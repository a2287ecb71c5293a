"""Kerr tables: build time and held-out, ascended screen-direction error against memory and spin.

Per row (spin, memory per order) one table is built for the ZAMO at r_o = 20, theta_o = 60 deg
(`bhlut.kerr_table.build_kerr`, the default layers) and measured on N random points of its
domain (r log-uniform from r+ + 0.05 to 30, another seed than any the build sees: the build
sees no samples) against `kerr_bvp.solve_kerr`; the maximum is pushed up by a local search
from the worst points (`kerr_accuracy.ascend`). Points within 0.01 r_o of the observer are left
out of the maxima (see the .md). Writes benchmarks/results/kerr_table.{json,md} after each
row. Usage: python benchmarks/kerr_table.py [--n N] [--rows CHI:MB,...]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from common import write

R_O, THETA_O_DEG = 20.0, 60.0
EXCLUDE = 0.01 * R_O


def row(chi: float, mb: int, n: int) -> dict:
    from bhlut import kerr_accuracy as ka, kerr_table as kt

    obs = kt.Observer.of(chi, R_O, np.radians(THETA_O_DEG))
    t0 = time.perf_counter()
    table = kt.build_kerr(obs, kt.default_layers(mb << 20), progress=False)
    build = time.perf_counter() - t0
    pts = ka.samples(obs, n, seed=4242)
    xo = kt.position(obs, R_O, obs.theta_o, 0.0)
    far = np.linalg.norm(kt.position(obs, *pts) - xo, axis=-1) > EXCLUDE
    out = {"chi": chi, "memory_mb": mb, "grid": list(table.layer(1).grid),
           "build_seconds": build, "stages": {k: v for k, v in table.info.items()
                                              if k.startswith("order")}}
    for o in table.orders:
        err, ok = ka.errors(table, o, *pts)
        good = ok & far
        e = err[good]
        top, where = ka.ascend(table, o, *pts, np.where(good, err, np.nan), exclude=EXCLUDE)
        out[f"order{o}"] = {"converged": float(ok.mean()), "p50": float(np.median(e)),
                            "p99": float(np.percentile(e, 99)), "max": float(e.max()),
                            "ascended_max": max(top, float(e.max())), "at": where,
                            "share_over_0.02": float(np.mean(e > 0.02))}
        print(f"chi {chi} {mb} MB order {o}: build {build:.0f} s, {out[f'order{o}']}",
              flush=True)
    return out


def report(rows, n):
    md = ["# Kerr tables: error against memory and spin", "",
          f"ZAMO at r_o = {R_O:g}, theta_o = {THETA_O_DEG:g} deg; default layers (beta axis "
          "uniform, plane warps of the shipped Schwarzschild meshes); float32 nodes, 96 RK4 "
          f"steps. Errors: the screen direction's angle from `solve_kerr` (float32, 128 steps) "
          f"on {n} held-out points a row (r log-uniform r+ + 0.05 to 30, seed 4242), points "
          f"within {EXCLUDE:g} of the observer left out; ascended: a local search from the 8 "
          "worst. Build: wall time on this machine's 2 cores, compilation included.", "",
          "| chi | MB / order | grid | build s | order | converged | p50 deg | p99 deg | "
          "ascended max deg | share > 0.02 deg | nodes filled |", "|---" * 11 + "|"]
    for r in rows:
        for o in (1, 2):
            a = r[f"order{o}"]
            md.append(f"| {r['chi']} | {r['memory_mb']} | {'x'.join(map(str, r['grid']))} | "
                      f"{r['build_seconds']:.0f} | {o} | {a['converged']:.4f} | {a['p50']:.2e} | "
                      f"{a['p99']:.2e} | {a['ascended_max']:.3g} | "
                      f"{100 * a['share_over_0.02']:.1f} % | "
                      f"{r['stages'][f'order{o}']['filled']} |")
    md += ["", "Target (chi = 0.9): 16 MB, held-out ascended max <= 0.02 deg per order, built in "
           "<= 180 s for both orders."]
    write("kerr_table", {"rows": rows, "observer": [R_O, THETA_O_DEG], "n": n,
                         "exclude": EXCLUDE}, "\n".join(md) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--rows", default="0:1,0:4,0.5:1,0.9:1")
    args = ap.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    from bhlut import store

    store.use_compilation_cache()
    rows = []
    for spec in args.rows.split(","):
        chi, mb = spec.split(":")
        rows.append(row(float(chi), int(mb), args.n))
        report(rows, args.n)
    return 0


if __name__ == "__main__":
    sys.exit(main())
