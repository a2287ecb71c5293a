"""The paper's Table 3: frame rate of the built-in models orbiting the hole, 800x600, both ray
orders, averaged over one orbit; the peer's scene; and where a frame's time goes, pass by pass.

Writes benchmarks/results/render_fps.json and .md. Run: .venv/bin/python benchmarks/render_fps.py
(--frames N per orbit, default 48; --quick: 12 frames, Apollo only).

Frame time: from the first command of a frame to the finished frame (glFinish), as an
on-screen renderer presents it; the image read-back that `bhlut render` adds is reported apart.
This machine is shared and noisy (the same configuration measured 17 and 20 fps in two runs),
so each orbit is run `--repeats` times (default 3): the table shows the best orbit and every
orbit's figure is in the JSON.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import write  # noqa: E402

PAPER = {"apollo": {"vertices": 4594, "triangles": 9100, "fps": 17.5},
         "shuttle": {"vertices": 28318, "triangles": 27096, "fps": 6.9}}
# GRPolyRen (Mueller, Schulz, Weiskopf 2022) on this machine's llvmpipe at 800x600, measured by
# the scene's author in the same hour as our figures then (its UV sphere has 1,224 triangles)
PEER_FPS = {180: 4.74, 170: 13.2, 144: 76.6}


def peer_scene(alpha_deg: float):
    """The peer's scene in our units: observer at (20, 0, 0) looking at the hole, up +z,
    horizontal field 25.2 deg, 800x600; a sphere of radius 0.5 at 3 (cos a, sin a, 0); both
    orders (alpha = 180: behind the hole, the Einstein ring)."""
    from renderer import scene as scene_mod

    a = np.radians(alpha_deg)
    return scene_mod.from_dict(
        {"observer": {"position": [20.0, 0.0, 0.0], "look_at": [0.0, 0.0, 0.0],
                      "up": [0.0, 0.0, 1.0], "fov": 25.2, "size": [800, 600]},
         "objects": [{"model": "sphere", "scale": 0.5,
                      "position": [3 * float(np.cos(a)), 3 * float(np.sin(a)), 0.0]}]},
        source=f"peer scene, alpha = {alpha_deg:g} deg")


def pass_profile(sr, frames: int) -> dict:
    """ms per pass (GL timer queries), mean over the orbit's frames."""
    out = {}
    times = sr.times(frames)
    for t in times:
        for k, ms in sr.frame(float(t), read=False, profile=True).profile.items():
            out[k] = out.get(k, 0.0) + ms / len(times)
    return out


def best_orbit(sr, frames: int, repeats: int) -> dict:
    runs = [orbit(sr, frames) for _ in range(repeats)]
    best = max(runs, key=lambda r: r["fps"])
    return {**best, "fps_all_orbits": [r["fps"] for r in runs]}


