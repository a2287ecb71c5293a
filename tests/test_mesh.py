"""The mesh mappings (A.1 and "rel"): inverse, texel centres, warps, float32 conditioning."""

import jax.numpy as jnp
import numpy as np

from bhlut import mesh
from bhlut.mesh import Grid, MeshParams

RNG = np.random.default_rng(21)
N = 50_000
V = np.exp(RNG.uniform(np.log(1.001), np.log(1000), N))
P = np.exp(RNG.uniform(np.log(1.0001), np.log(1000), N))
T = RNG.uniform(0, np.pi, N)


def test_forward_then_inverse_is_identity():
    # float64 round trip; 1e-9 relative leaves room for the quadratic's conditioning.
    lv, u, t = mesh.to_unit(V, P, T, MeshParams())
    v2, p2, t2 = mesh.from_unit(lv, u, t)
    np.testing.assert_allclose(np.asarray(v2), V, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(p2), P, rtol=1e-9)
    np.testing.assert_allclose(np.asarray(t2), T, atol=1e-9)


def test_rel_mapping_forward_inverse_and_definition():
    # "rel": y = (p - r_bh) / (p - r_bh + v), theta / pi; float64 round trip, and y's meaning
    # checked from its definition (y = 1/2 at p - r_bh = v, y -> 1 far away, 0 at the hole).
    lv, y, t = (np.asarray(x) for x in mesh.to_unit(V, P, T, MeshParams(), "rel"))
    np.testing.assert_allclose(y * (P - mesh.R_BH + V), P - mesh.R_BH, rtol=1e-12)
    np.testing.assert_allclose(t, T / np.pi, rtol=1e-15)
    v2, p2, t2 = mesh.from_unit(lv, y, t, mapping="rel")
    np.testing.assert_allclose(np.asarray(v2), V, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(p2), P, rtol=1e-9)
    np.testing.assert_allclose(np.asarray(t2), T, atol=1e-12)
    v = np.array([2.0, 20.0, 200.0])
    assert np.allclose(mesh.plane_y(mesh.R_BH + v, v), 0.5)
    assert np.all(np.asarray(mesh.plane_y(np.full(3, mesh.R_BH), v)) == 0.0)
    _, far, _ = mesh.from_unit(np.full(3, 0.5), np.ones(3), np.full(3, 0.3), mapping="rel")
    assert np.all(np.asarray(far) == mesh.FAR)


def test_vertex_lies_on_its_a1_circles():
    # The definition of Appendix A.1, checked directly: the vertex is on the u-circle and on
    # the circle through O and V that meets the axis at theta_c.
    _, u, t = (np.asarray(x) for x in mesh.to_unit(V, P, T, MeshParams()))
    x, y = P * np.cos(T), P * np.sin(T)
    a = u * mesh.R_BH + (1 - u) * V
    ok = np.abs(1 - 2 * u) > 1e-3
    ru = u * a / np.where(ok, 1 - 2 * u, 1)
    xu = ru + a
    np.testing.assert_allclose(((x - xu) ** 2 + y**2)[ok], (ru**2)[ok], rtol=1e-8)
    k2 = V / np.tan(np.clip(t * np.pi, 1e-9, np.pi - 1e-9))
    resid = x**2 - V * x + y**2 - k2 * y
    assert np.max(np.abs(resid) / (x**2 + y**2 + V**2)) < 1e-8


def test_boundaries():
    # u = 0 at the viewer, u = 1 on the hole's boundary, theta_c = pi on the segment OV.
    v = np.array([5.0, 50.0, 500.0])
    assert np.allclose(mesh.plane_u(v * (1 + 1e-9), 0.0 * v, v), 0.0, atol=1e-6)
    assert np.allclose(mesh.plane_u(np.full(3, mesh.R_BH), np.array([0.3, 1.5, 3.0]), v), 1.0)
    assert np.allclose(mesh.plane_theta_c(0.5 * v, 0.0 * v, v), np.pi)


def test_nodes_sit_at_texel_centres():
    g = Grid(8, 16, 32)
    prm = MeshParams(v_c=0.2, v_k=3.0, u_c=0.5, u_k=6.0, t_c=0.0, t_k=4.0)
    v, p, t, _, _ = mesh.node_coords(g, prm, np.arange(g.nv))
    tz, ty, tx = (np.asarray(a) for a in mesh.texcoord(v, p, t, prm, g))
    i, j, k = np.meshgrid(np.arange(g.nv), np.arange(g.nu), np.arange(g.nt), indexing="ij")
    # interior nodes: exactly (index + 0.5) / n; the far point (u = 1/2, theta_c = 0) is
    # capped at p = 1e7 and so sits a little off its centre.
    # The u = 0 edge is the viewer itself, one point for every theta_c: its theta_c is not
    # recoverable (the lookup there is the limit psi = theta_c stored by the build).
    finite = np.asarray(p) < 1e6
    np.testing.assert_allclose(tz[finite], ((i + 0.5) / g.nv)[finite], atol=1e-9)
    np.testing.assert_allclose(ty[finite], ((j + 0.5) / g.nu)[finite], atol=1e-7)
    off_viewer = finite & (j > 0)
    np.testing.assert_allclose(tx[off_viewer], ((k + 0.5) / g.nt)[off_viewer], atol=1e-7)


