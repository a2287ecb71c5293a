"""Scene tables on domains nobody tuned for: random fly-ins, orbits and near-horizon domains.

Domains are drawn from a seeded generator (not chosen by hand): fly-ins (the observer's radii
from v_lo in [2, 5] to v_hi in [15, 40], the objects' from p_lo in [1.5, 6] over a span of
[3, 20]), orbits (one radius in [3, 30], objects as for a fly-in) and near-horizon domains (the
observer from 1 + [0.05, 0.3] to [2, 4], the objects from 1.05 to [5, 15]). For each, the scene
table `bhlut.domain` chooses (a viewer slice for an orbit, else a slab with its split
searched and order 1's warps scanned on the domain's training samples) at 4 MB an order for
the domains with v >= 2 and at 16 MB near the horizon, both orders. Its psi error against the
float64 solver over held-out samples of the domain (seed 7, never seen by a search or an
optimiser), the max raised by a local ascent from the 32 worst; outside the viewer's
neighbourhood (|P - V| >= 1e-3 v, `bhlut.accuracy.VIEWER_GAP`: float32 positions set the error
inside it), and separately inside it, in degrees and in pixels of an 800 px, 60 deg camera.

Writes benchmarks/results/scene_domains.{json,md}.
Usage: python benchmarks/scene_domains.py [--seed 35] [--samples 200000] [--fly-ins 3]
    [--orbits 2] [--near 2]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bhlut import accuracy  # noqa: E402
from bhlut.builder import build_layers  # noqa: E402
from common import write  # noqa: E402

TARGET_DEG = 0.02
PX_DEG = math.degrees(math.atan(math.tan(math.radians(30.0)) / 400.0))  # 1 px at the centre


def draw_domains(seed: int, fly_ins: int, orbits: int, near: int) -> list:
    """[(name, kind, viewer (lo, hi), vertex (lo, hi), memory MB)] from the seeded generator."""
    rng = np.random.default_rng(seed)
    out = []

    def objects():
        lo = rng.uniform(1.5, 6.0)
        return (round(lo, 3), round(lo + rng.uniform(3.0, 20.0), 3))

    for k in range(fly_ins):
        v = (round(rng.uniform(2.0, 5.0), 3), round(rng.uniform(15.0, 40.0), 3))
        out.append((f"fly-in {k + 1}", "fly-in", v, objects(), 4))
    for k in range(orbits):
        r = round(rng.uniform(3.0, 30.0), 3)
        out.append((f"orbit {k + 1}", "orbit", (r, r), objects(), 4))
    for k in range(near):
        v = (round(1.0 + rng.uniform(0.05, 0.3), 4), round(rng.uniform(2.0, 4.0), 3))
        out.append((f"near the horizon {k + 1}", "near", v, (1.05, round(rng.uniform(5, 15), 3)),
                    16))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=35)
    ap.add_argument("--samples", type=int, default=200_000)
    ap.add_argument("--fly-ins", type=int, default=3)
    ap.add_argument("--orbits", type=int, default=2)
    ap.add_argument("--near", type=int, default=2)
    args = ap.parse_args(argv)
    from bhlut import domain

    rows = []
    for name, kind, viewer, vertex, mb in draw_domains(args.seed, args.fly_ins, args.orbits,
                                                       args.near):
        dom = domain.Domain(viewer, vertex, (1, 2))
        t0 = time.perf_counter()
        layers = domain.scene_layers(domain.default_layers(mb << 20, (1, 2)), dom)
        table = build_layers(layers, progress=False)
        secs = time.perf_counter() - t0
        box = accuracy.Box(viewer, vertex)
        for order in (1, 2):
            e = accuracy.evaluate(table, box, args.samples, order, seed=accuracy.HELD_OUT_SEED,
                                  progress=False, ascend_from=32,
                                  viewer_gap=accuracy.VIEWER_GAP)
            lay = table.layer(order)
            near = e["near_viewer"]
            row = {"domain": name, "kind": kind, "viewer": list(viewer), "vertex": list(vertex),
                   "memory_mb": mb, "order": order, "shape": table.shape,
                   "grid": list(lay.grid), "build_seconds": secs,
                   **{k: e[k] for k in ("psi_max_deg", "psi_mean_deg", "psi_max_ascended_deg",
                                        "ascended_at", "samples", "seed")},
                   "near_viewer": near}
            rows.append(row)
            print(f"{name} v {viewer} p {vertex} {mb} MB order {order}: held-out max "
                  f"{e['psi_max_deg']:.4g}, ascended {e['psi_max_ascended_deg']:.4g} deg; "
                  f"near the viewer {near.get('psi_max_ascended_deg', 0.0):.3g} deg",
                  flush=True)
    lines = ["# Scene tables on random domains", "",
             f"Domains drawn by a seeded generator (seed {args.seed}; benchmarks/"
             "scene_domains.py says how); the scene table of each (a viewer slice for an orbit, "
             "else a slab) at 4 MB an order for v >= 2 and 16 MB near the horizon. psi error in "
             f"degrees against the float64 solver on {args.samples:,} held-out samples of the "
             "domain (seed 7), the max raised by a local ascent from the 32 worst, outside the "
             "viewer's neighbourhood |P - V| < 1e-3 v (float32 positions alone turn the "
             "direction to a vertex at its edge by up to 0.0034 deg); inside it, the ascended "
             f"max in degrees and in pixels of an 800 px, 60 deg camera (1 px = {PX_DEG:.4f} "
             f"deg at the centre). Target: {TARGET_DEG} deg.", "",
             "| domain | v | p | MB | order | table | held-out max | ascended max | mean | "
             "met | inside the neighbourhood: deg / px | build s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        near = r["near_viewer"].get("psi_max_ascended_deg", 0.0)
        lines.append(
            f"| {r['domain']} | {r['viewer'][0]:g}-{r['viewer'][1]:g} | {r['vertex'][0]:g}-"
            f"{r['vertex'][1]:g} | {r['memory_mb']} | {r['order']} | {r['shape'][0]} "
            f"{'x'.join(map(str, r['grid']))} | {r['psi_max_deg']:.4g} | "
            f"{r['psi_max_ascended_deg']:.4g} | {r['psi_mean_deg']:.3g} | "
            f"{'yes' if r['psi_max_ascended_deg'] <= TARGET_DEG else 'no'} | "
            f"{near:.3g} / {near / PX_DEG:.1f} | {r['build_seconds']:.0f} |")
    lines += ["", "Reproduce: `.venv/bin/python benchmarks/scene_domains.py`.", ""]
    write("scene_domains", {"seed": args.seed, "rows": rows, "target_deg": TARGET_DEG,
                            "viewer_gap": accuracy.VIEWER_GAP, "px_deg": PX_DEG},
          "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