def orbit(sr, frames: int, read: bool = False) -> dict:
    """`bhlut render`'s summary of one orbit, with the frame-time spread and per-frame counts."""
    from renderer.commands import summary

    times = sr.times(frames)
    sr.frame(float(times[0]), read=read)   # first use of each program, not counted
    rendered = [sr.frame(float(t), read=read, stats=True) for t in times]
    secs = np.array([f.seconds for f in rendered])
    s = summary(sr, rendered)
    return {**s, "ms_mean": s["ms_per_frame"], "ms_median": float(1e3 * np.median(secs)),
            "ms_max": float(1e3 * secs.max()),
            "drawn_triangles_per_s": s["source_triangles_per_s"] * len(sr.orders),
            "generated_per_frame": sum(f.stats["sub_drawn"] for f in rendered) / len(rendered),
            "generated_dropped_per_frame": s["generated_dropped"] / len(rendered)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    frames = 12 if args.quick else args.frames
    repeats = 1 if args.quick else args.repeats
    from renderer import scene as scene_mod
    from renderer.gl import create_context
    from renderer.render import SceneRenderer

    ctx = create_context()
    rows = []
    names = ["apollo"] if args.quick else ["apollo", "shuttle", "demo"]
    for name in names:
        for orders in ((1, 2), (1,)) if name != "demo" else ((1, 2),):
            # "demo": make demo's scene, the model round an accretion disc before a star sky
            sc = scene_mod.demo_scene() if name == "demo" else scene_mod.load(name)
            sc.orders = orders
            t0 = time.perf_counter()
            sr = SceneRenderer(sc, ctx=ctx, quiet=True)
            setup = time.perf_counter() - t0
            r = best_orbit(sr, frames, repeats)
            rb = orbit(sr, frames, read=True)
            r.update(model=name, orders=list(orders), vertices=sr.vertices,
                     triangles=sr.triangles, setup_seconds=setup,
                     fps_with_readback=rb["fps"], size=list(sc.camera.size))
            r["profile_ms"] = pass_profile(sr, frames)
            rows.append(r)
            print(f"{name} orders {orders}: {r['fps']:.1f} fps ({r['ms_mean']:.1f} ms mean, "
                  f"{r['ms_max']:.0f} ms max), {r['source_triangles_per_s'] / 1e6:.2f} M source "
                  f"triangles/s, tessellated {100 * r['tessellated_share']:.2f}%", flush=True)
    peers = []
    for alpha in () if args.quick else (180, 170, 144):
        sr = SceneRenderer(peer_scene(alpha), ctx=ctx, quiet=True)
        r = best_orbit(sr, frames, repeats)
        r.update(alpha_deg=alpha, peer_fps=PEER_FPS[alpha], triangles=sr.triangles,
                 profile_ms=pass_profile(sr, frames))
        peers.append(r)
        print(f"peer scene alpha {alpha}: {r['fps']:.1f} fps (peer {PEER_FPS[alpha]})",
              flush=True)
    payload = {"frames_per_orbit": frames, "repeats": repeats, "paper": PAPER, "rows": rows,
               "peer": peers,
               "renderer": ctx.info["GL_RENDERER"], "gl_version": ctx.info["GL_VERSION"]}
    write("render_fps", payload, markdown(payload))
    return 0


def markdown(p) -> str:
    lines = [
        "# Render frame rate (the paper's Table 3)",
        "",
        f"Renderer: {p['renderer']} ({p['gl_version']}); 800x600; the model on the demo orbit "
        f"(r = 8, period 100.5 coordinate time, passing behind the hole), viewer at r = 25.1, "
        f"{p['frames_per_orbit']} frames over one orbit, best of {p['repeats']} orbits (all in "
        "the JSON: the machine is shared and noisy); frame time to the finished frame "
        "(glFinish), read-back apart. Table: the shipped 4 MB meshes solved at the viewer's "
        "distance (a viewer slice from the store, built once before the orbit).",
        "",
        "| model | orders | vertices | triangles | fps (ours) | fps (paper, 2014 GPU) | "
        "fps with read-back | M source tri/s | tessellated | mean depth | dropped | "
        "max frame ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in p["rows"]:
        pap = p["paper"].get(r["model"], {"fps": "-"})
        lines.append(
            f"| {r['model']} | {','.join(map(str, r['orders']))} | {r['vertices']} | "
            f"{r['triangles']} | {r['fps']:.1f} | "
            f"{pap['fps'] if len(r['orders']) == 2 else '-'} "
            f"| {r['fps_with_readback']:.1f} | {r['source_triangles_per_s'] / 1e6:.2f} | "
            f"{100 * r['tessellated_share']:.2f}% | {r['mean_depth']:.2f} | "
            f"{100 * r['dropped_share']:.3f}% | {r['ms_max']:.0f} |")
    lines += ["", "Paper's models: Apollo 4,594 vertices / 9,100 polygons, shuttle 28,318 / "
              "27,096 (ours are procedural with about the same counts). demo: `make demo`'s "
              "scene, the Apollo-like model orbiting a Novikov-Thorne disc (beaming g^4) before "
              "the lensed star sky (target: 20 fps).", "",
              "## The peer's scene", "",
              "GRPolyRen's scene (observer at r = 20, a sphere of radius 0.5 at r = 3, angle "
              "alpha from the far axis through the hole, 25.2 deg field, 800x600, both orders); "
              "the peer's figures were measured on this machine's llvmpipe by the scene's author "
              "(not in this run). Target: twice the peer.", "",
              "| alpha (deg) | triangles | fps (ours) | fps (peer) | ratio | target |",
              "|---|---|---|---|---|---|"]
    for r in p.get("peer", []):
        lines.append(f"| {r['alpha_deg']} | {r['triangles']} | {r['fps']:.1f} | "
                     f"{r['peer_fps']} | {r['fps'] / r['peer_fps']:.2f} | "
                     f"{2 * r['peer_fps']:.1f} |")
    lines += ["", "## Where a frame's time goes (ms a pass, mean over the orbit)", "",
              "`render(profile=True)`: the wall time of each pass with the GL pipeline drained "
              "(glFinish) before and after it (llvmpipe's timer queries time the submission, "
              "not the deferred rasterisation). The drains make these frames slower than the "
              "ones above; the split, not the sum, is the point.", ""]
    prof_rows = [(f"{r['model']} {','.join(map(str, r['orders']))}", r["profile_ms"])
                 for r in p["rows"]] + [(f"peer {r['alpha_deg']}", r["profile_ms"])
                                        for r in p.get("peer", [])]
    names = sorted({k for _, pr in prof_rows for k in pr})
    lines += ["| pass | " + " | ".join(n for n, _ in prof_rows) + " |",
              "|---" * (len(prof_rows) + 1) + "|"]
    for k in names:
        lines.append(f"| {k} | " + " | ".join(f"{pr.get(k, 0.0):.2f}" for _, pr in prof_rows)
                     + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
