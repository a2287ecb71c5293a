"""The optimisation objective: max |psi error| through the real lookup, and its smooth surrogate.

**Real objective** (`lookup_errors`): the table is built at the mesh, and every sample is looked
up by `Table.sample` (the shader's float32 path) and compared with the float64 truth; the
objective is the maximum over the samples (5 million in the paper's protocol).

**Surrogate, for gradient steps** (`surrogate`): the interpolated psi at a sample is a function
of the mesh parameters through (a) the interpolation weights (functions of the sample's warped
coordinates) and (b) the values of the nodes the interpolation reads (the cell's eight corners;
16 for "cubic-v" and "cubic-v-ex" of `bhlut.table`: four viewer slices, in the end cells of
"cubic-v-ex" one of them replaced by the quadratic through the three others), which move with
the nodes. (b) is differentiated through the implicit function theorem (`implicit.refined_psi`:
one Newton step from the table's value at the moved node), so no iterative solve is
differentiated and no node is re-solved. The cell indices are piecewise constant in the
parameters, so the gradient is exact almost everywhere. The
max over an *active set* of samples (the worst ones of the last real evaluation, accumulated, as
in an exchange method for minimax problems) is smoothed to a log-sum-exp.

Why this and not an analytic error model from psi's second derivatives: the worst errors of
this mesh sit at singular points (the point at infinity u = 1/2, theta_c = 0; the near-horizon
viewer slices), where psi is not smooth on the scale of a texel and a curvature model is wrong
by orders of magnitude; differentiating the actual lookup is exact there too.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .. import geodesic, mesh
from ..mesh import Grid, MeshParams
from ..encoding import Interpolation, Mapping
from ..table import catmull_rom, extrapolated_ends
from .implicit import refined_psi

# Parameters the optimiser moves, and how each is kept in range: centres through a logistic,
# strengths through exp. u_c and t_c stay fixed: on the A.1 mapping (order 1) at 1/2 and 0, the
# point at infinity, the singular point where all far directions meet and the density must
# peak; on the "rel" mapping (order 2) at 0 and 1, the hole's boundary (for far viewers the
# whole hole sits next to y = 0) and the axis behind the hole (the Einstein ring). On A.1 the u
# axis also has a second peak, weight u_w and strength u_k2 free, centre u_c2 = 1 fixed (the
# hole's boundary, where the primary images of vertices next to the hole crowd at the shadow's
# edge); and the theta_c axis a uniform floor, weight t_w free (t_k2 = 0: the second "peak" is
# the identity; its strength stays out, the warp having no derivative in k at k = 0). Measured,
# a second peak on any "rel" axis made the order-2 max worse (4 MB: 0.0113 -> 0.013-0.017 deg),
# so order 2 has none.
FREE = ("v_c", "v_k", "u_k", "t_k")
FREE1 = FREE + ("u_w", "u_k2", "t_w")


def free_params(order: int) -> tuple:
    """The MeshParams fields the optimiser moves for an order."""
    return FREE1 if order == 1 else FREE


def _bounded(name: str) -> bool:
    """Centres and weights live in (0, 1) (logistic); strengths in (0, inf) (exp)."""
    return name.endswith("_c") or name.endswith("_w")


def to_vector(params: MeshParams, free=FREE):
    out = []
    for name in free:
        x = float(getattr(params, name))
        if _bounded(name):
            x = min(max(x, 1e-6), 1 - 1e-6)
            out.append(np.log(x / (1 - x)))
        else:
            out.append(np.log(max(x, mesh.K_MIN)))
    return jnp.asarray(out, jnp.float64)


def from_vector(z, base: MeshParams, free=FREE) -> MeshParams:
    vals = base._asdict()
    for i, name in enumerate(free):
        vals[name] = jax.nn.sigmoid(z[i]) if _bounded(name) else jnp.exp(z[i])
    return MeshParams(**vals)


def cells(params: MeshParams, grid: Grid, v, p, theta, mapping=Mapping.A1,
          viewer=mesh.FULL_VIEWER):
    """Integer lower-corner indices (n, 3) of the samples' cells (viewer, u, theta_c axes)."""
    idx = [np.clip(np.floor(np.asarray(s) * (n - 1)), 0, n - 2)
           for s, n in zip(mesh.warped(v, p, theta, params, mapping, viewer), grid)]
    return np.stack(idx, -1).astype(np.int32)


