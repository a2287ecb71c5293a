// Background: the sky seen through the lens, and the hole's shadow. A moving viewer's pixel
// directions are aberrated back into the static frame first (bhlut_aberrate with -beta); the
// sky table (bhlut_sky.glsl) gives where the ray goes (captured: the shadow, black). The sky
// (BHLUT_SKY_* codes from renderer/sky.py): a flat colour, a coordinate grid, a procedural
// star field whose stars stay points (sized by the pixel's footprint on the sky, so lensing
// moves and multiplies them but does not smear them), or an equirectangular image.
#include "bhlut_aberration.glsl"
#include "bhlut_sky.glsl"
out vec4 frag;
uniform vec2 bhlut_viewport;       // image size in pixels
uniform vec3 bhlut_viewer;
uniform mat3 bhlut_cam;
uniform vec2 bhlut_focal;
uniform vec3 bhlut_background;
uniform float bhlut_cos_shadow;    // cos psi_c (the flat colour's shadow, no table needed)
uniform vec2 bhlut_sky_edge;       // pi - psi_c as (hi, lo) float32 parts
uniform int bhlut_sky_kind;
uniform float bhlut_sky_lensing;   // 1: lensed, 0: flat space (the shadow stays)
uniform float bhlut_lensing;       // 0: flat space throughout (the hole a black sphere)
uniform sampler2D bhlut_sky_image;

const float BHLUT_PI = 3.14159265358979;

uint bhlut_hash(uvec3 q) {   // a small integer hash (PCG-like mixing), the same every frame
    uint h = q.x * 1664525u + q.y * 22695477u + q.z * 1103515245u + 12345u;
    h ^= h >> 16; h *= 2246822519u; h ^= h >> 13; h *= 3266489917u; h ^= h >> 16;
    return h;
}

// Screen-space derivatives (per pixel, x and y) of longitude and latitude, from those of the
// sky direction n: no jump at the seam lon = +-pi. Returns (dlon/dx, dlat/dx, dlon/dy, dlat/dy).
vec4 bhlut_lonlat_grad(vec3 n, vec3 dx, vec3 dy) {
    float rho2 = max(n.x * n.x + n.y * n.y, 1e-12);
    return vec4((n.x * dx.y - n.y * dx.x) / rho2, dx.z / sqrt(rho2),
                (n.x * dy.y - n.y * dy.x) / rho2, dy.z / sqrt(rho2));
}

vec3 bhlut_grid(vec3 n, vec3 dx, vec3 dy) {
    float lat = asin(clamp(n.z, -1.0, 1.0)), lon = atan(n.y, n.x);
    vec4 g = bhlut_lonlat_grad(n, dx, dy);
    float step_ = radians(15.0);
    // distance to the nearest line in pixels: the angle over its screen gradient
    float dlat = abs(lat - step_ * round(lat / step_)) / max(length(g.yw), 1e-12);
    float dlon = abs(lon - step_ * round(lon / step_)) / max(length(g.xz), 1e-12);
    vec3 c = bhlut_background;
    if (dlon < 0.75) c = abs(lon) < 0.5 * step_ ? vec3(1.0, 0.3, 0.3) : vec3(0.3, 0.6, 1.0);
    if (dlat < 0.75) c = abs(lat) < 0.5 * step_ ? vec3(1.0, 1.0, 0.3) : vec3(0.3, 1.0, 0.5);
    return c;
}

