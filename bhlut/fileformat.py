"""The .bhlut table file: self-describing header, checksum, float32 payload. No pickle.

Layout (little-endian):

| bytes | content |
|---|---|
| 8 | magic `b"BHLUT\\x00\\r\\n"` |
| 4 | format version, uint32 (currently 2) |
| 8 | header length H, uint64 |
| H | header, UTF-8 JSON (below) |
| pad | zero bytes up to a multiple of 16 from the file start |
| ... | payload: for each entry of `layers`, nv * nu * nt * 4 float32 (C order, shape (nv, nu, nt, 4), the RGBA texel (psi, gamma, d, e)) |

Header fields: `format`, `version`, `layers` (one per ray order, in payload order: `order`,
`grid` {nv, nu, nt}, `mesh` (the MeshParams fields), `mapping`, `base` and `interpolation`
(what the encoding says for that order, written for readers; the encoding decides); each order
has its own mesh),
`constants` (the fixed mesh constants r_bh, v_lo, r_max), `orders`, `encoding` (psi, gamma in
radians, d coordinate time, e frequency ratio, in the texel's RGBA, psi minus a base:
"bent1-rel2-cvx", written now: order 1 on the A.1 mapping minus the bent flat-space psi
`geodesic.bent_psi`, order 2 on the "rel" mapping minus the shadow radius
`geodesic.shadow_psi`, both interpolated cubically along the viewer axis with extrapolated
ends ("cubic-v-ex"); read too: "flat1cv-rel2" (order 1 minus the flat-space psi
`geodesic.flat_psi`, "cubic-v" with the edge node repeated; order 2 trilinear), "flat1-rel2"
(that, order 1 trilinear) and "flat1" (both orders on A.1, order 2 raw, trilinear); see
`table.ENCODINGS`), `dtype` ("<f4"),
`payload_bytes`,
`sha256` (of the payload), `solver` (steps, version), `errors` (figures measured at export, if
any), `created`. Version 1 (one mesh for all orders) is not read.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import struct
from pathlib import Path

import numpy as np

from . import mesh
from .atomic import atomic_write
from .mesh import Grid
from .table import ENCODINGS, Table, layout

MAGIC = b"BHLUT\x00\r\n"
VERSION = 2


class TableFileError(ValueError):
    """A table file that is truncated, corrupt, of another format or another version."""


def _layer(table: Table, order: int) -> dict:
    g, prm = table.mesh(order)
    mapping, base, interpolation = layout(order, table.encoding)
    return {"order": order, "grid": {"nv": g.nv, "nu": g.nu, "nt": g.nt},
            "mesh": {k: float(x) for k, x in prm._asdict().items()},
            "mapping": mapping, "base": base, "interpolation": interpolation}


def _header(table: Table) -> dict:
    return {
        "format": "bhlut-table", "version": VERSION,
        "layers": [_layer(table, o) for o in table.orders],
        "constants": {"r_bh": mesh.R_BH, "v_lo": mesh.V_LO, "r_max": mesh.R_MAX},
        "orders": list(table.orders), "encoding": table.encoding, "dtype": "<f4",
        "solver": {k: table.info[k] for k in ("steps", "dtype") if k in table.info},
        "errors": table.info.get("errors"),
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def save_table(table: Table, path) -> Path:
    """Write `table` to `path` atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    payload = [np.ascontiguousarray(table.data[o], dtype="<f4") for o in table.orders]
    digest = hashlib.sha256()
    for a in payload:
        digest.update(memoryview(a).cast("B"))
    head = _header(table)
    head["payload_bytes"] = int(sum(a.nbytes for a in payload))
    head["sha256"] = digest.hexdigest()
    hbytes = json.dumps(head, indent=1).encode()
    prefix = MAGIC + struct.pack("<IQ", VERSION, len(hbytes)) + hbytes
    prefix += b"\x00" * (-len(prefix) % 16)

    def write(f):
        f.write(prefix)
        for a in payload:
            f.write(memoryview(a).cast("B"))

    return atomic_write(path, write)


