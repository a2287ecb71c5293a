"""Mesh files (mesh.json) and the optimised meshes shipped with bhlut.

A mesh file is JSON: {"format": "bhlut-mesh", "version": 1, "order": 1 or 2 (optional),
"memory_bytes", "grid": {"nv", "nu", "nt"} (optional), "mesh": {the MeshParams fields}, ...};
`bhlut optimize` writes one (with its objective and history), `bhlut export --mesh` reads one.
The shipped meshes (`bhlut/data/meshes.json`, made by `benchmarks/error_table.py`) are a list
of such documents, one per memory and order; `default_mesh` picks the one for a memory and order,
and `resolve_mesh` is the one function that resolves the mesh of (memory, order, mesh file,
split) for export, optimize and the renderer's tables.
"""

from __future__ import annotations

import functools
import json
import math
from importlib import resources
from pathlib import Path

from .atomic import atomic_write
from .encoding import Mapping, mapping_of
from .mesh import Grid, MeshParams, params_from_dict, split_for_memory
from .parsing import ORDERS, check_grid_sizes, parse_grid

# The start of the optimiser, and the mesh of a memory with no shipped mesh nearby, per order.
# Order 1 (A.1 mapping): viewer density peaked at v ~ 4, strong log-like density into the A.1
# point at infinity (measured at 4 MB: primary max 0.53 deg against 44 deg for the uniform
# mesh), a second u peak at the hole (16 MB, shipped mesh: 0.153 -> 0.098 deg), and on the
# theta_c axis a uniform floor of weight 0.05 (t_w, t_k2 = 0) under the peak at theta_c = 0, for
# vertices between the viewer and the hole next to the axis (theta_c -> pi), where the peak
# leaves few nodes (64 MB, shipped cubic-v mesh: 0.0271 -> 0.0200 deg).
# Order 2 ("rel" mapping): log-like density into the hole's boundary y = 0 and density at the
# axis behind the hole theta = pi (measured at 4 MB, 64^3: secondary max 0.014 deg).
START = MeshParams(v_c=0.62, v_k=5.0, u_c=0.5, u_k=3000.0, t_c=0.0, t_k=30000.0, u_w=0.15,
                   u_c2=1.0, u_k2=100.0, t_w=0.05, t_c2=1.0, t_k2=0.0)
START2 = MeshParams(v_c=0.62, v_k=5.0, u_c=0.0, u_k=30.0, t_c=1.0, t_k=20.0)


def start_mesh(order: int) -> MeshParams:
    """The starting mesh of an order's mapping."""
    return START2 if order == 2 else START


def mesh_doc(grid: Grid | None, params: MeshParams, order: int | None = None, **extra) -> dict:
    doc = {"format": "bhlut-mesh", "version": 1}
    if order is not None:
        doc["order"] = int(order)
        doc["mapping"] = mapping_of(order).value
    if grid is not None:
        doc["memory_bytes"] = grid.bytes
        doc["grid"] = {"nv": grid.nv, "nu": grid.nu, "nt": grid.nt}
    doc["mesh"] = {k: float(v) for k, v in params._asdict().items()}
    doc.update(extra)
    return doc


def save_mesh(path, doc: dict) -> Path:
    """Write a mesh document atomically."""
    return atomic_write(path, lambda f: json.dump(doc, f, indent=1), "w")


def parse_mesh(doc, source="mesh") -> tuple:
    """(MeshParams, Grid or None, order or None) of a mesh document; ValueError if malformed."""
    try:
        params = params_from_dict(doc["mesh"])
        g = doc.get("grid")
        grid = Grid(int(g["nv"]), int(g["nu"]), int(g["nt"])) if g else None
        order = int(doc["order"]) if doc.get("order") is not None else None
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ValueError(f"{source} is not a bhlut mesh ({type(exc).__name__}: {exc})") from None
    if grid is not None:
        check_grid_sizes(grid, f"{source}: grid sizes")
    if any(not math.isfinite(x) or x < 0 for x in params):
        raise ValueError(f"{source}: mesh parameters must be >= 0, got {tuple(params)}")
    if any(not (0 <= w < 1) for w in (params.v_w, params.u_w, params.t_w)):
        raise ValueError(f"{source}: second-peak weights must be in [0, 1), got "
                         f"{(params.v_w, params.u_w, params.t_w)}")
    if order is not None and order not in ORDERS:
        raise ValueError(f"{source}: order must be 1 or 2, got {order}")
    mapping = _doc_mapping(doc, source)
    if order is not None and mapping is not mapping_of(order):
        raise ValueError(f"{source}: a mesh of the {mapping.value!r} mapping; order {order} "
                         f"tables use the {mapping_of(order).value!r} mapping")
    return params, grid, order


