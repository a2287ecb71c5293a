"""The contract between the renderer's Python and its shaders, defined once: storage-buffer
bindings, image and texture units, the statistics block's layout, the triangle list codes and
the compute workgroup sizes. `defines()` gives them as `#define`s for every shader's header
(`renderer.gl.header`); the shaders name them (BHLUT_BIND_*, BHLUT_IMAGE_*, BHLUT_TEX_*,
BHLUT_STAT_*, BHLUT_*_LIST, BHLUT_GROUP, ...) and hold no number of their own
(tests/test_architecture.py fails on a literal binding, unit, offset or workgroup size)."""

from __future__ import annotations

# storage-buffer binding points
BUFFERS = {
    "stats": 0,          # a draw's statistics block (STATS_BLOCK), also its indirect commands
    "plain": 3,          # the plain list: index triangles drawn by the vertex stage alone
    "vimg": 6,           # per vertex: clip position, (direction, ok), (emission, shift)
    "class": 10,         # per triangle: the list it goes to (LISTS)
    "blocks": 11,        # per block of BLOCK triangles: its lists' counts, then offsets
    "levels_all": 12,    # per triangle: its levels (before compaction)
    "polar": 13,         # the polar list (three patches a triangle)
    "polar_levels": 14,  # the polar list's edge levels
    "edge_fails": 16,    # the edges not straight at depth 0 (the depth search's input)
    "vshade": 17,        # per vertex: shaded colour and facing
    "sub": 18,           # the compute tessellator's generated vertices
    "sub_index": 19,     # ... and index triangles
}

# image units
IMAGES = {"vclip": 0, "vdir": 1, "vflags": 2, "edge_depth": 3, "sub": 4, "patches": 5}

# texture units
TEXTURES = {"table": 0, "blackbody": 1, "sky_table": 2, "sky_image": 3,
            "vertex_tex": 4, "edge_tex": 5, "face_tex": 6, "tri_edge_tex": 7}

# The statistics block of one draw (uints, in order; "n_" fields are the counters the host
# reports): the draw commands are DrawElementsIndirectCommand {count, instanceCount,
# firstIndex, baseVertex, baseInstance} (the host writes instanceCount = 1), the groups
# DispatchIndirectCommand {x, y, z} (the host writes y = z = 1).
STATS_BLOCK = (
    ("n_triangles", 1),        # triangles submitted
    ("n_tessellated", 1),      # triangles with some edge cut (the tessellation list)
    ("depth_sum", 1),          # sum over the tessellation list of the largest edge depth
    ("n_dropped", 1),          # triangles not drawn: depth limit reached
    ("n_culled", 1),           # triangles outside the view or inside the horizon
    ("n_plain", 1),            # (the host's: plain_cmd[0] / 3)
    ("n_sub_drawn", 1),        # generated triangles drawn
    ("n_sub_dropped", 1),      # generated triangles not drawn: they would need a deeper cut
    ("n_polar", 1),            # (the host's: polar_cmd[0] / 9)
    ("n_sub_cut", 1),          # generated triangles drawn with some edge cut by the rule
    ("plain_cmd", 5),          # the plain list's draw command
    ("tess_cmd", 5),           # the tessellation list's
    ("polar_cmd", 5),          # the polar list's (three patches a triangle)
    ("sub_vertex_groups", 3),  # the compute tessellator's vertex pass dispatch
    ("sub_unit_groups", 3),    # ... its triangle pass dispatch
    ("sub_need_vertices", 1),  # the vertices and index triangles it needs (the host compares
    ("sub_need_triangles", 1),  # them with the buffers' capacity)
    ("sub_units", 1),          # its work units (generated triangles)
    ("edge_groups", 3),        # the depth search's dispatch over the edges that failed
    ("edge_fails", 1),         # how many failed (pass 2 appends them)
)


def stat_offset(name: str) -> int:
    """uint offset of a field of STATS_BLOCK."""
    at = 0
    for field, size in STATS_BLOCK:
        if field == name:
            return at
        at += size
    raise KeyError(name)


STATS_UINTS = sum(size for _, size in STATS_BLOCK)
# the counters the host reports by name: the block's first ten uints
COUNTERS = tuple(f.removeprefix("n_") for f, _ in STATS_BLOCK[:10])

# a triangle's list (the classifier's marks)
LISTS = {"none": 0, "plain": 1, "tess": 2, "polar": 3, "culled": 4, "dropped": 5}

GROUP = 64           # invocations a workgroup of the per-element compute passes
SERIAL_GROUP = 1     # pass 5's one invocation (the blocks' offsets, in order)
BLOCK = 256          # triangles a block of the list compaction (passes 4-6)
BLOCK_GROUP = 8      # invocations a workgroup of passes 4 and 6 (one a block; this driver's
                     # SIMD width: a barrier-free block loop, no shared memory)


def _stats_members() -> str:
    return " ".join(f"uint {f}[{n}];" if n > 1 else f"uint {f};" for f, n in STATS_BLOCK)


def defines() -> tuple:
    """The contract's `#define` texts (for `renderer.gl.header`)."""
    out = [f"BHLUT_BIND_{k.upper()} {v}" for k, v in BUFFERS.items()]
    out += [f"BHLUT_IMAGE_{k.upper()} {v}" for k, v in IMAGES.items()]
    out += [f"BHLUT_TEX_{k.upper()} {v}" for k, v in TEXTURES.items()]
    out += [f"BHLUT_STAT_{f.removeprefix('n_').upper()} {stat_offset(f)}"
            for f, _ in STATS_BLOCK]
    out += [f"BHLUT_STATS_MEMBERS {_stats_members()}"]
    out += [f"BHLUT_{k.upper()}{'' if k in ('none', 'culled', 'dropped') else '_LIST'} {v}u"
            for k, v in LISTS.items()]
    out += [f"BHLUT_GROUP {GROUP}", f"BHLUT_SERIAL_GROUP {SERIAL_GROUP}", f"BHLUT_BLOCK {BLOCK}",
            f"BHLUT_BLOCK_GROUP {BLOCK_GROUP}"]
    return tuple(out)
