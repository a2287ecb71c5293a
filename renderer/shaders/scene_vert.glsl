// Vertex stage: model to world and the vertex's image. Two variants: with BHLUT_PLAIN defined
// (the plain list: triangles whose edges stay straight on screen) it takes the image and the
// shading the first compute pass stored (scene_classify.glsl) as its attributes and feeds the
// fragment stage; without it it looks the vertex up itself and feeds the polar patches'
// tessellation stages (scene_polar_tesc.glsl, scene_polar_tese.glsl).
#include "bhlut_project.glsl"
in vec3 in_pos;
in vec3 in_normal;
in vec4 in_colour;              // linear RGB and its colour temperature (K)

uniform mat4 bhlut_model;       // model -> world
uniform mat3 bhlut_normal_matrix;
uniform vec4 bhlut_tint;        // the object's colour and temperature, where it has one
uniform float bhlut_use_tint;   // 1: bhlut_tint, 0: the model's vertex colours

#ifdef BHLUT_PLAIN
// the first compute pass's image and shading of the vertex, fetched as vertex attributes
// (this driver's vertex fetch is vectorised; a buffer load in the stage runs lane by lane)
in vec4 in_clip;
in float in_ok;                 // 1: drawn (outside the horizon)
in vec4 in_shade;               // shaded colour and facing
out vec4 te_colour;             // shaded (bhlut_shade.glsl); alpha 0: not drawn
out float te_facing;
#else
out vec3 vs_world;
out vec3 vs_normal;
out vec4 vs_colour;
out vec4 vs_clip;
out vec3 vs_dir;
out vec4 vs_emit;               // emission direction, and e
#endif

void main() {
#ifdef BHLUT_PLAIN
    bool ok = in_ok > 0.5;
    te_colour = vec4(in_shade.rgb, ok ? 1.0 : 0.0);
    te_facing = in_shade.w;
    gl_Position = ok ? in_clip : vec4(0.0, 0.0, 0.0, 1.0);
#else
    vec3 P = (bhlut_model * vec4(in_pos, 1.0)).xyz;
    vec3 n = normalize(bhlut_normal_matrix * in_normal);
    vec4 c = bhlut_use_tint > 0.5 ? bhlut_tint : in_colour;
    BhlutImage img = bhlut_image(P);
    vs_world = P;
    vs_normal = n;
    vs_colour = c;
    vs_clip = img.clip;
    vs_dir = img.ok ? img.dir : vec3(0.0);   // zero direction marks a vertex not drawn
    vs_emit = vec4(img.emit, img.e);
#endif
}