def _doc_mapping(doc, source) -> Mapping:
    try:
        return Mapping.parse(doc.get("mapping", Mapping.A1.value))
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None


def load_mesh(path) -> tuple:
    """(MeshParams, Grid or None, order or None) from a mesh.json."""
    try:
        with open(path) as f:
            doc = json.load(f)
    except OSError as exc:
        raise ValueError(f"cannot read mesh file {path}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise ValueError(f"mesh file {path} is not JSON ({exc})") from None
    return parse_mesh(doc, f"mesh file {path}")


def shipped() -> list:
    """The shipped mesh documents (empty if the package has none); read once."""
    return [dict(d) for d in _shipped()]


@functools.lru_cache(maxsize=1)
def _shipped() -> tuple:
    try:
        text = resources.files("bhlut").joinpath("data/meshes.json").read_text()
    except (FileNotFoundError, OSError):
        return ()
    return tuple(json.loads(text)["meshes"])


def default_mesh(memory_bytes: int, order: int) -> tuple:
    """(Grid, MeshParams, source) for a memory and order: the shipped mesh of that memory and
    order if there is one, else the params of the nearest shipped memory (or START) on the
    default split."""
    docs = [d for d in _shipped() if int(d.get("order", 0)) == order
            and _doc_mapping(d, "shipped mesh") is mapping_of(order)]
    for d in docs:
        if int(d["memory_bytes"]) == memory_bytes:
            params, grid, _ = parse_mesh(d, "shipped mesh")
            return grid, params, f"shipped mesh {memory_bytes // 2**20} MB order {order}"
    grid = split_for_memory(memory_bytes)
    if docs:
        d = min(docs, key=lambda d: abs(math.log2(int(d["memory_bytes"]) / memory_bytes)))
        params, _, _ = parse_mesh(d, "shipped mesh")
        return grid, params, (f"params of the shipped {int(d['memory_bytes']) // 2**20} MB "
                              f"order {order} mesh on the default split")
    return grid, start_mesh(order), "built-in start mesh on the default split"


def resolve_mesh(memory: int, order: int, *, mesh_file=None, split=None,
                 other_order: str = "error") -> tuple:
    """(Grid, MeshParams, source) of a table order: the one place export, optimize and the
    renderer's tables resolve their mesh.

    **Arguments:**
    - `memory`: bytes of the order's texture.
    - `mesh_file`: a mesh.json whose density (and grid, where it holds `memory`) to use;
      default: the shipped mesh (`default_mesh`).
    - `split`: a grid (Grid or "NVxNUxNT") that overrides the mesh's; it must hold `memory`.
    - `other_order`: what a mesh file of another order does: "error" (ValueError) or
      "default" (the order keeps its default mesh; export with a file of one order).
    """
    given = load_mesh(mesh_file) if mesh_file is not None else None
    if given is not None and given[2] not in (None, order):
        if other_order == "error":
            raise ValueError(f"mesh file {mesh_file} is a mesh of order {given[2]}, not {order}")
        given = None
    if given is None:
        grid, params, source = default_mesh(memory, order)
    else:
        params, grid, _ = given
        source = str(mesh_file)
    if split is not None:
        text = split
        grid = Grid(*(parse_grid(split) if isinstance(split, str) else split))
        if grid.bytes != memory:
            raise ValueError(f"--split {text} holds {grid.bytes} bytes, not {memory}")
    elif grid is None or grid.bytes != memory:
        grid = split_for_memory(memory)
    return grid, params, source
