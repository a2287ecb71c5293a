"""The rasterization pipeline: table lookup per vertex, two ray orders, depth from d.

Per object and ray order, compute passes (`scene_classify.glsl`) look every vertex up and
apply the paper's edge rule to every triangle, sorting them into a plain list (edges
straight: drawn by a vertex stage that fetches the stored images), a tessellation list (cut
by the compute tessellator, `scene_subdivide.glsl`) and a polar list (triangles at the axis,
drawn round it: `bhlut_polar.glsl`), compacted in triangle order so a frame is the same every
time; the draws are indirect, their counts written by the passes, so nothing is read back
before drawing. The depth test on d sorts both orders' images; a background pass draws the
sky and the hole's shadow. The design and its measurements: docs/rendering.md and
benchmarks/results/render_passes.md.
"""

from __future__ import annotations

import time

import moderngl
import numpy as np

from bhlut.sky_table import edge_split

from . import colour, contract, sky as sky_mod
from .camera import Camera
from .frame import DrawItem, Frame, _PassTimer, mat3
from .gl import create_context, flush, program_source, set_uniform
from .gpu_model import GpuModel
from .lookup_gpu import layer_defines, set_mesh_uniforms, upload_table
from .programs import _programs
from .shadow import SHADOW_EDGE_POINTS, shadow_cos, shadow_polygons, shadow_scissor

__all__ = ["DrawItem", "Frame", "Renderer"]   # (a frame's objects and result, renderer/frame.py)

MAX_DEPTH = 6        # edges of at most 2^6 = 64 parts (GL's guaranteed tessellation limit)
D_MAX = 1.0e5        # depth range of d mapped to the depth buffer (log scale)
# Bytes between the statistics blocks of two draws: a multiple of the SSBO offset alignment
# (256) and of the 20-byte indirect draw command (moderngl addresses commands by index).
STATS_STRIDE = 1280
STATS = contract.COUNTERS
# uint offsets in a statistics block (renderer/contract.py): the draw commands, the compute
# tessellator's indirect dispatches (its vertex pass, its triangle pass) and the sizes it
# needs, and the edge rule's depth search (pass 2b)
CMD_PLAIN, CMD_TESS, CMD_POLAR = (contract.stat_offset(f"{k}_cmd") for k in ("plain", "tess",
                                                                             "polar"))
COMMAND_BYTES = 20
SUB_VERTEX_GROUPS, SUB_UNIT_GROUPS, SUB_NEED_VERTICES, SUB_NEED_TRIANGLES = (
    contract.stat_offset(k) for k in ("sub_vertex_groups", "sub_unit_groups",
                                      "sub_need_vertices", "sub_need_triangles"))
EDGE_GROUPS = contract.stat_offset("edge_groups")
BIND, IMAGE, TEX = contract.BUFFERS, contract.IMAGES, contract.TEXTURES
put = set_uniform


