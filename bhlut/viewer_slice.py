"""A table for one viewer distance: the (u, theta_c) slice of each order's mesh solved at
exactly that v.

A renderer whose viewer stays put needs no interpolation along the viewer axis, which is where
much of a 3D table's error sits near the axis behind the hole (the Einstein ring): at 4 MB
(32 viewer nodes) psi there is off by about 0.07 deg at v = 10-30. A slice has nv = 1 (the
lookup's viewer coordinate then always lands on its single node, in JAX and GLSL alike) and
can afford a finer (u, theta_c) grid than the 3D table: `refine` doubles both axes per step.
"""

from __future__ import annotations

import time

import jax.numpy as jnp
import numpy as np

from . import mesh
from .mesh import Grid
from .table import ENCODING, Table, _node_values, layout


def slice_nodes(grid: Grid, params, v: float, mapping: str = "a1"):
    """(v, p, theta, u, theta_c) of the (nu, nt) nodes of `params`' mesh at viewer radius v
    (`mesh.node_position`'s outputs for the "rel" mapping)."""
    l01 = (np.log(max(v - 1.0, mesh.V_LO - 1.0)) - mesh.L_LO) / (mesh.L_HI - mesh.L_LO)

    b = mesh.axis_unit(jnp.arange(grid.nu)[:, None], grid.nu, params, "u")
    c = mesh.axis_unit(jnp.arange(grid.nt)[None, :], grid.nt, params, "t")
    a = jnp.full(jnp.broadcast_shapes(b.shape, c.shape), l01, jnp.float64)
    b, c = jnp.broadcast_arrays(b, c)
    vv, p, theta = mesh.from_unit(a, b, c, mapping=mapping)
    vv = jnp.full_like(vv, v)   # exactly v (from_unit's exp/log round trip may move it)
    return vv, p, theta, b, c * jnp.pi


def at_viewer(meshes, v: float, *, refine: int = 2, steps: int = 64,
              dtype: str = "float64", encoding: str = ENCODING) -> Table:
    """A Table with nv = 1 for each order of `meshes` ({order: (Grid, MeshParams)}, e.g. from
    `Table.mesh`), solved at viewer radius v on the same (u, theta_c) density, each axis
    2**refine times finer (refine = 2, the default: 512 x 256 for the 4 MB meshes, measured
    at v = 20 over 20,000 points: psi max 0.0047 deg order 1, 0.0072 deg order 2, against 0.085
    and 0.11 deg for the 4 MB 3D table), in `encoding` (that of the meshes' table)."""
    if not (1.0 + 1e-4 < v <= 1000.0):
        raise ValueError(f"viewer radius must be in (1.0001, 1000], got {v:g}")
    if not (0 <= refine <= 3):
        raise ValueError(f"refine must be in [0, 3], got {refine}")
    t0 = time.perf_counter()
    parts = []
    for order, (g, params) in sorted(meshes.items()):
        sg = Grid(1, g.nu << refine, g.nt << refine)
        vv, p, theta, u, tc = slice_nodes(sg, params, float(v), layout(order, encoding)[0])
        vals, ok = _node_values(vv, p, theta, u, tc, order, steps, dtype, encoding)
        if not ok.all():
            raise RuntimeError(f"{int(np.sum(~ok))} slice nodes did not converge (order {order})")
        parts.append(Table(grid=sg, params=params, data={order: vals.reshape(1, sg.nu, sg.nt, 4)},
                           info={}, encoding=encoding))
    out = Table.merge(*parts)
    out.info = {"build_seconds": time.perf_counter() - t0, "steps": steps, "dtype": dtype,
                "viewer": float(v), "refine": refine}
    return out
