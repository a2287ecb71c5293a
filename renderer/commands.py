"""The renderer's CLI commands: `bhlut render`, `bhlut view` and the rendering part of
`bhlut demo` (wired into bhlut/cli.py)."""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from bhlut.parsing import parse_orders


def parse_size(text: str) -> tuple:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size must look like 800x600, got {text!r}") from None
    if not (1 <= w <= 16384 and 1 <= h <= 16384):
        raise ValueError(f"--size must be within 1..16384 a side, got {text!r}")
    return w, h


def _scene(args):
    from . import scene as scene_mod

    sc = scene_mod.load(args.scene)
    if getattr(args, "size", None):
        sc.camera = dataclasses.replace(sc.camera, size=parse_size(args.size))
    if getattr(args, "orders", None):
        sc.orders = parse_orders(args.orders)
    if getattr(args, "table", None):
        sc.table_file = args.table
    if getattr(args, "no_colour_shift", False):
        sc.colour_shift = False
    return sc


def summary(sr, frames) -> dict:
    """Frame rate and tessellation statistics of rendered frames."""
    secs = np.array([f.seconds for f in frames])
    st = {k: int(sum(f.stats[k] for f in frames)) for k in frames[0].stats}
    tess = st["tessellated"]
    return {
        "frames": len(frames), "fps": float(len(frames) / secs.sum()),
        "ms_per_frame": float(1e3 * secs.mean()),
        "triangles": sr.triangles, "vertices": sr.vertices, "orders": list(sr.scene.orders),
        "source_triangles_per_s": float(sr.triangles * len(frames) / secs.sum()),
        "tessellated_share": tess / max(st["triangles"], 1),
        "mean_depth": st["depth_sum"] / max(tess, 1),
        "dropped_share": st["dropped"] / max(st["triangles"], 1),
        "culled_share": st["culled"] / max(st["triangles"], 1),
        "generated_dropped": st["sub_dropped"],
    }


def _print_summary(s, out=sys.stderr):
    print(f"{s['frames']} frame(s), {s['fps']:.1f} fps ({s['ms_per_frame']:.1f} ms a frame), "
          f"{s['triangles']} triangles x orders {s['orders']} = "
          f"{s['source_triangles_per_s'] / 1e6:.2f} M source triangles/s; tessellated "
          f"{100 * s['tessellated_share']:.1f}% (mean depth {s['mean_depth']:.2f}), dropped "
          f"{100 * s['dropped_share']:.2f}%, culled {100 * s['culled_share']:.1f}%", file=out)


def render_scene(sc, out: Path, frames: int = 1, fps: float = 24.0, t0: float = 0.0,
                 quiet: bool = False) -> dict:
    """Render a scene to a PNG (one frame at time t0) or an MP4 (frames over one period)."""
    from .render import SceneRenderer, write_png, write_video

    ext = out.suffix.lower()
    if frames == 1 and ext != ".png" and ext != ".mp4":
        raise ValueError(f"--out must end in .png (or .mp4 with --frames > 1), got {str(out)!r}")
    if frames > 1 and ext != ".mp4":
        raise ValueError(f"--frames {frames} writes a video: --out must end in .mp4, "
                         f"got {str(out)!r}")
    sr = SceneRenderer(sc, quiet=quiet)
    sr.frame(t0)   # compiles the shaders' first use, not counted
    rendered = []
    if frames == 1 and ext == ".png":
        f = sr.frame(t0, stats=True)
        rendered.append(f)
        write_png(f.image, out)
    else:
        from tqdm import tqdm

        def gen():
            for t in tqdm(t0 + sr.times(frames), desc="frames", unit="frame", disable=quiet,
                          file=sys.stderr):
                f = sr.frame(float(t), stats=True)
                rendered.append(f)
                yield f.image

        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*fork.*", category=RuntimeWarning)
            write_video(gen(), out, sc.camera.size, fps)
    s = summary(sr, rendered)
    s["out"] = str(out)
    return s


def cmd_render(args) -> int:
    if args.frames < 1:
        raise ValueError(f"--frames must be at least 1, got {args.frames}")
    if not (args.fps > 0 and math.isfinite(args.fps)):
        raise ValueError(f"--fps must be a positive number, got {args.fps}")
    sc = _scene(args)
    s = render_scene(sc, Path(args.out), args.frames, args.fps, args.time, args.quiet)
    print(f"wrote {s['out']}", file=sys.stderr)
    _print_summary(s)
    return 0


