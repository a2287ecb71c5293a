"""The peer's scene drawn by GRPolyRen and by bhlut on this machine's llvmpipe, in one run.

GRPolyRen (Mueller, Schulz, Weiskopf, Eur. J. Phys. 2022; github.com/tauzero7/GRPolyRen) is the
closest published program to this one. The target is 2x its frame rate on its own
scene: observer at r = 20 (a = 1) looking at the hole, vertical field 19 deg (horizontal 25.2
at 800x600), a UV sphere of radius 0.5 (its 1,224-triangle `objects/sphere.obj`) at
3 (cos alpha, sin alpha, 0), both ray orders, alpha = 180 (the ring), 170 (arcs), 144. The
peer's units are M = 1, so its scene is its `examples/run_sphere.lua` (observer at 40, the
sphere of radius 1 at 6) at those angles, in its tessellation mode with that script's settings.

Each round runs the peer (its interactive program, built with `USE_FPS`, which prints its
frame rate averaged over 100 frames; the last figure after `--seconds` is kept) and then our
row (`render_fps.peer_scene`, one orbit of `--frames` frames, as `render_revisions` times
it), so the two share the hour; the best of `--rounds` rounds is kept for each.

The peer is not a dependency: build it once, for example
    git clone https://github.com/tauzero7/GRPolyRen && cd GRPolyRen
    sed -i 's/float distScale = 1.0)/float distScale)/' shader/schwarzschild.glsl
    mkdir build && cd build && cmake .. -DCMAKE_BUILD_TYPE=Release -DUSE_FPS=ON && make
    cd .. && ./GenLookupTable        # its default table, for an observer at 40
(the `sed`: Mesa's GLSL compiler refuses the default argument value, which no call uses;
apt packages for its GLFW: libx11-dev libxrandr-dev libxinerama-dev libxcursor-dev
libxi-dev), and run it on a screen: a real one or Xvfb (`xvfb-run -s "-screen 0 1280x1024x24"
python benchmarks/peer_fps.py --peer PATH`).

Writes benchmarks/results/peer_fps.{json,md}.
Usage: python benchmarks/peer_fps.py --peer PATH [--rounds N] [--seconds S] [--frames N]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import write  # noqa: E402

ALPHAS = (180, 170, 144)
TARGET_RATIO = 2.0

# the peer's `examples/run_sphere.lua` settings, the window at 800x600, the sphere at alpha
LUA = """loadObject("objects/sphere.obj")
setCamPos(40.0, 0.0, 0.0)
setCamPoI(0.0, 0.0, 0.0)
setCamFoV(19.0)
setObjScale(1.0, 1.0, 1.0)
setEulerRot(0.0, 0.0, 0.0)
setEulerOrder("z_ys_xss")
setPatFreq(12, 12)
setObjTexture("col_sphere")
setBlackHoleRadius(math.tan(math.rad(7.2)) * 40.0)
setBlackHoleColor(0.7, 0.7, 0.7, 1.0)
setBlackHoleFlatShading(true)
setClearColor(1.0, 1.0, 1.0)
setViewMode("GRtess")
setTessFactor(5.0)
setMaxTessLevel(64)
setTessDistRelation(100)
setLightSourceActive(false)
setWindowSize(800, 600, 1)
setCrossHairsVisible(false)
setCoordSysVisible(false)
alpha = math.rad({alpha})
setObjTrans(6.0 * math.cos(alpha), 6.0 * math.sin(alpha), 0.0001)
"""


def peer_fps(peer: Path, alpha: float, seconds: float) -> float:
    """The peer's frame rate at `alpha` (deg): its own counter's last figure after `seconds`."""
    with tempfile.NamedTemporaryFile("w", suffix=".lua", dir=peer, delete=False) as f:
        f.write(LUA.format(alpha=float(alpha)))
    try:
        run = subprocess.run(["timeout", str(seconds), "./GRPolyRen", f.name], cwd=peer,
                             capture_output=True, text=True)
    finally:
        os.unlink(f.name)
    text = (run.stdout + run.stderr).replace("\r", "\n")
    if "Error" in text or "error:" in text:
        raise RuntimeError(f"the peer reported an error at alpha {alpha}:\n{text[-2000:]}")
    figures = re.findall(r"^\s*([0-9]+\.[0-9])\s*$", text, re.M)
    if not figures:
        raise RuntimeError(f"the peer printed no frame rate (built with -DUSE_FPS=ON?):\n"
                           f"{text[-2000:]}")
    return float(figures[-1])


def ours_fps(alpha: float, frames: int, ctx) -> float:
    from render_fps import orbit, peer_scene
    from renderer.render import SceneRenderer

    return orbit(SceneRenderer(peer_scene(alpha), ctx=ctx, quiet=True), frames)["fps"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--peer", type=Path, required=True, help="the GRPolyRen folder (built)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=45.0,
                    help="how long the peer runs a figure (its counter averages 100 frames)")
    ap.add_argument("--frames", type=int, default=24, help="our frames an orbit")
    args = ap.parse_args(argv)
    if not (args.peer / "GRPolyRen").exists() or not list(args.peer.glob("lut_r40_*.dat")):
        print(f"error: {args.peer} holds no built GRPolyRen with its table (see this script's "
              f"docstring)", file=sys.stderr)
        return 2
    from renderer.gl import create_context

    ctx = create_context()
    runs = {a: {"peer": [], "bhlut": []} for a in ALPHAS}
    for k in range(args.rounds):
        for a in ALPHAS:
            runs[a]["peer"].append(peer_fps(args.peer, a, args.seconds))
            runs[a]["bhlut"].append(ours_fps(a, args.frames, ctx))
            print(f"round {k + 1} alpha {a}: peer {runs[a]['peer'][-1]:.1f} fps, bhlut "
                  f"{runs[a]['bhlut'][-1]:.1f} fps", flush=True)
    rows = [{"alpha_deg": a, "peer_fps": max(r["peer"]), "bhlut_fps": max(r["bhlut"]),
             "ratio": max(r["bhlut"]) / max(r["peer"]), "peer_all": r["peer"],
             "bhlut_all": r["bhlut"]} for a, r in runs.items()]
    lines = ["# The peer's scene: GRPolyRen and bhlut, one run\n",
             f"800x600 on this machine's llvmpipe, both ray orders; each round runs the peer "
             f"({args.seconds:g} s, its counter's last figure, averaged over 100 frames) and "
             f"then bhlut ({args.frames} frames an orbit), the best of {args.rounds} rounds "
             f"each. Target: {TARGET_RATIO:g}x the peer.\n",
             "| alpha (deg) | GRPolyRen fps | bhlut fps | bhlut / GRPolyRen | target met |",
             "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['alpha_deg']} | {r['peer_fps']:.1f} | {r['bhlut_fps']:.1f} | "
                     f"{r['ratio']:.2f} | {'yes' if r['ratio'] >= TARGET_RATIO else 'no'} |")
    lines.append("\nReproduce: build the peer as this script's docstring says, then "
                 "`xvfb-run -s \"-screen 0 1280x1024x24\" .venv/bin/python "
                 "benchmarks/peer_fps.py --peer PATH` (about 6 minutes).\n")
    write("peer_fps", {"rounds": args.rounds, "seconds": args.seconds, "frames": args.frames,
                       "rows": rows}, "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
