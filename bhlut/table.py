"""The lookup table: build (chunked, sharded over JAX devices) and the renderer's lookup path.

A table holds, per ray order, float32 RGBA nodes (psi minus a base, gamma, d, e) on that
order's mesh of `bhlut.mesh` (its mapping and base given by the table's encoding, `ENCODINGS`),
array shape (nv, nu, nt, 4): in OpenGL terms a 3D texture of width nt (theta_c or theta axis),
height nu (u or y axis) and depth nv (viewer axis), 16 bytes a node.

`Table.sample` is exactly what the shader in `renderer/shaders/bhlut_lookup.glsl` does (e in
closed form from the radii, see `geodesic.redshift`; psi, gamma, d from the texture): the same
float32 forward map, texel-centred coordinates clamped to the edge texels, and interpolation
from texelFetch values with float32 weights (not the fixed-function filter, whose weights are
quantised to 8 bits on many GPUs and on llvmpipe; see `benchmarks/results/filtering.md`), of
one of three kinds (`INTERPOLATIONS`, chosen per order by the encoding):

- "linear": trilinear, from the eight neighbouring texels;
- "cubic-v-ex" (written now, both orders): Catmull-Rom (the interpolating cubic of Keys,
  a = -1/2) along the viewer axis and bilinear in the plane, from 16 texels (four viewer
  slices); in the first and last viewer cells the node past the edge is the quadratic through
  the three edge nodes (`extrapolated_ends`, no extra fetches), so every cell reproduces
  quadratics in the warped viewer coordinate. The primary psi depends on the viewer smoothly
  but strongly (next to the horizon the sky shrinks into the escape cone like sqrt(v - 1));
  measured on the 64 MB order-1 mesh shipped for the trilinear table (5M paper-protocol
  samples): max 0.0449 -> 0.0259 deg, mean 0.0020 -> 0.00056 deg with the edge node repeated;
- "cubic-v" (read only, the encoding "flat1cv-rel2"): the same with the index past an edge
  clamped to the edge texel (CLAMP_TO_EDGE). Its end cells are only first-order accurate, and
  that is where the worst errors of its tables sat: far viewers (v = 850-1000, the last cell)
  looking behind the hole (order 2, 4 MB: max 0.0113 -> 0.018 deg against trilinear; with the
  ends extrapolated 0.0112, mean 0.00078 -> 0.00012 deg; order 1, 64 MB, bent base: 0.0139 ->
  0.0066 deg).
Cubic along the plane axes too (64 texels) made the max worse at 4 and 16 MB (overshoot next
to the mapping's singular points).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from . import geodesic, mesh
from .bvp import solve_nodes
from .mesh import Grid, MeshParams

# psi, gamma in radians, d coordinate time, e frequency ratio. An encoding says, per order, the
# plane mapping of the mesh (`bhlut.mesh.MAPPINGS`), what the psi channel holds (psi minus a
# known base, added back by the lookup: "flat" the flat-space psi (geodesic.flat_psi), "bent"
# that psi bent towards the escape cone near the horizon (geodesic.bent_psi), "shadow" the
# shadow's radius (geodesic.shadow_psi), "raw" nothing) and the interpolation
# (`INTERPOLATIONS`).
INTERPOLATIONS = ("linear", "cubic-v", "cubic-v-ex")
ENCODINGS = {   # the older ones are still read
    "flat1": {1: ("a1", "flat", "linear"), 2: ("a1", "raw", "linear")},
    "flat1-rel2": {1: ("a1", "flat", "linear"), 2: ("rel", "shadow", "linear")},
    "flat1cv-rel2": {1: ("a1", "flat", "cubic-v"), 2: ("rel", "shadow", "linear")},
    "bent1-rel2-cvx": {1: ("a1", "bent", "cubic-v-ex"), 2: ("rel", "shadow", "cubic-v-ex")},
}
ENCODING = "bent1-rel2-cvx"  # written


def layout(order: int, encoding: str = ENCODING) -> tuple:
    """(mapping, base, interpolation) of an order's texture in an encoding."""
    return ENCODINGS[encoding][order]


def base_psi(base: str, v, p, theta):
    """The base psi of samples (added to the interpolated channel)."""
    if base == "flat":
        return geodesic.flat_psi(v, p, theta)
    if base == "bent":
        return geodesic.bent_psi(v, geodesic.flat_psi(v, p, theta))
    if base == "shadow":
        return geodesic.shadow_psi(v)
    return jnp.zeros_like(v)


