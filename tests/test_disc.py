"""The accretion disc (renderer/disc.py): the Novikov-Thorne flux against its Newtonian limit
and its zero-torque edge; the frequency ratio of its Keplerian material seen face-on against
the closed form sqrt(1 - 3M/r) / sqrt(1 - 2M/v) (a = 1, M = 1/2); beaming brightens the
approaching side; scene fields refused in one line."""

from __future__ import annotations

import numpy as np
import pytest

from renderer import disc


def test_novikov_thorne_flux_limits():
    """Zero at the inner edge (no torque there), positive beyond; its peak at r = 9.55 M
    (4.77 here, a = 1: the value of Page & Thorne's Schwarzschild disc; the Newtonian
    zero-torque disc's is 49/36 r_in = 4.08); far out the Newtonian thin disc's
    1.5 M r^-3 (1 - sqrt(r_in / r)), the ratio within 1.2 / sqrt(r) of 1 (the inner edge's
    constant differs by O(1), so the correction falls as r^-1/2: measured 1.0-1.06 / sqrt(r))."""
    r = np.geomspace(3.0, 2000.0, 4000)
    f = disc.novikov_thorne_flux(r, 3.0)
    assert abs(f[0]) < 1e-12 and np.all(f[1:] > 0)
    rp = r[np.argmax(f)]
    assert abs(rp - 4.775) < 0.03, rp
    newton = 1.5 * 0.5 * r ** -3 * (1.0 - np.sqrt(3.0 / r))
    far = r > 100.0
    dev = np.abs(f[far] / newton[far] - 1.0)
    assert np.all(dev < 1.2 / np.sqrt(r[far])) and dev[-1] < dev[0] / 3


def test_temperature_profiles():
    spec = disc.DiscSpec(inner=3.0, outer=30.0, temperature=8000.0, profile="power")
    r = np.array([3.0, 6.0, 24.0])
    np.testing.assert_allclose(disc.temperature(r, spec), 8000.0 * (r / 3.0) ** -0.75)
    nt = disc.DiscSpec(inner=3.0, outer=30.0, temperature=8000.0)
    t = disc.temperature(np.linspace(3.0, 30.0, 300), nt)
    assert abs(t.max() - 8000.0) < 1.0 and t[0] == pytest.approx(1000.0)   # clamped cold edge


def test_face_on_disc_frequency_ratio(gl, renderers):
    """A viewer on the disc's axis sees light with no angular momentum about it, so the
    frequency ratio of material on circular geodesics is g = sqrt(1 - 1.5 / r) / sqrt(1 - 1 / v)
    exactly (transverse Doppler and gravitation). The renderer's per-vertex ratio (compute
    pass 1: the table's e times the Doppler factor along the bent ray's emission direction)
    within 2e-4 (the emission direction's float32 rounding and the table's e)."""
    from renderer.camera import Camera
    from renderer.pipeline import DrawItem

    size = (400, 300)
    v = 40.0
    cam = Camera((0.0, 0.0, -v), (0.0, 0.0, 1.0), fov_deg=60.0, size=size)
    m = disc.model(disc.DiscSpec(inner=3.0, outer=15.0, resolution=(12, 64)))
    r = renderers(size, orders=(1,))
    mesh = r.upload(m)
    r.render(cam, [DrawItem(mesh, np.eye(4), kepler=(0.0, 0.0, 1.0), emissive=True)])
    vimg = np.frombuffer(mesh.vimg[1].read(), np.float32).reshape(-1, 12)
    rad = np.linalg.norm(m.vertices.astype(np.float64), axis=1)
    expect = np.sqrt(1.0 - 1.5 / rad) / np.sqrt(1.0 - 1.0 / v)
    err = np.abs(vimg[:, 11] - expect)
    assert err.max() < 2e-4, err.max()


