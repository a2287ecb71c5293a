"""The scenes that bhlut's frames are checked on against GYOTO, a general-relativistic ray
tracer that shares no code with bhlut (Vincent, Paumard, Gourgoulhon & Perrin 2011, Classical
and Quantum Gravity 28, 225011; Debian's `gyoto-bin`).

Used by benchmarks/gyoto_images.py (which writes each scene's GYOTO scenery, runs GYOTO and
stores its image as the reference in tests/data/gyoto/) and by tests/test_gyoto_images.py (which
renders the same scenes with bhlut and compares them with the stored references; it needs no
GYOTO).

Conventions (measured for benchmarks/gyoto_disc.py and checked again by these scenes, whose
spheres sit left, right, above and below the hole): bhlut's world (x, y, z), units a = 1 (the
Schwarzschild radius), is GYOTO's Cartesian (x, -z, y) in units M = a / 2, so every length is
doubled and GYOTO's polar axis is bhlut's +y. Every observer sits in bhlut's xy-plane at
GYOTO's azimuth 0, looks at the hole with bhlut's +y up, and has a Rectilinear screen of
`size` pixels and the same field across; GYOTO's FITS rows run from the bottom of the image.
Spheres are GYOTO FixedStars (coordinate spheres: in Schwarzschild's coordinates, bhlut's
Euclidean spheres) and the disc a ThinDisk (optically thick: its first crossing); bhlut draws
spheres of 96 x 48 segments (the built-in 48 x 24 sphere is an inscribed polyhedron a little
inside the true one).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.ndimage import binary_erosion, distance_transform_edt

DATA = Path(__file__).resolve().parent / "data" / "gyoto"
SIZE = (256, 256)
SPHERE_SEGMENTS = (96, 48)


def _on_circle(r: float, inclination_deg: float) -> list:
    """bhlut position of an observer at radius r, `inclination_deg` from bhlut's +y (GYOTO's
    polar angle), at GYOTO's azimuth 0."""
    i = math.radians(inclination_deg)
    return [r * math.sin(i), r * math.cos(i), 0.0]


SCENES = {
    # name: observer (position, fov; orbit: a circular geodesic of that radius about +y),
    # spheres (centre, radius) or a thin disc (inner, outer radius, normal +y)
    "behind": {"observer": _on_circle(20.0, 90.0), "fov": 40.0,
               "spheres": [([-10.0, 0.0, 0.0], 1.0)]},
    "off_alignment": {"observer": _on_circle(20.0, 90.0), "fov": 40.0,
                      "spheres": [([-10.0, 0.0, 1.5], 1.0)]},
    "above_the_axis": {"observer": _on_circle(20.0, 90.0), "fov": 40.0,
                       "spheres": [([-8.0, 2.0, 0.0], 0.8)]},
    "beside_photon_sphere": {"observer": _on_circle(20.0, 90.0), "fov": 20.0,
                             "spheres": [([0.0, 0.0, 2.5], 0.4)]},
    "in_front": {"observer": _on_circle(20.0, 90.0), "fov": 40.0,
                 "spheres": [([10.0, 1.8, 0.0], 1.0)]},
    "inclined_60": {"observer": _on_circle(20.0, 60.0), "fov": 40.0,
                    "spheres": [([-6.93, -4.0, 0.6], 1.0)]},
    "disc_80": {"observer": _on_circle(25.0, 80.0), "fov": 60.0, "disc": (3.0, 12.0)},
    "disc_60": {"observer": _on_circle(25.0, 60.0), "fov": 60.0, "disc": (3.0, 12.0)},
    "orbiting_observer": {"observer": _on_circle(10.0, 90.0), "fov": 50.0, "orbit": True,
                          "spheres": [([-10.0, 0.0, 0.0], 1.0)]},
}