def base_at_nodes(base: str, v, p, theta, u, tc):
    """The base psi of nodes (`mesh.node_position` outputs): as `base_psi`, but the flat-space
    psi at the A.1 viewer edge u = 0 is its limit there (`flat_at_nodes`; "bent" bends that)."""
    if base == "flat":
        return flat_at_nodes(v, p, theta, u, tc)
    if base == "bent":
        return geodesic.bent_psi(v, flat_at_nodes(v, p, theta, u, tc))
    return base_psi(base, v, p, theta)


@dataclasses.dataclass
class Table:
    """Per ray order: a mesh (grid sizes and density) and its texels.

    `grid` and `params` are the mesh of every order that `meshes` does not list (a table built
    by one `build` call has one mesh; `Table.merge` joins tables of different meshes).
    """

    grid: Grid
    params: MeshParams
    data: dict  # order -> np.ndarray float32 (nv, nu, nt, 4)
    encoding: str = ENCODING
    info: dict = dataclasses.field(default_factory=dict)
    meshes: dict = dataclasses.field(default_factory=dict)  # order -> (Grid, MeshParams)

    _device: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)

    @property
    def orders(self) -> tuple:
        return tuple(sorted(self.data))

    def mapping(self, order: int) -> str:
        """The plane mapping of the order's mesh ("a1" or "rel", `bhlut.mesh`)."""
        return layout(order, self.encoding)[0]

    def base(self, order: int) -> str:
        """What the order's psi channel is stored minus ("flat", "shadow" or "raw")."""
        return layout(order, self.encoding)[1]

    def interpolation(self, order: int) -> str:
        """How the order's texels are interpolated (`INTERPOLATIONS`)."""
        return layout(order, self.encoding)[2]

    def values(self, order: int):
        """The order's texels with psi decoded (float64 (nv, nu, nt, 4)): the node values."""
        out = np.asarray(self.data[order], np.float64).copy()
        grid, params = self.mesh(order)
        if grid.nv == 1 and "viewer" in self.info:
            # a viewer slice (bhlut.viewer_slice): its nodes sit at exactly that v
            from .viewer_slice import slice_nodes

            v, p, theta, u, tc = (x[None] for x in slice_nodes(grid, params, self.info["viewer"],
                                                                self.mapping(order)))
        else:
            v, p, theta, u, tc = mesh.node_coords(grid, params, np.arange(grid.nv),
                                                  self.mapping(order))
        out[..., 0] += np.asarray(base_at_nodes(self.base(order), v, p, theta, u, tc))
        return out

    def mesh(self, order: int) -> tuple:
        """(Grid, MeshParams) of an order's texture."""
        return self.meshes.get(order, (self.grid, self.params))

    @staticmethod
    def merge(*tables) -> "Table":
        """One table holding the orders of several (each order keeps its own mesh)."""
        data, meshes, info = {}, {}, {}
        for t in tables:
            for o in t.orders:
                if o in data:
                    raise ValueError(f"order {o} is in more than one table")
                data[o], meshes[o] = t.data[o], t.mesh(o)
            info.update(t.info)
        encodings = {t.encoding for t in tables}
        if len(encodings) > 1:
            raise ValueError(f"cannot merge tables of encodings {sorted(encodings)}")
        first = meshes[min(meshes)]
        return Table(grid=first[0], params=first[1], data=data, info=info, meshes=meshes,
                     encoding=encodings.pop())

    def texture(self, order: int):
        """The order's texels as a JAX array, transferred once and kept."""
        if order not in self._device:
            self._device[order] = jnp.asarray(self.data[order])
        return self._device[order]

    def sample(self, v, p, theta, order: int):
        """Look up (psi, gamma, d, e) as the renderer does; float32 arrays."""
        if order not in self.data:
            raise ValueError(f"this table has no order {order} (it has {self.orders})")
        tex = self.texture(order)
        f32 = jnp.float32
        grid, params = self.mesh(order)
        return _sample(tex, jnp.asarray(v, f32), jnp.asarray(p, f32), jnp.asarray(theta, f32),
                       tuple(float(x) for x in params), grid, *layout(order, self.encoding))


def catmull_rom(f):
    """Catmull-Rom weights of the nodes i - 1, i, i + 1, i + 2 at fraction f of the cell
    [i, i + 1] (sum 1; f = 0 gives (0, 1, 0, 0))."""
    f2 = f * f
    f3 = f2 * f
    return (-0.5 * f3 + f2 - 0.5 * f, 1.5 * f3 - 2.5 * f2 + 1.0,
            -1.5 * f3 + 2.0 * f2 + 0.5 * f, 0.5 * f3 - 0.5 * f2)


