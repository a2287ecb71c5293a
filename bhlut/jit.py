"""How the package compiles: `jax.jit` with the XLA options measured best on the CPU.

`xla_cpu_prefer_vector_width = 512`: XLA's CPU backend vectorises for 256-bit registers by
default; on this project's machine (AVX-512) 512-bit vectors ran the solver's rays 1.2-1.5x
faster (`bhlut.solve`, 200,000 float32 rays: order 1 2.9 against 1.9 M/s, order 2 2.6 against
1.7 M/s, the same run), with the results bit for bit the same (the arithmetic is the same,
element by element). Where a CPU has narrower registers LLVM splits the vectors; other
backends ignore a CPU option.
"""

from __future__ import annotations

from functools import partial

import jax

COMPILER_OPTIONS = {"xla_cpu_prefer_vector_width": 512}


def jit(fun=None, **kwargs):
    """`jax.jit(fun, **kwargs)` with `COMPILER_OPTIONS`; without `fun`, a decorator."""
    if fun is None:
        return partial(jit, **kwargs)
    return jax.jit(fun, compiler_options=COMPILER_OPTIONS, **kwargs)
