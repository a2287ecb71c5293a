"""The accretion disc against GYOTO, a published general-relativistic ray tracer
(Vincent, Paumard, Gourgoulhon & Perrin 2011; Debian's `gyoto-bin`, not a dependency): the same
thin disc, static observer and field of view, 800x600. Reported: the displacement of the
disc's silhouette edges in pixels, and the frequency ratio g inside the disc.

Scene (units a = 1, the Schwarzschild radius): a geometrically thin disc (a scene's default
disc: in the xz-plane, normal +y) from r = 3 (the innermost stable orbit) to 12, its material on
circular geodesics; a static observer at r = 25, 80 deg from the disc's normal, looking at the
hole, up the normal's projection; (x, y, z) here is GYOTO's (x, -z, y), a rotation; pinhole
camera, 60 deg across 800 px. GYOTO (units M = 1/2, so every length is
doubled): metric KerrBL with spin 0, Astrobj ThinDisk (optically thick: the first crossing, as
our depth test keeps), a ZAMO observer (static, spin 0) with a Rectilinear screen of 800 x 800
pixels and FieldOfView 60 deg across, of which the middle 600 rows are ours. The screen's
conventions were measured (the benchmark's first version, by hand): in flat space a disc of
angular radius 26.57 deg in a 1.2 rad Rectilinear screen of 128 px spans a radius of 46.8 px,
the pinhole value (tan 26.57 / tan 34.38 x 64); pixel centres are symmetric about the screen's
middle; its FITS rows run from the bottom of the image (FITS's convention; traced along two
whole columns, its rows reversed give ours to the pixel: 148-210, 227, 316-420 at the middle
column) and its columns from the left (the approaching side, g > 1, on the left in both).

To keep GYOTO's run short (about 800 rays a second here), it traces only the pixels within 3 px
of our image's edges and every 8th pixel of our disc in both directions (a FITS mask): edges
are compared in that band (our mask assumed outside it; band-border pixels where GYOTO
disagrees with ours are counted, as they would mean an edge further off), g on the sample.
Not compared: GYOTO's images of third and higher order, thin rings at the photon ring that
this renderer does not draw (only where they fall in the band).

Writes benchmarks/results/gyoto_disc.json and .md (and the two images, gyoto_disc.png). Run:
.venv/bin/python benchmarks/gyoto_disc.py (needs `gyoto` on the PATH: apt-get install
gyoto-bin).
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
from scipy.ndimage import binary_dilation, binary_erosion, distance_transform_edt

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import RESULTS, write  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from gyoto_scenes import edge_pixels  # noqa: E402

R_OBS = 25.0
INCLINATION_DEG = 80.0
FOV_DEG = 60.0
SIZE = (800, 600)
INNER, OUTER = 3.0, 12.0
BAND_PX = 3
SAMPLE_STEP = 8


def our_scene():
    from renderer import scene as scene_mod

    th = np.radians(INCLINATION_DEG)
    return scene_mod.from_dict(
        {"observer": {"position": [R_OBS * float(np.sin(th)), R_OBS * float(np.cos(th)), 0.0],
                      "look_at": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0], "fov": FOV_DEG,
                      "size": list(SIZE)},
         "objects": [{"model": "disc", "disc": {"inner": INNER, "outer": OUTER,
                                                "thickness": 0.0, "resolution": [48, 384]}}]},
        source="GYOTO comparison disc")


def scenery_xml(n: int, mask: Path) -> str:
    """GYOTO's scenery for the same scene (lengths in M = 1/2: doubled)."""
    return f"""<?xml version="1.0" encoding="UTF-8" standalone="no"?>
<Scenery>
  <Metric kind="KerrBL"> <Spin> 0. </Spin> </Metric>
  <Screen>
    <Position> 1000. {2 * R_OBS!r} {float(np.radians(INCLINATION_DEG))!r} 0. </Position>
    <Time unit="geometrical_time"> 1000. </Time>
    <FieldOfView> {float(np.radians(FOV_DEG))!r} </FieldOfView>
    <Resolution> {n} </Resolution>
    <AngleKind>Rectilinear</AngleKind>
    <ObserverKind>ZAMO</ObserverKind>
    <Mask>{mask}</Mask>
  </Screen>
  <Astrobj kind="ThinDisk">
    <InnerRadius> {2 * INNER!r} </InnerRadius>
    <OuterRadius> {2 * OUTER!r} </OuterRadius>
  </Astrobj>
  <Quantities> Intensity Redshift </Quantities>
  <MinimumTime> 0. </MinimumTime>
</Scenery>
"""


def _card(key: str, value) -> bytes:
    v = ("T" if value else "F") if isinstance(value, bool) else str(value)
    return f"{key:<8}= {v:>20}".ljust(80).encode("ascii")


def fits_write(path: Path, data: np.ndarray) -> None:
    """A minimal FITS image (float64, big-endian): the mask GYOTO reads."""
    data = np.asarray(data, ">f8")
    cards = [_card("SIMPLE", True), _card("BITPIX", -64), _card("NAXIS", data.ndim)]
    cards += [_card(f"NAXIS{k + 1}", s) for k, s in enumerate(data.shape[::-1])]
    cards.append(b"END".ljust(80))
    head = b"".join(cards)
    head += b" " * (-len(head) % 2880)
    body = data.tobytes()
    path.write_bytes(head + body + b"\0" * (-len(body) % 2880))


