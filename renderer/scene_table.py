"""The table a scene renders with: scene -> domain -> layers -> table (from the store).

`domain(scene)` derives what the scene needs (`bhlut.domain.Domain`): the viewer-distance
range of the observer over the animation, the vertex-distance range of its objects (their
motion and bounding radii) and the ray orders drawn. By default (`[table] slice = true`) the
domain's layers are chosen by `bhlut.domain.scene_layers`: a viewer slice at a static
observer's distance, a slab over a moving one's radii (`[table] memory` an order). With
`slice = false`, or a `[table] file` that is a full
3D table, the renderer draws from that table; a file whose viewer range does not cover the
domain is refused, naming the radii it lacks. The 3D layers are those of `[table] file` (read
from its header alone; the file is built there when absent) or, by default, the shipped
optimised meshes of `[table] memory` (`bhlut.meshfile.resolve_mesh`). Only the orders the
scene draws are built. Slices, slabs and default tables live in the one store (`bhlut.store`),
keyed by their content.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

from bhlut import store
from bhlut.builder import build_layers
from bhlut.constants import R_MAX
from bhlut.domain import Domain, check_covers, default_layers, scene_layers
from bhlut.fileformat import load_table, read_layers, save_table



def domain(scene, frames: int = 256, orders=None) -> Domain:
    """The scene's domain: the observer's radii over `frames` times of the animation (one
    radius for a static observer), the objects' vertex radii over the same times (their
    placement's centre distance -/+ the model's bounding radius times its scale; from the
    horizon where that reaches it), and of the scene's orders (or `orders`) those drawn (none,
    and no vertex radii, for a scene without objects)."""
    from . import models

    times = scene.times(frames) if scene.moving else np.zeros(1)
    if scene.moving:
        t_end = scene.period()
        times = np.unique(np.concatenate([times, [t_end]]))
    radii = np.array([np.linalg.norm(scene.camera_at(float(t)).position) for t in times])
    lo_p, hi_p = np.inf, 0.0
    span = np.linspace(0.0, scene.period(), frames)
    for obj in scene.objects:
        size = _bounding_radius(obj, models) * obj.scale
        centres = np.array([np.linalg.norm(obj.placement(float(t))[0][:3, 3]) for t in span])
        lo_p = min(lo_p, float(max(centres.min() - size, 1.0)))
        hi_p = max(hi_p, float(centres.max() + size))
    viewer = (float(radii.min()), float(radii.max()))
    if not scene.objects:   # the hole, its shadow and the sky alone: no table
        return Domain(viewer, (), ())
    cams = [scene.camera_at(float(t)) for t in times]
    orders = tuple(o for o in (scene.orders if orders is None else orders)
                   if o == 1 or _secondary_reaches(cams, (lo_p, hi_p)))
    return Domain(viewer, (lo_p, hi_p), orders)


def _screen_edge(cam, n: int = 48) -> np.ndarray:
    """World directions (observer frame) through the image's border, (4 n, 3)."""
    s = np.linspace(-1.0, 1.0, n)
    fx, fy = cam.focal
    pts = np.concatenate([np.c_[s, np.full(n, -1.0)], np.c_[s, np.full(n, 1.0)],
                          np.c_[np.full(n, -1.0), s], np.c_[np.full(n, 1.0), s]])
    d = np.c_[pts[:, 0] / fx, pts[:, 1] / fy, np.ones(len(pts))] @ cam.basis().T
    return d / np.linalg.norm(d, axis=1, keepdims=True)


SECONDARY_MARGIN_DEG = 1.0


