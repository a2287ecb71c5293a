"""Real renders through moderngl (headless EGL, llvmpipe here): the Einstein ring against an
independent ray tracer, a far model against a plain perspective render, the edge rule against
its host twin, the GLSL projection against its host twin, models, scenes and the CLI."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.ndimage import binary_dilation

import project
from renderer import models, scene as scene_mod
from renderer.camera import Camera, looking_at
from renderer.gpu_model import edge_lists
from renderer.pipeline import DrawItem, Renderer

ROOT = Path(__file__).resolve().parents[1]
BHLUT = [sys.executable, "-m", "bhlut"]


def place(position, scale=1.0, rotation=np.eye(3)):
    m = np.eye(4)
    m[:3, :3] = np.asarray(rotation) * scale
    m[:3, 3] = position
    return m


def rot_x(deg):
    a = math.radians(deg)
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


# ---------------------------------------------------------------- independent ray tracing
def binet(phi, y):
    """The Binet equation u'' = -u + 3/2 u^2 (u = 1/r, a = 1) as a first-order system."""
    return [y[1], -y[0] + 1.5 * y[0] ** 2]


def backward_ray_start(v, psi):
    """(u, u') at a static viewer at radius v of the ray it sees at angle psi from the hole,
    traced backwards: impact parameter b = v sin(psi) / sqrt(1 - 1/v) (the static frame's
    aberration), u' = +-sqrt(1/b^2 - u^2 + u^3), inwards for psi < 90 deg."""
    b = v * math.sin(psi) / math.sqrt(1.0 - 1.0 / v)
    u0 = 1.0 / v
    w0 = math.sqrt(max(1.0 / b ** 2 - u0 ** 2 + u0 ** 3, 0.0))
    return [u0, w0 if psi < math.pi / 2 else -w0]


def traced_ring(v, p, radius):
    """(psi_in, psi_out): the angles from the hole at which a static viewer at radius v sees
    the order-1 image of a sphere (radius `radius`, centre at radius p exactly behind the hole)
    begin and end. Backward rays are integrated with scipy's DOP853 on the Binet equation
    u'' = -u + 3/2 u^2 (a = 1) from u = 1/v, u' = sqrt(1/b^2 - u^2 + u^3) with
    b = v sin(psi) / sqrt(1 - 1/v) (the static frame's aberration), over a sweep of pi; a ray
    hits when it comes within `radius` of the centre. Shares no code with bhlut."""

    def hits(psi):
        def captured(phi, y):
            return y[0] - 1.0

        captured.terminal = True
        sol = solve_ivp(binet, (0.0, math.pi), backward_ray_start(v, psi), method="DOP853",
                        rtol=1e-11, atol=1e-14, dense_output=True, events=captured)
        phi = np.linspace(0.0, sol.t[-1], 20001)
        u = sol.sol(phi)[0]
        r = 1.0 / np.maximum(u, 1e-12)
        x, y = r * np.cos(phi), r * np.sin(phi)
        return bool(np.any(np.hypot(x + p, y) < radius) and np.all(u[u > 0] < 1.0))

    grid = np.radians(np.linspace(1.0, 30.0, 300))
    h = np.array([hits(s) for s in grid])
    assert h.any(), "the traced sphere is never hit"
    i0, i1 = np.flatnonzero(h)[[0, -1]]

    def edge(a, b, inside_at_b):
        for _ in range(40):
            m = 0.5 * (a + b)
            if hits(m) == inside_at_b:
                b = m
            else:
                a = m
        return 0.5 * (a + b)

    return edge(grid[i0 - 1], grid[i0], True), edge(grid[i1 + 1], grid[i1], True)


def lit_radii(img, centre, bins=90, level=40):
    """Per azimuth bin, the least and greatest distance of lit pixel centres from `centre`."""
    ys, xs = np.nonzero(img.max(-1) > level)
    dx, dy = xs + 0.5 - centre[0], ys + 0.5 - centre[1]
    r = np.hypot(dx, dy)
    k = ((np.arctan2(dy, dx) + np.pi) / (2 * np.pi) * bins).astype(int) % bins
    lo = np.full(bins, np.nan)
    hi = np.full(bins, np.nan)
    for b in range(bins):
        rb = r[k == b]
        if rb.size:
            lo[b], hi[b] = rb.min(), rb.max()
    return lo, hi


def test_einstein_ring_matches_traced_rays_and_solver(gl_ctx, render_table, render_cache):
    """A small sphere exactly behind the hole appears as a ring: its mid radius (median over
    azimuth of the lit band's mid) within 1 px of an independent ray tracer's, and within 1 px
    of the Einstein angle bhlut's solver gives for the sphere's centre. 1 px is the
    target. Rendered as `bhlut render` does, from the slice of the 4 MB meshes at the viewer's
    distance (psi error there under 0.005 deg, 0.05 px; the 3D 4 MB table is off by 0.069 deg
    = 0.66 px on this axis). The tracer is exact to 1e-9 rad; sampling a band at pixel centres
    moves its inner edge out and its outer edge in by up to ~0.5 px each, which cancels in the
    mid radius but not in an edge (hence 1 px + 0.5 px for the edges)."""
    import bhlut
    from bhlut import store
    from bhlut.builder import slice_layers

    v, p, R = 20.0, 20.0, 0.25
    size = (400, 400)
    cam = looking_at((0.0, 0.0, -v), fov_deg=40.0, size=size)
    table = store.table(slice_layers([render_table.layer(1)], v), quiet=True,
                        folder=render_cache)
    r = Renderer(table, size, orders=(1,), ctx=gl_ctx)
    mesh = r.upload(models.sphere(colour=(1.0, 1.0, 1.0)))
    frame = r.render(cam, [DrawItem(mesh, place((0.0, 0.0, p), R, rot_x(90.0)))],
                     background=(0.0, 0.0, 0.0), ambient=1.0, colour_shift=False, stats=True)
    lo, hi = lit_radii(frame.image, (size[0] / 2, size[1] / 2))
    assert np.isfinite(lo).mean() > 0.9, "the ring is not closed"
    mid = np.nanmedian(0.5 * (lo + hi))
    f = cam.focal_px
    psi_in, psi_out = traced_ring(v, p, R)
    traced = 0.5 * f * (math.tan(psi_in) + math.tan(psi_out))
    einstein = f * math.tan(float(bhlut.solve(v, p, math.pi, order=1, dtype="float64",
                                              steps=512).psi))
    assert abs(mid - traced) <= 1.0, (mid, traced)
    assert abs(mid - einstein) <= 1.0, (mid, einstein)
    assert abs(np.nanmedian(lo) - f * math.tan(psi_in)) <= 1.5
    assert abs(np.nanmedian(hi) - f * math.tan(psi_out)) <= 1.5
    # the triangles the axis pierces (the paper's rule drops them) are drawn as polar patches
    assert frame.stats["polar"] >= 1, frame.stats


# ---------------------------------------------------------------- flat-space limit
_FLAT_VS = """
#version 430
in vec3 in_pos;
uniform mat4 mvp;
void main() { gl_Position = mvp * vec4(in_pos, 1.0); }
"""
_FLAT_FS = """
#version 430
out vec4 frag;
void main() { frag = vec4(1.0); }
"""


def flat_mask(ctx, model, model_matrix, cam: Camera):
    """Silhouette of a plain perspective render (a standard view-projection matrix)."""
    w, h = cam.size
    basis = cam.basis()
    view = np.eye(4)
    view[:3, :3] = np.stack([basis[:, 0], basis[:, 1], -basis[:, 2]])
    view[:3, 3] = -view[:3, :3] @ np.asarray(cam.position)
    fx, fy = cam.focal
    n, fa = 0.01, 5000.0
    proj = np.array([[fx, 0, 0, 0], [0, fy, 0, 0],
                     [0, 0, (fa + n) / (n - fa), 2 * fa * n / (n - fa)], [0, 0, -1, 0]])
    mvp = proj @ view @ model_matrix
    prog = ctx.program(vertex_shader=_FLAT_VS, fragment_shader=_FLAT_FS)
    prog["mvp"].value = tuple(mvp.T.ravel())
    vbo = ctx.buffer(model.vertices.astype(np.float32).tobytes())
    ibo = ctx.buffer(model.faces.astype(np.uint32).tobytes())
    vao = ctx.vertex_array(prog, [(vbo, "3f", "in_pos")], ibo)
    prev = ctx.fbo   # rebound before the release (moderngl rebinds it when creating others)
    fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer((w, h), 4)])
    fbo.use()
    fbo.clear()
    vao.render()
    img = np.frombuffer(fbo.read(components=3), np.uint8).reshape(h, w, 3)[::-1]
    prev.use()
    for x in (vao, vbo, ibo, fbo, prog):
        x.release()
    return img.max(-1) > 127


