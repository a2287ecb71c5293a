// Tessellation evaluation: every generated vertex is looked up in the table and projected.
#include "bhlut_project.glsl"
#include "bhlut_shade.glsl"
layout(triangles, equal_spacing, ccw) in;

in vec3 tc_world[];
in vec3 tc_normal[];
in vec4 tc_colour[];
in vec4 tc_clip[];
in vec3 tc_dir[];
in vec4 tc_emit[];
out vec3 ts_world;            // for the geometry stage's rule
out vec4 ts_colour;           // shaded (bhlut_shade.glsl); alpha 0: not drawn
out float ts_facing;
out float ts_check;           // 1: the patch lies near the axis (negative inner level)

layout(std430, binding = BHLUT_BIND_LEVELS) readonly buffer BhlutLevels { vec4 bhlut_levels[]; };


void main() {
    vec3 w = gl_TessCoord;
    vec3 P = w.x * tc_world[0] + w.y * tc_world[1] + w.z * tc_world[2];
    // corners reuse the vertex stage's lookup; other vertices are looked up here
    int corner = w.x == 1.0 ? 0 : (w.y == 1.0 ? 1 : (w.z == 1.0 ? 2 : -1));
    BhlutImage img;
    if (corner >= 0) {
        img.clip = tc_clip[corner];
        img.dir = tc_dir[corner];
        img.ok = img.dir != vec3(0.0);
        img.emit = tc_emit[corner].xyz;
        img.e = tc_emit[corner].w;
    } else {
        img = bhlut_image(P);
    }
    ts_check = bhlut_levels[gl_PrimitiveID].w < 0.0 ? 1.0 : 0.0;
    ts_world = P;
    vec3 n = w.x * tc_normal[0] + w.y * tc_normal[1] + w.z * tc_normal[2];
    vec4 c = w.x * tc_colour[0] + w.y * tc_colour[1] + w.z * tc_colour[2];
    ts_colour = bhlut_shade(P, n, c, img.emit, bhlut_shift(P, img), img.ok);
    ts_facing = bhlut_facing(n, img.emit, P);
    gl_Position = img.ok ? img.clip : vec4(0.0, 0.0, 0.0, 1.0);
}
