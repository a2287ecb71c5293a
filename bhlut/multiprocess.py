"""JAX's multi-process runtime for bhlut's long computations (table builds, ground truth,
error evaluation): joining it, and the few collectives they need.

Work is split in chunks, chunk c done by process c mod n (`mine`); the chunks' results are
gathered to every process (`gather_chunks`, `gather`), so every process holds what one process
alone would have computed, in the same order: results do not depend on the number of
processes. CPU collectives go through gloo; GPUs' through their own runtime. With one process
(the default, no `join`) everything here is a no-op.
"""

from __future__ import annotations

import jax
import numpy as np


def join(coordinator: str, processes: int, process_id: int) -> None:
    """Join JAX's multi-process runtime (before any other JAX call): `coordinator` is
    host:port of process 0, reachable by all; CPU collectives go through gloo."""
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=processes,
                               process_id=process_id)


def share() -> tuple[int, int]:
    """(number of processes, this process's index)."""
    return jax.process_count(), jax.process_index()


def mine(chunk: int) -> bool:
    """Whether chunk number `chunk` is this process's (chunk c: process c mod n)."""
    n, rank = share()
    return chunk % n == rank


def gather(x) -> np.ndarray:
    """Every process's `x` (an array of the same shape on each), stacked: (n, *x.shape)."""
    if share()[0] == 1:
        return np.asarray(x)[None]
    from jax.experimental import multihost_utils

    return np.asarray(multihost_utils.process_allgather(np.asarray(x)))


def gather_chunks(out, chunk) -> np.ndarray:
    """`out` with each row i taken from the process whose chunk is `chunk[i]` (`mine`: every
    process fills the rows of its own chunks; the others may hold anything)."""
    n = share()[0]
    if n == 1:
        return out
    parts = gather(out)
    return parts[np.asarray(chunk) % n, np.arange(len(chunk))]


def everywhere(flag: bool) -> bool:
    """Whether `flag` holds on every process (all must call it)."""
    return bool(np.all(gather(np.asarray(bool(flag)))))