def read_header(path) -> tuple[dict, int]:
    """(header, payload offset) of a table file; raises `TableFileError` on a bad file."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            start = f.read(len(MAGIC) + 12)
            if len(start) < len(MAGIC) + 12 or start[: len(MAGIC)] != MAGIC:
                raise TableFileError(f"{path}: not a bhlut table file (bad magic)")
            version, hlen = struct.unpack("<IQ", start[len(MAGIC):])
            if version != VERSION:
                raise TableFileError(f"{path}: table format version {version}, this bhlut "
                                     f"reads version {VERSION}")
            if hlen > 1 << 24:
                raise TableFileError(f"{path}: corrupt header length {hlen}")
            hbytes = f.read(hlen)
    except OSError as exc:
        raise TableFileError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    if len(hbytes) != hlen:
        raise TableFileError(f"{path}: truncated header")
    try:
        head = json.loads(hbytes.decode())
        for layer in head["layers"]:
            g = layer["grid"]
            int(layer["order"]), int(g["nv"]), int(g["nu"]), int(g["nt"]), dict(layer["mesh"])
        list(head["orders"]), head["sha256"], dict(head["constants"])
    except (ValueError, KeyError, TypeError) as exc:
        raise TableFileError(f"{path}: corrupt header ({exc})") from exc
    offset = len(MAGIC) + 12 + hlen
    offset += -offset % 16
    return head, offset


def load_table(path) -> Table:
    """Read and validate a table file (size, checksum, fields); see the module doc."""
    path = Path(path)
    head, offset = read_header(path)
    layers = head["layers"]
    orders = [int(layer["order"]) for layer in layers]
    if not orders or any(o not in (1, 2) for o in orders) or len(set(orders)) != len(orders) \
            or orders != [int(o) for o in head["orders"]]:
        raise TableFileError(f"{path}: bad orders {head['orders']!r}")
    if head.get("dtype") != "<f4" or head.get("encoding") not in ENCODINGS:
        raise TableFileError(f"{path}: unsupported dtype/encoding {head.get('dtype')!r}/"
                             f"{head.get('encoding')!r}")
    meshes = {}
    for layer in layers:
        g = layer["grid"]
        grid = Grid(int(g["nv"]), int(g["nu"]), int(g["nt"]))
        if any(n < 2 or n & (n - 1) for n in grid):
            raise TableFileError(f"{path}: grid sizes must be powers of two, got {tuple(grid)}")
        try:
            params = mesh.params_from_dict(layer["mesh"])
        except (KeyError, TypeError, ValueError) as exc:
            raise TableFileError(f"{path}: corrupt mesh parameters ({exc})") from exc
        meshes[int(layer["order"])] = (grid, params)
    sizes = [meshes[o][0].nodes * 4 for o in orders]
    expected = 4 * sum(sizes)
    size = path.stat().st_size
    if head.get("payload_bytes") != expected or size != offset + expected:
        raise TableFileError(f"{path}: truncated or padded payload ({size - offset} bytes, "
                             f"expected {expected})")
    raw = np.fromfile(path, dtype="<f4", offset=offset)
    if hashlib.sha256(memoryview(raw).cast("B")).hexdigest() != head["sha256"]:
        raise TableFileError(f"{path}: checksum mismatch (corrupt payload)")
    const = head["constants"]
    if abs(float(const.get("r_bh", 0)) - mesh.R_BH) > 0 or \
            abs(float(const.get("v_lo", 0)) - mesh.V_LO) > 0:
        raise TableFileError(f"{path}: mesh constants differ from this bhlut's")
    data, start = {}, 0
    for o, n in zip(orders, sizes):
        g = meshes[o][0]
        data[o] = raw[start:start + n].reshape(g.nv, g.nu, g.nt, 4)
        start += n
    info = {"errors": head.get("errors"), **head.get("solver", {})}
    first = meshes[orders[0]]
    return Table(grid=first[0], params=first[1], data=data, info=info, meshes=meshes,
                 encoding=head["encoding"])
