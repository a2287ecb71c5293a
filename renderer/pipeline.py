"""The rasterization pipeline: table lookup per vertex, two ray orders, depth from d.

Per object and ray order:
1. a compute pass (`scene_classify.glsl`) applies the paper's edge rule (Sec. 6,
   `bhlut_edge.glsl`) to every triangle: an edge is cut in 2^k parts, k the least depth at
   which every part's projected midpoint is within one pixel of the midpoint of its projected
   ends; a triangle whose edge fails at the largest depth is not drawn (the Einstein-ring
   case, unless the axis pierces it: the polar list); triangles wholly off screen or inside
   the horizon are culled, and so are the straight-edged ones of a closed model whose three
   corners face away (their fragments would all be discarded). It writes a plain list (all
   edges straight), a tessellation list with edge levels and the polar list, compacted in
   triangle order (so that a frame is the same every time);
2. the plain list is drawn (an indirect draw whose count the classifier wrote: no read-back
   before drawing) by a vertex stage that takes each vertex's image (looked up in the table
   by the first pass: `bhlut_project.glsl` on `bhlut_lookup.glsl`) and shading as attributes
   (`scene_vert.glsl` with BHLUT_PLAIN);
3. the tessellation list is cut by the compute tessellator (`scene_subdivide.glsl`: two more
   compute passes, every generated vertex looked up and shaded on all cores, near the axis the
   rule applied again to every generated triangle) and drawn by one indirect indexed draw whose
   vertex stage only fetches (`scene_sub_vert.glsl`); `Renderer(tessellator="stages")` sends it
   through GL's tessellation stages instead (`scene_tesc.glsl` with the levels,
   `scene_tese.glsl` looking up every generated vertex, near the axis the geometry stage
   `scene_geom.glsl` cutting generated edges that still bend, or dropping them), the way before;
4. the polar list (primary-image triangles the axis pierces, which the paper's rule drops)
   goes through quad-domain tessellation in polar coordinates round the axis
   (`bhlut_polar.glsl`, `scene_polar_tesc.glsl`, `scene_polar_tese.glsl`).
Shading (Lambert and the colour-temperature shift, `bhlut_shade.glsl`) is per vertex; the
fragment stage (`scene_frag.glsl`) interpolates.
The depth test on d sorts the images of both orders. A background pass draws the hole's
shadow.

Data on llvmpipe, measured (benchmarks/results/render_passes.md): a storage-buffer load at a
computed address runs lane by lane (about 8-14 ns), a texel fetch or image load for all lanes
at once (1-2 ns), and a branch runs both sides wherever the 8 lanes of a vector disagree. So
the compute passes read the model from textures (`bhlut_model_tex.glsl`) and hand on per
vertex and per edge what the next pass reads through images; the draws take the stored
images as vertex attributes; each order's table layer is compiled into its programs
(`lookup_gpu.layer_defines`); and counts are summed per block or invocation, not by an atomic
a triangle. Splitting the work this way is measured in benchmarks/render_fps.py: Mesa's
tessellation stages run on one thread (about 5 us a patch even with no cuts, 1.6 us a generated
triangle), so most triangles (those with straight edges) are kept out of any tessellator, and
the rest are cut by compute passes, which llvmpipe runs on every core.
"""

from __future__ import annotations

import functools
import time
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field

import moderngl
import numpy as np

from bhlut.geodesic import shadow_psi

from bhlut.sky import edge_split

from . import colour, contract, sky as sky_mod
from .camera import Camera
from .model import outward
from .project import perpendicular
from .gl import create_context, flush, program_source, set_uniform
from .lookup_gpu import layer_defines, set_mesh_uniforms, upload_table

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
SUB_VERTEX_BYTES, SUB_TRIANGLE_BYTES = 48, 12   # a generated vertex (3 vec4), index triangle
SUB_PER = 8            # generated vertices or triangles an invocation (scene_subdivide.glsl)
TEX_WIDTH = 4096        # texels a row of the classifier's textures and images (element i at
                        # texel i: scene_classify.glsl's bhlut_texel)