def bhlut_scene(spec: dict) -> dict:
    """The scene as a bhlut scene document (`renderer.scene.from_dict`)."""
    observer = {"position": spec["observer"], "up": [0.0, 1.0, 0.0], "fov": spec["fov"],
                "size": list(SIZE)}
    if spec.get("orbit"):
        observer["orbit"] = {"radius": float(np.linalg.norm(spec["observer"])),
                             "axis": [0.0, 1.0, 0.0]}
    else:
        observer["look_at"] = [0.0, 0.0, 0.0]
    if "disc" in spec:
        inner, outer = spec["disc"]
        objects = [{"model": "disc", "disc": {"inner": inner, "outer": outer,
                                              "thickness": 0.0, "resolution": [48, 384]}}]
    else:
        objects = [{"model": "sphere", "position": list(c), "scale": r,
                    "colour": [1.0, 1.0, 1.0]} for c, r in spec["spheres"]]
    return {"observer": observer, "objects": objects, "background": [0.0, 0.0, 0.0],
            "ambient": 1.0, "colour_shift": False, "orders": [1, 2]}


def scene_renderer(spec: dict, ctx=None, table=None):
    """bhlut's renderer of the scene (spheres of SPHERE_SEGMENTS)."""
    from renderer import models
    from renderer import scene as scene_mod
    from renderer.render import SceneRenderer

    scene = scene_mod.from_dict(bhlut_scene(spec), source="GYOTO comparison scene")
    sr = SceneRenderer(scene, quiet=True, ctx=ctx, table=table)
    if "spheres" in spec:
        fine = sr.renderer.upload(models.sphere(n_around=SPHERE_SEGMENTS[0],
                                                n_rings=SPHERE_SEGMENTS[1]))
        sr.items = [(obj, fine) for obj, _ in sr.items]
    return sr


def frame(spec: dict, sr) -> tuple[np.ndarray, np.ndarray | None]:
    """A renderer's frame of the scene: (mask of the pixels that show an object, g where the
    scene is a disc, else None)."""
    if "disc" in spec:
        g = sr.frame(0.0, quantity="g").image.astype(np.float64)
        return g > 0, g
    return sr.frame(0.0).image.astype(np.float64).mean(-1) > 10, None


def render(spec: dict, ctx=None, table=None) -> tuple[np.ndarray, np.ndarray | None]:
    """bhlut's frame of the scene (`frame` of `scene_renderer`)."""
    return frame(spec, scene_renderer(spec, ctx, table))


def _gyoto_point(p) -> tuple:
    """GYOTO's Boyer-Lindquist (r, theta, phi) in units M of a bhlut world point."""
    x, y, z = (float(c) for c in p)
    r = math.sqrt(x * x + y * y + z * z)
    return 2.0 * r, math.acos(y / r), math.atan2(-z, x)


def scenery_xml(spec: dict, mask: str | None = None) -> str:
    """GYOTO's scenery for the scene: KerrBL with spin 0, lengths in M (doubled)."""
    r, theta, phi = _gyoto_point(spec["observer"])
    assert abs(phi) < 1e-12, "observers sit at GYOTO's azimuth 0"
    kind = "KeplerianObserver" if spec.get("orbit") else "ZAMO"
    if "disc" in spec:
        inner, outer = spec["disc"]
        astrobj = (f'  <Astrobj kind="ThinDisk">\n'
                   f'    <InnerRadius> {2 * inner!r} </InnerRadius>\n'
                   f'    <OuterRadius> {2 * outer!r} </OuterRadius>\n  </Astrobj>')
    else:
        (centre, radius), = spec["spheres"]
        pr, pt, pp = _gyoto_point(centre)
        astrobj = (f'  <Astrobj kind="FixedStar">\n'
                   f'    <Position> {pr!r} {pt!r} {pp!r} </Position>\n'
                   f'    <Radius> {2 * radius!r} </Radius>\n'
                   f'    <DeltaMaxOverRadius> 0.1 </DeltaMaxOverRadius>\n'
                   f'    <DeltaMaxOverDistance> 0.1 </DeltaMaxOverDistance>\n  </Astrobj>')
    mask_line = f"\n    <Mask>{mask}</Mask>" if mask else ""
    return f"""<?xml version="1.0" encoding="UTF-8" standalone="no"?>
<Scenery>
  <Metric kind="KerrBL"> <Spin> 0. </Spin> </Metric>
  <Screen>
    <Position> 1000. {r!r} {theta!r} 0. </Position>
    <Time unit="geometrical_time"> 1000. </Time>
    <FieldOfView> {math.radians(spec["fov"])!r} </FieldOfView>
    <Resolution> {SIZE[0]} </Resolution>
    <AngleKind>Rectilinear</AngleKind>
    <ObserverKind>{kind}</ObserverKind>{mask_line}
  </Screen>
{astrobj}
  <Quantities> Intensity Redshift </Quantities>
  <MinimumTime> 0. </MinimumTime>
</Scenery>
"""


