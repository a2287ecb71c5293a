"""bhlut's frames against GYOTO on the scenes of tests/gyoto_scenes.py: spheres behind the hole,
off the alignment, beside it by the photon sphere, in front of it, seen from 60 deg; the thin
disc at two inclinations (its silhouette and g); an observer on a circular orbit (GYOTO's
KeplerianObserver). Both image orders are drawn; GYOTO traces every order.

For each scene this writes GYOTO's scenery (tests/data/gyoto/NAME.xml), runs it, and stores
GYOTO's image as the reference that tests/test_gyoto_images.py compares bhlut's frame with
(tests/data/gyoto/NAME.npy: uint8, 1 where a sphere is seen; for a disc float16 g, 0 where no
disc is seen; rows from the top). It then renders the scene with bhlut and reports the
silhouette edge displacement (both ways), the disagreeing pixels, g's relative difference
inside the disc, and both programs' times per frame.

Needs GYOTO (Debian: `apt-get install gyoto-bin`); the test does not. Run:

    .venv/bin/python benchmarks/gyoto_images.py [--threads N] [--scenes a,b]

Writes benchmarks/results/gyoto_images.json, .md and .png.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import RESULTS, write  # noqa: E402
from gyoto_disc import fits_read  # noqa: E402
from gyoto_scenes import (DATA, SCENES, SIZE, compare, frame, photon_ring_band,  # noqa: E402
                          scene_renderer, scenery_xml)


def run_gyoto(name: str, spec: dict, threads: int) -> tuple[np.ndarray, float]:
    """GYOTO's reference for one scene (stored in DATA), and its run time in seconds."""
    DATA.mkdir(parents=True, exist_ok=True)
    xml = DATA / f"{name}.xml"
    xml.write_text(scenery_xml(spec))
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "image.fits"
        t0 = time.perf_counter()
        subprocess.run(["gyoto", f"-T{threads}", "-q", str(xml), f"!{out}"], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        seconds = time.perf_counter() - t0
        cards, data = fits_read(out)
    names = [cards.get(f"QUANT_{k + 1}") for k in range(data.shape[0])]
    inten = data[names.index("Intensity")][::-1]   # FITS rows from the bottom
    g = data[names.index("Redshift")][::-1]
    hit = inten > 0
    ref = (np.where(hit, g, 0.0).astype(np.float16) if "disc" in spec
           else hit.astype(np.uint8))
    np.save(DATA / f"{name}.npy", ref)
    return ref, seconds


def bhlut_seconds(sr) -> float:
    """bhlut's time per frame of the scene's renderer (best of 3 x 5 frames after a first)."""
    sr.frame(0.0, read=False)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(5):
            sr.frame(0.0, read=False)
        sr.renderer.ctx.finish()
        best = min(best, (time.perf_counter() - t0) / 5)
    return best


def picture(rows, images, path: Path) -> None:
    import matplotlib.pyplot as plt

    n = len(images)
    fig, axes = plt.subplots(1, n, figsize=(2.6 * n, 2.9))
    for ax, (name, ours, ref) in zip(np.atleast_1d(axes), images):
        rgb = np.zeros(ours.shape + (3,))
        rgb[ours & ref] = (0.85, 0.85, 0.85)
        rgb[ours & ~ref] = (1.0, 0.2, 0.2)
        rgb[~ours & ref] = (0.2, 0.45, 1.0)
        ax.imshow(rgb, interpolation="nearest")
        ax.set_title(f"{name}\n{rows[name]['edge_mean_px']:.2f} / "
                     f"{rows[name]['edge_p99_px']:.0f} px", fontsize=8)
        ax.set_axis_off()
    fig.suptitle("both grey, bhlut only red, GYOTO only blue; edge displacement mean / p99",
                 fontsize=9)
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)


def markdown(p) -> str:
    lines = ["# bhlut against GYOTO", "",
             f"GYOTO {p['gyoto_version']} (`gyoto-bin`) on {p['threads']} threads; bhlut "
             f"through {p['renderer']}, the default 4 MB table. {SIZE[0]}x{SIZE[1]} pixels, "
             "both image orders (GYOTO: all). Scenes and conventions: tests/gyoto_scenes.py. "
             "Edge displacement: distances from each image's silhouette pixels to the other's "
             "nearest, both ways (targets: mean <= 0.5 px, 99th percentile <= 1 px); g on the "
             "disc's pixels over 2 px inside both silhouettes (target: within 1 %). GYOTO's "
             "images of third and higher order, at the photon ring, are left out (pixels "
             "within 1.5 px of the shadow's edge that only GYOTO draws).", "",
             "| scene | edge mean px | p99 px | max px | disagreeing / GYOTO's pixels | "
             "g rel. p99 / max | GYOTO s | bhlut ms a frame |",
             "|---|---|---|---|---|---|---|---|"]
    for name, r in p["scenes"].items():
        g = (f"{100 * r['g_rel_p99']:.3f} / {100 * r['g_rel_max']:.3f} %"
             if "g_rel_p99" in r else "")
        lines.append(f"| {name} | {r['edge_mean_px']:.3f} | {r['edge_p99_px']:.2f} | "
                     f"{r['edge_max_px']:.2f} | {r['disagreeing_pixels']} / "
                     f"{r['pixels_gyoto']} | {g} | {r['gyoto_s']:.1f} | "
                     f"{1000 * r['bhlut_s']:.1f} |")
    lines += ["", "![silhouettes of every scene](gyoto_images.png)", "",
              "Reproduce: `.venv/bin/python benchmarks/gyoto_images.py` (needs `gyoto`: "
              "`apt-get install gyoto-bin`); it rewrites the references in tests/data/gyoto/, "
              "which `tests/test_gyoto_images.py` compares against.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--scenes", default=",".join(SCENES),
                    help="comma-separated scene names (default: all)")
    args = ap.parse_args(argv)
    if shutil.which("gyoto") is None:
        print("gyoto not found: apt-get install gyoto-bin", file=sys.stderr)
        return 2
    names = [s for s in args.scenes.split(",") if s]
    unknown = [s for s in names if s not in SCENES]
    if unknown:
        print(f"unknown scene(s) {', '.join(unknown)}; known: {', '.join(SCENES)}",
              file=sys.stderr)
        return 2
    from renderer.gl import create_context

    ctx = create_context()
    rows, images = {}, []
    for name in names:
        spec = SCENES[name]
        ref, gy_s = run_gyoto(name, spec, args.threads)
        sr = scene_renderer(spec, ctx=ctx)
        ours, ours_g = frame(spec, sr)
        ref_mask = ref > 0
        row = compare(ours, ref_mask, ours_g, ref.astype(np.float64) if ours_g is not None
                      else None, skip=photon_ring_band(spec))
        row.update({"gyoto_s": gy_s, "bhlut_s": bhlut_seconds(sr)})
        rows[name] = row
        images.append((name, ours, ref_mask))
        print(name, {k: round(v, 4) if isinstance(v, float) else v for k, v in row.items()},
              flush=True)
    version = subprocess.run(["gyoto", "--version"], capture_output=True,
                             text=True).stdout.split("\n")[0].strip()
    RESULTS.mkdir(parents=True, exist_ok=True)
    picture(rows, images, RESULTS / "gyoto_images.png")
    payload = {"size": list(SIZE), "threads": args.threads, "gyoto_version": version,
               "renderer": ctx.info["GL_RENDERER"], "scenes": rows}
    write("gyoto_images", payload, markdown(payload))
    print(markdown(payload))
    return 0


if __name__ == "__main__":
    sys.exit(main())
