"""Mesh optimisation: gradients, the optimiser, mesh files."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bhlut
from helpers import run_main
from bhlut import accuracy, geodesic, mesh
from bhlut.bvp import solve_nodes
from bhlut.meshfile import (START, START2, load_mesh, mesh_doc, save_mesh,
                            start_mesh)
from bhlut.mesh_opt import objective as ob
from bhlut.mesh_opt.optimize import optimize

GRID = bhlut.Grid(8, 32, 64)


def _catmull_rom_weights(f):
    """(n, 4) weights of P0..P3 in the textbook form 0.5 (2 P1 + (-P0 + P2) f + (2 P0 - 5 P1 +
    4 P2 - P3) f^2 + (-P0 + 3 P1 - 3 P2 + P3) f^3)."""
    f = f[:, None]
    coef = np.array([[0, 2, 0, 0], [-1, 0, 1, 0], [2, -5, 4, -1], [-1, 3, -3, 1]]) * 0.5
    return sum(coef[k][None] * f ** k for k in range(4))


def real_interpolation(params, cell, v, p, theta, order):
    """The table's interpolation of psi (both orders: Catmull-Rom along the viewer axis with
    quadratically extrapolated end nodes, bilinear in the plane) with every node it reads
    solved afresh (float64, 64 steps) at `params`: the quantity the surrogate differentiates,
    computed without it. Order 1 on the A.1 mapping, stored minus the bent flat-space psi;
    order 2 on the "rel" mapping, minus the shadow radius."""
    mapping = bhlut.Mapping.A1 if order == 1 else bhlut.Mapping.REL
    offsets = np.array([[dv, du, dt] for dv in (-1, 0, 1, 2) for du in (0, 1) for dt in (0, 1)])
    ijk = cell[:, None, :] + offsets[None]
    ijk[..., 0] = np.clip(ijk[..., 0], 0, GRID.nv - 1)
    cv, cp, ct, cu, ctc = (np.asarray(a) for a in
                           mesh.node_position_compiled(ijk[..., 0], ijk[..., 1], ijk[..., 2],
                                                       GRID, params, mapping))
    psi = np.asarray(solve_nodes(cv.ravel(), cp.ravel(), ct.ravel(), order, steps=64,
                                 dtype="float64").psi).reshape(cv.shape)
    if order == 1:  # the table's encoding: psi minus the bent flat-space psi
        psi = np.where(cu == 0, np.asarray(geodesic.viewer_limit(cv, ctc)), psi)
        flat = np.where(cu == 0, np.pi - ctc, np.asarray(geodesic.flat_psi(cv, cp, ct)))
        psi = psi - np.asarray(geodesic.bent_psi(cv, flat))
    else:
        psi = psi - np.asarray(geodesic.shadow_psi(cv))
    # end cells: the viewer node past the edge is the quadratic through the three inside,
    # evaluated by Lagrange's formula at node -1 (or nv) from nodes 0, 1, 2 (nv-1, nv-2, nv-3)
    psi = psi.reshape(len(v), 4, 4)
    lagrange = np.array([np.prod([(-1 - b) / (a - b) for b in range(3) if b != a])
                         for a in range(3)])
    low, high = cell[:, 0] == 0, cell[:, 0] == GRID.nv - 2
    psi[low, 0] = np.einsum("k,nkj->nj", lagrange, psi[low, 1:4])
    psi[high, 3] = np.einsum("k,nkj->nj", lagrange, psi[high, 2::-1])
    psi = psi.reshape(len(v), 16)
    unit = mesh.to_unit(v, p, theta, params, mapping)
    w = np.ones(psi.shape)
    for a, (x, ax, n) in enumerate(zip(unit, mesh.AXES, GRID)):
        c, k, pw, c2, k2 = mesh.axis_params(params, ax)
        f = np.clip((1 - pw) * np.asarray(mesh.warp(x, c, k))
                    + pw * np.asarray(mesh.warp(x, c2, k2)),
                    0, 1) * (n - 1) - cell[:, a]
        if a == 0:
            w *= _catmull_rom_weights(f)[:, offsets[:, 0] + 1]
        else:
            w *= np.where(offsets[None, :, a] == 1, f[:, None], 1 - f[:, None])
    out = (w * psi).sum(-1)
    return out + np.asarray(geodesic.bent_psi(v, geodesic.flat_psi(v, p, theta)) if order == 1
                            else geodesic.shadow_psi(v))


@pytest.mark.parametrize("order", [1, 2])
def test_gradients_agree_with_finite_differences(order):
    start = start_mesh(order)
    table = bhlut.build(GRID, start, (order,), progress=False)
    v, p, theta = (x[:40] for x in accuracy.samples("paper", 1000, seed=7))
    lay = table.layer(order)
    cell = ob.cells(start, GRID, v, p, theta, lay.mapping)
    psi0 = ob.corner_values(table, order, cell)
    free = ob.free_params(order)   # order 1: with the u axis's second peak (weight, strength)
    z0 = ob.to_vector(start, free)

    def f(z):
        return ob.interpolated_psi(ob.from_vector(z, start, free), jnp.asarray(GRID, jnp.float64),
                                   cell, psi0, v, p, theta, order,
                                   (lay.mapping, lay.base, lay.interpolation, lay.viewer))

    # at the table's own mesh the surrogate is the lookup (float32 table values: 1e-5 rad)
    np.testing.assert_allclose(np.asarray(f(z0)), np.asarray(table.sample(v, p, theta, order)[0]),
                               atol=1e-5)
    jac = np.asarray(jax.jacfwd(f)(z0))
    h = 1e-4
    for a in range(len(z0)):
        zp, zm = np.array(z0), np.array(z0)
        zp[a] += h
        zm[a] -= h
        fd = (real_interpolation(ob.from_vector(zp, start, free), cell, v, p, theta, order)
              - real_interpolation(ob.from_vector(zm, start, free), cell, v, p, theta, order)
              ) / (2 * h)
        # central differences of re-solved nodes: truncation O(h^2) and Newton-termination noise
        # ~1e-12 / h;
        # 1e-4 of the largest derivative separates agreement from any missing term
        scale = max(np.abs(jac[:, a]).max(), 1e-3)
        np.testing.assert_allclose(jac[:, a], fd, atol=1e-4 * scale, err_msg=f"parameter {a}")


def test_optimizer_lowers_the_objective_and_the_mesh_reloads(tmp_path):
    grid = bhlut.Grid(8, 32, 32)
    n = 20_000
    ref = accuracy.truth("paper", n, 1, progress=False)[:, 0]
    v, p, theta = accuracy.samples("paper", n)
    res = optimize(grid, 1, (v, p, theta, ref), START, outer=4)
    first = res.history[0]["psi_max_deg"]
    assert res.max_deg < first, res.history
    # the reported objective is the real table's max error at the best mesh
    err = ob.lookup_errors(res.table, 1, v, p, theta, ref)
    assert err.max() == pytest.approx(res.max_deg, rel=1e-12)
    # saved and reloaded, the mesh gives the same table
    path = save_mesh(tmp_path / "mesh.json", res.to_json())
    params, g2, order = load_mesh(path)
    assert (g2, order) == (grid, 1) and params == res.params
    again = bhlut.build(g2, params, (1,), progress=False)
    np.testing.assert_array_equal(again.data[1], res.table.data[1])


def test_mesh_file_refusals(tmp_path):
    bad = tmp_path / "bad.json"
    for text, needle in [("{", "not JSON"), ('{"mesh": {"v_c": 1}}', "not a bhlut mesh"),
                         (json.dumps(mesh_doc(bhlut.Grid(8, 12, 16), START)), "powers of two"),
                         (json.dumps(mesh_doc(None, START._replace(u_w=1.0))), "weights"),
                         (json.dumps({**mesh_doc(None, START2, 2), "order": 1}), "mapping")]:
        bad.write_text(text)
        with pytest.raises(ValueError, match=needle):
            load_mesh(bad)
    # a mesh of the first format (no second-peak fields) reads with the second peaks off
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"mesh": {k: 0.5 for k in mesh.REQUIRED}}))
    params, _, _ = load_mesh(old)
    assert (params.v_w, params.u_w, params.t_w) == (0.0, 0.0, 0.0)


def test_resolve_mesh_honours_file_split_and_memory(tmp_path):
    from bhlut.meshfile import resolve_mesh

    grid, params, _ = resolve_mesh(64 * 1024, 1)  # no shipped mesh that small: default split
    assert grid.bytes == 64 * 1024
    path = save_mesh(tmp_path / "m.json", mesh_doc(bhlut.Grid(8, 32, 16), START2, 2))
    g2, p2, source = resolve_mesh(64 * 1024, 2, mesh_file=path)
    assert (g2, p2, source) == (bhlut.Grid(8, 32, 16), START2, str(path))
    g3, p3, _ = resolve_mesh(64 * 1024, 2, mesh_file=path, split="4x64x16")
    assert (g3, p3) == (bhlut.Grid(4, 64, 16), START2)
    assert resolve_mesh(128 * 1024, 2, mesh_file=path)[0].bytes == 128 * 1024  # file grid too small
    assert resolve_mesh(64 * 1024, 1, mesh_file=path, other_order="default")[1] != START2
    with pytest.raises(ValueError, match="order 2, not 1"):
        resolve_mesh(64 * 1024, 1, mesh_file=path)
    with pytest.raises(ValueError, match="holds"):
        resolve_mesh(64 * 1024, 2, split="8x8x8")




def test_optimize_cli_feeds_export(tmp_path, capsys):
    # the real entry point, in process (`cli.main`: the session's compiled surrogate is reused)
    out = tmp_path / "mesh.json"
    rc, _, err = run_main(["optimize", "--memory", "64KB", "--order", "1", "--samples", "5000",
                           "--iterations", "2", "--out", out], capsys)
    assert rc == 0, err[-3000:]
    assert out.exists() and out.with_suffix(".png").exists()
    doc = json.loads(out.read_text())
    assert doc["order"] == 1 and len(doc["history"]) >= 1
    tab = tmp_path / "t.bhlut"
    rc, _, err = run_main(["export", "--memory", "64KB", "--orders", "1", "--mesh", out,
                           "--errors", "0", "--quiet", "--out", tab], capsys)
    assert rc == 0, err[-3000:]
    t = bhlut.load_table(tab)
    assert t.mesh(1)[1]._asdict() == pytest.approx(doc["mesh"])


@pytest.mark.parametrize("args,needle", [
    (("optimize", "--memory", "3MB", "--out", "never.json"), "power of two"),
    (("optimize", "--samples", "10", "--out", "never.json"), "--samples"),
    (("optimize", "--split", "8x8", "--out", "never.json"), "--split"),
    (("optimize", "--memory", "64KB", "--split", "8x8x8", "--out", "never.json"), "holds"),
    (("optimize", "--out", "never.txt"), ".json"),
    (("error-table", "--sizes", "3", "--out", "never"), "--sizes"),
])
def test_optimize_bad_input(tmp_path, args, needle, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("BHLUT_CACHE_DIR", str(tmp_path.parent / (tmp_path.name + "-cache")))
    rc, _, err = run_main(args, capsys)
    assert rc == 2 and needle in err and "Traceback" not in err, err
    assert not any(tmp_path.iterdir())
