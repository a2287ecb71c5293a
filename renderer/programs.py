"""The GL programs of one ray order: the classifier's compute passes, the compute
tessellator's, and the draws of the plain list, the tessellator's triangles and the polar
list; each stage's source is its shader file with its includes
(`renderer.gl.program_source`)."""

from __future__ import annotations

from .gl import program_source
from .gpu_model import SUB_PER, TEX_WIDTH

def _programs(ctx, light_time: bool = False, layer: tuple = ()) -> dict:
    """The programs of one ray order: the compute passes (1-6 classify, 7-8 the compute
    tessellator), and the draws: "plain", "polar" and the generated triangles' "tess".
    `layer`: the order's table layer compiled in (`lookup_gpu.layer_defines`)."""
    extra = (*layer, *(("BHLUT_LIGHT_TIME 1",) if light_time else ()))

    def src(name, *defines):
        return program_source(name, *defines, *extra)

    frag = src("scene_frag.glsl")
    tess = ctx.program(vertex_shader=src("scene_sub_vert.glsl"), fragment_shader=frag)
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
    for k in (7, 8):
        progs[f"pass{k}"] = ctx.compute_shader(src(
            "scene_subdivide.glsl", f"BHLUT_PASS {k}", f"BHLUT_SUB_PER {SUB_PER}",
            f"BHLUT_TEX_WIDTH {TEX_WIDTH}"))
    return progs