@pytest.mark.parametrize("viewer, look", [((0.0, 0.0, -900.0), (1.0, 0.0, 0.0)),
                                          ((0.0, 300.0, -950.0), (1.0, 0.2, -1.0))])
def test_far_model_matches_flat_perspective(gl, renderers, viewer, look):
    """Far from the hole (viewer near r = 900-1000, model 25 away; the second case reaches
    r > 1000) the lensed render's silhouette lies within 1 px of a plain perspective render's
    (the bending over 25 units at r ~ 900 is ~3e-5 rad, 0.02 px; the static frame's
    aberration ~3e-4 rad, 0.2 px)."""
    size = (400, 300)
    cam = Camera(viewer, look, fov_deg=40.0, size=size)
    model = models.shuttle()
    pos = np.asarray(viewer) + 25.0 * np.asarray(look) / np.linalg.norm(look)
    m = place(pos, 10.0, rot_x(30.0))
    r = renderers(size)
    frame = r.render(cam, [DrawItem(r.upload(model), m)], background=(0, 0, 0), ambient=1.0,
                     colour_shift=False, stats=True)
    ours = frame.image.max(-1) > 40
    flat = flat_mask(gl, model, m, cam)
    assert flat.sum() > 2000 and ours.sum() > 2000
    k = np.ones((3, 3), bool)
    assert not np.any(ours & ~binary_dilation(flat, k)), "lensed pixels > 1 px off the flat ones"
    assert not np.any(flat & ~binary_dilation(ours, k)), "flat pixels > 1 px off the lensed ones"
    if np.linalg.norm(pos) > 1000.0:
        assert frame.stats["triangles"] == 2 * model.faces.shape[0]


