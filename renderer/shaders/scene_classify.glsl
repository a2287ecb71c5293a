// Compute passes run before drawing an object for one ray order (compiled three times, with
// BHLUT_PASS 1, 2, 3):
// 1. every vertex: model to world, table lookup, projection and frequency ratio (bhlut_vimg),
//    and its shading (bhlut_vshade): the plain list's vertex stage only fetches them (llvmpipe
//    runs vertex stages on one thread, compute passes on every core);
// 2. every edge (each shared edge once, so neighbours agree and the mesh stays closed): the
//    paper's edge rule (bhlut_edge.glsl) gives its depth: depth 0 here, the edges bent at
//    depth 0 listed for the depth search (2b, with BHLUT_EDGE_SEARCH defined, dispatched
//    indirectly over the list);
// 3. every triangle: triangles whose edges all stay straight on screen are marked for the
//    plain list (drawn by the vertex stage alone), the others for the tessellation list with
//    their edge levels; triangles failing at the largest depth are dropped, those wholly off
//    screen or facing away (with straight edges) or inside the horizon culled;
// 4.-6. the lists are compacted in triangle order (4: marks counted per block of BHLUT_BLOCK
//    triangles, 5: the blocks' offsets and the draw counts, 6: each block's triangles written
//    at their offsets). Appending with an atomic counter instead left the order to the
//    threads' race, and where two fragments tie in depth the draw order picks the winner: the
//    same scene rendered differently at thousands of pixels from run to run. With the compute
//    tessellator (scene_subdivide.glsl) passes 4-6 also lay out its output: per tessellation-list
//    triangle its generated vertices, index triangles and work units, offsets in the same order.
#include "bhlut_edge.glsl"
#include "bhlut_shade.glsl"
#include "bhlut_polar.glsl"
#include "bhlut_model_tex.glsl"
#include "bhlut_axis.glsl"
#if BHLUT_PASS == 5
layout(local_size_x = BHLUT_SERIAL_GROUP) in;
#elif BHLUT_PASS >= 4
// one invocation a block of BHLUT_BLOCK triangles, which it runs through in order: no shared
// memory and no barrier (llvmpipe runs a workgroup with a barrier as coroutines, one switch
// an invocation a barrier: with 256-invocation blocks that cost passes 4 and 6 most of their
// time), and 8 a workgroup, the width of this driver's SIMD lanes
layout(local_size_x = BHLUT_BLOCK_GROUP) in;
#else
layout(local_size_x = BHLUT_GROUP) in;
#endif
// A triangle's list, BHLUT_PLAIN_LIST, BHLUT_TESS_LIST, BHLUT_POLAR_LIST, or none (BHLUT_NONE,
// BHLUT_CULLED, BHLUT_DROPPED: renderer/contract.py), marked by pass 3 and counted per block by
// pass 4 (an atomic counter a triangle in pass 3 cost it 40% of its time).

// the statistics block of the draw (renderer/contract.py: its fields, their offsets, and what
// the host reads of them): counters, the three lists' indirect draw commands (their counts
// written by pass 5 from the compacted lists' sizes, so the frame never waits for a read-back),
// the compute tessellator's dispatches and sizes, and the edge rule's depth search
layout(std430, binding = BHLUT_BIND_STATS) buffer BhlutStats { BHLUT_STATS_MEMBERS };
#if BHLUT_PASS <= 3
// What passes 1-3 hand on, as images laid out as bhlut_model_tex.glsl's textures (loaded for
// all lanes at once): per vertex (pass 1) its clip position, its direction and ok flag (as in
// bhlut_vimg), its flags (BHLUT_V_*); per edge (passes 2 and 2b) its depth.
layout(rgba32f, binding = BHLUT_IMAGE_VCLIP) uniform image2D bhlut_vclip_img;
layout(rgba32f, binding = BHLUT_IMAGE_VDIR) uniform image2D bhlut_vdir_img;
layout(r32ui, binding = BHLUT_IMAGE_VFLAGS) uniform uimage2D bhlut_vflags_img;
layout(r32i, binding = BHLUT_IMAGE_EDGE_DEPTH) uniform iimage2D bhlut_edge_depth_img;
#endif

