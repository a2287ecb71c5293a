"""The one place an OpenGL context is created (headless EGL, Mesa llvmpipe here), the shader
sources (package files, with the constants and codes generated from Python prepended), and the
uniform setter."""

from __future__ import annotations

import ctypes
import functools
import re
from importlib import resources

import moderngl

from bhlut.encoding import glsl_defines

from . import contract

GLSL_VERSION = "#version 430\n"


def create_context(require: int = 430) -> moderngl.Context:
    """A standalone OpenGL core context through EGL (no display needed)."""
    try:
        return moderngl.create_context(standalone=True, backend="egl", require=require)
    except Exception as exc:  # the driver's own message, one line
        raise RuntimeError(f"cannot create a headless OpenGL {require / 100:.1f} context "
                           f"through EGL: {exc}") from exc


def window_context(require: int = 430) -> moderngl.Context:
    """The OpenGL context of the window current on this thread (`bhlut view`'s GLFW window)."""
    return moderngl.create_context(require=require)


def shader_source(name: str) -> str:
    """Text of a packaged shader file (renderer/shaders/NAME), as it is."""
    return resources.files("renderer").joinpath("shaders", name).read_text()


def shader_names() -> tuple:
    """The packaged shader files, sorted: a file's source-string number in `#line` is its
    index here plus one (0 is the generated header)."""
    return tuple(sorted(f.name for f in resources.files("renderer").joinpath("shaders").iterdir()
                        if f.name.endswith(".glsl")))


_INCLUDE = re.compile(r'^\s*#include\s+"([\w.]+)"\s*$')


def resolve(name: str, _done: set | None = None) -> str:
    """A shader file with its `#include "file.glsl"` lines replaced by those files (each once a
    program, depth first: an include's includes come before it), `#line` directives keeping
    compiler messages at the right file (its number in `shader_names`) and line."""
    done = set() if _done is None else _done
    if name in done:
        return ""
    done.add(name)
    number = shader_names().index(name) + 1
    out = [f"#line 1 {number}\n"]
    for n, line in enumerate(shader_source(name).splitlines(keepends=True), 1):
        m = _INCLUDE.match(line)
        if m is None:
            out.append(line)
            continue
        out.append(resolve(m.group(1), done))
        out.append(f"#line {n + 1} {number}\n")
    return "".join(out)


def program_source(name: str, *defines: str) -> str:
    """A stage's whole source: the header with `defines`, then the shader file resolved."""
    return header(*defines) + resolve(name)


def header(*defines: str) -> str:
    """`#version`, the given `#define` lines, the GPU contract's (`renderer.contract`:
    bindings, units, the statistics block, list codes, workgroup sizes), then the constants and
    registry codes of `bhlut.encoding.glsl_defines` (so no shader types them)."""
    lines = (*defines, *contract.defines())
    return GLSL_VERSION + "".join(f"#define {d}\n" for d in lines) + glsl_defines()


_UNSET = object()


def set_uniform(prog, name: str, value) -> None:
    """Set a uniform where the linker kept it (an unused one is optimised away). A value the
    program already holds from this function is not sent again (kept in `prog.extra`): a
    frame sets some 500 uniforms, most unchanged from the last (3 ms of Python a frame).
    Values are numbers or tuples of numbers."""
    held = prog.extra
    if held is None:
        held = prog.extra = {}
    if held.get(name, _UNSET) == value:
        return
    if name in prog:
        prog[name].value = value
    held[name] = value


@functools.lru_cache(maxsize=1)
def _gl_flush():
    for name in ("libOpenGL.so.0", "libGL.so.1"):
        try:
            return ctypes.CDLL(name).glFlush
        except (OSError, AttributeError):
            continue
    return None


def flush() -> None:
    """glFlush on the current context (moderngl has no call for it): the queued draws go to
    the driver without waiting for them, so llvmpipe's raster threads start on them while the
    host prepares the next (its binning runs on the calling thread). Nothing where no GL
    library exposes it: a hint, the frame is the same."""
    f = _gl_flush()
    if f is not None:
        f()
