// Where a point or a triangle lies against the axis, the line through the hole along the
// viewer's direction (the classifier's tests: which triangles the axis pierces or passes
// beside, and which are clear of it).
#include "bhlut_project.glsl"
// The bits of BHLUT_V_SIDES for world point P: the axis (the line through the hole along the
// viewer's direction) lies in both planes, so a triangle whose corners share a bit misses it
// (a margin of 1e-6 |P| leaves the rounding to bhlut_pierced's exact test).
uint bhlut_axis_sides(vec3 P) {
    vec3 axis = normalize(bhlut_viewer);
    vec3 e1 = bhlut_any_perp(axis);
    vec3 e2 = cross(axis, e1);
    float m = 1e-6 * length(P), s1 = dot(P, e1), s2 = dot(P, e2);
    return (s1 > m ? 128u : 0u) | (s1 < -m ? 256u : 0u) | (s2 > m ? 512u : 0u)
           | (s2 < -m ? 1024u : 0u);
}

// Does the half-line from the hole's centre along d pierce triangle abc (Moller-Trumbore)?
bool bhlut_pierced(vec3 a, vec3 b, vec3 c, vec3 d) {
    vec3 e1 = b - a, e2 = c - a;
    vec3 pv = cross(d, e2);
    float det = dot(e1, pv);
    if (abs(det) < 1e-20) return false;
    float inv = 1.0 / det;
    vec3 tv = -a;
    float u = dot(tv, pv) * inv;
    if (u < 0.0 || u > 1.0) return false;
    vec3 qv = cross(tv, e1);
    float v = dot(d, qv) * inv;
    if (v < 0.0 || u + v > 1.0) return false;
    return dot(e2, qv) * inv > 0.0;
}

// Distance of P from the half-line from the hole's centre along the unit vector d.
float bhlut_ray_distance(vec3 P, vec3 d) {
    float t = dot(P, d);
    return t > 0.0 ? length(P - t * d) : length(P);
}