# ---------------------------------------------------------------- GLSL against host twins
def test_glsl_projection_matches_host_twin(gl, renderers, render_table):
    """bhlut_image (GLSL, compute pass 1) against project.image (tests/project.py, Table.sample):
    pixel positions within 0.02 px for points all round the hole, next to the horizon and out to
    r = 1e5, both orders (float32 rounding of the same formulas; 0.02 px = 0.0015 deg)."""
    size = (640, 480)
    cam = Camera((3.0, 1.0, -30.0), (-0.1, 0.0, 1.0), fov_deg=90.0, size=size)
    rng = np.random.default_rng(1)
    n = 4000
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rad = np.exp(rng.uniform(np.log(1.01), np.log(1e5), n))
    pts = (d * rad[:, None]).astype(np.float32)
    model = models.Model("points", pts, np.tile([0, 0, 1.0], (n, 1)).astype(np.float32),
                         np.full((n, 3), 0.5, np.float32),
                         np.arange(n - n % 3, dtype=np.uint32).reshape(-1, 3))
    for order in (1, 2):
        # only compute pass 1's vertex images are compared: the random triangles (spanning the
        # hole) are dropped at depth 0 instead of drawn (drawn, they took 90 s)
        r = renderers(size, orders=(order,), max_depth=0, polar=False)
        mesh = r.upload(model)
        r.render(cam, [DrawItem(mesh, np.eye(4))])
        vimg = np.frombuffer(mesh.vimg[order].read(), np.float32).reshape(-1, 12)
        clip = vimg[:, :4].astype(np.float64)
        direction, _, _, _, ok = project.image(render_table, order, cam.position, pts)
        front = (clip[:, 3] > 0.05) & ok
        c = direction @ cam.basis()
        assert np.all((c[:, 2] > 0.05) == front) or np.mean((c[:, 2] > 0.05) == front) > 0.999
        ndc = np.stack([c[:, 0] / c[:, 2] * cam.focal[0], c[:, 1] / c[:, 2] * cam.focal[1]], -1)
        w = front & (c[:, 2] > 0.05) & np.all(np.abs(ndc) <= 1.0, axis=1)   # on screen
        gpu = np.stack([clip[w, 0] / clip[w, 3], clip[w, 1] / clip[w, 3]], -1)
        err_px = np.abs(gpu - ndc[w]) * np.array(size) / 2
        assert w.sum() > 500
        assert err_px.max() < 0.02, (order, err_px.max())
        np.testing.assert_array_equal(vimg[:, 7] > 0.5, ok)


def host_edge_depth(table, order, cam, A, B, max_depth=6, tol=1.0):
    """The paper's edge rule on the host (tests/project.py), all edges at once."""
    depth = np.full(len(A), max_depth + 1)
    open_ = np.ones(len(A), bool)
    for k in range(max_depth + 1):
        n = 1 << k
        t = np.linspace(0.0, 1.0, 2 * n + 1)
        P = A[:, None, :] + (B - A)[:, None, :] * t[None, :, None]
        d, _, _, _, ok = project.image(table, order, cam.position, P.reshape(-1, 3))
        px = cam.pixel(d).reshape(len(A), 2 * n + 1, 2)
        ok = ok.reshape(len(A), -1)
        dev = np.linalg.norm(px[:, 1::2] - 0.5 * (px[:, 0:-1:2] + px[:, 2::2]), axis=-1)
        dev = np.where(ok[:, 1::2] & ok[:, 0:-1:2] & ok[:, 2::2], dev, 0.0)
        fine = open_ & (dev.max(1) < tol)
        depth[fine] = k
        open_ &= ~fine
    return depth


def test_edge_rule_matches_host_twin(gl, renderers, render_table):
    """Edge depths from the classifying compute pass against the rule evaluated on the host for
    a model passing behind the hole: equal for all edges but those whose worst deviation is
    within 2% of the 1-pixel tolerance (float32 against float64 rounding)."""
    size = (400, 300)
    cam = looking_at((0.0, 0.0, -20.0), fov_deg=40.0, size=size)
    model = models.sphere(n_around=24, n_rings=12)
    m = place((0.3, 0.2, 8.0), 1.5, rot_x(60.0))
    r = renderers(size, orders=(1,))
    mesh = r.upload(model)
    frame = r.render(cam, [DrawItem(mesh, m)], stats=True)
    gpu = np.frombuffer(mesh.edge_depth[1].read(), np.int32)[:mesh.edges]   # (a texture)
    edges, _ = edge_lists(model.faces)
    W = (np.c_[model.vertices, np.ones(len(model.vertices))] @ m.T)[:, :3]
    A, B = W[edges[:, 0]], W[edges[:, 1]]
    host = host_edge_depth(render_table, 1, cam, A, B)
    host_lo = host_edge_depth(render_table, 1, cam, A, B, tol=0.98)
    host_hi = host_edge_depth(render_table, 1, cam, A, B, tol=1.02)
    assert (host > 0).sum() > 50, "the scene exercises no tessellation"
    assert np.mean(gpu == host) > 0.99
    assert np.all((gpu >= np.minimum(host_lo, host_hi)) & (gpu <= np.maximum(host_lo, host_hi)))
    s = frame.stats
    assert s["triangles"] == (s["plain"] + s["tessellated"] + s["polar"] + s["dropped"]
                              + s["culled"])
    assert s["tessellated"] > 0 and s["depth_sum"] >= s["tessellated"]


