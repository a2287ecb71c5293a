// The compute tessellator's barycentric grid (scene_subdivide.glsl): a triangle of level n cut
// into n^2 triangles on the points (k0, k1, k2) / n, numbered row by row; its triangles,
// edges and their ends, in integers only.
uint bhlut_grid_count(uint n) { return (n + 1u) * (n + 2u) / 2u; }

// Grid point number q: rows r = k1 + k2 = 0..n, in a row k2 = 0..r.
uvec3 bhlut_grid_point(uint q, uint n) {
    uint r = uint((sqrt(8.0 * float(q) + 1.0) - 1.0) * 0.5);
    while (r * (r + 1u) / 2u > q) --r;
    while ((r + 1u) * (r + 2u) / 2u <= q) ++r;
    uint k2 = q - r * (r + 1u) / 2u;
    return uvec3(n - r, r - k2, k2);
}

uint bhlut_grid_number(uvec3 k) {
    uint r = k.y + k.z;
    return r * (r + 1u) / 2u + k.z;
}

// Generated edges, 3 n (n + 1) / 2, in three directions from a grid point k: (-1, +1, 0)
// and (-1, 0, +1) where k0 >= 1, (0, -1, +1) where k1 >= 1; numbered by direction, then by
// the start on the level n - 1 grid.
uint bhlut_edge_number(uvec3 k, uint dir, uint n) {
    uint per = n * (n + 1u) / 2u;
    return dir * per + (dir < 2u ? bhlut_grid_number(k) : bhlut_grid_number(k - uvec3(0u, 1u, 0u)));
}

uvec3 bhlut_edge_end(uvec3 k, uint dir) {
    return dir == 0u ? k + uvec3(0u, 1u, 0u) - uvec3(1u, 0u, 0u)
        : (dir == 1u ? k + uvec3(0u, 0u, 1u) - uvec3(1u, 0u, 0u)
           : k + uvec3(0u, 0u, 1u) - uvec3(0u, 1u, 0u));
}

// Generated triangle u (0..n^2 - 1): its three grid points and the edges (number) from
// corner i to corner i + 1. Row r (between grid rows r and r + 1) holds 2r + 1 triangles,
// alternately pointing away from and towards corner 0.
void bhlut_grid_triangle(uint u, uint n, out uvec3 k[3], out uint e[3]) {
    uint r = uint(sqrt(float(u)));
    while (r * r > u) --r;
    while ((r + 1u) * (r + 1u) <= u) ++r;
    uint c = u - r * r, j = c / 2u;
    if ((c & 1u) == 0u) {
        k[0] = uvec3(n - r, r - j, j);
        k[1] = uvec3(n - r - 1u, r + 1u - j, j);
        k[2] = uvec3(n - r - 1u, r - j, j + 1u);
        e = uint[3](bhlut_edge_number(k[0], 0u, n), bhlut_edge_number(k[1], 2u, n),
                    bhlut_edge_number(k[0], 1u, n));
    } else {
        k[0] = uvec3(n - r, r - j, j);
        k[1] = uvec3(n - r - 1u, r - j, j + 1u);
        k[2] = uvec3(n - r, r - 1u - j, j + 1u);
        e = uint[3](bhlut_edge_number(k[0], 1u, n), bhlut_edge_number(k[2], 0u, n),
                    bhlut_edge_number(k[0], 2u, n));
    }
}

// Generated edge number q: its two grid points (from the start along the direction).
void bhlut_grid_edge(uint q, uint n, out uvec3 a, out uvec3 b) {
    uint per = n * (n + 1u) / 2u, dir = q / per;
    uvec3 k = bhlut_grid_point(q - dir * per, n - 1u);   // on the level n - 1 grid
    a = dir < 2u ? k + uvec3(1u, 0u, 0u) : k + uvec3(0u, 1u, 0u);
    b = bhlut_edge_end(a, dir);
}
