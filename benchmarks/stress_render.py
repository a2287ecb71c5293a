"""A model of 1,000,000 triangles: peak memory and frame rate, 800x600, both ray orders.

A UV sphere of 1,000 x 501 (1,000,000 triangles, 500,002 vertices) of radius 1 at (2, 0, 4),
observer at r = 12 looking at the hole, 40 deg field; beside it the 2,208-triangle built-in
sphere in the same place, in the same run. Reported: the upload time (buffers, edge lists,
the closed-surface test), frames per second (best of 3 runs of 10 frames, glFinish per frame),
and the process's peak resident memory (ru_maxrss) after loading the table, after the upload
and after the frames.

    python benchmarks/stress_render.py

Writes benchmarks/results/stress_render.json and .md.
"""

from __future__ import annotations

import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import write  # noqa: E402


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main():
    from bhlut import store
    from bhlut import domain
    from renderer import models
    from renderer.camera import looking_at
    from renderer.pipeline import DrawItem, Renderer

    table = store.table(domain.default_layers(), quiet=True)
    size = (800, 600)
    r = Renderer(table, size)
    rss = {"table loaded": peak_mb()}
    cam = looking_at((0.0, 0.0, -12.0), fov_deg=40.0, size=size)
    place = np.eye(4)
    place[:3, 3] = (2.0, 0.0, 4.0)
    rows = []
    for name, mdl in (("sphere 2,208", models.sphere()),
                      ("sphere 1,000,000", models.sphere(n_around=1000, n_rings=501))):
        t0 = time.perf_counter()
        mesh = r.upload(mdl)
        upload = time.perf_counter() - t0
        rss[f"{name} uploaded"] = peak_mb()
        items = [DrawItem(mesh, place)]
        r.render(cam, items, read=False)
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(10):
                r.render(cam, items, read=False)
            best = min(best, (time.perf_counter() - t0) / 10)
        stats = r.render(cam, items, read=False, stats=True).stats
        rss[f"{name} rendered"] = peak_mb()
        rows.append({"model": name, "triangles": int(len(mdl.faces)),
                     "vertices": int(len(mdl.vertices)), "closed": bool(mesh.closed),
                     "upload_s": upload, "fps": 1.0 / best,
                     "source_triangles_per_s": len(mdl.faces) * 2 / best, "stats": stats})
        print(rows[-1], flush=True)
    md = ["# A million triangles: memory and frame rate", "",
          "800x600, both orders, llvmpipe, observer at r = 12; best of 3 x 10 frames. "
          "Source triangles/s counts both orders' passes over the model.", "",
          "| model | triangles | upload s | fps | M source triangles/s | tessellated | "
          "dropped |", "|---|---|---|---|---|---|---|"]
    for row in rows:
        md.append(f"| {row['model']} | {row['triangles']:,} | {row['upload_s']:.2f} | "
                  f"{row['fps']:.1f} | {row['source_triangles_per_s'] / 1e6:.2f} | "
                  f"{row['stats']['tessellated']} | {row['stats']['dropped']} |")
    md += ["", "Peak resident memory of the process (MB): "
           + ", ".join(f"{k} {v:.0f}" for k, v in rss.items()) + ".", "",
           "Reproduce: `.venv/bin/python benchmarks/stress_render.py`.", ""]
    write("stress_render", {"rows": rows, "peak_rss_mb": rss}, "\n".join(md))
    print("\n".join(md))


if __name__ == "__main__":
    main()