def photon_ring_band(spec: dict, width_px: float = 1.5) -> np.ndarray:
    """Pixels within `width_px` of the shadow's edge (the photon ring), where GYOTO's images
    of third and higher order lie (rays that wind round the hole more than once), which bhlut
    does not draw: left out of the comparison. The viewer's pixel directions are taken back
    to its static frame (the inverse aberration) and compared with the shadow's angular
    radius there (`bhlut.geodesic.shadow_psi`)."""
    from bhlut.geodesic import shadow_psi
    from renderer import scene as scene_mod
    from renderer.observer import aberrate

    cam = scene_mod.from_dict(bhlut_scene(spec)).camera_at(0.0)
    w, h = cam.size
    fx, fy = cam.focal
    x, y = np.meshgrid((np.arange(w) + 0.5) / w * 2.0 - 1.0, 1.0 - (np.arange(h) + 0.5) / h * 2.0)
    c = np.stack([x / fx, y / fy, np.ones_like(x)], -1)
    d = c @ cam.basis().T
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    d = aberrate(d, -np.asarray(cam.velocity, np.float64))[0]
    pos = np.asarray(cam.position, np.float64)
    v = float(np.linalg.norm(pos))
    psi = np.arccos(np.clip(d @ (-pos / v), -1.0, 1.0))
    return np.abs(psi - float(shadow_psi(v))) < width_px / cam.focal_px


def edge_pixels(mask: np.ndarray) -> np.ndarray:
    """A mask's pixels next to a pixel outside it (4-neighbours)."""
    return mask & ~binary_erosion(mask, border_value=0)


def compare(ours: np.ndarray, ref: np.ndarray, ours_g=None, ref_g=None, skip=None) -> dict:
    """Silhouette edge displacement (pixels from each image's edge pixels to the other's
    nearest edge pixel, both ways), disagreeing pixels, and the relative difference of g on the
    pixels over 2 px inside both images; pixels in `skip` (the photon ring's band) count as
    GYOTO's where they show an object in both, and as not drawn by GYOTO where only it has one
    there (an image of higher order)."""
    if skip is not None:
        ref = ref & ~(skip & ~ours)
    e_ours, e_ref = edge_pixels(ours), edge_pixels(ref)
    d = np.concatenate([distance_transform_edt(~e_ref)[e_ours],
                        distance_transform_edt(~e_ours)[e_ref]])
    out = {"pixels_ours": int(ours.sum()), "pixels_gyoto": int(ref.sum()),
           "disagreeing_pixels": int((ours != ref).sum()),
           "edge_mean_px": float(d.mean()), "edge_p99_px": float(np.quantile(d, 0.99)),
           "edge_max_px": float(d.max())}
    if ours_g is not None:
        inside = binary_erosion(ours & ref, iterations=2)
        rel = np.abs(ours_g[inside] / ref_g[inside] - 1.0)
        out.update({"g_pixels": int(inside.sum()), "g_rel_p99": float(np.quantile(rel, 0.99)),
                    "g_rel_max": float(rel.max()), "g_rel_mean": float(rel.mean())})
    return out


def reference(name: str) -> tuple[np.ndarray, np.ndarray | None]:
    """The stored GYOTO image of a scene: (mask of the pixels that show an object, g there for a
    disc, else None), bhlut's pixel layout (rows from the top)."""
    data = np.load(DATA / f"{name}.npy")
    if data.dtype == np.uint8:
        return data > 0, None
    g = data.astype(np.float64)
    return g > 0, g
