"""The .bhlut table file: self-describing header, checksum, float32 payload. No pickle.

One format for tables of every shape (3D, slab, viewer slice: `bhlut.table.Layer`). Layout
(little-endian):

| bytes | content |
|---|---|
| 8 | magic `b"BHLUT\\x00\\r\\n"` |
| 4 | format version, uint32 (3 written; 2 read) |
| 8 | header length H, uint64 |
| H | header, UTF-8 JSON (below) |
| pad | zero bytes up to a multiple of 16 from the file start |
| ... | payload: for each entry of `layers`, nv * nu * nt * 4 float32 (C order, shape |
|     | (nv, nu, nt, 4), the RGBA texel (psi minus the base, gamma, d, e)) |

Header fields (version 3): `format` ("bhlut-table"), `version`, `layers` (one per ray order,
in payload order, `Layer.describe()`: `order`, `grid` {nv, nu, nt}, `mesh` (the MeshParams
fields), `mapping`, `base`, `interpolation` (names of `bhlut.encoding`) and `viewer` [lo, hi],
the viewer radii of the viewer axis: [1.0001, 1000] for a 3D table, one radius twice for a
viewer slice), `constants` (r_bh, v_lo, r_max), `orders`, `encoding` (the preset name the
layers match, or null; informative), `dtype` ("<f4"), `payload_bytes`, `solver` (steps, dtype),
`info` (viewer, refine of a slice), `errors` (figures measured at export, if any), `created`,
and `sha256`: of the header's canonical JSON without the `sha256` field (keys sorted, no
spaces) followed by the payload, so a flipped bit anywhere is found.

Version 2 (read): the same without `viewer` (every layer a 3D table) and `info`, the layers'
choices given by `encoding` (the per-layer names must agree with it), `sha256` of the payload
alone. Version 1 (one mesh for all orders) is not read.
"""

from __future__ import annotations

import datetime
import hashlib
import io
import json
import struct
from pathlib import Path

import numpy as np

from . import mesh
from .atomic import atomic_write
from .encoding import check_encoding, preset
from .mesh import FULL_VIEWER, params_from_dict
from .table import Layer, Table

MAGIC = b"BHLUT\x00\r\n"
VERSION = 3
READS = (2, 3)
MAX_HEADER = 1 << 24


class TableFileError(ValueError):
    """A table file that is truncated, corrupt, of another format or another version."""


def _canonical(head: dict) -> bytes:
    return json.dumps({k: x for k, x in head.items() if k != "sha256"}, sort_keys=True,
                      separators=(",", ":")).encode()


