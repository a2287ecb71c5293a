// bhlut edge rule (paper Sec. 6), shared by the classifying compute shader and the tessellation
// control stage. An edge AB is cut into 2^k equal parts, k the
// least depth at which every part's projected midpoint lies within bhlut_tol_px of the
// midpoint of the part's projected ends (the recursive halving of Chung and Field, with every
// part of one edge at the same depth). Returns k, or bhlut_max_depth + 1 where the rule still
// fails at bhlut_max_depth (the paper: such a triangle is not drawn).
#include "bhlut_project.glsl"

uniform int bhlut_max_depth;  // largest depth drawn (6: 64 parts, GL's minimum tessellation limit)
uniform float bhlut_tol_px;   // the rule's tolerance (1 pixel)

const int BHLUT_N = 128;      // points of an edge at depth 6 with its parts' midpoints

// A point of an edge as the rule needs it: clip position and apparent direction (zero: not
// drawn, inside the horizon).
struct BhlutPoint {
    vec4 clip;
    vec3 dir;
};

BhlutPoint bhlut_point(BhlutImage im) {
    return BhlutPoint(im.clip, im.ok ? im.dir : vec3(0.0));
}

float bhlut_deviation(BhlutPoint a, BhlutPoint m, BhlutPoint b) {
    if (a.dir == vec3(0.0) || m.dir == vec3(0.0) || b.dir == vec3(0.0)) return 0.0;
    float eps = 1e-4;
    if (a.clip.w > eps && m.clip.w > eps && b.clip.w > eps) {
        return length(bhlut_pixel(m.clip) - 0.5 * (bhlut_pixel(a.clip) + bhlut_pixel(b.clip)));
    }
    // behind the camera: the angle between the midpoint and the mean direction, in pixels
    float fpx = 0.5 * bhlut_focal.x * bhlut_viewport.x;
    return length(normalize(a.dir + b.dir) - m.dir) * fpx;
}

// Depth 0, the common case: is the edge straight on screen as it is? A shader of its own
// (scene_classify.glsl's pass 2), without the point array: compiled in, the depth search
// below doubled the pass's time even where no edge reached it.
bool bhlut_edge_straight(vec3 A, vec3 B, BhlutImage a, BhlutImage b) {
    BhlutPoint pm = bhlut_point(bhlut_image(0.5 * (A + B)));
    return bhlut_deviation(bhlut_point(a), pm, bhlut_point(b)) < bhlut_tol_px;
}

int bhlut_edge_depth(vec3 A, vec3 B, BhlutImage a, BhlutImage b) {
    BhlutPoint pa = bhlut_point(a), pb = bhlut_point(b);
    BhlutPoint pm = bhlut_point(bhlut_image(0.5 * (A + B)));
    if (bhlut_deviation(pa, pm, pb) < bhlut_tol_px) return 0;
    if (bhlut_max_depth == 0) return 1;
    BhlutPoint pts[BHLUT_N + 1];
    pts[0] = pa;
    pts[BHLUT_N / 2] = pm;
    pts[BHLUT_N] = pb;
    for (int k = 1; k <= bhlut_max_depth; ++k) {
        int stride = BHLUT_N >> k;
        bool fine = true;
        int half_ = stride >> 1;
        for (int j = 0; j < (1 << k); ++j) {
            int i0 = j * stride;
            pts[i0 + half_] = bhlut_point(bhlut_image(mix(A, B, float(i0 + half_) / float(BHLUT_N))));
            if (bhlut_deviation(pts[i0], pts[i0 + half_], pts[i0 + stride]) >= bhlut_tol_px)
                fine = false;
        }
        if (fine) return k;
    }
    return bhlut_max_depth + 1;
}
