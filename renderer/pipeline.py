"""The rasterization pipeline: table lookup per tessellated vertex, two ray orders, depth from d.

Stages (shader files in renderer/shaders/):
- vertex (`scene_vert.glsl`): model to world;
- tessellation control (`scene_tesc.glsl`): the paper's edge rule (Sec. 6): an edge is cut in
  2^k parts, k the least depth at which every part's projected midpoint is within one pixel of
  the midpoint of its projected ends; a triangle whose edge fails at the largest depth is not
  drawn (the Einstein-ring case); triangles wholly off screen are culled;
- tessellation evaluation (`scene_tese.glsl`): each generated vertex is looked up in the table
  (`bhlut_project.glsl` on `bhlut_lookup.glsl`) and projected by the static viewer's pinhole
  camera; the Doppler and gravitational frequency ratio is formed here;
- fragment (`scene_frag.glsl`): Lambert shading and the colour-temperature shift.
Each object is drawn once per ray order with that order's table texture and mesh; the depth
test on d sorts the images. A background pass draws the hole's shadow.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import moderngl
import numpy as np

from . import colour
from .camera import Camera
from .gl import create_context, shader_source
from .lookup_gpu import set_mesh_uniforms, upload_table

MAX_DEPTH = 6        # edges of at most 2^6 = 64 parts (GL's guaranteed tessellation limit)
D_MAX = 1.0e5        # depth range of d mapped to the depth buffer (log scale)
STATS = ("patches", "tessellated", "depth_sum", "dropped", "culled", "drawn")


def _program(ctx, *, tessellate=True):
    head = "#version 430\n"
    lib = head + shader_source("bhlut_lookup.glsl") + shader_source("bhlut_project.glsl")
    return ctx.program(
        vertex_shader=head + shader_source("scene_vert.glsl"),
        tess_control_shader=lib + shader_source("scene_tesc.glsl"),
        tess_evaluation_shader=lib + shader_source("scene_tese.glsl"),
        fragment_shader=head + shader_source("scene_frag.glsl"))


def put(prog, name, value):
    """Set a uniform where the linker kept it."""
    if name in prog:
        prog[name].value = value


def _mat3(m):
    return tuple(np.asarray(m, np.float64).T.ravel())   # column-major


@dataclass
class DrawItem:
    """One object of a frame: an uploaded mesh and its placement and motion."""

    mesh: "GpuMesh"
    model: np.ndarray                      # 4x4 model -> world
    velocity: tuple = (0.0, 0.0, 0.0)      # coordinate velocity dx/dt (c = 1)
    spin: tuple = (0.0, 0.0, 0.0)          # angular velocity about the hole (rigid orbit)
    tint: tuple | None = None              # (r, g, b): overrides the model's colours


@dataclass
class Frame:
    image: np.ndarray                      # (height, width, 3) uint8, row 0 at the top
    stats: dict = field(default_factory=dict)
    seconds: float = 0.0


class GpuMesh:
    """A model's vertex and index buffers, with one vertex array per ray-order program."""

    def __init__(self, renderer, model):
        ctx = renderer.ctx
        temps = colour.temperature(model.colours)
        data = np.concatenate([model.vertices, model.normals, model.colours, temps[:, None]],
                              axis=1).astype(np.float32)
        self.vbo = ctx.buffer(np.ascontiguousarray(data).tobytes())
        self.ibo = ctx.buffer(np.ascontiguousarray(model.faces, np.uint32).tobytes())
        self.triangles = int(len(model.faces))
        self.vertices = int(len(model.vertices))
        self.vaos = {o: ctx.vertex_array(prog, [(self.vbo, "3f 3f 4f", "in_pos", "in_normal",
                                                 "in_colour")], self.ibo)
                     for o, prog in renderer.programs.items()}

    def release(self):
        for vao in self.vaos.values():
            vao.release()
        self.vbo.release()
        self.ibo.release()


