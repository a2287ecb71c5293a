// Tessellation control: the levels of each edge were found by the classifying compute shader
// (scene_classify.glsl, the paper's edge rule); this stage passes the patch on with them.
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
out vec4 tc_clip[];
out vec3 tc_dir[];
out vec4 tc_emit[];

layout(std430, binding = BHLUT_BIND_LEVELS) readonly buffer BhlutLevels { vec4 bhlut_levels[]; };

void main() {
    int id = gl_InvocationID;
    tc_world[gl_InvocationID] = vs_world[id];
    tc_normal[gl_InvocationID] = vs_normal[id];
    tc_colour[gl_InvocationID] = vs_colour[id];
    tc_clip[gl_InvocationID] = vs_clip[id];
    tc_dir[gl_InvocationID] = vs_dir[id];
    tc_emit[gl_InvocationID] = vs_emit[id];
    if (id == 0) {
        vec4 l = bhlut_levels[gl_PrimitiveID];
        gl_TessLevelOuter[0] = l.x;
        gl_TessLevelOuter[1] = l.y;
        gl_TessLevelOuter[2] = l.z;
        gl_TessLevelInner[0] = abs(l.w);   // negative: the geometry stage checks (classify)
    }
}
