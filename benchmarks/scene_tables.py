"""Scene tables against the general table at equal memory, over four domains and
the demo scene's own.

For each domain (viewer radii, vertex radii) and memory (4, 16, 64 MB an order): the general 3D
table on the shipped meshes, and the scene table `bhlut.domain` chooses for it (a viewer
slice for a single radius, else a slab over the viewer range of the same memory, its split
searched and order 1's warps scanned on training samples of the domain). Errors: psi against
the float64
solver over held-out samples of the domain (v, p log-uniform, theta uniform; seed 7, never
seen by an optimiser), max and mean, and the max raised by a local ascent from the 32 worst
(`bhlut.accuracy.ascend`); build seconds (the scene table's on an empty store: the slab search
with its warp scan, `bhlut.domain.search_slab`, and the build).
Writes benchmarks/results/scene_tables.{json,md,png}.
Usage: python benchmarks/scene_tables.py [--sizes 4,16,64] [--samples 200000]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bhlut import accuracy  # noqa: E402
from bhlut.builder import build_layers  # noqa: E402
from common import RESULTS, write  # noqa: E402

DOMAINS = {
    "fly-in": ((2.0, 30.0), (1.05, 30.0)),
    "near the horizon": ((1.1, 3.0), (1.05, 10.0)),
    "demo viewer": ((25.08, 25.08), (4.0, 12.0)),
    "far": ((50.0, 1000.0), (1.05, 1000.0)),
    "demo scene": ((25.0798724, 25.0798724), (6.54398, 9.45602)),
}


@contextlib.contextmanager
def fresh_store():
    """An empty store for the block (`BHLUT_CACHE_DIR` on a temporary folder)."""
    old = os.environ.get("BHLUT_CACHE_DIR")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["BHLUT_CACHE_DIR"] = tmp
        try:
            yield
        finally:
            if old is None:
                os.environ.pop("BHLUT_CACHE_DIR")
            else:
                os.environ["BHLUT_CACHE_DIR"] = old


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="4,16,64")
    ap.add_argument("--samples", type=int, default=200_000)
    ap.add_argument("--orders", default="1,2")
    args = ap.parse_args(argv)
    from bhlut import domain

    sizes = [int(x) for x in args.sizes.split(",")]
    orders = tuple(int(o) for o in args.orders.split(","))
    rows, general = [], {}
    for mb in sizes:
        t0 = time.perf_counter()
        general[mb] = (build_layers(domain.default_layers(mb << 20, orders),
                                    progress=False), time.perf_counter() - t0)
        for name, (viewer, vertex) in DOMAINS.items():
            dom = domain.Domain(viewer, vertex, orders)
            with fresh_store():   # what a user waits for the first time: search and build
                t0 = time.perf_counter()
                scene = build_layers(domain.scene_layers(
                    domain.default_layers(mb << 20, orders), dom), progress=False)
                secs = time.perf_counter() - t0
            box = accuracy.Box(viewer, vertex)
            for order in orders:
                for kind, (tab, build_s) in (("general", general[mb]), ("scene", (scene, secs))):
                    e = accuracy.evaluate(tab, box, args.samples, order,
                                          seed=accuracy.HELD_OUT_SEED, progress=False,
                                          ascend_from=32)
                    lay = tab.layer(order)
                    rows.append({"domain": name, "memory_mb": mb, "order": order, "table": kind,
                                 "shape": tab.shape, "grid": list(lay.grid),
                                 "viewer_range": list(lay.viewer), "build_seconds": build_s,
                                 **{k: e[k] for k in ("psi_max_deg", "psi_mean_deg",
                                                      "psi_max_ascended_deg", "ascended_at",
                                                      "samples", "seed")}})
                    print(f"{name} {mb} MB order {order} {kind}: max {e['psi_max_deg']:.4g} / "
                          f"ascended {e['psi_max_ascended_deg']:.4g} deg, mean "
                          f"{e['psi_mean_deg']:.3g}", flush=True)
    lines = ["# Scene tables against the general table", "",
             f"psi error in degrees against the float64 solver, {args.samples:,} held-out "
             "samples a domain (v, p log-uniform in the domain, theta uniform; seed 7), the max "
             "also raised by a local ascent from the 32 worst; general: the shipped 3D meshes; "
             "scene: the viewer slice (single radius) or slab (viewer range) of the same "
             "memory an order (its split searched and order 1's warps scanned on "
             "training samples of the domain, one per five nodes up to 50,000, seed 2014); "
             "the scene table's build seconds on an empty store (search, scan and build).", "",
             "| domain | v | p | MB | order | general max / ascended / mean | scene max / "
             "ascended / mean | scene table | build s (general / scene) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, (viewer, vertex) in DOMAINS.items():
        for mb in sizes:
            for order in orders:
                g, s = (next(r for r in rows if r["domain"] == name and r["memory_mb"] == mb
                             and r["order"] == order and r["table"] == k)
                        for k in ("general", "scene"))

                def f(r):
                    return (f"{r['psi_max_deg']:.4g} / {r['psi_max_ascended_deg']:.4g} / "
                            f"{r['psi_mean_deg']:.3g}")

                lines.append(f"| {name} | {viewer[0]:g}-{viewer[1]:g} | {vertex[0]:g}-"
                             f"{vertex[1]:g} | {mb} | {order} | {f(g)} | {f(s)} | {s['shape']} "
                             f"{'x'.join(map(str, s['grid']))} | {g['build_seconds']:.0f} / "
                             f"{s['build_seconds']:.0f} |")
    plot(rows, sizes, orders, RESULTS / "scene_tables.png")
    lines += ["", "![scene tables](scene_tables.png)", ""]
    write("scene_tables", {"rows": rows, "sizes_mb": sizes}, "\n".join(lines) + "\n")
    return 0


def plot(rows, sizes, orders, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(orders), figsize=(6 * len(orders), 4.2), squeeze=False)
    for ax, order in zip(axes[0], orders):
        for i, name in enumerate(DOMAINS):
            for kind, style in (("general", "--"), ("scene", "-")):
                ys = [next(r["psi_max_ascended_deg"] for r in rows if r["domain"] == name and
                           r["memory_mb"] == mb and r["order"] == order and r["table"] == kind)
                      for mb in sizes]
                ax.plot(sizes, ys, style, marker="o", color=f"C{i}",
                        label=f"{name} ({kind})" if order == orders[0] else None)
        ax.axhline(0.02, color="grey", lw=0.8)
        ax.set(xscale="log", yscale="log", xlabel="MB an order",
               ylabel="max psi error, ascended (deg)", title=f"order {order}")
        ax.set_xticks(sizes, [str(s) for s in sizes])
    fig.legend(loc="lower center", ncol=5, fontsize=7)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
