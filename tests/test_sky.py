"""The lensed sky (bhlut.sky_table, renderer/sky.py, bhlut_sky.glsl): the swept angle against the
elliptic-integral closed form (tests/reference.py: Carlson R_F, shares no code with bhlut) and
the weak-field deflection; the table's lookup over the target region; the GLSL lookup against
its host twin; the sky drawn (stars stay points, the grid's lines where they belong); scene
fields refused in one line."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.ndimage import binary_dilation, label

from bhlut import sky_table as sky
from reference import cubic_roots, sweep_between


def closed_sweep(v, psi):
    """The swept angle of the escaping ray in closed form: from the viewer to the periapsis and
    out (inward rays, psi < 90 deg), or from the viewer out (Carlson R_F, float64)."""
    uv = 1.0 / v
    c = uv ** 2 * (1.0 - uv) / np.sin(psi) ** 2
    roots = cubic_roots(c)
    real3 = np.abs(roots[..., 1].imag) < 1e-12
    u0 = roots[..., 1].real
    out = sweep_between(np.zeros_like(uv), uv, roots)
    peri = sweep_between(np.zeros_like(uv), np.where(real3, u0, uv), roots)
    near = sweep_between(uv, np.where(real3 & (u0 > uv), u0, uv + 1e-300), roots)
    return np.where(psi < np.pi / 2, peri + near, out)


def region(n, seed):
    """The target region: v log-uniform in [1.001, 1000], psi - psi_c log-uniform from 1e-4 rad
    to pi - psi_c, rounded as the renderer has them (float32 v and pi - psi)."""
    rng = np.random.default_rng(seed)
    v = 1.0 + np.exp(rng.uniform(np.log(1e-3), np.log(999.0), n))
    bc = np.asarray(sky.edge_beta(jnp.asarray(v)))
    psi = np.pi - bc + np.exp(rng.uniform(np.log(1e-4), np.log(bc)))
    v = v.astype(np.float32).astype(np.float64)
    psi = np.pi - (np.pi - psi).astype(np.float32).astype(np.float64)
    return v, psi


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    from renderer import sky as sky_mod

    return sky.SkyTable(sky_mod.table(tmp_path_factory.mktemp("sky-cache")))


def test_sweep_matches_the_closed_form():
    """The build's float64 RK4 quadrature against Carlson's R_F: within 1e-3 deg over the
    target region (measured 1.2e-4 deg; 96 steps a segment), captured exactly below the
    shadow's edge, 0 (to 1e-12) for the radial outward ray."""
    v, psi = region(4000, 11)
    err = np.degrees(np.abs(np.asarray(sky.sweep(v, psi)) - closed_sweep(v, psi)))
    assert np.all(np.isfinite(err))
    assert err.max() < 1e-3, err.max()
    pc = np.asarray(sky.shadow_psi(jnp.asarray(v)))
    assert np.all(np.isnan(np.asarray(sky.sweep(v, pc - 1e-6))))
    assert abs(float(sky.sweep(10.0, np.pi))) < 1e-12


def test_far_field_sweep_is_the_weak_deflection():
    """A far viewer looking away from the hole: the sweep exceeds flat space's pi - psi by the
    weak-field bending still ahead of the ray, (1 + cos psi) / b to first order (the bending
    b / (s^2 + b^2)^(3/2) a unit length, a = 1, integrated from the viewer on); the
    second-order term 15 pi / (16 b^2) of the total bending bounds the rest."""
    v = 1000.0
    psi = np.radians(np.linspace(100.0, 179.0, 40))
    b = v * np.sin(psi) / np.sqrt(1.0 - 1.0 / v)
    got = np.asarray(sky.sweep(np.full_like(psi, v), psi)) - (np.pi - psi)
    expect = (1.0 + np.cos(psi)) / b
    assert np.all(np.abs(got - expect) < 15 * np.pi / (16 * b ** 2) + 2.0 / v ** 2)


def test_table_lookup_within_0_02_deg(table):
    """The lookup (the renderer's float32 bilinear interpolation) against the closed form at the
    renderer's float32 inputs, over the target region: within 0.02 deg (the target;
    measured 0.009 deg on 40,000 other samples pushed up by a local search,
    benchmarks/sky.py). Without the edge passed in two float32 parts, the error next to the
    edge was 0.14 deg (the rounded edge, magnified by 1 / (psi - psi_c))."""
    v, psi = region(20000, 12)
    err = np.degrees(np.abs(table.sample(v, psi) - closed_sweep(v, psi)))
    assert np.all(np.isfinite(err))
    assert err.max() <= 0.02, err.max()