def fits_read(path: Path) -> tuple[dict, np.ndarray]:
    """The primary image of a FITS file (its header cards as a dict, the data array)."""
    raw = path.read_bytes()
    cards, at = {}, 0
    while True:
        block = raw[at:at + 2880]
        at += 2880
        done = False
        for k in range(0, 2880, 80):
            card = block[k:k + 80].decode("ascii", "replace")
            if card.startswith("END"):
                done = True
                break
            if card[8:10] == "= ":
                cards[card[:8].strip()] = card[10:].split("/")[0].strip().strip("'").strip()
        if done:
            break
    bitpix = int(cards["BITPIX"])
    assert bitpix == -64, bitpix
    shape = [int(cards[f"NAXIS{k}"]) for k in range(int(cards["NAXIS"]), 0, -1)]
    n = int(np.prod(shape))
    return cards, np.frombuffer(raw[at:at + 8 * n], ">f8").reshape(shape).astype(np.float64)


def run_gyoto(trace: np.ndarray, workdir: Path,
              threads: int) -> tuple[np.ndarray, np.ndarray, float]:
    """GYOTO's intensity and redshift on our 800x600 pixels where `trace` is set (the screen is
    800 x 800; ours its middle rows)."""
    w, h = SIZE
    pad = (w - h) // 2
    square = np.zeros((w, w))
    square[pad:pad + h] = trace[::-1]   # GYOTO's rows run from the bottom
    mask = workdir / "mask.fits"
    fits_write(mask, square)
    xml = workdir / "disc.xml"
    xml.write_text(scenery_xml(w, mask))
    out = workdir / "disc.fits"
    t0 = time.perf_counter()
    subprocess.run(["gyoto", f"-T{threads}", "-q", "-s", str(xml), f"!{out}"], check=True,
                   stdout=subprocess.DEVNULL)
    seconds = time.perf_counter() - t0
    cards, data = fits_read(out)
    names = [cards.get(f"QUANT_{k + 1}") for k in range(data.shape[0])]
    inten = data[names.index("Intensity")][pad:pad + h][::-1]
    g = data[names.index("Redshift")][pad:pad + h][::-1]
    return inten, g, seconds


def compare(ours_g: np.ndarray, gy_i: np.ndarray, gy_g: np.ndarray, band: np.ndarray,
            sample: np.ndarray) -> dict:
    ours = ours_g > 0
    gy = np.where(band, gy_i > 0, ours)        # outside the band: ours assumed
    border = band & ~binary_erosion(band, border_value=0)
    e_ours, e_gy = edge_pixels(ours), edge_pixels(gy)
    d_to_gy = distance_transform_edt(~e_gy)[e_ours]
    d_to_ours = distance_transform_edt(~e_ours)[e_gy]
    # off the band: over BAND_PX from our edges, and from GYOTO's where the band's border agrees
    both = sample & ~band & ours & (gy_i > 0)
    rel = np.abs(ours_g[both] / gy_g[both] - 1.0)
    return {"edge_pixels_ours": int(e_ours.sum()), "edge_pixels_gyoto": int(e_gy.sum()),
            "edge_ours_to_gyoto_mean_px": float(d_to_gy.mean()),
            "edge_ours_to_gyoto_max_px": float(d_to_gy.max()),
            "edge_gyoto_to_ours_mean_px": float(d_to_ours.mean()),
            "edge_gyoto_to_ours_max_px": float(d_to_ours.max()),
            "edge_share_within_1px": float(np.mean(d_to_gy <= 1.0)),
            "band_border_disagreements": int((border & ((gy_i > 0) != ours)).sum()),
            "sample_disagreements": int((sample & ~band & ((gy_i > 0) != ours)).sum()),
            "g_points": int(both.sum()), "g_rel_max": float(rel.max()),
            "g_rel_mean": float(rel.mean()), "g_rel_p99": float(np.quantile(rel, 0.99)),
            "g_range_gyoto": [float(gy_g[both].min()), float(gy_g[both].max())]}


