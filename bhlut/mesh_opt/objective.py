"""The optimisation objective: max |psi error| through the real lookup, and its smooth surrogate.

**Real objective** (`lookup_errors`): the table is built at the mesh, and every sample is looked
up by `Table.sample` (the shader's float32 path) and compared with the float64 truth; the
objective is the maximum over the samples (5 million in the paper's protocol).

**Surrogate, for gradient steps** (`surrogate`): the interpolated psi at a sample is a function
of the mesh parameters through (a) the trilinear weights (the sample's warped coordinates) and
(b) the eight corner nodes' values, which move with the nodes. (b) is differentiated through the
implicit function theorem (`implicit.refined_psi`: one Newton step from the table's value at the
moved node), so no iterative solve is differentiated and no node is re-solved. The cell indices
are piecewise constant in the parameters, so the gradient is exact almost everywhere. The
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
from .implicit import refined_psi

# Parameters the optimiser moves, and how each is kept in range: centres through a logistic,
# strengths through exp. u_c = 1/2 and t_c = 0 stay fixed: that is the A.1 mapping's point at
# infinity, the singular point where all far directions meet and the density must peak.
FREE = ("v_c", "v_k", "u_k", "t_k")


def to_vector(params: MeshParams, free=FREE):
    out = []
    for name in free:
        x = float(getattr(params, name))
        if name.endswith("_c"):
            x = min(max(x, 1e-6), 1 - 1e-6)
            out.append(np.log(x / (1 - x)))
        else:
            out.append(np.log(max(x, mesh.K_MIN)))
    return jnp.asarray(out, jnp.float64)


def from_vector(z, base: MeshParams, free=FREE) -> MeshParams:
    vals = base._asdict()
    for i, name in enumerate(free):
        vals[name] = jax.nn.sigmoid(z[i]) if name.endswith("_c") else jnp.exp(z[i])
    return MeshParams(**vals)


def _corner_psi(iv, iu, it, grid, params, psi_tab, order, steps):
    v, p, theta, u, tc = mesh.node_position(iv, iu, it, grid, params)
    psi0 = psi_tab[iv, iu, it].astype(jnp.float64)
    psi = refined_psi(psi0, v, p, theta, order, steps)
    if order == 1:
        psi = jnp.where(u == 0, geodesic.viewer_limit(v, tc), psi)
    return psi


def interpolated_psi(params: MeshParams, grid: Grid, psi_tab, v, p, theta, order: int,
                     steps: int = 64):
    """Trilinear psi at the samples, differentiable in `params` (float64; the surrogate)."""
    unit = mesh.to_unit(v, p, theta, params)
    warps = ((params.v_c, params.v_k), (params.u_c, params.u_k), (params.t_c, params.t_k))
    idx, frac = [], []
    for x, (c, k), n in zip(unit, warps, grid):
        s = jnp.clip(mesh.warp(x, c, k), 0.0, 1.0) * (n - 1)
        i0 = jnp.clip(jnp.floor(jax.lax.stop_gradient(s)), 0, n - 2)
        idx.append(i0.astype(jnp.int32))
        frac.append(s - i0)
    out = 0.0
    for corner in range(8):
        bits = [(corner >> a) & 1 for a in range(3)]
        w = 1.0
        for a, b in enumerate(bits):
            w = w * (frac[a] if b else 1.0 - frac[a])
        out = out + w * _corner_psi(idx[0] + bits[0], idx[1] + bits[1], idx[2] + bits[2],
                                    grid, params, psi_tab, order, steps)
    return out


def surrogate(z, args):
    """Log-sum-exp of the active samples' |psi error| in degrees (scale `scale`, sharpness beta)."""
    base, free, grid, psi_tab, v, p, theta, truth, order, steps, scale, beta = args
    params = from_vector(z, base, free)
    err = jnp.degrees(jnp.abs(interpolated_psi(params, grid, psi_tab, v, p, theta, order, steps)
                              - truth))
    return scale / beta * jax.nn.logsumexp(beta * err / scale)


def lookup_errors(table, order: int, v, p, theta, truth_psi, chunk: int = 1 << 20):
    """|psi error| (deg, float64) of every sample through the real lookup path."""
    out = np.empty(len(v))
    for s in range(0, len(v), chunk):
        psi = table.sample(v[s:s + chunk], p[s:s + chunk], theta[s:s + chunk], order)[0]
        out[s:s + chunk] = np.degrees(np.abs(np.asarray(psi, np.float64)
                                             - truth_psi[s:s + chunk]))
    return out
