"""Atomic file writes: a temporary file in the target's folder, renamed over it when complete."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


@contextlib.contextmanager
def atomic_target(path, suffix: str = ".tmp"):
    """Yield a temporary path beside `path` for a writer that wants a file name (an encoder);
    rename it to `path` (mode 0644) when the block completes, remove it on any failure, so
    `path` is either complete or left as it was."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write(path, write, mode: str = "wb") -> Path:
    """Call `write(f)` on a temporary file beside `path`, fsync, then rename it to `path`; on any
    failure the temporary file is removed and `path` is left as it was."""
    with atomic_target(path) as tmp:
        with open(tmp, mode) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)
