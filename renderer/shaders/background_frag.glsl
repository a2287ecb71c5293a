// Background colour, and the hole's shadow: directions within the capture angle of the
// photon sphere, sin(psi_c) = (3 sqrt(3) / 2) sqrt(1 - 1/v) / v, are black.
in vec2 bg_ndc;
out vec4 frag;
uniform vec3 bhlut_viewer;
uniform mat3 bhlut_cam;
uniform vec2 bhlut_focal;
uniform vec3 bhlut_background;

void main() {
    vec3 d = normalize(bhlut_cam * vec3(bg_ndc / bhlut_focal, 1.0));
    float v = length(bhlut_viewer);
    float sc = min(2.598076211 * sqrt(1.0 - 1.0 / v) / v, 1.0);
    float psi_c = v >= 1.5 ? asin(sc) : 3.14159265 - asin(sc);
    float psi = acos(clamp(dot(d, -bhlut_viewer / v), -1.0, 1.0));
    frag = vec4(psi < psi_c ? vec3(0.0) : bhlut_background, 1.0);
}
