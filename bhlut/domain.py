"""The table a domain needs: domain -> layers (a viewer slice, a slab over a range of viewer
radii, or the slab search with its warp scan), for the renderer, `bhlut export --scene` and
`bhlut optimize --scene` alike.

A `Domain` is what a scene needs of a table: the viewer-distance range of the observer, the
vertex-distance range of the objects, and the ray orders drawn (`renderer.scene_table.domain`
derives it from a scene). A static observer's domain is one distance: its layers are a viewer
slice solved at exactly that v, on the (refined) plane density of the 3D layers. A moving
observer's is a range: a slab whose viewer axis spans just that range (the same memory, the
3D layers' split and plane densities, the viewer nodes evenly spaced in log(v - 1)), its split
and order 1's warps chosen by the slab search over samples of the domain, so the memory goes
where the observer is.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np

from bhlut import store
from bhlut.builder import slice_layers
from bhlut.constants import R_MAX, V_LO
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


def search_slab(layers, dom: Domain, *, quiet: bool = True) -> list:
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


def check_covers(layers, dom: Domain, source: str) -> None:
    """ValueError naming the viewer radii a table's layers lack for a domain."""
    for lay in layers:
        lo, hi = lay.viewer
        if dom.viewer[0] < lo * (1 - 1e-12) or dom.viewer[1] > hi * (1 + 1e-12):
            raise ValueError(
                f"{source}: order {lay.order} covers viewer radii {lo:.6g}-{hi:.6g}, the scene "
                f"needs {dom.viewer[0]:.6g}-{dom.viewer[1]:.6g}; build one for the scene (leave "
                f"[table] file out) or give a table that covers it")
