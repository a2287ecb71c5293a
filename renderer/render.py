"""A scene's frames: the table (cached default or the scene's file), the uploaded models, the
animation, and PNG and MP4 output."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import disc as disc_mod, models, scene_table
from .pipeline import DrawItem, Renderer
from .split import split_large


class SceneRenderer:
    def __init__(self, scene, *, ctx=None, quiet: bool = False, table=None, **renderer_kw):
        self.scene = scene
        loaded = {}
        for obj in scene.objects:   # models first: a bad file fails before any table work
            key = (obj.model, obj.fit, obj.disc)
            if key not in loaded:
                if obj.disc is not None:
                    loaded[key] = disc_mod.model(obj.disc)
                    continue
                m = models.load(obj.model)
                loaded[key] = m.centred(obj.fit) if obj.fit is not None else m
        # only the orders whose images can reach the screen are built and drawn
        self.domain = scene_table.domain(scene) if table is None else None
        self.orders = self.domain.orders if table is None else tuple(scene.orders)
        self.table = table if table is not None or not self.orders else scene_table.for_scene(
            scene, quiet, self.domain)
        self.renderer = Renderer(self.table, scene.camera.size, orders=self.orders, ctx=ctx,
                                 light_time=scene.light_time, **renderer_kw)
        self._models = {key: self.renderer.upload(m) for key, m in loaded.items()}
        self.items = []
        for obj in scene.objects:
            key = (obj.model, obj.fit, obj.disc)
            gpu = self._models[key]
            m0, v0, s0 = obj.placement(0.0)
            still = (obj.disc is None and not np.any(v0) and not np.any(s0)
                     and np.array_equal(m0, obj.placement(1.0)[0]))
            if still:   # triangles large against their distance from the hole cut first
                cut = split_large(loaded[key], m0)
                if cut is not loaded[key]:
                    gpu = self.renderer.upload(cut)
            self.items.append((obj, gpu))

    @property
    def triangles(self) -> int:
        return sum(m.triangles for _, m in self.items)

    @property
    def vertices(self) -> int:
        return sum(m.vertices for _, m in self.items)

    def frame(self, t: float = 0.0, camera=None, **kw):
        """Draw the scene at coordinate time t (from `camera`, default the scene's then)."""
        sc = self.scene
        draw = []
        for obj, gpu_model in self.items:
            m, vel, spin = obj.placement(t)
            draw.append(DrawItem(gpu_model, m, tuple(vel), tuple(spin), obj.colour,
                                 kepler=obj.kepler, emissive=obj.disc is not None))
        cam = sc.camera_at(t) if camera is None else camera
        return self.renderer.render(cam, draw, background=sc.background,
                                    light=sc.light, sky=sc.sky, beaming=sc.beaming,
                                    lensing=sc.lensing,
                                    ambient=sc.ambient, colour_shift=sc.colour_shift, **kw)

    def times(self, n: int) -> np.ndarray:
        """Coordinate times of n frames over the animation (`Scene.times`)."""
        return self.scene.times(n)


def write_png(image: np.ndarray, path) -> Path:
    from PIL import Image

    from bhlut.atomic import atomic_write

    return atomic_write(path, lambda f: Image.fromarray(image).save(f, format="PNG"))


def write_video(frames, path, size, fps: float = 24.0) -> Path:
    """Encode uint8 RGB frames (an iterable) to an MP4 (H.264) through imageio-ffmpeg's ffmpeg;
    the file appears only when complete."""
    import imageio_ffmpeg

    from bhlut.atomic import atomic_target

    with atomic_target(path, suffix=".tmp.mp4") as tmp:
        w = imageio_ffmpeg.write_frames(tmp, tuple(size), fps=fps, codec="libx264",
                                        pix_fmt_out="yuv420p", macro_block_size=2, quality=7,
                                        ffmpeg_log_level="error")
        w.send(None)
        for img in frames:
            w.send(np.ascontiguousarray(img))
        w.close()
    return Path(path)
