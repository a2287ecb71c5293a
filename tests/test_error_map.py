"""The error map (`bhlut inspect --error-map`): it must find a planted error where it was
planted, and its maxima must be the real lookup's errors against the float64 solver."""

import numpy as np

from bhlut import solve
from bhlut.error_map import distances, error_map, vertex_range
from bhlut.mesh import warped
from bhlut.table import Table


def test_error_map_finds_a_planted_error_where_it_was_planted(small_table, tmp_path):
    # add 0.3 rad to the psi texels of a block of plane nodes (every viewer slice) of order 1:
    # the worst sample of each panel must then lie in a cell touching that block, and its error
    # must be the lookup's against the float64 solver, recomputed here (1e-9 deg: float64
    # rounding of the same two numbers)
    data = {o: np.array(a) for o, a in small_table.data.items()}
    iu, it = slice(20, 29), slice(28, 37)
    data[1][:, iu, it, 0] += 0.3
    table = Table(dict(small_table.layers), data, {})
    out = tmp_path / "map.png"
    rows = error_map(table, (1,), out, samples=6000, k=3)
    from PIL import Image

    with Image.open(out) as im:
        assert im.format == "PNG" and im.size[0] > 600 and im.size[1] > 200
    lay = table.layer(1)
    (row,) = rows
    assert [pn["v"] for pn in row["panels"]] == list(distances(lay.viewer, 3))
    for pn in row["panels"]:
        p, theta, err = pn["worst"][0]
        assert err == pn["psi_max_deg"] > 5.0          # the planted 17 deg, interpolated
        v = pn["v"]
        s = warped(v, p, theta, lay.params, lay.mapping, lay.viewer)
        cu, ct = (float(x) * (n - 1) for x, n in zip(s[1:], lay.grid[1:]))
        assert 19 <= cu <= 29 and 27 <= ct <= 37, (cu, ct)
        ref = float(np.asarray(solve(v, np.array([p]), np.array([theta]), 1,
                                     dtype="float64", steps=128).psi)[0])
        got = float(np.asarray(table.sample(np.array([v]), np.array([p]), np.array([theta]),
                                            1)[0])[0])
        assert abs(np.degrees(abs(got - ref)) - err) < 1e-9


def test_error_map_ranges():
    # a slice has its one radius; a 3D range four log-spaced ones; a scene table's recorded
    # domain bounds the vertex radii, else the whole table's
    assert list(distances((25.0, 25.0))) == [25.0]
    d = distances((1.0001, 1000.0))
    assert d[0] == 1.0001 and abs(d[-1] - 1000.0) < 1e-9 and np.all(np.diff(np.log(d - 1)) > 0)

    class T:
        info = {"domain": {"viewer": [2, 30], "vertex": [1.05, 30], "orders": [1]}}

    assert vertex_range(T) == (1.05, 30.0)
    T.info = {}
    assert vertex_range(T) == (1.001, 1000.0)
