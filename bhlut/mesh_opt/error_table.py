"""The error table (the paper's Table 2, reproduced and beaten): optimise, build, measure.

For each memory (per order) the split and the density are chosen to minimise the max psi error
of the paper's protocol: at the smallest memory a search over nine splits, then `optimize`; at
each doubling the three one-bit refinements of the previous split are measured and the best is
optimised further (up to `optimize_max_mb`; 8 MB: in a run with it at 64 MB the gradient
stage lowered the 1M samples' max by 10% at 4 MB and by at most 1% from 16 MB on for order
1, at the price of three table builds a size, 5.4 min of 36), starting from the previous
size's mesh (past it the previous size's mesh is used). Past
`search_max_mb` the split grows by repeating the last three refinement choices and the mesh is
transferred unchanged. Search and optimisation use the first `n_opt` of the protocol's samples;
every reported error is measured on the real table at the real size over all `n_eval` samples,
for the paper's protocol and the log-uniform one.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import accuracy
from ..constants import NODE_BYTES
from ..meshfile import mesh_doc, start_mesh
from ..builder import build
from .optimize import candidate_splits, optimize, refine, search_split

# Table 2 of the paper: memory (MB) -> (primary max, primary mean, secondary max, secondary mean)
PAPER = {4: (4.658, 0.234, 0.044, 0.005), 8: (3.660, 0.034, 0.041, 0.004),
         16: (1.630, 0.026, 0.033, 0.004), 32: (1.630, 0.018, 0.029, 0.002),
         64: (0.782, 0.008, None, None), 128: (0.663, 0.007, None, None),
         256: (0.375, 0.005, None, None), 512: (0.226, 0.002, None, None)}


def opt_data(order: int, n_opt: int, n_eval: int):
    """The first n_opt samples of the paper protocol's n_eval, with their true psi."""
    ref = accuracy.truth("paper", n_eval, order)[:n_opt, 0]
    v, p, theta = (x[:n_opt] for x in accuracy.samples("paper", n_eval))
    return v, p, theta, ref


def run(sizes_mb=(4, 8, 16, 32, 64, 128, 256, 512), orders=(1, 2), *, secondary_max_mb=32,
        n_eval=5_000_000, n_opt=1_000_000, optimize_max_mb=8, search_max_mb=64, outer=4,
        start=None, scan_orders=(2,), progress=True, log=print) -> list:
    """Rows of the error table (dicts), one per order and memory; see the module doc. For the
    orders in `scan_orders` the smallest memory's optimisation begins with the coarse scan of
    each density parameter (`optimize(scan=True)`: 16 builds, cheap for order 2, whose max
    error is flat to gradient steps there)."""
    rows = []
    for order in orders:
        data = opt_data(order, n_opt, n_eval)
        grid, params, choices = None, start or start_mesh(order), []
        for mb in sizes_mb:
            if order == 2 and mb > secondary_max_mb:
                continue
            bits = int(round(math.log2(mb * 2**20 / NODE_BYTES)))
            t0 = time.perf_counter()
            table, searched = None, []
            if grid is None:
                grid, table, searched = search_split(candidate_splits(bits), order, data, params)
            elif mb <= search_max_mb:
                new, table, searched = search_split(refine(grid), order, data, params)
                choices.append([a != b for a, b in zip(new, grid)].index(True))
                grid = new
            else:
                axis = choices[-3] if len(choices) >= 3 else choices[-1] if choices else 2
                choices.append(axis)
                grid = refine(grid)[axis]
            history = []
            if mb <= optimize_max_mb:
                res = optimize(grid, order, data, params, outer=outer, table=table,
                               scan=order in scan_orders and mb == sizes_mb[0])
                params, table, history = res.params, res.table, res.history
            opt_s = time.perf_counter() - t0
            if table is None:
                table = build(grid, params, (order,), progress=progress)
            build_s = float(table.info["build_seconds"])
            ev = {p: accuracy.evaluate(table, p, n_eval, order, progress=progress)
                  for p in ("paper", "log")}
            paper = PAPER.get(mb, (None,) * 4)[2 * (order - 1):2 * order]
            row = {"order": order, "memory_mb": mb, "grid": list(grid),
                   "mesh": {k: float(x) for k, x in params._asdict().items()},
                   "psi_max_deg": ev["paper"]["psi_max_deg"],
                   "psi_mean_deg": ev["paper"]["psi_mean_deg"],
                   "log_psi_max_deg": ev["log"]["psi_max_deg"],
                   "log_psi_mean_deg": ev["log"]["psi_mean_deg"],
                   "paper_max_deg": paper[0], "paper_mean_deg": paper[1],
                   "build_seconds": build_s, "optimise_seconds": opt_s,
                   "split_search": searched, "history": history}
            rows.append(row)
            if log is not None:
                log(f"order {order} {mb:g} MB grid {tuple(grid)}: max {row['psi_max_deg']:.4g} "
                    f"mean {row['psi_mean_deg']:.4g} deg (paper {paper[0]} / {paper[1]}); "
                    f"log max {row['log_psi_max_deg']:.4g}; build {build_s:.0f} s, "
                    f"search+optimise {opt_s:.0f} s")
            del table
    return rows


