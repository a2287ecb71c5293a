"""Reproduce rows of the error table from the shipped meshes: rebuild each order's table of a
memory on its shipped mesh (no search, no optimisation) and evaluate the paper and log-uniform
protocols over 5M samples, beside the figures `benchmarks/results/error_table.json` recorded.
A check that a refactoring left the tables and the lookup as they were (the differences should
be float32 rounding, ~1e-7 relative). Writes benchmarks/results/error_table_rows.{json,md}.

With --held-out the same tables are measured honestly instead: on 5M samples of another seed
(`bhlut.accuracy.HELD_OUT_SEED`; the search and the optimiser saw seed 2014's first 1M), the max
then raised by a local ascent from the 32 worst (`bhlut.accuracy.ascend`), beside the recorded
(seed-2014) figures and the paper's. Writes benchmarks/results/error_table_heldout.{json,md}.
Usage: python benchmarks/error_table_rows.py [--sizes 4] [--samples 5000000] [--held-out]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bhlut import accuracy  # noqa: E402
from bhlut.builder import build  # noqa: E402
from bhlut.meshfile import resolve_mesh  # noqa: E402
from common import RESULTS, write  # noqa: E402


def shipped_tables(sizes: str):
    """(memory MB, order, recorded row, grid, mesh source, table, build seconds) of each
    error-table row of `sizes` ("4,8"): its order's table rebuilt on the shipped mesh."""
    recorded = json.loads((RESULTS / "error_table.json").read_text())["rows"]
    for mb in (int(x) for x in sizes.split(",")):
        for order in (1, 2):
            old = next((r for r in recorded if r["order"] == order and r["memory_mb"] == mb),
                       None)
            if old is None:
                continue
            grid, params, source = resolve_mesh(mb << 20, order)
            t0 = time.perf_counter()
            table = build(grid, params, (order,), progress=False)
            yield mb, order, old, grid, source, table, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="4", help="memories in MB, e.g. 4,8")
    ap.add_argument("--samples", type=int, default=5_000_000)
    ap.add_argument("--held-out", action="store_true")
    args = ap.parse_args(argv)
    if args.held_out:
        return held_out(args)
    rows = []
    for mb, order, old, grid, source, table, secs in shipped_tables(args.sizes):
        ev = {p: accuracy.evaluate(table, p, args.samples, order, progress=False)
              for p in ("paper", "log")}
        row = {"order": order, "memory_mb": mb, "grid": list(grid), "source": source,
               "samples": args.samples, "build_seconds": secs,
               "psi_max_deg": ev["paper"]["psi_max_deg"],
               "psi_mean_deg": ev["paper"]["psi_mean_deg"],
               "log_psi_max_deg": ev["log"]["psi_max_deg"],
               "log_psi_mean_deg": ev["log"]["psi_mean_deg"],
               "recorded": {k: old[k] for k in ("psi_max_deg", "psi_mean_deg",
                                                "log_psi_max_deg", "log_psi_mean_deg")}}
        rows.append(row)
        print(json.dumps({k: row[k] for k in ("order", "memory_mb", "psi_max_deg",
                                              "recorded")}), flush=True)
    lines = ["# Error-table rows reproduced from the shipped meshes", "",
             f"Each order's table rebuilt on its shipped mesh; {args.samples:,} samples a "
             "protocol; psi error in degrees through the real lookup, beside the figures of "
             "`error_table.json` (relative difference in brackets).", "",
             "| order | MB | grid | max | recorded | mean | recorded | log max | recorded |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        rec = r["recorded"]

        def cell(k):
            return f"{r[k]:.6g} | {rec[k]:.6g} ({(r[k] - rec[k]) / rec[k]:+.1e})"

        lines.append(f"| {r['order']} | {r['memory_mb']} | {'x'.join(map(str, r['grid']))} | "
                     f"{cell('psi_max_deg')} | {cell('psi_mean_deg')} | "
                     f"{cell('log_psi_max_deg')} |")
    write("error_table_rows", {"rows": rows}, "\n".join(lines) + "\n")
    return 0


def held_out(args) -> int:
    rows = []
    for mb, order, old, grid, _, table, secs in shipped_tables(args.sizes):
        row = {"order": order, "memory_mb": mb, "grid": list(grid), "samples": args.samples,
               "seed": accuracy.HELD_OUT_SEED, "build_seconds": secs,
               "recorded_max_deg": old["psi_max_deg"], "paper_max_deg": old["paper_max_deg"],
               "paper_mean_deg": old["paper_mean_deg"]}
        for proto in ("paper", "log"):
            e = accuracy.evaluate(table, proto, args.samples, order,
                                  seed=accuracy.HELD_OUT_SEED, progress=False,
                                  ascend_from=32, viewer_gap=accuracy.VIEWER_GAP)
            row[proto] = {k: e[k] for k in ("psi_max_deg", "psi_mean_deg",
                                            "psi_max_ascended_deg", "ascended_at",
                                            "near_viewer")}
        rows.append(row)
        print(json.dumps({k: row[k] for k in ("order", "memory_mb", "paper")}), flush=True)
        del table
    px = math.degrees(math.atan(math.tan(math.radians(30.0)) / 400.0))
    lines = ["# Error table, held out and ascended", "",
             f"The shipped meshes' tables measured on {args.samples:,} samples of seed "
             f"{accuracy.HELD_OUT_SEED} (the split search and the optimiser saw seed 2014's "
             "first 1M), the max then raised by a local ascent from the 32 worst; psi error in "
             "degrees through the real lookup, outside the viewer's neighbourhood |P - V| < "
             f"{accuracy.VIEWER_GAP:g} v (float32 positions alone turn the direction to a "
             "vertex at its edge by up to 0.0034 deg, `bhlut.accuracy`); the recorded max is "
             "the seed-2014 figure of error_table.md. Inside the neighbourhood: the ascended "
             f"max there, in degrees and in pixels of an 800 px, 60 deg camera (1 px = "
             f"{px:.4f} deg at the centre).", "",
             "| order | MB | split | held-out max | ascended max | at (v, p, theta) | recorded "
             "max | paper max | mean | paper mean | log held-out max | log ascended max | "
             "inside, paper: deg / px | inside, log: deg / px |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]

    def inside(e):
        d = e["near_viewer"].get("psi_max_ascended_deg", 0.0)
        return f"{d:.3g} / {d / px:.1f}"

    for r in rows:
        p, lg = r["paper"], r["log"]
        lines.append(f"| {r['order']} | {r['memory_mb']} | {'x'.join(map(str, r['grid']))} | "
                     f"{p['psi_max_deg']:.4g} | {p['psi_max_ascended_deg']:.4g} | "
                     f"{', '.join(f'{x:.4g}' for x in p['ascended_at'])} | "
                     f"{r['recorded_max_deg']:.4g} | {r['paper_max_deg']} | "
                     f"{p['psi_mean_deg']:.3g} | {r['paper_mean_deg']} | "
                     f"{lg['psi_max_deg']:.4g} | {lg['psi_max_ascended_deg']:.4g} | "
                     f"{inside(p)} | {inside(lg)} |")
    lines += ["", "Inside the neighbourhood the error is the float32 rounding of positions, not "
              "the table: a vertex that close to the viewer sits at the camera's near plane. The "
              "log protocol's ascended maxima sit where viewer and vertex are both within 0.01 "
              "of the horizon.", ""]
    write("error_table_heldout", {"rows": rows}, "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