def test_tessellation_statistics_follow_the_rule(renderers):
    """A model far off to the side needs no cut; the same model behind the hole does, and its
    triangles that the axis pierces are drawn as polar patches in both orders (none dropped);
    with a tolerance of 1000 px nothing is cut."""
    size = (400, 300)
    cam = looking_at((0.0, 0.0, -20.0), fov_deg=60.0, size=size)
    far = place((9.0, 0.0, -5.0), 1.0)
    behind = place((0.3, 0.0, 10.0), 2.0)
    r = renderers(size)
    mesh = r.upload(models.apollo())
    s_far = r.render(cam, [DrawItem(mesh, far)], stats=True).stats
    s_behind = r.render(cam, [DrawItem(mesh, behind)], stats=True).stats
    loose = renderers(size, tol_px=1000.0)
    s_loose = loose.render(cam, [DrawItem(loose.upload(models.apollo()), behind)],
                           stats=True).stats
    assert s_far["tessellated"] < 0.01 * s_far["triangles"]
    assert s_behind["tessellated"] > 0.02 * s_behind["triangles"]
    assert s_behind["polar"] > 0 and s_behind["sub_drawn"] > 0
    assert s_behind["dropped"] == 0
    assert s_loose["tessellated"] == 0


@pytest.mark.parametrize("target", [(0.0, 0.0, 0.0), (4.0, 2.5, 0.0), (0.0, 30.0, 10.0)])
def test_background_drawn_in_the_shadow_box_only_is_the_same_image(renderers, monkeypatch,
                                                                    target):
    """The flat background is the clear colour, and the background pass draws only the
    shadow: a black polygon inside its edge and the per-pixel test on a band across the edge
    (`shadow_polygons`), or the test over the shadow's pixel box (`shadow_scissor`) where the
    polygons do not apply. The image must equal the full-screen pass's, bit for bit, with the
    shadow centred, cut by the image's edge, and out of view."""
    from renderer import pipeline

    size = (200, 150)
    cam = looking_at((0.0, 2.0, -12.0), target, fov_deg=50.0, size=size)
    r = renderers(size)
    item = [DrawItem(r.upload(models.apollo()), place((3.0, 0.0, 4.0), 1.0))]
    boxed = r.render(cam, item).image
    in_view = pipeline.shadow_scissor(cam, pipeline.shadow_cos(cam)) is not None
    assert (pipeline.shadow_polygons(cam, pipeline.shadow_cos(cam)) is not None) == in_view
    monkeypatch.setattr(pipeline, "shadow_scissor", lambda *a, **k: "full")
    full = r.render(cam, item).image
    assert np.array_equal(boxed, full)
    assert (full.max(axis=2) == 0).sum() > 0 or target[1] > 10   # the shadow is in view


@pytest.mark.parametrize("where, velocity", [((3.0, 1.0, 2.0), (0.0, 0.0, 0.0)),
                                             ((0.4, 0.2, 9.0), (0.0, 0.0, 0.0)),
                                             ((3.0, 1.0, 2.0), (0.0, 0.6, 0.0))])
def test_culled_triangles_draw_nothing(renderers, where, velocity):
    """Pass 3 leaves out of the plain list the triangles wholly off screen and those of a
    closed model whose three corners face away (the fragment stage would discard every
    fragment of them: it interpolates the corners' facing). The image must equal the one
    drawn with culling off, bit for bit: a sphere in front of the hole, one behind it (arcs,
    both orders) and one moving at 0.6 c across the view (the facing is the moving
    surface's); and in front of the hole about half the sphere's triangles are culled."""
    size = (200, 150)
    cam = looking_at((0.0, 0.0, -20.0), fov_deg=50.0, size=size)
    culled, kept = renderers(size), renderers(size, cull=False)
    model = models.sphere()
    item = lambda r: [DrawItem(r.upload(model), place(where, 1.0), velocity=velocity)]
    a = culled.render(cam, item(culled), stats=True)
    b = kept.render(cam, item(kept), stats=True)
    assert np.array_equal(a.image, b.image)
    assert b.stats["culled"] == 0 and a.stats["culled"] > 0
    if where[2] < 5.0 and velocity == (0.0, 0.0, 0.0):
        assert a.stats["culled"] > 0.3 * a.stats["triangles"]


def test_flush_reaches_the_driver(renderers, monkeypatch):
    """`renderer.gl.flush` (glFlush through the GL library: moderngl has none) resolves here,
    so the frame hands each order's draws to llvmpipe's raster threads early instead of
    silently doing nothing; and a frame with it equals one drawn with it off, bit for bit."""
    from renderer import gl, pipeline

    assert gl._gl_flush() is not None
    size = (200, 150)
    cam = looking_at((0.0, 0.0, -20.0), fov_deg=50.0, size=size)
    r = renderers(size)
    item = [DrawItem(r.upload(models.apollo()), place((0.3, 0.0, 10.0), 2.0))]
    with_flush = r.render(cam, item).image
    monkeypatch.setattr(pipeline, "flush", lambda: None)
    assert np.array_equal(with_flush, r.render(cam, item).image)