// A star lights the one pixel (per image) whose footprint on the sky holds it: its offset from
// the pixel's direction in units of the pixel's sky steps dx, dy (least squares in the
// tangent plane) within half a pixel. So stars stay points however lensing stretches the sky.
vec3 bhlut_stars(vec3 n, vec3 dx, vec3 dy) {
    const float N = 48.0;                 // lattice cells per unit: about 20,000 stars
    vec3 p = n * N;
    vec3 c = bhlut_background;
    // a star lies in its cell, so those within half a cell of p are in the 2 x 2 x 2 cells
    // round it (the pixel's footprint is far smaller, but next to the photon ring)
    ivec3 base = ivec3(floor(p - 0.5));
    float a11 = dot(dx, dx), a12 = dot(dx, dy), a22 = dot(dy, dy);
    float det = a11 * a22 - a12 * a12;
    if (!(det > 0.0)) return c;
    // the cells holding a star on the shell first (cheap), then the footprint test on those
    // only: llvmpipe runs a loop as long as its longest lane, and most lanes have 0-2 of the 8
    uint hs[8];
    uint mask = 0u;
    for (int b = 0; b < 8; ++b) {
        ivec3 cell = base + ivec3(b & 1, (b >> 1) & 1, b >> 2);
        uint h = bhlut_hash(uvec3(cell + 4096));
        hs[b] = h;
        if ((h & 7u) > 2u) continue;        // 3 cells in 8 hold a star
        vec3 jit = vec3(float((h >> 3) & 255u), float((h >> 11) & 255u), float((h >> 19) & 255u))
                   / 255.0;
        if (abs(length(vec3(cell) + jit) - N) > 0.5) continue;   // a thin shell: each direction once
        mask |= 1u << uint(b);
    }
    while (mask != 0u) {
        int b = findLSB(mask);
        mask &= mask - 1u;
        ivec3 cell = base + ivec3(b & 1, (b >> 1) & 1, b >> 2);
        uint h = hs[b];
        vec3 jit = vec3(float((h >> 3) & 255u), float((h >> 11) & 255u), float((h >> 19) & 255u))
                   / 255.0;
        vec3 q = vec3(cell) + jit;
        vec3 s = normalize(q);
        if (dot(n, s) <= 0.0) continue;
        vec3 e = s / dot(n, s) - n;               // offset in the tangent plane at n
        float b1 = dot(e, dx), b2 = dot(e, dy);
        vec2 ab = vec2(a22 * b1 - a12 * b2, a11 * b2 - a12 * b1) / det;
        if (max(abs(ab.x), abs(ab.y)) <= 0.5) {
            float mag = float((h >> 27) & 31u) / 31.0;
            float b = 0.25 + 0.75 * mag * mag;
            vec3 tint = mix(vec3(1.0, 0.8, 0.6), vec3(0.7, 0.8, 1.0), float((h >> 1) & 3u) / 3.0);
            c = max(c, b * tint);
        }
    }
    return c;
}

vec3 bhlut_image(vec3 n, vec3 dx, vec3 dy) {
    float lon = atan(n.y, n.x), lat = asin(clamp(n.z, -1.0, 1.0));
    vec2 uv = vec2(lon / (2.0 * BHLUT_PI) + 0.5, 0.5 - lat / BHLUT_PI);
    vec4 g = bhlut_lonlat_grad(n, dx, dy);
    vec2 s = vec2(1.0 / (2.0 * BHLUT_PI), -1.0 / BHLUT_PI);
    return textureGrad(bhlut_sky_image, uv, g.xy * s, g.zw * s).rgb;
}

void main() {
    // the pixel centre's direction from the fragment's position alone, so that any primitive
    // covering the pixel (the full-screen triangle, the shadow's edge band) gives the same bits
    vec2 ndc = gl_FragCoord.xy / bhlut_viewport * 2.0 - 1.0;
    vec3 d = bhlut_aberrate(normalize(bhlut_cam * vec3(ndc / bhlut_focal, 1.0)),
                            -bhlut_observer_beta).xyz;
    bool shadow = dot(d, -normalize(bhlut_viewer)) > bhlut_cos_shadow;
#ifdef BHLUT_FLAT_BACKGROUND
    frag = vec4(shadow ? vec3(0.0) : bhlut_background, 1.0);
#else
    if (bhlut_sky_kind == BHLUT_SKY_NONE || bhlut_lensing < 0.5) {
        if (shadow || bhlut_sky_kind == BHLUT_SKY_NONE) {
            frag = vec4(shadow ? vec3(0.0) : bhlut_background, 1.0);
            return;
        }
    }
    vec4 n = bhlut_lensing < 0.5 ? vec4(d, 1.0)
        : bhlut_sky_direction(bhlut_viewer, d, bhlut_sky_edge, true);
    if (n.w < 0.5) {          // captured: the shadow
        frag = vec4(0.0, 0.0, 0.0, 1.0);
        return;
    }
    if (bhlut_sky_lensing < 0.5) n.xyz = d;
    vec3 dx = dFdx(n.xyz), dy = dFdy(n.xyz);   // the pixel's steps on the sky
    vec3 c = bhlut_background;
    if (bhlut_sky_kind == BHLUT_SKY_GRID) c = bhlut_grid(n.xyz, dx, dy);
    else if (bhlut_sky_kind == BHLUT_SKY_STARS) c = bhlut_stars(n.xyz, dx, dy);
    else if (bhlut_sky_kind == BHLUT_SKY_IMAGE) c = bhlut_image(n.xyz, dx, dy);
    frag = vec4(c, 1.0);
#endif
}
