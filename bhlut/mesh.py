"""The table's mesh: viewer-distance axis plus a mapping of the vertex plane.

Two mappings of the plane (`bhlut.encoding.Mapping`); each layer of a table says which one it
uses (`bhlut.table.Layer`):

- "a1", the paper's Appendix A.1 (primary rays): texture axes (x, y, z) = (viewer distance,
  A.1 u, A.1 theta_c / pi);
- "rel" (secondary rays): (viewer distance, y = (p - r_bh) / (p - r_bh + v), theta / pi).
  The secondary psi is smooth at the viewer (the secondary ray of the viewer's own position
  goes once round the hole), so the A.1 blow-up of the viewer point buys it nothing, while
  A.1 squeezes all of infinity into one point, where the secondary psi (the image of a far
  point, a function of its direction) is discontinuous. y keeps every direction at infinity
  apart (y = 1 is the far circle) and measures distance relative to the viewer's: far from the
  hole psi depends on p through v / p (the lens geometry), and y is linear in p / (p + v)
  there. Measured at 4 MB (32 x 128 x 64, 5M paper-protocol samples, start densities):
  secondary psi max 0.156 deg on A.1, 0.050 deg on "rel" (plus the shadow encoding of
  `bhlut.table`).

Axes of the "a1" mapping:

- viewer axis: l = log(v - 1), linear between log(v_lo - 1) and log(v_hi - 1) of the layer's
  viewer range (the whole range (V_LO, R_MAX) for a 3D table, so that the region next to the
  horizon, where the DIGEST found a log(v) axis empty, has texels; a narrower one for a slab;
  a single radius for a viewer slice, whose one viewer node sits exactly there);
- A.1 u (Appendix A.1): the unique u in [0, 1] with the vertex on the circle
  (x - x_u)^2 + y^2 = r_u^2, x_u = r_u + a, a = u r_bh + (1 - u) r_v,
  r_u = u a / (1 - 2u): u = 0 is the viewer, u = 1 the hole's boundary r = r_bh, u = 1/2 the
  points at infinity. It is a root of A u^2 + B u + C = 0 with (X = x - r_v, D^2 = X^2 + y^2,
  Delta = r_v - r_bh) A = Delta (Delta - 2x), B = -2 (r_bh X + D^2), C = D^2;
- A.1 theta_c = atan2(r_v y, x^2 - r_v x + y^2) in [0, pi], the angle at which the circle
  through the hole's centre, the viewer and the vertex meets the axis (also the angle OPV).

Each axis has a density warp on [0, 1]: a mix (1 - w) W(x; c, k) + w W(x; c2, k2) of two
single-peak warps W(x; c, k) = (asinh(k (x - c)) - asinh(-k c)) / (asinh(k (1 - c)) -
asinh(-k c)), densest at x = c with strength k (k -> 0: uniform); w = 0 (the default) is the
single peak. The second peak serves a second singular place of an axis (A.1 u: the point at
infinity u = 1/2 and the hole u = 1; measured at 16 MB, order 1: max 0.153 -> 0.102 deg with
w = 0.15, c2 = 1, k2 = 30). The parameters are a pytree (`MeshParams`) that an optimiser can
differentiate.

Texel-centre convention: node i of an axis of n texels sits at warped coordinate
s_i = i / (n - 1); its texture coordinate is (i + 0.5) / n, i.e. tc = (0.5 + s (n - 1)) / n,
so s = 0 and s = 1 are exactly the first and last texel centres and the lookup never
extrapolates (coordinates outside are clamped to the edge texel, as GL's CLAMP_TO_EDGE).
The same formulas are written once in GLSL in `renderer/shaders/bhlut_lookup.glsl`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .constants import FAR, NODE_BYTES, R_BH, R_MAX, V_LO
from .encoding import Mapping
from .parsing import is_power_of_two

FULL_VIEWER = (V_LO, R_MAX)   # the viewer range of a 3D table


class MeshParams(NamedTuple):
    """Density warp of each axis: v the viewer axis, u the plane's first axis (A.1 u, or y on
    the "rel" mapping), t its second (A.1 theta_c / pi, or theta / pi on "rel"): centre c in
    [0, 1] and strength k >= 0 (0: uniform) of the first peak; weight w in [0, 1) (0: no
    second peak), centre c2 and strength k2 of the second. (The field names are those of the
    mesh files.)"""

    v_c: float = 0.5
    v_k: float = 0.0
    u_c: float = 0.5
    u_k: float = 0.0
    t_c: float = 0.0
    t_k: float = 0.0
    v_w: float = 0.0
    v_c2: float = 1.0
    v_k2: float = 0.0
    u_w: float = 0.0
    u_c2: float = 1.0
    u_k2: float = 0.0
    t_w: float = 0.0
    t_c2: float = 1.0
    t_k2: float = 0.0


AXES = ("v", "u", "t")
REQUIRED = ("v_c", "v_k", "u_c", "u_k", "t_c", "t_k")  # the second peaks' fields may be absent


def params_from_dict(d) -> MeshParams:
    """MeshParams of a dict (a file's "mesh"); KeyError / TypeError / ValueError if malformed
    (a missing first-peak field, a non-number, a value out of its range: `check_params`);
    absent second-peak fields are off."""
    for k, x in d.items():
        if isinstance(x, bool) or (k in MeshParams._fields and
                                   not isinstance(x, (int, float, np.floating, np.integer))):
            raise ValueError(f"mesh field {k!r} must be a number, got {x!r}")
    return check_params(MeshParams(**{k: float(d[k]) if k in REQUIRED else
                                      float(d.get(k, MeshParams._field_defaults[k]))
                                      for k in MeshParams._fields}))


def check_params(params: MeshParams) -> MeshParams:
    """`params` if every field is finite, centres in [0, 1], strengths >= 0 and weights in
    [0, 1); ValueError naming the first field that is not."""
    for k, x in params._asdict().items():
        x = float(x)
        if k.endswith(("_c", "_c2")):
            ok, want = 0.0 <= x <= 1.0, "in [0, 1]"
        elif k.endswith("_w"):
            ok, want = 0.0 <= x < 1.0, "in [0, 1) (weights stay below 1)"
        else:
            ok, want = np.isfinite(x) and x >= 0.0, "finite and >= 0"
        if not ok:   # (NaN fails every comparison)
            raise ValueError(f"mesh field {k!r} must be {want}, got {x!r}")
    return params


def axis_params(params: MeshParams, axis: str) -> tuple:
    """(c, k, w, c2, k2) of one axis ("v", "u" or "t")."""
    return tuple(getattr(params, f"{axis}_{f}") for f in ("c", "k", "w", "c2", "k2"))


def _log1p(x):
    # Goldberg's log1p: log(u) x / (u - 1) with u = 1 + x, a few ulps; the GLSL twin is
    # bhlut_log1p, so both languages round alike.
    u = 1.0 + x
    return jnp.where(u == 1.0, x, jnp.log(u) * x / jnp.where(u == 1.0, 1.0, u - 1.0))


def _asinh(x):
    a = jnp.abs(x)
    return jnp.sign(x) * _log1p(a + a * a / (1.0 + jnp.sqrt(1.0 + a * a)))


K_MIN = 1e-3  # below this strength the warp is the identity (its O(k^2) deviation is < 1e-7)


def _warp_ends(c, k):
    """(effective strength, asinh at x = 0, asinh at x = 1) of a single-peak warp."""
    kk = jnp.maximum(k, K_MIN)
    return kk, _asinh(-kk * c), _asinh(kk * (1.0 - c))


def warp(x, c, k):
    """Density warp of [0, 1] onto itself (monotone, densest near c; identity for k < K_MIN)."""
    kk, a0, a1 = _warp_ends(c, k)
    return jnp.where(k < K_MIN, x, (_asinh(kk * (x - c)) - a0) / (a1 - a0))


def _warp_slope(x, c, k):
    """d warp / dx."""
    kk, a0, a1 = _warp_ends(c, k)
    return jnp.where(k < K_MIN, 1.0, kk / jnp.sqrt(1.0 + (kk * (x - c)) ** 2) / (a1 - a0))


def warp_constants(params: MeshParams, axis: str) -> tuple:
    """(k, a0, a1, k2, b0, b1): each peak's strength (0 for the identity, below `K_MIN`) and
    ends (asinh at x = 0 and 1, `_warp_ends`) on one axis, in float64, as the GLSL lookup takes
    them (its uniforms bhlut_warp_k, _a0, _a1, _k2, _b0, _b1: computed once instead of at every
    lookup)."""
    c, k, _w, c2, k2 = (float(a) for a in axis_params(params, axis))
    out = []
    for cc, kk in ((c, k), (c2, k2)):
        ke = max(kk, K_MIN)   # as `_warp_ends`, in numpy's float64
        out += [kk if kk >= K_MIN else 0.0, float(np.arcsinh(-ke * cc)),
                float(np.arcsinh(ke * (1.0 - cc)))]
    return tuple(out)


def warp2(x, c, k, w, c2, k2):
    """The two-peak warp (1 - w) warp(x; c, k) + w warp(x; c2, k2) (w = 0: `warp`)."""
    return (1.0 - w) * warp(x, c, k) + w * warp(x, c2, k2)


def unwarp2(s, c, k, w, c2, k2):
    """Inverse of `warp2`: closed form for w = 0; else bisection (the warp is monotone), then
    one Newton step whose slope is held constant, so that the result's derivative in the
    parameters is the implicit one, -d warp2 / d params / (d warp2 / dx)."""
    if not isinstance(w, jax.core.Tracer) and float(w) == 0.0:
        return unwarp(s, c, k)   # (a known single peak: no bisection to trace or run)
    s = jnp.asarray(s, jnp.float64)
    fixed = [jax.lax.stop_gradient(jnp.asarray(a, jnp.float64)) for a in (s, c, k, w, c2, k2)]

    def halve(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        below = warp2(mid, *fixed[1:]) < fixed[0]
        return jnp.where(below, mid, lo), jnp.where(below, hi, mid)

    # 56 halvings: below float64 resolution on [0, 1]; a loop (not unrolled), so that the
    # optimiser's compiled surrogate stays small
    lo, hi = jax.lax.fori_loop(0, 56, halve, (jnp.zeros_like(s), jnp.ones_like(s)))
    x = 0.5 * (lo + hi)
    slope = jax.lax.stop_gradient((1.0 - w) * _warp_slope(x, c, k) + w * _warp_slope(x, c2, k2))
    x = x - (warp2(x, c, k, w, c2, k2) - s) / slope
    x = jnp.where(w == 0, unwarp(s, c, k), x)
    return jnp.where(s <= 0, 0.0, jnp.where(s >= 1, 1.0, x))


def unwarp(s, c, k):
    """Inverse of `warp`."""
    kk, a0, a1 = _warp_ends(c, k)
    x = jnp.where(k < K_MIN, s, c + jnp.sinh(a0 + s * (a1 - a0)) / kk)
    # exact at the ends (the viewer edge u = 0 is recognised by equality, see table.build)
    return jnp.where(s <= 0, 0.0, jnp.where(s >= 1, 1.0, x))


def _unit_root(A, B, C):
    """The root in [0, 1] of A t^2 + B t + C (stable pair of roots q / A and C / q)."""
    disc = jnp.sqrt(jnp.maximum(B * B - 4.0 * A * C, 0.0))
    q = -0.5 * (B + jnp.where(B >= 0, disc, -disc))
    r1 = C / jnp.where(q == 0, 1.0, q)
    r2 = jnp.where(A == 0, r1, q / jnp.where(A == 0, 1.0, A))
    # the root nearer to [0, 1] (rounding can put the right one just outside)
    d1 = jnp.maximum(jnp.maximum(-r1, r1 - 1.0), 0.0)
    d2 = jnp.maximum(jnp.maximum(-r2, r2 - 1.0), 0.0)
    return jnp.clip(jnp.where(d1 <= d2, r1, r2), 0.0, 1.0)


def plane_u(p, theta, rv, rbh=R_BH):
    """A.1 u of the vertex at polar (p, theta), viewer at (rv, 0), hole boundary rbh.

    The quadratic A u^2 + B u + C = 0 is formed without cancellation: C = D^2 =
    (p - rv)^2 + 4 p rv sin^2(theta/2), X = x - rv = (p - rv) - 2 p sin^2(theta/2). Past u = 1/2
    it is solved for w = 1 - u instead, A w^2 + B' w + C' = 0 with B' = 2 p^2 + 2 rbh (Delta - x)
    and C' = -(p - rbh)(p + rbh) (the identity A + B + C = rbh^2 - p^2), so that points next to
    the hole keep their distance to the boundary in float32.
    """
    s2 = jnp.sin(0.5 * theta) ** 2
    x = p * jnp.cos(theta)
    X = (p - rv) - 2.0 * p * s2
    D2 = (p - rv) ** 2 + 4.0 * p * rv * s2
    delta = rv - rbh
    A = delta * (delta - 2.0 * x)
    u = _unit_root(A, -2.0 * (rbh * X + D2), D2)
    w = _unit_root(A, 2.0 * p * p + 2.0 * rbh * (delta - x), -(p - rbh) * (p + rbh))
    return jnp.where(u > 0.5, 1.0 - w, u)


def plane_theta_c(p, theta, rv):
    """A.1 theta_c in [0, pi] of the vertex at polar (p, theta): atan2(rv y, x^2 - rv x + y^2)."""
    # |sin|: y >= 0 by convention, and a -0.0 would turn atan2(0, -1) into -pi
    return jnp.arctan2(rv * p * jnp.abs(jnp.sin(theta)), p * (p - rv * jnp.cos(theta)))


class Grid(NamedTuple):
    """Table sizes (viewer axis, the plane's first and second axes); each a power of two."""

    nv: int
    nu: int
    nt: int

    @property
    def nodes(self) -> int:
        return self.nv * self.nu * self.nt

    @property
    def bytes(self) -> int:
        """Memory of one order's texture (16 bytes a node)."""
        return self.nodes * NODE_BYTES


def plane_y(p, v, rbh=R_BH):
    """The "rel" mapping's distance coordinate (p - rbh) / (p - rbh + v) in [0, 1]."""
    d = jnp.maximum(p - rbh, 0.0)
    return d / (d + v)


def viewer_log_range(viewer=FULL_VIEWER) -> tuple:
    """(log(lo - 1), log(hi - 1)) of a viewer range: the ends of the viewer axis (the shader's
    `bhlut_l_range`)."""
    return tuple(float(np.log(float(x) - 1.0)) for x in viewer)


def viewer_unit(v, viewer=FULL_VIEWER):
    """Unit viewer coordinate (log(v - 1) between the ends of the viewer range, unclamped
    above; 0 for a single radius)."""
    lo, hi = (float(x) for x in viewer)
    if hi == lo:
        return jnp.zeros_like(jnp.asarray(v))
    l_lo, l_hi = viewer_log_range(viewer)
    return (jnp.log(jnp.maximum(v - 1.0, lo - 1.0)) - l_lo) / (l_hi - l_lo)


def viewer_radius(l01, viewer=FULL_VIEWER):
    """Inverse of `viewer_unit`: the viewer radius of unit coordinates (exactly the radius
    of a single-radius range)."""
    lo, hi = (float(x) for x in viewer)
    if hi == lo:
        return jnp.full_like(jnp.asarray(l01, jnp.float64), lo)
    l_lo, l_hi = viewer_log_range(viewer)
    return jnp.minimum(1.0 + jnp.exp(l_lo + l01 * (l_hi - l_lo)), hi)  # exp may round up


def check_viewer(viewer) -> tuple:
    """(lo, hi) of a viewer range inside [V_LO, R_MAX]; ValueError naming it else."""
    try:
        lo, hi = (float(x) for x in viewer)
    except (TypeError, ValueError):
        raise ValueError(f"a viewer range is two radii (lo, hi), got {viewer!r}") from None
    if not (V_LO <= lo <= hi <= R_MAX):
        raise ValueError(f"viewer range must satisfy {V_LO:g} <= lo <= hi <= {R_MAX:g}, got "
                         f"({lo!r}, {hi!r})")
    return lo, hi


def to_unit(v, p, theta, params: MeshParams, mapping=Mapping.A1, viewer=FULL_VIEWER):
    """(v, p, theta) -> unwarped unit coordinates, clamped to [0, 1]: (l01, u, theta_c / pi)
    (A.1) or (l01, y, theta / pi) ("rel")."""
    mapping = Mapping.parse(mapping)
    l01 = jnp.clip(viewer_unit(v, viewer), 0.0, 1.0)
    if mapping is Mapping.REL:
        return l01, jnp.clip(plane_y(p, v), 0.0, 1.0), jnp.clip(theta / jnp.pi, 0.0, 1.0)
    u = plane_u(p, theta, v)
    t01 = plane_theta_c(p, theta, v) / jnp.pi
    return l01, u, jnp.clip(t01, 0.0, 1.0)


def warped(v, p, theta, params: MeshParams, mapping=Mapping.A1, viewer=FULL_VIEWER):
    """(v, p, theta) -> warped axis coordinates s in [0, 1]^3 (node i of n sits at i / (n - 1))."""
    return tuple(jnp.clip(warp2(x, *axis_params(params, ax)), 0.0, 1.0)
                 for x, ax in zip(to_unit(v, p, theta, params, mapping, viewer), AXES))


def texcoord(v, p, theta, params: MeshParams, grid: Grid, mapping=Mapping.A1,
             viewer=FULL_VIEWER):
    """Forward map (v, p, theta) -> texture coordinates in [0, 1]^3 (texel-centred)."""
    return tuple((0.5 + si * (n - 1)) / n
                 for si, n in zip(warped(v, p, theta, params, mapping, viewer), grid))


def from_unit(l01, u, t01, rbh=R_BH, far=FAR, mapping=Mapping.A1, viewer=FULL_VIEWER):
    """Inverse map: unwarped unit coordinates -> (v, p, theta), in closed form.

    "rel": p = rbh + v y / (1 - y) (y = 1, and p past `far`: p = `far`), theta = pi t01.
    A.1: see `_from_unit_a1`."""
    mapping = Mapping.parse(mapping)
    v = viewer_radius(l01, viewer)
    if mapping is Mapping.A1:
        return _from_unit_a1(v, u, t01, rbh, far)
    one_minus = 1.0 - u
    at_far = one_minus * (far - rbh) <= v * u
    p = jnp.where(at_far, far, rbh + v * u / jnp.where(at_far, 1.0, one_minus))
    return v, p, jnp.clip(t01 * jnp.pi, 0.0, jnp.pi)


def _from_unit_a1(v, u, t01, rbh=R_BH, far=FAR):
    """Inverse map of the A.1 plane at viewer radius v: (u, theta_c / pi) -> (v, p, theta), in
    closed form.

    Inversion in the unit circle about the hole (w = z / |z|^2, z = x + i y) maps the A.1
    circle through O and V to the half-line w = 1/rv + t e^{i (pi - theta_c)}, t >= 0, and the
    u-circle to a circle; with a = u rbh + (1 - u) rv and beta = u (rv - rbh) / rv their
    intersection solves a^2 t^2 + 2 a cos(theta_c) (beta - u) t + beta (beta - 2u) = 0, whose
    constant term is <= 0, so exactly one root t >= 0. Then p = 1 / |w|, theta = arg w. The
    point at infinity (u = 1/2, theta_c = 0) becomes p = `far`.
    """
    theta_c = t01 * jnp.pi
    c, s = jnp.cos(theta_c), jnp.sin(theta_c)
    a = u * rbh + (1.0 - u) * v
    beta = u * (v - rbh) / v
    m = c * (u - beta)
    # (max(., tiny) and the far-point guards below keep derivatives finite at the edges u = 0
    # and at the point at infinity; the values are unchanged)
    root = jnp.sqrt(jnp.maximum(m * m + beta * (2.0 * u - beta), 1e-300))
    # t = (m + root) / a, written without cancellation when m < 0
    t = jnp.where(m >= 0, (m + root) / a,
                  beta * (2.0 * u - beta) / (a * jnp.where(root - m == 0, 1.0, root - m)))
    wr = 1.0 / v - t * c
    wi = t * s
    w2 = wr * wr + wi * wi
    at_far = w2 * far * far <= 1.0  # |w| <= 1/far: the point at infinity
    p = jnp.where(at_far, far, 1.0 / jnp.sqrt(jnp.where(at_far, 1.0, w2)))
    zero = w2 == 0
    theta = jnp.arctan2(jnp.where(zero, 0.0, wi), jnp.where(zero, 1.0, wr))
    return v, jnp.maximum(p, rbh), jnp.clip(theta, 0.0, jnp.pi)


def axis_unit(i, n, params: MeshParams, axis: str):
    """Unwarped unit coordinate of node index i (array) of an axis of n nodes."""
    # float64 whatever the index dtype (int32 / int would round the position to float32)
    s = jnp.asarray(i, jnp.float64) / jnp.maximum(n - 1, 1)
    return jnp.clip(unwarp2(s, *axis_params(params, axis)), 0.0, 1.0)


def node_position(iv, iu, it, grid: Grid, params: MeshParams, mapping=Mapping.A1,
                  viewer=FULL_VIEWER):
    """(v, p, theta, u, theta_c) of the nodes with integer indices (iv, iu, it) (broadcast);
    for the "rel" mapping (v, p, theta, y, theta); the viewer axis spans `viewer`.

    Differentiable in `params` (the optimiser's node positions, `bhlut.mesh_opt`)."""
    a = axis_unit(iv, grid.nv, params, "v")
    b = axis_unit(iu, grid.nu, params, "u")
    c = axis_unit(it, grid.nt, params, "t")
    a, b, c = jnp.broadcast_arrays(a, b, c)
    v, p, theta = from_unit(a, b, c, mapping=mapping, viewer=viewer)
    return v, p, theta, b, c * jnp.pi


# node_position compiled for concrete sizes (grid, mapping and viewer range static): one
# compilation per table shape instead of an op-by-op dispatch of each warp's bisection.
# Measured on a 4 MB layer's nodes: 7.2 s the first call and 0.89 s after, op by op; 1.5 s and
# 0.017 s compiled (the same positions to 1e-11 relative: XLA's fused rounding).
node_position_compiled = jax.jit(node_position, static_argnums=(3, 5, 6))


def node_coords(grid: Grid, params: MeshParams, iv, mapping=Mapping.A1, viewer=FULL_VIEWER):
    """(v, p, theta, u, theta_c) of every node in viewer slice(s) `iv` (float64 arrays)."""
    iv = jnp.atleast_1d(jnp.asarray(iv))
    return node_position_compiled(iv[:, None, None], jnp.arange(grid.nu)[None, :, None],
                                  jnp.arange(grid.nt)[None, None, :], Grid(*map(int, grid)),
                                  MeshParams(*(float(x) for x in params)), Mapping.parse(mapping),
                                  tuple(float(x) for x in viewer))


def split_for_memory(memory_bytes: int) -> Grid:
    """Default split 2^i x 2^j x 2^k of a per-order memory (16 bytes a node)."""
    nodes = memory_bytes // NODE_BYTES
    if NODE_BYTES * nodes != memory_bytes or not is_power_of_two(nodes):
        raise ValueError(f"memory must be 16 bytes times a power of two, got {memory_bytes}")
    n = nodes.bit_length() - 1
    if n < 9:
        raise ValueError(f"memory must be at least 8 KB, got {memory_bytes} bytes")
    i = max(3, round(n / 4))
    j = (n - i) // 2
    k = n - i - j
    return Grid(2**i, 2**j, 2**k)
