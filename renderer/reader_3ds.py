"""Reader for Autodesk .3DS files (the paper's model format): meshes and diffuse colours.

A .3DS file is a tree of chunks (uint16 id, uint32 length including the 6-byte header, little
endian). Read here: MAIN 0x4D4D > EDITOR 0x3D3D > OBJECT 0x4000 (name) > TRIMESH 0x4100 >
vertices 0x4110, faces 0x4120 (> face materials 0x4130), local frame 0x4160; materials 0xAFFF
(name 0xA000, diffuse 0xA020 with colour 0x0010 float / 0x0011 24-bit). The vertices are
stored in world coordinates already (the local frame 0x4160 only documents the pivot), so they
are used as they are. Keyframer data, textures and lights are ignored.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from .triangle_model import Model, make, merge

MAIN, EDITOR, OBJECT, TRIMESH = 0x4D4D, 0x3D3D, 0x4000, 0x4100
VERTICES, FACES, FACE_MATERIAL = 0x4110, 0x4120, 0x4130
MATERIAL, MAT_NAME, MAT_DIFFUSE = 0xAFFF, 0xA000, 0xA020
COLOUR_F, COLOUR_24, LIN_COLOUR_24, LIN_COLOUR_F = 0x0010, 0x0011, 0x0012, 0x0013
DEFAULT_COLOUR = (0.8, 0.8, 0.8)


class FormatError(ValueError):
    pass


def _chunks(buf: bytes, start: int, end: int):
    """(id, data start, chunk end) of the chunks in buf[start:end]."""
    pos = start
    while pos + 6 <= end:
        cid, length = struct.unpack_from("<HI", buf, pos)
        if length < 6 or pos + length > end:
            raise FormatError(f"chunk 0x{cid:04X} at byte {pos} has a bad length {length}")
        yield cid, pos + 6, pos + length
        pos += length


def _cstring(buf: bytes, pos: int, end: int) -> tuple:
    z = buf.find(b"\0", pos, end)
    if z < 0:
        raise FormatError(f"unterminated name at byte {pos}")
    return buf[pos:z].decode("latin-1"), z + 1


def _colour(buf, start, end):
    for cid, s, e in _chunks(buf, start, end):
        if cid in (COLOUR_24, LIN_COLOUR_24) and e - s >= 3:
            return tuple(c / 255.0 for c in buf[s:s + 3])
        if cid in (COLOUR_F, LIN_COLOUR_F) and e - s >= 12:
            return struct.unpack_from("<3f", buf, s)
    return None


def _material(buf, start, end):
    name, colour = None, None
    for cid, s, e in _chunks(buf, start, end):
        if cid == MAT_NAME:
            name = _cstring(buf, s, e)[0]
        elif cid == MAT_DIFFUSE:
            colour = _colour(buf, s, e)
    return name, colour


def _trimesh(buf, start, end):
    verts, faces, groups = None, None, []
    for cid, s, e in _chunks(buf, start, end):
        if cid == VERTICES:
            (n,) = struct.unpack_from("<H", buf, s)
            if s + 2 + 12 * n > e:
                raise FormatError("vertex list longer than its chunk")
            verts = np.frombuffer(buf, "<f4", 3 * n, s + 2).reshape(n, 3)
        elif cid == FACES:
            (n,) = struct.unpack_from("<H", buf, s)
            if s + 2 + 8 * n > e:
                raise FormatError("face list longer than its chunk")
            faces = np.frombuffer(buf, "<u2", 4 * n, s + 2).reshape(n, 4)[:, :3].astype(np.int64)
            for sid, ss, se in _chunks(buf, s + 2 + 8 * n, e):
                if sid == FACE_MATERIAL:
                    mname, p = _cstring(buf, ss, se)
                    (k,) = struct.unpack_from("<H", buf, p)
                    groups.append((mname, np.frombuffer(buf, "<u2", k, p + 2).astype(np.int64)))
    return verts, faces, groups


def load_3ds(path) -> Model:
    """All triangle meshes of a .3DS file, merged into one Model with per-vertex colours."""
    path = Path(path)
    buf = path.read_bytes()
    try:
        return _parse(buf, path.stem)
    except (ValueError, struct.error) as exc:   # FormatError, a bad model, a short buffer
        raise ValueError(f"{str(path)!r} is not a readable .3DS file: {exc}") from None


def _parse(buf: bytes, name: str) -> Model:
    if len(buf) < 6 or struct.unpack_from("<H", buf, 0)[0] != MAIN:
        raise FormatError("no MAIN chunk (0x4D4D) at the start")
    (length,) = struct.unpack_from("<I", buf, 2)
    if length > len(buf):
        raise FormatError(f"its MAIN chunk gives a length of {length} bytes, but the file has "
                          f"{len(buf)} (truncated?)")
    end = length
    materials, meshes = {}, []
    for cid, s, e in _chunks(buf, 6, end):
        if cid != EDITOR:
            continue
        for sid, ss, se in _chunks(buf, s, e):
            if sid == MATERIAL:
                mname, col = _material(buf, ss, se)
                if mname is not None:
                    materials[mname] = col or DEFAULT_COLOUR
            elif sid == OBJECT:
                oname, p = _cstring(buf, ss, se)
                for tid, ts, te in _chunks(buf, p, se):
                    if tid == TRIMESH:
                        meshes.append((oname, *_trimesh(buf, ts, te)))
    parts = []
    for oname, verts, faces, groups in meshes:
        if verts is None or faces is None or len(faces) == 0:
            continue
        if faces.max() >= len(verts):
            raise FormatError(f"object {oname!r}: a face refers to vertex {int(faces.max())} of "
                              f"{len(verts)}")
        col = np.tile(np.asarray(DEFAULT_COLOUR, np.float32), (len(verts), 1))
        for mname, idx in groups:
            idx = idx[idx < len(faces)]
            col[faces[idx].ravel()] = materials.get(mname, DEFAULT_COLOUR)
        parts.append(make(f"{name}, object {oname}", verts, faces, col))
    if not parts:
        raise FormatError("no triangle mesh in the file")
    return merge(name, parts)
