"""The Kerr table: where one observer sees every point round a spinning hole, per ray order.

For a ZAMO at (r_o, theta_o) round a hole of spin chi (`bhlut.kerr`), a point is placed by its
radius p (Boyer-Lindquist r, with the point's position X = p (sin theta cos dphi, sin theta
sin dphi, cos theta) in the hole's frame, +z the spin axis, the observer at dphi = 0), its
angle theta_s from the observer's direction o seen from the hole, and the azimuth beta of the
plane through the hole, the observer and the point about o (from e_theta towards e_phi of the
observer's frame). Without spin every ray lies in that plane, so the table is a stack of the
Schwarzschild table's plane over beta: axes (beta, plane 1, plane 2), the plane on the mesh
mappings of `bhlut.mesh` at the fixed viewer radius r_o with the inner radius r_in in place of
the horizon's:

- order 1 on Appendix A.1 ((u, theta_c): the observer's own point blown up into the edge
  u = 0, where the direction is the limit along the A.1 circle);
- order 2 on "rel" (y = (p - r_in) / (p - r_in + r_o), rescaled so that y = 1 is r_out, and
  theta_s / pi).

Each axis has its density warp (`mesh.MeshParams`: the "v" fields warp beta, "u" and "t"
the plane's). Points past r_out are looked up at r_out (A.1 nodes are solved out to
`FAR_FACTOR` r_out, "rel" nodes to r_out).

A node's RGBA texel: the screen direction's tangent-plane coordinates (`kerr_bvp`) turned by
the plane's azimuth beta' (beta for order 1, beta + pi for order 2, where Schwarzschild's
images lie), (a, b) = psi (cos(xi - beta'), sin(xi - beta')), stored as (a minus the
Schwarzschild base psi of the layer (`encoding.Base`), b); the coordinate travel time; and the
photon's axial angular momentum L (E = 1), from which g follows in closed form for emitters
that move round the axis (ZAMOs, static emitters, circular orbits: g = 1 / (u^t (1 - Omega L))).
Without spin (a, b) = (psi minus the base, 0), the Schwarzschild texel. Interpolation is
trilinear from texelFetch values with float32 weights, the texel-centre convention of
`bhlut.mesh` (`KerrTable.sample`, float32, in JAX; the renderer does not read Kerr tables,
and they are not written to files).

Building (`build_kerr`): every node starts from Schwarzschild's ray of the same position and
takes Newton's method at the full spin; a node left unconverged starts from a converged
neighbour's solution (rounds of a flood fill; the result kept where its image lies within
`NEIGHBOUR_DEG` of the neighbour's), then from the continuation in spin (`kerr_bvp.PASSES`);
a node none of these converge is filled from its converged neighbours and counted
(`info["order1"]["filled"]`).
"""

from __future__ import annotations

import dataclasses
import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

from . import kerr, kerr_bvp, mesh
from .encoding import Base, Mapping
from .mesh import Grid, MeshParams
from .parsing import is_power_of_two

FLOOD_ROUNDS = 8          # rounds of starts from converged neighbours
NEWTON_STEPS = 8          # Newton iterations at the full spin
NEIGHBOUR_DEG = 2.0       # a node started from a neighbour stays this close to its image
CHUNK = 1 << 15           # nodes solved at once
R_GAP = 0.05              # the default inner radius: this far above the horizon
R_OUT = 30.0              # the default outer radius
FAR_FACTOR = 4.0          # A.1 nodes past this many r_out are solved there (the lookup clamps
                          # points to r_out, so the cells round r_out hold true nodes)

LAYOUT = {1: (Mapping.A1, Base.BENT), 2: (Mapping.REL, Base.SHADOW)}