def _header(table: Table) -> dict:
    return {
        "format": "bhlut-table", "version": VERSION,
        "layers": [table.layers[o].describe() for o in table.orders],
        "constants": {"r_bh": mesh.R_BH, "v_lo": mesh.V_LO, "r_max": mesh.R_MAX},
        "orders": list(table.orders), "encoding": table.encoding, "dtype": "<f4",
        "solver": {k: table.info[k] for k in ("steps", "dtype", "processes")
                   if k in table.info},
        "info": {k: table.info[k] for k in ("viewer", "refine", "domain") if k in table.info},
        "errors": table.info.get("errors"),
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def save_table(table: Table, path) -> Path:
    """Write `table` to `path` atomically (temporary file in the same folder, then rename)."""
    payload = [np.ascontiguousarray(table.data[o], dtype="<f4") for o in table.orders]
    head = _header(table)
    head["payload_bytes"] = int(sum(a.nbytes for a in payload))
    digest = hashlib.sha256(_canonical(head))
    for a in payload:
        digest.update(memoryview(a).cast("B"))
    head["sha256"] = digest.hexdigest()
    prefix = encode_header(head)

    def write(f):
        f.write(prefix)
        for a in payload:
            f.write(memoryview(a).cast("B"))

    return atomic_write(path, write)


def encode_header(head: dict) -> bytes:
    """The bytes before the payload: magic, version, header length, header JSON, padding to
    16 bytes."""
    hbytes = json.dumps(head, indent=1).encode()
    prefix = MAGIC + struct.pack("<IQ", VERSION, len(hbytes)) + hbytes
    return prefix + b"\x00" * (-len(prefix) % 16)


def read_header(path) -> tuple[dict, int]:
    """(header, payload offset) of a table file; raises `TableFileError` on a bad file."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            return _read_header(f, str(path))
    except OSError as exc:
        raise TableFileError(f"{path}: cannot read: {exc.strerror or exc}") from exc


def read_header_bytes(buf: bytes) -> tuple[dict, int]:
    """`read_header` of a table file's bytes."""
    return _read_header(io.BytesIO(buf), "<bytes>")


def _read_header(f, name: str) -> tuple[dict, int]:
    start = f.read(len(MAGIC) + 12)
    if len(start) < len(MAGIC) + 12 or start[: len(MAGIC)] != MAGIC:
        raise TableFileError(f"{name}: not a bhlut table file (bad magic)")
    version, hlen = struct.unpack("<IQ", start[len(MAGIC):])
    if version not in READS:
        raise TableFileError(f"{name}: table format version {version}, this bhlut "
                             f"reads versions {', '.join(map(str, READS))}")
    if hlen > MAX_HEADER:
        raise TableFileError(f"{name}: corrupt header length {hlen}")
    hbytes = f.read(hlen)
    if len(hbytes) != hlen:
        raise TableFileError(f"{name}: truncated header")
    try:
        head = json.loads(hbytes.decode())
        if not isinstance(head, dict) or head.get("version") != version:
            raise ValueError(f"header version {head.get('version')!r} != {version}")
    except (ValueError, AttributeError, RecursionError) as exc:
        raise TableFileError(f"{name}: corrupt header ({exc})") from None
    offset = len(MAGIC) + 12 + hlen
    offset += -offset % 16
    return head, offset


def _layer(entry, version: int, encoding) -> Layer:
    g = entry["grid"]
    grid = (int(g["nv"]), int(g["nu"]), int(g["nt"]))
    order = int(entry["order"])
    params = params_from_dict(entry["mesh"])
    if version == 2:
        lay = Layer.of(order, grid, params, check_encoding(encoding))
        named = tuple(entry.get(k, x.value) for k, x in
                      zip(("mapping", "base", "interpolation"), preset(order, encoding)))
        if named != tuple(x.value for x in preset(order, encoding)):
            raise ValueError(f"order {order}'s layer says {named}, its encoding {encoding!r} "
                             "says otherwise")
        if grid[0] < 2:
            raise ValueError(f"a version-2 grid has nv >= 2, got {grid}")
        return lay
    viewer = entry.get("viewer", FULL_VIEWER)
    return Layer(order, grid, params, entry["mapping"], entry["base"], entry["interpolation"],
                 viewer=tuple(viewer))


def read_layers(path) -> tuple[dict, int, dict]:
    """({order: Layer}, payload offset, header) of a table file, from its header alone (the
    payload is neither read nor checked: `load_table` does that); `TableFileError` if the
    header is malformed."""
    head, offset = read_header(path)
    return _layers_of(head, path), offset, head


def _layers_of(head: dict, path) -> dict:
    """{order: Layer} of a header; `TableFileError` if it is malformed."""
    version = head["version"]
    try:
        entries = head["layers"]
        if not isinstance(entries, list) or not entries:
            raise ValueError("no layers")
        layers = [_layer(e, version, head.get("encoding")) for e in entries]
        orders = [lay.order for lay in layers]
        if len(set(orders)) != len(orders) or orders != [int(o) for o in head["orders"]]:
            raise ValueError(f"bad orders {head['orders']!r}")
        if head.get("dtype") != "<f4":
            raise ValueError(f"unsupported dtype {head.get('dtype')!r}")
        if not isinstance(head["sha256"], str):
            raise ValueError("sha256 must be a string")
        for name, kinds in (("solver", (dict, type(None))), ("info", (dict, type(None))),
                            ("errors", (list, type(None)))):
            if not isinstance(head.get(name), kinds):
                raise ValueError(f"{name} must be {' or '.join(k.__name__ for k in kinds)}")
        const = head["constants"]
        if float(const["r_bh"]) != mesh.R_BH or float(const["v_lo"]) != mesh.V_LO:
            raise ValueError("mesh constants differ from this bhlut's")
    except (ValueError, KeyError, TypeError, AttributeError, OverflowError) as exc:
        raise TableFileError(f"{path}: corrupt header ({type(exc).__name__}: {exc})") from None
    return {lay.order: lay for lay in layers}


def load_table(path) -> Table:
    """Read and validate a table file (size, checksum, fields); see the module doc."""
    path = Path(path)
    head, offset = read_header(path)
    size = path.stat().st_size
    promised = head.get("payload_bytes")
    if not isinstance(promised, int) or isinstance(promised, bool) or promised % 4 or \
            size != offset + promised:
        raise TableFileError(f"{path}: truncated or padded payload ({size - offset} bytes, "
                             f"the header says {promised!r})")
    # the checksum first (header and payload), so that any changed byte is named as such
    raw = np.fromfile(path, dtype="<u1", offset=offset)
    digest = hashlib.sha256(_canonical(head)) if head["version"] >= 3 else hashlib.sha256()
    digest.update(memoryview(raw))
    if digest.hexdigest() != head.get("sha256"):
        raise TableFileError(f"{path}: checksum mismatch (corrupt header or payload)")
    layers = _layers_of(head, path)
    orders = list(layers)
    sizes = [layers[o].grid.nodes * 4 for o in orders]
    expected = 4 * sum(sizes)
    if promised != expected:   # (the file holds what the header promises: checked above)
        raise TableFileError(f"{path}: truncated or padded payload ({size - offset} bytes, "
                             f"expected {expected})")
    raw = raw.view("<f4")
    data, start = {}, 0
    for o, n in zip(orders, sizes):
        data[o] = raw[start:start + n].reshape(*layers[o].grid, 4)
        start += n
    info = {"errors": head.get("errors"), **(head.get("solver") or {}), **(head.get("info") or {})}
    return Table(layers, data, info)