class Renderer:
    """Draws DrawItems for a Camera from a bhlut Table (the orders it has, or `orders`)."""

    def __init__(self, table, size, *, orders=None, ctx=None, max_depth: int = MAX_DEPTH,
                 tol_px: float = 1.0, cull: bool = True):
        self.ctx = ctx or create_context()
        self.size = (int(size[0]), int(size[1]))
        self.orders = tuple(orders or table.orders)
        for o in self.orders:
            if o not in table.data:
                raise ValueError(f"the table has no order {o} (it has {table.orders})")
        if not 0 <= max_depth <= 6:
            raise ValueError(f"max_depth must be in [0, 6], got {max_depth}")
        self.table = table
        ctx = self.ctx
        self.programs = {o: _program(ctx) for o in self.orders}
        self.textures = {o: upload_table(ctx, table, o, linear=False) for o in self.orders}
        rgb, rng = colour.table()
        self.blackbody = ctx.texture((len(rgb), 1), 3, rgb.tobytes(), dtype="f4")
        self.blackbody.repeat_x = False
        for o, prog in self.programs.items():
            set_mesh_uniforms(prog, table, o)
            put(prog, "bhlut_order", o)
            put(prog, "bhlut_max_depth", int(max_depth))
            put(prog, "bhlut_tol_px", float(tol_px))
            put(prog, "bhlut_cull", 1.0 if cull else 0.0)
            put(prog, "bhlut_depth_log", float(np.log1p(D_MAX)))
            put(prog, "bhlut_bb_log_range", rng)
            put(prog, "bhlut_table", 0)
            put(prog, "bhlut_blackbody", 1)
        head = "#version 430\n"
        self.background = ctx.program(vertex_shader=head + shader_source("background_vert.glsl"),
                                      fragment_shader=head + shader_source("background_frag.glsl"))
        self.bg_vao = ctx.vertex_array(self.background, [])
        self.stats_buf = ctx.buffer(reserve=4 * len(STATS))
        self.fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer(self.size, 4)],
                                   depth_attachment=ctx.depth_renderbuffer(self.size))

    def upload(self, model) -> GpuMesh:
        return GpuMesh(self, model)

    def _camera_uniforms(self, prog, cam: Camera):
        put(prog, "bhlut_viewer", tuple(float(x) for x in cam.position))
        put(prog, "bhlut_cam", _mat3(cam.basis()))
        put(prog, "bhlut_focal", cam.focal)
        put(prog, "bhlut_viewport", tuple(float(x) for x in self.size))

    def render(self, camera: Camera, items, *, background=(0.02, 0.02, 0.05),
               light=None, ambient: float = 0.25, colour_shift: bool = True) -> Frame:
        """Draw one frame; returns the image, tessellation statistics and the GPU time."""
        if tuple(camera.size) != self.size:
            raise ValueError(f"camera size {camera.size} differs from the renderer's {self.size}")
        ctx = self.ctx
        t0 = time.perf_counter()
        self.fbo.use()
        ctx.viewport = (0, 0, *self.size)
        self.fbo.clear(depth=1.0)
        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        self._camera_uniforms(self.background, camera)
        put(self.background, "bhlut_background", tuple(float(c) for c in background))
        self.bg_vao.render(moderngl.TRIANGLES, vertices=3)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"
        self.stats_buf.write(np.zeros(len(STATS), np.uint32).tobytes())
        self.stats_buf.bind_to_storage_buffer(0)
        self.blackbody.use(1)
        light = camera.position if light is None else light
        ctx.patch_vertices = 3
        for o in self.orders:
            prog = self.programs[o]
            self.textures[o].use(0)
            self._camera_uniforms(prog, camera)
            put(prog, "bhlut_light", tuple(float(x) for x in light))
            put(prog, "bhlut_ambient", float(ambient))
            put(prog, "bhlut_colour_shift", 1.0 if colour_shift else 0.0)
            for it in items:
                m = np.asarray(it.model, np.float64)
                put(prog, "bhlut_model", tuple(m.T.ravel()))
                nm = np.linalg.inv(m[:3, :3]).T
                put(prog, "bhlut_normal_matrix", _mat3(nm))
                put(prog, "bhlut_velocity", tuple(float(x) for x in it.velocity))
                put(prog, "bhlut_spin", tuple(float(x) for x in it.spin))
                if it.tint is None:
                    put(prog, "bhlut_use_tint", 0.0)
                else:
                    t = float(colour.temperature(np.asarray(it.tint, np.float64)))
                    put(prog, "bhlut_tint", (*(float(c) for c in it.tint), t))
                    put(prog, "bhlut_use_tint", 1.0)
                it.mesh.vaos[o].render(moderngl.PATCHES)
        raw = self.fbo.read(components=3, alignment=1)
        seconds = time.perf_counter() - t0
        err = ctx.error
        if err != "GL_NO_ERROR":
            raise RuntimeError(f"OpenGL error while rendering: {err}")
        img = np.frombuffer(raw, np.uint8).reshape(self.size[1], self.size[0], 3)[::-1]
        counts = np.frombuffer(self.stats_buf.read(), np.uint32)
        return Frame(np.ascontiguousarray(img), dict(zip(STATS, (int(c) for c in counts))),
                     seconds)

    def release(self):
        self.ctx.release()