CORNERS = np.array([[(c >> a) & 1 for a in range(3)] for c in range(8)], np.int32)  # (8, 3)
# the viewer-cubic ones: viewer offsets -1, 0, 1, 2 (Catmull-Rom), 0 and 1 in the plane, (16, 3)
CORNERS_CV = np.array([[dv, du, dt] for dv in (-1, 0, 1, 2) for du in (0, 1) for dt in (0, 1)],
                      np.int32)


def corners(interpolation: Interpolation):
    """Offsets (k, 3) from a cell's lower corner of the nodes an interpolation reads."""
    return CORNERS_CV if interpolation.viewer_cubic else CORNERS


def _corner_nodes(cell, interpolation, nv):
    """Node indices (n, k, 3) an interpolation reads, viewer index clamped as CLAMP_TO_EDGE."""
    ijk = jnp.asarray(cell)[:, None, :] + corners(interpolation)[None]
    return ijk.at[..., 0].set(jnp.clip(ijk[..., 0], 0, nv - 1).astype(ijk.dtype))


def corner_values(table, order, cell):
    """Decoded node psi (float64) at the nodes each cell's interpolation reads, (n, k)."""
    lay = table.layer(order)
    ijk = np.asarray(_corner_nodes(cell, lay.interpolation, lay.grid.nv))
    psi = np.asarray(table.data[order][..., 0], np.float64)[ijk[..., 0], ijk[..., 1], ijk[..., 2]]
    v, p, theta, u, theta_c = mesh.node_position_compiled(
        ijk[..., 0], ijk[..., 1], ijk[..., 2], lay.grid, lay.params, lay.mapping, lay.viewer)
    return psi + np.asarray(lay.base.at_nodes(v, p, theta, u, theta_c))


def interpolated_psi(params: MeshParams, sizes, cell, psi0, v, p, theta, order: int,
                     choices: tuple, steps: int = 64):
    """The table's interpolation of psi at the samples, differentiable in `params` (float64;
    the surrogate).

    `cell`: the samples' cells (`cells`) and `psi0` their decoded corner psi (`corner_values`:
    the nodes the order's interpolation reads, eight or, viewer-cubic, sixteen) at
    the mesh the table was built with (order 1 is interpolated as the table stores it, minus the
    base psi); both are held fixed while `params` moves (the weights then
    extrapolate past the cell, and the corner values follow their nodes by one Newton
    step), which is exact to first order. `sizes`: (nv, nu, nt) as numbers, traced, so one
    compilation serves every table size. `choices`: the (Mapping, Base, Interpolation, viewer
    range) of the table's layer (`Layer.mapping`, ...), static.
    """
    mapping, base, interpolation, viewer = choices
    grid = Grid(*(sizes[a] for a in range(3)))
    frac = [s * (n - 1) - cell[:, a]
            for a, (s, n) in enumerate(zip(mesh.warped(v, p, theta, params, mapping, viewer),
                                           grid))]
    offsets = corners(interpolation)
    ijk = _corner_nodes(cell, interpolation, grid.nv)
    cv, cp, ct, cu, c_theta_c = mesh.node_position(ijk[..., 0], ijk[..., 1], ijk[..., 2], grid,
                                                   params, mapping, viewer)
    psi = refined_psi(psi0, cv, cp, ct, order, steps)
    if order == 1 and mapping is Mapping.A1:
        psi = jnp.where(cu == 0, geodesic.viewer_limit(cv, c_theta_c), psi)
    # as the table stores it: minus the base, added back at the sample
    psi = psi - base.at_nodes(cv, cp, ct, cu, c_theta_c)
    # (offsets viewer-major: four planes of four nodes)
    if interpolation is Interpolation.CUBIC_V_EX:
        planes = extrapolated_ends(tuple(psi[:, 4 * k:4 * k + 4] for k in range(4)),
                                   cell[:, :1], grid.nv)
        psi = jnp.concatenate(planes, axis=-1)
    w = 1.0
    for a in range(3):
        fa = frac[a][:, None]
        if a == 0 and interpolation.viewer_cubic:
            w = w * jnp.stack(catmull_rom(frac[0]), -1)[:, offsets[:, 0] + 1]
        else:
            w = w * jnp.where(offsets[None, :, a] == 1, fa, 1.0 - fa)
    return jnp.sum(w * psi, axis=-1) + base.psi(v, p, theta)


