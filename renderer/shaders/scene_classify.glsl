// Compute passes run before drawing an object for one ray order (compiled three times, with
// BHLUT_PASS 1, 2, 3):
// 1. every vertex: model to world, table lookup and projection (bhlut_vimg);
// 2. every edge (each shared edge once, so neighbours agree and the mesh stays closed): the
//    paper's edge rule (bhlut_edge.glsl) gives its depth;
// 3. every triangle: triangles whose edges all stay straight on screen go to the plain list
//    (drawn by the vertex stage alone), the others to the tessellation list with their edge
//    levels; triangles failing at the largest depth are dropped, those wholly off screen (with
//    straight edges) or inside the horizon culled.
// Include after bhlut_edge.glsl.
layout(local_size_x = 64) in;

layout(std430, binding = 0) buffer BhlutStats {
    uint n_triangles;   // triangles submitted
    uint n_tessellated; // triangles with some edge cut (the tessellation list)
    uint depth_sum;     // sum over the tessellation list of the largest edge depth
    uint n_dropped;     // triangles not drawn: depth limit reached
    uint n_culled;      // triangles outside the view or inside the horizon
    uint n_plain;       // triangles drawn without tessellation (the plain list)
};
layout(std430, binding = 1) readonly buffer BhlutVerts { float bhlut_verts[]; };  // 10 a vertex
layout(std430, binding = 2) readonly buffer BhlutFaces { uint bhlut_faces[]; };
layout(std430, binding = 3) writeonly buffer BhlutPlain { uint bhlut_plain[]; };
layout(std430, binding = 4) writeonly buffer BhlutTess { uint bhlut_tess[]; };
layout(std430, binding = 5) writeonly buffer BhlutLevels { vec4 bhlut_levels[]; };
layout(std430, binding = 6) buffer BhlutVimg { vec4 bhlut_vimg[]; };     // clip, dir (w: ok)
layout(std430, binding = 7) readonly buffer BhlutEdges { uint bhlut_edges[]; };  // 2 an edge
layout(std430, binding = 8) readonly buffer BhlutTriEdges { uint bhlut_tri_edges[]; };
layout(std430, binding = 9) buffer BhlutEdgeDepth { int bhlut_edge_depths[]; };

uniform mat4 bhlut_model;
uniform uint bhlut_count;     // vertices, edges or triangles of the pass
uniform float bhlut_cull;     // 1: cull triangles wholly outside the view

vec3 bhlut_vertex(uint i) {
    uint b = 10u * i;
    return (bhlut_model * vec4(bhlut_verts[b], bhlut_verts[b + 1u], bhlut_verts[b + 2u], 1.0)).xyz;
}

BhlutImage bhlut_stored(uint i) {
    BhlutImage im;
    im.clip = bhlut_vimg[2u * i];
    vec4 d = bhlut_vimg[2u * i + 1u];
    im.dir = d.xyz;
    im.ok = d.w > 0.5;
    return im;
}

bool bhlut_outside(vec4 a, vec4 b, vec4 c) {
    return (a.x > a.w && b.x > b.w && c.x > c.w) || (a.x < -a.w && b.x < -b.w && c.x < -c.w)
        || (a.y > a.w && b.y > b.w && c.y > c.w) || (a.y < -a.w && b.y < -b.w && c.y < -c.w)
        || (a.w <= 0.0 && b.w <= 0.0 && c.w <= 0.0);
}

void main() {
    uint t = gl_GlobalInvocationID.x;
    if (t >= bhlut_count) return;
#if BHLUT_PASS == 1
    BhlutImage im = bhlut_image(bhlut_vertex(t));
    bhlut_vimg[2u * t] = im.clip;
    bhlut_vimg[2u * t + 1u] = vec4(im.dir, im.ok ? 1.0 : 0.0);
#elif BHLUT_PASS == 2
    uint a = bhlut_edges[2u * t], b = bhlut_edges[2u * t + 1u];
    bhlut_edge_depths[t] = bhlut_edge_depth(bhlut_vertex(a), bhlut_vertex(b), bhlut_stored(a),
                                            bhlut_stored(b));
#else
    uint i0 = bhlut_faces[3u * t], i1 = bhlut_faces[3u * t + 1u], i2 = bhlut_faces[3u * t + 2u];
    BhlutImage a = bhlut_stored(i0), b = bhlut_stored(i1), c = bhlut_stored(i2);
    atomicAdd(n_triangles, 1u);
    if (!(a.ok || b.ok || c.ok)) { atomicAdd(n_culled, 1u); return; }
    // edge e is opposite corner e (GL's outer tessellation level order)
    int k0 = bhlut_edge_depths[bhlut_tri_edges[3u * t]];
    int k1 = bhlut_edge_depths[bhlut_tri_edges[3u * t + 1u]];
    int k2 = bhlut_edge_depths[bhlut_tri_edges[3u * t + 2u]];
    int kmax = max(k0, max(k1, k2));
    if (kmax > bhlut_max_depth) { atomicAdd(n_dropped, 1u); return; }
    if (kmax == 0) {
        if (bhlut_cull > 0.5 && bhlut_outside(a.clip, b.clip, c.clip)) {
            atomicAdd(n_culled, 1u);
            return;
        }
        uint s = atomicAdd(n_plain, 1u);
        bhlut_plain[3u * s] = i0;
        bhlut_plain[3u * s + 1u] = i1;
        bhlut_plain[3u * s + 2u] = i2;
        return;
    }
    uint s = atomicAdd(n_tessellated, 1u);
    atomicAdd(depth_sum, uint(kmax));
    bhlut_tess[3u * s] = i0;
    bhlut_tess[3u * s + 1u] = i1;
    bhlut_tess[3u * s + 2u] = i2;
    bhlut_levels[s] = vec4(float(1 << k0), float(1 << k1), float(1 << k2), float(1 << kmax));
#endif
}
