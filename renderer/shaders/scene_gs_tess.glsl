// For comparison only (benchmarks/render_fps.py): the tessellation list cut by a geometry
// shader instead of the tessellation stages. Each triangle is cut uniformly into 4^k parts,
// k its largest edge depth from the classify pass but at most BHLUT_GS_DEPTH = 3 (8 rows of
// strips, 80 vertices: this driver's output limit of 1,024 vertices, and of components, allows
// no more), every vertex looked up and shaded. Deeper triangles are drawn at depth 3 (coarser
// than the rule asks).
#include "bhlut_project.glsl"
#include "bhlut_shade.glsl"
layout(triangles) in;
layout(triangle_strip, max_vertices = 80) out;

in vec3 vs_world[];
in vec3 vs_normal[];
in vec4 vs_colour[];
out vec4 te_colour;
out float te_facing;

layout(std430, binding = BHLUT_BIND_LEVELS) readonly buffer BhlutLevels { vec4 bhlut_levels[]; };
const int BHLUT_GS_DEPTH = 3;

void bhlut_emit(float n, int i, int j) {
    vec3 w = vec3(n - float(i + j), float(j), float(i)) / n;
    vec3 P = w.x * vs_world[0] + w.y * vs_world[1] + w.z * vs_world[2];
    BhlutImage img = bhlut_image(P);
    vec3 nrm = w.x * vs_normal[0] + w.y * vs_normal[1] + w.z * vs_normal[2];
    vec4 c = w.x * vs_colour[0] + w.y * vs_colour[1] + w.z * vs_colour[2];
    te_colour = bhlut_shade(P, nrm, c, img.emit, bhlut_shift(P, img), img.ok);
    te_facing = bhlut_facing(nrm, img.emit, P);
    gl_Position = img.ok ? img.clip : vec4(0.0, 0.0, 0.0, 1.0);
    EmitVertex();
}

void main() {
    float inner = abs(bhlut_levels[gl_PrimitiveIDIn].w);
    int k = min(int(log2(inner) + 0.5), BHLUT_GS_DEPTH);
    int n = 1 << k;
    for (int i = 0; i < n; ++i) {          // strip between rows i and i + 1
        for (int j = 0; j <= n - i; ++j) {
            bhlut_emit(float(n), i, j);
            if (j < n - i) bhlut_emit(float(n), i + 1, j);
        }
        EndPrimitive();
    }
}