def _secondary_reaches(cams, vertex: tuple) -> bool:
    """Whether secondary images can reach the screen in any frame: they lie within the largest
    order-2 psi of the domain's vertices (solver, 12 radii x 25 angles at each frame's
    distance) of the hole's direction in the static frame; a frame reaches them if the hole's
    direction is in view, or the image's border comes within that angle (plus 1 deg) of it,
    the border's directions aberrated back into the static frame."""
    from bhlut import solve

    from .observer import aberrate

    def hole_in_view(cam):
        d = -np.asarray(cam.position, np.float64)
        seen, _ = aberrate(d / np.linalg.norm(d), np.asarray(cam.velocity, np.float64))
        c = seen @ cam.basis()
        fx, fy = cam.focal
        return c[2] > 0 and abs(c[0] / c[2] * fx) <= 1 and abs(c[1] / c[2] * fy) <= 1

    if any(hole_in_view(c) for c in cams):
        return True
    p = np.geomspace(max(vertex[0], 1.0 + 1e-3), min(max(vertex[1], 1.01), R_MAX), 12)
    theta = np.linspace(0.0, np.pi, 25)
    P, T = (a.ravel() for a in np.meshgrid(p, theta))
    for cam in cams[:: max(1, len(cams) // 32)] + cams[-1:]:
        v = float(np.linalg.norm(cam.position))
        psi2 = float(np.max(np.asarray(solve(v, P, T, order=2, dtype="float64").psi)))
        back, _ = aberrate(_screen_edge(cam), -np.asarray(cam.velocity, np.float64))
        hole = -np.asarray(cam.position, np.float64) / v
        nearest = float(np.arccos(np.clip(np.max(back @ hole), -1.0, 1.0)))
        if nearest <= psi2 + np.radians(SECONDARY_MARGIN_DEG):
            return True
    return False


def _bounding_radius(obj, models) -> float:
    """Radius about the model's origin (as placed: a fitted model is centred first)."""
    if obj.disc is not None:
        return float(obj.disc.outer)
    return float(obj.fit) if obj.fit is not None else models.bounding_radius(obj.model)


def _file_table(path: Path, memory: int, orders, quiet: bool):
    """The 3D table of a scene's table file, built there (default meshes) when absent."""
    if path.is_file():
        return load_table(path)
    if path.suffix != ".bhlut":
        raise ValueError(f"table file {str(path)!r} does not exist (and is not a .bhlut path)")
    if not quiet:
        print(f"table {path} is absent: building it", file=sys.stderr)
    table = build_layers(default_layers(memory, orders), progress=not quiet)
    save_table(table, path)
    return table


def layers_3d(scene, quiet: bool = False) -> list:
    """The layers of a scene's orders (the table file's, from its header, or the default 3D)."""
    if scene.table_file is None:
        return default_layers(scene.table_memory, scene.orders)
    path = Path(scene.table_file)
    if not path.is_file():
        _file_table(path, scene.table_memory, scene.orders, quiet)
    layers, _, _ = read_layers(path)
    missing = [o for o in scene.orders if o not in layers]
    if missing:
        raise ValueError(f"table file {str(path)!r} has no order {missing[0]} (it has "
                         f"{sorted(layers)})")
    return [layers[o] for o in scene.orders]


def for_scene(scene, quiet: bool = False, dom: Domain | None = None):
    """The table a scene renders with (module doc), for the orders of its domain (`dom`,
    default `domain(scene)`): orders whose images cannot reach the screen are not built; None
    where no order is drawn (a scene without objects)."""
    dom = domain(scene) if dom is None else dom
    if not dom.orders:
        return None
    scene = dataclasses.replace(scene, orders=dom.orders)
    if scene.table_file is not None and not scene.table_slice:
        table = _file_table(Path(scene.table_file), scene.table_memory, scene.orders, quiet)
        check_covers([table.layer(o) for o in scene.orders], dom, str(scene.table_file))
        return table
    layers = layers_3d(scene, quiet)
    if scene.table_file is not None and (not dom.static or not scene.table_slice):
        check_covers(layers, dom, str(scene.table_file))
    if not scene.table_slice:
        return store.table(layers, quiet=quiet)
    layers = scene_layers(layers, dom)
    if dom.static:
        what = f"the table slice at the viewer's distance v = {layers[0].viewer[0]:g}"
    else:
        what = (f"a table for the observer's radii {dom.viewer[0]:.4g}-{dom.viewer[1]:.4g} "
                f"(slab {layers[0].viewer[0]:.4g}-{layers[0].viewer[1]:.4g})")
    if not quiet and not store.table_path(layers).is_file():
        print(f"solving {what} (orders {list(scene.orders)}) ...", file=sys.stderr)
    return store.table(layers, quiet=quiet, info={"viewer": dom.viewer,
                                                  "domain": dom.describe()})
