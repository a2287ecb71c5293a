// Tessellation evaluation: every generated vertex is looked up in the table and projected.
layout(triangles, equal_spacing, ccw) in;

in vec3 tc_world[];
in vec3 tc_normal[];
in vec4 tc_colour[];
out vec3 te_world;
out vec3 te_normal;
out vec4 te_colour;
out vec3 te_emit;
out float te_shift;           // nu_observed / nu_emitted: gravitational e times Doppler
out float te_ok;

uniform vec3 bhlut_velocity;  // coordinate velocity dx/dt of the object (c = 1)
uniform vec3 bhlut_spin;      // angular velocity about the hole of a rigidly orbiting object

void main() {
    vec3 w = gl_TessCoord;
    vec3 P = w.x * tc_world[0] + w.y * tc_world[1] + w.z * tc_world[2];
    BhlutImage img = bhlut_image(P);
    te_world = P;
    te_normal = w.x * tc_normal[0] + w.y * tc_normal[1] + w.z * tc_normal[2];
    te_colour = w.x * tc_colour[0] + w.y * tc_colour[1] + w.z * tc_colour[2];
    te_emit = img.emit;
    te_ok = img.ok ? 1.0 : 0.0;
    // Doppler factor of the emitter's velocity in the local static frame
    float p = max(length(P), BHLUT_P_MIN);
    vec3 ph = P / p;
    vec3 u = bhlut_velocity + cross(bhlut_spin, P);
    float ur = dot(u, ph);
    float g = 1.0 - 1.0 / p;
    vec3 beta = ur / g * ph + (u - ur * ph) / sqrt(g);
    float b2 = dot(beta, beta);
    if (b2 > 0.998) beta *= sqrt(0.998 / b2);
    float doppler = sqrt(1.0 - dot(beta, beta)) / (1.0 - dot(beta, img.emit));
    te_shift = img.e * doppler;
    gl_Position = img.ok ? img.clip : vec4(0.0, 0.0, 0.0, 1.0);
}
