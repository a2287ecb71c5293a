// bhlut lookup: the texture mapping of bhlut/mesh.py and the interpolation of bhlut/table.py
// (trilinear, or Catmull-Rom along the viewer axis), written once for GLSL. Include after
// the header of renderer/gl.py (`#version` and the BHLUT_* constants and registry codes that
// bhlut.encoding.glsl_defines generates from Python). The host injects each layer's mesh
// (uniforms below) from the table; nothing is hard-coded.
//
// Texture layout: sampler3D of width nt (theta_c axis, or theta for the "rel" mapping), height
// nu (A.1 u, or rel y), depth nv (viewer axis log(v - 1)); RGBA32F texels (psi minus a base,
// gamma, d, e). Texel-centred coordinates: tc = (0.5 + s (n - 1)) / n for warped axis
// coordinate s in [0, 1].

uniform vec3 bhlut_warp_c;   // density centres (viewer, u, theta_c)
uniform vec3 bhlut_warp_k;   // density strengths (0: uniform; `bhlut.mesh.warp_constants`)
uniform vec3 bhlut_warp_a0;  // their asinh(-k c) and asinh(k (1 - c)): the warp's ends
uniform vec3 bhlut_warp_a1;
uniform vec3 bhlut_warp_w;   // weights of the second peaks (0: none)
uniform vec3 bhlut_warp_c2;  // their centres
uniform vec3 bhlut_warp_k2;  // their strengths
uniform vec3 bhlut_warp_b0;  // and ends
uniform vec3 bhlut_warp_b1;
uniform vec2 bhlut_l_range;  // log(v - 1) at the first and last viewer texel (equal: a slice)
uniform ivec3 bhlut_size;    // (nt, nu, nv)
#ifdef BHLUT_LAYER_MAPPING
// The layer's codes compiled in (renderer.lookup_gpu.layer_defines, the renderer's programs):
// this driver runs both sides of a branch for every lane, so a branch on a uniform cost the
// lookup the code of every mapping, base and interpolation (88 against 55 ns a lookup).
const int bhlut_mapping = BHLUT_LAYER_MAPPING;
const int bhlut_base = BHLUT_LAYER_BASE;
const int bhlut_interp = BHLUT_LAYER_INTERP;
const bool bhlut_slice = BHLUT_LAYER_NV == 1;   // a viewer slice, nv = 1
const bool bhlut_nv3 = BHLUT_LAYER_NV > 2;      // three viewer texels or more
#else
uniform int bhlut_mapping;   // plane mapping: BHLUT_MAPPING_A1 (u, theta_c), _REL (y, theta)
uniform int bhlut_base;      // psi stored minus: BHLUT_BASE_RAW, _FLAT, _SHADOW, _BENT
uniform int bhlut_interp;    // BHLUT_INTERPOLATION_LINEAR, _CUBIC_V, _CUBIC_V_EX
#define bhlut_slice (bhlut_size.z == 1)
#define bhlut_nv3 (bhlut_size.z > 2)
#endif

const float BHLUT_PI = 3.14159265358979;

float bhlut_log1p(float x) {
    // Goldberg's log1p, the twin of bhlut.mesh._log1p
    float u = 1.0 + x;
    return (u == 1.0) ? x : log(u) * x / (u - 1.0);
}

float bhlut_asinh(float x) {
    float a = abs(x);
    return sign(x) * bhlut_log1p(a + a * a / (1.0 + sqrt(1.0 + a * a)));
}

// The density warp of bhlut.mesh.warp: k = 0 is the identity (the host sends 0 for strengths
// below bhlut.mesh.K_MIN); a0, a1: its ends, computed once on the host (float64) instead of
// twice a lookup and axis (two of the three asinh a warp took).
float bhlut_warp(float x, float c, float k, float a0, float a1) {
    if (k == 0.0) return x;
    return (bhlut_asinh(k * (x - c)) - a0) / (a1 - a0);
}

// The two-peak warp of bhlut.mesh.warp2 on axis i (0: viewer, 1: u, 2: theta_c).
float bhlut_warp2(float x, int i) {
    float one = bhlut_warp(x, bhlut_warp_c[i], bhlut_warp_k[i], bhlut_warp_a0[i],
                           bhlut_warp_a1[i]);
    float w = bhlut_warp_w[i];
    return (w == 0.0) ? one : (1.0 - w) * one + w * bhlut_warp(x, bhlut_warp_c2[i],
                                                               bhlut_warp_k2[i],
                                                               bhlut_warp_b0[i],
                                                               bhlut_warp_b1[i]);
}