SUB_START = 1 << 15     # the compute tessellator's first capacity (vertices, index triangles)
SUB_MAX = 1 << 23       # and its largest (400 MB of vertices): beyond, the frame draws no patches
TESSELLATORS = ("compute", "stages", "geometry")
put = set_uniform


def _programs(ctx, tessellator: str = "compute", light_time: bool = False,
              layer: tuple = ()) -> dict:
    """The programs of one ray order: the compute passes (1-6 classify, 7-8 the compute
    tessellator), and the draws: "plain", "polar" and the tessellation list's "tess".
    `layer`: the order's table layer compiled in (`lookup_gpu.layer_defines`)."""
    extra = (*layer, *(("BHLUT_LIGHT_TIME 1",) if light_time else ()))

    def src(name, *defines):
        return program_source(name, *defines, *extra)

    frag = src("scene_frag.glsl")
    if tessellator == "compute":
        tess = ctx.program(vertex_shader=src("scene_sub_vert.glsl"), fragment_shader=frag)
    elif tessellator == "stages":
        tess = ctx.program(vertex_shader=src("scene_vert.glsl"),
                           tess_control_shader=src("scene_tesc.glsl"),
                           tess_evaluation_shader=src("scene_tese.glsl"),
                           geometry_shader=src("scene_geom.glsl"), fragment_shader=frag)
    else:
        tess = ctx.program(vertex_shader=src("scene_vert.glsl"),
                           geometry_shader=src("scene_gs_tess.glsl"), fragment_shader=frag)
    progs = {
        "plain": ctx.program(vertex_shader=program_source("scene_vert.glsl", "BHLUT_PLAIN 1",
                                                          *extra),
                             fragment_shader=frag),
        "tess": tess,
        "polar": ctx.program(vertex_shader=src("scene_vert.glsl"),
                             tess_control_shader=src("scene_polar_tesc.glsl"),
                             tess_evaluation_shader=src("scene_polar_tese.glsl"),
                             fragment_shader=frag)}
    for k in (1, 2, "2b", 3, 4, 5, 6):
        search = ("BHLUT_EDGE_SEARCH 1",) if k == "2b" else ()
        progs[f"pass{k}"] = ctx.compute_shader(src(
            "scene_classify.glsl", f"BHLUT_PASS {str(k)[0]}", f"BHLUT_SUB_PER {SUB_PER}",
            f"BHLUT_TEX_WIDTH {TEX_WIDTH}", *search))
    for k in (7, 8) if tessellator == "compute" else ():
        progs[f"pass{k}"] = ctx.compute_shader(src(
            "scene_subdivide.glsl", f"BHLUT_PASS {k}", f"BHLUT_SUB_PER {SUB_PER}",
            f"BHLUT_TEX_WIDTH {TEX_WIDTH}"))
    return progs


def shadow_cos(camera: Camera) -> float:
    """cos of the hole shadow's angular radius psi_c for a static viewer
    (`bhlut.geodesic.shadow_psi`; psi_c > 90 deg inside the photon sphere)."""
    return _shadow_cos(float(np.linalg.norm(np.asarray(camera.position, np.float64))))


@functools.lru_cache(maxsize=64)
def _shadow_cos(v: float) -> float:   # (a JAX call: once per viewer distance, not per frame)
    return float(np.cos(float(shadow_psi(v))))


def _shadow_cone(camera: Camera, cos_shadow: float, n: int):
    """(direction to the hole, the shadow's angular radius, n unit vectors round the
    direction, perpendicular to it) for a camera."""
    pos = np.asarray(camera.position, np.float64)
    h = -pos / np.linalg.norm(pos)
    e1 = perpendicular(h)
    e2 = np.cross(h, e1)
    phi = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)[:, None]
    return h, float(np.arccos(np.clip(cos_shadow, -1.0, 1.0))), np.cos(phi) * e1 + np.sin(phi) * e2


