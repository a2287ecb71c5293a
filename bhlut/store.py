"""The one store of what bhlut caches: tables of every shape (the renderer's default 3D
tables, viewer slices) and arrays (the accuracy protocol's ground truth).

Entries live in the cache folder (`BHLUT_CACHE_DIR`, else the user cache directory), one file
each (tables as `.bhlut`, arrays as `.npy` with a `.json` checksum beside), named by a key:
the SHA-256 of the entry's content description (for a table its layers: mapping, base,
interpolation, grid, mesh, viewer range; the solver's version and steps; the file format).
Writes are atomic (`bhlut.atomic`); every read is checked (the table file's checksum, the
array's SHA-256), and a missing, stale or damaged entry is rebuilt, never trusted. An entry is
built under an exclusive lock on a `.lock` file beside it, so processes sharing the store (test
workers, several renders) build it once: the others wait and read it.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import sys
from pathlib import Path

import numpy as np

from .atomic import atomic_write
from .builder import build_layers
from .bvp import SOLVER_VERSION
from .fileformat import VERSION, TableFileError, load_table, save_table

TABLE_STEPS = 64   # RK4 steps of a stored table's nodes


def cache_dir() -> Path:
    """The cache folder: `BHLUT_CACHE_DIR`, else the user cache directory's `bhlut`."""
    import platformdirs

    return Path(os.environ.get("BHLUT_CACHE_DIR") or platformdirs.user_cache_dir("bhlut"))


def key(kind: str, spec: dict) -> str:
    """The content key of an entry: SHA-256 (20 hex digits) of its canonical description."""
    text = json.dumps({"kind": kind, "spec": spec, "solver": SOLVER_VERSION,
                       "format": VERSION}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _table_spec(layers, steps: int) -> dict:
    return {"layers": [lay.describe() for lay in sorted(layers, key=lambda x: x.order)],
            "steps": int(steps), "dtype": "float64"}


def table_path(layers, steps: int = TABLE_STEPS, folder=None) -> Path:
    """Where the table of `layers` is stored."""
    layers = list(layers)
    shapes = {lay.shape for lay in layers}
    shape = shapes.pop() if len(shapes) == 1 else "mixed"
    orders = "".join(str(lay.order) for lay in sorted(layers, key=lambda x: x.order))
    k = key("table", _table_spec(layers, steps))
    return Path(folder or cache_dir()) / f"{shape}-o{orders}-{k}.bhlut"


@contextlib.contextmanager
def _locked(path: Path):
    """An exclusive lock on `path`'s `.lock` file for the block (released when it ends, or
    when the process dies)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def table(layers, *, steps: int = TABLE_STEPS, quiet: bool = False, folder=None, info=None):
    """The table of `layers` (`bhlut.table.Layer`, any shape): read from the store, or built
    (float64 nodes, `steps` RK4 steps) and stored under the entry's lock (read again once the
    lock is held: another process may have built it). `info` is added to a new table's info."""
    layers = list(layers)
    path = table_path(layers, steps, folder)
    tab = _stored(layers, path, quiet=True)
    if tab is not None:
        return tab
    with _locked(path):
        tab = _stored(layers, path, quiet)
        if tab is not None:
            return tab
        if not quiet:
            desc = ", ".join(f"order {lay.order} {lay.shape} {tuple(lay.grid)}"
                             for lay in layers)
            print(f"building a table ({desc}); stored in {path.parent}", file=sys.stderr)
        tab = build_layers(layers, steps=steps, progress=not quiet)
        tab.info.update(info or {})
        save_table(tab, path)
        tab.info["stored"] = str(path)
        return tab


def _stored(layers, path: Path, quiet: bool):
    """The stored table of `layers` at `path`, or None if it is missing, damaged or not theirs."""
    if not path.is_file():
        return None
    try:
        tab = load_table(path)
    except TableFileError as exc:
        if not quiet:
            print(f"rebuilding a damaged store entry ({exc})", file=sys.stderr)
        return None
    if {o: lay for o, lay in tab.layers.items()} != {lay.order: lay for lay in layers}:
        return None
    tab.info["stored"] = str(path)
    return tab


def array(name: str, spec: dict, compute, folder=None) -> np.ndarray:
    """The array of an entry (`spec`: its content description), read from the store when its
    checksum holds, else `compute()`d and stored."""
    arr = load_array(name, spec, folder)
    if arr is None:
        with _locked(_array_path(name, spec, folder)):
            arr = load_array(name, spec, folder)   # (another process may have stored it)
            if arr is None:
                arr = compute()
                save_array(name, spec, arr, folder)
    return arr


def _array_path(name: str, spec: dict, folder=None) -> Path:
    return Path(folder or cache_dir()) / f"{name}-{key(name, spec)}.npy"


def load_array(name: str, spec: dict, folder=None):
    """The stored array of an entry, or None if it is missing or its checksum fails."""
    path = _array_path(name, spec, folder)
    meta = path.with_suffix(".json")
    if path.is_file() and meta.is_file():
        try:
            m = json.loads(meta.read_text())
            arr = np.load(path, allow_pickle=False)
            if hashlib.sha256(arr.tobytes()).hexdigest() == m["sha256"] and \
                    list(arr.shape) == m["shape"] and str(arr.dtype) == m["dtype"]:
                return arr
        except (OSError, ValueError, KeyError, TypeError):
            pass   # damaged: recompute
    return None


def save_array(name: str, spec: dict, arr, folder=None) -> None:
    """Store an entry's array (atomic writes: processes storing the same entry at once leave
    one whole copy)."""
    path = _array_path(name, spec, folder)
    arr = np.ascontiguousarray(arr)
    atomic_write(path, lambda f: np.save(f, arr, allow_pickle=False))
    atomic_write(path.with_suffix(".json"), lambda f: json.dump(
        {"sha256": hashlib.sha256(arr.tobytes()).hexdigest(), "shape": list(arr.shape),
         "dtype": str(arr.dtype), "spec": spec}, f), "w")


def use_compilation_cache() -> None:
    """JAX's persistent compilation cache in the store's folder: a second run of a command
    reuses the compiled solver (most of a viewer slice's 12 s is compilation). BHLUT_JAX_CACHE=0
    turns it off (the process's own compilations are then kept in memory only); a
    JAX_COMPILATION_CACHE_DIR in the environment is used instead of the folder."""
    if os.environ.get("BHLUT_JAX_CACHE", "1") == "0":
        return
    import jax

    try:
        jax.config.update("jax_compilation_cache_dir", os.environ.get(
            "JAX_COMPILATION_CACHE_DIR") or str(cache_dir() / "jax"))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    except Exception:   # a JAX without the options: no persistent cache
        pass