def _axis(tc, n):
    """Lower texel index (unclamped) and fraction of texel-centred coordinates on n texels."""
    c = tc * n - 0.5
    i0 = jnp.floor(c)
    return i0.astype(jnp.int32), c - i0


def extrapolated_ends(vals, z0, nv):
    """Catmull-Rom's four values (viewer offsets -1, 0, 1, 2 from the cell's lower node z0,
    gathered with indices clamped to the edge) with the node past an edge replaced by the
    quadratic through the three nodes inside (3 f0 - 3 f1 + f2), for "cubic-v-ex": the end
    cells then reproduce quadratics too. Needs nv >= 3."""
    a, b, c, d = vals
    a = jnp.where(z0 == 0, 3.0 * (b - c) + d, a)
    d = jnp.where(z0 == nv - 2, 3.0 * (c - b) + a, d)
    return a, b, c, d


@functools.partial(jax.jit, static_argnames="interpolation")
def _interpolate(tex, tx, ty, tz, interpolation="linear"):
    """GL_LINEAR + CLAMP_TO_EDGE semantics with float32 weights, from texelFetch values; for
    "cubic-v" / "cubic-v-ex", Catmull-Rom along the viewer axis (tz) over four viewer slices
    (`INTERPOLATIONS`)."""
    nv, nu, nt, _ = tex.shape
    x0, fx = _axis(tx, nt)
    y0, fy = _axis(ty, nu)
    z0, fz = _axis(tz, nv)
    x0, x1 = jnp.clip(x0, 0, nt - 1), jnp.clip(x0 + 1, 0, nt - 1)
    y0, y1 = jnp.clip(y0, 0, nu - 1), jnp.clip(y0 + 1, 0, nu - 1)

    def plane(z):
        z = jnp.clip(z, 0, nv - 1)
        c0 = tex[z, y0, x0] * (1 - fx)[..., None] + tex[z, y0, x1] * fx[..., None]
        c1 = tex[z, y1, x0] * (1 - fx)[..., None] + tex[z, y1, x1] * fx[..., None]
        return c0 * (1 - fy)[..., None] + c1 * fy[..., None]

    if interpolation == "cubic-v-ex" and nv > 2:
        c = tz * nv - 0.5   # (as _axis; the cell's lower node clamped to nv - 2, f to [0, 1])
        z0 = jnp.clip(z0, 0, nv - 2)
        fz = jnp.clip(c - z0, 0.0, 1.0)
        w = catmull_rom(fz)
        vals = extrapolated_ends([plane(z0 + (k - 1)) for k in range(4)], z0[..., None], nv)
        return sum(vals[k] * w[k][..., None] for k in range(4))
    if interpolation != "linear" and nv > 1:   # (a viewer slice is bilinear either way)
        w = catmull_rom(fz)
        return sum(plane(z0 + (k - 1)) * w[k][..., None] for k in range(4))
    return plane(z0) * (1 - fz)[..., None] + plane(z0 + 1) * fz[..., None]


def _sample(tex, v, p, theta, params, grid, mapping, base, interpolation):
    tz, ty, tx = mesh.texcoord(v, p, theta, MeshParams(*params), grid, mapping)
    out = _interpolate(tex, tx, ty, tz, interpolation=interpolation)
    psi = out[..., 0] + base_psi(base, v, p, theta)
    return psi, out[..., 1], out[..., 2], geodesic.redshift(v, p)


def flat_at_nodes(v, p, theta, u, tc):
    """Flat-space psi of nodes; at the viewer edge (u = 0) its limit pi - theta_c."""
    edge = u == 0  # (the vertex is the viewer there: keep atan2(0, 0) out of derivatives)
    return jnp.where(edge, jnp.pi - tc, geodesic.flat_psi(v, jnp.where(edge, 2.0 * v, p), theta))


def split_for_memory(memory_bytes: int) -> Grid:
    """Default split 2^i x 2^j x 2^k of a per-order memory (16 bytes a node)."""
    n = int(round(math.log2(memory_bytes / 16)))
    if 16 * 2**n != memory_bytes:
        raise ValueError(f"memory must be 16 bytes times a power of two, got {memory_bytes}")
    if n < 9:
        raise ValueError(f"memory must be at least 8 KB, got {memory_bytes} bytes")
    i = max(3, round(n / 4))
    j = (n - i) // 2
    k = n - i - j
    return Grid(2**i, 2**j, 2**k)


