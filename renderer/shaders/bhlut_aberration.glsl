// The moving observer: special-relativistic aberration of the directions seen in the local
// static frame, and the observer's Doppler factor. Twin of renderer/observer.py (aberrate).
//
// A photon seen by the static observer in the direction n (unit, towards its source) is seen
// by an observer moving with velocity beta (in that static frame, c = 1) in the direction
//   n' = (n / gamma + (gamma / (gamma + 1) (beta . n) + 1) beta) / (1 + beta . n),
// (cos a' = (cos a + |beta|) / (1 + |beta| cos a), angles from the direction of motion), at the
// frequency ratio nu_moving / nu_static = gamma (1 + beta . n). beta = 0 is exactly the static
// observer.

uniform vec3 bhlut_observer_beta;   // the observer's velocity in its static frame (0: static)

vec4 bhlut_aberrate(vec3 n, vec3 beta) {
    float b2 = dot(beta, beta);
    if (b2 == 0.0) return vec4(n, 1.0);
    float gamma = 1.0 / sqrt(1.0 - b2);
    float bn = dot(beta, n);
    vec3 m = (n / gamma + (gamma / (gamma + 1.0) * bn + 1.0) * beta) / (1.0 + bn);
    return vec4(normalize(m), gamma * (1.0 + bn));
}
