// bhlut sky lookup: the angle an escaping ray sweeps round the hole, from the sky table
// (bhlut/sky_table.py, a 2D R32F texture: rows log(v - 1), columns x = log(psi - psi_c)), by manual
// bilinear interpolation of texel values (texelFetch: the hardware's 8-bit weights would cost
// accuracy). Twin of bhlut.sky_table.coords and SkyTable.sample (tested to agree).
//
// beta = pi - psi is the ray's angle from the viewer's outward radial direction; the shadow's
// edge pi - psi_c comes from the host in float64 as two float32 parts (hi, lo), and the
// distance from the edge is (hi - beta) + lo: next to the edge the sweep's sensitivity
// 1 / (psi - psi_c) would magnify a rounded edge.

uniform sampler2D bhlut_sky_table;

// (row, column) as fractional texel indices, and whether the ray escapes
vec3 bhlut_sky_coords(float v, float beta, vec2 edge) {
    float lv0 = log(BHLUT_V_LO - 1.0), lv1 = log(BHLUT_R_MAX - 1.0);
    float iv = (log(max(v - 1.0, BHLUT_V_LO - 1.0)) - lv0) / (lv1 - lv0) * (BHLUT_SKY_NV - 1.0);
    float x0 = log(BHLUT_SKY_DPSI_LO);
    float dpsi = (edge.x - beta) + edge.y;
    float ix = (log(max(dpsi, 1e-30)) - x0) / (log(edge.x) - x0) * (BHLUT_SKY_NX - 1.0);
    return vec3(clamp(iv, 0.0, BHLUT_SKY_NV - 1.0), min(ix, BHLUT_SKY_NX - 1.0),
                dpsi > 0.0 ? 1.0 : 0.0);
}

// The swept angle (rad), or -1 where the ray is captured.
float bhlut_sky_sweep(float v, float beta, vec2 edge) {
    vec3 c = bhlut_sky_coords(v, beta, edge);
    if (c.z < 0.5) return -1.0;
    int i0 = clamp(int(floor(c.x)), 0, int(BHLUT_SKY_NV) - 2);
    // below the first column (nearer the edge than BHLUT_SKY_DPSI_LO) linear in x: extrapolated
    int j0 = clamp(int(floor(c.y)), 0, int(BHLUT_SKY_NX) - 2);
    float fv = c.x - float(i0), fx = c.y - float(j0);
    float a0 = texelFetch(bhlut_sky_table, ivec2(j0, i0), 0).r;
    float a1 = texelFetch(bhlut_sky_table, ivec2(j0 + 1, i0), 0).r;
    float b0 = texelFetch(bhlut_sky_table, ivec2(j0, i0 + 1), 0).r;
    float b1 = texelFetch(bhlut_sky_table, ivec2(j0 + 1, i0 + 1), 0).r;
    float ra = a0 + fx * (a1 - a0), rb = b0 + fx * (b1 - b0);
    return ra + fv * (rb - ra);
}

// The sky direction seen along the static-frame direction d by a viewer at V: the ray's
// plane holds the hole, V and d; it leaves at cos(sweep) r + sin(sweep) t (r = V / |V|, t the
// unit part of d across r). `lensed` false: flat space (the sweep pi - psi, d itself). The
// 4th component is 0 where the ray is captured.
vec4 bhlut_sky_direction(vec3 V, vec3 d, vec2 edge, bool lensed) {
    if (!lensed) return vec4(d, 1.0);
    vec3 r = normalize(V);
    float beta = atan(length(cross(d, r)), dot(d, r));
    float s = bhlut_sky_sweep(length(V), beta, edge);
    if (s < 0.0) return vec4(0.0);
    vec3 t = d - dot(d, r) * r;
    float tl = length(t);
    t = tl > 1e-12 ? t / tl : vec3(0.0);
    return vec4(cos(s) * r + sin(s) * t, 1.0);
}
