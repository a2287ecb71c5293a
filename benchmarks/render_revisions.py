"""The render targets timed beside earlier revisions of the code, in the same run.

`render_fps.py` measures each row once and sets GL's tessellation stages beside it, but the
machine's speed drifts by up to 1.5x between runs, so figures of different runs do not compare.
Here each revision renders the same rows (Apollo-like and shuttle-like on the demo orbit, both
orders; the peer's scene at alpha = 180, 170, 144) in a fresh process, the revisions taking
turns for `--rounds` rounds (default 3), and each row keeps its best orbit per revision.

Writes benchmarks/results/render_revisions.{json,md}.
Usage: python benchmarks/render_revisions.py [--revisions REV ...] [--frames N] [--rounds N]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import take_turns, write  # noqa: E402

ROWS = ("apollo", "shuttle", "peer 180", "peer 170", "peer 144")
TARGETS = {"apollo": "60 fps", "shuttle": "1.0 M source triangles/s",
           "peer 180": "9.5 fps", "peer 170": "26.4 fps", "peer 144": "153 fps"}


def rows_once(frames: int) -> dict:
    """{row: (fps, M source triangles/s)} of the importable package, one orbit each."""
    from render_fps import orbit, peer_scene
    from renderer import scene as scene_mod
    from renderer.gl import create_context
    from renderer.render import SceneRenderer

    ctx = create_context()
    out = {}
    for row in ROWS:
        sc = peer_scene(float(row.split()[1])) if row.startswith("peer") else scene_mod.load(row)
        r = orbit(SceneRenderer(sc, ctx=ctx, quiet=True), frames)
        out[row] = (r["fps"], r["source_triangles_per_s"] / 1e6)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--revisions", nargs="+", default=["HEAD"],
                    help="git revisions timed beside the working tree (default: HEAD, the "
                    "last commit)")
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--rows-json", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.rows_json:
        print(json.dumps(rows_once(args.frames)))
        return 0
    revs = ["current", *args.revisions]
    best = take_turns(["render_revisions.py", "--rows-json", "--frames", str(args.frames)],
                      revs, args.rounds, score=lambda v: v[0], label=lambda v: f"{v[0]:.1f}")
    md = ["# The render targets beside earlier revisions, one run", "",
          f"800x600 on this machine's llvmpipe; {args.frames} frames an orbit; each revision in "
          f"a fresh process, taking turns for {args.rounds} rounds; best orbit per revision. "
          "fps (M source triangles/s for the shuttle-like row, whose target is in those "
          "units).", "",
          "| row | " + " | ".join(f"`{r}`" if r != "current" else "current" for r in revs)
          + " | current / " + f"`{revs[1]}`" + " | target |",
          "|---|" + "---|" * (len(revs) + 2)]
    for row in ROWS:
        unit = 1 if row == "shuttle" else 0
        vals = [best[r][row][unit] for r in revs]
        md.append(f"| {row} | " + " | ".join(f"{v:.2f}" if unit else f"{v:.1f}" for v in vals)
                  + f" | {vals[0] / vals[1]:.2f} | {TARGETS[row]} |")
    md += ["", "Reproduce: `.venv/bin/python benchmarks/render_revisions.py` (about 5 minutes).",
           ""]
    write("render_revisions", {"frames": args.frames, "rounds": args.rounds,
                               "revisions": revs,
                               "best": {r: {row: list(v) for row, v in best[r].items()}
                                        for r in revs}}, "\n".join(md))
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
