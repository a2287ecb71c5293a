// Vertex stage: model to world. The lookup happens per tessellated vertex (scene.tese).
in vec3 in_pos;
in vec3 in_normal;
in vec4 in_colour;            // linear RGB and its colour temperature (K)

uniform mat4 bhlut_model;     // model -> world
uniform mat3 bhlut_normal_matrix;
uniform vec4 bhlut_tint;        // the object's colour and temperature, where it has one
uniform float bhlut_use_tint;   // 1: bhlut_tint, 0: the model's vertex colours

out vec3 vs_world;
out vec3 vs_normal;
out vec4 vs_colour;

void main() {
    vs_world = (bhlut_model * vec4(in_pos, 1.0)).xyz;
    vs_normal = normalize(bhlut_normal_matrix * in_normal);
    vs_colour = bhlut_use_tint > 0.5 ? bhlut_tint : in_colour;
}
