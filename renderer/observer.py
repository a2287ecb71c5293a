"""The observer's motion through the Schwarzschild spacetime (units a = 1, so M = 1/2 and
f(r) = 1 - 1/r), and the special-relativistic aberration of what it sees.

Motions (`[observer]` of a scene file; every one gives, at coordinate time t, the position,
the velocity in the local static frame and the proper time):
- `Static`: at rest in the static frame (velocity 0);
- `Fall`: radial free fall from rest at r0 (or from rest at infinity): energy per unit mass
  E = sqrt(f(r0)) (1), so the local speed is beta = sqrt(1 - f(r) / E^2) inwards (from
  infinity sqrt(1/r)); r(t) by integrating dr/dt = -f sqrt(E^2 - f) / E (scipy's DOP853,
  rtol 1e-10) down to `end` (default r = 1.1; the horizon is reached only as t -> infinity);
- `Orbit`: a circular geodesic of radius R > 1.5, Omega = dphi/dt = sqrt(1 / (2 R^3)), local
  speed beta = R Omega / sqrt(f(R)) = sqrt(1 / (2 (R - 1))) (1 at the photon sphere);
- `Path`: keyframes (time, position, view target); positions and targets interpolated by
  Catmull-Rom splines in coordinate time (C1), the velocity the spline's derivative dx/dt,
  turned into the static frame's (radial / f, tangential / sqrt(f)).
Proper time: dtau/dt = sqrt(f) sqrt(1 - beta^2) (integrated by the trapezoid rule on a fine
grid of coordinate times for the fall and the path; closed form for the orbit and at rest).

`aberrate` is the twin of `bhlut_aberrate` (renderer/shaders/bhlut_aberration.glsl).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bhlut.constants import PHOTON_SPHERE, R_MAX, V_LO


def aberrate(n, beta):
    """(directions, Doppler factors) seen by an observer moving with velocity beta through the
    static frame in which unit directions n (..., 3) are seen (towards the source):
    n' = (n / gamma + (gamma / (gamma + 1) (beta . n) + 1) beta) / (1 + beta . n), the factor
    nu_moving / nu_static = gamma (1 + beta . n)."""
    n = np.asarray(n, np.float64)
    beta = np.asarray(beta, np.float64)
    b2 = float(beta @ beta)
    if b2 == 0.0:
        return n, np.ones(n.shape[:-1])
    gamma = 1.0 / math.sqrt(1.0 - b2)
    bn = n @ beta
    m = (n / gamma + (gamma / (gamma + 1.0) * bn + 1.0)[..., None] * beta) / (1.0 + bn)[..., None]
    return m / np.linalg.norm(m, axis=-1, keepdims=True), gamma * (1.0 + bn)


def kepler_omega(radius: float) -> float:
    """Coordinate angular velocity dphi/dt of the circular geodesic of a radius, a = 1
    (M = 1/2): sqrt(1 / (2 R^3)); the objects' orbits and the observer's."""
    return math.sqrt(0.5 / radius ** 3)


def static_frame_velocity(position, dxdt) -> np.ndarray:
    """The local static frame's velocity of a coordinate velocity dx/dt at `position`
    (radial component / f, tangential / sqrt(f))."""
    x = np.asarray(position, np.float64)
    u = np.asarray(dxdt, np.float64)
    r = float(np.linalg.norm(x))
    f = 1.0 - 1.0 / r
    rh = x / r
    ur = float(u @ rh)
    return ur / f * rh + (u - ur * rh) / math.sqrt(f)


@dataclass
class State:
    """The observer at one coordinate time."""

    t: float                 # coordinate time
    tau: float               # proper time (0 at t = 0)
    position: np.ndarray     # world position
    beta: np.ndarray         # velocity in the local static frame (c = 1)
    target: np.ndarray | None = None   # the point looked at, where the motion sets one


def _unit(x):
    x = np.asarray(x, np.float64)
    return x / np.linalg.norm(x)


class Motion:
    """Base: `state(t)`; `duration`: the coordinate time the motion lasts (None: unbounded);
    `t_of_tau(tau)`: the coordinate time of a proper time."""

    duration: float | None = None

    def state(self, t: float) -> State:
        raise NotImplementedError

    def radii(self, n: int = 512) -> np.ndarray:
        """Radii along the motion (for its domain): n samples over its duration."""
        end = self.duration if self.duration is not None else 0.0
        return np.array([np.linalg.norm(self.state(float(t)).position)
                         for t in np.linspace(0.0, end, n)])

    def t_of_tau(self, tau: float) -> float:
        ts = np.linspace(0.0, self.duration or 0.0, 4097)
        taus = np.array([self.state(float(t)).tau for t in ts])
        return float(np.interp(tau, taus, ts))

    @property
    def proper_duration(self) -> float:
        return self.state(float(self.duration or 0.0)).tau


@dataclass
class Static(Motion):
    position: np.ndarray
    duration: float | None = None

    def state(self, t: float) -> State:
        r = float(np.linalg.norm(self.position))
        # (a position inside the horizon is refused by the camera, with the value named)
        return State(t, t * math.sqrt(max(1.0 - 1.0 / max(r, 1e-300), 0.0)),
                     np.asarray(self.position, np.float64), np.zeros(3))


@dataclass
class Orbit(Motion):
    radius: float
    axis: np.ndarray
    start: np.ndarray        # unit vector in the orbit plane at t = 0
    duration: float | None = None

    def __post_init__(self):
        if not (PHOTON_SPHERE < self.radius <= R_MAX):
            raise ValueError(f"observer.orbit.radius must be in ({PHOTON_SPHERE:g}, {R_MAX:g}] "
                             f"(a circular orbit outside the photon sphere), got {self.radius!r}")
        self.axis = _unit(self.axis)
        s = np.asarray(self.start, np.float64)
        s = s - (s @ self.axis) * self.axis
        if np.linalg.norm(s) < 1e-9:
            s = np.cross(self.axis, [1.0, 0.0, 0.0] if abs(self.axis[0]) < 0.9 else [0, 1.0, 0])
        self.start = _unit(s)
        if self.duration is None:
            self.duration = self.period

    @property
    def omega(self) -> float:
        return kepler_omega(self.radius)

    @property
    def period(self) -> float:
        return 2.0 * math.pi / self.omega

    def t_of_tau(self, tau: float) -> float:
        return float(tau) / math.sqrt(1.0 - 1.5 / self.radius)

    def state(self, t: float) -> State:
        R, w = self.radius, self.omega
        a = w * t
        e2 = np.cross(self.axis, self.start)
        pos = R * (math.cos(a) * self.start + math.sin(a) * e2)
        tangent = -math.sin(a) * self.start + math.cos(a) * e2
        speed = R * w / math.sqrt(1.0 - 1.0 / R)
        return State(t, t * math.sqrt(1.0 - 1.5 / R), pos, speed * tangent)


@dataclass
class Fall(Motion):
    start: np.ndarray                 # start position (its radius r_s)
    r0: float                         # rest radius (math.inf: from rest at infinity)
    end: float = 1.1                  # the fall is followed down to this radius
    _t: np.ndarray = field(default=None, repr=False)
    _r: np.ndarray = field(default=None, repr=False)
    _tau: np.ndarray = field(default=None, repr=False)

    def __post_init__(self):
        from scipy.integrate import solve_ivp

        rs = float(np.linalg.norm(self.start))
        if not (V_LO < self.end < rs):
            raise ValueError(f"observer.fall.end must be in ({V_LO:g}, {rs:g}) (below the start "
                             f"radius), got {self.end!r}")
        if self.r0 < rs:
            raise ValueError(f"observer.fall.from must be at least the start radius {rs:g}, "
                             f"got {self.r0!r}")
        E2 = 1.0 if math.isinf(self.r0) else 1.0 - 1.0 / self.r0

        def rhs(t, y):
            f = 1.0 - 1.0 / y[0]
            return [-f * math.sqrt(max(E2 - f, 0.0)) / math.sqrt(E2)]

        hit = lambda t, y: y[0] - self.end   # noqa: E731
        hit.terminal = True
        if E2 - (1.0 - 1.0 / rs) <= 0.0:   # at rest at the start: nudge by its acceleration
            rs_eff = rs * (1.0 - 1e-12)
        else:
            rs_eff = rs
        sol = solve_ivp(rhs, (0.0, 1e7), [rs_eff], method="DOP853", rtol=1e-10, atol=1e-12,
                        events=hit, dense_output=True, max_step=1.0)
        t_end = float(sol.t_events[0][0]) if sol.t_events[0].size else float(sol.t[-1])
        self.duration = t_end
        self._t = np.linspace(0.0, t_end, 8193)
        self._r = sol.sol(self._t)[0]
        dtau = np.sqrt(1.0 - 1.0 / self._r) * np.sqrt(1.0 - self._beta(self._r) ** 2)
        self._tau = np.concatenate([[0.0], np.cumsum(0.5 * (dtau[1:] + dtau[:-1])
                                                      * np.diff(self._t))])
        self.direction = _unit(self.start)

    def t_of_tau(self, tau: float) -> float:
        return float(np.interp(tau, self._tau, self._t))

    def _beta(self, r):
        E2 = 1.0 if math.isinf(self.r0) else 1.0 - 1.0 / self.r0
        return np.sqrt(np.clip(1.0 - (1.0 - 1.0 / r) / E2, 0.0, 1.0))

    def state(self, t: float) -> State:
        t = min(max(float(t), 0.0), self.duration)
        r = float(np.interp(t, self._t, self._r))
        return State(t, float(np.interp(t, self._t, self._tau)), r * self.direction,
                     -float(self._beta(r)) * self.direction, np.zeros(3))


def _catmull_rom(ts, xs, t):
    """Value and derivative at t of the Catmull-Rom spline through (ts, xs) (non-uniform
    times: tangents (x[i+1] - x[i-1]) / (t[i+1] - t[i-1]), one-sided at the ends)."""
    ts = np.asarray(ts, np.float64)
    xs = np.asarray(xs, np.float64)
    n = len(ts)
    if n == 1:
        return xs[0], np.zeros_like(xs[0])
    i = int(np.clip(np.searchsorted(ts, t, side="right") - 1, 0, n - 2))

    def tangent(k):
        lo, hi = max(k - 1, 0), min(k + 1, n - 1)
        return (xs[hi] - xs[lo]) / (ts[hi] - ts[lo])

    h = ts[i + 1] - ts[i]
    s = (min(max(t, ts[0]), ts[-1]) - ts[i]) / h
    m0, m1 = tangent(i) * h, tangent(i + 1) * h
    h10, h01, h11 = s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    # (h00 = 1 - h01: written so that equal keyframes give exactly their position)
    x = xs[i] + h01 * (xs[i + 1] - xs[i]) + h10 * m0 + h11 * m1
    dx = (d00 * xs[i] + d10 * m0 + d01 * xs[i + 1] + d11 * m1) / h
    if t < ts[0] or t > ts[-1]:
        dx = np.zeros_like(dx)
    return x, dx


@dataclass
class Path(Motion):
    times: np.ndarray        # keyframe coordinate times, increasing
    positions: np.ndarray    # (k, 3)
    targets: np.ndarray      # (k, 3) points looked at
    _tau: tuple = field(default=None, repr=False)

    def __post_init__(self):
        self.times = np.asarray(self.times, np.float64)
        self.positions = np.asarray(self.positions, np.float64)
        self.targets = np.asarray(self.targets, np.float64)
        self.duration = float(self.times[-1] - self.times[0])
        ts = np.linspace(self.times[0], self.times[-1], 4097)
        rates = []
        for t in ts:
            x, dx = _catmull_rom(self.times, self.positions, t)
            r = float(np.linalg.norm(x))
            if not (V_LO < r <= R_MAX):
                raise ValueError(f"observer.path leaves the domain (1.0001 < r <= 1000): "
                                 f"r = {r:.4g} at t = {t:.4g}")
            b = static_frame_velocity(x, dx)
            b2 = float(b @ b)
            if b2 >= 1.0:
                raise ValueError(f"observer.path is faster than light at t = {t:.4g} "
                                 f"(|v| = {math.sqrt(b2):.3g} in the static frame)")
            rates.append(math.sqrt(1.0 - 1.0 / r) * math.sqrt(1.0 - b2))
        rates = np.array(rates)
        tau = np.concatenate([[0.0], np.cumsum(0.5 * (rates[1:] + rates[:-1]) * np.diff(ts))])
        self._tau = (ts - self.times[0], tau)

    def t_of_tau(self, tau: float) -> float:
        return float(np.interp(tau, self._tau[1], self._tau[0]))

    def state(self, t: float) -> State:
        tt = float(t) + self.times[0]
        x, dx = _catmull_rom(self.times, self.positions, tt)
        target, _ = _catmull_rom(self.times, self.targets, tt)
        return State(float(t), float(np.interp(t, *self._tau)), x,
                     static_frame_velocity(x, dx), target)