float bhlut_unit_root(float A, float B, float C) {
    float disc = sqrt(max(B * B - 4.0 * A * C, 0.0));
    float q = -0.5 * (B + (B >= 0.0 ? disc : -disc));
    float r1 = C / (q == 0.0 ? 1.0 : q);
    float r2 = (A == 0.0) ? r1 : q / A;
    // the root nearer to [0, 1] (rounding can put the right one just outside)
    float d1 = max(max(-r1, r1 - 1.0), 0.0);
    float d2 = max(max(-r2, r2 - 1.0), 0.0);
    return clamp(d1 <= d2 ? r1 : r2, 0.0, 1.0);
}

// A.1 u of the vertex at polar (p, theta); see bhlut.mesh.plane_u for the formulation.
float bhlut_plane_u(float p, float theta, float rv, float rbh) {
    float sh = sin(0.5 * theta);
    float s2 = sh * sh;
    float x = p * cos(theta);
    float X = (p - rv) - 2.0 * p * s2;
    float D2 = (p - rv) * (p - rv) + 4.0 * p * rv * s2;
    float delta = rv - rbh;
    float A = delta * (delta - 2.0 * x);
    float u = bhlut_unit_root(A, -2.0 * (rbh * X + D2), D2);
    float w = bhlut_unit_root(A, 2.0 * p * p + 2.0 * rbh * (delta - x), -(p - rbh) * (p + rbh));
    return (u > 0.5) ? 1.0 - w : u;
}

// (v, p, theta) -> texture coordinates (x: theta_c, y: u, z: viewer), texel-centred.
vec3 bhlut_texcoord(float v, float p, float theta) {
    float span = bhlut_l_range.y - bhlut_l_range.x;
    float l01 = (span > 0.0)
        ? (log(max(v - 1.0, exp(bhlut_l_range.x))) - bhlut_l_range.x) / span : 0.0;
    float u, t01;
    if (bhlut_mapping == BHLUT_MAPPING_REL) {
        float d = max(p - BHLUT_R_BH, 0.0);
        u = clamp(d / (d + v), 0.0, 1.0);
        t01 = theta / BHLUT_PI;
    } else {
        u = bhlut_plane_u(p, theta, v, BHLUT_R_BH);
        t01 = atan(v * p * abs(sin(theta)), p * (p - v * cos(theta))) / BHLUT_PI;
    }
    // (a viewer slice, nv = 1, has its one texel at any viewer coordinate: no warp)
    vec3 s = vec3(bhlut_warp2(clamp(t01, 0.0, 1.0), 2), bhlut_warp2(u, 1),
                  bhlut_slice ? 0.0 : bhlut_warp2(clamp(l01, 0.0, 1.0), 0));
    vec3 n = vec3(bhlut_size);
    return (0.5 + clamp(s, 0.0, 1.0) * (n - 1.0)) / n;
}

// Bilinear in the plane at viewer texel z (clamped), from four texelFetch values.
vec4 bhlut_plane(sampler3D tex, ivec2 i0, ivec2 i1, vec2 f, int z) {
    z = clamp(z, 0, bhlut_size.z - 1);
    vec4 b0 = texelFetch(tex, ivec3(i0.x, i0.y, z), 0) * (1.0 - f.x)
            + texelFetch(tex, ivec3(i1.x, i0.y, z), 0) * f.x;
    vec4 b1 = texelFetch(tex, ivec3(i0.x, i1.y, z), 0) * (1.0 - f.x)
            + texelFetch(tex, ivec3(i1.x, i1.y, z), 0) * f.x;
    return b0 * (1.0 - f.y) + b1 * f.y;
}

// GL_LINEAR + CLAMP_TO_EDGE with float32 weights, from eight texelFetch values (four for a
// viewer slice, nv = 1).
vec4 bhlut_trilinear(sampler3D tex, vec3 tc) {
    vec3 c = tc * vec3(bhlut_size) - 0.5;
    vec3 i0f = floor(c);
    vec3 f = c - i0f;
    ivec3 hi = bhlut_size - 1;
    ivec3 i0 = clamp(ivec3(i0f), ivec3(0), hi);
    ivec3 i1 = clamp(ivec3(i0f) + 1, ivec3(0), hi);
    vec4 b0 = bhlut_plane(tex, i0.xy, i1.xy, f.xy, i0.z);
    if (bhlut_slice) return b0;
    return b0 * (1.0 - f.z) + bhlut_plane(tex, i0.xy, i1.xy, f.xy, i1.z) * f.z;
}

