"""The renderer's table: a .bhlut file given by the scene, or the default one, built on demand
(both orders, the shipped optimised meshes of that memory) and cached in the user cache
directory (`BHLUT_CACHE_DIR` overrides it, as for the error ground truth)."""

from __future__ import annotations

import sys
from pathlib import Path

DEFAULT_MEMORY = 4 << 20      # bytes per order


def cache_dir() -> Path:
    from bhlut.errors import cache_dir as shared

    return shared()


def default_path(memory: int = DEFAULT_MEMORY) -> Path:
    """The cached default table's path: keyed by memory, solver, encoding and the shipped
    meshes, so that a new bhlut never reads a default table made with other meshes."""
    import hashlib

    from bhlut.bvp import SOLVER_VERSION
    from bhlut.meshfile import default_mesh
    from bhlut.table import ENCODING

    meshes = repr([(tuple(g), tuple(float(x) for x in p))
                   for g, p, _ in (default_mesh(memory, o) for o in (1, 2))])
    key = hashlib.sha256(meshes.encode()).hexdigest()[:10]
    return cache_dir() / f"default-{memory >> 20}MB-s{SOLVER_VERSION}-{ENCODING}-{key}.bhlut"


def build_default(memory: int, path: Path, quiet: bool = False):
    from bhlut.fileformat import save_table
    from bhlut.meshfile import default_mesh
    from bhlut.table import build_orders

    meshes = {}
    for order in (1, 2):
        grid, params, source = default_mesh(memory, order)
        if not quiet:
            print(f"building the default table, order {order}: grid {tuple(grid)} ({source})",
                  file=sys.stderr)
        meshes[order] = (grid, params)
    table = build_orders(meshes, progress=not quiet)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_table(table, path)
    return table


def load(path=None, memory: int = DEFAULT_MEMORY, quiet: bool = False):
    """The table of `path` (a .bhlut file; built there when absent) or the cached default."""
    from bhlut.fileformat import load_table

    p = Path(path) if path is not None else default_path(memory)
    if p.is_file():
        return load_table(p)
    if path is not None and p.suffix != ".bhlut":
        raise ValueError(f"table file {str(p)!r} does not exist (and is not a .bhlut path)")
    if not quiet:
        print(f"table {p} is absent: building it", file=sys.stderr)
    return build_default(memory, p, quiet)


SLICE_REFINE = 2


def _slice_key(meshes, v: float, refine: int, encoding: str) -> str:
    import hashlib

    from bhlut.bvp import SOLVER_VERSION

    text = repr((sorted((o, tuple(g), tuple(float(x) for x in p)) for o, (g, p) in meshes.items()),
                 float(v), refine, SOLVER_VERSION, encoding))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def viewer_slice(meshes, v: float, refine: int = SLICE_REFINE, quiet: bool = False,
                 cache: Path | None = None, encoding: str | None = None):
    """The (cached, in `cache` or `cache_dir()`) `bhlut.viewer_slice.at_viewer` table of
    `meshes` at viewer radius v, in `encoding` (default: the current one)."""
    import numpy as np

    from bhlut.atomic import atomic_write
    from bhlut.table import ENCODING, Table
    from bhlut.viewer_slice import at_viewer

    encoding = encoding or ENCODING
    key = _slice_key(meshes, v, refine, encoding)
    path = Path(cache or cache_dir()) / f"slice-v{v:.6g}-{key}.npz"
    if path.is_file():
        try:
            z = np.load(path)
            data = {int(k[5:]): z[k] for k in z.files if k.startswith("order")}
            if set(data) == set(meshes):
                from bhlut.mesh import Grid

                parts = [Table(grid=Grid(*data[o].shape[:3]), params=meshes[o][1],
                               data={o: data[o]}, info={}, encoding=encoding)
                         for o in sorted(data)]
                out = Table.merge(*parts)
                out.info = {"viewer": float(v), "refine": refine, "cached": str(path)}
                return out
        except (OSError, ValueError, KeyError):
            pass   # a damaged cache file is rebuilt
    if not quiet:
        print(f"solving the table slice at the viewer's distance v = {v:g} "
              f"(orders {sorted(meshes)}, refine {refine}) ...", file=sys.stderr)
    table = at_viewer(meshes, v, refine=refine, encoding=encoding)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: np.savez(f, **{f"order{o}": table.data[o] for o in table.orders}))
    return table


def for_scene(scene, quiet: bool = False):
    """The table a scene renders with: by default a slice at the observer's distance of the
    scene's table file's meshes (or the shipped meshes of the scene's memory); with
    `table.slice = false` the 3D table itself (the file, or the cached default)."""
    import numpy as np

    from bhlut.meshfile import default_mesh

    v = float(np.linalg.norm(np.asarray(scene.camera.position, np.float64)))
    if scene.table_file is not None or not scene.table_slice:
        base = load(scene.table_file, scene.table_memory, quiet)
        if not scene.table_slice:
            return base
        meshes = {o: base.mesh(o) for o in base.orders if o in scene.orders}
        return viewer_slice(meshes, v, quiet=quiet, encoding=base.encoding)
    meshes = {o: default_mesh(scene.table_memory, o)[:2] for o in scene.orders}
    return viewer_slice(meshes, v, quiet=quiet)