def test_pass_profile_times_every_pass_and_leaves_the_image(renderers):
    """render(profile=True) reports each pass that ran (compute passes, each list's draw for
    both orders, the background; ms >= 0, the tessellation draw of a model behind the hole
    well above zero) and draws the same image as without."""
    size = (200, 150)
    cam = looking_at((0.0, 0.0, -20.0), fov_deg=60.0, size=size)
    r = renderers(size)
    item = [DrawItem(r.upload(models.apollo()), place((0.3, 0.0, 10.0), 2.0))]
    plain = r.render(cam, item)
    prof = r.render(cam, item, profile=True)
    assert np.array_equal(plain.image, prof.image)
    assert plain.profile == {}
    expected = ({f"compute pass {k}" for k in (1, 2, "2b", 3, 4, 5, 6, 7, 8)} | {"background"}
                | {f"draw {kind} (order {o})" for kind in ("plain", "tess", "polar")
                   for o in (1, 2)})
    assert set(prof.profile) == expected
    assert all(ms >= 0 for ms in prof.profile.values())
    assert prof.profile["draw tess (order 1)"] > 0.05


# ---------------------------------------------------------------- horizon, colour
def test_object_through_the_horizon_and_colour_shift(renderers):
    """A sphere straddling the horizon draws without GL errors and without triangles inside
    r <= 1 (they are culled or dropped); a static sphere near the hole is red-shifted (e < 1,
    red over blue rises when the shift is on), and one moving towards the viewer is bluer."""
    size = (320, 240)
    cam = looking_at((0.0, 0.0, -15.0), fov_deg=60.0, size=size)
    r = renderers(size)
    sph = r.upload(models.sphere(colour=(0.9, 0.9, 0.9)))
    straddle = r.render(cam, [DrawItem(sph, place((0.0, 0.0, 0.8), 0.9))], stats=True)
    assert straddle.stats["culled"] + straddle.stats["dropped"] > 0

    def rb(frame):
        px = frame.image.reshape(-1, 3).astype(float)
        lit = px.max(1) > 30
        return px[lit, 0].sum() / px[lit, 2].sum()

    near = [DrawItem(sph, place((4.0, 0.0, 0.0), 0.8))]
    off = rb(r.render(cam, near, colour_shift=False, ambient=1.0))
    grav = rb(r.render(cam, near, colour_shift=True, ambient=1.0))
    towards = [DrawItem(sph, place((4.0, 0.0, 0.0), 0.8), velocity=(0.0, 0.0, -0.3))]
    blue = rb(r.render(cam, towards, colour_shift=True, ambient=1.0))
    assert grav > 1.05 * off
    assert blue < 0.95 * grav


def test_blackbody_colours():
    """Planck through the CIE fit: 6500 K is near white (D65 within 6% a channel), colours get
    bluer with temperature, and the temperature of a blackbody's own colour is recovered."""
    from renderer import colour

    w = colour.blackbody_rgb(6500.0)
    assert np.all(np.abs(w - 1.0) < 0.06)
    ts = np.array([2000.0, 4000.0, 8000.0, 16000.0])
    rgb = colour.blackbody_rgb(ts)
    assert np.all(np.diff(rgb[:, 2] / rgb[:, 0]) > 0)
    got = colour.temperature(np.clip(rgb, 0, None))
    assert np.all(np.abs(np.log(got / ts)) < 0.03)


# ---------------------------------------------------------------- models
def test_builtin_models_have_the_papers_counts():
    a, s = models.apollo(), models.shuttle()
    assert len(a.faces) == 9100 and abs(len(a.vertices) - 4594) < 100
    assert abs(len(s.faces) - 27096) < 0.02 * 27096
    for m in (a, s, models.sphere()):
        assert np.all(np.isfinite(m.vertices)) and m.faces.max() < len(m.vertices)
        assert np.allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-5)


@pytest.mark.parametrize("ext", ["obj", "stl", "ply", "glb"])
def test_trimesh_formats_load(tmp_path, ext):
    import trimesh

    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    path = tmp_path / f"box.{ext}"
    box.export(path)
    m = models.load(path)
    assert len(m.faces) == 12
    ext_got = m.vertices.max(0) - m.vertices.min(0)
    np.testing.assert_allclose(ext_got, (1.0, 2.0, 3.0), atol=1e-6)


def _assimp_models():
    base = Path("/usr/share/assimp/models/3DS")
    if not base.is_dir():
        pytest.skip("real .3DS files come from Debian's assimp-testmodels: "
                    "apt-get install assimp-testmodels")
    return base


