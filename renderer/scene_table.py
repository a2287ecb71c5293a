"""The table a scene renders with: scene -> domain -> layers -> table (from the store).

The domain of a static observer is its distance v: by default (`[table] slice = true`) the
renderer draws from a viewer slice solved at exactly that v, on the (refined) plane density of
the scene's 3D table's layers; with `slice = false` from the 3D table itself. The 3D layers
are those of `[table] file` (read from its header alone; the file is built there when absent)
or, by default, the shipped optimised meshes of `[table] memory` (`bhlut.meshfile.resolve_mesh`).
Only the orders the scene draws are built. Slices and default tables live in the one store
(`bhlut.store`), keyed by their content.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from bhlut import store
from bhlut.build import build_layers, slice_layers
from bhlut.fileformat import load_table, read_layers, save_table
from bhlut.meshfile import resolve_mesh
from bhlut.table import Layer

DEFAULT_MEMORY = 4 << 20      # bytes per order


def default_layers(memory: int = DEFAULT_MEMORY, orders=(1, 2)) -> list:
    """The 3D layers of the shipped meshes of a memory."""
    return [Layer.of(o, *resolve_mesh(memory, o)[:2]) for o in orders]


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
    """The 3D layers of a scene's orders (the table file's, from its header, or the default)."""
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


def for_scene(scene, quiet: bool = False):
    """The table a scene renders with (module doc)."""
    if not scene.table_slice:
        if scene.table_file is not None:
            return _file_table(Path(scene.table_file), scene.table_memory, scene.orders, quiet)
        return store.table(default_layers(scene.table_memory, scene.orders), quiet=quiet)
    v = float(np.linalg.norm(np.asarray(scene.camera.position, np.float64)))
    layers = slice_layers(layers_3d(scene, quiet), v)
    if not quiet and not store.table_path(layers).is_file():
        print(f"solving the table slice at the viewer's distance v = {v:g} (orders "
              f"{list(scene.orders)}) ...", file=sys.stderr)
    return store.table(layers, quiet=quiet, info={"viewer": v})