def test_warp_is_monotone_and_inverted():
    x = jnp.linspace(0, 1, 1001)
    for c, k in [(0.5, 0.0), (0.0, 5.0), (0.5, 20.0), (1.0, 2.0)]:
        s = np.asarray(mesh.warp(x, c, k))
        assert s[0] == 0 and abs(s[-1] - 1) < 1e-12 and np.all(np.diff(s) > 0)
        np.testing.assert_allclose(np.asarray(mesh.unwarp(s, c, k)), np.asarray(x), atol=1e-12)


def test_float32_mapping_is_well_conditioned():
    # The float32 forward map (what the shader computes) stays within a few float32 steps of
    # the float64 one: <= 4e-6 in texture coordinates (1.2e-7 is one step at 1.0).
    g = Grid(64, 256, 256)
    prm = MeshParams(u_k=4.0, t_k=3.0)
    v, p, t = (x.astype(np.float32) for x in (V, P, T))
    for mapping, params in (("a1", prm), ("rel", MeshParams(u_c=0.0, u_k=30.0, t_c=1.0,
                                                            t_k=20.0))):
        a = np.stack([np.asarray(x) for x in mesh.texcoord(v, p, t, params, g, mapping)])
        b = np.stack([np.asarray(x) for x in mesh.texcoord(*(x.astype(float) for x in (v, p, t)),
                                                           params, g, mapping)])
        assert np.max(np.abs(a - b)) < 4e-6, mapping


def test_unwarp_is_exact_at_the_ends():
    # The viewer edge u = 0 is recognised by equality when the table is built: the inverse warp
    # must give exactly 0 and 1 at the ends for any centre and strength (rounding once turned a
    # whole viewer edge into ordinary nodes, a 75 deg error).
    for c in (0.0, 0.3, 0.5, 0.62, 1.0):
        for k in (0.0, 1e-4, 2.0, 5.0, 3000.0, 29999.6157):
            assert float(mesh.unwarp(0.0, c, k)) == 0.0
            assert float(mesh.unwarp(1.0, c, k)) == 1.0


def test_two_peak_warp_is_monotone_inverted_and_differentiable():
    # warp2 = (1 - w) W(c, k) + w W(c2, k2): monotone with exact ends; unwarp2 (bisection plus
    # one implicit Newton step) inverts it to 1e-12, and its derivative in a parameter is the
    # implicit one (checked against central differences of the inverse, 1e-6 relative).
    import jax

    x = jnp.linspace(0, 1, 1001)
    for prm in [(0.5, 3000.0, 0.15, 1.0, 100.0), (0.62, 5.0, 0.3, 0.2, 10.0),
                (0.0, 30.0, 0.5, 1.0, 30.0)]:
        s = np.asarray(mesh.warp2(x, *prm))
        assert s[0] == 0 and abs(s[-1] - 1) < 1e-12 and np.all(np.diff(s) > 0)
        np.testing.assert_allclose(np.asarray(mesh.unwarp2(s, *prm)), np.asarray(x), atol=1e-12)
        s0 = jnp.asarray([0.1, 0.5, 0.93])

        def inv(k2):
            return mesh.unwarp2(s0, prm[0], prm[1], prm[2], prm[3], k2)

        jac = np.asarray(jax.jacfwd(inv)(prm[4]))
        h = 1e-4 * prm[4]
        fd = (np.asarray(inv(prm[4] + h)) - np.asarray(inv(prm[4] - h))) / (2 * h)
        np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-12)
    # w = 0 is exactly the single-peak warp and its closed-form inverse
    np.testing.assert_array_equal(np.asarray(mesh.warp2(x, 0.3, 4.0, 0.0, 1.0, 9.0)),
                                  np.asarray(mesh.warp(x, 0.3, 4.0)))
    np.testing.assert_array_equal(np.asarray(mesh.unwarp2(x, 0.3, 4.0, 0.0, 1.0, 9.0)),
                                  np.asarray(mesh.unwarp(x, 0.3, 4.0)))
