"""The lookup table: build (chunked, sharded over JAX devices) and the renderer's lookup path.

A table holds, per ray order, float32 RGBA nodes (psi, gamma, d, e) on the mesh of
`bhlut.mesh`, array shape (nv, nu, nt, 4): in OpenGL terms a 3D texture of width nt
(theta_c axis), height nu (u axis) and depth nv (viewer axis), 16 bytes a node.

`Table.sample` is exactly what the shader in `renderer/shaders/bhlut_lookup.glsl` does (e in
closed form from the radii, see `geodesic.redshift`; psi, gamma, d from the texture): the same
float32 forward map, texel-centred coordinates clamped to the edge texels, and trilinear
interpolation from the eight neighbouring texels with float32 weights (texelFetch, not the
fixed-function filter, whose weights are quantised to 8 bits on many GPUs and on llvmpipe; see
`benchmarks/results/filtering.md`).
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from . import geodesic, mesh
from .bvp import solve_nodes
from .mesh import Grid, MeshParams

# psi, gamma in radians, d coordinate time, e frequency ratio; the order-1 psi channel holds psi
# minus its flat-space value (geodesic.flat_psi), added back by the lookup
ENCODING = "flat1"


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

    def flat(self, order: int) -> bool:
        """Whether the order's psi channel is stored minus the flat-space psi."""
        return self.encoding == "flat1" and order == 1

    def values(self, order: int):
        """The order's texels with psi decoded (float64 (nv, nu, nt, 4)): the node values."""
        out = np.asarray(self.data[order], np.float64).copy()
        if self.flat(order):
            grid, params = self.mesh(order)
            v, p, theta, u, tc = mesh.node_coords(grid, params, np.arange(grid.nv))
            out[..., 0] += np.asarray(flat_at_nodes(v, p, theta, u, tc))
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
        first = meshes[min(meshes)]
        return Table(grid=first[0], params=first[1], data=data, info=info, meshes=meshes)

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
                       tuple(float(x) for x in params), grid, self.flat(order))


@jax.jit
def _trilinear(tex, tx, ty, tz):
    """GL_LINEAR + CLAMP_TO_EDGE semantics with float32 weights, from texelFetch values."""
    nv, nu, nt, _ = tex.shape

    def axis(tc, n):
        c = tc * n - 0.5
        i0 = jnp.floor(c)
        f = c - i0
        i0 = i0.astype(jnp.int32)
        return jnp.clip(i0, 0, n - 1), jnp.clip(i0 + 1, 0, n - 1), f

    x0, x1, fx = axis(tx, nt)
    y0, y1, fy = axis(ty, nu)
    z0, z1, fz = axis(tz, nv)

    def at(z, y, x):
        return tex[z, y, x]

    c00 = at(z0, y0, x0) * (1 - fx)[..., None] + at(z0, y0, x1) * fx[..., None]
    c01 = at(z0, y1, x0) * (1 - fx)[..., None] + at(z0, y1, x1) * fx[..., None]
    c10 = at(z1, y0, x0) * (1 - fx)[..., None] + at(z1, y0, x1) * fx[..., None]
    c11 = at(z1, y1, x0) * (1 - fx)[..., None] + at(z1, y1, x1) * fx[..., None]
    c0 = c00 * (1 - fy)[..., None] + c01 * fy[..., None]
    c1 = c10 * (1 - fy)[..., None] + c11 * fy[..., None]
    return c0 * (1 - fz)[..., None] + c1 * fz[..., None]


def _sample(tex, v, p, theta, params, grid, flat):
    tz, ty, tx = mesh.texcoord(v, p, theta, MeshParams(*params), grid)
    out = _trilinear(tex, tx, ty, tz)
    psi = out[..., 0] + geodesic.flat_psi(v, p, theta) if flat else out[..., 0]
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


def _node_values(v, p, theta, u, tc, order, steps, dtype):
    """(values (n, 4) float32, converged (n,)) of a chunk of nodes."""
    sol = solve_nodes(v.ravel(), p.ravel(), theta.ravel(), order, steps=steps, dtype=dtype)
    vals = np.stack([np.asarray(x, np.float32) for x in sol[:4]], axis=-1)
    ok = np.asarray(sol.converged)
    if order == 1:
        # u = 0 is the viewer itself: the limit along the A.1 circle (geodesic.viewer_limit),
        # d -> 0, e -> 1.
        at_viewer = np.asarray(u).ravel() == 0.0
        lim = np.asarray(geodesic.viewer_limit(np.asarray(v, np.float64).ravel()[at_viewer],
                                               np.asarray(tc, np.float64).ravel()[at_viewer]))
        vals[at_viewer] = np.stack([lim, lim, 0 * lim, 1 + 0 * lim], -1).astype(np.float32)
        ok = ok | at_viewer
        # stored minus the flat-space psi (ENCODING), formed in float64 before rounding
        psi = np.array(sol.psi, np.float64)
        psi[at_viewer] = lim
        flat = np.asarray(flat_at_nodes(*(np.asarray(a, np.float64).ravel()
                                            for a in (v, p, theta, u, tc))))
        vals[:, 0] = (psi - flat).astype(np.float32)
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
            v, p, theta, u, tc = mesh.node_coords(grid, params, iv)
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
