// bhlut shading, per vertex (Gouraud): Lambert from a point light and the paper's colour
// treatment: the colour's temperature is scaled by the frequency ratio and mapped back through
// the blackbody colours (ratio form: a colour is unchanged where the ratio is 1). Used by the
// plain path's vertex stage and the tessellation evaluation stage; the fragment stage only
// interpolates. Include after bhlut_project.glsl.

uniform vec3 bhlut_light;          // point light, world position
uniform float bhlut_ambient;       // share of light that does not depend on the normal
uniform float bhlut_colour_shift;  // 1: shift colours by the frequency ratio, 0: off
uniform sampler2D bhlut_blackbody; // luminance-normalised linear RGB over log(T), one row
uniform vec2 bhlut_bb_log_range;   // (log T_min, log T_max) of bhlut_blackbody

vec3 bhlut_bb(float T) {
    float s = (log(T) - bhlut_bb_log_range.x) / (bhlut_bb_log_range.y - bhlut_bb_log_range.x);
    return textureLod(bhlut_blackbody, vec2(clamp(s, 0.0, 1.0), 0.5), 0.0).rgb;
}

// Shaded colour of a vertex at P with normal n and colour (rgb, temperature); alpha 1 where
// the vertex is drawn, 0 inside the horizon (the fragment stage discards what touches it).
vec4 bhlut_shade(vec3 P, vec3 n, vec4 colour, vec3 emit, float shift, bool ok) {
    n = normalize(n);
    if (dot(n, emit) < 0.0) n = -n;  // the side the light to the viewer leaves from
    vec3 l = normalize(bhlut_light - P);
    float lambert = max(dot(n, l), 0.0);
    vec3 c = colour.rgb * (bhlut_ambient + (1.0 - bhlut_ambient) * lambert);
    if (bhlut_colour_shift > 0.5) {
        float T = colour.a;
        c *= bhlut_bb(T * shift) / max(bhlut_bb(T), vec3(1e-3));
    }
    return vec4(clamp(c, 0.0, 1.0), ok ? 1.0 : 0.0);
}