@dataclasses.dataclass(frozen=True)
class KerrLayer:
    """One ray order's texture: `order`, `grid` (nb, nu, nt: beta, plane 1, plane 2; powers of
    two), `params` (the "v" fields warp beta) and the `mapping` and `base` of the order
    (`LAYOUT`)."""

    order: int
    grid: Grid
    params: MeshParams = MeshParams()

    def __post_init__(self):
        if self.order not in LAYOUT:
            raise ValueError(f"a layer's order must be 1 or 2, got {self.order!r}")
        grid = Grid(*(int(n) for n in self.grid))
        if any(not is_power_of_two(n) or n < 2 for n in grid):
            raise ValueError(f"grid sizes must be powers of two >= 2, got {tuple(grid)}")
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "params",
                           mesh.check_params(MeshParams(*(float(x) for x in self.params))))

    @property
    def mapping(self) -> Mapping:
        return LAYOUT[self.order][0]

    @property
    def base(self) -> Base:
        return LAYOUT[self.order][1]


@dataclasses.dataclass(frozen=True)
class Observer:
    """The table's hole and observer: spin `chi`, the ZAMO's radius `r_o` and polar angle
    `theta_o` (radians), and the points' radii from `r_in` to `r_out`."""

    chi: float
    r_o: float
    theta_o: float
    r_in: float
    r_out: float

    @classmethod
    def of(cls, chi, r_o, theta_o, r_in=None, r_out=R_OUT) -> "Observer":
        """The observer of these values (r_in defaults to `R_GAP` above the horizon);
        ValueError naming a value outside the domain."""
        chi, r_o, theta_o, r_out = (float(x) for x in (chi, r_o, theta_o, r_out))
        kerr_bvp.validate(chi, r_o, theta_o, 2.0 * r_o, 1.0, 0.0)
        r_in = float(kerr.horizon(chi)) + R_GAP if r_in is None else float(r_in)
        if not (float(kerr.horizon(chi)) < r_in < r_o):
            raise ValueError(f"r_in={r_in!r} must lie between the horizon "
                             f"{float(kerr.horizon(chi)):.6g} and the observer r_o={r_o!r}")
        if not (r_out > r_in and np.isfinite(r_out)):
            raise ValueError(f"r_out={r_out!r} must be finite and above r_in={r_in!r}")
        return cls(chi, r_o, theta_o, r_in, r_out)


def frame(theta_o):
    """The observer's direction o and its frame's e_theta, e_phi in the hole's frame."""
    s, c = jnp.sin(theta_o), jnp.cos(theta_o)
    zero = jnp.zeros_like(s)
    return (jnp.stack([s, zero, c]), jnp.stack([c, zero, -s]),
            jnp.stack([zero, zero + 1.0, zero]))


def plane_coords(x, theta_o):
    """(p, theta_s, beta) of points X (..., 3) in the hole's frame (module doc)."""
    o, e_th, e_ph = frame(theta_o)
    p = jnp.sqrt(jnp.sum(x * x, -1))
    ps = jnp.where(p > 0, p, 1.0)
    along = x @ o
    a, b = x @ e_th, x @ e_ph
    theta_s = jnp.arctan2(jnp.sqrt(a * a + b * b), along)
    return p, theta_s, jnp.arctan2(b, a) + 0.0 * ps


def _y_out(obs: Observer) -> float:
    d = obs.r_out - obs.r_in   # (mesh.plane_y, in Python floats: a constant under jit)
    return d / (d + obs.r_o)


def _unit(layer: KerrLayer, obs: Observer, p, theta_s, beta):
    """Unwarped unit coordinates (beta, plane 1, plane 2) in [0, 1] of plane coordinates."""
    b01 = jnp.clip((beta + jnp.pi) / (2.0 * jnp.pi), 0.0, 1.0)
    p = jnp.minimum(p, obs.r_out)
    if layer.mapping is Mapping.REL:
        y = mesh.plane_y(p, obs.r_o, obs.r_in) / _y_out(obs)
        return b01, jnp.clip(y, 0.0, 1.0), jnp.clip(theta_s / jnp.pi, 0.0, 1.0)
    u = mesh.plane_u(p, theta_s, obs.r_o, obs.r_in)
    return b01, u, jnp.clip(mesh.plane_theta_c(p, theta_s, obs.r_o) / jnp.pi, 0.0, 1.0)


