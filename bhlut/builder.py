"""Building tables: every node of a table's layers solved by the float64 ray solver.

One function builds every shape (`build_layers`: 3D tables, slabs, viewer slices); `build`
(one mesh for every order of a preset encoding), `build_orders` (each order on its own mesh)
and `at_viewer` (the viewer slices of a table's layers) are the common cases. Chunked over
viewer slices and sharded over JAX devices; across processes and hosts (JAX's multi-process
runtime: `bhlut.multiprocess`) each process solves every n-th chunk and the chunks are gathered
to all (CPU collectives through gloo), so a table built by n processes is the one built by one.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from . import geodesic, multiprocess
from .bvp import solve_nodes
from .encoding import ENCODING, Mapping
from .mesh import FULL_VIEWER, Grid, MeshParams
from .table import Layer, Table

SLICE_REFINE = 2   # a viewer slice's plane axes are 2**refine times its table's

# (compiled whole: op by op each operation of a new shape is a compilation of its own)
_base_at_nodes = jax.jit(lambda base, *nodes: base.at_nodes(*nodes), static_argnums=0)


def node_values(layer: Layer, v, p, theta, u, theta_c, steps: int, dtype: str):
    """(values (n, 4) float32, converged (n,)) of a chunk of the layer's nodes (`Layer.nodes`
    outputs), psi stored minus the layer's base (formed in float64 before rounding)."""
    sol = solve_nodes(v.ravel(), p.ravel(), theta.ravel(), layer.order, steps=steps,
                      dtype=dtype)
    vals = np.stack([np.asarray(x, np.float32) for x in sol[:4]], axis=-1)
    ok = np.asarray(sol.converged)
    psi = np.array(sol.psi, np.float64)
    if layer.order == 1 and layer.mapping is Mapping.A1:
        # u = 0 is the viewer itself: the limit along the A.1 circle (geodesic.viewer_limit),
        # d -> 0, e -> 1.
        at_viewer = np.asarray(u).ravel() == 0.0
        lim = np.asarray(geodesic.viewer_limit(np.asarray(v, np.float64).ravel()[at_viewer],
                                               np.asarray(theta_c, np.float64).ravel()[at_viewer]))
        vals[at_viewer] = np.stack([lim, lim, 0 * lim, 1 + 0 * lim], -1).astype(np.float32)
        ok = ok | at_viewer
        psi[at_viewer] = lim
    off = np.asarray(_base_at_nodes(layer.base, *(jnp.asarray(a, jnp.float64).ravel()
                                                  for a in (v, p, theta, u, theta_c))))
    vals[:, 0] = (psi - off).astype(np.float32)
    return vals, ok


