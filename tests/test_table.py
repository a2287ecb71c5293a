"""Table build, lookup, devices, file format and export."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import bhlut
from helpers import run_main
from bhlut import accuracy, mesh
from bhlut.encoding import Interpolation
from bhlut.bvp import solve_nodes
from bhlut.fileformat import TableFileError, load_table, save_table


def test_nodes_hold_the_solver_values(small_table):
    # At texel centres the lookup returns the node itself: compare with a fresh float64 solve.
    for order in (1, 2):
        # (each order's nodes on its own mapping: A.1 for order 1, "rel" for order 2)
        g, prm = small_table.mesh(order)
        v, p, t, u, _ = (np.asarray(a) for a in small_table.layer(order).nodes([3, 11]))
        sel = (np.asarray(p) < 999) & (u > 0)
        ref = bhlut.solve(v[sel], p[sel], t[sel], order, dtype="float64", steps=256)
        got = small_table.values(order)[[3, 11]][sel]
        # 1e-4 deg: the float32 64-step solver's accuracy (benchmarks/results/bvp.md)
        assert np.degrees(np.max(np.abs(got[:, 0] - np.asarray(ref.psi)))) < 1e-4
        assert np.degrees(np.max(np.abs(got[:, 1] - np.asarray(ref.gamma)))) < 1e-4
        np.testing.assert_allclose(got[:, 2], np.asarray(ref.d), rtol=1e-4)
        np.testing.assert_allclose(got[:, 3], np.asarray(ref.e), rtol=1e-6)


def test_sample_at_node_returns_node(small_table):
    g, prm = small_table.mesh(1)
    # float32 inputs (the renderer's path) round the node's position; keep away from the
    # viewer (u < 0.1), where psi is ill-conditioned in (p, theta), and from the far point.
    v, p, t, u, _ = (np.asarray(a) for a in mesh.node_coords(g, prm, [12]))
    sel = (p < 1e4) & (u > 0.1)
    psi = np.asarray(small_table.sample(v[sel], p[sel], t[sel], 1)[0])
    np.testing.assert_allclose(psi, small_table.values(1)[[12]][sel][:, 0], atol=2e-5)


def test_cubic_v_reproduces_quadratics_in_the_viewer_axis():
    # Catmull-Rom reproduces quadratics: texels q(iv) = 1 + 0.3 iv - 0.02 iv^2 (any u, theta)
    # give q(s (nv - 1)) at a sample of warped viewer coordinate s, in every cell: in the end
    # cells "cubic-v-ex" puts the quadratic through the three edge nodes past the edge. The
    # read-only "cubic-v" (edge node repeated) misses there, and trilinear everywhere, by up
    # to 5e-3 (asserted, so the test can fail). Compared on the gamma channel (no base added).
    # 2e-5: float32 weights and texels (values ~ 2, cubic weights ~ f^3).
    grid = bhlut.Grid(16, 8, 8)
    iv = np.arange(grid.nv, dtype=np.float64)
    q = 1.0 + 0.3 * iv - 0.02 * iv ** 2
    data = np.zeros((*grid, 4), np.float32)
    data[..., 1] = q[:, None, None]
    table = bhlut.Table.of(grid, bhlut.MeshParams(v_k=2.0), {1: data})
    assert table.layer(1).interpolation is Interpolation.CUBIC_V_EX
    rng = np.random.default_rng(5)
    v = np.minimum(1 + np.exp(rng.uniform(np.log(mesh.V_LO - 1), np.log(999.0), 4000)), 1000.0)
    p, t = rng.uniform(2, 900, 4000), rng.uniform(0, np.pi, 4000)
    # (the coordinate of the float32 viewer distance the lookup sees: next to v = 1 rounding
    # v to float32 alone moves it by 1e-3 of a cell)
    c = np.asarray(mesh.warped(v.astype(np.float32).astype(np.float64), p, t,
                               table.mesh(1)[1])[0]) * (grid.nv - 1)
    exact = 1.0 + 0.3 * c - 0.02 * c ** 2
    gamma = np.asarray(table.sample(v, p, t, 1)[1])
    assert np.max(np.abs(gamma - exact)) < 2e-5
    ends = (c < 1) | (c > grid.nv - 2)
    assert ends.sum() > 200
    # "cubic-v": the same inside, off in the end cells
    table = bhlut.Table.of(grid, bhlut.MeshParams(v_k=2.0), {1: data}, encoding="flat1cv-rel2")
    clamped = np.asarray(table.sample(v, p, t, 1)[1])
    assert np.max(np.abs(clamped - exact)[~ends]) < 2e-5
    assert np.max(np.abs(clamped - exact)[ends]) > 4e-3
    f = c - np.floor(c)
    assert np.max(0.02 * f * (1 - f)) > 4e-3   # (what trilinear would miss)


def test_error_falls_with_resolution():
    # Interpolation error must fall as the mesh refines (not a hard-coded number).
    prm = bhlut.MeshParams(u_k=4.0, t_k=3.0)
    means = []
    for grid in (bhlut.Grid(8, 32, 32), bhlut.Grid(16, 64, 64)):
        tab = bhlut.build(grid, prm, orders=(1,), progress=False)
        means.append(accuracy.evaluate(tab, "paper", 20_000, 1, progress=False)["psi_mean_deg"])
    assert means[1] < 0.5 * means[0]


def test_two_host_devices_give_the_same_table(tmp_path):
    code = (
        "import jax, numpy as np, bhlut\n"
        "assert len(jax.devices()) == 2, jax.devices()\n"
        "t = bhlut.build(bhlut.Grid(8, 16, 32), orders=(1, 2), progress=False)\n"
        f"bhlut.save_table(t, {str(tmp_path / 'two.bhlut')!r})\n"
    )
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    one = bhlut.build(bhlut.Grid(8, 16, 32), orders=(1, 2), progress=False, devices=None)
    two = load_table(tmp_path / "two.bhlut")
    for o in (1, 2):
        np.testing.assert_array_equal(one.data[o], two.data[o])


def test_orders_with_their_own_meshes_round_trip(tmp_path, small_table):
    other = bhlut.build(bhlut.Grid(8, 16, 32), bhlut.MeshParams(u_k=10.0), (2,), progress=False)
    both = bhlut.Table.merge(bhlut.Table({1: small_table.layer(1)}, {1: small_table.data[1]}),
                             other)
    back = load_table(save_table(both, tmp_path / "two.bhlut"))
    assert back.mesh(1) == small_table.mesh(1)
    assert back.layers[2] == other.layers[2]
    np.testing.assert_array_equal(back.data[2], other.data[2])
    # each order is looked up on its own mesh
    v, p, t = np.array([5.0, 50.0]), np.array([7.0, 3.0]), np.array([1.0, 2.5])
    np.testing.assert_array_equal(np.asarray(back.sample(v, p, t, 2)[0]),
                                  np.asarray(other.sample(v, p, t, 2)[0]))


def test_file_round_trip_and_refusals(tmp_path, small_table):
    path = save_table(small_table, tmp_path / "t.bhlut")
    back = load_table(path)
    assert back.layers == small_table.layers
    for o in (1, 2):
        np.testing.assert_array_equal(back.data[o], small_table.data[o])
    raw = path.read_bytes()
    (tmp_path / "trunc.bhlut").write_bytes(raw[:-64])
    bad = bytearray(raw)
    bad[-100] ^= 0x40
    (tmp_path / "corrupt.bhlut").write_bytes(bytes(bad))
    (tmp_path / "foreign.bhlut").write_bytes(b"\x89PNG\r\n\x1a\n" + raw[8:])
    (tmp_path / "empty.bhlut").write_bytes(b"")
    for name, msg in [("trunc", "truncated"), ("corrupt", "checksum"), ("foreign", "magic"),
                      ("empty", "magic")]:
        with pytest.raises(TableFileError, match=msg):
            load_table(tmp_path / f"{name}.bhlut")


def test_truth_cache_is_checked(tmp_path, monkeypatch):
    monkeypatch.setenv("BHLUT_CACHE_DIR", str(tmp_path))
    a = accuracy.truth("log", 300, 1, seed=5, progress=False)
    files = sorted(tmp_path.iterdir())
    assert len(files) == 2
    npy = next(f for f in files if f.suffix == ".npy")
    arr = np.load(npy)
    arr[0, 0] += 1.0
    np.save(npy, arr)  # damaged: checksum no longer matches
    b = accuracy.truth("log", 300, 1, seed=5, progress=False)
    np.testing.assert_array_equal(a, b)




def test_export_and_inspect(tmp_path, capsys, monkeypatch):
    # the real entry point, in process (`cli.main`: the session's compiled solver is reused)
    monkeypatch.setenv("BHLUT_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "x.bhlut"
    rc, _, err = run_main(["export", "--memory", "64KB", "--orders", "1", "--errors", "2000",
                           "--quiet", "--out", out], capsys)
    assert rc == 0, err
    assert out.stat().st_size > 64 * 1024
    rc, stdout, err = run_main(["inspect", out], capsys)
    assert rc == 0, err
    head = json.loads(stdout)
    assert head["orders"] == [1] and head["errors"][0]["samples"] == 2000
    g = head["layers"][0]["grid"]
    assert head["layers"][0]["order"] == 1 and g["nv"] * g["nu"] * g["nt"] * 16 == 64 * 1024
    # the error map: a PNG, each panel's worst sample printed; a non-PNG name refused first
    rc, _, err = run_main(["inspect", out, "--error-map", tmp_path / "m.png", "--samples",
                           "2000"], capsys)
    assert rc == 0, err
    assert (tmp_path / "m.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert err.count("held-out max") == 4
    rc, _, err = run_main(["inspect", out, "--error-map", tmp_path / "m.txt"], capsys)
    assert rc == 2 and "--error-map" in err and not (tmp_path / "m.txt").exists()


@pytest.mark.parametrize("args,needle", [
    (("export", "--memory", "3MB", "--out", "never.bhlut"), "power of two"),
    (("export", "--memory", "lots", "--out", "never.bhlut"), "--memory"),
    (("export", "--orders", "3", "--out", "never.bhlut"), "--orders"),
    (("export", "--mesh", "missing.json", "--out", "never.bhlut"), "missing.json"),
    (("inspect", "missing.bhlut"), "missing.bhlut"),
])
def test_export_bad_input(tmp_path, args, needle, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("BHLUT_CACHE_DIR", str(tmp_path / "cache"))
    rc, _, err = run_main(args, capsys)
    assert rc == 2 and needle in err and "Traceback" not in err
    assert not (tmp_path / "never.bhlut").exists()


def test_viewer_boundary_is_the_limit_of_the_solver(small_table):
    # The u = 0 texels are not solved (the vertex is at the viewer); they hold the limit along
    # the A.1 circle. Compare with the solver a short way along each circle (u = 1e-6): psi and
    # gamma change by O(u) there, so 0.01 deg is generous and a wrong limit (e.g. theta_c for
    # pi - theta_c) fails by degrees.
    g, prm = small_table.mesh(1)
    iv = np.arange(g.nv)
    _, _, _, u, tc = (np.asarray(a) for a in mesh.node_coords(g, prm, iv))
    l01 = mesh.unwarp(iv / (g.nv - 1), prm.v_c, prm.v_k)
    L, T = np.meshgrid(np.asarray(l01), tc[0, 0, :] / np.pi, indexing="ij")
    v, p, t = (np.asarray(a) for a in mesh.from_unit(L, np.full_like(L, 1e-6), T))
    ref = solve_nodes(v.ravel(), p.ravel(), t.ravel(), 1, dtype="float64", steps=256)
    ref = [np.asarray(x).reshape(v.shape) for x in ref]
    got = small_table.values(1)[:, 0, :, :]
    assert np.all(u[:, 0, :] == 0.0)
    assert np.degrees(np.max(np.abs(got[..., 0] - np.asarray(ref[0])))) < 0.01
    assert np.degrees(np.max(np.abs(got[..., 1] - np.asarray(ref[1])))) < 0.01


def _write_version2(table, path):
    """A version-2 file written independently of bhlut.fileformat (the format as it was: the
    layers' choices by the encoding's name, the checksum over the payload alone)."""
    import hashlib
    import struct

    payload = b"".join(np.ascontiguousarray(table.data[o], "<f4").tobytes() for o in table.orders)
    layers = []
    for o in table.orders:
        lay = table.layer(o)
        layers.append({"order": o, "grid": dict(zip(("nv", "nu", "nt"), map(int, lay.grid))),
                       "mesh": {k: float(x) for k, x in lay.params._asdict().items()},
                       "mapping": lay.mapping.value, "base": lay.base.value,
                       "interpolation": lay.interpolation.value})
    head = {"format": "bhlut-table", "version": 2, "layers": layers,
            "constants": {"r_bh": 1.0 + 1e-5, "v_lo": 1.0 + 1e-4, "r_max": 1000.0},
            "orders": list(table.orders), "encoding": "bent1-rel2-cvx", "dtype": "<f4",
            "solver": {"steps": 64}, "errors": None, "created": "2026-01-01T00:00:00+00:00",
            "payload_bytes": len(payload), "sha256": hashlib.sha256(payload).hexdigest()}
    hb = json.dumps(head).encode()
    prefix = b"BHLUT\x00\r\n" + struct.pack("<IQ", 2, len(hb)) + hb
    prefix += b"\x00" * (-len(prefix) % 16)
    path.write_bytes(prefix + payload)
    return path


def test_version_2_files_still_read(tmp_path, small_table):
    back = load_table(_write_version2(small_table, tmp_path / "v2.bhlut"))
    assert back.layers == small_table.layers and back.encoding == "bent1-rel2-cvx"
    v, p, t = np.array([3.0, 40.0]), np.array([8.0, 2.0]), np.array([0.5, 3.0])
    for o in (1, 2):
        np.testing.assert_array_equal(back.data[o], small_table.data[o])
        np.testing.assert_array_equal(np.asarray(back.sample(v, p, t, o)[0]),
                                      np.asarray(small_table.sample(v, p, t, o)[0]))


def test_header_is_covered_by_the_checksum(tmp_path, small_table):
    # version 3: a changed header field (valid JSON, same length) is found, not trusted
    raw = bytearray(save_table(small_table, tmp_path / "t.bhlut").read_bytes())
    at = raw.index(b'"v_c": ') + len(b'"v_c": ')
    raw[at] = ord("7") if raw[at] != ord("7") else ord("6")
    (tmp_path / "edited.bhlut").write_bytes(bytes(raw))
    with pytest.raises(TableFileError, match="checksum"):
        load_table(tmp_path / "edited.bhlut")


def test_slab_puts_the_viewer_axis_where_the_scene_is(tmp_path):
    # One Table type for every shape: a slab over v in [5, 50] has its end nodes exactly at
    # the range's ends, round-trips through the file, and on the same memory interpolates a
    # viewer moving in that range better than the 3D table (8 viewer nodes over 5-50 instead
    # of over 1.0001-1000): asserted as a max-error ratio of at least 2 (measured ~10).
    grid = bhlut.Grid(8, 32, 32)
    prm = bhlut.MeshParams(u_k=30.0, t_k=30.0)
    slab = bhlut.build(grid, prm, (1,), viewer=(5.0, 50.0), progress=False)
    full = bhlut.build(grid, prm, (1,), progress=False)
    assert slab.shape == "slab" and full.shape == "3d"
    v_nodes = np.asarray(slab.layer(1).nodes([0, grid.nv - 1])[0])[:, 0, 0]
    assert v_nodes[0] == 5.0 and v_nodes[1] == pytest.approx(50.0, rel=1e-12)
    back = load_table(save_table(slab, tmp_path / "slab.bhlut"))
    assert back.layers == slab.layers
    rng = np.random.default_rng(11)
    v = rng.uniform(5.0, 50.0, 3000)
    p = np.exp(rng.uniform(np.log(1.5), np.log(100.0), 3000))
    t = rng.uniform(0.0, np.pi, 3000)
    ref = np.asarray(bhlut.solve(v, p, t, order=1, dtype="float64", steps=128).psi)
    err = [np.max(np.abs(np.asarray(tab.sample(v, p, t, 1)[0]) - ref)) for tab in (back, full)]
    assert err[0] * 2 < err[1], err


def test_layer_refuses_bad_layouts():
    g = bhlut.Grid(4, 8, 8)
    with pytest.raises(ValueError, match="'a2'"):
        bhlut.Layer(1, g, bhlut.MeshParams(), "a2", "bent", "linear")
    with pytest.raises(ValueError, match="nv = 1"):
        bhlut.Layer.of(1, g, viewer=(5.0, 5.0))
    with pytest.raises(ValueError, match="viewer range"):
        bhlut.Layer.of(1, g, viewer=(0.5, 5.0))
    with pytest.raises(ValueError, match="powers of two"):
        bhlut.Layer.of(1, bhlut.Grid(4, 12, 8))


def test_store_keys_by_content_and_rebuilds_damage(tmp_path):
    from bhlut import store

    layers = [bhlut.Layer.of(2, bhlut.Grid(4, 8, 16), bhlut.MeshParams(u_k=5.0))]
    a = store.table(layers, quiet=True, folder=tmp_path)
    path = store.table_path(layers, folder=tmp_path)
    assert path.is_file() and a.info["stored"] == str(path)
    stamp = path.stat().st_mtime_ns
    b = store.table(layers, quiet=True, folder=tmp_path)      # read, not rebuilt
    assert path.stat().st_mtime_ns == stamp
    np.testing.assert_array_equal(a.data[2], b.data[2])
    other = [bhlut.Layer.of(2, bhlut.Grid(4, 8, 16), bhlut.MeshParams(u_k=6.0))]
    assert store.table_path(other, folder=tmp_path) != path  # another mesh, another entry
    path.write_bytes(path.read_bytes()[:-100])                # damaged: rebuilt
    c = store.table(layers, quiet=True, folder=tmp_path)
    np.testing.assert_array_equal(c.data[2], a.data[2])
    assert load_table(path).layers == a.layers


def test_two_processes_build_the_one_process_table(tmp_path):
    """`bhlut export` run as two processes of JAX's multi-process runtime (loopback only, CPU
    collectives through gloo): each solves every other chunk of viewer slices, and of the
    held-out errors' ground truth and lookups (150,000 samples: 3 chunks), process 0 writes
    the file once, and its table and errors equal a one-process export's, node for node and
    bit for bit. The one-process export runs after, with a store of its own (so it computes
    the truth itself). All three share the suite's JAX cache (`conftest.py`): with one of
    their own the two processes compiled every solver variant again, about half the test."""
    import socket

    with socket.socket() as s:   # a free port on the loopback address
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]

    def export(out, store, **env):
        cmd = [sys.executable, "-m", "bhlut", "export", "--memory", "256KB", "--orders", "1",
               "--errors", "150000", "--quiet", "--out", str(tmp_path / out)]
        return subprocess.Popen(cmd, env={**os.environ, "BHLUT_CACHE_DIR": str(tmp_path / store),
                                          **env},
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    procs = [export("two.bhlut", "c2", BHLUT_COORDINATOR=f"127.0.0.1:{port}",
                    BHLUT_PROCESSES="2", BHLUT_PROCESS_ID=str(i)) for i in range(2)]
    results = [p.communicate(timeout=300) for p in procs]
    for p, (_, err) in zip(procs, results):
        assert p.returncode == 0, err[-2000:]
    assert "wrote" in results[0][0] and "wrote" not in results[1][0]
    single = export("one.bhlut", "c1")
    _, err = single.communicate(timeout=300)
    assert single.returncode == 0, err[-2000:]
    two, one = load_table(tmp_path / "two.bhlut"), load_table(tmp_path / "one.bhlut")
    assert two.info["processes"] == 2 and one.info["processes"] == 1
    assert two.layer(1).grid.nv >= 2   # at least one chunk each
    assert np.array_equal(two.data[1], one.data[1])
    assert two.info["errors"] == one.info["errors"]
    assert two.info["errors"][0]["samples"] == 150_000
    # the truth the two stored (once: the same file) is the one process's
    a, b = (sorted((tmp_path / c).glob("truth-*.npy")) for c in ("c2", "c1"))
    assert len(a) == len(b) == 1 and np.array_equal(np.load(a[0]), np.load(b[0]))