def test_glsl_sky_lookup_matches_host_twin(gl, table):
    """bhlut_sky_sweep (GLSL, in a compute shader) against SkyTable.sample: the same float32
    formulas, within 1e-4 rad, 0.3 of the 0.02-deg target (measured 4e-5 rad: llvmpipe's log
    and the rounding of the texel coordinates, times the sweep's slope of up to 0.03 rad a
    column next to the edge)."""
    from bhlut.sky_table import edge_split
    from renderer.gl import header, shader_source

    v, psi = region(2000, 13)
    src = header() + """
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer In { vec4 inp[]; };
layout(std430, binding = 1) writeonly buffer Out { float outp[]; };
""" + shader_source("bhlut_sky.glsl") + """
void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= uint(inp.length())) return;
    vec4 a = inp[i];
    outp[i] = bhlut_sky_sweep(a.x, a.y, a.zw);
}
"""
    prog = gl.compute_shader(src)
    data = np.ascontiguousarray(table.data, np.float32)
    tex = gl.texture((data.shape[1], data.shape[0]), 1, data.tobytes(), dtype="f4")
    tex.use(2)
    prog["bhlut_sky_table"].value = 2
    hi, lo = edge_split(v)
    beta = (np.pi - psi).astype(np.float32)
    inp = gl.buffer(np.stack([v.astype(np.float32), beta, hi, lo], 1).astype(np.float32).tobytes())
    out = gl.buffer(reserve=4 * len(v))
    inp.bind_to_storage_buffer(0)
    out.bind_to_storage_buffer(1)
    prog.run(group_x=(len(v) + 63) // 64)
    gpu = np.frombuffer(out.read(), np.float32)
    host = table.sample(v, psi)
    for x in (prog, tex, inp, out):
        x.release()
    assert np.abs(gpu - host).max() < 1e-4, np.abs(gpu - host).max()


def _sky_frame(renderers, render_cache, kind, n=2, **kw):
    from renderer import models
    from renderer.camera import looking_at
    from renderer.pipeline import DrawItem
    from renderer.sky import Sky
    from test_render import place

    r = renderers((400, 300), cache=render_cache)
    cam = looking_at((0.0, 2.0, -25.0), fov_deg=40.0, size=(400, 300))
    mesh = r.upload(models.sphere(colour=(1.0, 1.0, 1.0)))
    items = [DrawItem(mesh, place((3.0, 0.0, 8.0), 1.0))]
    return [r.render(cam, items, sky=Sky(kind, **kw), background=(0, 0, 0)).image
            for _ in range(n)]


def test_stars_stay_points_and_frames_repeat(gl, renderers, render_cache):
    """The star field: the same frame twice; away from the photon ring (where the windings
    crowd the images of the whole sky), every star image is one pixel, or two where its
    footprint test rounds both ways (lensing stretches the sky there by up to ~3 but the
    stars stay points: smeared, they were arcs of 5-15 px)."""
    a, b = _sky_frame(renderers, render_cache, "stars")
    assert np.array_equal(a, b)
    (model,) = _sky_frame(renderers, render_cache, "none", n=1)   # the sphere's pixels
    h, w = a.shape[:2]
    y, x = np.mgrid[0:h, 0:w]
    far = np.hypot(x - w / 2, y - h / 2) > 0.75 * h / 2   # outside ~2 shadow radii
    lit = (a.max(-1) > 40) & far & ~binary_dilation(model.max(-1) > 10, iterations=2)
    lab, n = label(lit)
    sizes = np.bincount(lab.ravel())[1:]
    assert n > 100
    assert np.quantile(sizes, 0.99) <= 2 and sizes.max() <= 4, (np.quantile(sizes, 0.99),
                                                                  sizes.max())


def test_grid_sky_flat_and_lensed(gl, renderers, render_cache):
    """The coordinate grid (z up). The viewer at (0, 2, -25) looks at the hole, nearly along +z:
    with lensing off (flat space; the shadow stays) the meridian plane x = 0, which holds the
    viewer and its view direction, is seen edge-on as the vertical centre line (blue: the
    meridians at 90 and -90 deg); with lensing on the shadow is black and the grid bends."""
    flat, _ = _sky_frame(renderers, render_cache, "grid", lensing=False)
    lensed, _ = _sky_frame(renderers, render_cache, "grid")
    assert (flat != lensed).any(-1).mean() > 0.05
    h, w = flat.shape[:2]
    assert lensed[h // 2 - 3:h // 2 + 3, w // 2 - 3:w // 2 + 3].max() == 0   # the shadow
    rows = np.r_[0:int(0.25 * h), int(0.75 * h):h]          # clear of the shadow
    col = flat[rows, w // 2 - 1:w // 2 + 1]
    blue = (col[..., 2] > 200) & (col[..., 0] < 120)
    assert blue.any(1).mean() > 0.9, blue.any(1).mean()


def test_scene_sky_fields(tmp_path):
    from renderer import scene as scene_mod

    base = {"objects": [{"model": "sphere"}]}
    for sky_doc, msg in [({"kind": "stripes"}, "sky.kind must be one of"),
                         ({"kid": "grid"}, "did you mean 'kind'"),
                         ({"kind": "image"}, "an image goes with kind"),
                         ({"image": str(tmp_path / "none.png")}, "does not exist"),
                         ({"kind": "grid", "lensing": 1}, "sky.lensing must be")]:
        with pytest.raises(ValueError, match=msg):
            scene_mod.from_dict(base | {"sky": sky_doc})
    (tmp_path / "bad.png").write_bytes(b"not a png")
    with pytest.raises(ValueError, match="cannot be read"):
        scene_mod.from_dict(base | {"sky": {"image": "bad.png"}}, base=tmp_path)
    assert scene_mod.from_dict(base | {"sky": {"kind": "stars"}}).sky.kind == "stars"


def test_a_still_camera_reuses_its_sky_and_a_moved_one_redraws_it(gl, renderers, render_cache,
                                                                    gl_ctx, render_table):
    """The sky of the last frame is kept and copied in while the camera and sky stay: frames
    from a renderer that has just drawn another view, and from a fresh renderer, equal bit for
    bit; after the camera moves the sky is drawn again (the frame differs, then equals the
    fresh renderer's of the new view)."""
    from renderer import models
    from renderer.camera import looking_at
    from renderer.pipeline import DrawItem, Renderer
    from renderer.sky import Sky
    from test_render import place

    size = (200, 150)
    cams = [looking_at(p, fov_deg=40.0, size=size) for p in ((0.0, 2.0, -25.0), (4.0, 2.0, -24.0))]

    def frames(r, order):
        mesh = r.upload(models.sphere(colour=(1.0, 1.0, 1.0)))
        items = [DrawItem(mesh, place((3.0, 0.0, 8.0), 1.0))]
        return [r.render(cams[i], items, sky=Sky("stars"), background=(0, 0, 0)).image
                for i in order]

    shared = frames(renderers(size, cache=render_cache), (0, 0, 1, 0))
    fresh = [frames(Renderer(render_table, size, ctx=gl_ctx, cache=render_cache), (i,))[0]
             for i in (0, 1)]
    assert np.array_equal(shared[0], fresh[0]) and np.array_equal(shared[1], fresh[0])
    assert not np.array_equal(shared[2], shared[0])
    assert np.array_equal(shared[2], fresh[1]) and np.array_equal(shared[3], fresh[0])


def test_a_scene_of_sky_alone(gl, gl_ctx, renderers, render_cache, tmp_path):
    """A scene without objects: the hole, its shadow and the lensed sky, with no object table
    built; its frame is the one a renderer with the table draws with no items, bit for bit,
    and `bhlut render` writes it (in a process of its own: the command makes a GL context,
    which would be current in place of the tests' one)."""
    from renderer import scene as scene_mod
    from test_render import run_cli
    from renderer.camera import looking_at
    from renderer.render import SceneRenderer
    from renderer.sky import Sky

    doc = {"observer": {"position": [0.0, 2.0, -25.0], "fov": 40.0, "size": [400, 300]},
           "sky": {"kind": "grid"}, "background": [0.0, 0.0, 0.0]}
    sr = SceneRenderer(scene_mod.from_dict(doc), quiet=True, ctx=gl_ctx, cache=render_cache)
    assert sr.table is None and sr.orders == () and sr.items == []
    alone = sr.frame(0.0).image
    r = renderers((400, 300), cache=render_cache)
    cam = looking_at((0.0, 2.0, -25.0), fov_deg=40.0, size=(400, 300))
    with_table = r.render(cam, [], sky=Sky("grid"), background=(0, 0, 0), ambient=0.25).image
    assert np.array_equal(alone, with_table)
    h, w = alone.shape[:2]
    assert alone[h // 2 - 3:h // 2 + 3, w // 2 - 3:w // 2 + 3].max() == 0   # the shadow
    assert (alone.max(-1) > 100).mean() > 0.02                              # the grid
    (tmp_path / "sky.toml").write_text('[observer]\nsize = [160, 120]\n[sky]\nkind = "grid"\n')
    res = run_cli("render", str(tmp_path / "sky.toml"), "--out", str(tmp_path / "sky.png"),
                  env={"BHLUT_CACHE_DIR": str(render_cache)})   # (the sky table built above)
    assert res.returncode == 0 and (tmp_path / "sky.png").is_file(), res.stderr