def cmd_view(args) -> int:
    """An on-screen window (GLFW) animating the scene; Esc or closing the window quits."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ValueError("bhlut view needs a display (DISPLAY or WAYLAND_DISPLAY is unset); "
                         "use bhlut render SCENE --out frame.png instead")
    sc = _scene(args)
    import glfw
    import moderngl

    from .render import SceneRenderer

    if not glfw.init():
        raise ValueError("GLFW could not open the display")
    try:
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 4)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.RESIZABLE, False)   # the renderer draws at the scene's size
        w, h = sc.camera.size
        win = glfw.create_window(w, h, f"bhlut: {sc.source}", None, None)
        if not win:
            raise ValueError("could not create an OpenGL 4.3 core window on this display")
        glfw.make_context_current(win)
        ctx = moderngl.create_context(require=430)
        sr = SceneRenderer(sc, ctx=ctx, quiet=args.quiet)
        period = sc.period()
        start = time.perf_counter()
        n, t_last = 0, start
        while not glfw.window_should_close(win):
            if glfw.get_key(win, glfw.KEY_ESCAPE) == glfw.PRESS:
                break
            t = ((time.perf_counter() - start) / args.seconds_per_orbit) * period
            sr.frame(t, read=False)
            ctx.copy_framebuffer(ctx.screen, sr.renderer.fbo)
            glfw.swap_buffers(win)
            glfw.poll_events()
            n += 1
            now = time.perf_counter()
            if now - t_last > 1.0:
                glfw.set_window_title(win, f"bhlut: {sc.source}  {n / (now - t_last):.1f} fps")
                n, t_last = 0, now
    finally:
        glfw.terminate()
    return 0


def slice_errors(table, v: float, order: int, n: int = 20_000, seed: int = 0) -> dict:
    """psi error (deg) of a table at viewer radius v over n points of the paper's protocol
    (p uniform in (1, 1000], theta uniform in [0, pi]) against the float64 solver."""
    import bhlut

    rng = np.random.default_rng(seed)
    p = rng.uniform(1.0 + 1e-6, 1000.0, n)
    th = rng.uniform(0.0, np.pi, n)
    ref = bhlut.solve(v, p, th, order=order, dtype="float64", steps=256)
    got = np.asarray(table.sample(np.full(n, v), p, th, order)[0], np.float64)
    err = np.degrees(np.abs(got - np.asarray(ref.psi)))
    return {"max_deg": float(err.max()), "mean_deg": float(err.mean()), "samples": n}


def demo_render(out_dir: Path, quiet: bool = False) -> None:
    """The demo's rendering: the table at the viewer's distance (built once, cached), its
    error, out/demo.png and out/demo.mp4 with their frame rate."""
    from bhlut.store import cache_dir

    from . import scene as scene_mod, scene_table

    sc = scene_mod.load("apollo")
    v = float(np.linalg.norm(sc.camera.position))
    table = scene_table.for_scene(sc, quiet=quiet)
    print(f"\nrender table: the shipped 4 MB meshes solved at the viewer's distance v = {v:.4g} "
          f"(store: {cache_dir()}):")
    for order in sc.orders:
        e = slice_errors(table, v, order)
        print(f"  order {order}: grid {tuple(table.mesh(order)[0])}, psi max "
              f"{e['max_deg']:.3g} deg, mean {e['mean_deg']:.3g} deg ({e['samples']:,} "
              "paper-protocol points at this v, against the float64 solver)")
    # a moment just past alignment: arcs of the Einstein ring and the secondary image
    t0 = sc.period() * 0.01
    png = render_scene(sc, out_dir / "demo.png", 1, t0=t0, quiet=True)
    mp4 = render_scene(sc, out_dir / "demo.mp4", 48, fps=24, quiet=quiet)
    print(f"\nrendered the Apollo-like model ({png['triangles']} triangles) orbiting the hole "
          f"at r = 8, viewer at r = {v:.4g}, 800x600, both ray orders:")
    print(f"  {png['out']}: one frame, {png['ms_per_frame']:.0f} ms")
    print(f"  {mp4['out']}: {mp4['frames']} frames over one orbit, {mp4['fps']:.1f} fps "
          f"({mp4['source_triangles_per_s'] / 1e6:.2f} M source triangles/s), tessellated "
          f"{100 * mp4['tessellated_share']:.1f}%, mean depth {mp4['mean_depth']:.2f}")
