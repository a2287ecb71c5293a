"""Where a frame's time goes on this machine's llvmpipe, and what its shaders' data access costs.

Two parts, in one run:
1. Driver costs, each a compute shader over 65,536 invocations (ns an invocation, best of
   interleaved rounds): a storage-buffer load at a computed (random) address, 1 and 3 of
   them, against a texel fetch and an image load at the same addresses; a branch whose work
   no lane, one lane in 64 or one lane in 8 takes; and the table lookup (`bhlut_image`) with
   the layer's codes as uniforms against compiled in (`renderer.lookup_gpu.layer_defines`).
   These are why the renderer keeps computed-address buffer loads, divergent branches and
   uniform branches out of its passes (renderer/pipeline.py).
2. The pass profile (`Renderer.render(profile=True)`: ms per pass with the pipeline drained
   round each, mean over an orbit) of the rows of `render_revisions.py`, for the current code
   and `--baseline` (a git revision, default HEAD), each in a fresh process,
   taking turns for `--rounds` rounds (the best round's profile kept per row).

Writes benchmarks/results/render_passes.{json,md}.
Usage: python benchmarks/render_passes.py [--baseline REV] [--rounds N] [--frames N]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import take_turns, write  # noqa: E402
from render_revisions import ROWS  # noqa: E402

N = 1 << 16
_HEAD = """
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer I { uint idx[]; };
layout(std430, binding = 1) readonly buffer D { vec4 d[]; };
layout(std430, binding = 2) writeonly buffer O { vec4 o[]; };
uniform sampler2D tex;
uniform float flag;
layout(rgba32f, binding = 0) readonly uniform image2D img;
ivec2 at(uint i) { return ivec2(int(i % 4096u), int(i / 4096u)); }
"""
_HEAVY = "for (int k = 0; k < 64; ++k) { x = sin(x) * 1.0001 + cos(x * 0.5); }"
ACCESS = {
    "index only (sequential buffer load)": "o[t] = vec4(float(idx[t]));",
    "1 buffer load at a computed address": "o[t] = d[idx[t]];",
    "3 buffer loads at computed addresses":
        "uint i = idx[t]; o[t] = d[i] + d[(i + 7u) % 30000u] + d[(i + 13u) % 30000u];",
    "1 texel fetch": "o[t] = texelFetch(tex, at(idx[t]), 0);",
    "3 texel fetches": "uint i = idx[t]; o[t] = texelFetch(tex, at(i), 0) + texelFetch(tex, "
                       "at((i + 7u) % 30000u), 0) + texelFetch(tex, at((i + 13u) % 30000u), 0);",
    "1 image load": "o[t] = imageLoad(img, at(idx[t]));",
    "3 image loads": "uint i = idx[t]; o[t] = imageLoad(img, at(i)) + imageLoad(img, "
                     "at((i + 7u) % 30000u)) + imageLoad(img, at((i + 13u) % 30000u));",
    "work taken by every lane": "float x = float(t); " + _HEAVY + " o[t] = vec4(x);",
    "branch on a uniform, taken by none": "float x = float(t); if (flag > 0.5) { " + _HEAVY
                                          + " } o[t] = vec4(x);",
    "branch taken by one lane in 64": "float x = float(t); if ((t & 63u) == 0u) { " + _HEAVY
                                      + " } o[t] = vec4(x);",
    "branch taken by one lane in 8": "float x = float(t); if ((t & 7u) == 0u) { " + _HEAVY
                                     + " } o[t] = vec4(x);",
}
_LOOKUP_MAIN = """
layout(local_size_x = 64) in;
layout(std430, binding = 20) readonly buffer Pin { vec4 pin[]; };
layout(std430, binding = 21) writeonly buffer Pout { vec4 pout[]; };
void main() {
    uint t = gl_GlobalInvocationID.x;
    BhlutImage im = bhlut_image(pin[t].xyz);
    pout[t] = im.clip + vec4(im.dir, im.d) + vec4(im.emit, im.e);
}
"""


def _interleaved(ctx, progs: dict, rounds: int, reps: int = 5) -> dict:
    """ns an invocation of each program (N invocations), best over interleaved rounds."""
    best = {k: float("inf") for k in progs}
    for _ in range(rounds):
        for k, (p, setup) in progs.items():
            setup()
            p.run(N // 64)
            ctx.finish()
            t0 = time.perf_counter()
            for _ in range(reps):
                p.run(N // 64)
                ctx.memory_barrier()
            ctx.finish()
            best[k] = min(best[k], (time.perf_counter() - t0) / reps)
    return {k: 1e9 * v / N for k, v in best.items()}


def driver_costs(rounds: int) -> dict:
    import moderngl

    from render_fps import peer_scene
    from renderer.gl import create_context, header, resolve
    from renderer.lookup_gpu import layer_defines
    from renderer.render import SceneRenderer

    ctx = create_context()
    rng = np.random.default_rng(0)
    n_data = 30000
    idx = ctx.buffer(rng.integers(0, n_data, N).astype(np.uint32).tobytes())
    data = rng.random((n_data, 4)).astype(np.float32)
    dbuf, obuf = ctx.buffer(data.tobytes()), ctx.buffer(reserve=16 * N)
    rows = -(-n_data // 4096)
    full = np.zeros((rows * 4096, 4), np.float32)
    full[:n_data] = data
    tex = ctx.texture((4096, rows), 4, full.tobytes(), dtype="f4")
    tex.filter = (moderngl.NEAREST, moderngl.NEAREST)

    def bind():
        idx.bind_to_storage_buffer(0)
        dbuf.bind_to_storage_buffer(1)
        obuf.bind_to_storage_buffer(2)
        tex.use(0)
        tex.bind_to_image(0, read=True, write=False)

    progs = {}
    for name, body in ACCESS.items():
        p = ctx.compute_shader("#version 430\n" + _HEAD + "void main() { uint t = "
                               "gl_GlobalInvocationID.x;\n" + body + "\n}")
        for k, v in (("tex", 0), ("flag", 0.0)):
            if k in p:
                p[k].value = v
        progs[name] = (p, bind)
    access = _interleaved(ctx, progs, rounds)

    # the lookup, on the peer's scene at alpha = 170 (its table: a viewer slice)
    sr = SceneRenderer(peer_scene(170.0), ctx=ctx, quiet=True)
    sr.frame(0.0, read=False)
    r = sr.renderer
    ref = r.programs[1]["pass1"]
    pts = np.c_[rng.normal(size=(N, 3)) * 3.0, np.ones(N)].astype(np.float32)
    pbuf, out = ctx.buffer(pts.tobytes()), ctx.buffer(reserve=16 * N)

    def bind_lookup():
        r.textures[1].use(0)
        pbuf.bind_to_storage_buffer(20)
        out.bind_to_storage_buffer(21)

    looks = {}
    for name, defines in (("layer as uniforms", ()),
                          ("layer compiled in", layer_defines(r.table, 1))):
        p = ctx.compute_shader(header(*defines) + resolve("bhlut_project.glsl") + _LOOKUP_MAIN)
        for k in ref:
            member = ref[k]
            if hasattr(member, "value") and k in p:
                p[k].value = member.value
        looks[name] = (p, bind_lookup)
    lookup = _interleaved(ctx, looks, rounds)
    return {"access_ns": access, "lookup_ns": lookup}


def profile_once(frames: int) -> dict:
    """{row: {pass: ms}} of the importable package: the mean pass profile over one orbit."""
    from render_fps import pass_profile, peer_scene
    from renderer import scene as scene_mod
    from renderer.gl import create_context
    from renderer.render import SceneRenderer

    ctx = create_context()
    out = {}
    for row in ROWS:
        sc = peer_scene(float(row.split()[1])) if row.startswith("peer") else scene_mod.load(row)
        sr = SceneRenderer(sc, ctx=ctx, quiet=True)
        sr.frame(0.0, read=False)
        out[row] = pass_profile(sr, frames)
    return out


def _group(profile: dict) -> dict:
    """ms by stage: each compute pass, the draws of each kind (both orders), the background."""
    g = {}
    for k, ms in profile.items():
        key = k.split(" (order")[0]
        g[key] = g.get(key, 0.0) + ms
    return g


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="HEAD", help="git revision timed beside the working tree")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--profile-json", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.profile_json:
        print(json.dumps(profile_once(args.frames)))
        return 0
    costs = driver_costs(max(args.rounds, 3) * 2)
    revs = ["current", args.baseline]
    best = take_turns(["render_passes.py", "--profile-json", "--frames", str(args.frames)],
                      revs, args.rounds, score=lambda p: -sum(p.values()),
                      label=lambda p: f"{sum(p.values()):.1f} ms")
    md = ["# Where a frame's time goes on llvmpipe", "",
          "## Driver costs", "",
          f"A compute shader over {N:,} invocations, ns an invocation (best of interleaved "
          "rounds; the random addresses index 30,000 vec4s).", "",
          "| access | ns |", "|---|---|"]
    md += [f"| {k} | {v:.1f} |" for k, v in costs["access_ns"].items()]
    md += ["", "The table lookup (`bhlut_image`, the peer's scene table at alpha = 170, random "
           "points round the hole):", "", "| lookup | ns |", "|---|---|"]
    md += [f"| {k} | {v:.1f} |" for k, v in costs["lookup_ns"].items()]
    md += ["", f"## Pass profile, current against `{args.baseline}`", "",
           f"`render(profile=True)`, ms a frame (mean over {args.frames} frames of an orbit, the "
           "pipeline drained round each pass, so the sums exceed the frame times of "
           f"`render_revisions.md`); each revision in a fresh process, best of {args.rounds} "
           "rounds per row. Draws: both orders summed.", ""]
    for row in ROWS:
        cur, old = _group(best["current"][row]), _group(best[args.baseline][row])
        keys = sorted(set(cur) | set(old), key=lambda k: -old.get(k, 0.0))
        md += [f"### {row}", "", f"| stage | current | `{args.baseline}` |", "|---|---|---|"]
        md += [f"| {k} | {cur.get(k, 0.0):.2f} | {old.get(k, 0.0):.2f} |" for k in keys
               if max(cur.get(k, 0.0), old.get(k, 0.0)) >= 0.05]
        md += [f"| sum | {sum(cur.values()):.2f} | {sum(old.values()):.2f} |", ""]
    md += ["Reproduce: `.venv/bin/python benchmarks/render_passes.py` (about 1 minute).", ""]
    write("render_passes", {"frames": args.frames, "rounds": args.rounds, "baseline": args.baseline,
                            **costs, "profile_ms": best}, "\n".join(md))
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
