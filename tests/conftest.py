import os
import sys

sys.path.insert(0, os.path.dirname(__file__))

# One JAX compilation cache for the whole run, shared by the xdist workers and the CLI
# subprocesses (`bhlut.cli` keeps a JAX_COMPILATION_CACHE_DIR it finds): the same solver
# variants are otherwise compiled again in every process, about a minute of the suite.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", os.path.join(
    __import__("tempfile").gettempdir(), f"bhlut-tests-jax-cache-{os.getuid()}"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def gl_ctx():
    """The one OpenGL context of the test session (headless EGL, llvmpipe here)."""
    from renderer.gl import create_context

    ctx = create_context()
    yield ctx
    ctx.release()


@pytest.fixture
def gl(gl_ctx):
    """The session context; a test fails if it leaves a GL error behind."""
    yield gl_ctx
    assert gl_ctx.error == "GL_NO_ERROR"


@pytest.fixture(scope="session")
def small_table():
    """A small real table (both orders) with a skewed mesh, built once for the session."""
    import bhlut

    prm = bhlut.MeshParams(v_c=0.3, v_k=2.0, u_c=0.5, u_k=4.0, t_c=0.0, t_k=3.0)
    return bhlut.build(bhlut.Grid(16, 64, 64), prm, orders=(1, 2), progress=False)


@pytest.fixture(scope="session")
def render_cache(tmp_path_factory):
    """The tests' own store, not the user's: one folder shared by the xdist workers of a run
    (the store's entry locks let one worker build the default table while the others wait and
    read it)."""
    return tmp_path_factory.getbasetemp().parent / "bhlut-cache"


@pytest.fixture(scope="session")
def render_table(render_cache):
    """The renderer's default 3D table (4 MB an order, the shipped meshes), built once."""
    from bhlut import store
    from bhlut import domain

    return store.table(domain.default_layers(), quiet=True, folder=render_cache)


@pytest.fixture(scope="session")
def renderers(gl_ctx, render_table):
    """Renderers of the default table on the session context, one per configuration."""
    from renderer.pipeline import Renderer

    made = {}

    def get(size, orders=(1, 2), **kw):
        key = (tuple(size), tuple(orders), tuple(sorted(kw.items())))
        if key not in made:
            made[key] = Renderer(render_table, size, orders=orders, ctx=gl_ctx, **kw)
        return made[key]

    return get
