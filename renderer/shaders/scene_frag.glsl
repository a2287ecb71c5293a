// Fragment stage: Lambert shading from a point light and the paper's colour treatment: the
// colour's temperature is scaled by the frequency ratio and mapped back through the
// blackbody colours (ratio form: a colour is unchanged where the ratio is 1).
in vec3 te_world;
in vec3 te_normal;
in vec4 te_colour;
in vec3 te_emit;
in float te_shift;
in float te_ok;
out vec4 frag;

uniform vec3 bhlut_light;          // point light, world position
uniform float bhlut_ambient;       // share of light that does not depend on the normal
uniform float bhlut_colour_shift;  // 1: shift colours by te_shift, 0: off
uniform sampler2D bhlut_blackbody; // luminance-normalised linear RGB over log(T), one row
uniform vec2 bhlut_bb_log_range;   // (log T_min, log T_max) of bhlut_blackbody

vec3 bhlut_bb(float T) {
    float s = (log(T) - bhlut_bb_log_range.x) / (bhlut_bb_log_range.y - bhlut_bb_log_range.x);
    return texture(bhlut_blackbody, vec2(clamp(s, 0.0, 1.0), 0.5)).rgb;
}

void main() {
    if (te_ok < 0.9999) discard;   // part of a triangle touching the horizon
    vec3 n = normalize(te_normal);
    if (dot(n, te_emit) < 0.0) n = -n;  // the side the light to the viewer leaves from
    vec3 l = normalize(bhlut_light - te_world);
    float lambert = max(dot(n, l), 0.0);
    vec3 c = te_colour.rgb * (bhlut_ambient + (1.0 - bhlut_ambient) * lambert);
    if (bhlut_colour_shift > 0.5) {
        float T = te_colour.a;
        c *= bhlut_bb(T * te_shift) / max(bhlut_bb(T), vec3(1e-3));
    }
    frag = vec4(clamp(c, 0.0, 1.0), 1.0);
}
