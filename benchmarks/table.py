"""Lookup-table benchmark: build time, node accuracy, 5M-sample error evaluation, baseline.

- build: a 2^24-node (256 MB) order-1 table with the default settings (float64 nodes) and with
  float32 nodes, wall time (compilation included, as a user sees it);
- node accuracy: 20,000 nodes of that table against a fresh float64 solve with 256 steps;
- evaluation: 5,000,000 samples of the paper's protocol through Table.sample, truth cached;
- baseline: the paper's A.1 mapping at uniform density (MeshParams()), default split, at
  4, 16, 64 and 256 MB, max/mean psi error for both orders and both protocols.

Writes benchmarks/results/table.{json,md}. Usage: python benchmarks/table.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parent))

import bhlut  # noqa: E402
from bhlut import accuracy  # noqa: E402
from bhlut.mesh import split_for_memory  # noqa: E402
from common import write  # noqa: E402
from table_build import node_accuracy  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    n_eval = 200_000 if args.quick else 5_000_000
    big = 1 << (20 if args.quick else 28)  # bytes per order of the build-time table
    sizes_mb = [4, 16] if args.quick else [4, 16, 64, 256]
    res = {"n_eval": n_eval}

    grid = split_for_memory(big)
    timings = {}
    for dtype in ("float32", "float64"):
        t0 = time.perf_counter()
        tab = bhlut.build(grid, orders=(1,), dtype=dtype, progress=False)
        timings[dtype] = time.perf_counter() - t0
        print(f"build {tuple(grid)} order 1 {dtype}: {timings[dtype]:.1f} s", flush=True)
    res["build"] = {"grid": list(grid), "nodes": grid.nodes, "seconds": timings}

    res["node_accuracy"] = node_accuracy(tab)   # psi with the layer's base added back
    print(res["node_accuracy"], flush=True)

    for order in (1, 2):
        accuracy.truth("paper", n_eval, order)  # cached
    t0 = time.perf_counter()
    ev = accuracy.evaluate(tab, "paper", n_eval, 1, progress=False)
    res["evaluate_seconds_order1"] = time.perf_counter() - t0
    print("evaluate", res["evaluate_seconds_order1"], ev, flush=True)
    del tab

    rows = []
    for mb in sizes_mb:
        g = split_for_memory(mb << 20)
        t0 = time.perf_counter()
        tab = bhlut.build(g, orders=(1, 2), progress=False)
        bt = time.perf_counter() - t0
        for protocol in accuracy.PROTOCOLS:
            for order in (1, 2):
                t0 = time.perf_counter()
                e = accuracy.evaluate(tab, protocol, n_eval, order)
                rows.append({"memory_mb": mb, "grid": list(g), "build_seconds_both_orders": bt,
                             "eval_seconds": time.perf_counter() - t0, **e})
                print(rows[-1], flush=True)
        del tab
    res["baseline"] = rows

    md = ["# Lookup table: build, accuracy, evaluation, uniform-density baseline", "",
          f"Build of a {grid.nodes:,}-node ({big >> 20} MB) order-1 table {tuple(grid)}: "
          f"float64 nodes (default) {timings['float64']:.1f} s, float32 nodes "
          f"{timings['float32']:.1f} s (wall, compilation included).", "",
          f"Node accuracy (float64 nodes, {res['node_accuracy']['nodes']} nodes against a "
          f"256-step float64 solve): psi max {res['node_accuracy']['psi_max_deg']:.2e} deg, "
          f"gamma max {res['node_accuracy']['gamma_max_deg']:.2e} deg.", "",
          f"Error evaluation, {n_eval:,} samples, truth cached: "
          f"{res['evaluate_seconds_order1']:.1f} s (order 1).", "",
          "Baseline: the paper's A.1 mapping at uniform density (log(v - 1), u, theta_c / pi "
          "uniform), default split; errors of the renderer's lookup path (Table.sample).", "",
          "| MB | grid (nv, nu, nt) | protocol | order | psi max (deg) | psi mean (deg) | "
          "gamma max (deg) | d max rel | e max |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['memory_mb']} | {tuple(r['grid'])} | {r['protocol']} | {r['order']} | "
                  f"{r['psi_max_deg']:.3g} | {r['psi_mean_deg']:.3g} | {r['gamma_max_deg']:.3g} "
                  f"| {r['d_max_rel']:.3g} | {r['e_max_abs']:.2g} |")
    md += ["", "Reproduce: `.venv/bin/python benchmarks/table.py` (truth is cached in the user "
           "cache directory after the first run).", ""]
    write("table", res, "\n".join(md))


if __name__ == "__main__":
    main()