def surrogate(z, args):
    """Log-sum-exp of the active samples' |psi error| relative to `scale` (the current max), with
    sharpness beta: about 1 at the start, so that gradient steps in the log-strengths are O(1).
    `weight` (1 or 0 a sample) leaves out the padding of a fixed-size active set."""
    (base, free, sizes, cell, psi0, v, p, theta, truth, weight, order, choices, steps, scale,
     beta) = args
    return _soft_max_error(from_vector(z, base, free), sizes, cell, psi0, v, p, theta, truth,
                           weight, order, choices, steps, scale, beta)


def _soft_max_error(params, sizes, cell, psi0, v, p, theta, truth, weight, order, choices,
                    steps, scale, beta):
    """The surrogate's value at `params` (either minimiser's variables mapped to them)."""
    err = jnp.degrees(jnp.abs(interpolated_psi(params, sizes, cell, psi0, v, p, theta, order,
                                               choices, steps) - truth))
    return jax.nn.logsumexp(beta * err / scale, b=weight) / beta


# Box-constrained variables (`jaxopt.LBFGSB`): centres and weights as they are, in [0, 1]
# (weights of a second peak below the first's, [0, 0.6]); strengths as log k, within
# [log K_MIN, log 1e7]. The bounds hold the parameters in range instead of the logistic / exp
# maps of `to_vector`.
LOG_K_MAX = float(np.log(1e7))


def box_bounds(free) -> tuple:
    lo = [0.0 if _bounded(n) else float(np.log(mesh.K_MIN)) for n in free]
    hi = [(0.6 if n.endswith("_w") else 1.0) if _bounded(n) else LOG_K_MAX for n in free]
    return jnp.asarray(lo, jnp.float64), jnp.asarray(hi, jnp.float64)


def to_box(params: MeshParams, free) -> jax.Array:
    lo, hi = (np.asarray(b) for b in box_bounds(free))
    y = [float(getattr(params, n)) if _bounded(n) else np.log(max(getattr(params, n),
                                                                  mesh.K_MIN)) for n in free]
    return jnp.asarray(np.clip(y, lo, hi), jnp.float64)


def from_box(y, base: MeshParams, free) -> MeshParams:
    vals = base._asdict()
    for i, name in enumerate(free):
        vals[name] = y[i] if _bounded(name) else jnp.exp(y[i])
    return MeshParams(**vals)


def box_surrogate(free, order: int, choices: tuple, steps: int, beta: float):
    """The surrogate (as `surrogate`) in the box variables, its static parts bound: a function
    of (y, base, sizes, cell, psi0, v, p, theta, truth, weight, scale) for `jaxopt`."""
    def f(y, base, sizes, cell, psi0, v, p, theta, truth, weight, scale):
        return _soft_max_error(from_box(y, base, free), sizes, cell, psi0, v, p, theta, truth,
                               weight, order, choices, steps, scale, beta)
    return f


def lookup_errors(table, order: int, v, p, theta, truth_psi, chunk: int = 1 << 20):
    """|psi error| (deg, float64) of every sample through the real lookup path."""
    out = np.empty(len(v))
    for s in range(0, len(v), chunk):
        psi = table.sample(v[s:s + chunk], p[s:s + chunk], theta[s:s + chunk], order)[0]
        out[s:s + chunk] = np.degrees(np.abs(np.asarray(psi, np.float64)
                                             - truth_psi[s:s + chunk]))
    return out
