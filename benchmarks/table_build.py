"""Table build time against table size, current code beside a previous revision.

Order-1 tables with the default mesh split (`split_for_memory`) of 1 to 256 MB, float64-accurate
nodes (the default), built by the current package and by the package at `--baseline` (a git
worktree, in a subprocess, in the same run), wall time with compilation, as a user sees it.
Checks beside the times:
- node accuracy of the current 256 MB table: 20,000 nodes against a fresh 256-step float64
  solve (the target: within 1e-5 deg);
- agreement with the baseline: the largest node difference of the 16 MB tables (psi, gamma),
  so that a faster build is not a different table.

Writes benchmarks/results/table_build.{json,md,png}.
Usage: python benchmarks/table_build.py [--quick] [--baselines REV ...]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bhlut  # noqa: E402
from bhlut.mesh import split_for_memory  # noqa: E402
from common import RESULTS, run_at_revision, write  # noqa: E402

COMPARE_MB = 16


def build_once(mb: int, save: str | None = None) -> dict:
    grid = split_for_memory(mb << 20)
    t0 = time.perf_counter()
    tab = bhlut.build(grid, orders=(1,), progress=False)
    seconds = time.perf_counter() - t0
    if save:
        np.save(save, tab.data[1])
    return {"mb": mb, "grid": list(grid), "nodes": grid.nodes, "seconds": seconds}


def node_accuracy(tab, n=20_000, seed=3) -> dict:
    rng = np.random.default_rng(seed)
    grid = tab.layer(1).grid
    iv = rng.integers(0, grid.nv, 20)
    lay = tab.layer(1)
    nodes = [np.asarray(a, np.float64).ravel() for a in lay.nodes(iv)]
    v, p, t, u, _ = nodes
    pick = rng.choice(v.size, n, replace=False)
    sel = pick[(p[pick] <= 1000) & (u[pick] > 0)]
    ref = bhlut.solve(v[sel], p[sel], t[sel], 1, dtype="float64", steps=256)
    got = tab.data[1][iv].reshape(-1, 4)[sel].astype(np.float64)
    psi = got[:, 0] + np.asarray(lay.base.at_nodes(*(a[sel] for a in nodes)))  # stored - base
    return {"nodes": int(sel.size),
            "psi_max_deg": float(np.degrees(np.max(np.abs(psi - np.asarray(ref.psi))))),
            "gamma_max_deg": float(np.degrees(np.max(np.abs(got[:, 1] - np.asarray(ref.gamma)))))}


def agreement(a, b, rev: str) -> dict:
    """The largest differences between two tables' stored texels (float32), in degrees and in
    units in the last place of the stored values, and how many nodes differ at all."""
    ulp = np.abs(a - b) / np.spacing(np.maximum(np.abs(a), np.abs(b)))
    return {"mb": COMPARE_MB, "baseline": rev,
            "psi_max_deg": float(np.degrees(np.max(np.abs(a[..., 0] - b[..., 0])))),
            "gamma_max_deg": float(np.degrees(np.max(np.abs(a[..., 1] - b[..., 1])))),
            "d_max_rel": float(np.max(np.abs(a[..., 2] - b[..., 2]) / np.maximum(b[..., 2], 1e-3))),
            "max_ulps": [float(x) for x in ulp.reshape(-1, 4).max(0)],
            "nodes_differing": int(np.sum(np.any((a != b).reshape(-1, 4), axis=1))),
            "nodes": int(a.size // 4)}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="sizes up to 16 MB")
    ap.add_argument("--baselines", nargs="+", default=["c8db066", "b99e1d6"],
                    help="git revisions built beside the current code")
    ap.add_argument("--build-json", type=int, metavar="MB", help=argparse.SUPPRESS)
    ap.add_argument("--save", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.build_json:
        print(json.dumps(build_once(args.build_json, args.save)))
        return
    sizes = [1, 4, 16] if args.quick else [1, 4, 16, 64, 256]
    tmp = Path(tempfile.mkdtemp())
    rows = []
    for mb in sizes:
        save = (lambda tag: ["--save", str(tmp / f"{tag}{mb}.npy")] if mb == COMPARE_MB else [])
        base = {rev: run_at_revision(rev, ["table_build.py", "--build-json", str(mb),
                                           *save(rev)])["seconds"] for rev in args.baselines}
        cur = run_at_revision(None, ["table_build.py", "--build-json", str(mb), *save("cur")])
        rows.append({**cur, "baseline_seconds": base})
        print(rows[-1], flush=True)
    a = np.load(tmp / f"cur{COMPARE_MB}.npy")
    b = np.load(tmp / f"{args.baselines[0]}{COMPARE_MB}.npy")
    agree = agreement(a, b, args.baselines[0])
    acc = node_accuracy(bhlut.build(split_for_memory(max(sizes) << 20), orders=(1,),
                                    progress=False))
    print(agree, acc, flush=True)
    report(args.baselines, rows, acc, agree)


def report(revs, rows, acc, agree) -> None:
    """Write benchmarks/results/table_build.{json,md,png}."""
    big = rows[-1]["mb"]
    md = ["# Table build time against size", "",
          "Order-1 tables, float64-accurate nodes, default split; wall time of the build with "
          "its compilations, each build in a fresh process; beside it the package at "
          + ", ".join(f"`{r}`" for r in revs) + ", built in the same run.", "",
          "| MB | grid (nv, nu, nt) | nodes | build s | "
          + " | ".join(f"`{r}` s" for r in revs) + " | speed-up on " + f"`{revs[-1]}` | nodes/s |",
          "|---|---|---|---|" + "---|" * len(revs) + "---|---|"]
    for r in rows:
        md.append(f"| {r['mb']} | {tuple(r['grid'])} | {r['nodes']:,} | {r['seconds']:.1f} | "
                  + " | ".join(f"{r['baseline_seconds'][v]:.1f}" for v in revs)
                  + f" | {r['baseline_seconds'][revs[-1]] / r['seconds']:.2f} | "
                  f"{r['nodes'] / r['seconds']:,.0f} |")
    md += ["", f"Node accuracy of the {big} MB table ({acc['nodes']} nodes against a 256-step "
           f"float64 solve): psi max {acc['psi_max_deg']:.2e} deg, gamma max "
           f"{acc['gamma_max_deg']:.2e} deg (target 1e-5 deg).", "",
           f"Agreement with the `{revs[0]}` {COMPARE_MB} MB table, every node (stored float32 "
           f"texels): {agree['nodes_differing']:,} of {agree['nodes']:,} nodes differ at all; "
           f"psi max {agree['psi_max_deg']:.2e} deg, gamma max {agree['gamma_max_deg']:.2e} deg, "
           f"d max relative {agree['d_max_rel']:.1e}; in units in the last place of the stored "
           "values (psi, gamma, d, e): " + ", ".join(f"{u:g}" for u in agree["max_ulps"])
           + " (psi is stored minus its base, so its ulps are those of a small number).", "",
           "![build time against size](table_build.png)",
           "", "Reproduce: `.venv/bin/python benchmarks/table_build.py`", ""]
    write("table_build", {"baselines": revs, "rows": rows, "node_accuracy": acc,
                          "agreement": agree}, "\n".join(md))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    n = [r["nodes"] for r in rows]
    ax.loglog(n, [r["seconds"] for r in rows], "o-", label="current")
    for rev, mark in zip(revs, "sd^v"):
        ax.loglog(n, [r["baseline_seconds"][rev] for r in rows], mark + "--", label=rev)
    ax.loglog(n, [30 * x / n[-1] for x in n], ":", color="gray", label="linear, 30 s at 2^24")
    ax.set_xlabel("nodes (order 1)")
    ax.set_ylabel("build time (s, wall, with compilation)")
    ax.set_title("Table build time against size (2-core CPU)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(RESULTS / "table_build.png", dpi=120)


if __name__ == "__main__":
    main()
