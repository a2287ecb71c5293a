// Geometry stage of the tessellation path: the paper's rule applied to every generated
// triangle of a patch near the axis (elsewhere the edges' levels suffice). Inside a patch near
// the axis behind the hole the map bends faster than along the patch's boundary (whose levels
// were set by the rule): a generated triangle whose edge still bends by a pixel or more has that
// edge cut in 2 (where it bends by under 4 pixels) and is drawn as a fan from its
// centroid; beyond, it is dropped, as the paper drops triangles at depth 7.
//
#include "bhlut_edge.glsl"
layout(triangles) in;
layout(triangle_strip, max_vertices = 18) out;

in vec3 ts_world[];
in vec4 ts_colour[];          // alpha 0: not drawn (inside the horizon)
in float ts_check[];          // 1: the patch lies near the axis (scene_tese.glsl)
in float ts_facing[];
out vec4 te_colour;
out float te_facing;

// the statistics block as uints (its fields at BHLUT_STAT_*: renderer/contract.py)
layout(std430, binding = BHLUT_BIND_STATS) buffer BhlutStats { uint bhlut_stats[]; };
uniform float bhlut_sub_check;   // 1: apply the rule to generated triangles (0: for comparison)

BhlutPoint bhlut_corner_point(int i) {
    return BhlutPoint(gl_in[i].gl_Position, ts_colour[i].a > 0.5 ? vec3(1.0) : vec3(0.0));
}

void bhlut_put(vec4 clip, vec4 colour, float facing) {
    te_colour = colour;
    te_facing = facing;
    gl_Position = clip;
    EmitVertex();
}

// Emits the point at barycentric weights w: its clip position (corners from the tessellator,
// other points looked up), colour and facing (interpolated).
void bhlut_put(vec3 w) {
    int corner = w.x == 1.0 ? 0 : (w.y == 1.0 ? 1 : (w.z == 1.0 ? 2 : -1));
    gl_Position = corner >= 0 ? gl_in[corner].gl_Position
        : bhlut_image(w.x * ts_world[0] + w.y * ts_world[1] + w.z * ts_world[2]).clip;
    te_colour = w.x * ts_colour[0] + w.y * ts_colour[1] + w.z * ts_colour[2];
    te_facing = w.x * ts_facing[0] + w.y * ts_facing[1] + w.z * ts_facing[2];
    EmitVertex();
}

const vec3 BHLUT_CORNERS[3] = vec3[3](vec3(1.0, 0.0, 0.0), vec3(0.0, 1.0, 0.0), vec3(0.0, 0.0, 1.0));

void main() {
    // patches near the axis only (their inner level is stored negative by the classify pass)
    bool check = bhlut_sub_check > 0.5 && ts_check[0] > 0.5;
    // parts of each edge (the edge from corner i to corner i + 1): a half of an edge bends by
    // about a quarter as much, so 1 or 2 parts where it bends by under 1 or 4 pixels (4 parts
    // up to 16 pixels filled 1 % more of a ring at 800x600, but this stage's output of 36
    // vertices cost a third of the frame rate on llvmpipe; 18 cost a sixth). Found from the
    // edge alone, so the triangle across it cuts it alike (no cracks).
    int parts[3] = int[3](1, 1, 1);
    for (int i = 0; i < (check ? 3 : 0); ++i) {
        int a = i, b = (i + 1) % 3;
        BhlutPoint m = bhlut_point(bhlut_image(0.5 * (ts_world[a] + ts_world[b])));
        BhlutPoint pa = bhlut_corner_point(a), pb = bhlut_corner_point(b);
        // only where all three are in front of the camera (the clipper handles the rest)
        if (!(pa.clip.w > 1e-4 && pb.clip.w > 1e-4 && m.clip.w > 1e-4)) continue;
        float dev = m.dir == vec3(0.0) ? 1e30 : bhlut_deviation(pa, m, pb);
        int n = 1;
        while (n <= 2 && dev >= float(n * n) * bhlut_tol_px) n *= 2;
        parts[i] = n <= 2 ? n : 0;
        if (parts[i] == 0) {
            atomicAdd(bhlut_stats[BHLUT_STAT_SUB_DROPPED], 1u);
            return;
        }
    }
    atomicAdd(bhlut_stats[BHLUT_STAT_SUB_DRAWN], 1u);
    if (parts[0] + parts[1] + parts[2] == 3) {
        for (int i = 0; i < 3; ++i) bhlut_put(BHLUT_CORNERS[i]);
        EndPrimitive();
        return;
    }
    // a fan from the centroid over the cut boundary
    atomicAdd(bhlut_stats[BHLUT_STAT_SUB_CUT], 1u);
    for (int i = 0; i < 3; ++i) {
        vec3 wa = BHLUT_CORNERS[i], wb = BHLUT_CORNERS[(i + 1) % 3];
        for (int k = 0; k < parts[i]; ++k) {
            bhlut_put(vec3(1.0 / 3.0));
            bhlut_put(mix(wa, wb, float(k) / float(parts[i])));
            bhlut_put(mix(wa, wb, float(k + 1) / float(parts[i])));
            EndPrimitive();
        }
    }
}
