"""The GLSL mapping and lookup, run for real in a compute shader, against the JAX ones."""

import jax.numpy as jnp
import numpy as np

from bhlut.encoding import Base
from bhlut.table import _interpolate
from gpu_lookup import gpu_lookup


def _samples(n, seed):
    rng = np.random.default_rng(seed)
    v = rng.uniform(1.0005, 1000, n).astype(np.float32)
    p = np.exp(rng.uniform(np.log(1.0005), np.log(1000), n)).astype(np.float32)
    t = rng.uniform(0, np.pi, n).astype(np.float32)
    return v, p, t


def test_texcoords_agree_with_jax(gl, small_table):
    # float32 on both sides; the float32 map itself is within 4e-6 of float64 (test_mesh), so
    # shader and JAX agree to that: <= 4e-6 in texture coordinates.
    # Both mappings: A.1 (order 1) and "rel" (order 2).
    v, p, t = _samples(100_000, 1)
    for order in (1, 2):
        tc, _, _ = gpu_lookup(gl, small_table, order, v, p, t)
        tz, ty, tx = (np.asarray(a) for a in small_table.layer(order).texcoord(v, p, t))
        assert np.max(np.abs(tc - np.stack([tx, ty, tz], -1))) < 4e-6, order


def test_two_peak_texcoords_agree_with_jax(gl):
    # The same 4e-6 agreement with a second density peak on every axis (bhlut_warp2), both
    # mappings. Texture coordinates do not depend on the texels, so the table carrying the
    # mesh to the shader holds zeros.
    import bhlut

    prm = bhlut.MeshParams(v_c=0.6, v_k=5.0, u_c=0.5, u_k=300.0, t_c=0.0, t_k=30.0, v_w=0.2,
                           v_c2=0.3, v_k2=8.0, u_w=0.15, u_c2=1.0, u_k2=100.0, t_w=0.3,
                           t_c2=1.0, t_k2=5.0)
    grid = bhlut.Grid(4, 16, 16)
    table = bhlut.Table.of(grid, prm, {o: np.zeros((*grid, 4), np.float32) for o in (1, 2)})
    v, p, t = _samples(50_000, 4)
    for order in (1, 2):
        tc, _, _ = gpu_lookup(gl, table, order, v, p, t)
        tz, ty, tx = (np.asarray(a) for a in table.layer(order).texcoord(v, p, t))
        assert np.max(np.abs(tc - np.stack([tx, ty, tz], -1))) < 4e-6, order


def _spread(table, order, v, p, t, delta):
    """Largest change of the looked-up values when the texture coordinates move by delta."""
    tz, ty, tx = (np.asarray(a) for a in table.layer(order).texcoord(v, p, t))
    tex = jnp.asarray(table.data[order])
    kind = table.layer(order).interpolation
    base = np.asarray(_interpolate(tex, tx, ty, tz, interpolation=kind))
    out = np.zeros_like(base)
    for dx, dy, dz in [(delta, 0, 0), (0, delta, 0), (0, 0, delta)]:
        for sgn in (1, -1):
            moved = np.asarray(_interpolate(tex, tx + sgn * dx, ty + sgn * dy, tz + sgn * dz,
                                            interpolation=kind))
            out = np.maximum(out, np.abs(moved - base))
    return out


def test_lookup_agrees_with_table_sample(gl, small_table):
    # Same mapping, same clamping, same weights: the shader's values equal Table.sample's up
    # to what a texture-coordinate difference of 4e-6 (the measured float32 agreement above)
    # can move them, plus float32 rounding of the interpolation (1e-6 relative).
    # 1e-4 deg is met wherever psi varies less than ~1e3 deg per unit texture
    # coordinate; next to the A.1 mapping's point at infinity (u = 1/2, theta_c = 0: "far
    # beyond the viewer" meets "far behind the hole") psi jumps by ~170 deg, and one float32
    # step of the coordinate moves it by ~1e-3 deg there.
    v, p, t = _samples(100_000, 2)
    for order in (1, 2):
        val, ref = _assert_matches_sample(gl, small_table, order, v, p, t)
        within = np.degrees(np.abs(val[:, 0] - ref[:, 0])) <= 1e-4
        assert np.mean(within) > 0.9


def _assert_matches_sample(gl, table, order, v, p, t):
    """GLSL lookup against Table.sample within the bound explained above; returns both."""
    _, val, _ = gpu_lookup(gl, table, order, v, p, t)
    ref = np.stack([np.asarray(a) for a in table.sample(v, p, t, order)], -1)
    bound = _spread(table, order, v, p, t, 4e-6) + 1e-6 * (1 + np.abs(ref))
    if table.layer(order).base is not Base.RAW:
        # the base psi added back (flat-space psi: sin, atan; shadow radius: sqrt, atan; in
        # float32): GLSL's built-ins are not correctly rounded (llvmpipe measured: up to
        # 1.5e-6 rad off XLA's); allow 3e-6
        bound[:, 0] += 3e-6
    assert np.all(np.abs(val - ref) <= bound)
    return val, ref


