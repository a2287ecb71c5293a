"""The lookup table: build (chunked, sharded over JAX devices) and the renderer's lookup path.

A table holds, per ray order, a `Layer` (its typed layout: mapping, psi base and
interpolation from the registry `bhlut.encoding`, grid, mesh density and viewer range) and
float32 RGBA nodes (psi minus the base, gamma, d, e), array shape (nv, nu, nt, 4): in OpenGL
terms a 3D texture of width nt (theta_c or theta axis), height nu (u or y axis) and depth nv
(viewer axis), 16 bytes a node. One type serves every shape: a full 3D table (viewer range
(V_LO, R_MAX)), a slab over a narrower range of viewer distances, and a single viewer slice
(nv = 1, the range one radius). Building is `bhlut.build`; files `bhlut.fileformat`.

`Table.sample` is exactly what the shader in `renderer/shaders/bhlut_lookup.glsl` does (e in
closed form from the radii, see `geodesic.redshift`; psi, gamma, d from the texture): the same
float32 forward map, texel-centred coordinates clamped to the edge texels, and interpolation
from texelFetch values with float32 weights (not the fixed-function filter, whose weights are
quantised to 8 bits on many GPUs; on llvmpipe they are float, which `tests/test_glsl.py`
measures), of one of three kinds (`bhlut.encoding.Interpolation`, chosen per layer):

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

import jax
import jax.numpy as jnp
import numpy as np

from . import geodesic, mesh
from .encoding import ENCODING, ENCODINGS, Base, Interpolation, Mapping, preset
from .mesh import FULL_VIEWER, Grid, MeshParams
from .parsing import ORDERS, is_power_of_two

SHAPES = ("3d", "slab", "slice")


@dataclasses.dataclass(frozen=True)
class Layer:
    """The typed layout of one ray order's texture.

    **Fields:**
    - `order`: 1 (primary rays) or 2 (secondary);
    - `grid`, `params`: texture sizes (powers of two; nv = 1 for a viewer slice) and mesh density;
    - `mapping`, `base`, `interpolation`: the registry's choices (`bhlut.encoding`; names are
      parsed, an unknown one raises `ValueError` naming it);
    - `viewer`: (lo, hi), the viewer radii the viewer axis spans, log(v - 1) between them: the
      whole range (V_LO, R_MAX) for a 3D table, a narrower one for a slab, one radius (lo = hi,
      nv = 1) for a viewer slice.
    """

    order: int
    grid: Grid
    params: MeshParams
    mapping: Mapping
    base: Base
    interpolation: Interpolation
    viewer: tuple = FULL_VIEWER

    def __post_init__(self):
        if self.order not in ORDERS:
            raise ValueError(f"a layer's order must be 1 or 2, got {self.order!r}")
        grid = Grid(*(int(n) for n in self.grid))
        if any(not is_power_of_two(n) for n in grid) or grid.nu < 2 or grid.nt < 2:
            raise ValueError(f"grid sizes must be powers of two (nu, nt >= 2), got {tuple(grid)}")
        params = MeshParams(*(float(x) for x in self.params))
        viewer = mesh.check_viewer(self.viewer)
        if (grid.nv == 1) != (viewer[0] == viewer[1]):
            raise ValueError(f"a viewer slice has nv = 1 and one viewer radius, a 3D table or "
                             f"slab nv > 1 and a range; got nv = {grid.nv}, range {viewer}")
        for name, value in (("grid", grid), ("params", params), ("viewer", viewer),
                            ("mapping", Mapping.parse(self.mapping)),
                            ("base", Base.parse(self.base)),
                            ("interpolation", Interpolation.parse(self.interpolation))):
            object.__setattr__(self, name, value)

    @classmethod
    def of(cls, order: int, grid, params=MeshParams(), encoding: str = ENCODING,
           viewer=FULL_VIEWER) -> "Layer":
        """The layer of an order in a preset encoding (`bhlut.encoding.ENCODINGS`)."""
        return cls(order, grid, params, *preset(order, encoding), viewer=viewer)

    @property
    def shape(self) -> str:
        """"3d" (the whole viewer range), "slab" (a narrower one) or "slice" (one radius)."""
        if self.grid.nv == 1:
            return "slice"
        return "3d" if self.viewer == FULL_VIEWER else "slab"

    def describe(self) -> dict:
        """The layer as plain data (the file header's layer entry, the store's key)."""
        g = self.grid
        return {"order": self.order, "grid": {"nv": g.nv, "nu": g.nu, "nt": g.nt},
                "mesh": {k: float(x) for k, x in self.params._asdict().items()},
                "mapping": self.mapping.value, "base": self.base.value,
                "interpolation": self.interpolation.value, "viewer": list(self.viewer)}

    def with_grid(self, grid, viewer=None) -> "Layer":
        """The same layout on another grid (and viewer range)."""
        return dataclasses.replace(self, grid=Grid(*grid),
                                   viewer=self.viewer if viewer is None else viewer)

    def nodes(self, iv):
        """(v, p, theta, u, theta_c) of every node in viewer slice(s) `iv` (float64)."""
        return mesh.node_coords(self.grid, self.params, iv, self.mapping, self.viewer)

    def texcoord(self, v, p, theta):
        """Texture coordinates (viewer, plane 1, plane 2) of samples (`mesh.texcoord`)."""
        return mesh.texcoord(v, p, theta, self.params, self.grid, self.mapping, self.viewer)


def encoding_of(layers) -> str | None:
    """The preset whose choices all `layers` have (None if there is none)."""
    for name in (ENCODING, *ENCODINGS):
        if all(preset(lay.order, name) == (lay.mapping, lay.base, lay.interpolation)
               for lay in layers):
            return name
    return None


@dataclasses.dataclass
class Table:
    """Per ray order: a `Layer` (typed layout) and its texels (float32 (nv, nu, nt, 4))."""

    layers: dict   # order -> Layer
    data: dict     # order -> np.ndarray float32 (nv, nu, nt, 4)
    info: dict = dataclasses.field(default_factory=dict)

    _device: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        if set(self.layers) != set(self.data) or not self.layers:
            raise ValueError(f"a table needs texels for each layer: layers {sorted(self.layers)}"
                             f", data {sorted(self.data)}")
        for o, lay in self.layers.items():
            if lay.order != o:
                raise ValueError(f"layer of order {lay.order} filed under order {o}")
            shape = tuple(np.shape(self.data[o]))
            if shape != (*lay.grid, 4):
                raise ValueError(f"order {o}: texels of shape {shape}, the layer's grid is "
                                 f"{tuple(lay.grid)}")

    @classmethod
    def of(cls, grid, params, data: dict, *, encoding: str = ENCODING, viewer=FULL_VIEWER,
           info=None) -> "Table":
        """A table of one mesh for every order of `data`, in a preset encoding."""
        layers = {o: Layer.of(o, grid, params, encoding, viewer) for o in data}
        return cls(layers, dict(data), dict(info or {}))

    @property
    def orders(self) -> tuple:
        return tuple(sorted(self.data))

    def layer(self, order: int) -> Layer:
        """The order's `Layer`; ValueError if the table has none."""
        if order not in self.layers:
            raise ValueError(f"this table has no order {order} (it has {self.orders})")
        return self.layers[order]

    def mesh(self, order: int) -> tuple:
        """(Grid, MeshParams) of an order's texture."""
        lay = self.layer(order)
        return lay.grid, lay.params

    @property
    def encoding(self) -> str | None:
        """The preset all layers are written in (None if they match none)."""
        return encoding_of(self.layers.values())

    @property
    def shape(self) -> str:
        """"3d", "slab", "slice" (of the first order's layer; "mixed" if the layers differ)."""
        shapes = {lay.shape for lay in self.layers.values()}
        return shapes.pop() if len(shapes) == 1 else "mixed"

    def values(self, order: int):
        """The order's texels with psi decoded (float64 (nv, nu, nt, 4)): the node values."""
        lay = self.layer(order)
        out = np.asarray(self.data[order], np.float64).copy()
        v, p, theta, u, theta_c = lay.nodes(np.arange(lay.grid.nv))
        out[..., 0] += np.asarray(lay.base.at_nodes(v, p, theta, u, theta_c))
        return out

    @staticmethod
    def merge(*tables) -> "Table":
        """One table holding the orders of several (each order keeps its own layer)."""
        data, layers, info = {}, {}, {}
        for t in tables:
            for o in t.orders:
                if o in data:
                    raise ValueError(f"order {o} is in more than one table")
                data[o], layers[o] = t.data[o], t.layers[o]
            info.update(t.info)
        return Table(layers, data, info)

    def texture(self, order: int):
        """The order's texels as a JAX array, transferred once and kept."""
        if order not in self._device:
            self._device[order] = jnp.asarray(self.data[order])
        return self._device[order]

    def sample(self, v, p, theta, order: int):
        """Look up (psi, gamma, d, e) as the renderer does; float32 arrays."""
        lay = self.layer(order)
        f32 = jnp.float32
        return _sample(self.texture(order), jnp.asarray(v, f32), jnp.asarray(p, f32),
                       jnp.asarray(theta, f32), lay)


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
def _interpolate(tex, tx, ty, tz, interpolation=Interpolation.LINEAR):
    """GL_LINEAR + CLAMP_TO_EDGE semantics with float32 weights, from texelFetch values; for
    "cubic-v" / "cubic-v-ex", Catmull-Rom along the viewer axis (tz) over four viewer slices
    (`bhlut.encoding.Interpolation`)."""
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

    if interpolation is Interpolation.CUBIC_V_EX and nv > 2:
        c = tz * nv - 0.5   # (as _axis; the cell's lower node clamped to nv - 2, f to [0, 1])
        z0 = jnp.clip(z0, 0, nv - 2)
        fz = jnp.clip(c - z0, 0.0, 1.0)
        w = catmull_rom(fz)
        vals = extrapolated_ends([plane(z0 + (k - 1)) for k in range(4)], z0[..., None], nv)
        return sum(vals[k] * w[k][..., None] for k in range(4))
    if interpolation.viewer_cubic and nv > 1:   # (a viewer slice is bilinear either way)
        w = catmull_rom(fz)
        return sum(plane(z0 + (k - 1)) * w[k][..., None] for k in range(4))
    return plane(z0) * (1 - fz)[..., None] + plane(z0 + 1) * fz[..., None]


def _sample(tex, v, p, theta, layer: Layer):
    tz, ty, tx = layer.texcoord(v, p, theta)
    out = _interpolate(tex, tx, ty, tz, interpolation=layer.interpolation)
    psi = out[..., 0] + layer.base.psi(v, p, theta)
    return psi, out[..., 1], out[..., 2], geodesic.redshift(v, p)
