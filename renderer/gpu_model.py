"""A triangle model on the GPU: its vertex and index buffers, the textures the compute passes
read it from, its edge lists, and per ray order the classifier's outputs and the compute
tessellator's buffers (which grow as a frame needs)."""

from __future__ import annotations

import moderngl
import numpy as np

from . import colour, contract
from .triangle_model import outward

BIND, IMAGE, TEX = contract.BUFFERS, contract.IMAGES, contract.TEXTURES
SUB_VERTEX_BYTES, SUB_TRIANGLE_BYTES = 48, 12   # a generated vertex (3 vec4), index triangle
SUB_PER = 8            # generated vertices or triangles an invocation (scene_subdivide.glsl)
TEX_WIDTH = 4096        # texels a row of the classifier's textures and images (element i at
                        # texel i: scene_classify.glsl's bhlut_texel)
SUB_START = 1 << 15     # the compute tessellator's first capacity (vertices, index triangles)
SUB_MAX = 1 << 23       # and its largest (400 MB of vertices): beyond, the frame draws no patches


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
    outputs (plain and polar lists, edge levels, vertex images, edge depths, the compute
    tessellator's generated triangles) and the
    vertex arrays drawing them."""

    PER_ORDER = ("plain", "vimg", "marks", "blocks",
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
        sizes = {"plain": 12 * n, "vimg": 48 * self.vertices,
                 "marks": 4 * n, "blocks": 24 * self.blocks_n,
                 "levels_all": 16 * n, "polar": 36 * n, "polar_levels": 16 * n,
                 "sub_verts": 0, "sub_index": 0, "edge_fails": 4 * self.edges,
                 "vshade": 16 * self.vertices}
        start = SUB_START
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
        # a generated vertex's clip position, colour and facing
        self.vaos[o, "tess"] = ctx.vertex_array(
            progs["tess"], [(self.sub_verts[o], "4f 4f 1f 12x", "in_clip", "in_colour",
                             "in_facing")],
            self.sub_index[o], index_element_size=4)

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

    # the storage buffers of the compute passes: (contract name, attribute, per order)
    CLASSIFY_BUFFERS = (("plain", "plain"), ("vimg", "vimg"), ("class", "marks"),
                        ("blocks", "blocks"),
                        ("levels_all", "levels_all"), ("polar", "polar"),
                        ("polar_levels", "polar_levels"), ("edge_fails", "edge_fails"),
                        ("vshade", "vshade"))
    SUBDIVIDE_BUFFERS = (("vimg", "vimg"), ("sub", "sub_verts"), ("sub_index", "sub_index"))

    def sub_bindings(self, order: int) -> dict:
        """{binding: storage buffer} of scene_subdivide.glsl (its textures and images are
        those `bind_classify` bound)."""
        return {BIND[k]: getattr(self, a)[order] for k, a in self.SUBDIVIDE_BUFFERS}

    def bindings(self, order: int) -> dict:
        """{binding: storage buffer} of scene_classify.glsl."""
        return {BIND[k]: getattr(self, a)[order] for k, a in self.CLASSIFY_BUFFERS}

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
