"""The shader lookup (bhlut_lookup.glsl) run over arrays in a compute shader: the tests' oracle
that the GLSL mapping and lookup agree with `Table.sample`, and a measure of what the
fixed-function filter (`texture()` with GL_LINEAR) of this driver does. Its own small program's
buffers are its own (bindings 0-3), not the renderer's contract."""

from __future__ import annotations

import numpy as np

from renderer.gl import header, shader_source
from renderer.lookup_gpu import layer_defines, set_mesh_uniforms, upload_table

_COMPUTE = """
layout(local_size_x = BHLUT_GROUP) in;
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
    prog.run(group_x=(n + 63) // 64)   # (BHLUT_GROUP = 64 invocations a group)
    ctx.finish()
    out = [np.frombuffer(b.read(), np.float32).reshape(n, 4) for b in bufs[1:]]
    for b in bufs:
        b.release()
    tex.release()
    prog.release()
    return out[0][:, :3], out[1], out[2]
