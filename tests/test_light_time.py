"""Light-travel time (scene `light_time = true`): each point of a moving object drawn where it
was when the light reaching the viewer left it. Checked against special relativity in the far
field (the hole 900 away, off screen): a cube moving at beta across the line of sight, its
Lorentz contraction applied, appears rotated by arcsin(beta) (Terrell and Penrose): its front
face seen sqrt(1 - beta^2) wide and its trailing face beta wide, in units of its side."""

from __future__ import annotations

import math

import numpy as np
import pytest

from renderer.triangle_model import Model


def face_cube() -> Model:
    """A unit cube centred on the origin, each face its own four vertices and colour: -y (the
    front, towards the viewer) white, -x (trailing for motion along +x) red, +x blue, the rest
    grey."""
    faces = {(1, -1): (1.0, 1.0, 1.0), (0, -1): (1.0, 0.0, 0.0), (0, 1): (0.0, 0.0, 1.0),
             (1, 1): (0.5, 0.5, 0.5), (2, -1): (0.5, 0.5, 0.5), (2, 1): (0.5, 0.5, 0.5)}
    v, n, c, f = [], [], [], []
    for (axis, sign), col in faces.items():
        u, w = [a for a in range(3) if a != axis]
        quad = []
        for su, sw in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            p = np.zeros(3)
            p[axis], p[u], p[w] = 0.5 * sign, 0.5 * su, 0.5 * sw
            quad.append(p)
        normal = np.zeros(3)
        normal[axis] = sign
        if np.dot(np.cross(quad[1] - quad[0], quad[2] - quad[0]), normal) < 0:
            quad = quad[::-1]
        base = len(v)
        v += quad
        n += [normal] * 4
        c += [col] * 4
        f += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return Model("cube", np.array(v, np.float32), np.array(n, np.float32),
                 np.array(c, np.float32), np.array(f, np.uint32))


@pytest.mark.parametrize("beta", [0.5, 0.9])
def test_terrell_rotation_of_a_far_cube(gl, renderers, beta):
    """The apparent rotation atan(w_trailing / w_front) from the widths of the red and white
    faces along the rows through the cube: within 0.5 deg of arcsin(beta) (the target;
    measured 29.83 and 64.16 deg against 30.00 and 64.16). A pixel of the 460-px cube is about
    0.1 deg of rotation; at this distance (side 2 at 200) the perspective of the deeper trailing
    face takes about 0.3 deg off. The hole's bending, 900 away, moves the whole image by about
    100 px (kept on screen). Without light time the trailing face stays hidden."""
    from renderer.camera import Camera
    from renderer.pipeline import DrawItem

    size = (1600, 300)
    viewer = np.array([0.0, 0.0, -900.0])
    cam = Camera(tuple(viewer), (0.0, 1.0, 0.0), up=(0.0, 0.0, 1.0), fov_deg=2.0, size=size)
    side, dist = 2.0, 200.0
    m = np.diag([side * math.sqrt(1.0 - beta ** 2), side, side, 1.0])   # contracted along x
    m[:3, 3] = viewer + [0.0, dist, 0.0]
    widths = {}
    for light_time in (False, True):
        r = renderers(size, orders=(1,), light_time=light_time)
        mesh = r.upload(face_cube())
        # with light time the cube is seen where it was dist earlier: at the frame's time it
        # is beta dist further on, so that it is seen straight ahead
        m[0, 3] = beta * dist if light_time else 0.0
        img = r.render(cam, [DrawItem(mesh, m, velocity=(beta, 0.0, 0.0))], ambient=1.0,
                       colour_shift=False, background=(0, 0, 0)).image
        rows = img[100:200].astype(int)
        white = ((rows > 200).all(-1)).sum(1).mean()
        red = ((rows[..., 0] > 200) & (rows[..., 1] < 60) & (rows[..., 2] < 60)).sum(1).mean()
        widths[light_time] = (white, red)
    assert widths[False][1] == 0 and widths[False][0] > 100
    white, red = widths[True]
    theta = math.degrees(math.atan2(red, white))
    assert abs(theta - math.degrees(math.asin(beta))) < 0.5, (theta, white, red)
