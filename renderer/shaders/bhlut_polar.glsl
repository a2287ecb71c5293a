// bhlut polar patches: a primary-image triangle that the axis pierces behind the hole, drawn in
// polar coordinates round the point X where the axis meets its plane. Round the axis the lens
// map turns azimuth into azimuth and distance from the axis into distance from the Einstein
// ring, so rays from X at azimuths uniform round the axis map to nearly radial lines on
// screen, where the paper's barycentric cuts bend without end (a pierced triangle's edges stay
// arcs of the ring at any depth). A pierced triangle is cut into the three sectors X, V[k],
// V[k + 1] (the point X's image, from each azimuth, is the ring); one with a corner on the
// axis is one fan from that corner. (Triangles next to the axis but not pierced keep the
// tessellation path: tried as fans from a corner off the axis, they drew chords inside the
// ring.) A piece's quad domain: u from ray 0 to ray 1, v from the centre to the far edge; its
// columns (bhlut_column) hit the far edge at the points the neighbour across it uses (uniform
// along it, at the edge rule's level), so no cracks open, and every row uses the same columns.
// Used by the classifier (which triangles) and by the polar tessellation stages
// (scene_polar_tesc.glsl, scene_polar_tese.glsl).
#include "bhlut_edge.glsl"

// X on the line through the hole along the axis; false where the plane (nearly) contains the
// axis, or X lies in front of the hole. Both orders: the secondary image of a pierced
// triangle is the same annulus mirrored through the axis (its side s = -1), inside the ring.
bool bhlut_axis_point(vec3 A, vec3 B, vec3 C, out vec3 X) {
    vec3 vh = normalize(bhlut_viewer);
    vec3 n = cross(B - A, C - A);
    float den = dot(n, vh);
    X = vec3(0.0);
    if (!(abs(den) > 1e-3 * length(n))) return false;
    X = dot(n, A) / den * vh;
    return dot(X, vh) < 0.0;
}

// Distance from X to the segment ab.
float bhlut_segment_distance(vec3 X, vec3 a, vec3 b) {
    vec3 e = b - a;
    float t = clamp(dot(X - a, e) / max(dot(e, e), 1e-30), 0.0, 1.0);
    return length(X - mix(a, b, t));
}

// How the axis meets the triangle: 1 inside (or on its boundary, within rounding), 2 at a
// corner only within rounding of X (as round a sphere's pole), 3 beside it (X outside the
// triangle, within the triangle's size of it: its edges' images wind round the ring, and
// where the edge rule fails at its largest depth the triangle is drawn in two pieces round X),
// 0 not (or not on the singular half: no polar patches). `c` is the corner nearest X.
int bhlut_pierce(vec3 A, vec3 B, vec3 C, out vec3 X, out int c) {
    c = 0;
    if (!bhlut_axis_point(A, B, C, X)) return 0;
    vec3 n = cross(B - A, C - A);
    vec3 w = vec3(dot(cross(C - B, X - B), n), dot(cross(A - C, X - C), n),
                  dot(cross(B - A, X - A), n)) / dot(n, n);
    if (min(w.x, min(w.y, w.z)) >= -1e-5) return 1;
    vec3 V[3] = vec3[3](A, B, C);
    c = length(B - X) < length(A - X) ? 1 : 0;
    c = length(C - X) < length(V[c] - X) ? 2 : c;
    float size = max(length(A - B), max(length(B - C), length(C - A)));
    if (length(V[c] - X) < 1e-3 * size) return 2;
    float gap = min(bhlut_segment_distance(X, A, B), min(bhlut_segment_distance(X, B, C),
                                                         bhlut_segment_distance(X, C, A)));
    return gap < size ? 3 : 0;
}

uniform float bhlut_polar_on;  // 1: polar patches drawn (0: those triangles dropped, the paper's way)

// Does the triangle get polar patches (the axis meets it, or passes beside it where the edge
// rule failed, and they are on)?
bool bhlut_polar_fits(vec3 A, vec3 B, vec3 C, bool failed) {
    vec3 X;
    int c;
    int how = bhlut_pierce(A, B, C, X, c);
    return bhlut_polar_on > 0.5 && (how == 1 || how == 2 || (how == 3 && failed));
}

float bhlut_angle(vec3 a, vec3 b) {
    return atan(length(cross(a, b)), dot(a, b));
}

// a seen along the axis: its part across it
vec3 bhlut_across_axis(vec3 a) {
    vec3 vh = normalize(bhlut_viewer);
    return a - dot(a, vh) * vh;
}

// The fraction along e0 e1 of the point at azimuth fraction w round the axis through O (a
// projection along the axis keeps ratios along the segment, so the sine rule of the projected
// triangle gives it).
float bhlut_sine_split(vec3 O, vec3 e0, vec3 e1, float w) {
    vec3 pa = bhlut_across_axis(e0 - O), pb = bhlut_across_axis(e1 - O);
    float alpha = bhlut_angle(pa, pb);
    float a = length(pa), b = length(pb);
    float sa = alpha > 1e-6 ? sin(w * alpha) : w;
    float sb = alpha > 1e-6 ? sin((1.0 - w) * alpha) : 1.0 - w;
    return a * sa / max(a * sa + b * sb, 1e-30);
}

