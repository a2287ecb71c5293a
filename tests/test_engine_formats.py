"""Tables exported for engines (KTX2, EXR atlas, raw) read back by readers that are not ours
(a KTX2 parser written from the specification, OpenImageIO for EXR, numpy for raw) and checked
against the table: float32 bit for bit, float16 within half an ulp (numpy's round to nearest),
and the layer rebuilt from the file's metadata alone samples as the table does."""

import json

import numpy as np
import pytest

from bhlut import engine_formats as ef
from bhlut.mesh import params_from_dict
from bhlut.table import Layer, Table

import ktx2_reader


def _layer_of(meta) -> Layer:
    e = meta["layer"]
    g = e["grid"]
    return Layer(e["order"], (g["nv"], g["nu"], g["nt"]), params_from_dict(e["mesh"]),
                 e["mapping"], e["base"], e["interpolation"], viewer=tuple(e["viewer"]))


def _check_values(got, want, dtype):
    assert got.shape == want.shape
    if dtype == "float32":
        assert got.dtype == np.float32
        np.testing.assert_array_equal(got, want)   # bit for bit
        return
    want = want.astype(np.float64)
    big = np.abs(want) >= 65520.0   # rounds past float16's largest, 65504: infinite
    assert np.all(np.isinf(got[big]))
    g = got[~big]
    half_ulp = 0.5 * np.spacing(np.abs(g)).astype(np.float64)
    assert np.all(np.abs(g.astype(np.float64) - want[~big]) <= half_ulp)


def _read(fmt, path, dtype):
    """(texels (nv, nu, nt, 4), metadata) of one exported order, by the independent reader."""
    if fmt == "ktx2":
        data, kv, head = ktx2_reader.read(path)
        assert head["vkFormat"] == {"float32": 109, "float16": 97}[dtype]
        return data, ktx2_reader.metadata(kv)
    if fmt == "exr":
        oiio = pytest.importorskip("OpenImageIO", reason="pip install openimageio")
        inp = oiio.ImageInput.open(str(path))
        assert inp is not None, oiio.geterror()
        spec = inp.spec()
        meta = json.loads(spec.getattribute("bhlut"))
        img = inp.read_image(oiio.FLOAT if dtype == "float32" else oiio.HALF)
        inp.close()
        a = meta["atlas"]
        nu, nt, cols = a["slice_height"], a["slice_width"], a["columns"]
        assert spec.channelnames == ("R", "G", "B", "A")
        data = np.stack([img[(k // cols) * nu:(k // cols + 1) * nu,
                             (k % cols) * nt:(k % cols + 1) * nt] for k in range(a["slices"])])
        return data, meta
    doc = json.loads(path.with_name(path.name.split(".order")[0] + ".json").read_text())
    entry = next(f for f in doc["files"] if f["file"] == path.name)
    assert doc["byte_order"] == "little"
    data = np.fromfile(path, dtype={"float32": "<f4", "float16": "<f2"}[dtype])
    return data.reshape(entry["shape"]), entry


@pytest.mark.parametrize("dtype", ["float32", "float16"])
@pytest.mark.parametrize("fmt", ef.FORMATS)
def test_export_reads_back(render_table, tmp_path, fmt, dtype):
    table = render_table
    files = ef.write(table, tmp_path / "t", fmt, dtype)
    assert [p.name for p in files] == [p.name for p in ef.paths(tmp_path / "t", fmt,
                                                                table.orders, dtype)]
    rng = np.random.default_rng(5)
    v = np.exp(rng.uniform(np.log(1.5), np.log(500.0), 4000))
    p = np.exp(rng.uniform(np.log(1.2), np.log(500.0), 4000))
    theta = rng.uniform(0.0, np.pi, 4000)
    for order, path in zip(table.orders, files):
        data, meta = _read(fmt, path, dtype)
        _check_values(data, table.data[order], dtype)
        assert meta["dtype"] == dtype and meta["channels"][0] == "psi minus base"
        if dtype == "float32":   # the metadata alone is what a lookup needs
            lay = _layer_of(meta)
            assert lay == table.layer(order)
            again = Table({order: lay}, {order: np.asarray(data)})
            for a, b in zip(again.sample(v, p, theta, order), table.sample(v, p, theta, order)):
                np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_ktx2_header_fields(small_table, tmp_path):
    """The container's fields as the specification has them for a 3D RGBA32F texture."""
    path = ef.write(small_table, tmp_path / "s", "ktx2")[0]
    data, kv, head = ktx2_reader.read(path)
    nv, nu, nt = small_table.layer(1).grid
    assert (head["pixelWidth"], head["pixelHeight"], head["pixelDepth"]) == (nt, nu, nv)
    assert head["typeSize"] == 4 and head["levelCount"] == 1
    assert kv["KTXwriter"].startswith(b"bhlut")
    buf = path.read_bytes()
    # the level's data aligned to lcm(texel block size 16, 4)
    off = int.from_bytes(buf[80:88], "little")
    assert off % 16 == 0


def test_atlas_layout():
    assert ef.atlas_layout(16) == (4, 4)
    assert ef.atlas_layout(32) == (8, 4)
    assert ef.atlas_layout(1) == (1, 1)
    d = np.arange(3 * 2 * 2 * 1, dtype=np.float32).reshape(3, 2, 2, 1)
    img = ef.to_atlas(d)
    assert img.shape == (4, 4, 1)
    np.testing.assert_array_equal(img[2:4, 0:2], d[2])   # slice 2: column 0, row 1
    assert np.all(img[2:4, 2:4] == 0)


def test_bad_format_and_dtype(small_table, tmp_path):
    with pytest.raises(ValueError, match="format must be one of"):
        ef.write(small_table, tmp_path / "x", "png")
    with pytest.raises(ValueError, match="dtype must be one of"):
        ef.write(small_table, tmp_path / "x", "ktx2", "float64")
    assert not list(tmp_path.iterdir())


def test_cli_export_engine_format(tmp_path, capsys):
    """`bhlut export --format raw --half` writes the stem's files (and says so), which read back
    as the `.bhlut` export of the same build does; an unwritable stem is refused before the
    build, nothing written."""
    from helpers import run_main

    from bhlut.fileformat import load_table

    common = ["export", "--memory", "32KB", "--errors", "0", "--quiet", "--steps", "16"]
    rc, out, err = run_main([*common, "--out", tmp_path / "t.bhlut"], capsys)
    assert rc == 0, err
    rc, out, err = run_main([*common, "--format", "raw", "--half", "--out", tmp_path / "t"],
                            capsys)
    assert rc == 0, err
    assert "t.order1.f16" in out and "t.json" in out
    table = load_table(tmp_path / "t.bhlut")
    for o in table.orders:
        data, _ = _read("raw", tmp_path / f"t.order{o}.f16", "float16")
        _check_values(data, table.data[o], "float16")
    (tmp_path / "plain").write_text("a file, not a folder")
    before = sorted(tmp_path.iterdir())
    rc, out, err = run_main([*common, "--format", "ktx2", "--out", tmp_path / "plain" / "t"],
                            capsys)
    assert rc != 0 and "plain" in err and len(err.strip().splitlines()) == 1
    assert sorted(tmp_path.iterdir()) == before
