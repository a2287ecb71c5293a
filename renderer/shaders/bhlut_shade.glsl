// bhlut shading, per vertex (Gouraud): Lambert from a point light and the paper's colour
// treatment: the colour's temperature is scaled by the frequency ratio and mapped back through
// the blackbody colours (ratio form: a colour is unchanged where the ratio is 1). Used by the
// plain path's vertex stage and the tessellation evaluation stage; the fragment stage only
// interpolates.
#include "bhlut_project.glsl"

uniform vec3 bhlut_light;          // point light, world position
uniform float bhlut_ambient;       // share of light that does not depend on the normal
uniform float bhlut_colour_shift;  // 1: shift colours by the frequency ratio, 0: off
uniform sampler2D bhlut_blackbody; // luminance-normalised linear RGB over log(T), one row
uniform vec2 bhlut_bb_log_range;   // (log T_min, log T_max) of bhlut_blackbody
uniform float bhlut_closed;        // 1: a closed model with outward normals (its back faces,
                                   // judged per fragment, are not drawn); 0: two-sided
uniform float bhlut_emissive;      // 1: self-luminous (its colour as it is, no light)
uniform float bhlut_beaming;       // 3 or 4: a self-luminous colour's intensity times g^k
uniform float bhlut_quantity;      // 1: the frequency ratio g itself instead of a colour
                                   // (Renderer.render(quantity="g"), a float image)
// a self-luminous colour (luminance 1) is drawn at this share of white before beaming, so that
// beaming's brightening (g^4 up to ~5 on a disc's approaching side) stays visible
const float BHLUT_EMISSIVE_EXPOSURE = 0.3;

// Facing of a vertex: the normal against the direction in which the light to the viewer leaves
// it along the bent ray (not the straight line to the viewer). Interpolated over a triangle,
// its sign is the fragment's side; a closed model's back side is discarded (scene_frag.glsl),
// so its front and back never tie in depth where they meet, at the lensed limb.
// A moving surface emits towards the viewer where the photon outruns it along the normal:
// n . emit > n . beta (beta its static-frame velocity at P), so a receding side stays visible
// a little past edge-on (the trailing face of Terrell's rotation).
float bhlut_facing(vec3 n, vec3 emit, vec3 P) {
    return bhlut_closed > 0.5 ? dot(normalize(n), emit - bhlut_local_beta(P)) : 1.0;
}

vec3 bhlut_bb(float T) {
    float s = (log(T) - bhlut_bb_log_range.x) / (bhlut_bb_log_range.y - bhlut_bb_log_range.x);
    return textureLod(bhlut_blackbody, vec2(clamp(s, 0.0, 1.0), 0.5), 0.0).rgb;
}

// Shaded colour of a vertex at P with normal n and colour (rgb, temperature); alpha 1 where
// the vertex is drawn, 0 inside the horizon (the fragment stage discards what touches it).
vec4 bhlut_shade(vec3 P, vec3 n, vec4 colour, vec3 emit, float shift, bool ok) {
    n = normalize(n);
    if (dot(n, emit) < 0.0) n = -n;  // the side the light to the viewer leaves from (two-sided)
    vec3 l = normalize(bhlut_light - P);
    float lambert = max(dot(n, l), 0.0);
    vec3 c = colour.rgb * (bhlut_emissive > 0.5 ? BHLUT_EMISSIVE_EXPOSURE
                           : bhlut_ambient + (1.0 - bhlut_ambient) * lambert);
    if (bhlut_colour_shift > 0.5) {
        float T = colour.a;
        c *= bhlut_bb(T * shift) / max(bhlut_bb(T), vec3(1e-3));
    }
    if (bhlut_emissive > 0.5 && bhlut_beaming > 0.5) c *= pow(max(shift, 0.0), bhlut_beaming);
    if (bhlut_quantity > 0.5) return vec4(vec3(shift), ok ? 1.0 : 0.0);
    return vec4(clamp(c, 0.0, 1.0), ok ? 1.0 : 0.0);
}
