"""Run the shader lookup (bhlut_lookup.glsl) over arrays in a compute shader.

Used to test that the GLSL mapping and lookup agree with `Table.sample`, and to measure what
the fixed-function filter (`texture()` with GL_LINEAR) of this driver does.
"""

from __future__ import annotations

import numpy as np

from bhlut.mesh import AXES, viewer_log_range, warp_constants

from .gl import header, set_uniform, shader_source

_COMPUTE = """
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer In { vec4 vpt[]; };
layout(std430, binding = 1) writeonly buffer OutTc { vec4 tc_out[]; };
layout(std430, binding = 2) writeonly buffer OutV { vec4 val_out[]; };
layout(std430, binding = 3) writeonly buffer OutH { vec4 hw_out[]; };
uniform sampler3D table;
uniform int count;
%s
void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= uint(count)) return;
    vec4 q = vpt[i];
    vec3 tc = bhlut_texcoord(q.x, q.y, q.z);
    tc_out[i] = vec4(tc, 0.0);
    val_out[i] = bhlut_lookup(table, q.x, q.y, q.z);
    hw_out[i] = texture(table, tc) - bhlut_trilinear(table, tc);
}
"""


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


def gpu_lookup(ctx, table, order: int, v, p, theta, *, compiled: bool = False):
    """Texture coordinates, shader lookup, and the fixed-function `texture()` value minus the
    texelFetch trilinear one (bhlut_trilinear), float32. `compiled`: the layer's codes compiled
    in (`layer_defines`, as the renderer does) instead of set as uniforms."""
    v, p, theta = np.broadcast_arrays(*(np.asarray(x, np.float32) for x in (v, p, theta)))
    n = v.size
    defines = layer_defines(table, order) if compiled else ()
    src = header(*defines) + _COMPUTE % shader_source("bhlut_lookup.glsl")
    prog = ctx.compute_shader(src)
    set_mesh_uniforms(prog, table, order)
    tex = upload_table(ctx, table, order)
    tex.use(0)
    prog["table"].value = 0
    prog["count"].value = n
    data = np.stack([v.ravel(), p.ravel(), theta.ravel(), np.zeros(n, np.float32)], -1)
    bufs = [ctx.buffer(data.astype(np.float32).tobytes())]
    bufs += [ctx.buffer(reserve=16 * n) for _ in range(3)]
    for i, b in enumerate(bufs):
        b.bind_to_storage_buffer(i)
    prog.run(group_x=(n + 63) // 64)
    ctx.finish()
    out = [np.frombuffer(b.read(), np.float32).reshape(n, 4) for b in bufs[1:]]
    for b in bufs:
        b.release()
    tex.release()
    prog.release()
    return out[0][:, :3], out[1], out[2]
