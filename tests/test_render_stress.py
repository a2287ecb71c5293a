"""The renderer under stress: the same image every time, the Einstein ring against a per-pixel
reference that shares no code with it, closed models' sides, and awkward scenes (viewer by the
horizon, objects through it or across r = 1000, a vertex at the viewer, degenerate and huge
triangles, a model of 1,000,000 triangles) drawn without GL error or non-finite vertex."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import binary_erosion

from reference import sphere_on_axis_image
from renderer import models, triangle_model as model_mod
from renderer.camera import looking_at
from renderer.pipeline import DrawItem
from renderer.split import split_large
from test_render import place, rot_x

RING_SIZE = (400, 300)


def ring_scene(r, size=RING_SIZE):
    """The ring scene: observer at r = 20, a lit sphere of radius 0.5 at r = 3 on the far
    axis, 25 deg field, ambient 0.6, light at the observer."""
    cam = looking_at((0.0, 0.0, -20.0), fov_deg=25.0, size=size)
    mesh = r.upload(models.sphere(colour=(1.0, 1.0, 1.0)))
    return cam, [DrawItem(mesh, place((0.0, 0.0, 3.0), 0.5, rot_x(90.0)))]


def test_a_scene_renders_the_same_every_time(gl, renderers):
    """Bit-identical frames: four of the ring scene (both orders: the order-2 image meets the
    order-1 image there) from one renderer, and one from a second renderer, and a frame of an
    open model (two-sided) with tessellated triangles. Before the lists were compacted in
    triangle order, four ring frames differed pairwise at 5,500-8,600 pixels (order 1 alone)."""
    r = renderers(RING_SIZE)
    cam, items = ring_scene(r)
    frames = [r.render(cam, items, background=(0, 0, 0), ambient=0.6).image for _ in range(4)]
    other = renderers(RING_SIZE, max_depth=6, tol_px=1.0, cull=True)  # (a second instance)
    assert other is not r
    cam2, items2 = ring_scene(other)
    frames.append(other.render(cam2, items2, background=(0, 0, 0), ambient=0.6).image)
    assert (frames[0].max(-1) > 10).sum() > 1000      # the ring is there
    for f in frames[1:]:
        assert np.array_equal(f, frames[0]), int((f != frames[0]).any(-1).sum())
    shuttle = r.upload(models.shuttle())
    near = [DrawItem(shuttle, place((0.8, 0.2, 6.0), 2.0, rot_x(30.0)))]
    cam3 = looking_at((0.0, 0.0, -12.0), fov_deg=50.0, size=RING_SIZE)
    a, b = (r.render(cam3, near, stats=True) for _ in range(2))
    assert a.stats["tessellated"] > 0
    assert np.array_equal(a.image, b.image)


@pytest.fixture(scope="module")
def ring_reference():
    cam = looking_at((0.0, 0.0, -20.0), fov_deg=25.0, size=RING_SIZE)
    return sphere_on_axis_image(20.0, 3.0, 0.5, RING_SIZE, cam.focal_px, 0.6)


def test_einstein_ring_against_a_per_pixel_reference(gl, renderers, ring_reference):
    """The ring scene (both orders) against the independent per-pixel tracer
    (tests/reference.py: its own RK4 backward rays, the renderer's lighting rule).

    Where the renderer draws a ring pixel it is within 10 % of the reference at 99.5 % of the
    ring's interior pixels (measured 100.0 %; 91 % before closed models' back sides were
    discarded: through gaps in the front the back side, shaded from the other side, showed as
    speckles). Coverage (the reference's ring pixels drawn): 99.85 % at 400x300 since the
    geometry stage cuts generated edges that bend by 1-4 px in two instead of dropping them
    (88 % before), 100 % with the triangles the axis pierces drawn as polar patches (the
    default; at 800x600: 97.3 %). The ring's position: every drawn pixel
    within 1 px of the reference's ring."""
    ref, order = ring_reference
    ring = (order >= 1) & (order <= 2)
    interior = binary_erosion(ring, iterations=1)
    near_ring = binary_erosion(~ring, iterations=1)   # over 1 px from the reference's ring
    for polar in (False, True):
        r = renderers(RING_SIZE, polar=polar)
        cam, items = ring_scene(r)
        frame = r.render(cam, items, background=(0, 0, 0), ambient=0.6, colour_shift=False,
                         stats=True)
        img = frame.image.astype(float).mean(-1)
        drawn = interior & (img > 10)
        off = np.abs(img - ref) > 0.1 * np.maximum(ref, 1.0)
        assert off[drawn].mean() <= 0.005, off[drawn].mean()
        # 0.5 % of ring pixels off, dark ones counted
        assert drawn.sum() / interior.sum() >= 0.995, (polar, drawn.sum() / interior.sum())
        assert ((img > 10) & near_ring).sum() == 0
        assert (frame.stats["polar"] > 0) == polar


def test_einstein_ring_at_800x600(gl, renderers):
    """The ring scene at 800x600 against the per-pixel reference: within 10 %
    at 99.5 % of the drawn ring pixels, and drawn at 99.5 % of the reference's ring (measured
    100.0 % since the compute tessellator; 97.35 % with GL's tessellation stages, 89.6 % at the
    the paper's way). Pixels drawn over 1 px outside the reference's ring: at most 10 (measured 2,
    where the renderer's and the reference's thin secondary images of the sphere's near cap
    disagree, not understood; the tessellation stages drew 9)."""
    size = (800, 600)
    cam = looking_at((0.0, 0.0, -20.0), fov_deg=25.0, size=size)
    ref, order = sphere_on_axis_image(20.0, 3.0, 0.5, size, cam.focal_px, 0.6)
    ring = (order >= 1) & (order <= 2)
    interior = binary_erosion(ring, iterations=1)
    near_ring = binary_erosion(~ring, iterations=1)
    r = renderers(size)
    cam, items = ring_scene(r, size)
    img = r.render(cam, items, background=(0, 0, 0), ambient=0.6,
                   colour_shift=False).image.astype(float).mean(-1)
    drawn = interior & (img > 10)
    off = np.abs(img - ref) > 0.1 * np.maximum(ref, 1.0)
    assert off[drawn].mean() <= 0.005, off[drawn].mean()
    assert drawn.sum() / interior.sum() >= 0.995, drawn.sum() / interior.sum()
    assert ((img > 10) & near_ring).sum() <= 10


ALIGNED_SIZE = (256, 256)


@pytest.fixture(scope="module")
def aligned_reference():
    cam = looking_at((0.0, 0.0, -20.0), fov_deg=40.0, size=ALIGNED_SIZE)
    return sphere_on_axis_image(20.0, 10.0, 1.0, ALIGNED_SIZE, cam.focal_px, 1.0)


@pytest.mark.parametrize("orders", [(1,), (2,), (1, 2)])
def test_each_order_of_a_sphere_behind_the_hole_against_a_per_pixel_reference(
        gl, renderers, aligned_reference, orders):
    """A sphere of radius 1 at r = 10 exactly behind the hole, observer at r = 20, 40 deg
    field, 256x256, ambient 1: each image order drawn alone, and both, against the per-pixel
    tracer (tests/reference.py), which gives every pixel the order of the ray that hits.

    The order-2 image is an annulus inside the Einstein ring, continuous with the order-1
    one across it; its part next to the ring is the image of the sphere's triangles that the
    axis pierces (drawn as polar patches). Checked per order: every interior pixel of the
    reference's image drawn (no dark circle), nothing drawn over 1 px outside it, and the
    lit-pixel count within 3 % (order 2 alone drew 930 of 1,116 while its pierced triangles
    were dropped). Both orders: at most 100 pixels disagree (measured 58; GYOTO's image of the
    same scene is this reference's to the pixel, benchmarks/gyoto_images.py). The sphere is
    96 x 48 segments: the built-in 48 x 24 one, an inscribed polyhedron, sits inside the true
    sphere by R (1 - cos 3.75 deg), which the ring's magnification makes 124 more pixels."""
    ref, order = aligned_reference
    want = np.isin(order, orders)
    r = renderers(ALIGNED_SIZE, orders=orders)
    cam = looking_at((0.0, 0.0, -20.0), fov_deg=40.0, size=ALIGNED_SIZE)
    mesh = r.upload(models.sphere(n_around=96, n_rings=48, colour=(1.0, 1.0, 1.0)))
    items = [DrawItem(mesh, place((0.0, 0.0, 10.0), 1.0, rot_x(90.0)))]
    lit = r.render(cam, items, background=(0, 0, 0), ambient=1.0,
                   colour_shift=False).image.mean(-1) > 10
    assert (binary_erosion(want) & ~lit).sum() == 0
    assert (binary_erosion(~want) & lit).sum() == 0
    assert abs(int(lit.sum()) - int(want.sum())) <= 0.03 * want.sum(), (lit.sum(), want.sum())
    if orders == (1, 2):
        assert (lit != want).sum() <= 100, (lit != want).sum()


def test_closed_models_get_outward_normals_and_open_ones_stay_two_sided():
    """`model.outward`: the built-in sphere is closed and wound outward; the same sphere
    wound inward gets its normals turned out; two spheres, one inverted, each outward; a
    sphere with one triangle removed is open (drawn two-sided, normals kept)."""
    s = models.sphere(n_around=16, n_rings=8)
    radial = s.vertices / np.linalg.norm(s.vertices, axis=1, keepdims=True)
    n, closed = model_mod.outward(s)
    assert closed and np.all(np.einsum("ij,ij->i", n, radial) > 0.5)
    inv = model_mod.make("inv", s.vertices, s.faces[:, ::-1], (1, 1, 1))
    assert np.all(np.einsum("ij,ij->i", inv.normals, radial) < -0.5)   # winding inward
    n, closed = model_mod.outward(inv)
    assert closed and np.all(np.einsum("ij,ij->i", n, radial) > 0.5)
    moved = model_mod.make("moved", inv.vertices + np.float32(5.0), inv.faces, (1, 1, 1))
    both = model_mod.merge("both", [s, moved])
    n, closed = model_mod.outward(both)
    centres = np.concatenate([np.zeros_like(s.vertices), np.full_like(s.vertices, 5.0)])
    out = both.vertices - centres
    assert closed and np.all(np.einsum("ij,ij->i", n, out) > 0)
    hole = model_mod.make("hole", s.vertices, s.faces[1:], (1, 1, 1))
    n, closed = model_mod.outward(hole)
    assert not closed and np.array_equal(n, hole.normals)


def _tri_model(name, vertices, faces):
    return model_mod.make(name, np.asarray(vertices, np.float64), np.asarray(faces),
                          (0.9, 0.8, 0.7))


AWKWARD = {
    # name: (viewer position, what is drawn); inside the photon sphere the viewer looks away
    # from the hole (towards it the shadow fills the view)
    "viewer inside the photon sphere (v = 1.2)": ((0.0, 0.0, -1.2), "sphere_out"),
    "viewer by the horizon (v = 1.001)": ((0.0, 0.0, -1.001), "sphere_out"),
    "object crossing the horizon": ((0.0, 0.0, -12.0), "sphere_horizon"),
    "object straddling r = 1000": ((0.0, 0.0, -30.0), "wall_1000"),
    "vertex at the viewer": ((0.0, 0.0, -8.0), "vertex_at_viewer"),
    "degenerate triangles": ((0.0, 0.0, -8.0), "degenerate"),
    "triangle larger than the view": ((0.0, 0.0, -8.0), "huge"),
    "triangle larger than the view, not cut": ((0.0, 0.0, -8.0), "huge_uncut"),
}


def _awkward_items(r, what, viewer):
    if what == "sphere_out":
        return [DrawItem(r.upload(models.sphere()), place((0.5, 0.3, -6.0), 1.0))]
    if what == "sphere_horizon":
        return [DrawItem(r.upload(models.sphere()), place((0.3, 0.0, 0.0), 1.2))]
    if what == "wall_1000":   # from r = 670 to r = 1160 (the weak-field path past 1000)
        m = _tri_model("wall", [(300, -200, 560), (700, -200, 900), (400, 300, 800)],
                       [(0, 1, 2)])
        return [DrawItem(r.upload(m), np.eye(4))]
    if what == "vertex_at_viewer":   # (its triangles have no image there and are dropped)
        m = _tri_model("tri", [viewer, (1.0, 0.0, 0.0), (0.0, 1.0, 2.0), (2.0, 1.0, 1.0),
                               (2.0, -1.0, 1.0)], [(0, 1, 2), (1, 3, 4), (0, 4, 3)])
        return [DrawItem(r.upload(m), np.eye(4))]
    if what == "degenerate":
        m = _tri_model("deg", [(1, 0, 2), (1, 0, 2), (2, 1, 2), (3, 2, 2), (0, 1, 3)],
                       [(0, 1, 2), (2, 3, 2), (0, 2, 3), (0, 3, 4)])
        return [DrawItem(r.upload(m), np.eye(4))]
    if what in ("huge", "huge_uncut"):
        # a wall 800 wide between the viewer and the hole, and a floor 800 wide under it, cut
        # on upload as a scene's still objects are (renderer/split.py)
        m = _tri_model("wall", [(-400, -400, -4), (400, -400, -4), (400, 400, -4),
                                (-400, 400, -4), (-400, -3, -400), (400, -3, -400),
                                (400, -3, 400), (-400, -3, 400)],
                       [(0, 1, 2), (0, 2, 3), (4, 5, 6), (4, 6, 7)])
        return [DrawItem(r.upload(m if what == "huge_uncut" else split_large(m, np.eye(4))),
                         np.eye(4))]
    raise KeyError(what)


@pytest.mark.parametrize("name", list(AWKWARD))
def test_awkward_scenes_render(gl, renderers, name):
    """Each scene renders with no GL error (the `gl` fixture), every vertex image finite where
    the vertex is drawn, and something drawn (the objects are in view). The triangles larger
    than the view (a wall 4 from the viewer, between it and the hole): uncut, their edges leave
    the view (to psi near 90 deg and beyond) and fail the paper's edge rule at the largest
    depth, so they are dropped whole, counted as such; cut on upload (renderer/split.py, as a
    scene's still objects are) the wall covers the whole view."""
    viewer, what = AWKWARD[name]
    size = (160, 120)
    r = renderers(size)
    target = {"sphere_out": (0.0, 0.0, -100.0), "wall_1000": (500.0, 0.0, 770.0)}.get(
        what, (0.0, 0.0, 0.0))
    cam = looking_at(viewer, target, fov_deg=70.0, size=size)
    items = _awkward_items(r, what, viewer)
    frame = r.render(cam, items, background=(0, 0, 0), ambient=1.0, stats=True)
    for it in items:
        for o in r.orders:
            vimg = np.frombuffer(it.model.vimg[o].read(), np.float32).reshape(-1, 12)
            vimg = vimg[: it.model.vertices]
            ok = vimg[:, 7] > 0.5
            assert np.isfinite(vimg[ok]).all(), (name, o)
    assert frame.stats["triangles"] > 0
    if what == "huge_uncut":
        assert frame.stats["dropped"] == frame.stats["triangles"]
        return
    if what == "huge":
        assert (frame.image.max(-1) > 0).all(), (frame.image.max(-1) > 0).mean()
    assert (frame.image.max(-1) > 0).any(), (name, frame.stats)


def test_a_million_triangles(gl, renderers):
    """A sphere of 1,000,000 triangles draws (no GL error, the image close to the 2,208-triangle
    sphere's: the silhouettes differ by the coarse one's facets only). Peak memory and frame
    rate: benchmarks/stress_render.py."""
    size = (160, 120)
    r = renderers(size)
    cam = looking_at((0.0, 0.0, -12.0), fov_deg=40.0, size=size)
    big = models.sphere(n_around=1000, n_rings=501)
    assert len(big.faces) >= 1_000_000
    fine = r.render(cam, [DrawItem(r.upload(big), place((2.0, 0.0, 4.0), 1.0))],
                    background=(0, 0, 0), ambient=1.0).image
    coarse = r.render(cam, [DrawItem(r.upload(models.sphere()), place((2.0, 0.0, 4.0), 1.0))],
                      background=(0, 0, 0), ambient=1.0).image
    lit_f, lit_c = fine.max(-1) > 10, coarse.max(-1) > 10
    assert lit_f.sum() > 200
    assert (lit_f ^ lit_c).sum() <= 0.05 * lit_c.sum()


def test_large_triangles_are_cut_conforming_until_small_against_their_distance():
    """renderer/split.py: every edge of the cut wall and floor at most 0.5 times its distance
    from the hole (the horizon's radius the floor); the area kept; the cut conforming (every
    edge of the cut surface shared by two triangles, or on the original boundary: its length
    summed is the original boundary's); a closed model stays closed and its winding outward;
    a model with nothing large comes back as it was."""
    from renderer import split

    m = _awkward_model_huge()
    cut = split.split_large(m, np.eye(4))
    v = cut.vertices.astype(np.float64)
    f = cut.faces.astype(np.int64)
    e = np.sort(np.stack([f[:, [1, 2]], f[:, [2, 0]], f[:, [0, 1]]], 1).reshape(-1, 2), axis=1)
    length = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    dist = np.maximum(split._segment_distance(v[e[:, 0]], v[e[:, 1]]), 1.0)
    assert (length <= 0.5 * dist * (1 + 1e-6)).all()

    def area(model):
        w = model.vertices.astype(np.float64)[model.faces.astype(np.int64)]
        return 0.5 * np.linalg.norm(np.cross(w[:, 1] - w[:, 0], w[:, 2] - w[:, 0]), axis=1).sum()

    assert abs(area(cut) - area(m)) <= 1e-6 * area(m)
    keys, counts = np.unique(e[:, 0] * len(v) + e[:, 1], return_counts=True)
    assert set(counts) <= {1, 2}
    single = np.stack([keys[counts == 1] // len(v), keys[counts == 1] % len(v)], 1)
    rim = np.linalg.norm(v[single[:, 0]] - v[single[:, 1]], axis=1).sum()
    assert abs(rim - 2 * 3200.0) <= 1e-3   # two 800 x 800 squares' outlines: nothing inside
    big = models.sphere(radius=30.0, n_around=8, n_rings=4)
    cut_sphere = split.split_large(big, place((0.0, 0.0, 40.0), 1.0))
    assert len(cut_sphere.faces) > len(big.faces)
    n, closed = model_mod.outward(cut_sphere)
    assert closed and np.allclose(n, cut_sphere.normals, atol=1e-3)
    small = models.sphere()
    assert split.split_large(small, place((0.0, 0.0, 8.0), 1.0)) is small


def _awkward_model_huge():
    return _tri_model("wall", [(-400, -400, -4), (400, -400, -4), (400, 400, -4),
                               (-400, 400, -4), (-400, -3, -400), (400, -3, -400),
                               (400, -3, 400), (-400, -3, 400)],
                      [(0, 1, 2), (0, 2, 3), (4, 5, 6), (4, 6, 7)])
