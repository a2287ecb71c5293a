"""The one place an OpenGL context is created: headless EGL (Mesa llvmpipe here)."""

from __future__ import annotations

from importlib import resources

import moderngl


def create_context(require: int = 430) -> moderngl.Context:
    """A standalone OpenGL core context through EGL (no display needed)."""
    try:
        return moderngl.create_context(standalone=True, backend="egl", require=require)
    except Exception as exc:  # the driver's own message, one line
        raise RuntimeError(f"cannot create a headless OpenGL {require / 100:.1f} context "
                           f"through EGL: {exc}") from exc


def shader_source(name: str) -> str:
    """Text of a packaged shader file (renderer/shaders/NAME)."""
    return resources.files("renderer").joinpath("shaders", name).read_text()