def shadow_scissor(camera: Camera, cos_shadow: float, margin: float = 2.0):
    """The pixel box (x, y, w, h; GL's origin at the bottom left) that holds the hole's shadow
    (the cone of directions within acos(cos_shadow) of the hole), for a static camera: "full"
    where the cone reaches behind the camera (or the camera moves: aberration bends the cone),
    None where it misses the view. From 256 directions on the cone's edge: between them the
    projected conic bulges by under 1e-4 of its size, inside the margin of 2 px."""
    if any(float(b) != 0.0 for b in camera.velocity):
        return "full"
    h, half, ring = _shadow_cone(camera, cos_shadow, 256)
    d = np.cos(half) * h + np.sin(half) * ring
    if half > np.radians(80.0) or np.min(d @ camera.basis()[:, 2]) < 0.05:
        return "full"
    xy = camera.pixel(d)
    w, hgt = camera.size
    x0, x1 = np.min(xy[:, 0]) - margin, np.max(xy[:, 0]) + margin
    y0, y1 = hgt - np.max(xy[:, 1]) - margin, hgt - np.min(xy[:, 1]) + margin   # GL: y up
    x0, y0 = max(0, int(np.floor(x0))), max(0, int(np.floor(y0)))
    x1, y1 = min(w, int(np.ceil(x1))), min(hgt, int(np.ceil(y1)))
    if x1 <= x0 or y1 <= y0:
        return None
    return (x0, y0, x1 - x0, y1 - y0)


SHADOW_EDGE_POINTS = 32    # vertices a shadow polygon
SHADOW_BAND_PX = 3.0       # the band's half width, in pixels at least


def shadow_polygons(camera: Camera, cos_shadow: float, n: int = SHADOW_EDGE_POINTS):
    """The hole's shadow for a static camera as (fan, band) vertex arrays in normalised device
    coordinates (float32): `fan` (a triangle fan: the shadow's centre and an n-gon inside the
    cone SHADOW_BAND_PX pixels inside the edge) is black everywhere, and `band` (a triangle
    strip from that n-gon to one outside the cone as far outside the edge) holds every pixel
    whose centre the edge can pass, drawn with the per-pixel test. So the picture is the
    per-pixel test's everywhere, bit for bit, with that test run only along the edge. None
    where `shadow_scissor` would not give a box (a moving camera, a cone reaching behind it or
    out of view) or the shadow is too small.

    In angle the band is +-3 / f each side of the edge (f the focal length in pixels): a pixel
    spans at most 1 / f (at the image centre, less off it), so at least 3 pixels. A pinhole
    maps great circles to lines, so a polygon's edge is the image of the great-circle arc
    between its vertices: the inner n-gon's vertices lie on the cone of half-angle
    psi_c - 3 / f (its edges inside it), the outer one's where its edges' midpoints touch the
    cone of psi_c + 3 / f (tan a = tan(psi_c + 3 / f) / cos(pi / n))."""
    box = shadow_scissor(camera, cos_shadow)
    if box is None or box == "full":
        return None
    h, half, ring = _shadow_cone(camera, cos_shadow, n)
    w, hgt = camera.size
    delta = SHADOW_BAND_PX / (0.5 * float(camera.focal[0]) * w)
    a_in = half - delta
    a_out = float(np.arctan(np.tan(half + delta) / np.cos(np.pi / n)))
    if a_in <= delta or a_out >= np.radians(85.0):
        return None
    outer_d = np.cos(a_out) * h + np.sin(a_out) * ring
    if np.min(outer_d @ camera.basis()[:, 2]) < 0.05:
        return None

    def ndc(d):
        xy = camera.pixel(d)
        return np.stack([2.0 * xy[..., 0] / w - 1.0, 1.0 - 2.0 * xy[..., 1] / hgt],
                        -1).astype(np.float32)

    inner = ndc(np.cos(a_in) * h + np.sin(a_in) * ring)
    outer = ndc(outer_d)
    fan = np.concatenate([ndc(h)[None], inner, inner[:1]])
    band = np.stack([np.concatenate([inner, inner[:1]]), np.concatenate([outer, outer[:1]])],
                    1).reshape(-1, 2)
    return fan, band


def _mat3(m):
    return tuple(np.asarray(m, np.float64).T.ravel())   # column-major