def test_fixed_function_filter_on_this_driver(gl, small_table):
    # What texture() with GL_LINEAR does here: on llvmpipe the float texture is filtered with
    # float weights (no 8-bit quantisation), so it matches the texelFetch path to float32
    # rounding. On GPUs with 8-bit weights this would differ by up to 1/512 of a texel step;
    # the renderer uses the texelFetch path everywhere so that both agree with Table.sample.
    v, p, t = _samples(20_000, 3)
    _, _, hw_minus_manual = gpu_lookup(gl, small_table, 1, v, p, t)
    step = np.max(np.abs(np.diff(small_table.data[1][..., 0], axis=2)))
    assert np.max(np.abs(hw_minus_manual[:, 0])) < 1e-3 * step


def test_viewer_slice_lookup_agrees_and_is_exact_in_v(gl, small_table):
    """A viewer slice (nv = 1, the shader's four-fetch path) looked up in GLSL equals
    Table.sample within float32 rounding (the same bound as above); and at its nodes the
    slice holds the solver's values at exactly that v (1e-6 rad: float32 storage)."""
    import bhlut

    v0 = 7.5
    sl = bhlut.at_viewer(small_table.layers.values(), v0, refine=0, progress=False)
    assert sl.shape == "slice" and all(sl.layer(o).viewer == (v0, v0) for o in (1, 2))
    rng = np.random.default_rng(3)
    n = 20_000
    v = np.full(n, v0, np.float32)
    p = np.exp(rng.uniform(np.log(1.0005), np.log(1000), n)).astype(np.float32)
    t = rng.uniform(0, np.pi, n).astype(np.float32)
    for order in (1, 2):
        _assert_matches_sample(gl, sl, order, v, p, t)
    vv, pp, tt, _, _ = (np.asarray(a)[0] for a in sl.layer(2).nodes([0]))
    assert np.all(vv == v0)
    pick = np.s_[5:-5:7, 3:-3:5]
    sol = bhlut.solve(vv[pick].ravel(), pp[pick].ravel(), tt[pick].ravel(), order=2,
                      dtype="float64", steps=64)
    stored = sl.values(2)[0][pick][..., 0].ravel()
    assert np.max(np.abs(stored - np.asarray(sol.psi))) < 1e-6


def test_older_encodings_agree_with_jax(gl):
    # The registry codes of every choice reach the shader: tables of the read-only presets
    # ("flat1": both orders trilinear on A.1, order 2 raw; "flat1cv-rel2": order 1 "cubic-v"
    # minus the flat psi, order 2 on "rel" minus the shadow) looked up in GLSL equal
    # Table.sample within the bound of _assert_matches_sample.
    import bhlut

    prm = bhlut.MeshParams(v_c=0.3, v_k=2.0, u_c=0.5, u_k=4.0, t_c=0.0, t_k=3.0)
    v, p, t = _samples(20_000, 6)
    seen = set()
    for enc in ("flat1", "flat1cv-rel2"):
        table = bhlut.build(bhlut.Grid(8, 32, 32), prm, (1, 2), encoding=enc, progress=False)
        for order in (1, 2):
            lay = table.layer(order)
            seen |= {lay.mapping, lay.base, lay.interpolation}
            _assert_matches_sample(gl, table, order, v, p, t)
    assert {Base.RAW, Base.FLAT, Base.SHADOW} <= seen


def test_layer_compiled_in_gives_the_uniform_lookup(gl, small_table):
    """The renderer compiles each order's layer (mapping, base, interpolation, viewer-texel
    count: `layer_defines`) into the lookup instead of branching on uniforms; over every kind
    of layer here (the default encoding, a viewer slice, both read-only presets) the texture
    coordinates and gamma, d, e must be the uniform version's bit for bit, and psi within
    2 float32 ulps of pi (4.8e-7 rad): GLSL lets the compiler fuse a multiply and an add
    (nothing is `precise`), and with the branch gone it fuses the sum of the stored psi and
    its base (each at most pi) differently (seen: 1 ulp of the sum, in a quarter of the
    samples of some layers)."""
    import bhlut

    prm = bhlut.MeshParams(v_c=0.3, v_k=2.0, u_c=0.5, u_k=4.0, t_c=0.0, t_k=3.0)
    tables = [small_table, bhlut.at_viewer(small_table.layers.values(), 7.5, refine=0,
                                           progress=False)]
    tables += [bhlut.build(bhlut.Grid(8, 32, 32), prm, (1, 2), encoding=enc, progress=False)
               for enc in ("flat1", "flat1cv-rel2")]
    v, p, t = _samples(5_000, 8)
    kinds = set()
    for table in tables:
        for order in (1, 2):
            lay = table.layer(order)
            kinds.add((lay.mapping, lay.base, lay.interpolation, lay.grid.nv == 1))
            vv = np.full_like(v, lay.viewer[0]) if lay.grid.nv == 1 else v
            tc_u, val_u, _ = gpu_lookup(gl, table, order, vv, p, t)
            tc_c, val_c, _ = gpu_lookup(gl, table, order, vv, p, t, compiled=True)
            assert np.array_equal(tc_u, tc_c)
            assert np.array_equal(val_u[:, 1:], val_c[:, 1:])
            assert np.max(np.abs(val_u[:, 0] - val_c[:, 0])) <= 2 * np.spacing(np.float32(np.pi))
    assert len(kinds) >= 4
