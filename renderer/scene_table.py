"""The table a scene renders with: scene -> domain -> layers -> table (from the store).

`domain(scene)` derives what the scene needs: the viewer-distance range of the observer over
the animation, the vertex-distance range of its objects (their motion and bounding radii) and
the ray orders drawn. A static observer's domain is one distance: by default (`[table] slice
= true`) the renderer draws from a viewer slice solved at exactly that v, on the (refined)
plane density of the scene's 3D layers. A moving observer's is a range: the renderer draws from
a slab whose viewer axis spans just that range (its memory `[table] memory` an order, the
shipped meshes' split and plane densities, the viewer nodes evenly spaced in log(v - 1)), so
the memory goes where the observer is. With `slice = false`, or a `[table] file` that is a full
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
from bhlut.builder import build_layers, slice_layers
from bhlut.constants import R_MAX, V_LO
from bhlut.fileformat import load_table, read_layers, save_table
from bhlut.meshfile import resolve_mesh
from bhlut.table import Layer

DEFAULT_MEMORY = 4 << 20      # bytes per order
SLAB_MARGIN = 0.02            # a slab's viewer range reaches this share beyond the domain's
SLAB_MIN_NV = 8               # viewer nodes of a slab at least (the viewer-axis cubic needs 3)


@dataclasses.dataclass(frozen=True)
class Domain:
    """What a scene needs of a table: viewer radii (lo, hi), vertex radii (lo, hi), orders."""

    viewer: tuple
    vertex: tuple
    orders: tuple

    def describe(self) -> dict:
        """The domain as JSON (a table file's `info.domain`)."""
        return {"viewer": list(self.viewer), "vertex": list(self.vertex),
                "orders": list(self.orders)}

    @property
    def static(self) -> bool:
        """One viewer radius (to 1e-9: a circular orbit's radius varies by rounding only)."""
        return self.viewer[1] - self.viewer[0] <= 1e-9 * self.viewer[1]


def domain(scene, frames: int = 256) -> Domain:
    """The scene's domain: the observer's radii over `frames` times of the animation (one
    radius for a static observer), the objects' vertex radii over the same times (their
    placement's centre distance -/+ the model's bounding radius times its scale; from the
    horizon where that reaches it), and the orders drawn (none, and no vertex radii, for a
    scene without objects)."""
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
    orders = tuple(o for o in scene.orders if o == 1 or _secondary_reaches(cams, (lo_p, hi_p)))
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


def default_layers(memory: int = DEFAULT_MEMORY, orders=(1, 2)) -> list:
    """The 3D layers of the shipped meshes of a memory."""
    return [Layer.of(o, *resolve_mesh(memory, o)[:2]) for o in orders]


def _resplit(grid, nv: int, first: int = 0) -> tuple:
    """The grid of the same memory with nv viewer nodes (plane axes doubled in turn, the
    first axis `first`: 0 nu, 1 nt)."""
    g_nv, nu, nt = grid
    k = first
    while g_nv > nv:
        g_nv //= 2
        nu, nt = (nu * 2, nt) if k % 2 == 0 else (nu, nt * 2)
        k += 1
    return grid._make((g_nv, nu, nt))


def slab_candidates(layer, viewer: tuple) -> list:
    """The slab layers of one 3D layer over `viewer` with SLAB_MIN_NV, 2 SLAB_MIN_NV, ... up to
    the 3D layer's viewer nodes (memory kept, the plane axes refined in turn: order 1 theta_c
    first, order 2 its distance axis first). Measured on the fly-in domain at 4 MB (20,000
    samples, shipped meshes): order 1 16 x 128 x 128 0.057 deg against 16 x 256 x 64 0.205;
    order 2 16 x 256 x 64 0.0033 against 16 x 128 x 128 0.0037."""
    (base,) = slab_layers([layer], viewer, nv_set=layer.grid.nv)
    first = 1 if layer.order == 1 else 0
    out, nv = [], SLAB_MIN_NV
    while nv <= layer.grid.nv:
        out.append(dataclasses.replace(base, grid=_resplit(layer.grid, nv, first)))
        nv *= 2
    return out or [base]


# The warp parameters the slab search scans (order 1), and by which factors: the A.1 u and
# theta_c axes' strengths down, the theta_c axis's uniform floor up. The shipped meshes
# concentrate u at infinity and theta_c at 0 for the whole viewer range, where far viewers set
# the max; near the hole the max sits next to the viewer, at every theta_c. Measured on the
# fly-in domain at 4 MB (16 x 128 x 128, 50,000 samples), scanning all seven free parameters
# by 1/10, 1/3, 3 and 10: only these three moved the max by more than 2 % (0.056 -> 0.018 deg,
# with u_k and t_k down by 30 and t_w up to 0.6), never in the other direction; the gradient
# steps after the scan, by 1 %.
SCAN = {"u_k": (1 / 10, 1 / 3), "t_k": (1 / 10, 1 / 3), "t_w": (3, 10)}
# Training samples of the search: one per five nodes of the layer, 5,000 to 50,000. Measured
# on the fly-in domain at 4 MB (2^18 nodes): with 20,000 the scan's max was 0.0195 deg on them
# and 0.0246 on 200,000 held-out samples; with 50,000, 0.0147 and 0.0152.
SEARCH_SAMPLES = (5_000, 50_000)
SEARCH_RULE = "order 1: each split scanned"   # (part of the stored result's key)
NODES_PER_SAMPLE = 5


def search_samples(layer) -> int:
    """Training samples of a layer's slab search."""
    lo, hi = SEARCH_SAMPLES
    return int(min(max(layer.grid.nodes // NODES_PER_SAMPLE, lo), hi))


def search_slab(layers, dom: "Domain", *, quiet: bool = True) -> list:
    """Per order, the slab (`slab_candidates`) with the lowest max psi error over samples of
    the domain (`search_samples`, seed 2014, log-uniform in the domain's radii); for order 1
    each candidate after a scan of the SCAN warp parameters (`bhlut.mesh_opt.optimize`'s
    derivative-free scan, a change kept if the max falls), the best after its scan: the
    shipped warps leave order 1's error mostly in the plane, so before the scan the fewest
    viewer nodes look best, while after it the viewer axis can dominate (near the horizon at
    16 MB: 8 x 512 x 256 0.032 deg against 16 x 256 x 256 0.0094 on held-out samples, the
    same scanned warps). The result is kept in the store, keyed by the candidates, samples,
    domain and rule (`SEARCH_RULE`)."""
    from bhlut import accuracy
    from bhlut.mesh import MeshParams
    from bhlut.mesh_opt.objective import lookup_errors
    from bhlut.mesh_opt.optimize import optimize

    box = accuracy.Box(dom.viewer, dom.vertex)
    best = []
    for lay in layers:
        cands = slab_candidates(lay, dom.viewer)
        samples = search_samples(lay)
        v, p, theta = accuracy.samples(box, samples)

        def search():
            truth = accuracy.truth(box, samples, lay.order, progress=False)[:, 0]
            errs = []
            for cand in cands:
                table = store.table([cand], quiet=True)   # (the chosen one is then read back)
                errs.append(float(lookup_errors(table, lay.order, v, p, theta, truth).max()))
                if not quiet:
                    print(f"  slab order {lay.order} {tuple(cand.grid)}: max {errs[-1]:.4g} "
                          "deg", file=sys.stderr)
            i = int(np.argmin(errs))
            params = cands[i].params
            if lay.order == 1:   # each split scanned, the best after its scan kept
                found = []
                for cand in cands:
                    res = optimize(cand.grid, 1, (v, p, theta, truth), cand.params, outer=1,
                                   scan=True, scan_factors=SCAN, viewer=cand.viewer)
                    found.append((res.max_deg, res.params))
                    if not quiet:
                        print(f"  slab order 1 {tuple(cand.grid)} scan of {', '.join(SCAN)}: "
                              f"max {res.max_deg:.4g} deg", file=sys.stderr)
                i = int(np.argmin([f[0] for f in found]))
                params = found[i][1]
            return np.array([i, *params], np.float64)

        spec = {"candidates": [c.describe() for c in cands], "samples": samples,
                "box": [list(dom.viewer), list(dom.vertex)],
                "scan": {k: list(f) for k, f in SCAN.items()}, "rule": SEARCH_RULE}
        found = store.array("slab-search", spec, search)
        best.append(dataclasses.replace(cands[int(found[0])],
                                        params=MeshParams(*(float(x) for x in found[1:]))))
    return best


def slab_layers(layers, viewer: tuple, nv_set: int | None = None) -> list:
    """Layers of the same memory, plane densities and choices whose viewer axis spans `viewer`
    (widened by SLAB_MARGIN in log(v - 1), within the table's range), its nodes evenly spaced:
    the viewer axis keeps at least the nodes the 3D layer had in that range (its warped nodes
    counted, plus two; a power of two, at least SLAB_MIN_NV), and the memory it frees refines
    the plane axes (nu and nt doubled in turn). Measured (benchmarks/results/scene_tables.md)
    with the count scaled by the range's share alone instead: order 2 got fewer viewer nodes
    there than the 3D warp had and came out worse (fly-in 4 MB: 0.018 against 0.0035 deg)."""
    lo, hi = viewer
    l_lo, l_hi = np.log(lo - 1.0), np.log(hi - 1.0)
    pad = SLAB_MARGIN * max(l_hi - l_lo, 1e-3)
    lo = max(V_LO, 1.0 + float(np.exp(l_lo - pad)))
    hi = min(R_MAX, 1.0 + float(np.exp(l_hi + pad)))
    out = []
    for lay in layers:
        nv = lay.grid.nv
        if nv_set is not None:
            want = min(nv, nv_set)
        else:
            v_nodes = np.asarray(lay.nodes(np.arange(nv))[0])[:, 0, 0]
            inside = int(np.sum((v_nodes >= lo) & (v_nodes <= hi))) + 2
            want = min(nv, max(SLAB_MIN_NV, 1 << int(np.ceil(np.log2(inside)))))
        out.append(dataclasses.replace(lay, grid=_resplit(lay.grid, want),
                                       params=lay.params._replace(v_k=0.0, v_w=0.0),
                                       viewer=(lo, hi)))
    return out


def scene_layers(layers, dom: Domain, *, search: bool = True, quiet: bool = True) -> list:
    """The layers of a domain's table from 3D `layers`: a viewer slice at a static observer's
    distance, a slab over a moving one's radii (its split chosen by `search_slab`, or with
    search=False the rule of `slab_layers`)."""
    if dom.static:
        return slice_layers(layers, 0.5 * (dom.viewer[0] + dom.viewer[1]))
    if search:
        return search_slab(layers, dom, quiet=quiet)
    return slab_layers(layers, dom.viewer)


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


def check_covers(layers, dom: Domain, source: str) -> None:
    """ValueError naming the viewer radii a table's layers lack for a domain."""
    for lay in layers:
        lo, hi = lay.viewer
        if dom.viewer[0] < lo * (1 - 1e-12) or dom.viewer[1] > hi * (1 + 1e-12):
            raise ValueError(
                f"{source}: order {lay.order} covers viewer radii {lo:.6g}-{hi:.6g}, the scene "
                f"needs {dom.viewer[0]:.6g}-{dom.viewer[1]:.6g}; build one for the scene (leave "
                f"[table] file out) or give a table that covers it")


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