def build_layers(layers, *, steps: int = 64, dtype: str = "float64",
                 chunk_nodes: int = 1 << 20, progress: bool = True, devices=None,
                 desc: str = "build") -> Table:
    """Solve every node of each `Layer` (any shape).

    **Arguments:**
    - `layers`: the layers, one per order.
    - `steps`, `dtype`: RK4 steps and precision of the solver. float64 by default: next to a
      viewer near the horizon, rounding a node's (v, p, theta) to float32 alone moves psi by
      up to 0.03 deg, while in the mesh's own coordinates the node is well defined.
    - `chunk_nodes`: nodes solved at once (bounds memory: about 1 KB of work space a node).
    - `progress`: show a progress bar (tqdm) on stderr.
    - `devices`: JAX devices of this process to shard each chunk over (default: all local).
      Under `jax.distributed` (more than one process) each process solves every n-th chunk
      and every process returns the whole table.

    **Returns:** a `Table` (`info`: build_seconds, steps, dtype, devices). Raises
    `RuntimeError` if any node fails to converge.
    """
    from tqdm import tqdm

    layers = list(layers)
    devices = list(jax.local_devices() if devices is None else devices)
    n_proc = multiprocess.share()[0]
    sharding = None
    if len(devices) > 1:
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        sharding = NamedSharding(Mesh(np.array(devices), ("nodes",)), PartitionSpec("nodes"))
    data = {}
    t0 = time.perf_counter()
    bar = tqdm(total=sum(lay.grid.nodes for lay in layers), unit="node", unit_scale=True,
               disable=not progress, desc=desc)
    for lay in layers:
        grid = lay.grid
        slices = max(1, min(grid.nv, chunk_nodes // (grid.nu * grid.nt)))
        if n_proc > 1:   # at least one chunk a process, so that every process has work
            slices = max(1, min(slices, -(-grid.nv // n_proc)))
        out = np.zeros((grid.nv, grid.nu, grid.nt, 4), np.float32)
        failed = 0
        for chunk, start in enumerate(range(0, grid.nv, slices)):
            iv = np.arange(start, min(grid.nv, start + slices))
            if not multiprocess.mine(chunk):
                bar.update(iv.size * grid.nu * grid.nt)
                continue
            v, p, theta, u, theta_c = lay.nodes(iv)
            if sharding is not None and v.size % len(devices) == 0:
                v, p, theta = (jax.device_put(x.ravel(), sharding) for x in (v, p, theta))
            vals, ok = node_values(lay, v, p, theta, u, theta_c, steps, dtype)
            failed += int(np.sum(~ok))
            out[iv] = vals.reshape(len(iv), grid.nu, grid.nt, 4)
            bar.update(vals.shape[0])
        out = multiprocess.gather_chunks(out, np.arange(grid.nv) // slices)
        failed = int(multiprocess.gather(np.int64(failed)).sum())
        if failed:
            raise RuntimeError(f"{failed} table nodes did not converge (order {lay.order})")
        data[lay.order] = out
    bar.close()
    info = {"build_seconds": time.perf_counter() - t0, "steps": steps, "dtype": dtype,
            "devices": len(devices), "processes": n_proc}
    return Table({lay.order: lay for lay in layers}, data, info)


def build(grid: Grid, params: MeshParams = MeshParams(), orders=(1, 2), *,
          encoding: str = ENCODING, viewer=FULL_VIEWER, **kw) -> Table:
    """A table of one mesh (`grid`, `params`) for every order, in a preset encoding, over a
    viewer range (the whole one by default); keywords as `build_layers`."""
    return build_layers([Layer.of(o, grid, params, encoding, viewer) for o in orders], **kw)


def build_orders(meshes, *, encoding: str = ENCODING, **kw) -> Table:
    """One 3D table of several orders, each on its own mesh ({order: (Grid, MeshParams)})."""
    return build_layers([Layer.of(o, g, prm, encoding) for o, (g, prm) in sorted(meshes.items())],
                        **kw)


def slice_layers(layers, v: float, refine: int = SLICE_REFINE) -> list:
    """The viewer-slice layers at radius v of `layers` (a table's): the same mapping, base,
    interpolation and plane density, each plane axis 2**refine times finer."""
    if not (0 <= refine <= 3):
        raise ValueError(f"refine must be in [0, 3], got {refine}")
    v = float(v)
    if not (FULL_VIEWER[0] < v <= FULL_VIEWER[1]):
        raise ValueError(f"viewer radius must be in ({FULL_VIEWER[0]:g}, {FULL_VIEWER[1]:g}], "
                         f"got {v:g}")
    return [lay.with_grid((1, lay.grid.nu << refine, lay.grid.nt << refine), (v, v))
            for lay in layers]


def at_viewer(layers, v: float, *, refine: int = SLICE_REFINE, **kw) -> Table:
    """A viewer slice (nv = 1) of `layers` at radius v (`slice_layers`; refine = 2, the
    default: 512 x 256 for the 4 MB meshes, measured at v = 20 over 20,000 points: psi max
    0.0047 deg order 1, 0.0072 deg order 2, against 0.085 and 0.11 deg for the 4 MB 3D
    table); keywords as `build_layers`. A renderer whose viewer stays put needs no
    interpolation along the viewer axis, which is where much of a 3D table's error sits near
    the axis behind the hole (the Einstein ring)."""
    table = build_layers(slice_layers(layers, v, refine), desc="slice", **kw)
    table.info.update(viewer=float(v), refine=refine)
    return table
