"""The moving observer: aberration of the shadow against its closed form, the motions against
their geodesic closed forms, a motionless path against the static scene, the scene's domain
and the tables that cover it (real renders through EGL where an image is involved)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from renderer import observer, scene as scene_mod, scene_table
from renderer.camera import Camera


def test_aberration_formula_against_the_angle_law():
    # cos a' = (cos a + b) / (1 + b cos a), angles from the direction of motion, and the
    # component across the motion kept in direction; Doppler gamma (1 + b cos a)
    rng = np.random.default_rng(1)
    n = rng.normal(size=(500, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    beta = np.array([0.3, -0.5, 0.6])
    b = np.linalg.norm(beta)
    m, dop = observer.aberrate(n, beta)
    c, c2 = n @ beta / b, m @ beta / b
    np.testing.assert_allclose(c2, (c + b) / (1 + b * c), atol=1e-12)
    perp, perp2 = n - np.outer(c, beta / b), m - np.outer(c2, beta / b)
    np.testing.assert_allclose(np.cross(perp, perp2), 0.0, atol=1e-12)
    np.testing.assert_allclose(dop, (1 + b * c) / math.sqrt(1 - b * b), rtol=1e-12)
    back, _ = observer.aberrate(m, -beta)   # the inverse is aberration by -beta
    np.testing.assert_allclose(back, n, atol=1e-12)


def test_motions_against_closed_forms():
    # fall from rest at infinity: beta = sqrt(1/r); proper time from r0 to r is
    # (2/3)(r0^1.5 - r^1.5) (dr/dtau = -sqrt(1/r)); orbit: beta = sqrt(1 / (2 (R - 1))),
    # dtau/dt = sqrt(1 - 3 / (2R)). 1e-6: the trapezoid rule on 8193 points of a smooth tau(t).
    fall = observer.Fall(np.array([0.0, 0.0, -20.0]), math.inf, end=1.5)
    for t in (0.0, 30.0, 0.9 * fall.duration):
        s = fall.state(t)
        r = float(np.linalg.norm(s.position))
        assert np.linalg.norm(s.beta) == pytest.approx(math.sqrt(1 / r), rel=1e-9)
        assert s.tau == pytest.approx(2 / 3 * (20.0 ** 1.5 - r ** 1.5), rel=1e-6, abs=1e-6)
        assert float(s.beta @ s.position) < 0 or t == 0.0
    rest = observer.Fall(np.array([0.0, 0.0, -10.0]), 10.0, end=2.0)
    assert np.linalg.norm(rest.state(0.0).beta) < 1e-5   # from rest
    orb = observer.Orbit(6.0, np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, -6.0]))
    s = orb.state(17.0)
    assert np.linalg.norm(s.position) == pytest.approx(6.0)
    assert np.linalg.norm(s.beta) == pytest.approx(math.sqrt(1 / 10.0))
    assert s.tau == pytest.approx(17.0 * math.sqrt(0.75))
    assert abs(float(s.beta @ s.position)) < 1e-12
    with pytest.raises(ValueError, match="photon sphere"):
        observer.Orbit(1.4, np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]))


def test_falling_observer_sees_the_aberrated_shadow(gl_ctx, render_table):
    """An observer falling from rest at infinity, at r = 6, looking at the hole (its direction
    of motion), sees the shadow's edge at cos a' = (cos a + b) / (1 + b cos a), b = sqrt(1/r),
    a the static shadow radius (closed form): within 1 px along the horizontal axis; the
    static observer at the same place sees a (this radius 149 px, the falling one 95 px)."""
    from bhlut.geodesic import shadow_psi
    from renderer.pipeline import Renderer

    size, v = (400, 300), 6.0
    r = Renderer(render_table, size, orders=(1,), ctx=gl_ctx)
    b = math.sqrt(1.0 / v)
    a = float(shadow_psi(v))
    a_moving = math.acos((math.cos(a) + b) / (1 + b * math.cos(a)))
    for beta, angle in (((0.0, 0.0, b), a_moving), ((0.0, 0.0, 0.0), a)):
        cam = Camera((0.0, 0.0, -v), (0.0, 0.0, 1.0), fov_deg=60.0, size=size, velocity=beta)
        row = r.render(cam, [], background=(1.0, 1.0, 1.0)).image[size[1] // 2, :, 0]
        dark = np.flatnonzero(row < 128)
        measured = 0.5 * (dark.max() + 1 - dark.min())
        assert abs(measured - cam.focal_px * math.tan(angle)) <= 1.0, (beta, measured)


def _sphere_scene(observer_doc):
    # (256 KB an order: the tests' tables stay small)
    return scene_mod.from_dict({"objects": [{"model": "sphere", "position": [3.0, 1.0, 6.0],
                                             "colour": [0.9, 0.8, 0.7]}],
                                "orders": [1], "table": {"memory": "256KB"},
                                "observer": {"size": [200, 150], "fov": 50, **observer_doc}})


def test_motionless_path_renders_as_the_static_scene(gl_ctx, tmp_path, monkeypatch):
    # the static observer is the zero-velocity case of the same code: keyframes that do not
    # move give the same camera (velocity exactly 0), the same slice and the same image
    from renderer.render import SceneRenderer

    monkeypatch.setenv("BHLUT_CACHE_DIR", str(tmp_path))
    pos, at = [0.0, 2.0, -14.0], [0.0, 0.0, 0.0]
    static = _sphere_scene({"position": pos, "look_at": at})
    still = _sphere_scene({"path": [{"time": 0, "position": pos, "look_at": at},
                                    {"time": 50, "position": pos, "look_at": at}]})
    assert still.moving and still.camera_at(20.0) == static.camera
    a = SceneRenderer(static, ctx=gl_ctx, quiet=True)
    b = SceneRenderer(still, ctx=gl_ctx, quiet=True)
    assert a.table.layers == b.table.layers and a.table.shape == "slice"
    ia, ib = a.frame(20.0).image, b.frame(20.0).image
    assert (ia.max(-1) > 40).sum() > 500
    np.testing.assert_array_equal(ia, ib)


def test_domain_of_simple_scenes():
    static = scene_mod.load("apollo")           # demo: viewer at r = 25.08, orbit r = 8
    d = scene_table.domain(static)
    assert d.static and d.viewer[0] == pytest.approx(math.sqrt(2 ** 2 + 25 ** 2))
    radius = 2.0 * float(np.linalg.norm(__import__("renderer.models").models.apollo()
                                        .vertices, axis=1).max())
    assert d.vertex == pytest.approx((8 - radius, 8 + radius), rel=1e-6)
    fall = _sphere_scene({"fall": {"from": 30, "end": 2.0}})
    d = scene_table.domain(fall)
    assert d.viewer == pytest.approx((2.0, 30.0), rel=1e-6) and not d.static
    assert d.vertex == pytest.approx((math.sqrt(46) - 1, math.sqrt(46) + 1))
    orb = _sphere_scene({"orbit": {"radius": 6}, "position": [0, 0, -6]})
    assert scene_table.domain(orb).static


def test_moving_observer_gets_a_slab_covering_its_domain(tmp_path, monkeypatch):
    """A falling observer's table is a slab over its radii (from the store) that spends the
    memory where the observer is: at the domain's edges (v = 2 and 30) its max psi error
    against the float64 solver is under 3/4 of the 3D table's of the same memory (measured
    at 256 KB an order: 0.148 against 0.405 deg at v = 2, 0.053 against 0.076 at v = 30; a
    lookup clamped to a range that missed an edge would be off by degrees there); a table file
    that does not cover the domain is refused, naming the radii."""
    import bhlut
    from bhlut import domain

    monkeypatch.setenv("BHLUT_CACHE_DIR", str(tmp_path))
    doc = {"fall": {"from": 30, "end": 2.0}}
    sc = _sphere_scene(doc)
    sc.table_memory = 256 << 10
    table = scene_table.for_scene(sc, quiet=True)
    lay = table.layer(1)
    assert table.shape == "slab" and lay.viewer[0] <= 2.0 and lay.viewer[1] >= 30.0
    rng = np.random.default_rng(4)
    p, t = np.exp(rng.uniform(np.log(5.0), np.log(9.0), 400)), rng.uniform(0, np.pi, 400)
    full = bhlut.build_layers(domain.default_layers(256 << 10, (1,)), progress=False)
    for v in (2.0, 30.0):
        ref = np.asarray(bhlut.solve(v, p, t, order=1, dtype="float64", steps=128).psi)
        err = [np.max(np.abs(np.asarray(tab.sample(np.full(400, v), p, t, 1)[0]) - ref))
               for tab in (table, full)]
        assert err[0] < 0.75 * err[1], (v, np.degrees(err))
    narrow = bhlut.build(bhlut.Grid(4, 16, 16), orders=(1,), viewer=(5.0, 10.0), progress=False)
    path = bhlut.save_table(narrow, tmp_path / "narrow.bhlut")
    sc = scene_mod.from_dict({**{"objects": [{"model": "sphere"}], "orders": [1]},
                              "observer": doc, "table": {"file": str(path)}})
    with pytest.raises(ValueError, match="covers viewer radii 5-10, the scene needs 2-30"):
        scene_table.for_scene(sc, quiet=True)


def test_scene_observer_refusals():
    bad = {
        "two motions": ({"fall": {}, "orbit": {"radius": 6}}, "one of fall, orbit and path"),
        "orbit inside the photon sphere": ({"orbit": {"radius": 1.4}}, "photon sphere"),
        "path faster than light": ({"path": [{"time": 0, "position": [0, 0, -30]},
                                              {"time": 1, "position": [0, 0, -10]}]},
                                   "faster than light"),
        "path times": ({"path": [{"time": 1, "position": [0, 0, -30]},
                                 {"time": 1, "position": [0, 0, -10]}]}, "times must increase"),
        "clock": ({"clock": "wall"}, "observer.clock"),
        "fall end": ({"fall": {"from": 30, "end": 40}}, "observer.fall.end"),
    }
    for name, (obs, msg) in bad.items():
        with pytest.raises(ValueError, match=msg):
            scene_mod.from_dict({"objects": [{"model": "sphere"}], "observer": obs})


def _xvfb_run():
    import shutil

    path = shutil.which("xvfb-run")
    if path is None:
        pytest.skip("a real window needs Xvfb: apt-get install xvfb")
    return path


def test_view_window_matches_render_of_the_same_view(tmp_path, render_cache, render_table,
                                                     capsys, monkeypatch):
    """`bhlut view` in a real window (Xvfb): the controls move the observer (orbit left twice,
    move in, pause), and the window's picture equals `bhlut render` of that view from the same
    table (`slice = false`) but for at most 1% of the pixels (the draw order of the two ray
    orders' appends is not fixed), and differs from the scene's own view."""
    import json
    import subprocess
    import sys
    import tomllib
    from pathlib import Path

    from PIL import Image

    from renderer.viewer import ViewState, parse_keys

    xvfb = _xvfb_run()
    root = Path(__file__).resolve().parents[1]
    scene_file = root / "examples" / "orbit.toml"
    keys = "left,left,in,pause"
    shot = tmp_path / "window.png"
    env = {**__import__("os").environ, "BHLUT_CACHE_DIR": str(render_cache)}
    r = subprocess.run([xvfb, "-a", "-s", "-screen 0 640x480x24", sys.executable, "-m", "bhlut",
                        "view", str(scene_file), "--keys", keys, "--frames", "2", "--size",
                        "320x240", "--screenshot", str(shot), "--quiet"],
                       capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    window = np.asarray(Image.open(shot))
    doc = tomllib.loads(scene_file.read_text())
    sc = scene_mod.from_dict({**doc, "observer": {**doc["observer"], "size": [320, 240]}})
    state = ViewState(sc, r_range=render_table.layer(1).viewer)
    for k in parse_keys(keys):
        state.key(k)
    cam = state.camera(0.0)
    doc["observer"] = {"position": list(cam.position),
                       "look_at": list(np.add(cam.position, cam.forward)),
                       "up": list(cam.up), "fov": cam.fov_deg, "size": [320, 240]}
    doc["table"] = {"slice": False}
    for obj in doc["objects"]:   # (an orbit starts behind the hole as the scene's observer sees)
        if "orbit" in obj:
            obj["orbit"].setdefault("start", list(-np.asarray(sc.camera.position)))
    (tmp_path / "view.json").write_text(json.dumps(doc))
    # (a subprocess: an in-process render would create a second GL context and make it current)
    r = subprocess.run([sys.executable, "-m", "bhlut", "render", str(tmp_path / "view.json"),
                        "--out", str(tmp_path / "render.png"), "--quiet"], capture_output=True,
                       text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    rendered = np.asarray(Image.open(tmp_path / "render.png"))
    assert window.shape == rendered.shape == (240, 320, 3)
    assert (rendered.max(-1) > 40).sum() > 500
    differ = np.abs(window.astype(int) - rendered.astype(int)).max(-1) > 8
    assert differ.mean() < 0.01, differ.mean()
    # the keys moved the observer: 10 deg round the hole and 5% closer
    own = np.asarray(sc.camera.position)
    assert np.linalg.norm(cam.position) == pytest.approx(np.linalg.norm(own) / 1.05)
    cosang = np.dot(cam.position, own) / (np.linalg.norm(cam.position) * np.linalg.norm(own))
    assert math.degrees(math.acos(min(cosang, 1.0))) == pytest.approx(10.0, abs=0.5)


def test_orders_that_cannot_reach_the_screen_are_not_drawn(gl_ctx, render_table, tmp_path,
                                                          monkeypatch):
    """Looking 40 deg away from the hole (field 40 deg), secondary images (within the shadow's
    neighbourhood) cannot reach the screen: the domain leaves order 2 out and the scene renders
    order 1 only; an order-2 render of that view, drawn anyway, has no lit pixel. Looking at
    the hole keeps both orders."""
    from renderer.pipeline import DrawItem, Renderer
    from renderer.render import SceneRenderer

    monkeypatch.setenv("BHLUT_CACHE_DIR", str(tmp_path))
    obj = [{"model": "sphere", "position": [9.0, 0.0, 12.0], "scale": 2.0}]
    away = scene_mod.from_dict({"objects": obj, "table": {"memory": "256KB"},
                                "observer": {"position": [0, 2, -25], "direction": [1, 0, 1.2],
                                             "size": [200, 150]}})
    at = scene_mod.from_dict({"objects": obj, "observer": {"position": [0, 2, -25],
                                                           "look_at": [0, 0, 0]}})
    assert scene_table.domain(away).orders == (1,)
    assert scene_table.domain(at).orders == (1, 2)
    sr = SceneRenderer(away, ctx=gl_ctx, quiet=True)
    assert sr.orders == (1,) and sr.table.orders == (1,)
    assert (sr.frame(0.0).image.max(-1) > 40).sum() > 200      # the sphere itself is in view
    r = Renderer(render_table, (200, 150), orders=(2,), ctx=gl_ctx)
    from renderer import models

    model = r.upload(models.sphere())
    m, _, _ = away.objects[0].placement(0.0)
    img = r.render(away.camera, [DrawItem(model, m)], background=(0, 0, 0), ambient=1.0).image
    assert img.max() == 0


def test_optimize_and_export_for_a_scene(tmp_path, capsys, monkeypatch):
    # `bhlut optimize --scene`: the slab's mesh tuned on the domain's samples (its start is
    # the shipped mesh on the slab, recorded first), written with its viewer range; `export
    # --scene --mesh` builds the scene's table on it
    import json

    import bhlut
    from helpers import run_main
    from pathlib import Path

    monkeypatch.setenv("BHLUT_CACHE_DIR", str(tmp_path / "cache"))
    scene = Path(__file__).resolve().parents[1] / "examples" / "fall.toml"
    mesh_json = tmp_path / "m.json"
    rc, _, err = run_main(["optimize", "--scene", scene, "--memory", "64KB", "--order", "1",
                           "--samples", "2000", "--iterations", "2", "--out", mesh_json], capsys)
    assert rc == 0, err[-2000:]
    doc = json.loads(mesh_json.read_text())
    dom = scene_table.domain(scene_mod.load(scene))
    assert doc["viewer"][0] <= dom.viewer[0] and doc["viewer"][1] >= dom.viewer[1]
    assert doc["objective"]["protocol"].startswith("box v 1.2-30")
    hist = doc["history"]
    assert doc["objective"]["psi_max_deg"] <= hist[0]["psi_max_deg"]
    assert (tmp_path / "m.error-map.png").stat().st_size > 10_000   # beside the mesh file
    out = tmp_path / "t.bhlut"
    rc, stdout, err = run_main(["export", "--scene", scene, "--memory", "64KB", "--orders",
                                "1", "--mesh", mesh_json, "--errors", "1000", "--quiet",
                                "--out", out], capsys)
    assert rc == 0, err
    table = bhlut.load_table(out)
    lay = table.layer(1)
    assert lay.params._asdict() == pytest.approx(doc["mesh"]) and lay.shape == "slab"
    # the scene's table: a slab over the falling observer's radii for every order, errors over
    # the domain's held-out samples (seed 7), raised by the local ascent (never below them)
    assert table.orders == (1,)
    for o in table.orders:
        lo, hi = table.layer(o).viewer
        assert lo <= dom.viewer[0] and hi >= dom.viewer[1] and table.shape == "slab"
    for e in table.info["errors"]:
        assert e["seed"] == 7 and e["protocol"].startswith("box v 1.2-30")
        assert e["psi_max_ascended_deg"] >= e["psi_max_deg"] > 0
    assert "held out" in stdout and "ascended" in stdout
    rc, _, err = run_main(["export", "--scene", scene, "--mesh", "m.json", "--out", out],
                          capsys)
    assert rc == 2 and "m.json" in err and "Traceback" not in err
    static = Path(__file__).resolve().parents[1] / "examples" / "orbit.toml"
    rc, _, err = run_main(["optimize", "--scene", static, "--memory", "64KB", "--out",
                           tmp_path / "never.json"], capsys)
    assert rc == 2 and "static observer" in err and not (tmp_path / "never.json").exists()


@pytest.mark.parametrize("name", ["orbit", "fall", "flyby", "observer_orbit"])
def test_examples_load_with_their_domains(name):
    # every example scene parses, moves slower than light and has a domain inside the table's
    from pathlib import Path

    from bhlut.constants import R_MAX, V_LO

    sc = scene_mod.load(Path(__file__).resolve().parents[1] / "examples" / f"{name}.toml")
    d = scene_table.domain(sc)
    assert V_LO < d.viewer[0] <= d.viewer[1] <= R_MAX and 1.0 <= d.vertex[0] < d.vertex[1]
    for t in sc.times(16):
        assert np.linalg.norm(sc.camera_at(float(t)).velocity) < 1.0