class Renderer:
    """Draws DrawItems for a Camera from a bhlut Table (the orders it has, or `orders`; None:
    the hole's shadow and the sky alone, no items)."""

    def __init__(self, table, size, *, orders=None, ctx=None, max_depth: int = MAX_DEPTH,
                 tol_px: float = 1.0, cull: bool = True, polar: bool = True, cache=None,
                 light_time: bool = False):
        """`polar=False` drops the primary-image triangles the axis pierces, as the paper does,
        instead of drawing them as polar patches round the axis (bhlut_polar.glsl). `cache`:
        the store's folder for the sky table (default: the user's cache). `light_time=True`:
        each point of a moving object drawn where it was when its light left it (t_e = t - d,
        solved per point; the shading keeps the frame's normals), compiled in only then."""
        self.ctx = ctx or create_context()
        self.size = (int(size[0]), int(size[1]))
        self.orders = () if table is None else tuple(orders or table.orders)
        for o in self.orders:
            if o not in table.data:
                raise ValueError(f"the table has no order {o} (it has {table.orders})")
        if not 0 <= max_depth <= MAX_DEPTH:
            raise ValueError(f"max_depth must be in [0, {MAX_DEPTH}], got {max_depth}")
        self.table = table
        ctx = self.ctx
        self.programs = {o: _programs(ctx, light_time, layer_defines(table, o))
                         for o in self.orders}
        self.textures = {o: upload_table(ctx, table, o, linear=False) for o in self.orders}
        rgb, rng = colour.table()
        self.blackbody = ctx.texture((len(rgb), 1), 3, rgb.tobytes(), dtype="f4")
        self.blackbody.repeat_x = False
        for o, progs in self.programs.items():
            for prog in progs.values():
                set_mesh_uniforms(prog, table, o)
                put(prog, "bhlut_order", o)
                put(prog, "bhlut_max_depth", int(max_depth))
                put(prog, "bhlut_tol_px", float(tol_px))
                put(prog, "bhlut_cull", 1.0 if cull else 0.0)
                put(prog, "bhlut_polar_on", 1.0 if polar else 0.0)
                put(prog, "bhlut_depth_log", float(np.log1p(D_MAX)))
                put(prog, "bhlut_bb_log_range", rng)
                put(prog, "bhlut_table", TEX["table"])
                put(prog, "bhlut_blackbody", TEX["blackbody"])
                for name, unit in GpuModel.MODEL_TEXTURES.items():
                    put(prog, f"bhlut_{name}", unit)
        # the background with a sky, and compiled for the flat colour alone (llvmpipe runs
        # every branch of a 4x4 pixel block, so the flat colour paid for the sky's code:
        # 13 ms a frame at 800x600 against 1-2)
        def background_frag(flat: bool) -> str:
            return program_source("background_frag.glsl", *sky_mod.defines(),
                                  *(("BHLUT_FLAT_BACKGROUND 1",) if flat else ()))

        self.backgrounds = {flat: ctx.program(
            vertex_shader=program_source("background_vert.glsl"),
            fragment_shader=background_frag(flat)) for flat in (False, True)}
        for prog in self.backgrounds.values():
            put(prog, "bhlut_sky_table", TEX["sky_table"])
            put(prog, "bhlut_sky_image", TEX["sky_image"])
        # the flat background's shadow as polygons (`shadow_polygons`): a black fan, and the
        # band across the edge with the background's per-pixel test
        self.shadow_fill = ctx.program(
            vertex_shader=program_source("shadow_vert.glsl"),
            fragment_shader=program_source("shadow_fill_frag.glsl"))
        self.shadow_band = ctx.program(
            vertex_shader=program_source("shadow_vert.glsl"),
            fragment_shader=background_frag(True))
        n = SHADOW_EDGE_POINTS
        self._shadow_buf = ctx.buffer(reserve=8 * ((n + 2) + 2 * (n + 1)))
        self._shadow_vaos = {
            prog: ctx.vertex_array(prog, [(self._shadow_buf, "2f", "bhlut_ndc")])
            for prog in (self.shadow_fill, self.shadow_band)}
        self._shadow_key, self._shadow_n = None, None
        self._box_key, self._box = None, None
        self._frame_key = None
        self.cache = cache
        self._sky_table = None
        self._sky_image = (None, None)
        self.bg_vaos = {k: ctx.vertex_array(prog, []) for k, prog in self.backgrounds.items()}
        self.stats_buf = ctx.buffer(reserve=STATS_STRIDE)
        self._blank = (0, b"")
        self.fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer(self.size, 4)],
                                   depth_attachment=ctx.depth_renderbuffer(self.size))

    def _shadow_polygons(self, camera, cos_shadow, cam_values):
        """The fan's vertex count with the shadow's polygons (`shadow_polygons`) in the shadow
        buffer (fan, then band), written again only when the camera or the shadow changes;
        None where the per-pixel pass is drawn instead."""
        key = (tuple(cam_values.values()), float(cos_shadow))
        if key != self._shadow_key:
            polys = shadow_polygons(camera, cos_shadow)
            if polys is not None:
                self._shadow_buf.write(np.concatenate(polys).astype(np.float32).tobytes())
            self._shadow_key, self._shadow_n = key, None if polys is None else len(polys[0])
        return self._shadow_n

    def _shadow_box(self, camera, cos_shadow, cam_values):
        """`shadow_scissor`, formed again only when the camera or the shadow changes."""
        key = (tuple(cam_values.values()), float(cos_shadow))
        if key != self._box_key:
            self._box_key, self._box = key, shadow_scissor(camera, cos_shadow)
        return self._box

    def _sky_textures(self, sky):
        """The sky table's texture (built or read from the store on first use) and the sky
        image's (uploaded once per image), bound to units 2 and 3."""
        if self._sky_table is None:
            data = np.ascontiguousarray(sky_mod.table(self.cache), np.float32)
            tex = self.ctx.texture((data.shape[1], data.shape[0]), 1, data.tobytes(), dtype="f4")
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self._sky_table = tex
        self._sky_table.use(TEX["sky_table"])
        if sky.image is not None:
            if self._sky_image[0] is not sky.image:
                if self._sky_image[1] is not None:
                    self._sky_image[1].release()
                img = np.ascontiguousarray(sky.image[::-1], np.uint8)   # row 0 at the bottom
                tex = self.ctx.texture((img.shape[1], img.shape[0]), 3, img.tobytes())
                tex.build_mipmaps()
                tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
                tex.repeat_y = False
                self._sky_image = (sky.image, tex)
            self._sky_image[1].use(TEX["sky_image"])

    def upload(self, model) -> GpuModel:
        return GpuModel(self, model)

    def _camera_values(self, cam: Camera) -> dict:
        """The camera's uniforms, formed once a frame."""
        return {"bhlut_viewer": tuple(float(x) for x in cam.position),
                "bhlut_observer_beta": tuple(float(x) for x in cam.velocity),
                "bhlut_cam": mat3(cam.basis()), "bhlut_focal": tuple(map(float, cam.focal)),
                "bhlut_viewport": tuple(float(x) for x in self.size)}

    def render(self, camera: Camera, items, *, background=(0.02, 0.02, 0.05),
               light=None, ambient: float = 0.25, colour_shift: bool = True,
               read: bool = True, stats: bool = False, sky=None, beaming: int = 0,
               lensing: bool = True, profile: bool = False, quantity: str | None = None) -> Frame:
        """Draw one frame; returns the image (None with read=False: the frame stays in
        `self.fbo`), the wall time to the finished frame and, with stats=True, the
        tessellation statistics (read once, after the frame). The classifier's counts drive
        indirect draws, so nothing is read back between the compute passes and the draws.
        `sky`: a `renderer.sky.Sky` behind the scene (default: the flat `background`).
        `beaming` 3 or 4: a self-luminous object's intensity times g^3 or g^4 (0: off).
        `lensing=False`: flat space, to show what lensing does: straight rays (a pinhole
        perspective of the primary image only), the hole a black sphere of radius 1, the sky
        unbent. `profile=True`: the wall time of each pass (`Frame.profile`, ms summed over
        orders and objects), the pipeline drained round each, so the frame is slower.
        `quantity="g"`: instead of colours, the frequency ratio g = nu_observed / nu_emitted
        (gravitational and Doppler, as the colour shift uses it; interpolated per vertex like
        the colours) as a float32 image (height, width), 0 where no object is drawn; no
        background."""
        # this call's options, for drawing the frame again after the buffers grew (below)
        options = {k: v for k, v in locals().items() if k not in ("self", "camera", "items")}
        if quantity not in (None, "g"):
            raise ValueError(f"quantity must be None or 'g', got {quantity!r}")
        if beaming not in (0, 3, 4):
            raise ValueError(f"beaming must be 0 (off), 3 or 4, got {beaming!r}")
        if tuple(camera.size) != self.size:
            raise ValueError(f"camera size {camera.size} differs from the renderer's {self.size}")
        ctx = self.ctx
        timer = _PassTimer(ctx, profile)
        t0 = time.perf_counter()
        fbo = self.fbo if quantity is None else self._quantity_fbo()
        fbo.use()
        ctx.viewport = (0, 0, *self.size)
        sky = sky or sky_mod.Sky()
        flat = sky.kind == "none"
        bg = self.backgrounds[flat]
        cam_values = self._camera_values(camera)
        v_cam = float(np.linalg.norm(np.asarray(camera.position, np.float64)))
        cos_shadow = shadow_cos(camera) if lensing else float(np.sqrt(1.0 - 1.0 / v_cam ** 2))
        shadow_uniforms = (*cam_values.items(),
                           ("bhlut_background", tuple(float(c) for c in background)),
                           ("bhlut_cos_shadow", cos_shadow))
        for k, val in shadow_uniforms:
            put(bg, k, val)
        box = self._shadow_box(camera, cos_shadow, cam_values) if flat else "full"
        put(bg, "bhlut_lensing", 1.0 if lensing else 0.0)
        put(bg, "bhlut_sky_kind", sky_mod.KINDS.index(sky.kind))
        if not flat:
            self._sky_textures(sky)
            hi, lo = edge_split(v_cam)
            put(bg, "bhlut_sky_edge", (float(hi), float(lo)))
            put(bg, "bhlut_sky_lensing", 1.0 if sky.lensing and lensing else 0.0)
        # A sky behind a camera that has not moved since the last frame is the same picture:
        # kept in a framebuffer of its own and copied in first (the objects are opaque and
        # drawn over it), instead of its per-pixel lookup and star search again (12-16 ms a
        # frame of the demo at 800x600). Drawn whole into it when the camera or sky changes.
        cached = not flat and quantity is None
        self.blackbody.use(TEX["blackbody"])
        light = camera.position if light is None else light
        # All classification first (both orders, every object), then all drawing: the
        # rasteriser's threads then work on one order's triangles while the next is prepared,
        # and no compute pass waits for pending rasterisation.
        orders = self.orders if lensing else tuple(o for o in self.orders if o == 1)
        slots = [(o, i) for o in orders for i in range(len(items))]
        stride = STATS_STRIDE
        n_slots = max(len(slots), 1)
        if self.stats_buf.size < stride * n_slots:
            self.stats_buf.release()
            self.stats_buf = ctx.buffer(reserve=stride * n_slots)
        self.stats_buf.write(self._blank_stats(n_slots))
        frame_uniforms = {"bhlut_light": tuple(float(x) for x in light),
                          "bhlut_ambient": float(ambient),
                          "bhlut_colour_shift": 1.0 if colour_shift else 0.0,
                          "bhlut_beaming": float(beaming),
                          "bhlut_quantity": 0.0 if quantity is None else 1.0,
                          "bhlut_lensing": 1.0 if lensing else 0.0}
        # (the programs hold the last frame's values: sent again only when they changed)
        frame_key = (tuple(cam_values.values()), tuple(frame_uniforms.values()))
        if frame_key != self._frame_key:
            for o in self.orders:
                for prog in self.programs[o].values():
                    for vals in (cam_values, frame_uniforms):
                        for k, val in vals.items():
                            put(prog, k, val)
            self._frame_key = frame_key
        objects = [it.uniforms() for it in items]

        def set_object(prog, i):
            for k, val in objects[i].items():
                put(prog, k, val)

        for s, (o, i) in enumerate(slots):
            progs, model = self.programs[o], items[i].model
            self.textures[o].use(TEX["table"])
            self.stats_buf.bind_to_storage_buffer(BIND["stats"], offset=s * stride, size=stride)
            model.bind_classify(o)
            nb = model.blocks_n
            # passes 4 and 6: one invocation a block, BLOCK_GROUP a workgroup
            lanes = (nb + contract.BLOCK_GROUP - 1) // contract.BLOCK_GROUP
            put(progs["pass5"], "bhlut_sub_vcap", model.sub_caps[o][0])
            put(progs["pass5"], "bhlut_sub_tcap", model.sub_caps[o][1])
            for k, count, groups in ((1, model.vertices, None), (2, model.edges, None),
                                     ("2b", model.edges, EDGE_GROUPS),
                                     (3, model.triangles, None), (4, model.triangles, lanes),
                                     (5, nb, 1), (6, model.triangles, lanes)):
                prog = progs[f"pass{k}"]
                set_object(prog, i)
                put(prog, "bhlut_count", count)
                with timer(f"compute pass {k}"):
                    if k == "2b":   # over the edges pass 2 listed (indirect)
                        prog.run_indirect(self.stats_buf, offset=s * stride + 4 * groups)
                    else:
                        prog.run(group_x=(count + contract.GROUP - 1) // contract.GROUP
                                 if groups is None else groups)
                    ctx.memory_barrier()
            # the compute tessellator, sized by pass 5 (indirect)
            for k, b in model.sub_bindings(o).items():
                b.bind_to_storage_buffer(k)
            model.sub_img[o].bind_to_image(IMAGE["sub"], read=True, write=True)
            for k, at in ((7, SUB_VERTEX_GROUPS), (8, SUB_UNIT_GROUPS)):
                prog = progs[f"pass{k}"]
                set_object(prog, i)
                with timer(f"compute pass {k}"):
                    prog.run_indirect(self.stats_buf, offset=s * stride + 4 * at)
                    ctx.memory_barrier()
        # The target cleared (the flat colour by the clear; the background pass then only
        # draws the shadow's box) after the compute passes: on llvmpipe the first pass's
        # barrier would otherwise wait for the clear's rasterisation, which now overlaps the
        # draws' binning.
        if quantity is not None:
            fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        else:
            fbo.clear(*((float(c) for c in background) if flat else (0.0, 0.0, 0.0)), 1.0,
                      depth=1.0)
        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        if cached:
            key = (tuple(cam_values.values()), sky.kind, id(sky.image), bool(sky.lensing),
                   bool(lensing), tuple(float(c) for c in background))
            with timer("background"):
                bg_fbo = self._sky_fbo()
                if self._sky_key != key:
                    bg_fbo.use()
                    self.bg_vaos[flat].render(moderngl.TRIANGLES, vertices=3)
                    self._sky_key = key
                ctx.copy_framebuffer(fbo, bg_fbo)
            fbo.use()
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"
        ctx.patch_vertices = 3
        per_slot = stride // COMMAND_BYTES
        for s, (o, i) in enumerate(slots):
            progs, model = self.programs[o], items[i].model
            self.textures[o].use(TEX["table"])
            self.stats_buf.bind_to_storage_buffer(BIND["stats"], offset=s * stride, size=stride)
            model.polar_levels[o].bind_to_storage_buffer(BIND["polar_levels"])
            for kind, mode, cmd in (("plain", moderngl.TRIANGLES, CMD_PLAIN),
                                    ("tess", moderngl.TRIANGLES, CMD_TESS),
                                    ("polar", moderngl.PATCHES, CMD_POLAR)):
                set_object(progs[kind], i)
                with timer(f"draw {kind} (order {o})"):
                    model.vaos[o, kind].render_indirect(
                        self.stats_buf, mode, count=1,
                        first=s * per_slot + 4 * cmd // COMMAND_BYTES)
            if s + 1 < len(slots) and slots[s + 1][0] != o:
                # an order's draws handed to the rasteriser while the next order's are binned
                # (interleaved in one process: the shuttle-like row 1.14x, Apollo-like 1.04x)
                flush()
        # the background last, at the far plane behind everything drawn: the depth test keeps
        # the sky's per-pixel work (lookup, star search) to the pixels the objects leave open
        ctx.depth_func = "<="
        ctx.depth_mask = False
        with timer("background"):
            if box is not None and quantity is None and not cached:
                n_fan = self._shadow_polygons(camera, cos_shadow, cam_values) if flat else None
                if n_fan is not None:
                    for k, val in shadow_uniforms:   # the flat background's own
                        put(self.shadow_band, k, val)
                    self._shadow_vaos[self.shadow_fill].render(moderngl.TRIANGLE_FAN,
                                                               vertices=n_fan)
                    self._shadow_vaos[self.shadow_band].render(
                        moderngl.TRIANGLE_STRIP, vertices=2 * (n_fan - 1), first=n_fan)
                else:
                    ctx.scissor = None if box == "full" else box
                    self.bg_vaos[flat].render(moderngl.TRIANGLES, vertices=3)
                    ctx.scissor = None
        ctx.depth_mask = True
        ctx.depth_func = "<"
        if read:
            if quantity is None:
                raw = self.fbo.read(components=3, alignment=1)
                img = np.frombuffer(raw, np.uint8).reshape(self.size[1], self.size[0], 3)[::-1]
            else:
                raw = fbo.read(components=1, alignment=1, dtype="f4")
                img = np.frombuffer(raw, np.float32).reshape(self.size[1], self.size[0])[::-1]
            img = np.ascontiguousarray(img)
        else:
            ctx.finish()
            img = None
        seconds = time.perf_counter() - t0
        err = ctx.error
        if err != "GL_NO_ERROR":
            raise RuntimeError(f"OpenGL error while rendering: {err}")
        totals = {}
        if items or stats:   # after the frame: no wait
            counts = np.frombuffer(self.stats_buf.read(), np.uint32).reshape(-1, stride // 4)
            counts = counts[:len(slots)].astype(np.int64)
            # the compute tessellator's buffers too small: grown, and the frame drawn again
            grown = [items[i].model.grow(o, counts[s, SUB_NEED_VERTICES],
                                         counts[s, SUB_NEED_TRIANGLES])
                     for s, (o, i) in enumerate(slots)]
            if any(grown):
                return self.render(camera, items, **options)
            # the list sizes are the draw commands' index counts (scene_classify.glsl)
            counts[:, STATS.index("plain")] = counts[:, CMD_PLAIN] // 3
            counts[:, STATS.index("polar")] = counts[:, CMD_POLAR] // 9
            sums = counts[:, :len(STATS)].sum(0)
            totals = dict(zip(STATS, (int(c) for c in sums))) if stats else {}
        return Frame(img, totals, seconds, timer.result())

    def _sky_fbo(self):
        """The framebuffer holding the last frame's sky (made on first use)."""
        if getattr(self, "_skyfbo", None) is None:
            self._skyfbo = self.ctx.framebuffer(
                color_attachments=[self.ctx.renderbuffer(self.size, 4)])
            self._sky_key = None
        return self._skyfbo

    def _quantity_fbo(self):
        """The float framebuffer of quantity images (made on first use)."""
        if getattr(self, "_qfbo", None) is None:
            self._qfbo = self.ctx.framebuffer(
                color_attachments=[self.ctx.renderbuffer(self.size, 4, dtype="f4")],
                depth_attachment=self.ctx.depth_renderbuffer(self.size))
        return self._qfbo

    def _blank_stats(self, n_slots: int) -> bytes:
        """Zeroed statistics blocks with instanceCount = 1 in both draw commands (kept)."""
        if self._blank[0] != n_slots:
            block = np.zeros((n_slots, STATS_STRIDE // 4), np.uint32)
            block[:, CMD_PLAIN + 1] = block[:, CMD_TESS + 1] = block[:, CMD_POLAR + 1] = 1
            block[:, EDGE_GROUPS + 1:EDGE_GROUPS + 3] = 1
            self._blank = (n_slots, block.tobytes())
        return self._blank[1]

    def release(self):
        self.ctx.release()
