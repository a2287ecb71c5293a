"""Atomic file writes: a temporary file in the target's folder, renamed over it when complete.

Only a regular file or a new name is ever replaced: a target that exists and is anything else
(a directory, a device such as /dev/full, a pipe) is refused, since the rename would replace
the node itself. A folder that cannot be made or written (a path component that is a file, a
read-only file system, no permission, a full disk) raises `OutputError`, a `ValueError` naming
the path and the reason, and leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path


class OutputError(ValueError):
    """An output path that cannot be written (the message names it and says why)."""


def check_target(path) -> Path:
    """`path` as a Path if it may be written by rename; `OutputError` naming it else."""
    if str(path).strip() == "":
        raise OutputError("the output path is empty")
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return path
    except NotADirectoryError:
        raise OutputError(f"cannot write {str(path)!r}: a folder on its path is a file") from None
    except OSError as exc:
        raise OutputError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        what = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise OutputError(f"cannot write {str(path)!r}: it is {what} (only a regular file or "
                          "a new name is replaced)")
    return path


@contextlib.contextmanager
def atomic_target(path, suffix: str = ".tmp"):
    """Yield a temporary path beside `path` for a writer that wants a file name (an encoder);
    rename it to `path` (mode 0644) when the block completes, remove it on any failure, so
    `path` is either complete or left as it was."""
    path = check_target(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=suffix, dir=path.parent)
    except (FileExistsError, NotADirectoryError):
        raise OutputError(f"cannot write {str(path)!r}: a folder on its path is a file") from None
    except OSError as exc:
        raise OutputError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o644)
        check_target(path)   # (still a regular file or absent at the rename)
        os.replace(tmp, path)
    except OSError as exc:
        _remove(tmp)
        raise OutputError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    except BaseException:
        _remove(tmp)
        raise


def _remove(tmp) -> None:
    with contextlib.suppress(OSError):
        os.unlink(tmp)


def atomic_write(path, write, mode: str = "wb") -> Path:
    """Call `write(f)` on a temporary file beside `path`, fsync, then rename it to `path`; on any
    failure the temporary file is removed and `path` is left as it was."""
    with atomic_target(path) as tmp:
        with open(tmp, mode) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)