def shipped_meshes(rows) -> dict:
    """The shipped-mesh document (bhlut/data/meshes.json) of the error table's rows."""
    from ..mesh import Grid, MeshParams

    return {"format": "bhlut-meshes", "version": 1, "meshes": [
        mesh_doc(Grid(*r["grid"]), MeshParams(**r["mesh"]), r["order"],
                 objective={"psi_max_deg": r["psi_max_deg"], "psi_mean_deg": r["psi_mean_deg"],
                            "samples": "5M paper protocol"})
        for r in rows]}


def markdown(rows, title="Error table") -> str:
    lines = [f"# {title}", "",
             "psi interpolation error through the real lookup (Table.sample = the shader path), "
             "degrees; paper's protocol (5M samples) and the log-uniform protocol; paper's "
             "Table 2 beside ours.", "",
             "| order | MB | split | max | paper max | mean | paper mean | log max | log mean "
             "| build s | search+opt s |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        def f(x):
            return "-" if x is None else f"{x:.4g}"
        lines.append(f"| {r['order']} | {r['memory_mb']} | {'x'.join(map(str, r['grid']))} | "
                     f"{f(r['psi_max_deg'])} | {f(r['paper_max_deg'])} | {f(r['psi_mean_deg'])} | "
                     f"{f(r['paper_mean_deg'])} | {f(r['log_psi_max_deg'])} | "
                     f"{f(r['log_psi_mean_deg'])} | {r['build_seconds']:.0f} | "
                     f"{r['optimise_seconds']:.0f} |")
    return "\n".join(lines) + "\n"


def plot(rows, path) -> None:
    from matplotlib.figure import Figure   # (no pyplot: no global backend)

    fig = Figure(figsize=(10, 4))
    axes = fig.subplots(1, 2, sharex=True)
    for ax, order in zip(axes, (1, 2)):
        rs = [r for r in rows if r["order"] == order]
        if not rs:
            ax.set_visible(False)
            continue
        mb = np.array([r["memory_mb"] for r in rs])
        for key, pkey, lab in (("psi_max_deg", "paper_max_deg", "max"),
                               ("psi_mean_deg", "paper_mean_deg", "mean")):
            line, = ax.loglog(mb, [r[key] for r in rs], "o-", label=f"bhlut {lab}")
            pm = [(m, r[pkey]) for m, r in zip(mb, rs) if r[pkey] is not None]
            if pm:
                ax.loglog(*zip(*pm), "s--", color=line.get_color(), alpha=0.6,
                          label=f"paper {lab}")
        ax.axhline(0.02, color="grey", lw=0.8, ls=":", label="0.02 deg visual threshold")
        ax.set_xlabel("table memory per order (MB)")
        ax.set_ylabel("psi error (deg)")
        ax.set_title(f"{'primary' if order == 1 else 'secondary'} rays (paper protocol)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
