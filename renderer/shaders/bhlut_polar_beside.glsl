// The polar patches of a triangle beside the axis (bhlut_polar.glsl's BhlutPiece with beside
// set): two pieces round the axis point X, their boundaries on the edges' points.
// Piece k (0, 1) of a triangle beside the axis: the ray from X through its middle corner M
// (seen round the axis, between the other two) cuts it in two, each between the ray through
// a corner E (u = 0) and that one (u = 1), bounded by the edge E M and the part of the edge
// E E' from E to the ray, the nearer to X being the near boundary.
BhlutPiece bhlut_piece_beside(vec3 V[3], vec3 X, int k) {
    BhlutPiece q;
    q.ok = false;
    q.beside = true;
    q.axis = false;
    q.O = X;
    q.lev = vec2(0.0);
    if (k == 2) return q;
    vec3 vh = normalize(bhlut_viewer);
    vec3 p[3] = vec3[3](bhlut_across_axis(V[0] - X), bhlut_across_axis(V[1] - X),
                        bhlut_across_axis(V[2] - X));
    int m = -1;
    for (int i = 0; i < 3; ++i) {
        float a = dot(cross(p[(i + 2) % 3], p[i]), vh), b = dot(cross(p[i], p[(i + 1) % 3]), vh);
        if (a * b > 0.0) m = i;
    }
    if (m < 0) return q;
    int e = k == 0 ? (m + 1) % 3 : (m + 2) % 3, o = k == 0 ? (m + 2) % 3 : (m + 1) % 3;
    float span = bhlut_angle(p[e], p[o]);
    if (!(span > 1e-6)) return q;
    float t = bhlut_sine_split(X, V[e], V[o], bhlut_angle(p[e], p[m]) / span);
    vec3 Mp = mix(V[e], V[o], t);
    q.n0 = V[e];
    q.f0 = V[e];
    bool m_near = length(bhlut_across_axis(V[m] - X)) < length(bhlut_across_axis(Mp - X));
    q.n1 = m_near ? V[m] : Mp;
    q.f1 = m_near ? Mp : V[m];
    q.sides = m_near ? ivec2(o, m) : ivec2(m, o);   // edge E M is opposite o, E E' opposite m
    q.part = m_near ? vec2(1.0, t) : vec2(t, 1.0);
    q.edges = ivec3(-2, -1, q.sides.y);
    q.ok = t > 1e-6;
    return q;
}

// A beside piece's boundary levels from its triangle's stored edge levels (signed).
void bhlut_piece_levels(inout BhlutPiece q, vec4 l) {
    if (!q.beside) return;
    q.lev = vec2(bhlut_edge_of(l, q.sides.x), bhlut_edge_of(l, q.sides.y));
}

// Parts of a beside piece's boundary (0 near, 1 far) that pass the rule's points of its
// triangle edge (those the neighbour across it uses; 0 where the edge failed the rule).
float bhlut_side_parts(BhlutPiece q, int side) {
    float l = side == 0 ? q.lev.x : q.lev.y, t = side == 0 ? q.part.x : q.part.y;
    return l > 0.0 ? max(ceil(t * l - 1e-3), 1.0) : 0.0;
}

// Cuts of a beside piece's boundary: the largest number, each of the rule's parts cut alike
// (a short part of an edge next to X can span half the ring's azimuth).
float bhlut_side_level(BhlutPiece q, int side) {
    float n = bhlut_side_parts(q, side), top = float(1 << bhlut_max_depth);
    return n > 0.0 ? n * max(exp2(floor(log2(top / n))), 1.0) : top;
}

// The point at u of a beside piece's boundary: through the rule's points of the triangle edge
// where it passed the rule, uniform in azimuth round X in between (and all along where the
// edge failed).
vec3 bhlut_side_point(BhlutPiece q, int side, float u) {
    vec3 e0 = side == 0 ? q.n0 : q.f0, e1 = side == 0 ? q.n1 : q.f1;
    float n = bhlut_side_parts(q, side);
    if (n == 0.0) return mix(e0, e1, bhlut_sine_split(q.O, e0, e1, u));
    float l = side == 0 ? q.lev.x : q.lev.y, t = side == 0 ? q.part.x : q.part.y;
    vec3 g = e0 + (e1 - e0) / t;   // the triangle edge's far end
    float j = min(floor(u * n), n - 1.0);
    float a = j / l, b = min((j + 1.0) / l, t);
    vec3 pa = mix(e0, g, a), pb = mix(e0, g, b);
    return mix(pa, pb, bhlut_sine_split(q.O, pa, pb, u * n - j));
}
