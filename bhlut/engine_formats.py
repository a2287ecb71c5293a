"""Tables written for engines and other programs: KTX2 3D textures, an EXR slice atlas, raw arrays.

Every format holds, per ray order, the layer's RGBA texels exactly as the `.bhlut` file does
(psi minus the layer's base, gamma, d, e; shape (nv, nu, nt, 4): a 3D texture of width nt,
height nu and depth nv), in float32 or float16 (numpy's round to nearest: within half an ulp;
values past float16's range, the travel time d of far nodes, are infinite there),
and the layer's mapping (`Layer.describe()`, the constants) as metadata, so that a reader has
what `Table.sample` needs. The files of a table share a stem: `STEM.order1.ktx2`,
`STEM.order2.ktx2`, and so on.

- `ktx2`: one KTX 2.0 file per order (Khronos KTX 2.0 specification): vkFormat
  R32G32B32A32_SFLOAT (109) or R16G16B16A16_SFLOAT (97), pixelWidth nt, pixelHeight nu,
  pixelDepth nv, one level, no supercompression, a basic data format descriptor (RGBSDA,
  linear, float samples), and the key/value entry `bhlut.layer` (UTF-8 JSON).
- `exr`: one OpenEXR file per order (the `openexr` package): the nv slices laid out as a 2D
  atlas, the flip-book layout that Unity's, Godot's and Unreal's volume-texture imports take:
  slice k at column k % columns, row k // columns (row 0 at the top), each slice nt wide and nu
  high; channels R, G, B, A; the header attribute `bhlut` (JSON) gives the layout and the layer.
- `raw`: `STEM.orderN.f32` (or `.f16`): the little-endian texels in C order, and `STEM.json`
  describing every file (shape, dtype, byte order, layer).
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import numpy as np

from . import constants
from .atomic import atomic_target, atomic_write
from .table import Table

FORMATS = KTX2, EXR, RAW = ("ktx2", "exr", "raw")
DTYPES = {"float32": "<f4", "float16": "<f2"}

KTX2_IDENTIFIER = b"\xabKTX 20\xbb\r\n\x1a\n"
VK_FORMAT = {"float32": 109, "float16": 97}   # R32G32B32A32_SFLOAT, R16G16B16A16_SFLOAT
# Khronos data format: model RGBSDA, primaries BT.709, transfer linear; channel ids R G B A
KHR_DF_MODEL_RGBSDA, KHR_DF_PRIMARIES_BT709, KHR_DF_TRANSFER_LINEAR = 1, 1, 1
CHANNEL_IDS = (0, 1, 2, 15)
KHR_DF_SAMPLE_FLOAT_SIGNED = 0x80 | 0x40
FLOAT_BOUNDS = {"float32": (0xBF800000, 0x3F800000), "float16": (0xBC00, 0x3C00)}  # -1, +1


def describe(table: Table, order: int, dtype: str) -> dict:
    """The metadata of an order's texture: the layer, the texel layout and the constants."""
    lay = table.layer(order)
    return {"format": "bhlut-texture", "layer": lay.describe(), "dtype": dtype,
            "shape": [*lay.grid, 4], "channels": ["psi minus base", "gamma", "d", "e"],
            "constants": {"r_bh": constants.R_BH, "v_lo": constants.V_LO,
                          "r_max": constants.R_MAX}}


def check_dtype(dtype: str) -> str:
    if dtype not in DTYPES:
        raise ValueError(f"dtype must be one of {', '.join(DTYPES)}, got {dtype!r}")
    return dtype


def texels(table: Table, order: int, dtype: str) -> np.ndarray:
    """The order's texels in the storage precision, little-endian, C order (in float16 a
    value past its range, such as the travel time d of far nodes, is infinite)."""
    with np.errstate(over="ignore"):
        return np.ascontiguousarray(table.data[order], dtype=np.float32).astype(
            DTYPES[check_dtype(dtype)])


def paths(stem, fmt: str, orders, dtype: str = "float32") -> list:
    """The files a table of these orders is written to (`write`)."""
    stem = Path(stem)
    if fmt == RAW:
        ext = "f32" if dtype == "float32" else "f16"
        return [stem.with_name(f"{stem.name}.order{o}.{ext}") for o in orders] + \
            [stem.with_name(stem.name + ".json")]
    return [stem.with_name(f"{stem.name}.order{o}.{fmt}") for o in orders]


