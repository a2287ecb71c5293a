"""Run time against psi error of the boundary-value solver (bhlut.solve).

For RK4 step counts 16..512, float32 and float64, both orders: solves per second (best of
three runs on 200,000 uniform-domain points, compiled first) and max/mean |psi error| against
the closed form (Carlson R_F, tests/reference.py) on 20,567 points: 10,000 log-uniform radii,
10,000 uniform radii and the domain's edges. The truth is computed at the inputs rounded to the
solver's dtype. Writes benchmarks/results/bvp.{json,md,png}.

Usage: python benchmarks/bvp.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import bhlut  # noqa: E402
from common import RESULTS, write  # noqa: E402
from helpers import domain_points  # noqa: E402
from reference import reference_psi  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer points and step counts")
    args = ap.parse_args(argv)
    n_ref = 2000 if args.quick else 10000
    n_time = 50_000 if args.quick else 200_000
    steps_list = [16, 64] if args.quick else [16, 32, 64, 128, 256, 512]
    V, P, T = domain_points(n_ref, n_ref, seed=11)
    rng = np.random.default_rng(12)
    tv, tp = rng.uniform(1.0 + 1e-3, 1000.0, (2, n_time))
    tt = rng.uniform(0, np.pi, n_time)
    rows = []
    truth = {}
    for dtype in ("float32", "float64"):
        Vr, Pr, Tr = (x.astype(dtype).astype(float) for x in (V, P, T))
        for order in (1, 2):
            truth[dtype, order] = reference_psi(Vr, Pr, Tr, order)
    for dtype in ("float32", "float64"):
        for order in (1, 2):
            for steps in steps_list:
                sol = bhlut.solve(V, P, T, order, steps=steps, dtype=dtype)
                err = np.degrees(np.abs(np.asarray(sol.psi, float) - truth[dtype, order]))
                bhlut.solve(tv[:1000], tp[:1000], tt[:1000], order, steps=steps, dtype=dtype)
                times = []
                for _ in range(3):
                    t0 = time.perf_counter()
                    s = bhlut.solve(tv, tp, tt, order, steps=steps, dtype=dtype)
                    s.psi.block_until_ready()
                    times.append(time.perf_counter() - t0)
                row = dict(dtype=dtype, order=order, steps=steps,
                           solves_per_s=n_time / min(times),
                           max_err_deg=float(err.max()), mean_err_deg=float(err.mean()),
                           non_converged=int(np.sum(~np.asarray(sol.converged))),
                           non_finite=int(sum(np.sum(~np.isfinite(np.asarray(x, float)))
                                              for x in sol[:4])))
                rows.append(row)
                print(row, flush=True)
    md = ["# BVP solver: run time against psi error", "",
          f"Reference points: {len(V)} (closed form, Carlson R_F); timing on {n_time} points, "
          "best of 3. Machine and versions in bvp.json.", "",
          "| dtype | order | RK4 steps | solves/s | max err (deg) | mean err (deg) | "
          "non-converged | non-finite |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['dtype']} | {r['order']} | {r['steps']} | {r['solves_per_s']:,.0f} | "
                  f"{r['max_err_deg']:.2e} | {r['mean_err_deg']:.2e} | {r['non_converged']} | "
                  f"{r['non_finite']} |")
    md += ["", "![run time against error](bvp.png)", "",
           "Reproduce: `.venv/bin/python benchmarks/bvp.py`", ""]
    write("bvp", {"n_reference": int(len(V)), "n_timing": n_time, "rows": rows}, "\n".join(md))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for dtype, mk in (("float32", "o"), ("float64", "s")):
        for order, ls in ((1, "-"), (2, "--")):
            rs = [r for r in rows if r["dtype"] == dtype and r["order"] == order]
            ax.loglog([r["solves_per_s"] for r in rs], [r["max_err_deg"] for r in rs], ls,
                      marker=mk, label=f"{dtype}, order {order}")
            for r in rs:
                ax.annotate(str(r["steps"]), (r["solves_per_s"], r["max_err_deg"]), fontsize=7)
    ax.axhline(1e-4, color="gray", lw=0.8)
    ax.axhline(1e-7, color="gray", lw=0.8, ls=":")
    ax.set_xlabel("solves per second (2-core CPU)")
    ax.set_ylabel("max |psi error| (deg)")
    ax.set_title("bhlut.solve: run time against error (labels: RK4 steps)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(RESULTS / "bvp.png", dpi=120)


if __name__ == "__main__":
    main()
