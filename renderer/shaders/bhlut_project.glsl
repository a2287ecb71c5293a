// bhlut projection: where the viewer sees a vertex, for one ray order. Twin of renderer/project.py (tested to agree).
// The table gives the direction in the viewer's static frame; a moving viewer's follows by
// aberration (bhlut_aberration.glsl), and its frequency ratio by its Doppler factor.
//
// World coordinates: Cartesian, hole at the origin, Schwarzschild r = |x| (units a = 1).
// The viewer's local orthonormal static frame is identified with the world axes (its radial
// axis is the world direction of the viewer's position). The camera is a pinhole in that frame.
#include "bhlut_lookup.glsl"
#include "bhlut_aberration.glsl"

uniform sampler3D bhlut_table;
uniform vec3 bhlut_viewer;      // viewer position, 1 < |V| <= 1000
uniform mat3 bhlut_cam;         // columns: right, up, forward (orthonormal, world)
uniform vec2 bhlut_focal;       // (1 / tan(fov_x / 2), 1 / tan(fov_y / 2))
uniform vec2 bhlut_viewport;    // image size in pixels
uniform int bhlut_order;        // 1: primary image, 2: secondary image
uniform float bhlut_depth_log;  // log(1 + d_max): depth d in [0, d_max] maps to [-1, 1]
uniform float bhlut_lensing;    // 0: flat space (straight rays: a pinhole perspective, d the
                                // distance, no gravitational shift), to show what lensing does

// BHLUT_P_MAX (the table nodes' range; beyond it: weak field), BHLUT_P_MIN (vertices closer to
// the horizon are not drawn) and BHLUT_B_WEAK (weak field only where the straight ray misses by
// this much) come from bhlut.constants through the header.

struct BhlutImage {
    vec4 clip;     // clip-space position (w = forward component of the apparent direction)
    vec3 dir;      // apparent direction at the viewer (unit, world axes, the viewer's frame)
    vec3 emit;     // direction in which the photon leaves the vertex (unit, static frame)
    float d;       // depth: coordinate time from vertex to viewer
    float e;       // nu_observed / nu_emitted, static emitter, the viewer as it moves
    bool ok;       // false: inside the horizon (not drawn)
};

uniform vec3 bhlut_velocity;  // coordinate velocity dx/dt of the object (c = 1)
uniform vec3 bhlut_spin;      // angular velocity about the hole of a rigidly orbiting object
uniform vec3 bhlut_kepler;    // a disc's unit normal: each point on its circular geodesic,
                              // Omega = sqrt(1 / (2 r^3)) (renderer/disc.py); zero: none
// BHLUT_LIGHT_TIME defined (renderer.pipeline, Renderer(light_time=True)): each point of a
// moving object drawn where it was when its light left it

// A unit vector perpendicular to n (any one; used only on the axis, where the plane OVP is
// not defined and every choice gives the same point).
vec3 bhlut_any_perp(vec3 n) {
    vec3 a = abs(n.x) < 0.9 ? vec3(1.0, 0.0, 0.0) : vec3(0.0, 1.0, 0.0);
    return normalize(a - dot(a, n) * n);
}

// Weak-field order-1 ray for a far vertex: flat chord plus the Born-approximation bending
// seen at the viewer (curvature b / (b^2 + s^2)^(3/2) along the chord, a = 1), and the
// Shapiro delay in d. Returns (psi, d).
vec2 bhlut_weak_field(vec3 V, vec3 P, float v, float p, float theta) {
    vec3 c = V - P;
    float L = length(c);
    vec3 uh = c / L;
    float sP = dot(P, uh);
    float sV = sP + L;
    float b = max(length(P - sP * uh), 1e-3);
    float hP = sqrt(b * b + sP * sP);
    float hV = sqrt(b * b + sV * sV);
    float delta = ((-b / hV + b / hP) - (sP / b) * (sV / hV - sP / hP)) / L;
    float psi = bhlut_flat_psi(v, p, theta) + delta;
    float d = L + log((p + v + L) / max(p + v - L, 1e-6));
    return vec2(psi, d);
}