def write(table: Table, stem, fmt: str, dtype: str = "float32") -> list:
    """Write `table` in format `fmt` ("ktx2", "exr" or "raw") to files of the stem; each file
    written atomically. Returns their paths."""
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    check_dtype(dtype)
    targets = paths(stem, fmt, table.orders, dtype)
    out = []
    for o, path in zip(table.orders, targets):
        data, meta = texels(table, o, dtype), describe(table, o, dtype)
        if fmt == KTX2:
            body = ktx2_bytes(data, dtype, meta)
            out.append(atomic_write(path, lambda f, b=body: f.write(b)))
        elif fmt == EXR:
            out.append(write_exr_atlas(data, meta, path))
        else:
            out.append(atomic_write(path, lambda f, d=data: f.write(d.tobytes())))
    if fmt == RAW:
        doc = {"format": "bhlut-raw", "byte_order": "little", "files": [
            {"file": p.name, "order": o, **describe(table, o, dtype)}
            for p, o in zip(out, table.orders)]}
        text = json.dumps(doc, indent=1).encode()
        out.append(atomic_write(targets[-1], lambda f: f.write(text)))
    return out


def _dfd(dtype: str) -> bytes:
    """The data format descriptor: its total size, then one basic descriptor block."""
    size = 4 if dtype == "float32" else 2
    lower, upper = FLOAT_BOUNDS[dtype]
    samples = b"".join(struct.pack("<HBB4BII", 8 * size * i, 8 * size - 1,
                                   cid | KHR_DF_SAMPLE_FLOAT_SIGNED, 0, 0, 0, 0, lower, upper)
                       for i, cid in enumerate(CHANNEL_IDS))
    block = struct.pack("<IHH4B4B8B", 0, 2, 24 + len(samples), KHR_DF_MODEL_RGBSDA,
                        KHR_DF_PRIMARIES_BT709, KHR_DF_TRANSFER_LINEAR, 0, 0, 0, 0, 0,
                        4 * size, 0, 0, 0, 0, 0, 0, 0) + samples
    return struct.pack("<I", 4 + len(block)) + block


def _kvd(entries: dict) -> bytes:
    """Key/value data, sorted by key, each entry padded to 4 bytes."""
    out = b""
    for key in sorted(entries):
        kv = key.encode() + b"\x00" + entries[key]
        out += struct.pack("<I", len(kv)) + kv + b"\x00" * (-len(kv) % 4)
    return out


def ktx2_bytes(data: np.ndarray, dtype: str, meta: dict) -> bytes:
    """A KTX 2.0 file of one 3D RGBA float texture (data (depth, height, width, 4))."""
    depth, height, width, _ = data.shape
    size = 4 if dtype == "float32" else 2
    dfd = _dfd(dtype)
    kvd = _kvd({"KTXwriter": b"bhlut\x00",
                "bhlut.layer": json.dumps(meta, sort_keys=True).encode() + b"\x00"})
    header_len = 12 + 9 * 4 + 4 * 4 + 2 * 8   # identifier, header, index
    level_index_len = 3 * 8
    dfd_off = header_len + level_index_len
    kvd_off = dfd_off + len(dfd)
    end = kvd_off + len(kvd)
    align = math.lcm(4 * size, 4)
    data_off = end + (-end % align)
    payload = data.tobytes()
    head = KTX2_IDENTIFIER + struct.pack("<9I", VK_FORMAT[dtype], size, width, height, depth,
                                         0, 1, 1, 0)
    index = struct.pack("<4I2Q", dfd_off, len(dfd), kvd_off, len(kvd), 0, 0)
    levels = struct.pack("<3Q", data_off, len(payload), len(payload))
    return head + index + levels + dfd + kvd + b"\x00" * (data_off - end) + payload


def atlas_layout(nv: int) -> tuple:
    """(columns, rows) of an atlas of nv slices: columns the smallest power of two whose
    square holds them."""
    cols = 1
    while cols * cols < nv:
        cols *= 2
    return cols, -(-nv // cols)


def to_atlas(data: np.ndarray) -> np.ndarray:
    """(nv, nu, nt, 4) texels as an (rows nu, columns nt, 4) image (module doc); unused tiles
    zero."""
    nv, nu, nt, c = data.shape
    cols, rows = atlas_layout(nv)
    img = np.zeros((rows * nu, cols * nt, c), data.dtype)
    for k in range(nv):
        img[(k // cols) * nu:(k // cols + 1) * nu, (k % cols) * nt:(k % cols + 1) * nt] = data[k]
    return img


def write_exr_atlas(data: np.ndarray, meta: dict, path) -> Path:
    """An OpenEXR file of the texels' atlas (channels R, G, B, A; ZIP compression, lossless)
    with the layout in the header attribute `bhlut`."""
    import OpenEXR

    nv, nu, nt, _ = data.shape
    cols, rows = atlas_layout(nv)
    layout = {**meta, "atlas": {"slices": nv, "columns": cols, "rows": rows,
                                "slice_width": nt, "slice_height": nu,
                                "order": "slice k at column k % columns, row k // columns, "
                                         "row 0 at the top"}}
    img = to_atlas(data)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
              "bhlut": json.dumps(layout, sort_keys=True)}
    channels = {name: np.ascontiguousarray(img[..., i]) for i, name in enumerate("RGBA")}

    path = Path(path)
    with atomic_target(path, suffix=".exr") as tmp, OpenEXR.File(header, channels) as exr:
        exr.write(str(tmp))
    return path