def test_3ds_reader_on_real_files(tmp_path, render_cache):
    """Debian's assimp-testmodels .3DS files: the rotating cube file is a closed box (8
    distinct corners, every edge shared by two triangles, sides and face diagonals of a box);
    every file reads with finite vertices and valid faces; `bhlut render file.3ds` renders it
    on the demo orbit; a truncated file is refused with a one-line error."""
    from renderer.reader_3ds import load_3ds

    base = _assimp_models()
    files = sorted(base.glob("*.3[dD][sS]"))
    assert len(files) >= 5
    for f in files:
        m = load_3ds(f)
        assert len(m.faces) > 0 and np.all(np.isfinite(m.vertices))
        assert m.faces.max() < len(m.vertices)
    cube = load_3ds(base / "RotatingCube.3DS")
    corners, inv = np.unique(np.round(cube.vertices, 4), axis=0, return_inverse=True)
    assert len(corners) == 8 and len(cube.faces) == 12
    f = inv.ravel()[cube.faces]
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    assert np.all(counts == 2), "not a closed surface"
    # a box: 12 sides in three groups of four equal lengths a, b, c, and 6 face diagonals
    # sqrt(a^2 + b^2), sqrt(b^2 + c^2), sqrt(a^2 + c^2), two each
    L = np.sort(np.linalg.norm(corners[uniq[:, 0]] - corners[uniq[:, 1]], axis=1))
    sides, diags = L[:12].reshape(3, 4), L[12:].reshape(3, 2)
    np.testing.assert_allclose(sides, sides[:, :1] * np.ones((1, 4)), rtol=1e-4)
    a, b, c = sides[:, 0]
    np.testing.assert_allclose(np.sort(diags[:, 0]), np.sort(np.sqrt([a * a + b * b, b * b + c * c,
                                                                      a * a + c * c])), rtol=1e-4)
    bad = tmp_path / "cut.3ds"
    bad.write_bytes((base / "fels.3ds").read_bytes()[:1000])
    with pytest.raises(ValueError, match="not a readable .3DS file"):
        load_3ds(bad)
    env = {"BHLUT_CACHE_DIR": str(render_cache)}
    out = tmp_path / "fels.png"
    r = run_cli("render", str(base / "fels.3ds"), "--size", "160x120", "--time", "5",
                "--out", str(out), env=env)
    assert r.returncode == 0, r.stderr
    from PIL import Image

    assert (np.asarray(Image.open(out)).max(-1) > 60).sum() > 20
    r = run_cli("render", str(bad), "--size", "160x120", "--out", str(tmp_path / "b.png"),
                env=env)
    assert r.returncode == 2 and "not a readable .3DS file" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "b.png").exists()


# ---------------------------------------------------------------- scenes and the CLI
README_SCENE = ROOT / "examples" / "orbit.toml"


def test_readme_scene_parses_and_bad_scenes_are_refused(tmp_path):
    sc = scene_mod.load(README_SCENE)
    assert sc.objects and sc.camera.size == (800, 600)
    assert sc.period() == pytest.approx(2 * math.pi / math.sqrt(0.5 / 8.0 ** 3))
    bad = {
        "observer inside": ({"observer": {"position": [0, 0, 0.5]}}, "observer distance"),
        "unknown field": ({"objects": [{"model": "apollo", "sise": 1}]}, "unknown field 'sise'"),
        "fov": ({"observer": {"fov": 200}}, "observer.fov"),
        "faster than light": ({"objects": [{"velocity": [1.5, 0, 0]}]}, "slower than light"),
        "orbit in the photon sphere": ({"objects": [{"orbit": {"radius": 1.2}}]},
                                       "orbit.radius"),
        "objects not a list": ({"objects": {"model": "apollo"}}, "objects must be a list"),
    }
    for name, (doc, msg) in bad.items():
        doc = {"objects": [{"model": "apollo"}], **doc}
        with pytest.raises(ValueError, match=msg):
            scene_mod.from_dict(doc)
    # a scene without objects is the hole, its shadow and the sky (tests/test_sky.py)
    assert scene_mod.from_dict({"objects": []}).objects == []
    assert scene_mod.from_dict({}).objects == []


def run_cli(*args, env=None):
    e = dict(os.environ, **(env or {}))
    return subprocess.run(BHLUT + list(args), capture_output=True, text=True, env=e,
                          timeout=600)


def test_scene_table_file_gives_its_layers_from_the_header(tmp_path, monkeypatch):
    """With `[table] file` the slice is solved on the file's own layers, read from its header
    alone: a file whose payload is damaged still gives them (the 3D texels are not read), while
    drawing from the 3D table itself (`slice = false`) refuses it."""
    import bhlut
    from bhlut import store
    from renderer import scene_table

    monkeypatch.setenv("BHLUT_CACHE_DIR", str(tmp_path / "cache"))
    prm = bhlut.MeshParams(u_k=7.0, t_k=3.0)
    table = bhlut.build(bhlut.Grid(8, 16, 16), prm, (1, 2), progress=False)
    path = bhlut.save_table(table, tmp_path / "t.bhlut")
    raw = bytearray(path.read_bytes())
    raw[-8] ^= 0x10
    path.write_bytes(bytes(raw))
    doc = {"objects": [{"model": "sphere"}], "orders": [2], "table": {"file": str(path)},
           "observer": {"position": [0, 0, -12]}}
    got = scene_table.for_scene(scene_mod.from_dict(doc), quiet=True)
    assert got.orders == (2,) and got.shape == "slice"
    lay = got.layer(2)
    assert lay.params == prm and lay.viewer == (12.0, 12.0) and tuple(lay.grid) == (1, 64, 64)
    assert store.table_path([lay]).is_file()
    with pytest.raises(bhlut.TableFileError, match="checksum"):
        scene_table.for_scene(scene_mod.from_dict({**doc, "table": {"file": str(path),
                                                                    "slice": False}}))


