// The compute tessellator: the tessellation list (scene_classify.glsl) cut into triangles by
// two compute passes, then drawn by one indexed draw whose vertex stage only fetches
// (scene_sub_vert.glsl). Mesa's tessellation stages run on one thread and cost about 1.6 us a
// generated triangle on llvmpipe (the lookups are not the cost: without them the stages took
// as long); compute passes run on every core, and a plain draw costs about 0.3 us a triangle.
// A triangle with edge levels (l0, l1, l2) (powers of 2, edge e opposite corner e) and inner
// level n = max(l) is cut uniformly into n^2 triangles on the grid of barycentric points
// (k0, k1, k2) / n; a grid point on edge e is moved to the nearest of that edge's l_e + 1
// points, so the triangle across it, cut at the same level, meets it without a crack (the
// triangles squeezed to nothing there draw nothing). Edge points are found from the edge's ends
// in the order of their vertex numbers, so both triangles along an edge compute them alike.
// Near the axis (inner level stored negative) every generated triangle is checked again by
// the edge rule: each of its edges bending by 0.5-4 px (BHLUT_SUB_CUT) is cut in 2 at its
// midpoint (looked up once per generated edge, so the triangles on both sides use the same
// point: no cracks) and the triangle drawn in 2, 3 or 4 parts (red-green refinement: 4 index
// triangles each, unused ones empty; no centroid, so no extra lookup); beyond 4 px it is
// dropped.
// Pass 7, one invocation a generated vertex: the point looked up, projected and shaded. Pass 8,
// one a generated triangle: its index triangles (and near the axis the rule, and the extra
// points' colours). The layout (offsets per list triangle) comes from passes 4-6, the
// invocation counts from pass 5 through indirect dispatch: nothing is read back.
#include "bhlut_edge.glsl"
#include "bhlut_shade.glsl"
#include "bhlut_model_tex.glsl"
layout(local_size_x = BHLUT_GROUP) in;

// the statistics block as uints (its fields at BHLUT_STAT_*: renderer/contract.py)
layout(std430, binding = BHLUT_BIND_STATS) buffer BhlutStats { uint bhlut_stats[]; };
layout(std430, binding = BHLUT_BIND_VIMG) readonly buffer BhlutVimg { vec4 bhlut_vimg[]; };
// the tessellation list's patches (scene_classify.glsl's pass 6), 3 texels each: vertices,
// levels (float bits), offsets of the generated vertices, index triangles and work units
layout(rgba32ui, binding = BHLUT_IMAGE_PATCHES) readonly uniform uimage2D bhlut_patch_img;
// pass 1's clip positions and directions (scene_classify.glsl), as images
layout(rgba32f, binding = BHLUT_IMAGE_VCLIP) readonly uniform image2D bhlut_vclip_img;
layout(rgba32f, binding = BHLUT_IMAGE_VDIR) readonly uniform image2D bhlut_vdir_img;
// a generated vertex of a patch near the axis (pass 7), 2 texels: its clip position as in
// bhlut_sub, and (ok, 0, 0, 0); pass 8's rule reads them (an image loads for all lanes at
// once, bhlut_sub lane by lane: 2.2 of its 5.6 ms at the peer's scene near alignment)
layout(rgba32f, binding = BHLUT_IMAGE_SUB) uniform image2D bhlut_sub_img;
// 3 a generated vertex: clip position, shaded colour (alpha 0: not drawn), (facing, ok, 0, 0)
layout(std430, binding = BHLUT_BIND_SUB) buffer BhlutSub { vec4 bhlut_sub[]; };
layout(std430, binding = BHLUT_BIND_SUB_INDEX) writeonly buffer BhlutSubIndex { uint bhlut_sub_index[]; };

// A generated edge near the axis bending by this share of the rule's tolerance or more is cut
// in 2. The uniform grid samples a patch more thinly than GL's tessellator (about 2/3 of its
// points) and the cut adds no centroid, so cutting from the rule's 1 px draws the sphere's
// thin secondary ring 2 px wide where the reference's is under 1 (tests/test_render_stress.py);
// the midpoints are looked up anyway, so cutting from 0.5 px costs only the extra triangles.
const float BHLUT_SUB_CUT = 0.5;

uniform mat4 bhlut_model;
uniform mat3 bhlut_normal_matrix;
uniform vec4 bhlut_tint;
uniform float bhlut_use_tint;

struct BhlutPatch {
    uint id[3];      // vertex numbers of the corners
    vec3 P[3];       // world positions
    uint n;          // inner level
    bool near;       // checked by the rule again (inner level stored negative)
    uvec3 l;         // edge levels
    uvec4 base;      // first generated vertex, index triangle, work unit
};