@dataclass
class DrawItem:
    """One object of a frame: an uploaded model and its placement and motion."""

    model: "GpuModel"
    placement: np.ndarray                  # 4x4 model -> world
    velocity: tuple = (0.0, 0.0, 0.0)      # coordinate velocity dx/dt (c = 1)
    spin: tuple = (0.0, 0.0, 0.0)          # angular velocity about the hole (rigid orbit)
    tint: tuple | None = None              # (r, g, b): overrides the model's colours
    kepler: tuple = (0.0, 0.0, 0.0)        # unit normal of a disc whose every point moves on
                                           # its circular geodesic (zero: no such motion)
    emissive: bool = False                 # self-luminous (the light and normals unused)


class _PassTimer:
    """Wall time of each pass, summed by name, with the GL pipeline drained (glFinish) before
    and after it; off unless profiling. GL timer queries were tried first: on llvmpipe they
    time the submission, not the deferred rasterisation (every draw read 0.06 ms, the pass
    before the draws carried the rest), so the pipeline is drained instead."""

    def __init__(self, ctx, on: bool):
        self.ctx, self.on, self.ms = ctx, on, {}

    def __call__(self, name):
        return self._timed(name) if self.on else nullcontext()

    @contextmanager
    def _timed(self, name):
        self.ctx.finish()
        t0 = time.perf_counter()
        yield
        self.ctx.finish()
        self.ms[name] = self.ms.get(name, 0.0) + 1e3 * (time.perf_counter() - t0)

    def result(self) -> dict:
        return dict(self.ms)


@dataclass
class Frame:
    image: np.ndarray                      # (height, width, 3) uint8, row 0 at the top
    stats: dict = field(default_factory=dict)   # empty unless asked for (render(stats=True))
    seconds: float = 0.0
    profile: dict = field(default_factory=dict)  # ms per pass (render(profile=True))