// "cubic-v" and "cubic-v-ex" (bhlut.table._interpolate): Catmull-Rom weights along the viewer
// axis over four viewer slices, bilinear in the plane; 16 texelFetch values. "cubic-v" clamps
// the slice index to the edge; "cubic-v-ex" (ends = true) replaces the slice past an edge by the
// quadratic through the three inside it (bhlut.table.extrapolated_ends).
vec4 bhlut_cubic_v(sampler3D tex, vec3 tc, bool ends) {
    vec3 c = tc * vec3(bhlut_size) - 0.5;
    vec3 i0f = floor(c);
    vec3 f = c - i0f;
    ivec3 hi = bhlut_size - 1;
    ivec2 i0 = clamp(ivec2(i0f.xy), ivec2(0), hi.xy);
    ivec2 i1 = clamp(ivec2(i0f.xy) + 1, ivec2(0), hi.xy);
    int z = int(i0f.z);
    float t = f.z;
    if (ends) {
        z = clamp(z, 0, bhlut_size.z - 2);
        t = clamp(c.z - float(z), 0.0, 1.0);
    }
    float t2 = t * t, t3 = t2 * t;
    vec4 w = vec4(-0.5 * t3 + t2 - 0.5 * t, 1.5 * t3 - 2.5 * t2 + 1.0,
                  -1.5 * t3 + 2.0 * t2 + 0.5 * t, 0.5 * t3 - 0.5 * t2);
    vec4 a = bhlut_plane(tex, i0, i1, f.xy, z - 1);
    vec4 b = bhlut_plane(tex, i0, i1, f.xy, z);
    vec4 d = bhlut_plane(tex, i0, i1, f.xy, z + 1);
    vec4 e = bhlut_plane(tex, i0, i1, f.xy, z + 2);
    if (ends && z == 0) a = 3.0 * (b - d) + e;
    if (ends && z == bhlut_size.z - 2) e = 3.0 * (d - b) + a;
    return a * w.x + b * w.y + d * w.z + e * w.w;
}

// The order's interpolation (bhlut_interp).
vec4 bhlut_interpolate(sampler3D tex, vec3 tc) {
    // (a viewer slice, nv = 1, is bilinear either way: the four-fetch path; "cubic-v-ex" needs
    // three slices, with two it clamps as "cubic-v")
    if (bhlut_interp == BHLUT_INTERPOLATION_LINEAR || bhlut_slice)
        return bhlut_trilinear(tex, tc);
    return bhlut_cubic_v(tex, tc, bhlut_interp == BHLUT_INTERPOLATION_CUBIC_V_EX && bhlut_nv3);
}

// e = nu_observed / nu_emitted for a static emitter at p and a static viewer at v.
float bhlut_redshift(float v, float p) {
    return sqrt((p - 1.0) * v / ((v - 1.0) * p));
}

// Flat-space psi (twin of bhlut.geodesic.flat_psi), added back to the stored bending.
float bhlut_flat_psi(float v, float p, float theta) {
    float s = sin(0.5 * theta);
    return atan(p * sin(theta), (v - p) + 2.0 * p * s * s);
}

// The flat-space psi bent towards the escape cone by Beloborodov's formula, weighted by 1/v
// (twin of bhlut.geodesic.bent_psi).
float bhlut_bent_psi(float v, float psi_flat) {
    float c = cos(0.5 * psi_flat);
    float s = sin(0.5 * psi_flat);
    float f = sqrt(max(1.0 - 1.0 / v, 0.0));
    float bent = BHLUT_PI - 2.0 * atan(c * f, sqrt(s * s + c * c / v));
    return psi_flat + (bent - psi_flat) / v;
}

// Shadow radius psi_c seen from v (twin of bhlut.geodesic.shadow_psi).
float bhlut_shadow_psi(float v) {
    return atan(2.0 * BHLUT_B_CRIT * sqrt(max(v - 1.0, 0.0)), (2.0 * v - 3.0) * sqrt(v + 3.0));
}

// What the texture's psi is stored minus (bhlut.encoding.Base.psi).
float bhlut_base_psi(float v, float p, float theta) {
    if (bhlut_base == BHLUT_BASE_FLAT) return bhlut_flat_psi(v, p, theta);
    if (bhlut_base == BHLUT_BASE_SHADOW) return bhlut_shadow_psi(v);
    if (bhlut_base == BHLUT_BASE_BENT) return bhlut_bent_psi(v, bhlut_flat_psi(v, p, theta));
    return 0.0;
}

// (psi, gamma, d, e) of the ray from the vertex (p, theta) to the viewer at v; e in closed form.
vec4 bhlut_lookup(sampler3D tex, float v, float p, float theta) {
    vec4 r = bhlut_interpolate(tex, bhlut_texcoord(v, p, theta));
    float psi = r.x + bhlut_base_psi(v, p, theta);
    return vec4(psi, r.y, r.z, bhlut_redshift(v, p));
}
