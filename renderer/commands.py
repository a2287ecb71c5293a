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

from bhlut.atomic import check_target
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
        "triangles": sr.triangles, "vertices": sr.vertices, "orders": list(sr.orders),
        "source_triangles_per_s": float(sr.triangles * len(frames) / secs.sum()),
        "tessellated_share": tess / max(st["triangles"], 1),
        "mean_depth": st["depth_sum"] / max(tess, 1),
        "dropped_share": st["dropped"] / max(st["triangles"], 1),
        "culled_share": st["culled"] / max(st["triangles"], 1),
        "generated_dropped": st["sub_dropped"],
    }


def _print_summary(s, out=None):
    print(f"{s['frames']} frame(s), {s['fps']:.1f} fps ({s['ms_per_frame']:.1f} ms a frame), "
          f"{s['triangles']} triangles x orders {s['orders']} = "
          f"{s['source_triangles_per_s'] / 1e6:.2f} M source triangles/s; tessellated "
          f"{100 * s['tessellated_share']:.1f}% (mean depth {s['mean_depth']:.2f}), dropped "
          f"{100 * s['dropped_share']:.2f}%, culled {100 * s['culled_share']:.1f}%",
          file=sys.stderr if out is None else out)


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
    if not math.isfinite(args.time):
        raise ValueError(f"--time must be a finite number, got {args.time}")
    check_target(args.out)   # (before any solving: an unwritable path fails at once)
    sc = _scene(args)
    s = render_scene(sc, Path(args.out), args.frames, args.fps, args.time, args.quiet)
    print(f"wrote {s['out']}", file=sys.stderr)
    _print_summary(s)
    return 0


def cmd_view(args) -> int:
    """An on-screen window (GLFW) animating the scene, the observer moved by the user
    (`renderer.viewer`); escape, q or closing the window quits. With --screenshot the window's
    picture after --frames frames is written as a PNG and the viewer exits."""
    from .viewer import ViewState, parse_keys

    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ValueError("bhlut view needs a display (DISPLAY or WAYLAND_DISPLAY is unset); "
                         "use bhlut render SCENE --out frame.png instead")
    if not (args.seconds_per_orbit > 0 and math.isfinite(args.seconds_per_orbit)):
        raise ValueError(f"--seconds-per-orbit must be a positive number, got "
                         f"{args.seconds_per_orbit}")
    keys = parse_keys(args.keys) if args.keys else []
    shot = Path(args.screenshot) if args.screenshot else None
    if shot is not None and shot.suffix.lower() != ".png":
        raise ValueError(f"--screenshot must end in .png, got {args.screenshot!r}")
    if args.frames is not None and args.frames < 1:
        raise ValueError(f"--frames must be at least 1, got {args.frames}")
    sc = _scene(args)
    import glfw

    from . import scene_table
    from .gl import window_context
    from .render import SceneRenderer, write_png

    # every view from one table: the scene's 3D table (moving in and out needs no new solve)
    table = scene_table.for_scene(dataclasses.replace(sc, table_slice=False), quiet=args.quiet)
    lo = max(lay.viewer[0] for lay in table.layers.values())
    hi = min(lay.viewer[1] for lay in table.layers.values())
    state = ViewState(sc, r_range=(lo * 1.0001, hi))
    for k in keys:
        state.key(k)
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
        ctx = window_context(require=430)
        sr = SceneRenderer(sc, ctx=ctx, quiet=args.quiet, table=table)
        _bind_controls(glfw, win, state)
        period = sc.period()
        t_scene, last = 0.0, time.perf_counter()
        n, frames, t_title = 0, 0, last
        while not glfw.window_should_close(win):
            now = time.perf_counter()
            if not state.paused:
                t_scene += (now - last) / args.seconds_per_orbit * period
            last = now
            sr.frame(t_scene, read=False, camera=state.camera(t_scene))
            ctx.copy_framebuffer(ctx.screen, sr.renderer.fbo)
            frames += 1
            if shot is not None and frames >= (args.frames or 1):
                ctx.finish()
                raw = ctx.screen.read(viewport=(0, 0, w, h), components=3, alignment=1)
                write_png(np.frombuffer(raw, np.uint8).reshape(h, w, 3)[::-1].copy(), shot)
                print(f"wrote {shot}", file=sys.stderr)
                break
            glfw.swap_buffers(win)
            glfw.poll_events()
            n += 1
            if now - t_title > 1.0:
                glfw.set_window_title(win, f"bhlut: {sc.source}  {n / (now - t_title):.1f} fps"
                                      f"{'  (paused)' if state.paused else ''}")
                n, t_title = 0, now
            if args.frames is not None and shot is None and frames >= args.frames:
                break
    finally:
        glfw.terminate()
    return 0


def _bind_controls(glfw, win, state) -> None:
    """Key and mouse callbacks of the window onto the view state (`renderer.viewer`)."""
    names = {glfw.KEY_LEFT: "left", glfw.KEY_A: "left", glfw.KEY_RIGHT: "right",
             glfw.KEY_D: "right", glfw.KEY_UP: "up", glfw.KEY_DOWN: "down", glfw.KEY_W: "in",
             glfw.KEY_PAGE_UP: "in", glfw.KEY_EQUAL: "in", glfw.KEY_KP_ADD: "in",
             glfw.KEY_S: "out", glfw.KEY_PAGE_DOWN: "out", glfw.KEY_MINUS: "out",
             glfw.KEY_KP_SUBTRACT: "out", glfw.KEY_SPACE: "pause", glfw.KEY_R: "reset"}
    drag = {"at": None}

    def on_key(window, key, scancode, action, mods):
        if action not in (glfw.PRESS, glfw.REPEAT):
            return
        if key in (glfw.KEY_ESCAPE, glfw.KEY_Q):
            glfw.set_window_should_close(window, True)
        elif key in names and not (action == glfw.REPEAT and names[key] in ("pause", "reset")):
            state.key(names[key])

    def on_button(window, button, action, mods):
        if button == glfw.MOUSE_BUTTON_LEFT:
            drag["at"] = glfw.get_cursor_pos(window) if action == glfw.PRESS else None

    def on_move(window, x, y):
        if drag["at"] is not None:
            x0, y0 = drag["at"]
            state.drag(x - x0, y - y0)
            drag["at"] = (x, y)

    glfw.set_key_callback(win, on_key)
    glfw.set_mouse_button_callback(win, on_button)
    glfw.set_cursor_pos_callback(win, on_move)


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

    sc = scene_mod.demo_scene()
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
    print(f"\nrendered the Apollo-like model orbiting the hole at r = 8 round an accretion disc "
          f"(r = 3 to 6.5, beaming g^4) before a lensed star field ({png['triangles']} "
          f"triangles), viewer at r = {v:.4g}, 800x600, both ray orders:")
    print(f"  {png['out']}: one frame, {png['ms_per_frame']:.0f} ms")
    print(f"  {mp4['out']}: {mp4['frames']} frames over one orbit, {mp4['fps']:.1f} fps "
          f"({mp4['source_triangles_per_s'] / 1e6:.2f} M source triangles/s), tessellated "
          f"{100 * mp4['tessellated_share']:.1f}%, mean depth {mp4['mean_depth']:.2f}")