def _linear_texture(ctx, n: int, comps: int, dtype: str, rows: np.ndarray | None = None):
    """A 2D texture of TEX_WIDTH texels a row for n elements of `comps` components, element i
    at texel i, holding `rows` (n, comps) where given (else its storage only); nearest texel
    (integer formats have no other; fetched by texelFetch or imageLoad)."""
    h = max(1, -(-n // TEX_WIDTH))
    data = None
    if rows is not None:
        full = np.zeros((h * TEX_WIDTH, comps), rows.dtype)
        full[:n] = rows
        data = full.tobytes()
    tex = ctx.texture((TEX_WIDTH, h), comps, data, dtype=dtype)
    tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
    return tex


def _sub_image(ctx, vertices: int):
    """The compute tessellator's image of `vertices` generated vertices (2 texels each)."""
    return _linear_texture(ctx, 2 * vertices, 4, "f4")


def edge_lists(faces) -> tuple:
    """Unique edges (m, 2) of a triangle list and, per triangle, the edge opposite each
    corner (n, 3)."""
    f = np.asarray(faces, np.int64)
    e = np.stack([f[:, [1, 2]], f[:, [2, 0]], f[:, [0, 1]]], 1).reshape(-1, 2)
    e.sort(axis=1)
    n = int(e.max()) + 1 if e.size else 1
    keys, inv = np.unique(e[:, 0] * n + e[:, 1], return_inverse=True)   # (1D: 5x faster)
    return np.stack([keys // n, keys % n], 1), inv.reshape(-1, 3)


class GpuModel:
    """A triangle model's vertex and index buffers, its edge lists, and per ray order the
    classifier's
    outputs (plain and tessellation lists, edge levels, vertex images, edge depths) and the
    vertex arrays drawing them."""

    PER_ORDER = ("plain", "tess", "levels", "vimg", "marks", "blocks",
                 "levels_all", "polar", "polar_levels", "sub_verts", "sub_index",
                 "edge_fails", "vshade")
    # what the compute passes hand on as images (scene_classify.glsl: image unit, components,
    # dtype, and texels per vertex, edge or triangle)
    IMAGES = {"vclip": (IMAGE["vclip"], 4, "f4", "vertices", 1),
              "vdir": (IMAGE["vdir"], 4, "f4", "vertices", 1),
              "vflags": (IMAGE["vflags"], 1, "u4", "vertices", 1),
              "edge_depth": (IMAGE["edge_depth"], 1, "i4", "edges", 1),
              "patches": (IMAGE["patches"], 4, "u4", "triangles", 3)}   # (and the sub_img)
    # the model's textures (texture unit); the table is unit 0, the blackbody colours 1, the
    # sky 2 and 3
    MODEL_TEXTURES = {k: TEX[k] for k in ("vertex_tex", "edge_tex", "face_tex", "tri_edge_tex")}

    def __init__(self, renderer, model):
        ctx = renderer.ctx
        temps = (colour.temperature(model.colours) if model.temperatures is None
                 else np.asarray(model.temperatures, np.float64))
        normals, self.closed = outward(model)
        data = np.concatenate([model.vertices, normals, model.colours, temps[:, None]],
                              axis=1).astype(np.float32)
        n = len(model.faces)
        self.triangles = int(n)
        self.vertices = int(len(model.vertices))
        edges, tri_edges = edge_lists(model.faces)
        self.edges = int(len(edges))
        self.vbo = ctx.buffer(np.ascontiguousarray(data).tobytes())
        pad = np.zeros((n, 1), np.uint32)
        nv, one = self.vertices, np.ones((self.vertices, 1), np.float32)
        self.vertex_tex = _linear_texture(ctx, 3 * nv, 4, "f4", np.concatenate(
            [data[:, 0:3], one, data[:, 3:6], np.zeros_like(one), data[:, 6:10]], 1).reshape(-1, 4))
        self.edge_tex = _linear_texture(ctx, self.edges, 2, "u4", edges.astype(np.uint32))
        self.face_tex = _linear_texture(ctx, n, 4, "u4",
                                        np.c_[np.asarray(model.faces, np.uint32), pad])
        self.tri_edge_tex = _linear_texture(ctx, n, 4, "u4",
                                            np.c_[tri_edges.astype(np.uint32), pad])
        for name, (_, comps, dtype, per, k) in self.IMAGES.items():   # (zeroed)
            size = k * getattr(self, per)
            setattr(self, name, {o: _linear_texture(ctx, size, comps, dtype,
                                                    np.zeros((size, comps), dtype))
                                 for o in renderer.orders})
        self.blocks_n = (n + contract.BLOCK - 1) // contract.BLOCK
        sizes = {"plain": 12 * n, "tess": 12 * n, "levels": 16 * n, "vimg": 48 * self.vertices,
                 "marks": 4 * n, "blocks": 24 * self.blocks_n,
                 "levels_all": 16 * n, "polar": 36 * n, "polar_levels": 16 * n,
                 "sub_verts": 0, "sub_index": 0, "edge_fails": 4 * self.edges,
                 "vshade": 16 * self.vertices}
        self.compute_tess = renderer.tessellator == "compute"
        start = SUB_START if self.compute_tess else 0
        self.sub_caps = {o: (start, start) for o in renderer.orders}   # vertices, triangles
        sizes["sub_verts"] = SUB_VERTEX_BYTES * start
        sizes["sub_index"] = SUB_TRIANGLE_BYTES * start
        for name in self.PER_ORDER:
            setattr(self, name, {o: ctx.buffer(reserve=max(sizes[name], 16))
                                 for o in renderer.orders})
        # the compute tessellator's generated vertices near the axis as the rule reads them
        # (scene_subdivide.glsl's bhlut_sub_img: 2 texels each), sized with its buffers
        self.sub_img = {o: _sub_image(ctx, start) for o in renderer.orders}
        self._renderer = renderer
        self._fmt = (self.vbo, "3f 3f 4f", "in_pos", "in_normal", "in_colour")
        self.vaos = {}
        for o, progs in renderer.programs.items():
            # the stored image (clip position, then the ok flag after the direction) and
            # shading as attributes
            self.vaos[o, "plain"] = ctx.vertex_array(
                progs["plain"], [(self.vimg[o], "4f 12x 1f 16x", "in_clip", "in_ok"),
                                 (self.vshade[o], "4f", "in_shade")],
                self.plain[o], index_element_size=4)
            self.vaos[o, "polar"] = ctx.vertex_array(progs["polar"], [self._fmt], self.polar[o])
            self._tess_vao(o)

    def _tess_vao(self, o):
        ctx, progs = self._renderer.ctx, self._renderer.programs[o]
        if (o, "tess") in self.vaos:
            self.vaos[o, "tess"].release()
        if self.compute_tess:   # a generated vertex's clip position, colour and facing
            self.vaos[o, "tess"] = ctx.vertex_array(
                progs["tess"], [(self.sub_verts[o], "4f 4f 1f 12x", "in_clip", "in_colour",
                                 "in_facing")],
                self.sub_index[o], index_element_size=4)
        else:
            self.vaos[o, "tess"] = ctx.vertex_array(progs["tess"], [self._fmt], self.tess[o])

    def grow(self, order: int, vertices: int, triangles: int) -> bool:
        """Grow the compute tessellator's buffers of `order` to hold this many generated
        vertices and index triangles (powers of 2, at most SUB_MAX); False where they hold them
        already, or cannot grow."""
        cv, ct = self.sub_caps[order]
        nv = min(SUB_MAX, max(cv, 1 << max(int(vertices) - 1, 1).bit_length()))
        nt = min(SUB_MAX, max(ct, 1 << max(int(triangles) - 1, 1).bit_length()))
        if (nv, nt) == (cv, ct):
            return False
        ctx = self._renderer.ctx
        for name, size in (("sub_verts", SUB_VERTEX_BYTES * nv),
                           ("sub_index", SUB_TRIANGLE_BYTES * nt)):
            getattr(self, name)[order].release()
            getattr(self, name)[order] = ctx.buffer(reserve=size)
        self.sub_img[order].release()
        self.sub_img[order] = _sub_image(ctx, nv)
        self.sub_caps[order] = (nv, nt)
        self._tess_vao(order)
        return True

    def sub_bindings(self, order: int) -> dict:
        """{binding: storage buffer} of scene_subdivide.glsl (its textures and images are
        those `bind_classify` bound)."""
        return {BIND["vimg"]: self.vimg[order], BIND["sub"]: self.sub_verts[order],
                BIND["sub_index"]: self.sub_index[order]}

    def bindings(self, order: int) -> dict:
        """{binding: storage buffer} of scene_classify.glsl."""
        names = {"plain": self.plain, "tess": self.tess, "levels": self.levels,
                 "vimg": self.vimg, "class": self.marks, "blocks": self.blocks,
                 "levels_all": self.levels_all, "polar": self.polar,
                 "polar_levels": self.polar_levels, "edge_fails": self.edge_fails,
                 "vshade": self.vshade}
        return {BIND[k]: b[order] for k, b in names.items()}

    def bind_classify(self, order: int) -> None:
        """The storage buffers, textures and images of scene_classify.glsl."""
        for k, b in self.bindings(order).items():
            b.bind_to_storage_buffer(k)
        for name, unit in self.MODEL_TEXTURES.items():
            getattr(self, name).use(unit)
        for name, (unit, *_) in self.IMAGES.items():
            getattr(self, name)[order].bind_to_image(unit, read=True, write=True)

    def release(self):
        for vao in self.vaos.values():
            vao.release()
        for b in (self.vbo, *(getattr(self, t) for t in self.MODEL_TEXTURES)):
            b.release()
        for name in (*self.PER_ORDER, *self.IMAGES, "sub_img"):
            for b in getattr(self, name).values():
                b.release()


class Renderer:
    """Draws DrawItems for a Camera from a bhlut Table (the orders it has, or `orders`; None:
    the hole's shadow and the sky alone, no items)."""

    def __init__(self, table, size, *, orders=None, ctx=None, max_depth: int = MAX_DEPTH,
                 tol_px: float = 1.0, cull: bool = True, all_tess: bool = False,
                 sub_check: bool = True, tessellator: str = "compute", indirect: bool = True,
                 polar: bool = True, cache=None, light_time: bool = False):
        """`all_tess` sends every triangle through the tessellator and `sub_check=False`
        skips the rule on generated triangles: both only to measure the alternatives
        (benchmarks/render_fps.py), as are `tessellator="stages"` (the tessellation list
        through GL's tessellation stages, the way before the compute tessellator),
        `tessellator="geometry"` (cut by a geometry shader, at most depth 3) and
        `indirect=False` (the counts read back after the compute passes and the draws sized on
        the host: the frame waits for the GPU once; the way before indirect draws).
        `polar=False` drops the primary-image triangles the axis pierces, as the paper does,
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
        if tessellator not in TESSELLATORS:
            raise ValueError(f"tessellator must be one of {TESSELLATORS}, got {tessellator!r}")
        self.tessellator = tessellator
        self.indirect = bool(indirect)
        self.programs = {o: _programs(ctx, tessellator, light_time, layer_defines(table, o))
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
                put(prog, "bhlut_all_tess", 1.0 if all_tess else 0.0)
                put(prog, "bhlut_sub_check", 1.0 if sub_check else 0.0)
                put(prog, "bhlut_compute_tess", 1.0 if tessellator == "compute" else 0.0)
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
                "bhlut_cam": _mat3(cam.basis()), "bhlut_focal": tuple(map(float, cam.focal)),
                "bhlut_viewport": tuple(float(x) for x in self.size)}

    @staticmethod
    def _object_values(it: DrawItem) -> dict:
        """An object's uniforms, formed once a frame and set on each program that draws it."""
        m = np.asarray(it.placement, np.float64)
        vals = {"bhlut_model": tuple(m.T.ravel()),
                "bhlut_normal_matrix": _mat3(np.linalg.inv(m[:3, :3]).T),
                "bhlut_velocity": tuple(float(x) for x in it.velocity),
                "bhlut_spin": tuple(float(x) for x in it.spin),
                "bhlut_use_tint": 0.0 if it.tint is None else 1.0,
                "bhlut_closed": 1.0 if it.model.closed else 0.0,
                "bhlut_kepler": tuple(float(x) for x in it.kepler),
                "bhlut_emissive": 1.0 if it.emissive else 0.0}
        if it.tint is not None:
            t = float(colour.temperature(np.asarray(it.tint, np.float64)))
            vals["bhlut_tint"] = (*(float(c) for c in it.tint), t)
        return vals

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
        objects = [self._object_values(it) for it in items]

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
            if model.compute_tess:   # the compute tessellator, sized by pass 5 (indirect)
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
        counts = None if self.indirect else \
            np.frombuffer(self.stats_buf.read(), np.uint32).reshape(-1, stride // 4)
        tess_mode = moderngl.PATCHES if self.tessellator == "stages" else moderngl.TRIANGLES
        for s, (o, i) in enumerate(slots):
            progs, model = self.programs[o], items[i].model
            self.textures[o].use(TEX["table"])
            self.stats_buf.bind_to_storage_buffer(BIND["stats"], offset=s * stride, size=stride)
            model.levels[o].bind_to_storage_buffer(BIND["levels"])
            model.polar_levels[o].bind_to_storage_buffer(BIND["polar_levels"])
            for kind, mode, cmd in (("plain", moderngl.TRIANGLES, CMD_PLAIN),
                                    ("tess", tess_mode, CMD_TESS),
                                    ("polar", moderngl.PATCHES, CMD_POLAR)):
                set_object(progs[kind], i)
                with timer(f"draw {kind} (order {o})"):
                    if counts is None:
                        model.vaos[o, kind].render_indirect(
                            self.stats_buf, mode, count=1,
                            first=s * per_slot + 4 * cmd // COMMAND_BYTES)
                    elif counts[s, cmd]:
                        model.vaos[o, kind].render(mode, vertices=int(counts[s, cmd]))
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
        if stats or any(it.model.compute_tess for it in items):   # after the frame: no wait
            counts = np.frombuffer(self.stats_buf.read(), np.uint32).reshape(-1, stride // 4)
            counts = counts[:len(slots)].astype(np.int64)
            # the compute tessellator's buffers too small: grown, and the frame drawn again
            grown = [items[i].model.grow(o, counts[s, SUB_NEED_VERTICES],
                                         counts[s, SUB_NEED_TRIANGLES])
                     for s, (o, i) in enumerate(slots) if items[i].model.compute_tess]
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