uvec3 bhlut_face(uint t) {
    return texelFetch(bhlut_face_tex, bhlut_texel(t), 0).xyz;
}
#if BHLUT_PASS == 6
layout(std430, binding = BHLUT_BIND_PLAIN) writeonly buffer BhlutPlain { uint bhlut_plain[]; };
#endif
layout(std430, binding = BHLUT_BIND_VIMG) buffer BhlutVimg { vec4 bhlut_vimg[]; };  // clip, (dir, ok), (emit, shift)
layout(std430, binding = BHLUT_BIND_CLASS) buffer BhlutClass { uint bhlut_class[]; };   // a triangle's list
layout(std430, binding = BHLUT_BIND_BLOCKS) buffer BhlutBlocks { uint bhlut_blocks[]; }; // 3 a block
layout(std430, binding = BHLUT_BIND_LEVELS_ALL) buffer BhlutLevelsAll { vec4 bhlut_levels_all[]; };
// (this driver counts every declared block, used or not: at most 16 a shader)
#if BHLUT_PASS == 6
layout(std430, binding = BHLUT_BIND_POLAR) writeonly buffer BhlutPolar { uint bhlut_polar[]; };  // 9 a triangle
layout(std430, binding = BHLUT_BIND_POLAR_LEVELS) writeonly buffer BhlutPolarLevels { vec4 bhlut_polar_levels[]; };
// the compute tessellator's patches (scene_subdivide.glsl reads them), 3 texels a
// tessellation-list triangle: its vertices, its levels (float bits), the offsets of its
// generated vertices, index triangles and work units
layout(rgba32ui, binding = BHLUT_IMAGE_PATCHES) writeonly uniform uimage2D bhlut_patch_img;
#elif BHLUT_PASS == 2
layout(std430, binding = BHLUT_BIND_EDGE_FAILS) buffer BhlutEdgeFails { uint bhlut_edge_fails[]; };
#elif BHLUT_PASS == 1
// a vertex's shaded colour and facing (bhlut_shade.glsl), read by the plain list's vertex stage
layout(std430, binding = BHLUT_BIND_VSHADE) writeonly buffer BhlutVshade { vec4 bhlut_vshade[]; };
uniform mat3 bhlut_normal_matrix;
uniform vec4 bhlut_tint;
uniform float bhlut_use_tint;
#endif
// a vertex's flags (pass 1, bhlut_vflags_img): what pass 3 needs of its image and shading
// in one word
const uint BHLUT_V_OK = 1u;         // drawn (outside the horizon)
const uint BHLUT_V_OUT = 62u;       // beyond the clip planes x = w, x = -w, y = w, y = -w, and
                                    // w <= 0 (bits 1-5): a triangle all of whose corners are
                                    // beyond one of them is wholly off screen
const uint BHLUT_V_BACK = 64u;      // a closed model's vertex facing away (bhlut_facing < 0)
const uint BHLUT_V_SIDES = 1920u;   // strictly on the + / - side of the planes through the
                                    // axis normal to e1 and to e2 (bits 7-10, bhlut_axis_sides)

uniform mat4 bhlut_model;
uniform uint bhlut_count;     // vertices, edges or triangles of the pass
uniform float bhlut_cull;     // 1: cull triangles wholly outside the view
uniform uint bhlut_sub_vcap;  // its buffers' capacity: vertices and index triangles
uniform uint bhlut_sub_tcap;
// a tessellated triangle closer to the axis than this many times its size has its generated
// triangles checked by the edge rule again (scene_subdivide_triangles.glsl)
const float BHLUT_NEAR_AXIS = 16.0;

vec3 bhlut_vertex(uint i) {
    return (bhlut_model * vec4(bhlut_model_texel(i, 0u).xyz, 1.0)).xyz;
}

#if BHLUT_PASS <= 3
BhlutImage bhlut_stored(uint i) {
    BhlutImage im;
    im.clip = imageLoad(bhlut_vclip_img, bhlut_texel(i));
    vec4 d = imageLoad(bhlut_vdir_img, bhlut_texel(i));
    im.dir = d.xyz;
    im.ok = d.w > 0.5;
    return im;
}
#endif

