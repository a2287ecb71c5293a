"""Run time against error at one memory: where more compute stops buying accuracy.

At 4 MB per order (order 1, the shipped mesh's split), the table is built with RK4 steps
16..128 in float32 and float64 on the shipped (optimised) mesh, and at 64 float64 steps on the
uniform mesh and on the optimiser's start mesh; each is measured over 5M samples of the
paper's protocol. Build times are warm (the second build of the configuration; the first,
with compilation, is recorded as cold). Writes benchmarks/results/runtime_error.{json,md,png}.
Usage: python benchmarks/runtime_error.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bhlut import accuracy  # noqa: E402
from bhlut.mesh import MeshParams  # noqa: E402
from bhlut.meshfile import START, default_mesh  # noqa: E402
from bhlut.builder import build  # noqa: E402
from common import RESULTS, write  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="64 KB, 100k samples")
    args = ap.parse_args(argv)
    memory = 64 * 1024 if args.quick else 4 << 20
    n = 100_000 if args.quick else 5_000_000
    grid, opt, source = default_mesh(memory, 1)
    configs = [("optimised", opt, s, d) for d in ("float32", "float64") for s in (16, 32, 64, 128)]
    configs += [("uniform", MeshParams(), 64, "float64"), ("start", START, 64, "float64")]
    rows = []
    for name, params, steps, dtype in configs:
        t0 = time.perf_counter()
        build(grid, params, (1,), steps=steps, dtype=dtype, progress=False)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        tab = build(grid, params, (1,), steps=steps, dtype=dtype, progress=False)
        warm = time.perf_counter() - t0
        e = accuracy.evaluate(tab, "paper", n, 1, progress=False)
        rows.append({"mesh": name, "steps": steps, "dtype": dtype, "build_cold_s": cold,
                     "build_warm_s": warm, "psi_max_deg": e["psi_max_deg"],
                     "psi_mean_deg": e["psi_mean_deg"]})
        print(rows[-1], flush=True)
    lines = [f"# Run time against error ({memory // 1024} KB per order, order 1, grid "
             f"{'x'.join(map(str, grid))})", "",
             f"Shipped mesh: {source}. {n} paper-protocol samples; build times warm (cold = with "
             "compilation). This 2-core CPU, other work sharing it.", "",
             "| mesh | steps | dtype | build warm s | build cold s | psi max deg | psi mean deg |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['mesh']} | {r['steps']} | {r['dtype']} | {r['build_warm_s']:.2f} | "
                     f"{r['build_cold_s']:.2f} | {r['psi_max_deg']:.4g} | "
                     f"{r['psi_mean_deg']:.4g} |")
    name = "runtime_error_quick" if args.quick else "runtime_error"
    write(name, {"memory_bytes": memory, "grid": list(grid), "samples": n, "rows": rows},
          "\n".join(lines) + "\n")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for dtype, mk in (("float32", "o-"), ("float64", "s-")):
        rs = [r for r in rows if r["mesh"] == "optimised" and r["dtype"] == dtype]
        ax.loglog([r["build_warm_s"] for r in rs], [r["psi_max_deg"] for r in rs], mk,
                  label=f"optimised mesh, {dtype} (16..128 steps)")
        for r in rs:
            ax.annotate(str(r["steps"]), (r["build_warm_s"], r["psi_max_deg"]), fontsize=7)
    for r in rows:
        if r["mesh"] != "optimised":
            ax.loglog(r["build_warm_s"], r["psi_max_deg"], "x", ms=9, label=f"{r['mesh']} mesh")
    ax.set_xlabel("build time, warm (s)")
    ax.set_ylabel("max psi error (deg)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(RESULTS / f"{name}.png", dpi=120)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