def texcoord(layer: KerrLayer, obs: Observer, p, theta_s, beta):
    """Texture coordinates (beta, plane 1, plane 2), texel-centred (`bhlut.mesh`)."""
    units = _unit(layer, obs, p, theta_s, beta)
    return tuple((0.5 + jnp.clip(mesh.warp2(x, *mesh.axis_params(layer.params, ax)), 0.0, 1.0)
                  * (n - 1)) / n for x, ax, n in zip(units, mesh.AXES, layer.grid))


def node_positions(layer: KerrLayer, obs: Observer):
    """Per node (float64 (nb, nu, nt) arrays): p, theta_s, beta, and the plane's first unit
    coordinate (A.1 u; 0 is the observer's own point)."""
    g = layer.grid
    b01 = np.asarray(mesh.axis_unit(np.arange(g.nv), g.nv, layer.params, "v"))
    u = np.asarray(mesh.axis_unit(np.arange(g.nu), g.nu, layer.params, "u"))
    t = np.asarray(mesh.axis_unit(np.arange(g.nt), g.nt, layer.params, "t"))
    uu, tt = np.meshgrid(u, t, indexing="ij")
    if layer.mapping is Mapping.REL:
        _, p, th = mesh.from_unit(0.0, jnp.asarray(uu * _y_out(obs)), jnp.asarray(tt),
                                  rbh=obs.r_in, far=obs.r_out, mapping=Mapping.REL,
                                  viewer=(obs.r_o, obs.r_o))
    else:
        _, p, th = mesh._from_unit_a1(jnp.float64(obs.r_o), jnp.asarray(uu), jnp.asarray(tt),
                                      obs.r_in, FAR_FACTOR * obs.r_out)
    p, th = (np.broadcast_to(np.asarray(a, np.float64), uu.shape) for a in (p, th))
    beta = np.pi * (2.0 * b01 - 1.0)
    shape = tuple(g)
    return (np.broadcast_to(p, shape), np.broadcast_to(th, shape),
            np.broadcast_to(beta[:, None, None], shape), np.broadcast_to(uu, shape))


def bl_position(obs: Observer, p, theta_s, beta):
    """Boyer-Lindquist (r, theta, dphi) of plane coordinates (numpy)."""
    o, e_th, e_ph = (np.asarray(a) for a in frame(np.float64(obs.theta_o)))
    side = np.cos(beta)[..., None] * e_th + np.sin(beta)[..., None] * e_ph
    unit = np.cos(theta_s)[..., None] * o + np.sin(theta_s)[..., None] * side
    return (np.asarray(p), np.arccos(np.clip(unit[..., 2], -1.0, 1.0)),
            np.arctan2(unit[..., 1], unit[..., 0]))


def _turn(order: int, beta):
    return beta if order == 1 else beta + np.pi


