"""Table build, lookup, devices, file format and export."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import bhlut
from bhlut import errors, mesh
from bhlut.bvp import solve_nodes
from bhlut.fileformat import TableFileError, load_table, save_table


def test_nodes_hold_the_solver_values(small_table):
    # At texel centres the lookup returns the node itself: compare with a fresh float64 solve.
    for order in (1, 2):
        # (each order's nodes on its own mapping: A.1 for order 1, "rel" for order 2)
        g, prm = small_table.mesh(order)
        v, p, t, u, _ = (np.asarray(a) for a in mesh.node_coords(g, prm, [3, 11],
                                                                 small_table.mapping(order)))
        sel = (np.asarray(p) < 999) & (u > 0)
        ref = bhlut.solve(v[sel], p[sel], t[sel], order, dtype="float64", steps=256)
        got = small_table.values(order)[[3, 11]][sel]
        # 1e-4 deg: the float32 64-step solver's accuracy (benchmarks/results/bvp.md)
        assert np.degrees(np.max(np.abs(got[:, 0] - np.asarray(ref.psi)))) < 1e-4
        assert np.degrees(np.max(np.abs(got[:, 1] - np.asarray(ref.gamma)))) < 1e-4
        np.testing.assert_allclose(got[:, 2], np.asarray(ref.d), rtol=1e-4)
        np.testing.assert_allclose(got[:, 3], np.asarray(ref.e), rtol=1e-6)


def test_sample_at_node_returns_node(small_table):
    g, prm = small_table.grid, small_table.params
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
    table = bhlut.Table(grid=grid, params=bhlut.MeshParams(v_k=2.0), data={1: data})
    assert table.interpolation(1) == "cubic-v-ex"
    rng = np.random.default_rng(5)
    v = np.minimum(1 + np.exp(rng.uniform(np.log(mesh.V_LO - 1), np.log(999.0), 4000)), 1000.0)
    p, t = rng.uniform(2, 900, 4000), rng.uniform(0, np.pi, 4000)
    # (the coordinate of the float32 viewer distance the lookup sees: next to v = 1 rounding
    # v to float32 alone moves it by 1e-3 of a cell)
    c = np.asarray(mesh.warped(v.astype(np.float32).astype(np.float64), p, t,
                               table.params)[0]) * (grid.nv - 1)
    exact = 1.0 + 0.3 * c - 0.02 * c ** 2
    gamma = np.asarray(table.sample(v, p, t, 1)[1])
    assert np.max(np.abs(gamma - exact)) < 2e-5
    ends = (c < 1) | (c > grid.nv - 2)
    assert ends.sum() > 200
    table.encoding = "flat1cv-rel2"   # "cubic-v": the same inside, off in the end cells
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
        means.append(errors.evaluate(tab, "paper", 20_000, 1, progress=False)["psi_mean_deg"])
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
    both = bhlut.Table.merge(bhlut.Table(small_table.grid, small_table.params,
                                         {1: small_table.data[1]}), other)
    back = load_table(save_table(both, tmp_path / "two.bhlut"))
    assert back.mesh(1) == (small_table.grid, small_table.params)
    assert back.mesh(2) == (other.grid, other.params)
    np.testing.assert_array_equal(back.data[2], other.data[2])
    # each order is looked up on its own mesh
    v, p, t = np.array([5.0, 50.0]), np.array([7.0, 3.0]), np.array([1.0, 2.5])
    np.testing.assert_array_equal(np.asarray(back.sample(v, p, t, 2)[0]),
                                  np.asarray(other.sample(v, p, t, 2)[0]))


def test_file_round_trip_and_refusals(tmp_path, small_table):
    path = save_table(small_table, tmp_path / "t.bhlut")
    back = load_table(path)
    assert back.grid == small_table.grid and back.params == small_table.params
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
    assert b"pickle" not in raw[:4096]


def test_truth_cache_is_checked(tmp_path, monkeypatch):
    monkeypatch.setenv("BHLUT_CACHE_DIR", str(tmp_path))
    a = errors.truth("log", 300, 1, seed=5, progress=False)
    files = sorted(tmp_path.iterdir())
    assert len(files) == 2
    npy = next(f for f in files if f.suffix == ".npy")
    arr = np.load(npy)
    arr[0, 0] += 1.0
    np.save(npy, arr)  # damaged: checksum no longer matches
    b = errors.truth("log", 300, 1, seed=5, progress=False)
    np.testing.assert_array_equal(a, b)


def run_cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "bhlut", *args], capture_output=True, text=True,
                          timeout=600, env=env)


def test_export_and_inspect(tmp_path):
    env = {**os.environ, "BHLUT_CACHE_DIR": str(tmp_path / "cache")}
    out = tmp_path / "x.bhlut"
    r = run_cli("export", "--memory", "64KB", "--orders", "1", "--errors", "2000", "--quiet",
                "--out", str(out), env=env)
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 64 * 1024
    r = run_cli("inspect", str(out), env=env)
    assert r.returncode == 0, r.stderr
    head = json.loads(r.stdout)
    assert head["orders"] == [1] and head["errors"][0]["samples"] == 2000
    g = head["layers"][0]["grid"]
    assert head["layers"][0]["order"] == 1 and g["nv"] * g["nu"] * g["nt"] * 16 == 64 * 1024


@pytest.mark.parametrize("args,needle", [
    (("export", "--memory", "3MB", "--out", "never.bhlut"), "power of two"),
    (("export", "--memory", "lots", "--out", "never.bhlut"), "--memory"),
    (("export", "--orders", "3", "--out", "never.bhlut"), "--orders"),
    (("export", "--mesh", "missing.json", "--out", "never.bhlut"), "missing.json"),
    (("inspect", "missing.bhlut"), "missing.bhlut"),
])
def test_export_bad_input(tmp_path, args, needle):
    r = subprocess.run([sys.executable, "-m", "bhlut", *args], capture_output=True, text=True,
                       timeout=300, cwd=tmp_path)
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "never.bhlut").exists()


def test_viewer_boundary_is_the_limit_of_the_solver(small_table):
    # The u = 0 texels are not solved (the vertex is at the viewer); they hold the limit along
    # the A.1 circle. Compare with the solver a short way along each circle (u = 1e-6): psi and
    # gamma change by O(u) there, so 0.01 deg is generous and a wrong limit (e.g. theta_c for
    # pi - theta_c) fails by degrees.
    g, prm = small_table.grid, small_table.params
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
