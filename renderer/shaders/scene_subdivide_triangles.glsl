// Pass 8 of the compute tessellator (scene_subdivide.glsl): one generated triangle an
// element, its index triangles, and near the axis the edge rule on it again (cut in 2-4 parts,
// or dropped).
BhlutPoint bhlut_sub_point(uint i) {   // generated vertex i as the rule reads it
    return BhlutPoint(imageLoad(bhlut_sub_img, bhlut_texel(2u * i)),
                      vec3(imageLoad(bhlut_sub_img, bhlut_texel(2u * i + 1u)).x));
}

// One generated triangle, number g (in patch T); adds to `counts` (cut, dropped) the
// invocation's statistics (counted once an invocation: an atomic counter a triangle cost pass
// 8 a seventh of its time).
void bhlut_generated_triangle(BhlutPatch T, uint g, inout uvec2 counts) {
    uint u = g - T.base.z;
    uvec3 k[3];
    uint e[3];
    bhlut_grid_triangle(u, T.n, k, e);
    uint c[3];
    for (int i = 0; i < 3; ++i) {
        vec3 w;
        int corner;
        bhlut_grid_world(T, k[i], w, corner);   // snapped onto the edges
        c[i] = T.base.x + bhlut_grid_number(k[i]);
    }
    if (!T.near) {
        uint at = 3u * (T.base.y + u);
        bhlut_sub_index[at] = c[0];
        bhlut_sub_index[at + 1u] = c[1];
        bhlut_sub_index[at + 2u] = c[2];
        return;
    }
    // near the axis: the rule on each edge of the generated triangle
    uint x = T.base.x + bhlut_grid_count(T.n);   // the generated edges' midpoints
    BhlutPoint p[3];
    for (int i = 0; i < 3; ++i)
        p[i] = bhlut_sub_point(c[i]);
    bool cut[3] = bool[3](false, false, false);
    bool drop = false;
    for (int i = 0; i < 3; ++i) {
        int a = i, b = (i + 1) % 3;
        BhlutPoint m = bhlut_sub_point(x + e[i]);
        if (!(p[a].clip.w > 1e-4 && p[b].clip.w > 1e-4 && m.clip.w > 1e-4)) continue;
        float dev = m.dir == vec3(0.0) ? 1e30 : bhlut_deviation(p[a], m, p[b]);
        // an edge on the patch's boundary is the neighbour's too, which does not cut it
        // (a point in it only on one side would open a crack): its parts met the rule already
        bvec3 side = bvec3(k[a].x == 0u && k[b].x == 0u, k[a].y == 0u && k[b].y == 0u,
                           k[a].z == 0u && k[b].z == 0u);
        cut[i] = !any(side) && dev >= BHLUT_SUB_CUT * bhlut_tol_px;
        drop = drop || dev >= 4.0 * bhlut_tol_px;
    }
    uint at = 3u * (T.base.y + 4u * u);
    uint tri[12];
    for (int j = 0; j < 12; ++j) tri[j] = c[0];   // empty triangles
    int ncut = int(cut[0]) + int(cut[1]) + int(cut[2]);
    if (drop) {
        counts.y += 1u;
    } else if (ncut == 0) {
        tri[0] = c[0];
        tri[1] = c[1];
        tri[2] = c[2];
    } else {
        counts.x += 1u;
        // the cut edges' midpoints: colour and facing interpolated from the edge's ends
        // (the triangles on both sides of an edge write the same values)
        uint m[3];
        for (int i = 0; i < 3; ++i) {
            int b = (i + 1) % 3;
            m[i] = x + e[i];
            if (!cut[i]) continue;
            bhlut_sub[3u * m[i] + 1u] = 0.5 * (bhlut_sub[3u * c[i] + 1u] + bhlut_sub[3u * c[b] + 1u]);
            bhlut_sub[3u * m[i] + 2u].x = 0.5 * (bhlut_sub[3u * c[i] + 2u].x
                                                 + bhlut_sub[3u * c[b] + 2u].x);
        }
        if (ncut == 3) {   // four: the corners' and the middle one
            tri = uint[12](c[0], m[0], m[2], m[0], c[1], m[1], m[2], m[1], c[2], m[0], m[1], m[2]);
        } else if (ncut == 1) {   // two: the cut edge's midpoint to the opposite corner
            int i = cut[0] ? 0 : (cut[1] ? 1 : 2);
            int b = (i + 1) % 3, o = (i + 2) % 3;
            tri[0] = c[i]; tri[1] = m[i]; tri[2] = c[o];
            tri[3] = m[i]; tri[4] = c[b]; tri[5] = c[o];
        } else {   // three: the corner between the cut edges, then the rest's quad in two
            int i = !cut[0] ? 0 : (!cut[1] ? 1 : 2);   // the uncut edge, corner i to i + 1
            int b = (i + 1) % 3, o = (i + 2) % 3;      // cut: b to o, and o to i
            tri[0] = m[b]; tri[1] = c[o]; tri[2] = m[o];
            tri[3] = c[i]; tri[4] = c[b]; tri[5] = m[b];
            tri[6] = c[i]; tri[7] = m[b]; tri[8] = m[o];
        }
    }
    for (int j = 0; j < 12; ++j) bhlut_sub_index[at + uint(j)] = tri[j];
}