vec3 bhlut_world(uint i) {
    return (bhlut_model * vec4(bhlut_model_texel(i, 0u).xyz, 1.0)).xyz;
}

uvec4 bhlut_patch_texel(uint s, uint k) {
    return imageLoad(bhlut_patch_img, bhlut_texel(3u * s + k));
}

// The list triangle whose range of generated vertices (c = 0) or work units (c = 2) holds g.
uint bhlut_slot(uint g, int c) {
    uint lo = 0u, hi = bhlut_stats[BHLUT_STAT_TESSELLATED];
    while (hi - lo > 1u) {
        uint mid = (lo + hi) / 2u;
        if (bhlut_patch_texel(mid, 2u)[c] <= g) lo = mid; else hi = mid;
    }
    return lo;
}

BhlutPatch bhlut_patch(uint s) {
    BhlutPatch T;
    uvec4 id = bhlut_patch_texel(s, 0u);
    for (int k = 0; k < 3; ++k) {
        T.id[k] = id[k];
        T.P[k] = bhlut_world(T.id[k]);
    }
    vec4 lv = uintBitsToFloat(bhlut_patch_texel(s, 1u));
    T.n = uint(abs(lv.w));
    T.near = lv.w < 0.0;
    T.l = uvec3(lv.xyz);
    T.base = bhlut_patch_texel(s, 2u);
    return T;
}

#include "bhlut_tess_grid.glsl"

// The point m / n of the way from corner a to corner b, from the end with the lower vertex
// number (exact fractions: both triangles along the edge compute the same point).
vec3 bhlut_edge_point(BhlutPatch T, int a, int b, uint m) {
    float t = float(m) / float(T.n);
    return T.id[a] < T.id[b] ? mix(T.P[a], T.P[b], t) : mix(T.P[b], T.P[a], 1.0 - t);
}

uint bhlut_snap(uint m, uint n, uint level) {
    uint step = n / max(level, 1u);
    return (m + step / 2u) / step * step;
}

// Grid point k moved onto its edge's points (edge e opposite corner e: k[e] = 0), its world
// position, barycentric weights and, if it is a corner, which (else -1).
vec3 bhlut_grid_world(BhlutPatch T, inout uvec3 k, out vec3 w, out int corner) {
    uint n = T.n;
    int edge = k.z == 0u ? 2 : (k.y == 0u ? 1 : (k.x == 0u ? 0 : -1));
    if (edge == 2) { k.y = bhlut_snap(k.y, n, T.l.z); k.x = n - k.y; }
    else if (edge == 1) { k.z = bhlut_snap(k.z, n, T.l.y); k.x = n - k.z; }
    else if (edge == 0) { k.z = bhlut_snap(k.z, n, T.l.x); k.y = n - k.z; }
    w = vec3(k) / float(n);
    corner = k.x == n ? 0 : (k.y == n ? 1 : (k.z == n ? 2 : -1));
    if (corner >= 0) return T.P[corner];
    if (edge == 2) return bhlut_edge_point(T, 0, 1, k.y);
    if (edge == 1) return bhlut_edge_point(T, 0, 2, k.z);
    if (edge == 0) return bhlut_edge_point(T, 1, 2, k.z);
    return w.x * T.P[0] + w.y * T.P[1] + w.z * T.P[2];
}

vec3 bhlut_grid_world(BhlutPatch T, uvec3 k) {
    vec3 w;
    int corner;
    return bhlut_grid_world(T, k, w, corner);
}

vec3 bhlut_normal(uint i) {
    return normalize(bhlut_normal_matrix * bhlut_model_texel(i, 1u).xyz);
}

vec4 bhlut_colour(uint i) {
    return bhlut_use_tint > 0.5 ? bhlut_tint : bhlut_model_texel(i, 2u);
}

#if BHLUT_PASS == 7
void bhlut_sub_store(uint g, vec4 clip, bool ok) {   // for pass 8's bhlut_sub_point
    imageStore(bhlut_sub_img, bhlut_texel(2u * g), clip);
    imageStore(bhlut_sub_img, bhlut_texel(2u * g + 1u), vec4(ok ? 1.0 : 0.0));
}

