"""A table layer on the GPU: its mesh uniforms, its compiled-in choices and its 3D texture
(what every program that runs `bhlut_lookup.glsl` needs)."""

from __future__ import annotations

import numpy as np

from bhlut.mesh import AXES, viewer_log_range, warp_constants

from .gl import set_uniform



def set_mesh_uniforms(prog, table, order: int) -> None:
    """Inject the layer of a table's order into a program that includes bhlut_lookup.glsl:
    its mesh, viewer range and the registry codes of its mapping, base and interpolation."""
    lay = table.layer(order)
    g, p = lay.grid, lay.params
    ends = np.array([warp_constants(p, ax) for ax in AXES]).T   # (6, axis)
    values = {
        "bhlut_warp_c": (p.v_c, p.u_c, p.t_c), "bhlut_warp_w": (p.v_w, p.u_w, p.t_w),
        "bhlut_warp_c2": (p.v_c2, p.u_c2, p.t_c2),
        **{f"bhlut_warp_{k}": tuple(ends[j]) for j, k in enumerate(("k", "a0", "a1", "k2", "b0",
                                                                     "b1"))},
        "bhlut_l_range": viewer_log_range(lay.viewer),
        "bhlut_size": (g.nt, g.nu, g.nv), "bhlut_mapping": lay.mapping.code,
        "bhlut_base": lay.base.code, "bhlut_interp": lay.interpolation.code,
    }
    for name, value in values.items():
        set_uniform(prog, name, value)


def layer_defines(table, order: int) -> tuple:
    """`#define`s that compile the layer's mapping, base, interpolation and viewer-texel count
    into bhlut_lookup.glsl (the renderer's programs: one table each) in place of uniforms, so
    the lookup carries no branch on them; the same values either way."""
    lay = table.layer(order)
    return (f"BHLUT_LAYER_MAPPING {lay.mapping.code}", f"BHLUT_LAYER_BASE {lay.base.code}",
            f"BHLUT_LAYER_INTERP {lay.interpolation.code}", f"BHLUT_LAYER_NV {lay.grid.nv}")


def upload_table(ctx, table, order: int, *, linear: bool = True):
    """A 3D RGBA32F texture of one order (width nt, height nu, depth nv), clamped to edge."""
    g = table.mesh(order)[0]
    tex = ctx.texture3d((g.nt, g.nu, g.nv), 4, np.ascontiguousarray(table.data[order]).tobytes(),
                        dtype="f4")
    tex.repeat_x = tex.repeat_y = tex.repeat_z = False
    import moderngl

    f = moderngl.LINEAR if linear else moderngl.NEAREST
    tex.filter = (f, f)
    return tex