def picture(ours_g, gy_i, gy_g, band, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    ax[0].imshow(np.where(ours_g > 0, ours_g, np.nan), cmap="coolwarm_r", vmin=0.5, vmax=1.5)
    ax[0].set_title("bhlut: g (render(quantity='g'))")
    traced = np.where(band | (gy_i > 0), np.where(gy_i > 0, gy_g, np.nan), np.nan)
    im = ax[1].imshow(traced, cmap="coolwarm_r", vmin=0.5, vmax=1.5, interpolation="nearest")
    ax[1].set_title("GYOTO: g on the traced pixels")
    ours, gy = ours_g > 0, np.where(band, gy_i > 0, ours_g > 0)
    diff = np.zeros(ours.shape + (3,))
    diff[ours & gy] = (0.8, 0.8, 0.8)
    diff[ours & ~gy] = (1.0, 0.2, 0.2)
    diff[~ours & gy] = (0.2, 0.4, 1.0)
    ax[2].imshow(diff)
    ax[2].set_title("silhouettes: both grey, bhlut only red, GYOTO only blue")
    for a in ax:
        a.set_axis_off()
    fig.colorbar(im, ax=ax[:2], shrink=0.8, label="g = nu_obs / nu_emit")
    fig.savefig(path, dpi=80, bbox_inches="tight")
    plt.close(fig)


def markdown(p) -> str:
    r = p["result"]
    return "\n".join([
        "# The accretion disc against GYOTO", "",
        f"GYOTO {p['gyoto_version']} (`gyoto-bin`), {p['gyoto_rays']} rays traced in "
        f"{p['gyoto_seconds']:.0f} s on {p['threads']} threads; our frame through "
        f"{p['renderer']}. Scene: thin disc r = {INNER:g}-{OUTER:g} (a = 1) on circular "
        f"geodesics, static observer at r = {R_OBS:g}, {INCLINATION_DEG:g} deg from the "
        f"disc's normal, pinhole {FOV_DEG:g} deg across {SIZE[0]}x{SIZE[1]}, both image orders "
        "(GYOTO: all). Edges compared within "
        f"{BAND_PX} px of ours, g on every {SAMPLE_STEP}th pixel off that band (over {BAND_PX} px "
        "inside both images' edges). See the module's docstring for the conventions and what "
        "is not "
        "compared.", "",
        "| measure | value | target |", "|---|---|---|",
        f"| edge displacement, our edge pixels to GYOTO's: mean | "
        f"{r['edge_ours_to_gyoto_mean_px']:.3f} px | <= 0.5 px |",
        f"| the same, max | {r['edge_ours_to_gyoto_max_px']:.2f} px | <= 1 px |",
        f"| GYOTO's edge pixels to ours: mean / max | {r['edge_gyoto_to_ours_mean_px']:.3f} / "
        f"{r['edge_gyoto_to_ours_max_px']:.2f} px | |",
        f"| our edge pixels within 1 px of GYOTO's | {100 * r['edge_share_within_1px']:.2f} % "
        "| |",
        f"| edge pixels (ours / GYOTO's) | {r['edge_pixels_ours']} / "
        f"{r['edge_pixels_gyoto']} | |",
        f"| band-border pixels where GYOTO disagrees (an edge > {BAND_PX} px off) | "
        f"{r['band_border_disagreements']} | 0 |",
        f"| sample pixels off the band where GYOTO disagrees | "
        f"{r['sample_disagreements']} | 0 |",
        f"| g relative difference: max / 99th percentile / mean ({r['g_points']} pixels, "
        f"GYOTO's g {r['g_range_gyoto'][0]:.3f}-{r['g_range_gyoto'][1]:.3f}) | "
        f"{100 * r['g_rel_max']:.3f} / {100 * r['g_rel_p99']:.3f} / "
        f"{100 * r['g_rel_mean']:.3f} % | <= 1 % |", "",
        "![bhlut's g, GYOTO's g on its traced pixels, and the silhouettes](gyoto_disc.png)",
        "", "Reproduce: `.venv/bin/python benchmarks/gyoto_disc.py` (needs `gyoto`: "
        "`apt-get install gyoto-bin`).", ""])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args(argv)
    if shutil.which("gyoto") is None:
        print("gyoto not found: apt-get install gyoto-bin", file=sys.stderr)
        return 2
    from renderer.render import SceneRenderer

    sr = SceneRenderer(our_scene(), quiet=True)
    ours_g = sr.frame(0.0, quantity="g").image.astype(np.float64)
    ours = ours_g > 0
    band = binary_dilation(edge_pixels(ours) | edge_pixels(~ours), iterations=BAND_PX)
    grid = np.zeros_like(ours)
    grid[::SAMPLE_STEP, ::SAMPLE_STEP] = True
    sample = grid & ours
    trace = band | sample
    with tempfile.TemporaryDirectory() as tmp:
        gy_i, gy_g, seconds = run_gyoto(trace, Path(tmp), args.threads)
    result = compare(ours_g, gy_i, gy_g, band, sample)
    version = subprocess.run(["gyoto", "--version"], capture_output=True,
                             text=True).stdout.split("\n")[0].strip()
    RESULTS.mkdir(parents=True, exist_ok=True)
    picture(ours_g, gy_i, gy_g, band, RESULTS / "gyoto_disc.png")
    payload = {"scene": {"r_observer": R_OBS, "inclination_deg": INCLINATION_DEG,
                         "fov_deg": FOV_DEG, "size": list(SIZE), "inner": INNER,
                         "outer": OUTER},
               "band_px": BAND_PX, "sample_step": SAMPLE_STEP, "threads": args.threads,
               "gyoto_version": version, "gyoto_rays": int(trace.sum()),
               "gyoto_seconds": seconds,
               "renderer": sr.renderer.ctx.info["GL_RENDERER"], "result": result}
    write("gyoto_disc", payload, markdown(payload))
    print(markdown(payload))
    return 0


if __name__ == "__main__":
    sys.exit(main())
