"""The Kerr table (`bhlut.kerr_table`): its mapping and the observer's own point in closed
form. (Built tables are measured by benchmarks/kerr_table.py: a build takes minutes here.)"""

import numpy as np
import pytest

from bhlut import geodesic, kerr_table as kt
from bhlut.mesh import Grid, MeshParams

PARAMS = MeshParams(v_c=0.5, v_k=0.0, u_c=0.5, u_k=3.0, t_c=0.0, t_k=3.0)


def test_nodes_map_to_their_texel_centres():
    """Each node's point, looked up, lands on its own texel centre (the forward map inverts
    the node positions; float64, tolerance 1e-9 of a texel): nodes off the axis through
    hole and observer and inside r_out."""
    obs = kt.Observer.of(0.7, 15.0, np.radians(70))
    for order in (1, 2):
        lay = kt.KerrLayer(order, Grid(8, 16, 32), PARAMS)
        p, ts, beta, u = kt.node_positions(lay, obs)
        x = kt.position(obs, *kt.bl_position(obs, p, ts, beta))
        keep = (p < obs.r_out * (1 - 1e-9)) & (ts > 1e-6) & (ts < np.pi - 1e-6) & (u > 0)
        keep &= np.abs(np.abs(beta) - np.pi) > 1e-6   # (beta = +-pi: the same plane)
        pp, tt, bb = kt.plane_coords(x, obs.theta_o)
        tc = kt.texcoord(lay, obs, pp, tt, bb)
        for axis, n in enumerate(lay.grid):
            idx = np.indices(tuple(lay.grid))[axis]
            want = (idx + 0.5) / n
            assert np.max(np.abs(np.asarray(tc[axis]) - want)[keep]) * n < 1e-9, (order, axis)


def test_observer_edge_is_the_static_limit_without_spin():
    """Without spin the ZAMO is static and the direction of a point arriving along the A.1
    circle is `geodesic.viewer_limit`, in closed form (tolerance 1e-12 rad: rounding)."""
    obs = kt.Observer.of(0.0, 7.0, np.radians(50))
    th_c = np.linspace(0.0, np.pi, 9)
    for beta in (-2.0, 0.3, 1.7):
        n = kt.viewer_edge(obs, th_c, np.full_like(th_c, beta))
        psi = np.arccos(np.clip(-n[:, 0], -1, 1))
        np.testing.assert_allclose(psi, np.asarray(geodesic.viewer_limit(7.0, th_c)), atol=1e-12)
        side = np.hypot(n[:, 1], n[:, 2]) > 1e-9
        np.testing.assert_allclose(np.arctan2(n[side, 2], n[side, 1]), beta, atol=1e-12)


def test_observer_rejects_bad_values():
    with pytest.raises(ValueError, match="spin chi"):
        kt.Observer.of(1.2, 20.0, 1.0)
    with pytest.raises(ValueError, match="r_in"):
        kt.Observer.of(0.9, 20.0, 1.0, r_in=0.5)
    with pytest.raises(ValueError, match="r_out"):
        kt.Observer.of(0.9, 20.0, 1.0, r_out=float("inf"))
