// Background colour, and the hole's shadow: directions within the capture angle psi_c of the
// photon sphere (bhlut.geodesic.shadow_psi; psi_c > 90 deg for v < 1.5), seen in the viewer's
// static frame, are black; a moving viewer's pixel directions are aberrated back into that
// frame first (bhlut_aberrate with -beta). cos(psi_c) comes from the host. Include after
// bhlut_aberration.glsl.
in vec2 bg_ndc;
out vec4 frag;
uniform vec3 bhlut_viewer;
uniform mat3 bhlut_cam;
uniform vec2 bhlut_focal;
uniform vec3 bhlut_background;
uniform float bhlut_cos_shadow;

void main() {
    vec3 d = bhlut_aberrate(normalize(bhlut_cam * vec3(bg_ndc / bhlut_focal, 1.0)),
                            -bhlut_observer_beta).xyz;
    bool shadow = dot(d, -normalize(bhlut_viewer)) > bhlut_cos_shadow;
    frag = vec4(shadow ? vec3(0.0) : bhlut_background, 1.0);
}
