"""The lensed sky: the sky table's accuracy against the closed form, its build time, and the
background pass's frame time per sky kind.

Accuracy: the table lookup (the renderer's float32 bilinear interpolation, `SkyTable.sample`,
tested equal to the GLSL twin) against the elliptic-integral closed form (tests/reference.py:
Carlson R_F, no bhlut code) on held-out samples of the target region, v log-uniform in
[1.001, 1000] and psi - psi_c log-uniform from 1e-4 rad to pi - psi_c, at the renderer's float32
inputs; the maximum then pushed up by a Nelder-Mead search from the 20 worst samples. Also the
build's float64 nodes (the RK4 quadrature) against the same closed form.

    python benchmarks/sky.py [--samples 40000]

Writes benchmarks/results/sky.json, .md and .png (the swept angle against psi - psi_c).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from common import RESULTS, write  # noqa: E402
from test_sky import closed_sweep, region  # noqa: E402

import jax.numpy as jnp  # noqa: E402
from scipy.optimize import minimize  # noqa: E402

from bhlut import sky_table as sky  # noqa: E402
from bhlut.constants import SKY_NV, SKY_NX, SKY_STEPS  # noqa: E402

BANDS = [(1.001, 1.01), (1.01, 1.5), (1.5, 3.0), (3.0, 10.0), (10.0, 100.0), (100.0, 1000.0)]


def lookup_error(tab, v, psi):
    return np.degrees(np.abs(tab.sample(v, psi) - closed_sweep(v, psi)))


def local_search(tab, v, psi, worst):
    """Nelder-Mead on (log(v - 1), log(psi - psi_c)) from each worst sample, inside the region."""
    def neg(z):
        vv = 1.0 + np.exp(z[0])
        bc = float(sky.edge_beta(jnp.asarray(vv)))
        dp = np.exp(z[1])
        if not (1.001 <= vv <= 1000.0 and 1e-4 <= dp <= bc):
            return 0.0
        vv = np.float64(np.float32(vv))
        ps = np.pi - np.float64(np.float32(bc - dp))
        return -float(lookup_error(tab, np.array([vv]), np.array([ps]))[0])

    best = (0.0, None)
    for i in worst:
        bc = float(sky.edge_beta(jnp.asarray(v[i])))
        z0 = np.array([np.log(v[i] - 1.0), np.log(psi[i] - (np.pi - bc))])
        r = minimize(neg, z0, method="Nelder-Mead",
                     options={"maxfev": 120,
                              "initial_simplex": z0 + [[0, 0], [0.01, 0], [0, 0.01]]})
        if -r.fun > best[0]:
            best = (-r.fun, (1.0 + float(np.exp(r.x[0])), float(np.exp(r.x[1]))))
    return best


def background_fps(frames=20):
    from bhlut import store
    from bhlut import domain
    from renderer.camera import looking_at
    from renderer.pipeline import Renderer
    from renderer.sky import Sky

    size = (800, 600)
    r = Renderer(store.table(domain.default_layers(), quiet=True), size)
    cam = looking_at((0.0, 2.0, -25.0), fov_deg=40.0, size=size)
    h, w = 512, 1024
    yy, xx = np.mgrid[0:h, 0:w]
    image = np.stack([xx * 255 // w, yy * 255 // h, ((xx // 64 + yy // 64) % 2) * 200],
                     -1).astype(np.uint8)
    out = {}
    for kind in ("none", "grid", "stars", "image"):
        s = Sky(kind, image if kind == "image" else None)
        r.render(cam, [], sky=s, read=False)
        best = []
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(frames):
                r.render(cam, [], sky=s, read=False)
            best.append((time.perf_counter() - t0) / frames)
        out[kind] = 1.0 / min(best)
    return out


def plot(tab, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    dp = np.logspace(-6, 0.4, 400)
    for v in (1.01, 1.5, 3.0, 10.0, 100.0, 1000.0):
        bc = float(sky.edge_beta(jnp.asarray(v)))
        d = dp[dp < bc]
        psi = np.pi - bc + d
        ax.plot(d, tab.sample(np.full_like(d, v), psi), label=f"v = {v:g}")
        ds = np.logspace(-5.5, np.log10(bc) - 0.01, 9)
        ax.plot(ds, closed_sweep(np.full_like(ds, v), np.pi - bc + ds), "k.", ms=3)
    ax.set_xscale("log")
    ax.set_xlabel("psi - psi_c (rad)")
    ax.set_ylabel("swept angle (rad)")
    ax.set_title("Sky table (lines) against the closed form (dots)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=40000)
    args = ap.parse_args()
    t0 = time.perf_counter()
    tab = sky.build()
    build_s = time.perf_counter() - t0
    v, psi = region(args.samples, 21)
    err = lookup_error(tab, v, psi)
    node = np.degrees(np.abs(np.asarray(sky.sweep(v, psi)) - closed_sweep(v, psi)))
    worst = np.argsort(-err)[:20]
    searched, where = local_search(tab, v, psi, worst)
    bands = []
    for lo, hi in BANDS:
        m = (v >= lo) & (v < hi)
        bands.append({"v": [lo, hi], "samples": int(m.sum()), "max_deg": float(err[m].max()),
                      "p99_deg": float(np.quantile(err[m], 0.99))})
    fps = background_fps()
    plot(tab, RESULTS / "sky.png")
    payload = {"grid": [int(SKY_NV), int(SKY_NX)], "rk4_steps_a_segment": int(SKY_STEPS),
               "build_s": build_s, "samples": int(args.samples),
               "lookup_max_deg": float(err.max()), "lookup_max_after_search_deg": searched,
               "search_worst_at": where, "node_max_deg": float(node.max()), "bands": bands,
               "background_fps_800x600": fps, "target_deg": 0.02}
    md = ["# Lensed sky: table accuracy and the background pass", "",
          f"Table {SKY_NV} x {SKY_NX} (log(v - 1) x log(psi - psi_c)), float32, "
          f"{tab.data.nbytes / 2**20:.1f} MB; built in {build_s:.1f} s ({SKY_NV * SKY_NX:,} "
          f"nodes, float64 RK4, {SKY_STEPS} steps a segment).", "",
          f"Lookup against the closed form, {args.samples:,} held-out samples of v in "
          f"[1.001, 1000], psi - psi_c in [1e-4, pi - psi_c] (float32 inputs): max "
          f"{err.max():.4f} deg, after a local search from the 20 worst {searched:.4f} deg "
          f"(target 0.02 deg). Nodes (float64 quadrature) against the closed form: max "
          f"{node.max():.2e} deg.", "",
          "| v | samples | max (deg) | 99th pct (deg) |", "|---|---|---|---|"]
    md += [f"| {b['v'][0]:g}-{b['v'][1]:g} | {b['samples']} | {b['max_deg']:.4f} | "
           f"{b['p99_deg']:.4f} |" for b in bands]
    md += ["", "Background pass alone, 800x600, llvmpipe (frames a second, best of 3 x 20): "
           + ", ".join(f"{k} {val:.0f}" for k, val in fps.items()) + ".", "",
           "![swept angle](sky.png)", ""]
    write("sky", payload, "\n".join(md))
    print("\n".join(md))


if __name__ == "__main__":
    main()