def test_beaming_brightens_the_approaching_side(gl, renderers):
    """Seen nearly edge-on, with beaming g^4 the approaching half of the disc is brighter than
    the receding half (measured 4.95x); with beaming and the colour shift off the halves match
    (the same disc mirrored), within 10 % (measured 0.02 %)."""
    from renderer.camera import looking_at
    from renderer.pipeline import DrawItem

    size = (400, 300)
    cam = looking_at((0.0, 3.0, -30.0), fov_deg=50.0, size=size)
    m = disc.model(disc.DiscSpec(inner=3.0, outer=12.0, resolution=(16, 128)))
    r = renderers(size)
    mesh = r.upload(m)
    rot = np.eye(4)
    rot[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]   # the disc's normal to +y
    item = DrawItem(mesh, rot, kepler=(0.0, 1.0, 0.0), emissive=True)
    # material moves as (0, 1, 0) x P: at +x towards -z, the viewer's side (approaching);
    # +x is on the left of the screen (the camera's right, Camera.basis, is -x here)
    halves = []
    for beaming, shift in ((4, True), (0, False)):
        img = r.render(cam, [item], beaming=beaming, colour_shift=shift,
                       background=(0, 0, 0)).image.astype(float).mean(-1)
        w = img.shape[1]
        halves.append((img[:, :w // 2 - 40].sum(), img[:, w // 2 + 40:].sum()))
    (app, rec), (a0, r0) = halves
    assert app > 1.5 * rec, (app, rec)
    assert abs(a0 / r0 - 1.0) < 0.1, (a0, r0)


def test_disc_scene_fields():
    from renderer import scene as scene_mod

    for obj, msg in [({"model": "disc", "disc": {"inner": 2.0}}, "innermost stable orbit"),
                     ({"model": "disc", "disc": {"outer": 2.0}}, "disc.outer must lie"),
                     ({"model": "disc", "disc": {"profile": "flat"}}, "disc.profile must be"),
                     ({"model": "disc", "disc": {"resolution": [3]}}, "disc.resolution"),
                     ({"model": "disc", "disc": {"iner": 3}}, "did you mean .inner."),
                     ({"model": "disc", "orbit": {"radius": 8}}, "orbits by itself"),
                     ({"model": "sphere", "disc": {}}, "goes with model")]:
        with pytest.raises(ValueError, match=msg):
            scene_mod.from_dict({"objects": [obj]})
    with pytest.raises(ValueError, match="beaming must be"):
        scene_mod.from_dict({"objects": [{"model": "disc"}], "beaming": 2})
    sc = scene_mod.from_dict({"objects": [{"model": "disc"}], "beaming": 4})
    assert sc.beaming == 4 and sc.objects[0].kepler == pytest.approx((0.0, 1.0, 0.0))


def test_lensing_off_is_flat_perspective(gl, gl_ctx, renderers):
    """The lensing switch off: a sphere next to the hole (r = 5 from it, viewer at 25) draws the
    silhouette of a plain perspective render (tests/test_render.py's standard view-projection
    matrix, no bhlut code) within 1 px; lensed, it is displaced by several pixels."""
    from scipy.ndimage import binary_dilation

    from renderer import models
    from renderer.camera import looking_at
    from renderer.pipeline import DrawItem
    from test_render import flat_mask, place

    size = (400, 300)
    cam = looking_at((0.0, 2.0, -25.0), fov_deg=40.0, size=size)
    model = models.sphere(colour=(1.0, 1.0, 1.0))
    m = place((4.0, 1.0, 3.0), 1.0)
    r = renderers(size)
    mesh = r.upload(model)
    masks = {}
    for lensing in (False, True):
        img = r.render(cam, [DrawItem(mesh, m)], background=(0, 0, 0), ambient=1.0,
                       colour_shift=False, lensing=lensing).image
        masks[lensing] = img.max(-1) > 127
    flat = flat_mask(gl_ctx, model, m, cam)   # (after a frame: it rebinds the frame's buffer)
    off = masks[False] ^ flat
    edge = binary_dilation(flat, iterations=1) & binary_dilation(~flat, iterations=1)
    assert flat.sum() > 500 and not (off & ~edge).any(), int((off & ~edge).sum())
    assert (masks[True] ^ flat).sum() > 5 * off.sum() + 50