def _node_values(v, p, theta, u, tc, order, steps, dtype, encoding=ENCODING):
    """(values (n, 4) float32, converged (n,)) of a chunk of nodes (`mesh.node_position`
    outputs of the order's mapping in `encoding`)."""
    mapping, base, _ = layout(order, encoding)
    sol = solve_nodes(v.ravel(), p.ravel(), theta.ravel(), order, steps=steps, dtype=dtype)
    vals = np.stack([np.asarray(x, np.float32) for x in sol[:4]], axis=-1)
    ok = np.asarray(sol.converged)
    psi = np.array(sol.psi, np.float64)
    if order == 1 and mapping == "a1":
        # u = 0 is the viewer itself: the limit along the A.1 circle (geodesic.viewer_limit),
        # d -> 0, e -> 1.
        at_viewer = np.asarray(u).ravel() == 0.0
        lim = np.asarray(geodesic.viewer_limit(np.asarray(v, np.float64).ravel()[at_viewer],
                                               np.asarray(tc, np.float64).ravel()[at_viewer]))
        vals[at_viewer] = np.stack([lim, lim, 0 * lim, 1 + 0 * lim], -1).astype(np.float32)
        ok = ok | at_viewer
        psi[at_viewer] = lim
    # stored minus the base (ENCODINGS), formed in float64 before rounding
    off = np.asarray(base_at_nodes(base, *(np.asarray(a, np.float64).ravel()
                                           for a in (v, p, theta, u, tc))))
    vals[:, 0] = (psi - off).astype(np.float32)
    return vals, ok


def build_orders(meshes, *, steps: int = 64, progress: bool = True) -> Table:
    """One table of several orders, each built on its own mesh ({order: (Grid, MeshParams)});
    `info["build_seconds"]` is the sum over the orders."""
    parts = [build(g, prm, (o,), steps=steps, progress=progress)
             for o, (g, prm) in sorted(meshes.items())]
    table = Table.merge(*parts)
    table.info["build_seconds"] = sum(t.info["build_seconds"] for t in parts)
    return table


def build(grid: Grid, params: MeshParams = MeshParams(), orders=(1, 2), *, steps: int = 64,
          dtype: str = "float64", chunk_nodes: int = 1 << 20, progress: bool = True,
          devices=None) -> Table:
    """Solve every node of the mesh for the given ray orders.

    **Arguments:**
    - `grid`, `params`: mesh sizes and density.
    - `orders`: ray orders to build.
    - `steps`, `dtype`: RK4 steps and precision of the solver. float64 by default: next to a
      viewer near the horizon, rounding a node's (v, p, theta) to float32 alone moves psi by
      up to 0.03 deg, while in the mesh's own coordinates the node is well defined.
    - `chunk_nodes`: nodes solved at once (bounds memory: about 1 KB of work space a node).
    - `progress`: show a progress bar (tqdm) on stderr.
    - `devices`: JAX devices to shard each chunk over (default: all).

    **Returns:** a `Table`. Raises `RuntimeError` if any node fails to converge.
    """
    from tqdm import tqdm

    devices = list(jax.devices() if devices is None else devices)
    sharding = None
    if len(devices) > 1:
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        sharding = NamedSharding(Mesh(np.array(devices), ("nodes",)), PartitionSpec("nodes"))
    per_slice = grid.nu * grid.nt
    slices = max(1, min(grid.nv, chunk_nodes // per_slice))
    data = {}
    t0 = time.perf_counter()
    bar = tqdm(total=grid.nodes * len(orders), unit="node", unit_scale=True, disable=not progress,
               desc="build")
    for order in orders:
        out = np.empty((grid.nv, grid.nu, grid.nt, 4), np.float32)
        for start in range(0, grid.nv, slices):
            iv = np.arange(start, min(grid.nv, start + slices))
            v, p, theta, u, tc = mesh.node_coords(grid, params, iv, layout(order)[0])
            if sharding is not None and v.size % len(devices) == 0:
                v, p, theta = (jax.device_put(x.ravel(), sharding) for x in (v, p, theta))
            vals, ok = _node_values(v, p, theta, u, tc, order, steps, dtype)
            if not ok.all():
                bad = int(np.sum(~ok))
                raise RuntimeError(f"{bad} table nodes did not converge (order {order})")
            out[iv] = vals.reshape(len(iv), grid.nu, grid.nt, 4)
            bar.update(vals.shape[0])
        data[order] = out
    bar.close()
    info = {"build_seconds": time.perf_counter() - t0, "steps": steps, "dtype": dtype,
            "devices": len(devices)}
    return Table(grid=grid, params=params, data=data, info=info)