// The image of P. A non-zero `hint` (a world vector not along the axis) gives the side of the
// axis P lies on, in place of P's own (which rounding spoils next to the axis, and which is not
// defined on it: there the hint picks the limit of points approaching from that side). The
// polar patches (bhlut_polar.glsl) know it exactly: the direction of their ray from the axis.
BhlutImage bhlut_image_static(vec3 P, vec3 hint) {
    BhlutImage img;
    vec3 V = bhlut_viewer;
    float v = length(V);
    float p = length(P);
    vec3 vh = V / v;
    vec3 ph = P / max(p, 1e-20);
    float theta = atan(length(cross(vh, ph)), dot(vh, ph));
    vec3 side = ph - dot(ph, vh) * vh;      // in the plane OVP, perpendicular to the axis
    float sl = length(side);
    vec3 h = hint - dot(hint, vh) * vh;
    side = dot(h, h) > 1e-24 ? normalize(h) : (sl > 1e-7 ? side / sl : bhlut_any_perp(vh));
    vec3 tang = vh - dot(vh, ph) * ph;      // at the vertex: towards the viewer's side
    float tl = length(tang);
    // on the axis: the limit from the side's direction (behind the hole +side, in front -side)
    tang = tl > 1e-7 ? tang / tl : (dot(ph, vh) < 0.0 ? side : -side);
    float s = bhlut_order == 1 ? 1.0 : -1.0;
    img.ok = p > (bhlut_lensing < 0.5 ? 1.0 : BHLUT_P_MIN);
    float pl = clamp(p, BHLUT_P_MIN, BHLUT_P_MAX);
    vec4 r;
    if (bhlut_lensing < 0.5) {
        vec3 chord = V - P;
        float L = max(length(chord), 1e-30);
        r = vec4(bhlut_flat_psi(v, p, theta), acos(clamp(dot(chord / L, ph), -1.0, 1.0)), L, 1.0);
    } else if (bhlut_order == 1 && p > BHLUT_P_MAX
            && length(cross(P, normalize(V - P))) > BHLUT_B_WEAK) {
        vec2 w = bhlut_weak_field(V, P, v, p, theta);
        vec3 chord = normalize(V - P);
        r = vec4(w.x, acos(clamp(dot(chord, ph), -1.0, 1.0)), w.y, bhlut_redshift(v, p));
    } else {
        r = bhlut_lookup(bhlut_table, v, pl, theta);
    }
    float psi = r.x;
    // the direction the static observer sees, then the moving observer's (bhlut_aberration)
    vec4 seen = bhlut_aberrate(cos(psi) * (-vh) + s * sin(psi) * side, bhlut_observer_beta);
    img.dir = seen.xyz;
    img.emit = cos(r.y) * ph + s * sin(r.y) * tang;
    img.d = r.z;
    img.e = r.w * seen.w;   // the static frames' ratio times the observer's Doppler factor
    vec3 c = img.dir * bhlut_cam;            // (right, up, forward) components
    float z = 2.0 * log(1.0 + max(img.d, 0.0)) / bhlut_depth_log - 1.0;
    img.clip = vec4(c.x * bhlut_focal.x, c.y * bhlut_focal.y, min(z, 1.0) * c.z, c.z);
    return img;
}

// Where the object's point P (at the frame's time) was tau earlier: straight motion, rigid
// rotation about the hole (an orbit), or a disc's circular geodesics (Rodrigues' rotation).
vec3 bhlut_earlier(vec3 P, float tau) {
    vec3 Q = P - bhlut_velocity * tau;
    vec3 w = bhlut_spin;
    if (bhlut_kepler != vec3(0.0))
        w += sqrt(0.5 / pow(max(length(P), BHLUT_P_MIN), 3.0)) * bhlut_kepler;
    float om = length(w);
    if (om > 0.0) {
        vec3 k = w / om;
        float a = -om * tau;
        Q = Q * cos(a) + cross(k, Q) * sin(a) + k * dot(k, Q) * (1.0 - cos(a));
    }
    return Q;
}

// The image of P; with light-travel time on, of the point where P was when the light that
// reaches the viewer now left it: the emission time t - tau solves tau = d(P(t - tau)), by the
// secant method from tau = 0 and tau = d(P) (three more steps; the map's slope is below the
// object's speed, so it converges for any |v| < 1).
BhlutImage bhlut_image_toward(vec3 P, vec3 hint) {
#ifndef BHLUT_LIGHT_TIME
    return bhlut_image_static(P, hint);   // (compiled apart: the loop cost a fifth of the rate)
#else
    bool moving = bhlut_velocity != vec3(0.0) || bhlut_spin != vec3(0.0)
        || bhlut_kepler != vec3(0.0);
    int n = moving ? 5 : 1;
    // one call site in the loop (each one more inlined copy of the lookup: four of them
    // halved the frame rate)
    float t_prev = 0.0, g_prev = 0.0, t = 0.0;
    BhlutImage im;
    for (int k = 0; k < n; ++k) {
        im = bhlut_image_static(k == 0 ? P : bhlut_earlier(P, t), k == 0 ? hint : vec3(0.0));
        float g = t - im.d;
        if (k + 1 == n || !im.ok || (k > 0 && abs(g) <= 1e-6 * max(t, 1.0))) break;
        float t_next = k == 0 ? im.d : t - g * (t - t_prev) / (g - g_prev);
        if (k > 0 && g == g_prev) break;
        t_prev = t;
        g_prev = g;
        t = t_next;
    }
    return im;
#endif
}

BhlutImage bhlut_image(vec3 P) {
    return bhlut_image_toward(P, vec3(0.0));
}

// Pixel position of a clip-space point in front of the camera.
vec2 bhlut_pixel(vec4 clip) {
    return (clip.xy / clip.w * 0.5 + 0.5) * bhlut_viewport;
}


// Frequency ratio nu_observed / nu_emitted of the light from P: the gravitational e of the
// static frames times the Doppler factor of the emitter's velocity, taken in the static frame
// at P (radial component / (1 - 1/r), tangential / sqrt(1 - 1/r)), along the emission
// direction img.emit.
// The object's velocity at P in the local static frame (c = 1, below 0.999).
vec3 bhlut_local_beta(vec3 P) {
    float p = max(length(P), BHLUT_P_MIN);
    vec3 ph = P / p;
    vec3 u = bhlut_velocity + cross(bhlut_spin, P);
    if (bhlut_kepler != vec3(0.0)) u += sqrt(0.5 / (p * p * p)) * cross(bhlut_kepler, P);
    float ur = dot(u, ph);
    float g = 1.0 - 1.0 / p;
    vec3 beta = ur / g * ph + (u - ur * ph) / sqrt(g);
    float b2 = dot(beta, beta);
    return b2 > 0.998 ? beta * sqrt(0.998 / b2) : beta;
}

float bhlut_shift(vec3 P, BhlutImage img) {
    vec3 beta = bhlut_local_beta(P);
    float doppler = sqrt(1.0 - dot(beta, beta)) / (1.0 - dot(beta, img.emit));
    return img.e * doppler;
}