struct BhlutPiece {
    vec3 O;        // the centre: X (a sector) or a corner (a fan)
    vec3 f0, f1;   // the far edge's ends, on ray 0 and ray 1
    bool axis;     // O is X, on the axis (the image of O depends on the side it is seen from)
    ivec3 edges;   // triangle edges (opposite corner e) along ray 0, ray 1 and the far edge;
                   // -1: inside the triangle (a sector's ray), -2: a point
    bool ok;       // false: no such piece
    // A piece beside the axis (bhlut_pierce 3): from the ray through its corner n0 = f0
    // (u = 0) to the ray through the triangle's middle corner (u = 1), v from the near
    // boundary n0 n1 to the far boundary f0 f1, each on a triangle edge.
    bool beside;
    vec3 n0, n1;
    ivec2 sides;   // the triangle edges of the near and the far boundary
    vec2 part;     // the share of that triangle edge the boundary covers, from the corner
    vec2 lev;      // their levels as the classifier stored them (bhlut_piece_levels)
};

// Triangle edge e's level (opposite corner e) of a triangle's stored levels l (negative:
// the edge failed the rule).
float bhlut_edge_of(vec4 l, int e) {
    return e == 0 ? l.x : (e == 1 ? l.y : l.z);
}

#include "bhlut_polar_beside.glsl"

// Piece k (0, 1, 2) of triangle ABC.
BhlutPiece bhlut_piece(vec3 A, vec3 B, vec3 C, int k) {
    BhlutPiece q;
    q.ok = false;
    q.beside = false;
    vec3 X;
    int c;
    int how = bhlut_pierce(A, B, C, X, c);
    vec3 V[3] = vec3[3](A, B, C);
    float size = max(length(A - B), max(length(B - C), length(C - A)));
    if (how == 3) return bhlut_piece_beside(V, X, k);
    if (how == 1) {
        q.O = X;
        q.axis = true;
        q.f0 = V[k];
        q.f1 = V[(k + 1) % 3];
        q.edges = ivec3(-1, -1, (k + 2) % 3);
        // a corner at X leaves its two sectors empty
        q.ok = min(length(q.f0 - X), length(q.f1 - X)) > 1e-4 * size
            && bhlut_angle(q.f0 - X, q.f1 - X) > 0.0;
        return q;
    }
    if (k != 0 || how == 0) return q;
    q.O = V[c];   // a corner on the axis: one fan from it, its image the ring
    q.axis = true;
    q.f0 = V[(c + 1) % 3];
    q.f1 = V[(c + 2) % 3];
    q.edges = ivec3((c + 2) % 3, (c + 1) % 3, c);
    q.ok = true;
    return q;
}

// The fraction along the far edge of the piece's column u. `far_level` > 0: the far edge passed
// the rule with that many parts, the points the neighbour across it uses (uniform along it),
// and the columns at u = j / far_level hit them; in between (and where the edge failed,
// far_level < 0, all through) the columns are uniform in azimuth round the axis. Every row of
// the piece uses the same columns, so its cells span the same azimuths from the centre out.
float bhlut_column(BhlutPiece q, float u, float far_level) {
    if (far_level <= 0.0) return bhlut_sine_split(q.O, q.f0, q.f1, u);
    float j = min(floor(u * far_level), far_level - 1.0);
    float l0 = j / far_level, l1 = (j + 1.0) / far_level;
    float w = u * far_level - j;
    return mix(l0, l1, bhlut_sine_split(q.O, mix(q.f0, q.f1, l0), mix(q.f0, q.f1, l1), w));
}

// The piece's point at (u, v), and the direction from the centre (the `hint` of
// bhlut_image_toward).
vec3 bhlut_piece_point(BhlutPiece q, float u, float v, float far_level, out vec3 hint) {
    if (q.beside) {
        // the boundaries' points at u; inside, each row at the azimuth round X that moves from
        // the near one's to the far one's (cells span small azimuths, and meet the boundaries'
        // cuts)
        hint = vec3(0.0);
        vec3 n = bhlut_side_point(q, 0, u), f = bhlut_side_point(q, 1, u);
        if (v == 0.0) return n;
        if (v == 1.0) return f;
        vec3 a0 = bhlut_across_axis(q.n0 - q.O);
        float span = max(bhlut_angle(a0, bhlut_across_axis(q.n1 - q.O)), 1e-9);
        float w = mix(bhlut_angle(a0, bhlut_across_axis(n - q.O)),
                      bhlut_angle(a0, bhlut_across_axis(f - q.O)), v) / span;
        return mix(mix(q.n0, q.n1, bhlut_sine_split(q.O, q.n0, q.n1, w)),
                   mix(q.f0, q.f1, bhlut_sine_split(q.O, q.f0, q.f1, w)), v);
    }
    vec3 f = mix(q.f0, q.f1, bhlut_column(q, u, far_level));
    hint = q.axis ? f - q.O : vec3(0.0);
    return v == 0.0 ? q.O : (v == 1.0 ? f : mix(q.O, f, v));
}

BhlutPoint bhlut_piece_image(BhlutPiece q, float u, float v, float far_level) {
    vec3 hint;
    vec3 P = bhlut_piece_point(q, u, v, far_level, hint);
    return bhlut_point(bhlut_image_toward(P, hint));
}

// Cuts of a piece's curve through a, m (its middle) and b so that each part bends by less than
// the rule's tolerance: a part of 1/N of an arc bends by about 1/N^2 of the whole (twice as
// many, for safety), at most 2^bhlut_max_depth.
float bhlut_polar_level(BhlutPoint a, BhlutPoint m, BhlutPoint b) {
    float dev = bhlut_deviation(a, m, b);
    float n = 2.0 * ceil(sqrt(max(dev, 0.0) / bhlut_tol_px));
    return clamp(n, 1.0, float(1 << bhlut_max_depth));
}
