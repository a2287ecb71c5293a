"""The surrogate's two minimisers side by side: optimistix BFGS (logistic / log variables,
10x backtracking line search) and jaxopt's box-constrained L-BFGS-B (the parameters within
bounds, strengths as log k), on the same start, samples and budget of table builds.

4 MB an order on the shipped split of each order, the built-in start mesh, 200,000 paper
samples (seed 2014) to optimise, then the result measured on 1,000,000 held-out samples (seed
7) and raised by the local ascent. Writes benchmarks/results/optimizers.{json,md}.
Usage: python benchmarks/optimizers.py [--samples 200000] [--builds 6]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bhlut import accuracy  # noqa: E402
from bhlut.builder import build  # noqa: E402
from bhlut.meshfile import resolve_mesh, start_mesh  # noqa: E402
from bhlut.mesh_opt.optimize import METHODS, optimize  # noqa: E402
from common import write  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=200_000)
    ap.add_argument("--held-out", type=int, default=1_000_000)
    ap.add_argument("--builds", type=int, default=6)
    ap.add_argument("--orders", default="1,2")
    args = ap.parse_args(argv)
    rows = []
    for order in (int(o) for o in args.orders.split(",")):
        grid, _, _ = resolve_mesh(4 << 20, order)
        v, p, t = accuracy.samples("paper", args.samples)
        data = (v, p, t, accuracy.truth("paper", args.samples, order, progress=False)[:, 0])
        for method in METHODS:
            t0 = time.perf_counter()
            res = optimize(grid, order, data, start_mesh(order), outer=args.builds,
                           method=method)
            secs = time.perf_counter() - t0
            table = build(grid, res.params, (order,), progress=False)
            e = accuracy.evaluate(table, "paper", args.held_out, order,
                                  seed=accuracy.HELD_OUT_SEED, progress=False, ascend_from=32)
            rows.append({"order": order, "method": method, "grid": list(grid),
                         "start_max_deg": res.history[0]["psi_max_deg"],
                         "trained_max_deg": res.max_deg, "seconds": secs,
                         "builds": len(res.history),
                         "accepted": sum(h["kind"].startswith("step") for h in res.history[1:]),
                         "held_out_max_deg": e["psi_max_deg"],
                         "ascended_max_deg": e["psi_max_ascended_deg"],
                         "held_out_mean_deg": e["psi_mean_deg"],
                         "mesh": res.params._asdict(), "history": res.history})
            print(f"order {order} {method}: {rows[-1]['start_max_deg']:.4g} -> "
                  f"{res.max_deg:.4g} deg (trained), held out {e['psi_max_deg']:.4g}, "
                  f"ascended {e['psi_max_ascended_deg']:.4g} deg, {secs:.0f} s", flush=True)
    lines = ["# Optimisers: optimistix BFGS against jaxopt L-BFGS-B", "",
             f"4 MB an order (shipped split), the built-in start mesh, {args.samples:,} paper "
             f"samples to optimise, at most {args.builds} table builds each; the result "
             f"measured on {args.held_out:,} held-out samples (seed 7), the max raised by the "
             "local ascent. psi error in degrees.", "",
             "| order | method | start max | trained max | held-out max | ascended max | "
             "held-out mean | builds | s |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['order']} | {r['method']} | {r['start_max_deg']:.4g} | "
                     f"{r['trained_max_deg']:.4g} | {r['held_out_max_deg']:.4g} | "
                     f"{r['ascended_max_deg']:.4g} | {r['held_out_mean_deg']:.3g} | "
                     f"{r['builds']} | {r['seconds']:.0f} |")
    write("optimizers", {"rows": rows}, "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
