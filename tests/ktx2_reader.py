"""A KTX 2.0 reader written from the Khronos KTX 2.0 specification, for the tests only: it
shares no code with the writer (`bhlut.engine_formats`), so that a file both agree on is a
file the specification describes."""

from __future__ import annotations

import json
import struct

import numpy as np

IDENTIFIER = bytes([0xAB, 0x4B, 0x54, 0x58, 0x20, 0x32, 0x30, 0xBB, 0x0D, 0x0A, 0x1A, 0x0A])
FORMATS = {109: (np.dtype("<f4"), 4), 97: (np.dtype("<f2"), 4)}   # vkFormat: (dtype, channels)


def read(path):
    """(array (depth, height, width, channels), key/value dict, header dict) of a KTX2 file of
    one uncompressed 3D float texture with one level; AssertionError where the file breaks the
    specification."""
    buf = open(path, "rb").read()
    assert buf[:12] == IDENTIFIER, "bad identifier"
    names = ("vkFormat", "typeSize", "pixelWidth", "pixelHeight", "pixelDepth", "layerCount",
             "faceCount", "levelCount", "supercompressionScheme")
    head = dict(zip(names, struct.unpack_from("<9I", buf, 12)))
    dfd_off, dfd_len, kvd_off, kvd_len, sgd_off, sgd_len = struct.unpack_from("<4I2Q", buf, 48)
    assert head["supercompressionScheme"] == 0 and sgd_len == 0
    assert head["faceCount"] == 1 and head["layerCount"] == 0
    levels = max(1, head["levelCount"])
    level = [struct.unpack_from("<3Q", buf, 80 + 24 * i) for i in range(levels)]
    # data format descriptor: total size, then the basic block (KDF 1.3, section 5)
    total, = struct.unpack_from("<I", buf, dfd_off)
    assert total == dfd_len
    word0, version, block_size = struct.unpack_from("<IHH", buf, dfd_off + 4)
    assert word0 == 0 and version == 2
    model, primaries, transfer, flags = buf[dfd_off + 12:dfd_off + 16]
    bytes_plane0 = buf[dfd_off + 20]
    n_samples = (block_size - 24) // 16
    dtype, channels = FORMATS[head["vkFormat"]]
    assert model == 1 and transfer == 1 and n_samples == channels
    assert bytes_plane0 == dtype.itemsize * channels == head["typeSize"] * channels
    for i in range(n_samples):
        bit_off, bit_len, ctype = struct.unpack_from("<HBB", buf, dfd_off + 28 + 16 * i)
        assert bit_off == 8 * dtype.itemsize * i and bit_len + 1 == 8 * dtype.itemsize
        assert ctype & 0x80, "samples must be float"
    # key/value data
    kv, pos = {}, kvd_off
    while pos < kvd_off + kvd_len:
        n, = struct.unpack_from("<I", buf, pos)
        key, _, value = buf[pos + 4:pos + 4 + n].partition(b"\x00")
        kv[key.decode()] = value
        pos += 4 + n + (-n % 4)
    off, length, ulength = level[0]
    assert length == ulength and off % dtype.itemsize == 0 and off + length <= len(buf)
    shape = (max(1, head["pixelDepth"]), max(1, head["pixelHeight"]), head["pixelWidth"],
             channels)
    assert length == int(np.prod(shape)) * dtype.itemsize
    data = np.frombuffer(buf, dtype, count=int(np.prod(shape)), offset=off).reshape(shape)
    return data, kv, head


def metadata(kv):
    """The bhlut.layer entry as a dict."""
    return json.loads(kv["bhlut.layer"].rstrip(b"\x00").decode())