// A triangle for the polar list, its edges' levels; those failing at the largest depth are
// stored negative, cut at the largest depth uniformly in azimuth round the axis line
// (bhlut_polar.glsl: points of the edge alone, so the piece across it meets the same ones).
void bhlut_polar_edges(uint t, int k0, int k1, int k2) {
    bhlut_class[t] = BHLUT_POLAR_LIST;
    ivec3 k = ivec3(k0, k1, k2);
    ivec3 km = min(k, ivec3(bhlut_max_depth));
    vec3 l = vec3(float(1 << km.x), float(1 << km.y), float(1 << km.z));
    bhlut_levels_all[t] = vec4(mix(l, -l, vec3(greaterThan(k, ivec3(bhlut_max_depth)))), 0.0);
}


#if BHLUT_PASS >= 4
#include "scene_compact.glsl"
#endif

void main() {
    uint t = gl_GlobalInvocationID.x;
#if BHLUT_PASS >= 4
    bhlut_compact(t);
    return;
#endif
    if (t >= bhlut_count) return;
#if BHLUT_PASS == 1
    vec3 P = bhlut_vertex(t);
    BhlutImage im = bhlut_image(P);
    vec4 dir_ok = vec4(im.dir, im.ok ? 1.0 : 0.0);
    bhlut_vimg[3u * t] = im.clip;
    bhlut_vimg[3u * t + 1u] = dir_ok;
    imageStore(bhlut_vclip_img, bhlut_texel(t), im.clip);
    imageStore(bhlut_vdir_img, bhlut_texel(t), dir_ok);
    float shift = bhlut_shift(P, im);
    bhlut_vimg[3u * t + 2u] = vec4(im.emit, shift);
    vec3 n = normalize(bhlut_normal_matrix * bhlut_model_texel(t, 1u).xyz);
    vec4 c = bhlut_use_tint > 0.5 ? bhlut_tint : bhlut_model_texel(t, 2u);
    float facing = bhlut_facing(n, im.emit, P);
    bhlut_vshade[t] = vec4(bhlut_shade(P, n, c, im.emit, shift, im.ok).rgb, facing);
    vec4 q = im.clip;
    uint flags = (im.ok ? BHLUT_V_OK : 0u) | (q.x > q.w ? 2u : 0u) | (q.x < -q.w ? 4u : 0u)
                 | (q.y > q.w ? 8u : 0u) | (q.y < -q.w ? 16u : 0u) | (q.w <= 0.0 ? 32u : 0u)
                 | (facing < 0.0 ? BHLUT_V_BACK : 0u) | bhlut_axis_sides(P);
    imageStore(bhlut_vflags_img, bhlut_texel(t), uvec4(flags));
#elif BHLUT_PASS == 2 && defined(BHLUT_EDGE_SEARCH)
    // pass 2b: the depth search for the edges pass 2 found bent
    if (t >= edge_fails) return;
    uint e = bhlut_edge_fails[t];
    uvec2 ab = texelFetch(bhlut_edge_tex, bhlut_texel(e), 0).xy;
    uint a = ab.x, b = ab.y;
    imageStore(bhlut_edge_depth_img, bhlut_texel(e),
               ivec4(bhlut_edge_depth(bhlut_vertex(a), bhlut_vertex(b), bhlut_stored(a),
                                      bhlut_stored(b))));
#elif BHLUT_PASS == 2
    uvec2 ab = texelFetch(bhlut_edge_tex, bhlut_texel(t), 0).xy;
    uint a = ab.x, b = ab.y;
    if (bhlut_edge_straight(bhlut_vertex(a), bhlut_vertex(b), bhlut_stored(a), bhlut_stored(b))) {
        imageStore(bhlut_edge_depth_img, bhlut_texel(t), ivec4(0));
    } else {
        uint i = atomicAdd(edge_fails, 1u);
        bhlut_edge_fails[i] = t;
        atomicMax(edge_groups[0], i / uint(BHLUT_GROUP) + 1u);
    }
#elif BHLUT_PASS == 3
    uvec3 f = bhlut_face(t);
    uint i0 = f.x, i1 = f.y, i2 = f.z;
    uint f0 = imageLoad(bhlut_vflags_img, bhlut_texel(i0)).x;
    uint f1 = imageLoad(bhlut_vflags_img, bhlut_texel(i1)).x;
    uint f2 = imageLoad(bhlut_vflags_img, bhlut_texel(i2)).x;
    uint all3 = f0 & f1 & f2;   // a flag all three corners have
    if (((f0 | f1 | f2) & BHLUT_V_OK) == 0u) { bhlut_class[t] = BHLUT_CULLED; return; }
    // edge e is opposite corner e (GL's outer tessellation level order)
    uvec3 te = texelFetch(bhlut_tri_edge_tex, bhlut_texel(t), 0).xyz;
    int k0 = imageLoad(bhlut_edge_depth_img, bhlut_texel(te.x)).x;
    int k1 = imageLoad(bhlut_edge_depth_img, bhlut_texel(te.y)).x;
    int k2 = imageLoad(bhlut_edge_depth_img, bhlut_texel(te.z)).x;
    int kmax = max(k0, max(k1, k2));
    // Wholly outside one clip plane, or (a plain triangle's fragments interpolate its corners'
    // facing, which scene_frag.glsl discards where negative) facing away at all three corners:
    // a plain triangle that would draw nothing.
    bool unseen = bhlut_cull > 0.5 && (all3 & (BHLUT_V_OUT | BHLUT_V_BACK)) != 0u;
    if (kmax == 0 && (all3 & BHLUT_V_SIDES) != 0u) {
        // (the common case: straight edges and clear of the axis, no position needed)
        bhlut_class[t] = unseen ? BHLUT_CULLED : BHLUT_PLAIN_LIST;
        return;
    }
    // A triangle round the axis (behind the hole for both orders, in front of it as well for
    // order 2) maps to an annulus round the Einstein ring: its edges stay arcs of the ring at
    // any depth, so the paper's recursion never ends for it; the paper drops it, this draws
    // it as polar patches behind the hole (both orders; order 2's triangles pierced in front
    // of the hole, whose images lie at the photon ring, are dropped).
    vec3 axis = normalize(bhlut_viewer);
    vec3 A = bhlut_vertex(i0), B = bhlut_vertex(i1), C = bhlut_vertex(i2);
    bool ring = bhlut_pierced(A, B, C, -axis) || (bhlut_order == 2 && bhlut_pierced(A, B, C, axis));
    if (kmax > bhlut_max_depth || ring) {
        // pierced ones drawn in polar coordinates round the axis (bhlut_polar.glsl)
        if (bhlut_polar_fits(A, B, C, kmax > bhlut_max_depth)) {
            bhlut_polar_edges(t, k0, k1, k2);
            return;
        }
        bhlut_class[t] = BHLUT_DROPPED;
        return;
    }
    if (kmax == 0) {
        bhlut_class[t] = unseen ? BHLUT_CULLED : BHLUT_PLAIN_LIST;
        return;
    }
    // Near the axis the map bends faster inside a triangle than along its edges: only there
    // does the compute tessellator check the generated triangles (inner level stored negative).
    float size = max(length(A - B), max(length(B - C), length(C - A)));
    vec3 Q[7] = vec3[7](A, B, C, 0.5 * (A + B), 0.5 * (B + C), 0.5 * (C + A), (A + B + C) / 3.0);
    float near = 1e30;
    for (int q = 0; q < 7; ++q) {
        near = min(near, bhlut_ray_distance(Q[q], -axis));
        if (bhlut_order == 2) near = min(near, bhlut_ray_distance(Q[q], axis));
    }
    bhlut_class[t] = BHLUT_TESS_LIST;
    bool check = near < BHLUT_NEAR_AXIS * size;
    float inner = float(1 << kmax) * (check ? -1.0 : 1.0);
    bhlut_levels_all[t] = vec4(float(1 << k0), float(1 << k1), float(1 << k2), inner);
#endif
}