def test_cli_render_png_mp4_and_model_file(tmp_path, render_cache, capsys, monkeypatch):
    """`bhlut render` writes a PNG of a scene, an MP4 of an orbit and a PNG of a bare model
    file on the demo orbit; bad input exits 2 with one line and writes nothing."""
    import trimesh
    from PIL import Image

    env = {"BHLUT_CACHE_DIR": str(render_cache)}
    png = tmp_path / "f.png"
    r = run_cli("render", str(README_SCENE), "--size", "320x240", "--out", str(png), env=env)
    assert r.returncode == 0, r.stderr
    img = np.asarray(Image.open(png))
    assert img.shape == (240, 320, 3) and (img.max(-1) > 60).sum() > 100
    assert "fps" in r.stderr
    mp4 = tmp_path / "o.mp4"
    r = run_cli("render", "apollo", "--frames", "4", "--size", "160x120", "--out", str(mp4),
                "--quiet", env=env)
    assert r.returncode == 0, r.stderr
    assert mp4.read_bytes()[4:8] == b"ftyp"
    obj = tmp_path / "box.obj"
    trimesh.creation.icosphere(subdivisions=2).export(obj)
    r = run_cli("render", str(obj), "--size", "160x120", "--time", "3", "--out",
                str(tmp_path / "m.png"), env=env)
    assert r.returncode == 0, r.stderr
    from helpers import run_main

    monkeypatch.setenv("BHLUT_CACHE_DIR", str(render_cache))
    for args, msg in [(["nope.toml", "--out", str(tmp_path / "x.png")], "does not exist"),
                      (["apollo", "--out", str(tmp_path / "x.jpg")], "--out must end"),
                      (["apollo", "--frames", "3", "--out", str(tmp_path / "x.png")], ".mp4"),
                      (["apollo", "--size", "0x5", "--out", str(tmp_path / "x.png")], "--size"),
                      (["apollo", "--frames", "0", "--out", str(tmp_path / "x.mp4")], "--frames")]:
        rc, _, err = run_main(["render", *args], capsys)
        assert rc == 2 and msg in err and "Traceback" not in err, err
        assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "x.mp4").exists()
    monkeypatch.setenv("DISPLAY", "")
    monkeypatch.setenv("WAYLAND_DISPLAY", "")
    rc, _, err = run_main(["view", "apollo"], capsys)
    assert rc == 2 and "needs a display" in err


@pytest.mark.parametrize("t", [0.0, 4.0])
def test_model_behind_the_hole_draws_no_chords(renderers, render_table, t):
    """The Einstein-ring case (the demo model exactly behind the hole at t = 0, and just past
    it at t = 4; 800x600): every lit pixel
    lies in the annulus spanned by the images of points sampled over the model's surface (28 a
    triangle, host twin), give or take 3 px (the rule's 1 px, the samples missing the true
    extreme, pixel centres). A triangle drawn straight across the ring (a chord) falls far
    inside it: without the rule on generated triangles the lit pixels reach 60 px from the
    hole's centre against the surface's 183 px."""
    size = (800, 600)
    sc = scene_mod.load("apollo")
    cam = Camera(sc.camera.position, sc.camera.forward, sc.camera.up, 40.0, size)
    model = models.apollo()
    m, vel, spin = sc.objects[0].placement(t)
    W = (np.c_[model.vertices, np.ones(len(model.vertices))] @ m.T)[:, :3]
    g = np.array([(i, j) for i in range(7) for j in range(7 - i)]) / 6.0
    bary = np.c_[g, 1.0 - g.sum(1)]
    surface = np.einsum("kb,fbd->fkd", bary, W[model.faces.astype(int)]).reshape(-1, 3)
    hole = cam.pixel(-np.asarray(cam.position) / np.linalg.norm(cam.position))
    for order in (1, 2):
        r = renderers(size, orders=(order,))
        frame = r.render(cam, [DrawItem(r.upload(model), m)], background=(0, 0, 0),
                         ambient=1.0, colour_shift=False, stats=True)
        # the hard case: the rule on generated triangles cuts or drops some here (the compute
        # tessellator's finer grid drops none at t = 0, the tessellation stages' dropped 85)
        assert frame.stats["sub_dropped"] + frame.stats["sub_cut"] + frame.stats["dropped"] > 0
        d, _, _, _, ok = project.image(render_table, order, cam.position, surface)
        rs = np.linalg.norm(cam.pixel(d[ok]) - hole, axis=1)
        ys, xs = np.nonzero(frame.image.max(-1) > 40)
        rp = np.hypot(xs + 0.5 - hole[0], ys + 0.5 - hole[1])
        assert rp.size > 500
        assert rp.min() >= rs.min() - 3.0 and rp.max() <= rs.max() + 3.0, (
            order, rp.min(), rs.min(), rp.max(), rs.max())


