"""Bad input refused cleanly: one line naming the problem, exit status 2, no traceback, nothing
written; and fuzzing of the table loader, the scene parser, the .3DS reader and the OBJ loader
(every case either loads or raises ValueError, the CLI's one-line refusal)."""

import json
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import bhlut
from bhlut.atomic import OutputError, atomic_write
from bhlut.fileformat import TableFileError, load_table, save_table
from helpers import run_main
from renderer import models, scene as scene_mod
from renderer.reader_3ds import load_3ds

FUZZ = settings(max_examples=2500, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def refused(args, capsys, needle):
    rc, _, err = run_main(args, capsys)
    assert rc == 2 and needle in err and "Traceback" not in err, err
    assert err.count("\n") == 1, err   # one line


# --- output paths ----------------------------------------------------------------------------

def test_unwritable_outputs_are_refused_before_any_work(tmp_path, capsys, monkeypatch):
    # each refused at once (before the build), naming the path; nothing is created
    monkeypatch.setenv("BHLUT_CACHE_DIR", str(tmp_path / "cache"))
    afile = tmp_path / "afile"
    afile.write_text("x")
    for out, needle in ((tmp_path, "is a directory"), (afile / "t.bhlut", "is a file"),
                        ("", "empty"), ("/dev/full", "not a regular file")):
        refused(["export", "--memory", "64KB", "--out", out], capsys, needle)
    assert afile.read_text() == "x" and not (tmp_path / "cache").exists()
    refused(["render", "sphere", "--out", tmp_path], capsys, "is a directory")
    refused(["optimize", "--memory", "64KB", "--out", afile / "m.json"], capsys, "is a file")


def test_no_write_replaces_a_non_regular_file(tmp_path):
    # the rename would replace the node itself: refused, and the node is left as it was
    import os

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    for target in (fifo, tmp_path, "/dev/null"):
        with pytest.raises(OutputError, match="not a regular file|is a directory"):
            atomic_write(target, lambda f: f.write(b"data"))
    assert os.path.exists("/dev/null") and not os.path.isfile("/dev/null")
    assert [p.name for p in tmp_path.iterdir()] == ["pipe"]   # no temporary file left


# --- options -----------------------------------------------------------------------------------

@pytest.mark.parametrize("args,needle", [
    (("render", "sphere", "--time", "nan", "--out", "x.png"), "--time"),
    (("render", "sphere", "--time", "inf", "--out", "x.png"), "--time"),
    (("export", "--memory", "infMB", "--out", "x.bhlut"), "--memory"),
    (("export", "--memory", "-4MB", "--out", "x.bhlut"), "--memory"),
    (("export", "--memory", "0", "--out", "x.bhlut"), "--memory"),
    (("export", "--memory", "1e30MB", "--out", "x.bhlut"), "--memory"),
    (("export", "--errors", "-5", "--out", "x.bhlut"), "--errors"),
])
def test_bad_options(args, needle, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("BHLUT_CACHE_DIR", str(tmp_path / "cache"))
    refused(list(args), capsys, needle)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("field,value,needle", [
    ("u_k", -3.0, "'u_k' must be finite and >= 0"),
    ("t_c", 1.5, "'t_c' must be in [0, 1]"),
    ("v_k", "NaN", "'v_k' must be finite"),
    ("u_w", 1.0, "'u_w' must be in [0, 1)"),
    ("t_k", True, "'t_k' must be a number"),
])
def test_bad_mesh_parameters(field, value, needle, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    mesh = {"v_c": 0.5, "v_k": 1.0, "u_c": 0.5, "u_k": 1.0, "t_c": 0.0, "t_k": 1.0,
            field: float(value) if value == "NaN" else value}
    text = json.dumps({"format": "bhlut-mesh", "order": 1, "mesh": mesh})
    (tmp_path / "m.json").write_text(text)
    refused(["export", "--memory", "64KB", "--mesh", "m.json", "--out", "x.bhlut"], capsys, needle)
    assert not (tmp_path / "x.bhlut").exists()


# --- models ------------------------------------------------------------------------------------

def _binary_stl(tri):
    tri = np.asarray(tri, np.float32).reshape(-1, 3, 3)
    body = b"".join(struct.pack("<3f", 0, 0, 1) + t.tobytes() + b"\0\0" for t in tri)
    return b"\0" * 80 + struct.pack("<I", len(tri)) + body


def _3ds(verts, faces):
    """A minimal .3DS file: MAIN > EDITOR > OBJECT 'o' > TRIMESH > vertices, faces."""
    def chunk(cid, data):
        return struct.pack("<HI", cid, 6 + len(data)) + data

    v = struct.pack("<H", len(verts)) + np.asarray(verts, "<f4").tobytes()
    f = struct.pack("<H", len(faces)) + b"".join(struct.pack("<4H", *fc, 0) for fc in faces)
    tri = chunk(0x4100, chunk(0x4110, v) + chunk(0x4120, f))
    return chunk(0x4D4D, chunk(0x3D3D, chunk(0x4000, b"o\0" + tri)))


GOOD_V = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]


@pytest.mark.parametrize("name,data,needle", [
    ("nan.obj", b"v nan 1 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "vertex 0 is not finite"),
    ("inf.obj", b"v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n", "vertex 1 is not finite"),
    ("big.obj", b"v 0 0 0\nv 1e39 0 0\nv 0 1 0\nf 1 2 3\n", "not finite in float32"),
    ("zero.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "face index 0"),
    ("nan.stl", _binary_stl([[0, 0, 0], [np.nan, 0, 0], [0, 1, 0]]), "not finite"),
    ("nan.3ds", _3ds([[0, 0, 0], [1, np.nan, 0], [0, 1, 0]], [(0, 1, 2)]), "not finite"),
    ("range.3ds", _3ds(GOOD_V, [(0, 1, 7)]), "refers to vertex 7"),
    ("empty.obj", b"# nothing\n", "no triangles"),
])
def test_bad_models_are_refused(name, data, needle, tmp_path):
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(ValueError, match=needle):
        models.load(path)


def test_good_minimal_models_load(tmp_path):
    # the builders above make readable files (so the refusals are about the planted fault)
    for name, data in (("ok.stl", _binary_stl(GOOD_V)), ("ok.3ds", _3ds(GOOD_V, [(0, 1, 2)])),
                       ("ok.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")):
        (tmp_path / name).write_bytes(data)
        m = models.load(tmp_path / name)
        assert m.faces.shape == (1, 3) and np.allclose(np.sort(m.vertices, 0), np.sort(
            np.asarray(GOOD_V, np.float32), 0))


# --- fuzzing (2,500 cases each: 10,000 in all) ----------------------------------------------------

@pytest.fixture(scope="module")
def table_bytes(tmp_path_factory):
    t = bhlut.build(bhlut.Grid(2, 2, 2), orders=(1,), progress=False)
    path = save_table(t, tmp_path_factory.mktemp("fuzz") / "t.bhlut")
    return path.read_bytes()


JSON = st.recursive(st.none() | st.booleans() | st.integers(-2**70, 2**70) |
                    st.floats(allow_nan=True) | st.text(max_size=6),
                    lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=4), c,
                                                                       max_size=3), max_leaves=6)


def _header_paths(head, prefix=()):
    for k, x in (head.items() if isinstance(head, dict) else enumerate(head)):
        yield prefix + (k,)
        if isinstance(x, (dict, list)):
            yield from _header_paths(x, prefix + (k,))


@FUZZ
@given(data=st.data())
def test_fuzz_table_loader(table_bytes, tmp_path, data):
    # a header field replaced by any JSON value, the checksum recomputed so the header is
    # believed; or raw bytes flipped or cut: the load succeeds or raises TableFileError
    import hashlib

    from bhlut import fileformat as ff

    head, offset = ff.read_header_bytes(table_bytes)
    payload = table_bytes[offset:]
    if data.draw(st.booleans()):
        paths = sorted(_header_paths(head), key=str)
        where = data.draw(st.sampled_from(paths))
        node = head
        for k in where[:-1]:
            node = node[k]
        node[where[-1]] = data.draw(JSON)
        head.pop("sha256", None)
        digest = hashlib.sha256(ff._canonical(head))
        digest.update(payload)
        head["sha256"] = digest.hexdigest()
        raw = ff.encode_header(head) + payload
    else:
        raw = bytearray(table_bytes)
        for _ in range(data.draw(st.integers(1, 4))):
            raw[data.draw(st.integers(0, len(raw) - 1))] ^= 1 << data.draw(st.integers(0, 7))
        raw = bytes(raw[:data.draw(st.integers(0, len(raw)))])
    path = tmp_path / "f.bhlut"
    path.write_bytes(raw)
    try:
        t = load_table(path)
    except TableFileError:
        return
    assert all(np.shape(t.data[o]) == (*t.layer(o).grid, 4) for o in t.orders)


SCENE_KEYS = ("observer", "table", "objects", "background", "light", "ambient", "orders",
              "colour_shift", "duration", "position", "look_at", "fov", "size", "fall", "orbit",
              "path", "model", "scale", "radius", "axis", "time", "from", "memory", "file",
              "slice", "clock", "end", "phase", "fit")
SCENE_VALUES = st.recursive(st.none() | st.booleans() | st.integers(-10**6, 10**6) |
                            st.floats(allow_nan=True) | st.sampled_from(["sphere", "apollo",
                                                                         "infinity", "proper"]),
                            lambda c: st.lists(c, max_size=4) | st.dictionaries(
                                st.sampled_from(SCENE_KEYS), c, max_size=4), max_leaves=12)


@FUZZ
@given(doc=st.dictionaries(st.sampled_from(SCENE_KEYS), SCENE_VALUES, max_size=5))
def test_fuzz_scene_parser(doc):
    try:
        scene_mod.from_dict(doc)
    except ValueError:
        pass


@FUZZ
@given(data=st.data())
def test_fuzz_3ds_reader(tmp_path, data):
    raw = bytearray(_3ds(GOOD_V, [(0, 1, 2)]))
    for _ in range(data.draw(st.integers(1, 6))):
        raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    raw = bytes(raw[:data.draw(st.integers(0, len(raw)))]) + data.draw(st.binary(max_size=16))
    path = tmp_path / "f.3ds"
    path.write_bytes(raw)
    try:
        m = load_3ds(path)
    except ValueError:
        return
    assert np.isfinite(m.vertices).all() and int(m.faces.max()) < len(m.vertices)


OBJ_LINE = st.one_of(
    st.builds(lambda xs: "v " + " ".join(xs), st.lists(st.sampled_from(
        ["0", "1", "-2.5", "nan", "inf", "1e39", "x", ""]), min_size=0, max_size=4)),
    st.builds(lambda xs: "f " + " ".join(xs), st.lists(st.sampled_from(
        ["1", "2", "3", "0", "-1", "9", "1/1", "2//2", "a"]), min_size=0, max_size=4)),
    st.text(max_size=8))


@FUZZ
@given(lines=st.lists(OBJ_LINE, max_size=8))
def test_fuzz_obj_loader(tmp_path, lines):
    path = tmp_path / "f.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n" + "\n".join(lines) + "\n", errors="replace")
    try:
        m = models.load(path)
    except ValueError:
        return
    assert np.isfinite(m.vertices).all() and int(m.faces.max()) < len(m.vertices)


def test_deeply_nested_scene_files(tmp_path, capsys):
    # 3,000 nested arrays (TOML) and 100,000 (JSON): one line, not a RecursionError
    (tmp_path / "deep.toml").write_text("x = " + "[" * 3000 + "]" * 3000 + "\n")
    (tmp_path / "deep.json").write_text('{"x": ' + "[" * 100_000 + "]" * 100_000 + "}")
    for name in ("deep.toml", "deep.json"):
        refused(["render", tmp_path / name, "--out", tmp_path / "x.png"], capsys,
                "nested too deeply")
    assert not (tmp_path / "x.png").exists()


def test_mistyped_scene_field_suggests_the_nearest_name():
    with pytest.raises(ValueError, match="unknown field 'obervser' \\(did you mean 'observer'"):
        scene_mod.from_dict({"obervser": {}, "objects": [{"model": "sphere"}]})
    with pytest.raises(ValueError, match="unknown field 'qqq' \\(known:"):
        scene_mod.from_dict({"qqq": 1, "objects": [{"model": "sphere"}]})


# --- truncated model files and a view without a direction, through `bhlut render` -------------

def _ply_promising_more_faces():
    return (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            b"property float z\nelement face 5\nproperty list uchar int vertex_indices\n"
            b"end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")


def _glb_longer_than_the_file():
    import trimesh

    glb = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]).export(file_type="glb")
    return glb[:8] + struct.pack("<I", len(glb) + 100) + glb[12:]


