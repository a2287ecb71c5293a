"""The renderer's table: a .bhlut file given by the scene, or the default one, built on demand
(both orders, the shipped optimised meshes of that memory) and cached in the user cache
directory (`BHLUT_CACHE` overrides it)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

DEFAULT_MEMORY = 4 << 20      # bytes per order


def cache_dir() -> Path:
    env = os.environ.get("BHLUT_CACHE")
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("bhlut"))


def default_path(memory: int = DEFAULT_MEMORY) -> Path:
    from bhlut.bvp import SOLVER_VERSION

    return cache_dir() / f"default-{memory >> 20}MB-s{SOLVER_VERSION}.bhlut"


def build_default(memory: int, path: Path, quiet: bool = False):
    from bhlut.fileformat import save_table
    from bhlut.meshfile import default_mesh
    from bhlut.table import Table, build

    parts = []
    for order in (1, 2):
        grid, params, source = default_mesh(memory, order)
        if not quiet:
            print(f"building the default table, order {order}: grid {tuple(grid)} ({source})",
                  file=sys.stderr)
        parts.append(build(grid, params, (order,), progress=not quiet))
    table = Table.merge(*parts)
    table.info["build_seconds"] = sum(t.info["build_seconds"] for t in parts)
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
