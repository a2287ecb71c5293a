// Tessellation control: the paper's edge rule. An edge is cut into 2^k equal parts, k the
// least depth at which every part's projected midpoint lies within bhlut_tol_px of the
// midpoint of the part's projected ends (recursive halving, Sec. 6). An edge that still fails
// at depth bhlut_max_depth (the paper: depth 7 is not drawn) drops the whole triangle.
layout(vertices = 3) out;

in vec3 vs_world[];
in vec3 vs_normal[];
in vec4 vs_colour[];
out vec3 tc_world[];
out vec3 tc_normal[];
out vec4 tc_colour[];
out float tc_level[];         // level of the edge opposite this vertex (0: drop)
out vec4 tc_clip[];           // clip position of vertex (id + 1) % 3
out float tc_ok[];

uniform int bhlut_max_depth;  // largest depth drawn (6: 64 parts, GL's minimum tessellation limit)
uniform float bhlut_tol_px;   // the rule's tolerance (1 pixel)
uniform float bhlut_cull;     // 1: drop triangles wholly outside the view

layout(std430, binding = 0) buffer BhlutStats {
    uint n_patches;     // triangles submitted
    uint n_tessellated; // triangles with some edge cut
    uint depth_sum;     // sum over triangles of their largest edge depth
    uint n_dropped;     // triangles not drawn: depth limit reached
    uint n_culled;      // triangles outside the view or inside the horizon
    uint n_drawn;       // triangles tessellated and drawn
};

const int BHLUT_N = 128;      // 2^7 parts: room for one failed depth beyond the largest

float bhlut_deviation(BhlutImage a, BhlutImage m, BhlutImage b) {
    if (!(a.ok && m.ok && b.ok)) return 0.0;
    float eps = 1e-4;
    if (a.clip.w > eps && m.clip.w > eps && b.clip.w > eps) {
        return length(bhlut_pixel(m.clip) - 0.5 * (bhlut_pixel(a.clip) + bhlut_pixel(b.clip)));
    }
    // behind the camera: the angle between the midpoint and the mean direction, in pixels
    float fpx = 0.5 * bhlut_focal.x * bhlut_viewport.x;
    return length(normalize(a.dir + b.dir) - m.dir) * fpx;
}

void main() {
    int id = gl_InvocationID;
    tc_world[gl_InvocationID] = vs_world[id];
    tc_normal[gl_InvocationID] = vs_normal[id];
    tc_colour[gl_InvocationID] = vs_colour[id];

    vec3 A = vs_world[(id + 1) % 3];
    vec3 B = vs_world[(id + 2) % 3];
    BhlutImage pts[BHLUT_N + 1];
    pts[0] = bhlut_image(A);
    pts[BHLUT_N] = bhlut_image(B);
    int depth = bhlut_max_depth + 1;
    for (int k = 0; k <= bhlut_max_depth; ++k) {
        int stride = BHLUT_N >> k;
        int half_ = stride >> 1;
        bool fine = true;
        for (int j = 0; j < (1 << k); ++j) {
            int i0 = j * stride;
            float t = float(i0 + half_) / float(BHLUT_N);
            pts[i0 + half_] = bhlut_image(mix(A, B, t));
            if (bhlut_deviation(pts[i0], pts[i0 + half_], pts[i0 + stride]) >= bhlut_tol_px)
                fine = false;
        }
        if (fine) { depth = k; break; }
    }
    tc_level[gl_InvocationID] = depth > bhlut_max_depth ? -1.0 : float(1 << depth);
    tc_clip[gl_InvocationID] = pts[0].clip;
    tc_ok[gl_InvocationID] = pts[0].ok ? 1.0 : 0.0;
    barrier();

    if (id == 0) {
        float l0 = tc_level[0], l1 = tc_level[1], l2 = tc_level[2];
        bool drop = min(l0, min(l1, l2)) < 0.0;
        bool straight = max(l0, max(l1, l2)) <= 1.0;
        vec4 c0 = tc_clip[0], c1 = tc_clip[1], c2 = tc_clip[2];
        bool outside = (c0.x > c0.w && c1.x > c1.w && c2.x > c2.w)
                    || (c0.x < -c0.w && c1.x < -c1.w && c2.x < -c2.w)
                    || (c0.y > c0.w && c1.y > c1.w && c2.y > c2.w)
                    || (c0.y < -c0.w && c1.y < -c1.w && c2.y < -c2.w)
                    || (c0.w <= 0.0 && c1.w <= 0.0 && c2.w <= 0.0);
        bool gone = tc_ok[0] + tc_ok[1] + tc_ok[2] == 0.0;
        bool cull = gone || (bhlut_cull > 0.5 && straight && outside);
        atomicAdd(n_patches, 1u);
        if (drop) {
            atomicAdd(n_dropped, 1u);
        } else if (cull) {
            atomicAdd(n_culled, 1u);
        } else {
            float m = max(l0, max(l1, l2));
            atomicAdd(n_drawn, 1u);
            if (m > 1.0) {
                atomicAdd(n_tessellated, 1u);
                atomicAdd(depth_sum, uint(log2(m) + 0.5));
            }
        }
        bool off = drop || cull;
        gl_TessLevelOuter[0] = off ? 0.0 : l0;
        gl_TessLevelOuter[1] = off ? 0.0 : l1;
        gl_TessLevelOuter[2] = off ? 0.0 : l2;
        gl_TessLevelInner[0] = off ? 0.0 : max(l0, max(l1, l2));
    }
}
