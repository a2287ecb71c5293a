// Passes 4-6 of the classifier (scene_classify.glsl): the lists compacted in triangle order
// (4: marks counted per block of BHLUT_BLOCK triangles, 5: the blocks' offsets and the draw
// counts, 6: each block's triangles written at their offsets), and the compute
// tessellator's output laid out in the same order.
uint bhlut_sat_add(uint a, uint b) {   // sums of sizes saturate instead of wrapping
    uint c = a + b;
    return c < a ? 0xFFFFFFFFu : c;
}

// What the compute tessellator makes of tessellation-list triangle t (scene_subdivide.glsl):
// its generated vertices, index triangles and work units (generated triangles)
uvec3 bhlut_sub_sizes(uint t) {
    float inner = bhlut_levels_all[t].w;
    uint n = uint(abs(inner));
    bool near = inner < 0.0;
    uint grid = (n + 1u) * (n + 2u) / 2u;
    return uvec3(grid + (near ? 3u * n * (n + 1u) / 2u : 0u), (near ? 4u : 1u) * n * n, n * n);
}

void bhlut_compact(uint t) {
#if BHLUT_PASS == 4
    // the marks of block t counted, in order
    uint t0 = t * uint(BHLUT_BLOCK);
    if (t0 >= bhlut_count) return;
    uint t1 = min(t0 + uint(BHLUT_BLOCK), bhlut_count);
    uint np = 0u, nt = 0u, nq = 0u, nc = 0u, nd = 0u, ds = 0u;
    uvec3 sizes = uvec3(0u);
    for (uint k = t0; k < t1; ++k) {
        uint m = bhlut_class[k];
        np += m == BHLUT_PLAIN_LIST ? 1u : 0u;
        nt += m == BHLUT_TESS_LIST ? 1u : 0u;
        nq += m == BHLUT_POLAR_LIST ? 1u : 0u;
        nc += m == BHLUT_CULLED ? 1u : 0u;
        nd += m == BHLUT_DROPPED ? 1u : 0u;
        // the largest edge depth: the inner level is 2^kmax (its sign: checked near the axis)
        if (m == BHLUT_TESS_LIST) {
            ds += uint(findMSB(uint(abs(bhlut_levels_all[k].w))));
            uvec3 z = bhlut_sub_sizes(k);
            sizes = uvec3(bhlut_sat_add(sizes.x, z.x), bhlut_sat_add(sizes.y, z.y),
                          bhlut_sat_add(sizes.z, z.z));
        }
    }
    atomicAdd(n_triangles, t1 - t0);
    if (nc > 0u) atomicAdd(n_culled, nc);
    if (nd > 0u) atomicAdd(n_dropped, nd);
    if (ds > 0u) atomicAdd(depth_sum, ds);
    uint b = 6u * t;
    bhlut_blocks[b] = np;
    bhlut_blocks[b + 1u] = nt;
    bhlut_blocks[b + 2u] = nq;
    bhlut_blocks[b + 3u] = sizes.x;
    bhlut_blocks[b + 4u] = sizes.y;
    bhlut_blocks[b + 5u] = sizes.z;
    return;
#elif BHLUT_PASS == 5
    // exclusive offsets of the blocks (bhlut_count of them), and the draw counts
    uint np = 0u, nt = 0u, nq = 0u;
    uvec3 sizes = uvec3(0u);
    for (uint b = 0u; b < bhlut_count; ++b) {
        uint cp = bhlut_blocks[6u * b], ct = bhlut_blocks[6u * b + 1u];
        uint cq = bhlut_blocks[6u * b + 2u];
        uvec3 z = uvec3(bhlut_blocks[6u * b + 3u], bhlut_blocks[6u * b + 4u],
                        bhlut_blocks[6u * b + 5u]);
        bhlut_blocks[6u * b] = np;
        bhlut_blocks[6u * b + 1u] = nt;
        bhlut_blocks[6u * b + 2u] = nq;
        bhlut_blocks[6u * b + 3u] = sizes.x;
        bhlut_blocks[6u * b + 4u] = sizes.y;
        bhlut_blocks[6u * b + 5u] = sizes.z;
        np += cp;
        nt += ct;
        nq += cq;
        sizes = uvec3(bhlut_sat_add(sizes.x, z.x), bhlut_sat_add(sizes.y, z.y),
                      bhlut_sat_add(sizes.z, z.z));
    }
    plain_cmd[0] = 3u * np;
    polar_cmd[0] = 9u * nq;
    n_tessellated = nt;
    sub_need_vertices = sizes.x;
    sub_need_triangles = sizes.y;
    if (sizes.x > bhlut_sub_vcap || sizes.y > bhlut_sub_tcap) {
        // too many for the buffers: not drawn (the host grows them and draws the frame again)
        sizes = uvec3(0u);
    }
    tess_cmd[0] = 3u * sizes.y;
    sub_units = sizes.z;
    n_sub_drawn = sizes.z;   // less those the rule drops (scene_subdivide.glsl)
    uint per = uint(BHLUT_GROUP * BHLUT_SUB_PER);   // (scene_subdivide.glsl: that many a workgroup)
    sub_vertex_groups = uint[3]((sizes.x + per - 1u) / per, 1u, 1u);
    sub_unit_groups = uint[3]((sizes.z + per - 1u) / per, 1u, 1u);
    return;
#elif BHLUT_PASS == 6
    // block t's triangles written at their slots, in order, from the block's offsets
    uint t0 = t * uint(BHLUT_BLOCK);
    if (t0 >= bhlut_count) return;
    uint t1 = min(t0 + uint(BHLUT_BLOCK), bhlut_count);
    uint b = 6u * t;
    uint np = bhlut_blocks[b], nt = bhlut_blocks[b + 1u], nq = bhlut_blocks[b + 2u];
    uvec3 base = uvec3(bhlut_blocks[b + 3u], bhlut_blocks[b + 4u], bhlut_blocks[b + 5u]);
    for (uint k = t0; k < t1; ++k) {
        uint m = bhlut_class[k];
        if (m == BHLUT_NONE || m >= BHLUT_CULLED) continue;
        uvec3 f = bhlut_face(k);
        uint i0 = f.x, i1 = f.y, i2 = f.z;
        if (m == BHLUT_PLAIN_LIST) {
            bhlut_plain[3u * np] = i0;
            bhlut_plain[3u * np + 1u] = i1;
            bhlut_plain[3u * np + 2u] = i2;
            ++np;
        } else if (m == BHLUT_POLAR_LIST) {   // three patches: the triangle's pieces
            for (uint j = 0u; j < 3u; ++j) {
                bhlut_polar[9u * nq + 3u * j] = i0;
                bhlut_polar[9u * nq + 3u * j + 1u] = i1;
                bhlut_polar[9u * nq + 3u * j + 2u] = i2;
            }
            bhlut_polar_levels[nq] = bhlut_levels_all[k];
            ++nq;
        } else {
            imageStore(bhlut_patch_img, bhlut_texel(3u * nt), uvec4(i0, i1, i2, 0u));
            imageStore(bhlut_patch_img, bhlut_texel(3u * nt + 1u),
                       floatBitsToUint(bhlut_levels_all[k]));
            imageStore(bhlut_patch_img, bhlut_texel(3u * nt + 2u), uvec4(base, 0u));
            uvec3 z = bhlut_sub_sizes(k);
            base = uvec3(bhlut_sat_add(base.x, z.x), bhlut_sat_add(base.y, z.y),
                         bhlut_sat_add(base.z, z.z));
            ++nt;
        }
    }
#endif
}
