"""Frame rate of a moving observer against the static demo, in one run.

Three scenes with the Apollo-like model on the demo orbit (r = 8), 800x600, both ray orders,
48 frames each, best of 3 passes: the static demo (viewer at r = 25.1, its viewer slice), a
fly-in on a keyframed path from r = 30 to r = 2.5 (a 4 MB slab over the path's radii), and
the observer on a circular orbit at r = 6 (its radius is fixed: a viewer slice). Frame time to
the finished frame (glFinish), without read-back. Writes benchmarks/results/render_path.{json,md}.
Usage: python benchmarks/render_path.py [--frames 48] [--repeats 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import write  # noqa: E402

OBJECTS = [{"model": "apollo", "scale": 2.0, "orbit": {"radius": 8, "axis": [0, 1, 0]}}]
SCENES = {
    "static demo (r = 25.1)": {"observer": {"position": [0, 2, -25], "look_at": [0, 0, 0]}},
    "fly-in, r 30 -> 2.5 (path)": {"observer": {"path": [
        {"time": 0, "position": [0, 2, -30], "look_at": [0, 0, 0]},
        {"time": 100, "position": [0, 0.2, -2.5], "look_at": [0, 0, 0]}], "fov": 60}},
    "orbit of the observer, r = 6": {"observer": {"position": [0, 0, -6],
                                                  "orbit": {"radius": 6}, "fov": 60}},
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    from renderer import scene as scene_mod
    from renderer.gl import create_context
    from renderer.render import SceneRenderer

    ctx = create_context()
    rows = []
    for label, doc in SCENES.items():
        sc = scene_mod.from_dict({"objects": OBJECTS, **doc}, source=label)
        t0 = time.perf_counter()
        sr = SceneRenderer(sc, ctx=ctx, quiet=True)
        setup = time.perf_counter() - t0
        times = sr.times(args.frames)
        sr.frame(float(times[0]), read=False)
        fps = []
        for _ in range(args.repeats):
            secs = [sr.frame(float(t), read=False).seconds for t in times]
            fps.append(len(secs) / sum(secs))
        lay = sr.table.layer(1)
        rows.append({"scene": label, "fps": max(fps), "fps_all": fps, "frames": args.frames,
                     "table": sr.table.shape, "grid": list(lay.grid),
                     "viewer_range": list(lay.viewer), "setup_seconds": setup,
                     "radii": [float(np.linalg.norm(sc.camera_at(float(t)).position))
                               for t in (times[0], times[-1])]})
        print(f"{label}: {max(fps):.1f} fps (passes {', '.join(f'{x:.1f}' for x in fps)}), "
              f"{sr.table.shape} table {tuple(lay.grid)}, setup {setup:.1f} s", flush=True)
    base = rows[0]["fps"]
    lines = ["# Moving observer: frame rate against the static demo", "",
             f"{ctx.info['GL_RENDERER']}; 800x600, both orders, the Apollo-like model on the demo "
             f"orbit, {args.frames} frames, best of {args.repeats} passes (all in the JSON), one "
             "run; frame time to the finished frame.", "",
             "| scene | table | grid | fps | / static |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['table']} {r['viewer_range'][0]:.4g}-"
                     f"{r['viewer_range'][1]:.4g} | {'x'.join(map(str, r['grid']))} | "
                     f"{r['fps']:.1f} | {r['fps'] / base:.2f} |")
    write("render_path", {"rows": rows, "renderer": ctx.info["GL_RENDERER"]},
          "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