def traced_capture_angle(v):
    """The angle from the hole within which a static viewer at v sees only the hole: rays
    traced back (scipy DOP853, Binet equation, a = 1) are captured (u reaches 1) for psi below
    it and escape for psi above; bisection to 1e-10 rad. Shares no code with bhlut."""

    def captured(psi):
        def horizon(phi, y):
            return y[0] - 1.0

        def escape(phi, y):
            return y[0] - 0.02 / v

        horizon.terminal = escape.terminal = True
        sol = solve_ivp(binet, (0.0, 40.0), backward_ray_start(v, psi), method="DOP853",
                        rtol=1e-12, atol=1e-14, events=(horizon, escape))
        return len(sol.t_events[0]) > 0

    lo, hi = 1e-3, math.pi - 1e-3
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if captured(mid) else (lo, mid)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("v", [3.0, 30.0])
def test_shadow_radius_matches_traced_capture_angle(renderers, v):
    """The hole's shadow (background pass) has the angular radius of the traced capture angle
    (independent integrator) within 1 px along the image's horizontal axis."""
    size = (400, 300)
    fov = 120.0 if v < 10 else 30.0
    cam = looking_at((0.0, 0.0, -v), fov_deg=fov, size=size)
    r = renderers(size)
    frame = r.render(cam, [], background=(1.0, 1.0, 1.0))
    row = frame.image[size[1] // 2, :, 0]
    dark = np.flatnonzero(row < 128)
    measured = 0.5 * (dark.max() + 1 - dark.min())          # half the dark run, in pixels
    expected = cam.focal_px * math.tan(traced_capture_angle(v))
    assert abs(measured - expected) <= 1.0, (measured, expected)


def arcs_scene(r, size):
    """The peer's scene near alignment: observer at r = 20, a sphere of radius 0.5
    at r = 3, 10 deg off the far axis, 25.2 deg field: its primary image an arc, much of it
    tessellated near the axis."""
    a = np.radians(170.0)
    cam = looking_at((20.0, 0.0, 0.0), up=(0.0, 0.0, 1.0), fov_deg=25.2, size=size)
    mesh = r.upload(models.sphere(radius=1.0))
    return cam, [DrawItem(mesh, place((3 * np.cos(a), 3 * np.sin(a), 0.0), 0.5))]


def test_tessellated_arcs_have_no_cracks(renderers):
    """The arc of a sphere near alignment, 800x600: no background pixel inside the lit image
    (a hole of the filled mask). The arc is simply connected, so a hole is a crack between
    patches: with generated edges on a patch's boundary cut (and the neighbour's not), the
    compute tessellator opens 6 such pixels here."""
    from scipy.ndimage import binary_fill_holes

    size = (800, 600)
    r = renderers(size)
    cam, items = arcs_scene(r, size)
    frame = r.render(cam, items, background=(0.0, 0.0, 1.0), stats=True)
    assert frame.stats["tessellated"] > 100 and frame.stats["sub_cut"] > 0
    lit = frame.image[..., 2] < 200     # the sphere is grey, the background blue, the hole black
    assert lit.sum() > 10000
    holes = binary_fill_holes(lit) & ~lit
    assert holes.sum() == 0, list(zip(*np.nonzero(holes)))[:10]


def test_compute_tessellator_grows_its_buffers(gl_ctx, render_table, renderers, monkeypatch):
    """A renderer whose compute tessellator starts with room for 64 generated vertices grows
    its buffers on the first frame that needs more, draws that frame again, and gives the image
    of a renderer that had room from the start, bit for bit."""
    from renderer import gpu_model

    size = (400, 300)
    ref = renderers(size)
    cam, items = arcs_scene(ref, size)
    want = ref.render(cam, items)
    monkeypatch.setattr(gpu_model, "SUB_START", 64)
    small = Renderer(render_table, size, ctx=gl_ctx)
    cam, items2 = arcs_scene(small, size)
    assert all(c == (64, 64) for c in items2[0].model.sub_caps.values())
    got = small.render(cam, items2, stats=True)
    assert all(c[0] > 64 and c[1] > 64 for c in items2[0].model.sub_caps.values())
    assert got.stats["tessellated"] > 0
    assert np.array_equal(got.image, want.image)


def test_quantity_g_is_the_gravitational_ratio_for_a_static_emitter(renderers):
    """render(quantity="g"): the frequency ratio per pixel, a float image. For a static
    sphere of radius 0.1 at r = 5 seen by a static viewer at r = 20 it is the closed form
    sqrt((1 - 1/r_e) / (1 - 1/20)) over the sphere's radii r_e in [4.9, 5.1] (0.9157-0.9196),
    to 1e-4 (the table's e and float32); 0 off the object."""
    size = (160, 120)
    r = renderers(size)
    cam = looking_at((0.0, 0.0, -20.0), target=(0.0, 0.0, 0.0), fov_deg=20.0, size=size)
    item = [DrawItem(r.upload(models.sphere()), place((1.0, 0.0, -2.0 * np.sqrt(6.0)), 0.1))]
    g = r.render(cam, item, quantity="g").image
    assert g.dtype == np.float32 and g.shape == (120, 160)
    on = g > 0
    assert on.sum() > 20 and (g[~on] == 0).all()
    lo, hi = (np.sqrt((1.0 - 1.0 / re) / (1.0 - 1.0 / 20.0)) for re in (4.9, 5.1))
    assert g[on].min() >= lo - 1e-4 and g[on].max() <= hi + 1e-4, (g[on].min(), g[on].max())
    with pytest.raises(ValueError, match="quantity"):
        r.render(cam, item, quantity="T")
