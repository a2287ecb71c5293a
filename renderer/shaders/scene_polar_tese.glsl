// Tessellation evaluation of the polar list: the point of the piece at (azimuth u, fraction v
// from near to far boundary), looked up (from its side where it is the axis point itself),
// its normal and colour interpolated over the triangle, shaded.
#include "bhlut_polar.glsl"
#include "bhlut_shade.glsl"
layout(quads, equal_spacing, ccw) in;

in vec3 tc_world[];
in vec3 tc_normal[];
in vec4 tc_colour[];
out vec4 te_colour;
out float te_facing;

layout(std430, binding = BHLUT_BIND_POLAR_LEVELS) readonly buffer BhlutPolarLevels { vec4 bhlut_polar_levels[]; };

void main() {
    vec3 A = tc_world[0], B = tc_world[1], C = tc_world[2];
    BhlutPiece q = bhlut_piece(A, B, C, gl_PrimitiveID % 3);
    vec4 l = bhlut_polar_levels[gl_PrimitiveID / 3];
    bhlut_piece_levels(q, l);
    float far_ = bhlut_edge_of(l, q.edges.z);
    vec3 hint;
    vec3 P = bhlut_piece_point(q, gl_TessCoord.x, gl_TessCoord.y, far_, hint);
    BhlutImage img = bhlut_image_toward(P, hint);
    // barycentric coordinates of P (in the plane; clamped against rounding)
    vec3 n = cross(B - A, C - A);
    vec3 w = max(vec3(dot(cross(C - B, P - B), n), dot(cross(A - C, P - C), n),
                      dot(cross(B - A, P - A), n)), 0.0);
    w /= max(w.x + w.y + w.z, 1e-30);
    vec3 nrm = w.x * tc_normal[0] + w.y * tc_normal[1] + w.z * tc_normal[2];
    vec4 c = w.x * tc_colour[0] + w.y * tc_colour[1] + w.z * tc_colour[2];
    te_colour = bhlut_shade(P, nrm, c, img.emit, bhlut_shift(P, img), img.ok);
    te_facing = bhlut_facing(nrm, img.emit, P);
    gl_Position = img.ok ? img.clip : vec4(0.0, 0.0, 0.0, 1.0);
}