def viewer_edge(obs: Observer, theta_c, beta):
    """The screen direction (..., 3) of a point arriving at the observer along the A.1
    circle that leaves it at angle theta_c from e_r in the plane of azimuth beta: space is
    locally flat there, the ZAMO's frame scales the coordinate differentials (dr, r dtheta,
    r sin(theta) dphi) by sqrt(Sigma / Delta) / 1, sqrt(Sigma) / r, sqrt(A / Sigma) / r."""
    g = kerr.metric(kerr.spin_length(obs.chi), obs.r_o, obs.theta_o)
    n = np.stack([np.sqrt(g.sigma / g.delta) * np.cos(theta_c),
                  np.sqrt(g.sigma) / obs.r_o * np.sin(theta_c) * np.cos(beta),
                  np.sqrt(g.big_a / g.sigma) / obs.r_o * np.sin(theta_c) * np.sin(beta)], -1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _turned(order, beta, x, y):
    """(a, b): tangent-plane coordinates (x, y) turned by the order's plane azimuth."""
    t = _turn(order, beta)
    c, s = np.cos(t), np.sin(t)
    return x * c + y * s, -x * s + y * c


def _unturned(order, beta, a, b):
    t = _turn(order, beta)
    c, s = np.cos(t), np.sin(t)
    return a * c - b * s, a * s + b * c


@dataclasses.dataclass
class KerrTable:
    """A Kerr table: its `observer`, per order a `KerrLayer` and float32 texels
    (nb, nu, nt, 4): (a minus the base, b, time, L) (module doc)."""

    observer: Observer
    layers: dict
    data: dict
    info: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if set(self.layers) != set(self.data) or not self.layers:
            raise ValueError("a Kerr table needs texels for each layer")
        for o, lay in self.layers.items():
            if tuple(np.shape(self.data[o])) != (*lay.grid, 4):
                raise ValueError(f"order {o}: texels of shape {np.shape(self.data[o])}, the "
                                 f"layer's grid is {tuple(lay.grid)}")

    @property
    def orders(self) -> tuple:
        return tuple(sorted(self.data))

    def layer(self, order: int) -> KerrLayer:
        if order not in self.layers:
            raise ValueError(f"this table has no order {order} (it has {self.orders})")
        return self.layers[order]

    def sample(self, x, order: int):
        """The float32 lookup of points X (..., 3) in the hole's frame (the observer at
        dphi = 0): (direction (..., 3) in the ZAMO's (e_r, e_theta, e_phi), time, L)."""
        lay = self.layer(order)
        return _sample(jnp.asarray(self.data[order]), jnp.asarray(x, jnp.float32), lay,
                       self.observer)


@functools.partial(jax.jit, static_argnums=(2, 3))
def _sample(tex, x, layer: KerrLayer, obs: Observer):
    from .table import _interpolate

    f32 = jnp.float32
    p, theta_s, beta = plane_coords(x, f32(obs.theta_o))
    tb, tu, tt = texcoord(layer, obs, p, theta_s, beta)
    out = _interpolate(tex, tt, tu, tb)
    base = layer.base.psi(f32(obs.r_o), jnp.minimum(p, f32(obs.r_out)), theta_s)
    a, b = out[..., 0] + base, out[..., 1]
    turn = beta if layer.order == 1 else beta + f32(np.pi)
    c, s = jnp.cos(turn), jnp.sin(turn)
    direction = kerr_bvp.screen_direction(a * c - b * s, a * s + b * c)
    return direction, out[..., 2], out[..., 3]


def position(obs: Observer, r, theta, dphi):
    """Points X (..., 3) in the hole's frame of Boyer-Lindquist (r, theta, dphi)."""
    r, theta, dphi = np.broadcast_arrays(*(np.asarray(a, np.float64) for a in (r, theta, dphi)))
    return r[..., None] * np.stack([np.sin(theta) * np.cos(dphi), np.sin(theta) * np.sin(dphi),
                                    np.cos(theta)], -1)


def default_layers(memory_bytes: int = 16 << 20, orders=(1, 2)) -> list:
    """Layers of a per-order memory (`mesh.split_for_memory`, the beta axis first) with the
    plane warps of the shipped Schwarzschild meshes of that order."""
    from .meshfile import default_mesh

    grid = mesh.split_for_memory(memory_bytes)
    out = []
    for o in orders:
        params = default_mesh(memory_bytes, o)[1]
        out.append(KerrLayer(o, grid, params._replace(v_c=0.5, v_k=0.0, v_w=0.0)))
    return out


def build_kerr(obs: Observer, layers, *, steps: int = 96, dtype: str = "float32",
               progress: bool = True) -> KerrTable:
    """Solve every node of each `KerrLayer` for the observer (module doc).

    **Returns:** a `KerrTable` (`info`: build_seconds, steps, dtype, per order the nodes
    `filled` from neighbours because no start converged, and those solved by each stage)."""
    from tqdm import tqdm

    t0 = time.perf_counter()
    data, info = {}, {"steps": steps, "dtype": dtype}
    bar = tqdm(total=sum(lay.grid.nodes for lay in layers), unit="node", unit_scale=True,
               disable=not progress, desc="kerr table")
    for lay in layers:
        data[lay.order], info[f"order{lay.order}"] = _build_layer(obs, lay, steps, dtype, bar)
    bar.close()
    info["build_seconds"] = time.perf_counter() - t0
    return KerrTable(obs, {lay.order: lay for lay in layers}, data, info)


def _screen_angle(va, vb):
    """The angle between the screen directions of (a, b, ...) values at one plane azimuth."""
    da = kerr_bvp.screen_direction(va[..., 0], va[..., 1])
    db = kerr_bvp.screen_direction(vb[..., 0], vb[..., 1])
    return np.arccos(np.clip(np.sum(np.asarray(da) * np.asarray(db), -1), -1.0, 1.0))


def _solve(obs, order, p, theta_s, beta, steps, dtype, start=None, passes=kerr_bvp.PASSES):
    """Solve nodes (flat arrays) in chunks: (a, b, time, L, log span) (n, 5), converged."""
    r, th, dp = bl_position(obs, p, theta_s, beta)
    out = np.full((len(p), 5), np.nan)
    ok = np.zeros(len(p), bool)
    for i in range(0, len(p), CHUNK):
        sl = slice(i, i + CHUNK)
        z0 = (kerr_bvp.start(obs.r_o, obs.theta_o, r[sl], th[sl], dp[sl], order, np.float64,
                             beta=beta[sl]) if start is None else start[sl])
        sol = kerr_bvp.solve_kerr(obs.chi, obs.r_o, obs.theta_o, r[sl], th[sl], dp[sl], order,
                                  steps=steps, dtype=dtype, throw=False, z0=z0, passes=passes)
        psi, xi = np.asarray(sol.psi, np.float64), np.asarray(sol.xi, np.float64)
        a, b = _turned(order, beta[sl], psi * np.cos(xi), psi * np.sin(xi))
        out[sl] = np.stack([a, b, np.asarray(sol.time), np.asarray(sol.L),
                            np.log(np.asarray(sol.span, np.float64))], -1)
        ok[sl] = np.asarray(sol.converged) & np.all(np.isfinite(out[sl]), -1)
    return out, ok


def _start_of(order, beta, vals):
    """Solver unknowns (x, y, span) of (a, b, ..., log span) values at plane azimuths beta."""
    x, y = _unturned(order, beta, vals[..., 0], vals[..., 1])
    return np.stack([x, y, np.exp(vals[..., 4])], -1)


def _build_layer(obs: Observer, lay: KerrLayer, steps, dtype, bar):
    grid = tuple(lay.grid)
    p, theta_s, beta, u = node_positions(lay, obs)
    vals = np.full((*grid, 5), np.nan)
    ok = np.zeros(grid, bool)
    counts = {}
    # (A.1 theta_c of the nodes: the plane's second axis)
    th_c = np.broadcast_to(np.asarray(mesh.axis_unit(np.arange(grid[2]), grid[2], lay.params,
                                                     "t")) * np.pi, grid)
    if lay.mapping is Mapping.A1:   # the observer's own point: the limit along the circle
        edge = u == 0.0
        n = viewer_edge(obs, th_c[edge], beta[edge])
        psi = np.arccos(np.clip(-n[:, 0], -1.0, 1.0))
        xi = np.arctan2(n[:, 2], n[:, 1])
        a, b = _turned(lay.order, beta[edge], psi * np.cos(xi), psi * np.sin(xi))
        k, _, _ = kerr.zamo_constants(obs.chi, obs.r_o, obs.theta_o, jnp.asarray(n))
        vals[edge] = np.stack([a, b, 0 * a, np.asarray(k.L), np.full_like(a, -30.0)], -1)
        ok[edge] = True
        bar.update(int(edge.sum()))
    # every node from Schwarzschild's ray, Newton's method at the full spin
    todo = ~ok
    got, good = _solve(obs, lay.order, p[todo], theta_s[todo], beta[todo], steps, dtype,
                       passes=(((1.0,), NEWTON_STEPS),))
    vals[todo], ok[todo] = got, good
    counts["direct"] = int(good.sum())
    bar.update(int(good.sum()))
    flood = 0
    for _ in range(FLOOD_ROUNDS):
        start = np.full((*grid, 5), np.nan)
        for nb, nok in _neighbours(vals, ok):
            take = ~ok & nok & ~np.all(np.isfinite(start), -1)
            start[take] = nb[take]
        front = ~ok & np.all(np.isfinite(start), -1)
        if not front.any():
            break
        got, good = _solve(obs, lay.order, p[front], theta_s[front], beta[front], steps, dtype,
                           passes=(((1.0,), NEWTON_STEPS),),
                           start=_start_of(lay.order, beta[front], start[front]))
        # the neighbour's image continued, not another one: on screen within NEIGHBOUR_DEG
        near = _screen_angle(got, start[front]) < np.radians(NEIGHBOUR_DEG)
        good &= near
        vals[front] = np.where(good[:, None], got, vals[front])
        ok[front] = good
        flood += int(good.sum())
        bar.update(int(good.sum()))
        if not good.any():
            break
    counts["flood"] = flood
    left = ~ok
    if left.any():   # the continuation in spin (`kerr_bvp.PASSES`)
        got, good = _solve(obs, lay.order, p[left], theta_s[left], beta[left], steps, dtype)
        vals[left] = np.where(good[:, None], got, vals[left])
        ok[left] = good
        counts["continued"] = int(good.sum())
        bar.update(int(good.sum()))
    filled = int((~ok).sum())
    counts["filled"] = filled
    if filled:
        vals = _fill(vals, ok)
        bar.update(filled)
    if not np.all(np.isfinite(vals[..., :4])):
        raise RuntimeError(f"order {lay.order}: no node converged")
    out = vals[..., :4].copy()
    base = np.asarray(lay.base.psi(obs.r_o, p, theta_s), np.float64)
    if lay.mapping is Mapping.A1:
        base = np.where(u == 0.0, np.asarray(lay.base.at_nodes(obs.r_o, p, theta_s, u, th_c)),
                        base)
    out[..., 0] -= base
    return out.astype(np.float32), counts


def _neighbours(vals, ok):
    """(values, ok) of each node's neighbour one index along each axis, both ways (no wrap:
    a node on an edge has no neighbour past it, ok False there)."""
    for axis in range(3):
        for shift in (1, -1):
            nok = np.roll(ok, shift, axis)
            edge = [slice(None)] * 3
            edge[axis] = 0 if shift == 1 else -1
            nok[tuple(edge)] = False
            yield np.roll(vals, shift, axis), nok


def _fill(vals, ok):
    """Values of the nodes not `ok` as the mean of their `ok` neighbours, growing inwards."""
    vals, ok = vals.copy(), ok.copy()
    while not ok.all():
        acc = np.zeros_like(vals)
        cnt = np.zeros(ok.shape)
        for nb, nok in _neighbours(vals, ok):
            acc += np.where(nok[..., None], nb, 0.0)
            cnt += nok
        new = ~ok & (cnt > 0)
        if not new.any():
            break
        vals[new] = acc[new] / cnt[new][:, None]
        ok = ok | new
    return vals

