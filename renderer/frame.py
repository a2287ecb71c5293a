"""What a frame is made of and gives back: the objects drawn (`DrawItem`), the frame
(`Frame`), and the per-pass timer of a profiled frame."""

from __future__ import annotations

import time
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import colour

if TYPE_CHECKING:
    from .gpu_model import GpuModel


@dataclass
class DrawItem:
    """One object of a frame: an uploaded model and its placement and motion."""

    model: "GpuModel"
    placement: np.ndarray                  # 4x4 model -> world
    velocity: tuple = (0.0, 0.0, 0.0)      # coordinate velocity dx/dt (c = 1)
    spin: tuple = (0.0, 0.0, 0.0)          # angular velocity about the hole (rigid orbit)
    tint: tuple | None = None              # (r, g, b): overrides the model's colours
    kepler: tuple = (0.0, 0.0, 0.0)        # unit normal of a disc whose every point moves on
                                           # its circular geodesic (zero: no such motion)
    emissive: bool = False                 # self-luminous (the light and normals unused)

    def uniforms(self) -> dict:
        """The object's uniforms, formed once a frame and set on each program that draws it."""
        m = np.asarray(self.placement, np.float64)
        vals = {"bhlut_model": tuple(m.T.ravel()),
                "bhlut_normal_matrix": mat3(np.linalg.inv(m[:3, :3]).T),
                "bhlut_velocity": tuple(float(x) for x in self.velocity),
                "bhlut_spin": tuple(float(x) for x in self.spin),
                "bhlut_use_tint": 0.0 if self.tint is None else 1.0,
                "bhlut_closed": 1.0 if self.model.closed else 0.0,
                "bhlut_kepler": tuple(float(x) for x in self.kepler),
                "bhlut_emissive": 1.0 if self.emissive else 0.0}
        if self.tint is not None:
            t = float(colour.temperature(np.asarray(self.tint, np.float64)))
            vals["bhlut_tint"] = (*(float(c) for c in self.tint), t)
        return vals


def mat3(m) -> tuple:
    """A 3x3 matrix as a GLSL mat3 uniform (column-major)."""
    return tuple(np.asarray(m, np.float64).T.ravel())


class _PassTimer:
    """Wall time of each pass, summed by name, with the GL pipeline drained (glFinish) before
    and after it; off unless profiling. GL timer queries were tried first: on llvmpipe they
    time the submission, not the deferred rasterisation (every draw read 0.06 ms, the pass
    before the draws carried the rest), so the pipeline is drained instead."""

    def __init__(self, ctx, on: bool):
        self.ctx, self.on, self.ms = ctx, on, {}

    def __call__(self, name):
        return self._timed(name) if self.on else nullcontext()

    @contextmanager
    def _timed(self, name):
        self.ctx.finish()
        t0 = time.perf_counter()
        yield
        self.ctx.finish()
        self.ms[name] = self.ms.get(name, 0.0) + 1e3 * (time.perf_counter() - t0)

    def result(self) -> dict:
        return dict(self.ms)


@dataclass
class Frame:
    image: np.ndarray                      # (height, width, 3) uint8, row 0 at the top
    stats: dict = field(default_factory=dict)   # empty unless asked for (render(stats=True))
    seconds: float = 0.0
    profile: dict = field(default_factory=dict)  # ms per pass (render(profile=True))