// One generated vertex, number g (in patch T).
void bhlut_generated_vertex(BhlutPatch T, uint g) {
    uint q = g - T.base.x, grid = bhlut_grid_count(T.n);
    uint at = 3u * g;
    // The point first, then one lookup for midpoints and grid points alike: llvmpipe runs 8
    // invocations in step, and with a lookup in each branch a group holding both kinds ran both
    bool mid = q >= grid;
    vec3 P, w = vec3(0.0);
    int corner = -1;
    if (mid) {   // near the axis: a generated edge's midpoint
        uvec3 a, b;
        bhlut_grid_edge(q - grid, T.n, a, b);
        P = 0.5 * (bhlut_grid_world(T, a) + bhlut_grid_world(T, b));
    } else {
        uvec3 k = bhlut_grid_point(q, T.n);
        P = bhlut_grid_world(T, k, w, corner);
    }
    BhlutImage img;
    if (corner < 0) img = bhlut_image(P);
    if (mid) {
        bhlut_sub[at] = img.clip;   // as it is (the rule reads w; colour and facing: pass 8)
        bhlut_sub[at + 2u] = vec4(0.0, img.ok ? 1.0 : 0.0, 0.0, 0.0);
        bhlut_sub_store(g, img.clip, img.ok);   // (midpoints: near the axis only)
        return;
    }
    float shift;
    if (corner >= 0) {   // the corner's lookup from pass 1: the same point as the plain list's
        uint i = 3u * T.id[corner];
        img.clip = imageLoad(bhlut_vclip_img, bhlut_texel(T.id[corner]));
        vec4 d = imageLoad(bhlut_vdir_img, bhlut_texel(T.id[corner]));
        img.dir = d.xyz;
        img.ok = d.w > 0.5;
        img.emit = bhlut_vimg[i + 2u].xyz;
        shift = bhlut_vimg[i + 2u].w;
    } else {
        shift = bhlut_shift(P, img);
    }
    vec3 nrm = w.x * bhlut_normal(T.id[0]) + w.y * bhlut_normal(T.id[1]) + w.z * bhlut_normal(T.id[2]);
    vec4 c = w.x * bhlut_colour(T.id[0]) + w.y * bhlut_colour(T.id[1]) + w.z * bhlut_colour(T.id[2]);
    vec4 clip = img.ok ? img.clip : vec4(0.0, 0.0, 0.0, 1.0);
    bhlut_sub[at] = clip;
    if (T.near) bhlut_sub_store(g, clip, img.ok);
    bhlut_sub[at + 1u] = bhlut_shade(P, nrm, c, img.emit, shift, img.ok);
    bhlut_sub[at + 2u] = vec4(bhlut_facing(nrm, img.emit, P), img.ok ? 1.0 : 0.0, 0.0, 0.0);
}
#else
#include "scene_subdivide_triangles.glsl"
#endif

// BHLUT_SUB_PER consecutive generated vertices (pass 7) or triangles (pass 8) an invocation:
// the search for their patch and its loading are shared (measured interleaved at the peer's
// scene near alignment: 13.6 fps one a vertex, 18.7 four, 19.4 sixteen; flat from four).
void main() {
    uint n = bhlut_stats[BHLUT_STAT_TESSELLATED];
#if BHLUT_PASS == 7
    const int c = 0;
    uint total = bhlut_stats[BHLUT_STAT_SUB_NEED_VERTICES];
#else
    const int c = 2;
    uint total = bhlut_stats[BHLUT_STAT_SUB_UNITS];
#endif
    uint g0 = uint(BHLUT_SUB_PER) * gl_GlobalInvocationID.x;
    if (n == 0u || g0 >= total) return;
    uint s = bhlut_slot(g0, c);
    BhlutPatch T = bhlut_patch(s);
    uint end = s + 1u < n ? bhlut_patch_texel(s + 1u, 2u)[c] : total;
    uvec2 counts = uvec2(0u);   // pass 8: generated triangles cut, dropped
    for (uint g = g0; g < min(g0 + uint(BHLUT_SUB_PER), total); ++g) {
        while (g >= end) {
            ++s;
            T = bhlut_patch(s);
            end = s + 1u < n ? bhlut_patch_texel(s + 1u, 2u)[c] : total;
        }
#if BHLUT_PASS == 7
        bhlut_generated_vertex(T, g);
#else
        bhlut_generated_triangle(T, g, counts);
#endif
    }
    if (counts.x > 0u) atomicAdd(bhlut_stats[BHLUT_STAT_SUB_CUT], counts.x);
    if (counts.y > 0u) {
        atomicAdd(bhlut_stats[BHLUT_STAT_SUB_DRAWN], uint(-int(counts.y)));   // less those
        atomicAdd(bhlut_stats[BHLUT_STAT_SUB_DROPPED], counts.y);
    }
}
