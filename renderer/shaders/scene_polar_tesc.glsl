// Tessellation control of the polar list: each triangle next to the axis comes three times
// (patch k = gl_PrimitiveID % 3 is its piece k, bhlut_polar.glsl). The quad domain's u runs in
// azimuth from ray 0 to ray 1, v from the centre to the far edge. Along a triangle edge the
// level is the edge's (from the edge rule, as the neighbour across it cuts it); a sector's ray
// inside the triangle and its arc of the ring at the centre get theirs from their bend
// (bhlut_polar_level), found from the curve alone, so the two sectors sharing a ray cut it
// alike; a piece that does not exist gets level 0 (discarded).
#include "bhlut_polar.glsl"
layout(vertices = 3) out;

in vec3 vs_world[];
in vec3 vs_normal[];
in vec4 vs_colour[];
in vec4 vs_clip[];
in vec3 vs_dir[];
in vec4 vs_emit[];
out vec3 tc_world[];
out vec3 tc_normal[];
out vec4 tc_colour[];

layout(std430, binding = BHLUT_BIND_POLAR_LEVELS) readonly buffer BhlutPolarLevels { vec4 bhlut_polar_levels[]; };

float bhlut_edge_level(int e) {
    vec4 l = bhlut_polar_levels[gl_PrimitiveID / 3];
    return bhlut_edge_of(l, e);   // negative: failed the rule
}

float bhlut_ray_level(BhlutPiece q, int edge, float u, float far_level) {
    return edge >= 0 ? abs(bhlut_edge_level(edge))
        : bhlut_polar_level(bhlut_piece_image(q, u, 0.0, far_level),
                            bhlut_piece_image(q, u, 0.5, far_level),
                            bhlut_piece_image(q, u, 1.0, far_level));
}

// Azimuth round the axis between two points, seen from the centre O.
float bhlut_azimuth(vec3 O, vec3 a, vec3 b) {
    return bhlut_angle(bhlut_across_axis(a - O), bhlut_across_axis(b - O));
}

void main() {
    int id = gl_InvocationID;
    tc_world[gl_InvocationID] = vs_world[id];
    tc_normal[gl_InvocationID] = vs_normal[id];
    tc_colour[gl_InvocationID] = vs_colour[id];
    if (id != 0) return;
    BhlutPiece q = bhlut_piece(vs_world[0], vs_world[1], vs_world[2], gl_PrimitiveID % 3);
    if (!q.ok) {
        for (int e = 0; e < 4; ++e) gl_TessLevelOuter[e] = 0.0;
        gl_TessLevelInner[0] = gl_TessLevelInner[1] = 0.0;
        return;
    }
    float top = float(1 << bhlut_max_depth);
    if (q.beside) {
        // u = 0 the corner, v = 0 and 1 the near and far boundaries on the neighbours' points;
        // inside, the largest number of columns and a quarter of it in rows (each cell spans
        // a small azimuth, as the images wind round the ring; a few such pieces a frame)
        bhlut_piece_levels(q, bhlut_polar_levels[gl_PrimitiveID / 3]);
        float ray = bhlut_ray_level(q, -1, 1.0, 0.0);
        gl_TessLevelOuter[0] = 1.0;
        gl_TessLevelOuter[1] = bhlut_side_level(q, 0);
        gl_TessLevelOuter[2] = ray;
        gl_TessLevelOuter[3] = bhlut_side_level(q, 1);
        gl_TessLevelInner[0] = top;
        gl_TessLevelInner[1] = max(ray, top / 4.0);
        return;
    }
    float far_level = bhlut_edge_level(q.edges.z);   // negative: failed the rule
    float far_ = abs(far_level);
    // columns: as many as the arc of the ring at the centre needs, uniform in azimuth
    // (bhlut_polar_level); where the far edge's points are shared, a power of two per part of
    // it (so that the columns hit its points), enough for its widest part
    float ring = q.axis ? bhlut_polar_level(bhlut_piece_image(q, 0.0, 0.0, -1.0),
                                            bhlut_piece_image(q, 0.5, 0.0, -1.0),
                                            bhlut_piece_image(q, 1.0, 0.0, -1.0)) : 1.0;
    float cols = max(ring, far_);
    if (far_level > 0.0) {
        float total = max(bhlut_azimuth(q.O, q.f0, q.f1), 1e-9), widest = 0.0;
        for (int j = 0; j < int(far_); ++j)
            widest = max(widest, bhlut_azimuth(q.O, mix(q.f0, q.f1, float(j) / far_),
                                               mix(q.f0, q.f1, float(j + 1) / far_)));
        float per = 1.0;
        while (per * far_ < top && per < widest * ring / total) per *= 2.0;
        cols = per * far_;
    }
    float ray0 = bhlut_ray_level(q, q.edges.x, 0.0, far_level);
    float ray1 = bhlut_ray_level(q, q.edges.y, 1.0, far_level);
    gl_TessLevelOuter[0] = ray0;    // u = 0
    gl_TessLevelOuter[1] = cols;    // v = 0 (the centre)
    gl_TessLevelOuter[2] = ray1;    // u = 1
    gl_TessLevelOuter[3] = far_;    // v = 1
    gl_TessLevelInner[0] = cols;
    gl_TessLevelInner[1] = max(ray0, ray1);
}
