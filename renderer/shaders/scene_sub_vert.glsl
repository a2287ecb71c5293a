// Vertex stage of the compute tessellator's draw (scene_subdivide.glsl): each generated vertex
// was looked up, projected and shaded by the compute passes; this stage only fetches it.
layout(std430, binding = 15) readonly buffer BhlutSub { vec4 bhlut_sub[]; };
out vec4 te_colour;             // shaded (bhlut_shade.glsl); alpha 0: not drawn
out float te_facing;

void main() {
    uint i = 3u * uint(gl_VertexID);
    gl_Position = bhlut_sub[i];
    te_colour = bhlut_sub[i + 1u];
    te_facing = bhlut_sub[i + 2u].x;
}
