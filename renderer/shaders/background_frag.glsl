// Background colour, and the hole's shadow: directions within the capture angle psi_c of the
// photon sphere, sin(psi_c) = (3 sqrt(3) / 2) sqrt(1 - 1/v) / v (psi_c > 90 deg for v < 1.5),
// are black. cos(psi_c) comes from the host.
in vec2 bg_ndc;
out vec4 frag;
uniform vec3 bhlut_viewer;
uniform mat3 bhlut_cam;
uniform vec2 bhlut_focal;
uniform vec3 bhlut_background;
uniform float bhlut_cos_shadow;

void main() {
    vec3 d = bhlut_cam * vec3(bg_ndc / bhlut_focal, 1.0);
    bool shadow = dot(d, -normalize(bhlut_viewer)) > bhlut_cos_shadow * length(d);
    frag = vec4(shadow ? vec3(0.0) : bhlut_background, 1.0);
}