def _3ds_main_longer_than_the_file():
    good = _3ds(GOOD_V, [(0, 1, 2)])
    return good[:2] + struct.pack("<I", len(good) + 64) + good[6:]


@pytest.mark.parametrize("name,make_data,needle", [
    ("short.ply", _ply_promising_more_faces, "declares 5 face elements, the file holds 1"),
    ("short.glb", _glb_longer_than_the_file, "but the file has"),
    ("short.3ds", _3ds_main_longer_than_the_file, "MAIN chunk gives a length"),
])
def test_truncated_model_files_are_refused(name, make_data, needle, tmp_path, capsys):
    """Each file is refused in one line naming what it lacks, and no image is written (the
    same files with a consistent header load: `test_good_minimal_models_load` and the GLB
    exported whole below)."""
    (tmp_path / name).write_bytes(make_data())
    (tmp_path / "s.toml").write_text(f'[[objects]]\nmodel = "{name}"\n')
    refused(["render", tmp_path / "s.toml", "--out", tmp_path / "x.png"], capsys, needle)
    assert not (tmp_path / "x.png").exists()


def test_whole_glb_and_ply_load(tmp_path):
    import trimesh

    mesh = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    for ext in ("glb", "ply"):
        (tmp_path / f"ok.{ext}").write_bytes(mesh.export(file_type=ext))
        assert len(models.load(tmp_path / f"ok.{ext}").faces) == 1


def test_an_observer_looking_at_itself_is_refused(tmp_path, capsys):
    (tmp_path / "s.toml").write_text('[observer]\nposition = [0, 2, -25]\nlook_at = [0, 2, -25]\n'
                                     '[[objects]]\nmodel = "sphere"\n')
    refused(["render", tmp_path / "s.toml", "--out", tmp_path / "x.png"], capsys,
            "is the observer's own position")
    assert not (tmp_path / "x.png").exists()
    with pytest.raises(ValueError, match="keyframe's own position"):
        scene_mod.from_dict({"observer": {"path": [
            {"time": 0, "position": [0, 0, -20], "look_at": [0, 0, -20]},
            {"time": 1, "position": [0, 0, -15]}]}})
