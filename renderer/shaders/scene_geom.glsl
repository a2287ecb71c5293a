// Geometry stage of the tessellation path: the paper's rule applied to every generated
// triangle of a patch near the axis (elsewhere the edges' levels suffice). A triangle one of whose edges still bends by a pixel or more needs a depth beyond
// the largest (its edges' levels were set for the patch's boundary; inside, near the axis
// behind the hole, the map bends faster), so it is not drawn, as the paper does at depth 7.
// Include after bhlut_edge.glsl.
layout(triangles) in;
layout(triangle_strip, max_vertices = 3) out;

in vec3 ts_world[];
in vec4 ts_colour[];          // alpha 0: not drawn (inside the horizon)
in float ts_check[];          // 1: the patch lies near the axis (scene_tese.glsl)
in float ts_facing[];
out vec4 te_colour;
out float te_facing;

layout(std430, binding = 0) buffer BhlutStats { uint bhlut_stats[]; };  // see scene_classify
const int BHLUT_STAT_SUB_DRAWN = 6, BHLUT_STAT_SUB_DROPPED = 7;
uniform float bhlut_sub_check;   // 1: apply the rule to generated triangles (0: for comparison)

BhlutPoint bhlut_corner_point(int i) {
    return BhlutPoint(gl_in[i].gl_Position, ts_colour[i].a > 0.5 ? vec3(1.0) : vec3(0.0));
}

void main() {
    // patches near the axis only (their inner level is stored negative by the classify pass)
    bool check = bhlut_sub_check > 0.5 && ts_check[0] > 0.5;
    for (int e = 0; e < (check ? 3 : 0); ++e) {
        int a = (e + 1) % 3, b = (e + 2) % 3;
        BhlutPoint m = bhlut_point(bhlut_image(0.5 * (ts_world[a] + ts_world[b])));
        BhlutPoint pa = bhlut_corner_point(a), pb = bhlut_corner_point(b);
        // only where all three are in front of the camera (the clipper handles the rest)
        if (pa.clip.w > 1e-4 && pb.clip.w > 1e-4 && m.clip.w > 1e-4
                && bhlut_deviation(pa, m, pb) >= bhlut_tol_px) {
            atomicAdd(bhlut_stats[BHLUT_STAT_SUB_DROPPED], 1u);
            return;
        }
    }
    atomicAdd(bhlut_stats[BHLUT_STAT_SUB_DRAWN], 1u);
    for (int i = 0; i < 3; ++i) {
        te_colour = ts_colour[i];
        te_facing = ts_facing[i];
        gl_Position = gl_in[i].gl_Position;
        EmitVertex();
    }
    EndPrimitive();
}
